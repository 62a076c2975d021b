"""The numpy implementation of the ego-vs-agent channels that `features.signals._agent_kernel`
replaced (whole [A, N, T] arrays, one numpy call per operation): the oracle its tests
compare the compiled kernel with, value for value."""

from __future__ import annotations

import numpy as np

from common import fpnumpy as fnp
from features.catalogue import DIST_CAP_M, SIGNAL_INDEX, TIME_CAP_S
from features.signals import (
    CORRIDOR_MARGIN_M,
    EGO_HALF_LENGTH_M,
    EGO_WIDTH_M,
    Plans,
    Scene,
)


def _put(out: np.ndarray, name: str, value: np.ndarray) -> None:
    out[..., SIGNAL_INDEX[name]] = value


def _masked_min(values: np.ndarray, mask: np.ndarray, cap: float) -> np.ndarray:
    """min over agents (the leading axis) where ``mask`` (``cap`` when nothing / above cap)."""
    return np.minimum(np.where(mask, values, np.inf).min(0, initial=np.inf), cap)


def _at_first_min(key: np.ndarray, *values: np.ndarray) -> list[np.ndarray]:
    """``values`` [A, …] (broadcast to ``key``'s [A, N, T]) at the first agent minimising key,
    each [N, T]."""
    first = np.argmin(key, axis=0)  # [N, T]
    n, t = np.indices(first.shape, sparse=True)
    return [np.broadcast_to(v, key.shape)[first, n, t] for v in values]


def agent_signals(scene: Scene, p: Plans, ctx: dict, out: np.ndarray) -> None:
    g = scene._grouped_agents  # agent-major [A, 1, T], grouped by category
    rows = g.groups
    # relative geometry in float32 (positions are differenced in float64 first: UTM coordinates);
    # every array from here on is [A, N, T] unless noted, plan quantities are [N, T]
    f32 = np.float32
    c, s = ctx["cos"].astype(f32), ctx["sin"].astype(f32)  # [N, T]
    dx = (g.x - ctx["cx"]).astype(f32)
    dy = (g.y - ctx["cy"]).astype(f32)
    lon = dx * c + dy * s  # agent centre in the ego frame (from the footprint centre)
    lat = dy * c - dx * s
    cos_dh = g.cos * c + g.sin * s  # relative heading without trigonometry on [A, N, T]
    sin_dh = g.sin * c - g.cos * s
    cdh, sdh = np.abs(cos_dh), np.abs(sin_dh)
    hl, hw = g.half_length, g.half_width  # [A, 1, 1]
    ext_lon = hl * cdh + hw * sdh  # agent half-extent along the ego axes
    ext_lat = hl * sdh + hw * cdh
    # separating-axis distance of the two boxes (ego axes, then agent axes)
    abs_lon = np.abs(lon)
    sep = np.maximum(abs_lon - EGO_HALF_LENGTH_M - ext_lon, np.abs(lat) - EGO_WIDTH_M / 2 - ext_lat)
    e_ext_lon = EGO_HALF_LENGTH_M * cdh + EGO_WIDTH_M / 2 * sdh
    e_ext_lat = EGO_HALF_LENGTH_M * sdh + EGO_WIDTH_M / 2 * cdh
    np.maximum(sep, np.abs(lon * cos_dh + lat * sin_dh) - hl - e_ext_lon, out=sep)
    np.maximum(sep, np.abs(lat * cos_dh - lon * sin_dh) - hw - e_ext_lat, out=sep)
    valid = g.valid  # [A, 1, T]
    dist = np.where(valid, np.maximum(sep, 0.0), np.inf)
    _put(out, "collision", ((sep < 0.0) & valid).any(0))
    for name, group in (
        ("dist_vehicle", "vehicle"),
        ("dist_pedestrian", "pedestrian"),
        ("dist_bicycle", "bicycle"),
        ("dist_static", "static"),
        ("dist_cone", "cone"),
        ("dist_construction", "construction"),
    ):
        _put(out, name, np.minimum(dist[rows[group]].min(0, initial=np.inf), DIST_CAP_M))

    # the ego's path ahead: a corridor bent with the path curvature (lateral of the path at
    # distance lon ≈ κ·lon²/2)
    kappa = ctx["curvature"].astype(f32)  # [N, T]
    lat_path = lat - kappa * np.maximum(lon, 0.0) ** 2 / 2
    abs_lat_path = np.abs(lat_path)
    in_corr = (abs_lat_path < EGO_WIDTH_M / 2 + CORRIDOR_MARGIN_M + ext_lat) & valid
    gap_ahead = lon - EGO_HALF_LENGTH_M - ext_lon  # from the front bumper
    ahead = in_corr & (gap_ahead > -EGO_HALF_LENGTH_M)
    gap0 = np.maximum(gap_ahead, 0.0)
    v_lon = g.vx * c + g.vy * s  # agent velocity, ego frame
    v_lat = g.vy * c - g.vx * s
    ego_v = p.speed  # [N, T] float64
    _put(out, "ttc", _ttc(lon, lat, v_lon, v_lat, ext_lon, ext_lat, valid, ego_v))
    vru, st, ped = rows["vru"], rows["static"], rows["pedestrian"]
    _put(out, "vru_in_path", _masked_min(gap0[vru], ahead[vru], DIST_CAP_M))
    _put(out, "static_in_path", _masked_min(gap0[st], ahead[st], DIST_CAP_M))
    _put(out, "vru_on_crosswalk", _masked_min(dist[ped], g.on_crosswalk[ped], DIST_CAP_M))
    vru_near = fnp.hypot(dx[vru], dy[vru]).astype(f32) < 20.0
    _put(out, "vrus_near", (vru_near & valid[vru]).sum(0))

    # ---- vehicles only from here: their rows (views)
    v = rows["vehicle"]
    lon, lat, abs_lon = lon[v], lat[v], abs_lon[v]
    lat_path, abs_lat_path = lat_path[v], abs_lat_path[v]
    cos_dh, sin_dh, ext_lon, valid_v = cos_dh[v], sin_dh[v], ext_lon[v], valid[v]
    in_corr, ahead, gap_ahead, gap0 = in_corr[v], ahead[v], gap_ahead[v], gap0[v]
    v_lon, v_lat, dist = v_lon[v], v_lat[v], dist[v]
    speed = g.speed[v]  # [Av, 1, T]
    same_dir = cos_dh > 0.5  # moving roughly our way (not oncoming, not crossing)
    in_front = lon > 0  # centre ahead of the footprint centre
    lead_gap = np.where(ahead & same_dir, gap0, np.inf)
    if len(lead_gap):
        gap = lead_gap.min(0)
        has_lead = np.isfinite(gap)
        lead_v, lead_a = _at_first_min(lead_gap, v_lon, g.accel[v])
    else:
        gap = np.full(p.shape, np.inf)
        has_lead = np.zeros(p.shape, bool)
        lead_v = lead_a = np.zeros(p.shape)
    gap = np.where(has_lead, np.minimum(gap, DIST_CAP_M), DIST_CAP_M)
    lead_v = np.where(has_lead, lead_v, p.speed)
    _put(out, "lead_gap", gap)
    _put(out, "lead_speed", lead_v)
    _put(out, "lead_rel_speed", np.where(has_lead, lead_v - p.speed, 0.0))
    _put(out, "lead_accel", np.where(has_lead, lead_a, 0.0))
    _put(out, "time_headway", np.minimum(gap / np.maximum(p.speed, 0.1), TIME_CAP_S))

    # vehicles moving into the corridor ahead (cut-in), the one behind, adjacent lanes
    toward = -np.sign(lat_path) * v_lat > 0.3
    w = ctx["lane_width"].astype(f32)  # [N, T]
    near_lane = abs_lat_path < EGO_WIDTH_M / 2 + CORRIDOR_MARGIN_M + w + 1.0
    cut = valid_v & toward & near_lane & ~in_corr & (gap_ahead > 0) & (gap_ahead < 40.0)
    _put(out, "cut_in", _masked_min(gap_ahead, cut, DIST_CAP_M))
    rear = np.maximum(-lon - EGO_HALF_LENGTH_M - ext_lon, 0.0)
    _put(out, "trailing_gap", _masked_min(rear, in_corr & same_dir & (lon < 0), DIST_CAP_M))
    band = valid_v & same_dir & (abs_lat_path > w * 0.5) & (abs_lat_path < w * 1.5)
    left_band, right_band = band & (lat_path > 0), band & (lat_path < 0)
    front, behind = gap0, lon <= 0
    _put(out, "left_front_gap", _masked_min(front, left_band & in_front, DIST_CAP_M))
    _put(out, "left_rear_gap", _masked_min(rear, left_band & behind, DIST_CAP_M))
    _put(out, "right_front_gap", _masked_min(front, right_band & in_front, DIST_CAP_M))
    _put(out, "right_rear_gap", _masked_min(rear, right_band & behind, DIST_CAP_M))
    slower = band & (v_lon < ego_v - 0.5) & (abs_lon < 30.0)
    if len(slower):
        has = slower.any(0)
        pick_lon, pick_v = _at_first_min(np.where(slower, abs_lon, np.inf), lon, v_lon)
        rel_pos, rel_v = -pick_lon, p.speed - pick_v
    else:
        has, rel_pos, rel_v = np.zeros(p.shape, bool), np.zeros(p.shape), np.zeros(p.shape)
    _put(out, "overtake_rel_pos", np.where(has, rel_pos, -DIST_CAP_M))
    _put(out, "overtake_rel_speed", np.where(has, rel_v, 0.0))
    centre_dist = fnp.hypot(lon, lat).astype(f32)
    oncoming = valid_v & (cos_dh < -0.85) & in_front & (speed > 0.5)
    _put(out, "oncoming_vehicle", _masked_min(centre_dist, oncoming, DIST_CAP_M))
    crossing = valid_v & (np.abs(sin_dh) > 0.6) & in_front & (lon < 60) & toward
    cross_t = abs_lat_path / np.maximum(np.abs(v_lat), 1e-3)
    _put(out, "crossing_vehicle_time", _masked_min(cross_t, crossing, TIME_CAP_S))
    near30 = (centre_dist < 30.0) & valid_v
    _put(out, "vehicles_near", near30.sum(0))
    long = g.half_length[v, 0, 0] * 2 > 8.0  # [Av]
    _put(out, "long_vehicle_near", np.minimum(dist[long].min(0, initial=np.inf), DIST_CAP_M))
    # speeds are ≥ 0, so 0 stands for "no vehicle near"
    _put(out, "fast_vehicle_speed", np.where(near30, speed, 0.0).max(0, initial=0.0))
    lane_traffic = ahead & same_dir & (gap_ahead < 50.0)
    cnt = lane_traffic.sum(0)
    total_v = np.where(lane_traffic, v_lon, 0.0).sum(0)
    _put(out, "lane_traffic_speed", np.where(cnt > 0, total_v / np.maximum(cnt, 1), p.speed))


def _ttc(
    lon: np.ndarray,
    lat: np.ndarray,
    v_lon: np.ndarray,
    v_lat: np.ndarray,
    ext_lon: np.ndarray,
    ext_lat: np.ndarray,
    valid: np.ndarray,
    ego_v: np.ndarray,
) -> np.ndarray:
    """Earliest τ ≥ 0 at which the boxes overlap when both keep their velocities (ego frame,
    headings fixed), min over agents, capped at TIME_CAP_S: [N, T] from [A, N, T] agent
    quantities (agent velocities absolute; ``ego_v`` [N, T] the ego's speed along its
    heading). Agents already overlapping give 0.

    Overlap along one axis is |x + v τ| < e: an interval of τ; the boxes collide on the
    intersection of the two axes' intervals (exact for parallel boxes).

    Only triples that can overlap within the cap are solved: along an axis whose gap
    |x| - e exceeds the distance the closing speed |v| covers in TIME_CAP_S, the interval
    starts after the cap or lies in the past. The test runs in float32 with 1 m to spare
    for its rounding, so every triple it drops would only have given a value ≥ the cap.
    """
    e_lon = EGO_HALF_LENGTH_M + ext_lon  # [A, N, T]
    e_lat = EGO_WIDTH_M / 2 + ext_lat
    v_rel = v_lon - ego_v.astype(np.float32)
    soon = (np.abs(lon) - e_lon < TIME_CAP_S * np.abs(v_rel) + 1.0) & valid
    soon &= np.abs(lat) - e_lat < TIME_CAP_S * np.abs(v_lat) + 1.0
    k = np.flatnonzero(soon)  # [M] flat (agent, plan, step) indices
    nt = k % ego_v.size  # flat (plan, step) of each
    # the interval along lon in float64: relative to the ego's float64 speed
    lo1, hi1 = _overlap_interval(
        lon.ravel()[k], v_lon.ravel()[k] - ego_v.ravel()[nt], e_lon.ravel()[k]
    )
    lo2, hi2 = _overlap_interval(lat.ravel()[k], v_lat.ravel()[k], e_lat.ravel()[k])
    start = np.maximum(np.maximum(lo1, lo2), 0.0)  # [M]
    hit = start <= np.minimum(hi1, hi2)
    ttc = np.full(ego_v.size, np.inf)
    np.minimum.at(ttc, nt[hit], start[hit])
    return np.minimum(ttc, TIME_CAP_S).reshape(ego_v.shape)


def _overlap_interval(x: np.ndarray, v: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """τ-interval where |x + v·τ| < e. A (near-)zero v becomes 1e-6: the interval is then
    (−huge, +huge) when |x| < e and lies ~1e6 s away (never within the cap) otherwise."""
    v = np.where(np.abs(v) < 1e-6, np.float32(1e-6), v)
    t1, t2 = (-e - x) / v, (e - x) / v
    return np.minimum(t1, t2), np.maximum(t1, t2)
