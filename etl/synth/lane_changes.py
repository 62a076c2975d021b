"""Lane changes, MOBIL-like: mandatory towards the planned turn lane or around a closed lane,
discretionary to pass a slow leader (and, for the ego, now and then on a whim), accepted
only with safe gaps for the new follower and never in a bend at speed.
A mixin of `etl.synth.traffic.Simulation`."""

from __future__ import annotations

import math

from common import fpmath as fmath
from etl.synth.actors import Vehicle
from etl.synth.driver_model import idm
from etl.synth.network import Lane, pose_on, project


class LaneChangeMixin:
    """Lane-change decisions and their start (state set up in ``Simulation.__init__``)."""

    def _lane_changes(self) -> None:
        for veh in self.vehicles:
            lane = self.lanes[veh.lane]
            if veh.lc_t >= 0 or veh.lc_cool > 0 or lane.is_connector or veh.category != "vehicle":
                continue
            veh.lc_cool = 0.5
            targets = self.routes.target_lanes(veh)
            if veh.lane not in targets and lane.length_m - veh.s < 35.0 and veh.plan:
                # too late for the turn lane: re-plan to where this lane goes
                c = self.routes.next_connector(veh.lane, -1)
                if c >= 0:
                    veh.plan.clear()
                    veh.plan.append(self.lanes[c].lane_group_fid)
                continue
            if veh.s < 15.0 or lane.length_m - veh.s < 10.0 + veh.v * veh.driver.lc_duration_s:
                continue  # a lane change must end before the intersection
            mandatory = None
            if veh.lane not in targets and targets:
                idx = [self.lanes[t].lane_index for t in targets]
                mandatory = lane.left_fid if min(idx) < lane.lane_index else lane.right_fid
            blocked = any(st.lane == veh.lane and 0 < st.s - veh.s < 70 for st in self.statics)
            options = [mandatory] if mandatory is not None else []
            if blocked:
                options += [f for f in (lane.left_fid, lane.right_fid) if f >= 0]
            if not options:
                options = [f for f in (lane.left_fid, lane.right_fid) if f >= 0 and f in targets]
                discretionary = True
            else:
                discretionary = False
            if self._gap_ahead(veh) < 8.0 + veh.v:
                continue  # no room to swing out of the lane
            reach = veh.s + veh.v * veh.driver.lc_duration_s
            if (
                veh.v > 5.0
                and lane.curvature[(lane.s >= veh.s) & (lane.s <= reach)].max(initial=0) > 0.01
            ):
                continue  # no lane changes in a bend at speed
            # drivers also move over without a pressing reason now and then (to prepare a
            # later turn, to leave a busy lane): the ego about every 12 s on multi-lane roads
            whim = veh.is_ego and discretionary and self.rng.random() < 0.5 / 12.0
            for target in options:
                if target is None or target < 0:
                    continue
                ok, gain = self._lc_safe(veh, self.lanes[target])
                if ok and (not discretionary or gain > 0.5 or (whim and gain > -0.3)):
                    self._start_lane_change(veh, self.lanes[target])
                    break

    def _gap_ahead(self, veh: Vehicle) -> float:
        """Bumper gap to the nearest vehicle or obstacle ahead in the current lane."""
        gap = math.inf
        for o in self.vehicles:
            if o is not veh and o.lane == veh.lane and o.s > veh.s:
                gap = min(gap, o.s - o.rear - veh.s - veh.front)
        for st in self.statics:
            if st.lane == veh.lane and st.s > veh.s:
                gap = min(gap, st.s - 1.0 - veh.s - veh.front)
        return gap

    def _lc_safe(self, veh: Vehicle, target: Lane) -> tuple[bool, float]:
        """MOBIL: safe for the new follower, and the acceleration gain for the driver."""
        s_t = project(target, self._xy(veh))
        lead_gap, lead_v, fol_gap, fol = math.inf, 0.0, math.inf, None
        for o in self.vehicles:
            ol = self.lanes[o.lane]
            if o is veh:
                continue
            if o.lane == target.fid:
                ds = o.s - s_t
            elif ol.is_connector and ol.entry_lane_fid == target.fid:
                ds = o.s - ol.length_m - s_t  # about to come out of the intersection behind us
            else:
                continue
            if ds >= 0 and ds - o.rear - veh.front < lead_gap:
                lead_gap, lead_v = ds - o.rear - veh.front, o.v
            if ds < 0 and -ds - o.front - veh.rear < fol_gap:
                fol_gap, fol = -ds - o.front - veh.rear, o
        for st in self.statics:
            if st.lane == target.fid and -5 < st.s - s_t < 60:
                return False, 0.0
        cautious = 1.0 if veh.is_ego else 0.6  # the expert accepts only comfortable gaps
        if lead_gap < 2.0 + veh.v * veh.driver.headway_s * cautious or fol_gap < 3.0:
            return False, 0.0
        if fol is not None:
            b_new = idm(fol, target.speed_limit_mps * fol.driver.speed_factor, fol_gap, veh.v)
            if b_new < -2.5 * cautious or fol_gap < fol.v * 1.3 * cautious:
                return False, 0.0
        v0 = target.speed_limit_mps * veh.driver.speed_factor
        a_new = idm(veh, v0, lead_gap, lead_v)
        a_cur = veh.a
        return True, a_new - a_cur

    def _start_lane_change(self, veh: Vehicle, target: Lane) -> None:
        xy = self._xy(veh)
        s_t = project(target, xy)
        x, y, h = pose_on(target, s_t)
        d0 = -(xy[0] - x) * fmath.sin(h) + (xy[1] - y) * fmath.cos(h)
        veh.lc_from = veh.lane
        veh.lane, veh.s, veh.d0, veh.lc_t = target.fid, s_t, d0, 0.0
        veh.lc_cool = veh.driver.lc_duration_s + 2.0
