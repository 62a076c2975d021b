"""Right of way at intersections: whether a driver may enter a connector (traffic lights with
the yellow dilemma-zone rule and permissive lefts, all-way stops first come first served,
crossing conflicts, a clear exit lane, pedestrians), and where and why it must stop.
A mixin of `etl.synth.traffic.Simulation`, plus the connectors' conflict sets."""

from __future__ import annotations

import math

import shapely
from shapely.geometry import LineString

from etl.synth.actors import DT, Vehicle
from etl.synth.network import Lane


class RightOfWayMixin:
    """Stop gaps and entry decisions (state set up in ``Simulation.__init__``)."""

    def _occupied_connectors(self) -> dict[int, list[Vehicle]]:
        out: dict[int, list[Vehicle]] = {}
        for veh in self.vehicles:
            if self.lanes[veh.lane].is_connector:
                out.setdefault(veh.lane, []).append(veh)
            if veh.committed >= 0 and veh.committed != veh.lane:
                out.setdefault(veh.committed, []).append(veh)
        return out

    def _stop_gap(
        self, veh: Vehicle, ahead: list[tuple[int, float]], occupied: dict[int, list[Vehicle]]
    ) -> tuple[float, str]:
        """Distance from the front bumper to the nearest place the driver must stop at, and why."""
        gap, reason = math.inf, ""
        # 1. intersection entry: stop line of the current lane when not cleared to go
        lane = self.lanes[veh.lane]
        if not lane.is_connector and len(ahead) > 1 and lane.stop_line_fid >= 0:
            conn = self.lanes[ahead[1][0]]
            to_line = lane.length_m - 5.5 - (veh.s + veh.front)
            if veh.committed != conn.fid and to_line > -1.0:
                decision = self._entry_decision(veh, conn, to_line, occupied)
                if decision == "stop":
                    gap = to_line
                    isec = self.net.intersections[conn.intersection_fid]
                    reason = self._why_stop(veh, conn, isec)
                elif decision == "go" and to_line < max(3.0,
                                                        veh.v * veh.v / (2 * veh.driver.b_comf)):
                    veh.committed = conn.fid  # past the point of comfortable stopping
                    occupied.setdefault(conn.fid, []).append(veh)  # others see it this step
                    veh.stopped_for, veh.arrival = 0.0, math.inf
        # 2. pedestrians on crosswalks along the path
        for f, off in ahead[:3]:
            for s0, _s1, cw in self.lanes[f].crosswalks:
                d = off + s0 - veh.front - 1.0
                if d < -veh.front or d > 40:
                    continue
                if self._ped_conflict(cw, f, s0) and d > -0.5 and d < gap:
                    gap, reason = d, "pedestrian"
        return gap, reason

    def _why_stop(self, veh: Vehicle, conn: Lane, isec) -> str:
        if isec.signalised and self.lights.status(conn, self.t)[0] != "green":
            return "light"
        if not isec.signalised and veh.stopped_for < veh.driver.stop_wait_s:
            return "stop_sign"
        exit_lane = conn.entry_lane_fid
        if any(
            s0 < 10.0 and self._ped_conflict(cw, exit_lane, s0, horizon=True)
            for s0, _s1, cw in self.lanes[exit_lane].crosswalks
        ):
            return "pedestrian"
        return "yield"

    def _entry_decision(
        self, veh: Vehicle, conn: Lane, to_line: float, occupied: dict[int, list[Vehicle]]
    ) -> str:
        """ "go", "stop" (at the stop line) or "later" (too far to decide)."""
        if self._may_enter(veh, conn, to_line, occupied):
            return "go"
        return "stop" if to_line < 40.0 + veh.v * veh.v / veh.driver.b_comf else "later"

    def _may_enter(
        self, veh: Vehicle, conn: Lane, to_line: float, occupied: dict[int, list[Vehicle]]
    ) -> bool:
        isec = self.net.intersections[conn.intersection_fid]
        if isec.signalised:
            status, left = self.lights.status(conn, self.t)
            if status == "red":
                return False
            waiting_left = conn.turn == "LEFT" and to_line < 3.0 and veh.v < 0.5
            if status == "yellow" and not waiting_left:  # a waiting left-turner clears on yellow
                can_stop = to_line > veh.v * veh.v / (2 * veh.driver.b_comf) - 0.5
                if can_stop:
                    return False
        else:  # all-way stop: come to a full stop at the line, then first come first served
            if to_line > 3.5:
                return False
            if veh.v < 0.15:
                if veh.arrival == math.inf:
                    veh.arrival = self.t
                veh.stopped_for += DT
            if veh.stopped_for < veh.driver.stop_wait_s:
                return False
            for o in self.vehicles:
                if o is veh or o.arrival >= veh.arrival or o.committed >= 0:
                    continue
                ol = self.lanes[o.lane]
                if not ol.is_connector and ol.stop_line_fid in isec.stop_lines:
                    return False  # someone arrived earlier and waits
        if self.lights.status(conn, self.t)[0] == "green" and conn.turn == "LEFT":
            # permissive left: gap acceptance against oncoming traffic
            for o in self.vehicles:
                ol = self.lanes[o.lane]
                if o is veh or ol.is_connector or ol.stop_line_fid not in isec.stop_lines:
                    continue
                nxt = self.routes.connector_from(o.lane, o.plan[0]) if o.plan else -1
                if (
                    nxt in self._conflicts[conn.fid]
                    and (ol.length_m - o.s) < max(o.v * 4.0, 8.0)
                    and o.v > 1.0
                ):
                    return False
        for c in self._conflicts[conn.fid]:
            if any(o is not veh for o in occupied.get(c, [])):
                return False
        # keep the box clear: room in the exit lane
        exit_lane = conn.entry_lane_fid
        for o in self.vehicles:
            if (
                o is not veh
                and o.lane == exit_lane
                and o.s - o.rear < veh.length + 3.0
                and o.v < 2.0
            ):
                return False
        for s0, _s1, cw in self.lanes[exit_lane].crosswalks:
            if s0 < 10.0 and self._ped_conflict(cw, exit_lane, s0, horizon=True):
                return False  # a pedestrian crossing where we would leave the intersection
        return True


def connector_conflicts(lanes: dict[int, Lane]) -> dict[int, set[int]]:
    """Connectors whose swept paths cross or merge (not those in sequence)."""
    conns = [ln for ln in lanes.values() if ln.is_connector]
    polys = [
        shapely.buffer(
            LineString(c.centre[2:-2] if len(c.centre) > 6 else c.centre), c.width_m / 2 - 0.3,
            join_style="bevel",
        )
        for c in conns
    ]
    tree = shapely.STRtree(polys)
    out: dict[int, set[int]] = {c.fid: set() for c in conns}
    a_idx, b_idx = tree.query(polys, predicate="intersects")
    for i, j in zip(a_idx, b_idx, strict=True):
        ci, cj = conns[i], conns[j]
        if (
            i != j
            and ci.intersection_fid == cj.intersection_fid
            and ci.exit_lane_fid != cj.exit_lane_fid
        ):
            out[ci.fid].add(cj.fid)
    for ci in conns:  # merges into the same exit lane always conflict
        for cj in conns:
            if ci.fid != cj.fid and ci.entry_lane_fid == cj.entry_lane_fid:
                out[ci.fid].add(cj.fid)
    return out
