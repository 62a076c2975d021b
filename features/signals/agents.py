"""Ego-vs-agent channels: one compiled pass (numba) over (plan, step, agent) with closed-form
geometry: separating-axis box distances, the ego's corridor bent with its path curvature, and
the analytic constant-velocity time to collision. The numpy oracle of the kernel is
tests/features/agent_signals_reference.py.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from common import fpmath as fmath
from features.catalogue import DIST_CAP_M, SIGNAL_INDEX, TIME_CAP_S
from features.signals.ego import EGO_HALF_LENGTH_M, EGO_WIDTH_M
from features.signals.scene import Plans, Scene, _put

CORRIDOR_MARGIN_M = 0.3  # lateral clearance counted as "in the ego's path"


# Channels the agent kernel writes, in the order of its `ch` argument
_AGENT_CHANNELS = (
    "collision", "dist_vehicle", "dist_pedestrian", "dist_bicycle", "dist_static", "dist_cone",
    "dist_construction", "ttc", "vru_in_path", "static_in_path", "vru_on_crosswalk",
    "vrus_near", "lead_gap", "lead_speed", "lead_rel_speed", "lead_accel", "time_headway",
    "cut_in", "trailing_gap", "left_front_gap", "left_rear_gap", "right_front_gap",
    "right_rear_gap", "overtake_rel_pos", "overtake_rel_speed", "oncoming_vehicle",
    "crossing_vehicle_time", "vehicles_near", "long_vehicle_near", "fast_vehicle_speed",
    "lane_traffic_speed",
)
_AGENT_CHANNEL_INDEX = np.array([SIGNAL_INDEX[c] for c in _AGENT_CHANNELS], dtype=np.int64)
_AGENT_GROUP_ORDER = ("vehicle", "pedestrian", "bicycle", "static", "cone", "construction",
                      "vru")


def _agent_signals(scene: Scene, p: Plans, ctx: dict, out: np.ndarray) -> None:
    """Ego-vs-agent channels (`_AGENT_CHANNELS`): one compiled pass over (plan, step, agent),
    `_agent_kernel`."""
    g = scene._grouped_agents  # agent-major [A, 1, T], grouped by category
    if len(g.x) == 0:
        _no_agents(p, out)
        return
    bounds = np.array([[g.groups[k].start, g.groups[k].stop] for k in _AGENT_GROUP_ORDER],
                      dtype=np.int64)
    a, t = len(g.x), g.x.shape[-1]

    def rows(v: np.ndarray) -> np.ndarray:  # [A, 1, T] → [A, T]
        return v.reshape(a, t)

    _agent_kernel(
        rows(g.x), rows(g.y), rows(g.cos), rows(g.sin), rows(g.vx), rows(g.vy), rows(g.speed),
        rows(g.accel), rows(g.valid), rows(g.on_crosswalk), g.half_length.ravel(),
        g.half_width.ravel(), bounds, ctx["cx"], ctx["cy"], ctx["cos"], ctx["sin"],
        ctx["curvature"], ctx["lane_width"], p.speed, out, _AGENT_CHANNEL_INDEX,
    )


_F = np.float32  # the kernel's float32 constants (a float literal would promote to float64)
_HALF_LEN, _HALF_W = _F(EGO_HALF_LENGTH_M), _F(EGO_WIDTH_M / 2)
_CORRIDOR = _F(EGO_WIDTH_M / 2 + CORRIDOR_MARGIN_M)
_INF32, _ZERO, _ONE = _F(np.inf), _F(0.0), _F(1.0)
_TIME_CAP32, _EPS_V = _F(TIME_CAP_S), _F(1e-6)


@njit(cache=True, nogil=True)
def _agent_kernel(gx, gy, gcos, gsin, gvx, gvy, gspeed, gaccel, gvalid, gcross, half_len,
                  half_w, bounds, cx, cy, pcos, psin, curvature, lane_width, ego_v, out, ch):
    """Every ego-vs-agent channel of plans [N, T] against agents [A, T] (grouped by category:
    ``bounds`` [7, 2] rows of vehicle, pedestrian, bicycle, static, cone, construction, vru).

    Per (plan, step), per agent: the agent's centre, heading, extents and velocity in the ego
    frame (float32; positions differenced in float64 first: UTM coordinates); the
    separating-axis distance of the two boxes; the ego's path ahead as a corridor bent with the
    path curvature (lateral of the path at distance lon ≈ κ·lon²/2); and the time to collision
    when both keep their velocities (`_ttc_of`). Reductions over agents take the first agent
    on ties. Writes ``out[n, t, ch[k]]`` for the k-th of `_AGENT_CHANNELS`.
    """
    n_plans, steps = cx.shape
    n_agents = gx.shape[0]
    v0, v1 = bounds[0, 0], bounds[0, 1]
    ped0, ped1 = bounds[1, 0], bounds[1, 1]
    vru0, vru1 = bounds[6, 0], bounds[6, 1]
    st0, st1 = bounds[3, 0], bounds[3, 1]
    cap, tcap = DIST_CAP_M, TIME_CAP_S
    dist_g = np.empty(6, np.float32)  # vehicle, pedestrian, bicycle, static, cone, construction
    for n in range(n_plans):
        for t in range(steps):
            c, s = np.float32(pcos[n, t]), np.float32(psin[n, t])
            kappa, w = np.float32(curvature[n, t]), np.float32(lane_width[n, t])
            ev = ego_v[n, t]
            ev32 = np.float32(ev)
            collision = False
            dist_g[:] = _INF32
            ttc = np.inf
            vru_path = static_path = vru_cross = _INF32
            vrus = 0
            lead, lead_v, lead_a = _INF32, _ZERO, _ZERO
            cut = trailing = lf = lr = rf = rr = oncoming = long_near = _INF32
            cross_time = _INF32
            slower_key, slower_lon, slower_v = _INF32, _ZERO, _ZERO
            near30, fast = 0, _ZERO
            traffic_n, traffic_v = 0, _ZERO
            for a in range(n_agents):
                valid = gvalid[a, t]
                dx = np.float32(gx[a, t] - cx[n, t])
                dy = np.float32(gy[a, t] - cy[n, t])
                lon = dx * c + dy * s
                lat = dy * c - dx * s
                cos_dh = gcos[a, t] * c + gsin[a, t] * s
                sin_dh = gsin[a, t] * c - gcos[a, t] * s
                cdh, sdh = abs(cos_dh), abs(sin_dh)
                hl, hw = half_len[a], half_w[a]
                ext_lon = hl * cdh + hw * sdh
                ext_lat = hl * sdh + hw * cdh
                abs_lon = abs(lon)
                sep = max(abs_lon - _HALF_LEN - ext_lon, abs(lat) - _HALF_W - ext_lat)
                e_ext_lon = _HALF_LEN * cdh + _HALF_W * sdh
                e_ext_lat = _HALF_LEN * sdh + _HALF_W * cdh
                sep = max(sep, abs(lon * cos_dh + lat * sin_dh) - hl - e_ext_lon)
                sep = max(sep, abs(lat * cos_dh - lon * sin_dh) - hw - e_ext_lat)
                dist = max(sep, _ZERO) if valid else _INF32
                if sep < _ZERO and valid:
                    collision = True
                for k in range(6):
                    if bounds[k, 0] <= a < bounds[k, 1]:
                        dist_g[k] = min(dist_g[k], dist)
                lon_ahead = max(lon, _ZERO)
                lat_path = lat - kappa * (lon_ahead * lon_ahead) / np.float32(2.0)
                abs_lat_path = abs(lat_path)
                in_corr = (abs_lat_path < _CORRIDOR + ext_lat) and valid
                gap_ahead = lon - _HALF_LEN - ext_lon
                ahead = in_corr and gap_ahead > -_HALF_LEN
                gap0 = max(gap_ahead, _ZERO)
                v_lon = gvx[a, t] * c + gvy[a, t] * s
                v_lat = gvy[a, t] * c - gvx[a, t] * s
                if valid:
                    ttc = min(ttc, _ttc_of(lon, lat, v_lon, v_lat, ext_lon, ext_lat, ev, ev32))
                if vru0 <= a < vru1:
                    if ahead:
                        vru_path = min(vru_path, gap0)
                    near = np.float32(fmath.hypot(np.float64(dx), np.float64(dy)))
                    if valid and near < np.float32(20.0):
                        vrus += 1
                if st0 <= a < st1 and ahead:
                    static_path = min(static_path, gap0)
                if ped0 <= a < ped1 and gcross[a, t]:
                    vru_cross = min(vru_cross, dist)
                if not v0 <= a < v1:
                    continue
                # ---- vehicles only
                same_dir = cos_dh > np.float32(0.5)
                in_front = lon > _ZERO
                if ahead and same_dir and gap0 < lead:
                    lead, lead_v, lead_a = gap0, v_lon, gaccel[a, t]
                sign = np.float32(np.sign(lat_path))
                toward = -sign * v_lat > np.float32(0.3)
                near_lane = abs_lat_path < _CORRIDOR + w + _ONE
                if (valid and toward and near_lane and not in_corr and gap_ahead > _ZERO
                        and gap_ahead < np.float32(40.0)):
                    cut = min(cut, gap_ahead)
                rear = max(-lon - _HALF_LEN - ext_lon, _ZERO)
                if in_corr and same_dir and lon < _ZERO:
                    trailing = min(trailing, rear)
                band = (valid and same_dir and abs_lat_path > w * np.float32(0.5)
                        and abs_lat_path < w * np.float32(1.5))
                if band and lat_path > _ZERO:
                    if in_front:
                        lf = min(lf, gap0)
                    if lon <= _ZERO:
                        lr = min(lr, rear)
                if band and lat_path < _ZERO:
                    if in_front:
                        rf = min(rf, gap0)
                    if lon <= _ZERO:
                        rr = min(rr, rear)
                slower = band and v_lon < ev - 0.5 and abs_lon < np.float32(30.0)
                if slower and abs_lon < slower_key:
                    slower_key, slower_lon, slower_v = abs_lon, lon, v_lon
                centre = np.float32(fmath.hypot(np.float64(lon), np.float64(lat)))
                moving = gspeed[a, t] > np.float32(0.5)
                if valid and cos_dh < np.float32(-0.85) and in_front and moving:
                    oncoming = min(oncoming, centre)
                if (valid and abs(sin_dh) > np.float32(0.6) and in_front
                        and lon < np.float32(60.0) and toward):
                    cross_time = min(cross_time, abs_lat_path / max(abs(v_lat), np.float32(1e-3)))
                if centre < np.float32(30.0) and valid:
                    near30 += 1
                    fast = max(fast, gspeed[a, t])
                if hl * np.float32(2.0) > np.float32(8.0):
                    long_near = min(long_near, dist)
                if ahead and same_dir and gap_ahead < np.float32(50.0):
                    traffic_n += 1
                    traffic_v += v_lon
            o = out[n, t]
            o[ch[0]] = 1.0 if collision else 0.0
            for k in range(6):
                o[ch[1 + k]] = min(dist_g[k], cap)
            o[ch[7]] = min(ttc, tcap)
            o[ch[8]] = min(vru_path, cap)
            o[ch[9]] = min(static_path, cap)
            o[ch[10]] = min(vru_cross, cap)
            o[ch[11]] = vrus
            has_lead = lead < _INF32
            gap = min(lead, cap) if has_lead else cap
            lv = np.float64(lead_v) if has_lead else ev
            o[ch[12]] = gap
            o[ch[13]] = lv
            o[ch[14]] = lv - ev if has_lead else 0.0
            o[ch[15]] = lead_a if has_lead else 0.0
            o[ch[16]] = min(gap / max(ev, 0.1), tcap)
            o[ch[17]] = min(cut, cap)
            o[ch[18]] = min(trailing, cap)
            o[ch[19]] = min(lf, cap)
            o[ch[20]] = min(lr, cap)
            o[ch[21]] = min(rf, cap)
            o[ch[22]] = min(rr, cap)
            has = slower_key < _INF32
            o[ch[23]] = -slower_lon if has else -cap
            o[ch[24]] = ev - slower_v if has else 0.0
            o[ch[25]] = min(oncoming, cap)
            o[ch[26]] = min(cross_time, tcap)
            o[ch[27]] = near30
            o[ch[28]] = min(long_near, cap)
            o[ch[29]] = fast
            o[ch[30]] = traffic_v / traffic_n if traffic_n > 0 else ev


@njit(cache=True, nogil=True, inline="always")
def _ttc_of(lon, lat, v_lon, v_lat, ext_lon, ext_lat, ego_v, ego_v32):
    """Earliest τ ≥ 0 at which the boxes overlap when both keep their velocities (ego frame,
    headings fixed), ∞ if never; 0 if they already overlap. Overlap along one axis is
    |x + v τ| < e: an interval of τ; the boxes collide on the intersection of the two axes'
    intervals (exact for parallel boxes). ``ego_v`` is the ego's speed along its heading.

    Pairs that cannot overlap within TIME_CAP_S are skipped: along an axis whose gap |x| - e
    exceeds the distance the closing speed covers in the cap (float32, with 1 m to spare for
    its rounding), the interval starts after the cap or lies in the past.
    """
    e_lon = _HALF_LEN + ext_lon
    e_lat = _HALF_W + ext_lat
    if not abs(lon) - e_lon < _TIME_CAP32 * abs(v_lon - ego_v32) + _ONE:
        return np.inf
    if not abs(lat) - e_lat < _TIME_CAP32 * abs(v_lat) + _ONE:
        return np.inf
    v1 = np.float64(v_lon) - ego_v  # along lon in float64: relative to the float64 speed
    if abs(v1) < 1e-6:
        v1 = np.float64(_EPS_V)
    a1, b1 = (-e_lon - lon) / v1, (e_lon - lon) / v1
    v2 = v_lat
    if abs(v2) < _EPS_V:
        v2 = _EPS_V
    a2, b2 = (-e_lat - lat) / v2, (e_lat - lat) / v2
    start = max(max(min(a1, b1), np.float64(min(a2, b2))), 0.0)
    if start <= min(max(a1, b1), np.float64(max(a2, b2))):
        return start
    return np.inf


def _no_agents(p: Plans, out: np.ndarray) -> None:
    for name in (
        "dist_vehicle",
        "dist_pedestrian",
        "dist_bicycle",
        "dist_static",
        "dist_cone",
        "dist_construction",
        "lead_gap",
        "vru_in_path",
        "vru_on_crosswalk",
        "static_in_path",
        "cut_in",
        "trailing_gap",
        "left_front_gap",
        "left_rear_gap",
        "right_front_gap",
        "right_rear_gap",
        "oncoming_vehicle",
        "long_vehicle_near",
    ):
        _put(out, name, DIST_CAP_M)
    for name in ("ttc", "crossing_vehicle_time"):
        _put(out, name, TIME_CAP_S)
    _put(out, "time_headway", TIME_CAP_S)
    _put(out, "lead_speed", p.speed)
    _put(out, "lane_traffic_speed", p.speed)
    _put(out, "overtake_rel_pos", -DIST_CAP_M)
    for name in (
        "lead_rel_speed",
        "lead_accel",
        "overtake_rel_speed",
        "vehicles_near",
        "vrus_near",
        "fast_vehicle_speed",
        "collision",
    ):
        _put(out, name, 0.0)
