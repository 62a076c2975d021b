"""Traffic-light plans of the synthetic towns: the signal state of every connector at a time,
and the walk signal of the crosswalks beside it."""

from __future__ import annotations

import math

import numpy as np

from etl.synth.network import Lane, RoadNetwork


class TrafficLights:
    """Two-phase fixed-time plans per signalised intersection (green, yellow 3 s, all-red)."""

    YELLOW_S, ALL_RED_S = 3.0, 1.5

    def __init__(self, net: RoadNetwork, rng: np.random.Generator) -> None:
        self.net = net
        self.plans = {}
        for f, isec in net.intersections.items():
            if isec.signalised:
                g0, g1 = rng.uniform(14, 26), rng.uniform(12, 24)
                self.plans[f] = (g0, g1, rng.uniform(0, g0 + g1 + 9))

    def _phase_state(self, isec: int, phase: int, t: float) -> tuple[str, float]:
        """(status, seconds until it changes) of ``phase`` at time ``t``."""
        g0, g1, off = self.plans[isec]
        y, r = self.YELLOW_S, self.ALL_RED_S
        cycle = g0 + g1 + 2 * (y + r)
        u = (t + off) % cycle
        start = 0.0 if phase == 0 else g0 + y + r  # phase start within the cycle
        g = g0 if phase == 0 else g1
        w = (u - start) % cycle  # time since this phase's green began
        if w < g:
            return "green", g - w
        if w < g + y:
            return "yellow", g + y - w
        return "red", cycle - w

    WALK_S = 8.0  # pedestrians may start crossing in the first seconds of the parallel green

    def may_walk(self, connector: Lane, t: float, crossing_s: float) -> bool:
        """Walk signal for a crosswalk over the road of ``connector``'s approach: the first
        WALK_S of the other phase's green, if the crossing can be finished within that green."""
        isec = connector.intersection_fid
        group = self.net.lanes[connector.exit_lane_fid].lane_group_fid
        other = 1 - self.net.intersections[isec].approaches[group]
        status, left = self._phase_state(isec, other, t)
        g = self.plans[isec][other]
        return status == "green" and g - left < self.WALK_S and left > crossing_s

    def status(self, connector: Lane, t: float) -> tuple[str, float]:
        isec = connector.intersection_fid
        if isec not in self.plans:
            return "none", math.inf
        group = self.net.lanes[connector.exit_lane_fid].lane_group_fid
        return self._phase_state(isec, self.net.intersections[isec].approaches[group], t)
