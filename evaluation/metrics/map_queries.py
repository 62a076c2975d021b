"""What the metrics ask of the map: per-step arrays of the ego from `features.geometry.MapIndex`
(corners outside the drivable area, lane progress, speed limits, lanes and intersections)."""

from __future__ import annotations

import math

import numpy as np
import shapely

from evaluation.metrics.ego import EgoTrajectory
from features.geometry import CORRIDOR_TOLERANCE_M, MapIndex


def _lane_nodes(index: MapIndex, xy: np.ndarray, heading: np.ndarray) -> tuple[np.ndarray, ...]:
    """(node, s) [P] of the lane or connector whose corridor holds each point, node -1 off
    lanes (`MapIndex.locate`, kept only inside the corridor)."""
    fix = index.locate(xy, heading)
    node = np.maximum(fix.node, 0)
    inside = (fix.node >= 0) & (np.abs(fix.lateral)
                                <= index.width_m[node] / 2 + CORRIDOR_TOLERANCE_M)
    return np.where(inside, fix.node, -1), np.where(inside, fix.s, np.nan)


def corners_outside_drivable_m(index: MapIndex, ego: EgoTrajectory) -> np.ndarray:
    """m [T]: how far the farthest footprint corner lies outside the drivable area (0 inside).

    nuPlan also forgives a corner within the threshold of the ego centre's lane polygon; the
    lanes lie inside the drivable area, so the drivable area alone decides here.
    """
    corners = ego.corners_xy.reshape(-1, 2)
    inside_m = index.signed_distance("drivable", corners).reshape(-1, 4)
    return np.maximum(-inside_m, 0.0).max(axis=1)


def lane_progress_m(index: MapIndex, ego: EgoTrajectory) -> np.ndarray:
    """m [T]: each step's progress of the ego centre along its lane's baseline, as the devkit's
    driving_direction_compliance counts it (steps off lanes are skipped; entering a lane and
    the step after it count 0)."""
    node, s = _lane_nodes(index, ego.centre_xy, ego.heading)
    out = np.zeros(ego.num_steps)
    on = np.flatnonzero(node >= 0)
    if len(on) < 2:
        return out
    n, s_on = node[on], s[on]
    entry = np.r_[on[0] != 0, n[1:] != n[:-1]]  # steps that (re)set the lane's start distance
    counts = ~entry[1:] & ~entry[:-1] & (s_on[1:] != 0)
    out[on[1:]] = np.where(counts, s_on[1:] - s_on[:-1], 0.0)
    return out


def speed_limits_mps(index: MapIndex, ego: EgoTrajectory) -> np.ndarray:
    """m/s [T]: the speed limit at the ego centre, NaN off lanes or unknown. On a connector it
    is the highest limit of the lanes it joins, known only if all of theirs are (as nuPlan)."""
    node, _ = _lane_nodes(index, ego.centre_xy, ego.heading)
    limits = np.full(ego.num_steps, np.nan)
    for n in np.unique(node[node >= 0]):  # the few distinct nodes of a scenario
        if index.is_connector[n]:
            m = index.map
            edges = np.r_[m.successor_nodes(int(n)), m.predecessor_nodes(int(n))]
            values = index.speed_limit_mps[edges]
            ok = len(values) and np.isfinite(values).all() and (values != 0).all()
            limit = float(values.max()) if ok else math.nan
        else:
            limit = float(index.speed_limit_mps[n])
        limits[node == n] = limit
    return limits


def ego_in_multiple_lanes_or_off_lanes(index: MapIndex, ego: EgoTrajectory) -> np.ndarray:
    """bool [T]: the footprint's corners are not all in one lane/connector or in connected ones
    (the complement of the devkit's ``timestamps_in_common_or_connected_route_objs``).

    Each corner's objects are the lanes whose polygon holds it, else the connectors that do
    (the devkit's ``get_current_route_objects``; its carry-over of candidates between steps is
    left out). Connected: a rear corner's object or its successor holds the other rear corner,
    and each front corner is in the same or a following object of the opposite rear corner.
    """
    m = index.map
    corners = ego.corners_xy.reshape(-1, 2)
    point, node = m.node_tree.query(shapely.points(corners), predicate="intersects")
    lane_hit = ~index.is_connector[node]
    has_lane = np.zeros(len(corners), bool)
    has_lane[point[lane_hit]] = True
    keep = lane_hit | ~has_lane[point]  # lanes if any, else connectors
    point, node = point[keep], node[keep]
    out = np.ones(ego.num_steps, bool)
    if len(point) == 0:
        return out
    step = point // 4
    # common object: some node holds all four corners (the usual case, vectorised)
    pairs = np.unique(np.column_stack([step, node, point % 4]), axis=0)
    step_node, corners_in = np.unique(pairs[:, :2], axis=0, return_counts=True)
    out[step_node[corners_in == 4, 0]] = False
    # connected objects: set logic on the few remaining steps with every corner in some lane
    in_lane = np.bincount(np.unique(point), minlength=len(corners)).reshape(-1, 4).all(axis=1)
    for t in np.flatnonzero(out & in_lane):
        fl, rl, rr, fr = ({int(n) for n in node[point == 4 * t + c]} for c in range(4))
        out_rr = rr | {int(k) for n in rr for k in m.successor_nodes(n)}
        out_rl = rl | {int(k) for n in rl for k in m.successor_nodes(n)}
        if not (rl & out_rr) | (rr & out_rl):
            continue
        in_fl = fl | {int(k) for n in fl for k in m.predecessor_nodes(n)}
        in_fr = fr | {int(k) for n in fr for k in m.predecessor_nodes(n)}
        out[t] = not ((in_fl & out_rr) & (in_fr & out_rl))
    return out


def ego_in_intersection(index: MapIndex, ego: EgoTrajectory) -> np.ndarray:
    """bool [T]: the rear axle lies in an intersection polygon."""
    xy = np.column_stack([ego.x, ego.y])
    return index.signed_distance("intersections", xy, cap=1.0) > 0
