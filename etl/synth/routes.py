"""Routes through a synthetic town: the turns each vehicle plans at its next intersections
(drawn at random from the simulation's generator) and the lanes ahead of it along them."""

from __future__ import annotations

import numpy as np

from etl.synth.actors import Vehicle
from etl.synth.network import RoadNetwork


class Routes:
    """Turn plans and look-ahead over one network's lane graph (the simulation owns one)."""

    def __init__(self, net: RoadNetwork, rng: np.random.Generator) -> None:
        self.net = net
        self.rng = rng
        self.lanes = net.lanes
        self._group_connectors: dict[int, list[int]] = {}
        for ln in net.lanes.values():
            if not ln.is_connector:
                for c in ln.successors:
                    cg = net.lanes[c].lane_group_fid
                    if cg not in self._group_connectors.setdefault(ln.lane_group_fid, []):
                        self._group_connectors[ln.lane_group_fid].append(cg)

    def extend_plan(self, veh: Vehicle) -> None:
        """Keep at least 3 intersection decisions planned (random turns)."""
        group = self.group_after(veh)
        while len(veh.plan) < 3:
            options = self._group_connectors.get(group, [])
            if not options:
                return
            cg = options[int(self.rng.integers(len(options)))]
            veh.plan.append(cg)
            group = self.net.lane_group_connectors[cg][1]

    def group_after(self, veh: Vehicle) -> int:
        if veh.plan:
            return self.net.lane_group_connectors[veh.plan[-1]][1]
        lane = self.lanes[veh.lane]
        return (
            self.lanes[lane.entry_lane_fid].lane_group_fid
            if lane.is_connector
            else lane.lane_group_fid
        )

    def connector_from(self, lane_fid: int, cg: int) -> int:
        for c in self.lanes[lane_fid].successors:
            if self.lanes[c].lane_group_fid == cg:
                return c
        return -1

    def next_connector(self, lane_fid: int, cg: int) -> int:
        """The connector taken from ``lane_fid`` for the planned group (else its first one)."""
        c = self.connector_from(lane_fid, cg)
        succ = self.lanes[lane_fid].successors
        return c if c >= 0 else (succ[0] if succ else -1)

    def target_lanes(self, veh: Vehicle) -> list[int]:
        lane = self.lanes[veh.lane]
        if lane.is_connector or not veh.plan:
            return [veh.lane]
        cg = veh.plan[0]
        return [
            f for f in self.net.lane_groups[lane.lane_group_fid] if self.connector_from(f, cg) >= 0
        ]

    def lookahead(self, veh: Vehicle, horizon: float = 140.0) -> list[tuple[int, float]]:
        """[(lane fid, offset of its start from the vehicle's reference point)] ahead."""
        out = [(veh.lane, -veh.s)]
        lane = self.lanes[veh.lane]
        off = lane.length_m - veh.s
        plan = list(veh.plan)
        cur = lane
        while off < horizon:
            if cur.is_connector:
                nxt = cur.entry_lane_fid
            else:
                nxt = self.next_connector(cur.fid, plan.pop(0) if plan else -1)
                if nxt < 0:
                    break
            out.append((nxt, off))
            cur = self.lanes[nxt]
            off += cur.length_m
        return out
