"""Pedestrians: they walk along a kerb to a crosswalk, wait for the walk signal (or, at all-way
stops, for a gap in traffic), cross, and walk on; drivers yield to those on or stepping onto
a crosswalk. A mixin of `etl.synth.traffic.Simulation`, plus the crosswalks' signal guards."""

from __future__ import annotations

import numpy as np

from common import fpnumpy as fnp
from etl.synth.actors import DT, Pedestrian
from etl.synth.network import RoadNetwork, pose_on, resample


class PedestrianMixin:
    """Pedestrians' spawning, walking and conflicts (state set up in ``Simulation.__init__``)."""

    def _spawn_pedestrian(self, ego_xy: np.ndarray) -> None:
        """A pedestrian walks along a kerb to a crosswalk, crosses, and walks on.

        Crosswalks at the ego's next intersections are preferred (so crossings happen in
        view), but any crosswalk 20–150 m away may be used.
        """
        ahead = [f for f, off in self.routes.lookahead(self.ego, 160.0) if self.lanes[f].crosswalks]
        cands = [cw for f in ahead for _, _, cw in self.lanes[f].crosswalks]
        if not cands or self.rng.random() < 0.5:
            cands = list(self.net.crosswalks)
        cw = self.net.crosswalks[cands[int(self.rng.integers(len(cands)))]]
        if sum(p.crosswalk == cw.fid for p in self.peds) >= 2:
            return  # a few pedestrians per crosswalk at a time
        side = 1 if self.rng.random() < 0.5 else -1
        kerb = self.net.walk_paths[(cw.road, side)]
        other = self.net.walk_paths[(cw.road, -side)]
        a = cw.axis[0] if side == 1 else cw.axis[1]
        b = cw.axis[1] if side == 1 else cw.axis[0]
        k0, k1 = float(self.rng.uniform(15, 45)), float(self.rng.uniform(15, 45))
        if cw.at_start:  # walk from further along the road towards its start
            before = _slice_by_length(kerb, 0.0, k0)[::-1]
            after = _slice_by_length(other, 0.0, k1)
        else:
            before = _slice_by_length(kerb[::-1], 0.0, k0)[::-1]
            after = _slice_by_length(other[::-1], 0.0, k1)
        path = resample(np.vstack([before, a, b, after]), 0.5)
        if fnp.hypot(*(path[0] - ego_xy)) < 25.0:
            return  # do not pop up next to the ego
        s_path = np.concatenate([[0.0], np.cumsum(fnp.hypot(*np.diff(path, axis=0).T))])
        ia = int(np.argmin(fnp.hypot(*(path - a).T)))
        ib = int(np.argmin(fnp.hypot(*(path - b).T)))
        self.peds.append(
            Pedestrian(
                self._next_uid(),
                path,
                s_path,
                float(self.rng.uniform(1.1, 1.6)),
                (float(s_path[ia]), float(s_path[ib])),
                cw.fid,
            )
        )

    def _walk(self) -> None:
        for p in self.peds:
            v = p.v_pref
            if p.s < p.cross[0] - 0.3 and p.cross[0] - p.s < 1.0 + p.v_pref * DT * 2:
                if not self._may_cross(p):
                    v = 0.0
            p.v = v
            p.s += v * DT
            if p.s >= p.s_path[-1]:
                p.alive = False

    def _may_cross(self, p: Pedestrian) -> bool:
        cw = self.net.crosswalks[p.crosswalk]
        guard = self._crosswalk_guard.get(cw.fid)
        if guard is not None:  # signalised: walk signal
            crossing_s = (p.cross[1] - p.cross[0]) / p.v_pref
            return self.lights.may_walk(self.lanes[guard], self.t, crossing_s)
        # all-way stop: cross in a gap, when no vehicle is near the crosswalk (a vehicle that
        # waits for pedestrians gets its turn)
        mid = cw.axis.mean(axis=0)
        reach = fnp.hypot(*(cw.axis[1] - cw.axis[0])) / 2 + 10.0
        return all(fnp.hypot(*(self._xy(veh) - mid)) > reach for veh in self.vehicles)

    def _ped_conflict(self, cw: int, lane_fid: int, s0: float, horizon: bool = False) -> bool:
        """A pedestrian on (or stepping onto) crosswalk ``cw`` who has not yet cleared the lane."""
        lane = self.lanes[lane_fid]
        x, y, _ = pose_on(lane, s0)
        for p in self.peds:
            stepping_in = p.v > 0 and p.cross[0] - (2.5 if horizon else 1.0) <= p.s
            if p.crosswalk != cw or not (p.crossing or stepping_in) or p.s > p.cross[1]:
                continue  # waiting pedestrians do not hold up traffic
            # where the pedestrian's path meets the lane, and whether they are past it
            s_meet = p.s_path[int(np.argmin(fnp.hypot(*(p.path - (x, y)).T)))]
            if s_meet - p.s > -(lane.width_m / 2 + 1.0) and fnp.hypot(*(p.xy() - (x, y))) < 14.0:
                return True
        return False


def crosswalk_guards(net: RoadNetwork) -> dict[int, int]:
    """Signalised crosswalk → a connector leaving the crossed road's approach there."""
    out: dict[int, int] = {}
    for lane in net.lanes.values():
        if lane.is_connector or lane.stop_line_fid < 0:
            continue
        for _, _, cw in lane.crosswalks:
            c = net.crosswalks[cw]
            isec = net.intersections[c.intersection_fid]
            if (
                isec.signalised
                and lane.successors
                and net.lanes[lane.successors[0]].intersection_fid == isec.fid
            ):
                out[cw] = lane.successors[0]
    return out


def _slice_by_length(xy: np.ndarray, s0: float, s1: float) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(fnp.hypot(*np.diff(xy, axis=0).T))])
    m = (s >= s0) & (s <= s1)
    return xy[m] if m.sum() >= 2 else xy[:2]
