"""Ego-vs-map channels: drivable margin, the lane (offset, heading error, width, speed limit),
regions the footprint is in, distances ahead along the lanes, the next connector's light and
turn, neighbour lanes, the route; and the lateral displacement from the start lane.

Map queries go through `features.geometry.MapIndex` (precomputed once per map).
"""

from __future__ import annotations

import numpy as np
import shapely

from features.catalogue import DIST_CAP_M, MARGIN_CAP_M, REGION_CAP_M
from features.geometry import MapIndex
from features.signals.ego import EGO_FRONT_M, FOOTPRINT_HALF_DIAGONAL_M, _footprint_corners
from features.signals.scene import LIGHT_CODES, Plans, Scene, _put

DEFAULT_LANE_WIDTH_M = 3.5


def _map_signals(scene: Scene, p: Plans, ctx: dict, out: np.ndarray) -> None:
    idx = scene.index
    n, t = p.shape
    xy = np.stack([p.x.ravel(), p.y.ravel()], -1)
    fix = idx.locate(xy, p.heading.ravel())
    node = fix.node.reshape(n, t)
    on_lane = node >= 0
    safe = np.where(on_lane, node, 0)
    s_on = fix.s.reshape(n, t)
    lateral = np.where(on_lane, fix.lateral.reshape(n, t), 0.0)
    ctx.update(node=node, lane_s=s_on, lateral=lateral)

    corners = _footprint_corners(p.x, p.y, ctx["cos"], ctx["sin"]).reshape(-1, 2)
    margin = idx.signed_distance("drivable", corners, cap=MARGIN_CAP_M).reshape(n, t, 4).min(-1)
    _put(out, "drivable_margin", margin)
    _put(out, "lane_offset", lateral)
    _put(out, "heading_error", np.where(on_lane, fix.heading_error.reshape(n, t), 0.0))
    width = np.where(on_lane, idx.width_m[safe], DEFAULT_LANE_WIDTH_M)
    width = np.where(np.isfinite(width), width, DEFAULT_LANE_WIDTH_M)
    ctx["lane_width"] = width
    _put(out, "lane_width", width)
    limit = np.where(on_lane, idx.speed_limit_mps[safe], np.nan)
    limit = np.where(np.isfinite(limit), limit, 30.0)
    _put(out, "speed_limit", limit)
    _put(out, "speed_over_limit", p.speed - limit)

    # region signed distances of the footprint: the largest over its corners and centre (+ if
    # any part is in). The centre is queried first; corners only where the footprint can reach
    # the region (|d_centre| < the footprint's half-diagonal): far away, the corners cannot
    # change the sign and their maximum lies within that margin of the centre's value.
    centre = np.stack([ctx["cx"], ctx["cy"]], -1).reshape(-1, 2)
    corner_pts = corners.reshape(-1, 4, 2)
    for name, region in (
        ("in_intersection", "intersections"),
        ("in_crosswalk", "crosswalks"),
        ("in_carpark", "carpark_areas"),
    ):
        # The grid is built on first use (seconds), so until it exists it is only queried,
        # and built, for points that can be within the cap of a feature's bounding box. Once
        # it exists all points are: the others come out as -cap there too, and the grid's
        # cell lookup costs less than the box test.
        if idx.has_region_grid(region):
            d = idx.signed_distance(region, centre, cap=REGION_CAP_M)
        else:
            d = np.full(len(centre), -REGION_CAP_M)
            reach = np.flatnonzero(
                _near_boxes(idx, region, centre, REGION_CAP_M + FOOTPRINT_HALF_DIAGONAL_M)
            )
            if len(reach):
                d[reach] = idx.signed_distance(region, centre[reach], cap=REGION_CAP_M)
        near = np.flatnonzero(np.abs(d) < FOOTPRINT_HALF_DIAGONAL_M + 0.5)
        if len(near):
            dc = idx.signed_distance(region, corner_pts[near].reshape(-1, 2), cap=REGION_CAP_M)
            d[near] = np.maximum(d[near], dc.reshape(-1, 4).max(-1))
        _put(out, name, d.reshape(n, t))

    flat_node, flat_s = fix.node, fix.s
    ahead = {
        what: np.where(flat_node >= 0, idx.dist_ahead(what, flat_node, flat_s), DIST_CAP_M)
        for what in ("intersection", "crosswalk", "stop_line")
    }
    _put(out, "intersection_ahead", ahead["intersection"].reshape(n, t))
    _put(out, "crosswalk_ahead", ahead["crosswalk"].reshape(n, t))
    stop = np.clip(ahead["stop_line"].reshape(n, t) - EGO_FRONT_M, 0.0, DIST_CAP_M)
    stop = np.where(ahead["stop_line"].reshape(n, t) >= DIST_CAP_M, DIST_CAP_M, stop)
    _put(out, "stop_line_ahead", stop)

    # the connector the plan takes next: the next connector it actually drives on within the
    # horizon, else the one its current lane leads into
    conn = np.where(on_lane & idx.is_connector[safe], node, -1)
    nxt = _next_nonneg(conn)
    default = np.where(on_lane, idx.next_connector(safe.ravel()).reshape(n, t), -1)
    nxt = np.where(nxt >= 0, nxt, default)
    steps = np.broadcast_to(np.arange(t), (n, t))
    status = scene.light_status(steps.ravel(), nxt.ravel()).reshape(n, t)
    _put(out, "light_red", (status == LIGHT_CODES["red"]).astype(np.float32))
    _put(out, "light_yellow", (status == LIGHT_CODES["yellow"]).astype(np.float32))
    _put(out, "light_green", (status == LIGHT_CODES["green"]).astype(np.float32))
    kind = np.where(on_lane, idx.stop_line_kind[safe], 0)
    _put(out, "stop_sign_ahead", ((kind == 2) & (stop < DIST_CAP_M)).astype(np.float32))
    curv = np.where(fix.sample >= 0, idx.curvature_ahead(np.maximum(fix.sample, 0)), 0.0)
    _put(out, "lane_curvature_ahead", curv.reshape(n, t))
    _put(out, "left_lane", (on_lane & idx.has_left[safe]).astype(np.float32))
    _put(out, "right_lane", (on_lane & idx.has_right[safe]).astype(np.float32))
    if scene.route_mask is not None:
        on_route = on_lane & scene.route_mask[safe]
        to_end = idx.route_dist_to_end(scene.route_mask, flat_node, flat_s).reshape(n, t)
        to_end = np.where(np.isfinite(to_end), to_end, DIST_CAP_M)  # NaN off the route
    else:
        on_route = on_lane
        to_end = np.full((n, t), DIST_CAP_M)
    _put(out, "on_route", on_route.astype(np.float32))
    _put(out, "route_end_ahead", to_end)
    turn = np.where(nxt >= 0, idx.turn[np.maximum(nxt, 0)], 0)
    _put(out, "route_turn", turn)
    _put(out, "lateral_from_start_lane", lateral_from_start(idx, node, lateral, width))


def _near_boxes(idx: MapIndex, region: str, xy: np.ndarray, margin: float) -> np.ndarray:
    """bool [P]: the point lies within ``margin`` of some feature's bounding box of the layer."""
    cache = idx.__dict__.setdefault("_feature_boxes", {})
    if region not in cache:
        geoms = idx.map.layer(region).geometry
        cache[region] = shapely.bounds(geoms).reshape(-1, 4) if len(geoms) else np.zeros((0, 4))
    boxes = cache[region]  # [F, 4] xmin, ymin, xmax, ymax
    if len(boxes) == 0:
        return np.zeros(len(xy), bool)
    x, y = xy[:, :1], xy[:, 1:2]
    return (
        (x > boxes[:, 0] - margin)
        & (x < boxes[:, 2] + margin)
        & (y > boxes[:, 1] - margin)
        & (y < boxes[:, 3] + margin)
    ).any(-1)


def _next_nonneg(a: np.ndarray) -> np.ndarray:
    """out[n, t] = the first a[n, t'] ≥ 0 with t' ≥ t (else -1): a backward fill along T."""
    n, t = a.shape
    pos = np.where(a >= 0, np.arange(t), t)
    nxt = np.minimum.accumulate(pos[:, ::-1], axis=1)[:, ::-1]
    padded = np.concatenate([a, np.full((n, 1), -1)], axis=1)
    return padded[np.arange(n)[:, None], nxt]


def lateral_from_start(
    idx: MapIndex, node: np.ndarray, lateral: np.ndarray, width: np.ndarray
) -> np.ndarray:
    """Lateral displacement from the centre line of the lane at step 0 (+ left), [N, T].

    Being in the left (right) neighbour of the start lane counts one lane width to the left
    (right); other lanes (after an intersection) continue the lateral offset.
    """
    start = node[:, :1]
    left_of_start = np.where(start >= 0, idx.left_node[np.maximum(start, 0)], -2)
    right_of_start = np.where(start >= 0, idx.right_node[np.maximum(start, 0)], -2)
    shift = np.where(node == left_of_start, width, np.where(node == right_of_start, -width, 0.0))
    return lateral + shift - lateral[:, :1]
