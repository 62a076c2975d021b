"""The drivers' model of motion along a lane: IDM acceleration behind a leader, the curve speed
they slow to, how they brake for a fixed stopping point, and the lateral profile of a lane
change (a quintic blend of the lateral offset over ``lc_duration_s``)."""

from __future__ import annotations

import math

import numpy as np

from common import fpmath as fmath
from etl.synth.actors import DT, Vehicle
from etl.synth.network import Lane


def idm(veh: Vehicle, v0: float, gap: float, v_lead: float) -> float:
    d = veh.driver
    v = veh.v
    s_star = d.s0_m + max(
        0.0, v * d.headway_s + v * (v - v_lead) / (2 * math.sqrt(d.a_max * d.b_comf))
    )
    r = v / max(v0, 0.1)  # powers as products: libm's pow depends on the CPU (common.fpmath)
    free = 1 - r * r * r * r
    q = s_star / max(gap, 0.1)
    inter = q * q if gap < 250 else 0.0
    return d.a_max * (free - inter)


def curve_speed(lanes: dict[int, Lane], veh: Vehicle, ahead: list[tuple[int, float]]) -> float:
    """Highest speed from which the driver can slow comfortably for the curves ahead."""
    best = math.inf
    for f, off in ahead:
        lane = lanes[f]
        k = lane.curvature
        dist = off + lane.s
        m = (dist > -2) & (dist < 80)
        if not m.any():
            continue
        v_curve = np.sqrt(veh.driver.a_lat_max / np.maximum(k[m], 1e-4))
        v_ok = np.sqrt(v_curve**2 + 2 * veh.driver.b_comf * 0.7 * np.maximum(dist[m], 0.0))
        best = min(best, float(v_ok.min()))
    return best


def stop_accel(veh: Vehicle, gap: float) -> float:
    """Stop at a fixed point the way drivers do: coast, then brake at a roughly constant,
    comfortable rate (IDM alone brakes far too early and too long for a standing target)."""
    room = max(gap - 0.5, 0.05)
    b_req = veh.v * veh.v / (2 * room)
    if b_req < 0.6 * veh.driver.b_comf and room > veh.driver.s0_m:
        return math.inf  # not yet: keep driving
    return -min(b_req, 8.0) if veh.v > 0.05 else -veh.v / DT


def lateral_heading(veh: Vehicle) -> float:
    """Heading of the motion relative to the lane during a lane change."""
    if veh.lc_t < 0 or veh.v < 1e-3:
        return 0.0
    u = min(veh.lc_t / veh.driver.lc_duration_s, 1.0)
    rate = _lc_rate(veh.v)
    u2 = u * u  # powers as products (see idm)
    dd = -veh.d0 * (30 * u2 - 60 * u2 * u + 30 * u2 * u2) * rate / veh.driver.lc_duration_s
    return fmath.atan2(dd, veh.v)


def _lc_rate(v: float) -> float:
    """Progress rate of a lane change: full speed above 2.5 m/s, slower when crawling."""
    return min(1.0, v / 2.5)
