"""Array helpers of the map index: point–segment distances, polygon rings, samples along
segments, grouped running sums and maxima, run starts, angle wrapping, small map look-ups."""

from __future__ import annotations

import numpy as np
import shapely

from common import fpnumpy as fnp
from etl.nuplan.maps import NuPlanMap


def _seg_dist(px: np.ndarray, py: np.ndarray, a: np.ndarray, d: np.ndarray, inv: np.ndarray
              ) -> np.ndarray:
    """Distances [n] from points (px, py) to segments a + t·d, row by row."""
    wx, wy = px - a[:, 0], py - a[:, 1]
    t = np.clip((wx * d[:, 0] + wy * d[:, 1]) * inv, 0.0, 1.0)
    wx, wy = wx - t * d[:, 0], wy - t * d[:, 1]
    return np.sqrt(wx * wx + wy * wy)


def _seg_box_dist(a: np.ndarray, d: np.ndarray, inv: np.ndarray, x0: np.ndarray,
                  y0: np.ndarray, size: float) -> np.ndarray:
    """Distances [n] from segments a + t·d to boxes [x0, x0 + size] × [y0, y0 + size]."""
    x1, y1 = x0 + size, y0 + size
    t0, t1 = np.zeros(len(a)), np.ones(len(a))  # Liang–Barsky: does it meet the box?
    hit = np.ones(len(a), dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for pk, qk in ((-d[:, 0], a[:, 0] - x0), (d[:, 0], x1 - a[:, 0]),
                       (-d[:, 1], a[:, 1] - y0), (d[:, 1], y1 - a[:, 1])):
            r = qk / pk
            hit &= ~((pk == 0) & (qk < 0))
            t0 = np.where(pk < 0, np.maximum(t0, r), t0)
            t1 = np.where(pk > 0, np.minimum(t1, r), t1)
    hit &= t0 <= t1
    best = np.full(len(a), np.inf)
    for e in (a, a + d):  # endpoints to the box
        ex = np.maximum(np.maximum(x0 - e[:, 0], e[:, 0] - x1), 0.0)
        ey = np.maximum(np.maximum(y0 - e[:, 1], e[:, 1] - y1), 0.0)
        best = np.minimum(best, np.sqrt(ex * ex + ey * ey))
    for cx, cy in ((x0, y0), (x1, y0), (x0, y1), (x1, y1)):  # corners to the segment
        best = np.minimum(best, _seg_dist(cx, cy, a, d, inv))
    return np.where(hit, 0.0, best)


def _ring_segments(polygon: shapely.Geometry, origin: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Segments (a, b) [M, 2] of a polygon's oriented rings (local frame), and the inward
    vertex normals at a and b (the sum of the unit left normals of the two edges there)."""
    parts = shapely.get_parts(polygon)
    rings = shapely.get_rings(parts[~shapely.is_empty(parts)])
    xy, ring = shapely.get_coordinates(rings, return_index=True)
    if len(xy) == 0:
        empty = np.zeros((0, 2))
        return empty, empty, empty, empty
    xy = xy - origin
    closing = np.r_[ring[1:] != ring[:-1], True]  # each ring repeats its first vertex
    repeat = np.r_[False, (ring[1:] == ring[:-1]) & (xy[1:] == xy[:-1]).all(axis=1)]
    xy, ring = xy[~closing & ~repeat], ring[~closing & ~repeat]
    start = _run_starts(ring)
    size = np.repeat(np.diff(np.r_[start, len(ring)]), np.diff(np.r_[start, len(ring)]))
    first = np.repeat(start, np.diff(np.r_[start, len(ring)]))
    pos = np.arange(len(xy)) - first
    nxt, prv = first + (pos + 1) % size, first + (pos - 1) % size
    d = xy[nxt] - xy
    length = np.sqrt((d * d).sum(axis=1))
    normal = np.column_stack([-d[:, 1], d[:, 0]]) / np.where(length > 0, length, 1.0)[:, None]
    vertex_normal = normal + normal[prv]  # at vertex i: edges i - 1 and i
    ok = length > 0
    return xy[ok], xy[nxt][ok], vertex_normal[ok], vertex_normal[nxt][ok]


def _densify(a: np.ndarray, b: np.ndarray, spacing: float) -> np.ndarray:
    """Points along segments, at most `spacing` apart, ends included."""
    length = np.sqrt(((b - a) ** 2).sum(axis=1))
    pieces = np.maximum(np.ceil(length / spacing).astype(np.int64), 1)
    seg = np.repeat(np.arange(len(a)), pieces + 1)
    k = np.arange(len(seg)) - np.repeat(np.cumsum(pieces + 1) - pieces - 1, pieces + 1)
    return a[seg] + (k / pieces[seg])[:, None] * (b - a)[seg]


def _inverse_square_length(d: np.ndarray) -> np.ndarray:
    sq = (d * d).sum(axis=1)
    return np.divide(1.0, sq, out=np.zeros_like(sq), where=sq > 0)


def _curvature(heading: np.ndarray, s: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Signed curvature [S] in 1/m of a node's samples from their headings: central
    differences inside a node, one-sided at its ends."""
    out = np.zeros(len(heading))
    if len(heading) < 2:
        return out
    count = np.diff(start)
    i = np.arange(len(heading))
    i0 = np.maximum(i - 1, np.repeat(start[:-1], count))
    i1 = np.minimum(i + 1, np.repeat(start[1:] - 1, count))
    ds = s[i1] - s[i0]
    return np.divide(_wrap(heading[i1] - heading[i0]), ds, out=out, where=ds > 0)


def _grouped_cumsum(values: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Cumulative sums restarting at each start of a group (groups are contiguous)."""
    total = np.cumsum(values)
    return total - np.repeat(np.r_[0.0, total][start[:-1]], np.diff(start))


def _grouped_cummax(values: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Running maxima of non-negative values restarting at each start of a group."""
    count = np.diff(start)
    lift = np.repeat(np.arange(len(count)), count) * (float(values.max(initial=0.0)) + 1.0)
    return np.maximum.accumulate(values + lift) - lift


def _run_starts(*keys: np.ndarray) -> np.ndarray:
    """Indices where any of the (sorted) key arrays changes value, 0 included."""
    if len(keys[0]) == 0:
        return np.zeros(0, dtype=np.int64)
    change = np.zeros(len(keys[0]), dtype=bool)
    change[0] = True
    for key in keys:
        change[1:] |= key[1:] != key[:-1]
    return np.flatnonzero(change)


def _first_per_node(node: np.ndarray, s0: np.ndarray, n: int) -> np.ndarray:
    """int64[n]: each node's event with the smallest s0, -1 where none."""
    out = np.full(n, -1, dtype=np.int64)
    if len(node):
        order = np.lexsort((s0, node))
        unique, first = np.unique(node[order], return_index=True)
        out[unique] = order[first]
    return out

def _straightest(successors: np.ndarray, turn_angle: np.ndarray) -> int:
    """The successor with the smallest |turn angle| (the lowest node on ties), -1 for none."""
    if len(successors) == 0:
        return -1
    return int(successors[np.lexsort((successors, np.abs(turn_angle[successors])))[0]])


def _long_axis(polygons: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Direction [K] (rad) of the longer side of each polygon's minimum rotated rectangle, and
    whether that side is at least 1.5 × the shorter one."""
    xy, index = shapely.get_coordinates(shapely.oriented_envelope(polygons), return_index=True)
    first = np.searchsorted(index, np.arange(len(polygons)))
    ok = np.bincount(index, minlength=len(polygons)) >= 3  # not a degenerate rectangle
    i = np.where(ok, first, 0)
    c0, c1, c2 = (xy[np.minimum(i + k, max(len(xy) - 1, 0))] for k in range(3))
    e1, e2 = np.where(ok[:, None], c1 - c0, 0.0), np.where(ok[:, None], c2 - c1, 0.0)
    l1, l2 = np.sqrt((e1 * e1).sum(axis=1)), np.sqrt((e2 * e2).sum(axis=1))
    axis = np.where(l1 >= l2, fnp.arctan2(e1[:, 1], e1[:, 0]), fnp.arctan2(e2[:, 1], e2[:, 0]))
    return axis, ok & (np.maximum(l1, l2) >= 1.5 * np.minimum(l1, l2))


def _rows_of(keys: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Row of each query value in `keys` (all present)."""
    order = np.argsort(keys, kind="stable")
    return order[np.searchsorted(keys, query, sorter=order)]


def _total_bounds(m: NuPlanMap) -> np.ndarray:
    """[xmin, ymin, xmax, ymax] of every layer's geometry."""
    boxes = np.array([shapely.total_bounds(layer.geometry) for layer in m.layers.values()
                      if len(layer.geometry)]).reshape(-1, 4)
    boxes = boxes[np.isfinite(boxes).all(axis=1)]
    if len(boxes) == 0:
        return np.array([0.0, 0.0, 1.0, 1.0])
    return np.r_[boxes[:, :2].min(axis=0), boxes[:, 2:].max(axis=0)]


def _nodes_and_s(node: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """node int64[P] (-1 where s is not finite) and s float64[P] broadcast to it."""
    node = np.asarray(node, dtype=np.int64).reshape(-1)
    s = np.broadcast_to(np.asarray(s, dtype=np.float64), node.shape)
    finite = np.isfinite(s)
    return np.where(finite, node, -1), np.where(finite, s, 0.0)


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-π, π)."""
    return (angle + np.pi) % (2 * np.pi) - np.pi
