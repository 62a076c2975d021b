"""A precomputed, vectorised index over one nuPlan map: the map side of per-step signals.

`MapIndex.of(nuplan_map)` is built once per `etl.nuplan_map.NuPlanMap` object and cached
while that object lives. Its queries are plain numpy over many points at once, with no shapely
call per point. The signal code calls them for 15 candidate plans × 80 steps × 4 footprint
corners at a time, and the ETL calls them for whole logs.

Conventions, as in `etl.nuplan_map`:

* Points ``xy`` are float64 ``[P, 2]`` in the map's projected CRS, in metres.
* Angles are in radians, counter-clockwise. Lateral offsets are positive to the left.
* A *node* is a `NuPlanMap` lane-graph node: the lanes ``0 … L-1``, then the connectors.
  ``s`` is the arc length in metres from the start of a node's baseline.
* Per-point results are arrays ``[P]``. ``node == -1`` means "no lane". Float queries answer
  NaN for such points, integer queries answer -1.

How it works:

* **Nearest segment on a grid.** Region boundaries and node baselines are cut into straight
  segments. A uniform grid lists for each cell every segment that can be the nearest one for
  some point of the cell, within a search radius (see `_candidates`). "Nearest" means of the
  whole region, or of one node for baselines. A query gathers its cell's list, stored as padded
  rows in tiers of similar length, and computes point–segment distances for all points at once.
* **Signed distance.** Distances are exact to float64 rounding. The sign comes from a per-cell
  side computed once at build time with `shapely.contains_xy`. In cells that the boundary
  crosses, the sign comes from the nearest segment instead. The rings are oriented, so the
  inside is on a segment's left. At a vertex, the sign uses the sum of the two edge normals.
* **Lane association.** `locate` works like `NuPlanMap.lanes_at`. A node's corridor
  (``|offset| ≤ width / 2``, flat ends) stands in for its polygon. Among the nodes whose
  corridor holds the point, `locate` picks the one with the least
  ``distance + HEADING_WEIGHT_M_PER_RAD × |heading error|``. It then gives the point's frame
  as `NuPlanMap.project_to_baseline` does.
* **Along the lanes.** "Ahead" follows one successor per node: the straightest one, or a route
  successor when a route mask is given. Per-node tables hold the distance from each node's start
  to the first event downstream, for each successor choice. A query therefore costs O(1) per
  point.
"""

from __future__ import annotations

import logging
import time
import weakref
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely
from numba import njit
from scipy.spatial import cKDTree

from etl.nuplan.maps import HEADING_STEP_M, NuPlanMap, Region
from etl.nuplan.schema import STOP_POLYGON_TYPES, TURN_TYPES
from features.catalogue import DIST_CAP_M, SIGNALS

log = logging.getLogger(__name__)

_CAPS = {s.name: s.cap for s in SIGNALS}
#: Signed-distance caps [m] that region grids are built for (the catalogue's channel caps);
#: a query may ask for any cap up to its region's.
REGION_CAPS_M: dict[str, float] = {
    "drivable": _CAPS["drivable_margin"], "intersections": _CAPS["in_intersection"],
    "crosswalks": _CAPS["in_crosswalk"], "carpark_areas": _CAPS["in_carpark"]}
DEFAULT_REGION_CAP_M = 5.0  # other polygon layers, e.g. "walkways"
LOCATE_RADIUS_M = 6.0  # a point farther than this from every baseline has no lane
HEADING_WEIGHT_M_PER_RAD = 5.0  # as NuPlanMap.lanes_at
CORRIDOR_TOLERANCE_M = 0.01  # a corridor holds points up to width / 2 + this from its baseline
LANE_CELL_M = 1.0  # cell of the lane grid
SAMPLE_SPACING_M = 1.0  # baseline samples (curvature, LaneFix.sample) are at most this apart
TURN_THRESHOLD_RAD = np.radians(30.0)  # a connector turning more than this is a turn
STOP_LINE_MIN_CROSSING_RAD = np.radians(30.0)  # baselines must cross elongated stop lines
STOP_KINDS = {"none": 0, "traffic_light": 1, "stop_sign": 2, "other": 3}
AHEAD = ("stop_line", "intersection", "crosswalk", "route_end")  # what dist_ahead measures

_LUT_STEP_M = 0.5  # arc-length lookup table of the baselines
_REFINE = 5  # candidate lists are refined on a 5 × 5 lattice of samples per cell …
_REGION_REFINE = 9  # … 9 × 9 for region grids (4 corners a pose): ~25% shorter, ~1.6× build time
_PAGE_BITS = 4  # the grids' cell tables come in pages of 16 × 16 cells
_PAGE = 1 << _PAGE_BITS
_TIER_BITS = 3  # cell code = row << 3 | tier
_TIER_SIZES = (4, 8, 16, 32, 64)  # padded lengths of candidate lists (+ the longest one)
_OUTSIDE, _INSIDE = -1, -2  # codes of cells without candidates
_FAR = 1e9  # where the padding segment lies
_ROUTE_CACHE = 16  # successor chains kept per index (one per route mask)


# ----------------------------------------------------------------------------------- results


@dataclass(frozen=True)
class LaneFix:
    """Where points are in the lane graph (`MapIndex.locate`); arrays [P]."""

    node: np.ndarray  # int64 lane-graph node; -1 when no baseline is within LOCATE_RADIUS_M
    s: np.ndarray  # float64 m, arc length of the nearest baseline point (NaN without node)
    lateral: np.ndarray  # float64 m, offset from the baseline, + left
    heading_error: np.ndarray  # float64 rad, heading - lane heading in [-π, π) (NaN: none given)
    lane_heading: np.ndarray  # float64 rad, baseline direction at s
    sample: np.ndarray  # int64, the node's baseline sample nearest s (MapIndex.sample_*), -1


@dataclass(frozen=True)
class Ahead:
    """The next event along the lanes (`MapIndex.ahead`); arrays [P]."""

    dist_m: np.ndarray  # float64: to the event's start, 0 inside it, cap if none within cap,
    #                     NaN without node
    event: np.ndarray  # int64 row of `MapIndex.events(what)`, -1 when none within cap
    node: np.ndarray  # int64 node the event lies on, -1 when none


@dataclass(frozen=True)
class LaneEvents:
    """Intervals of baselines where something happens, sorted by (node, s1, s0); arrays [E]."""

    node: np.ndarray  # int64
    s0: np.ndarray  # float64 m, where the baseline enters it
    s1: np.ndarray  # float64 m, where it leaves
    fid: np.ndarray  # int64 feature fid (stop_polygons / crosswalks; -1 for intersections)
    kind: np.ndarray  # int64 STOP_KINDS value of stop lines, 0 otherwise

    def __len__(self) -> int:
        return len(self.node)


# ------------------------------------------------------------------------------------- index


class MapIndex:
    """Vectorised lane, region and along-lane queries over one `NuPlanMap`.

    Per-node arrays ``[N]`` (N = ``nuplan_map.n_nodes``):

    * Identity and shape: `fid`, `is_connector`, `roadblock_fid`, `lane_index` (-1 on
      connectors), `length_m`, `width_m` (polygon area / length).
    * Attributes: `speed_limit_mps` (NaN when unknown).
    * Turns: `turn` (+1 left, -1 right, 0 straight or a lane) and `turn_angle_rad` (total
      heading change).
    * Neighbours: `left_node` / `right_node` (same-direction lanes of the lane group, -1 none)
      and `has_left` / `has_right`.
    * Successors: `first_successor` (the straightest, -1 none) and `in_intersection`
      (connectors crossing an intersection).
    * The node's first stop line: `stop_line_s` (where it starts, NaN none), `stop_line_kind`
      (`STOP_KINDS`) and `stop_line_fid` (-1 none).

    Baseline samples ``[S]``, at most SAMPLE_SPACING_M apart, ends included: `sample_xy`
    [S, 2], `sample_s`, `sample_node`, `sample_heading` and `sample_curvature` (1/m, + left).
    Node n owns samples ``node_sample_start[n] : node_sample_start[n + 1]``.

    The lane grid is built with the index, in about a second for a generated town. Each
    region's signed-distance grid is built on first use; `region_grid` builds one ahead.
    """

    _cache: weakref.WeakKeyDictionary[NuPlanMap, MapIndex] = weakref.WeakKeyDictionary()

    @classmethod
    def of(cls, nuplan_map: NuPlanMap) -> MapIndex:
        """The index of a map, built on first use and cached while the map object lives."""
        index = cls._cache.get(nuplan_map)
        if index is None:
            index = cls._cache[nuplan_map] = cls(nuplan_map)
        return index

    def __init__(self, nuplan_map: NuPlanMap) -> None:
        started = time.perf_counter()
        m = nuplan_map
        self._map = weakref.ref(m)  # the cache's value must not keep its key alive
        self.name, self.n_nodes = m.name, m.n_nodes
        bounds = _total_bounds(m)
        margin = max(REGION_CAPS_M.values()) + 8.0
        self.origin = np.floor(bounds[:2]) - margin  # of the local frame of all grids, metres
        self.extent = np.ceil(bounds[2:] - bounds[:2]) + 2 * margin
        self._regions: dict[str, _RegionGrid] = {}
        self._chains: OrderedDict[bytes | None, _Chain] = OrderedDict()
        self._build_baselines(m)
        self._build_nodes(m)
        self._build_lane_grid()
        self._events = {"stop_line": self._stop_line_events(m),
                        "crosswalk": self._crossing_events(m, m.crosswalks.geometry,
                                                           m.crosswalks.fids),
                        "intersection": self._intersection_events()}
        self._event_start = {  # CSR: the events of node n are rows start[n] : start[n + 1]
            what: np.r_[0, np.cumsum(np.bincount(e.node, minlength=self.n_nodes))]
            for what, e in self._events.items()}
        stops = self._events["stop_line"]
        first = _first_per_node(stops.node, stops.s0, self.n_nodes)
        self.stop_line_s = np.where(first >= 0, stops.s0[first], np.nan)
        self.stop_line_kind = np.where(first >= 0, stops.kind[first], STOP_KINDS["none"])
        self.stop_line_fid = np.where(first >= 0, stops.fid[first], -1)
        self.build_s = time.perf_counter() - started
        log.info("%s: lane index of %d nodes built in %.2f s", m.name, self.n_nodes,
                 self.build_s)

    def __repr__(self) -> str:
        return f"MapIndex({self.name!r}, nodes={self.n_nodes}, regions={sorted(self._regions)})"

    @property
    def map(self) -> NuPlanMap:
        m = self._map()
        if m is None:
            raise ReferenceError(f"the NuPlanMap {self.name!r} of this index no longer exists")
        return m

    # ------------------------------------------------------------------------- baselines

    def _build_baselines(self, m: NuPlanMap) -> None:
        """Vertices, segments and uniform samples of every node's baseline (local frame)."""
        n = self.n_nodes
        xy, node = shapely.get_coordinates(m.node_baseline, return_index=True)
        xy = xy - self.origin
        repeat = np.r_[False, (node[1:] == node[:-1]) & (xy[1:] == xy[:-1]).all(axis=1)]
        xy, node = xy[~repeat], node[~repeat]
        count = np.bincount(node, minlength=n)
        start = np.r_[0, np.cumsum(count)]
        own = np.r_[node[1:] == node[:-1], False]  # a segment starts at this vertex
        step = np.r_[0.0, np.sqrt(((xy[1:] - xy[:-1]) ** 2).sum(axis=1))] * np.r_[False, own[:-1]]
        s = _grouped_cumsum(step, start)
        self.length_m = np.where(count > 1, s[np.maximum(start[1:] - 1, 0)], 0.0)

        # vertices: position, arc length, step to the next vertex of the node (0 at the last)
        nxt = np.minimum(np.arange(len(s)) + 1, max(len(s) - 1, 0))
        self._v_s, self._v_start = s, start
        self._v_x, self._v_y = xy[:, 0].copy(), xy[:, 1].copy()
        self._v_dx = np.where(own, xy[nxt, 0] - xy[:, 0], 0.0)
        self._v_dy = np.where(own, xy[nxt, 1] - xy[:, 1], 0.0)
        span = np.where(own, s[nxt] - s, 0.0)
        self._v_inv_span = np.divide(1.0, span, out=np.zeros_like(span), where=span > 0)
        # arc-length lookup table: per node, the segment holding s = k · _LUT_STEP_M
        lut_count = np.floor(self.length_m / _LUT_STEP_M).astype(np.int64) + 1
        self._lut_start = np.r_[0, np.cumsum(lut_count)]
        lut_node = np.repeat(np.arange(n), lut_count)
        lut_s = (np.arange(len(lut_node)) - self._lut_start[lut_node]) * _LUT_STEP_M
        offset = np.r_[0.0, np.cumsum(self.length_m + 1.0)][:-1]  # keeps the nodes apart
        lut = np.searchsorted(offset[node] + s, offset[lut_node] + lut_s, side="right") - 1
        self._last_segment = np.maximum(start[1:] - 2, start[:-1])  # its first vertex
        self._lut = np.clip(lut, start[:-1][lut_node], self._last_segment[lut_node]).clip(
            0, max(len(s) - 2, 0))

        # segments: vertex i → i + 1 of a node
        seg = np.flatnonzero(own)
        self._seg_vertex, self._seg_node = seg, node[seg]
        self._seg_a, self._seg_d = xy[seg], xy[seg + 1] - xy[seg]

        # uniform samples
        has = self.length_m > 0
        per = np.where(has, np.ceil(self.length_m / SAMPLE_SPACING_M).astype(np.int64) + 1, 0)
        self.node_sample_start = np.r_[0, np.cumsum(per)]
        self.sample_node = np.repeat(np.arange(n), per)
        k = np.arange(len(self.sample_node)) - self.node_sample_start[self.sample_node]
        self._sample_step = np.where(has, self.length_m / np.maximum(per - 1, 1), 1.0)
        self.sample_s = np.minimum(k * self._sample_step[self.sample_node],
                                   self.length_m[self.sample_node])
        x, y, h = self._frame_local(self.sample_node, self.sample_s)
        self.sample_xy = np.column_stack([x, y]) + self.origin
        self.sample_heading = h
        self.sample_curvature = _curvature(h, self.sample_s, self.node_sample_start)

    def _vertex_at(self, node: np.ndarray, s: np.ndarray) -> np.ndarray:
        """int64[K]: first vertex of the segment of each node's baseline that holds s."""
        k = np.minimum((s * (1.0 / _LUT_STEP_M)).astype(np.int64),
                       self._lut_start[node + 1] - self._lut_start[node] - 1)
        i = self._lut[self._lut_start[node] + k]
        last = self._last_segment[node]
        while True:  # a step or two where vertices are closer than _LUT_STEP_M
            step = (i < last) & (self._v_s[np.minimum(i + 1, len(self._v_s) - 1)] <= s)
            if not step.any():
                return i
            i = i + step

    def _point_local(self, node: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) [K]: the baseline point at s ∈ [0, length] of nodes with a baseline."""
        i = self._vertex_at(node, s)
        frac = (s - self._v_s[i]) * self._v_inv_span[i]
        return self._v_x[i] + frac * self._v_dx[i], self._v_y[i] + frac * self._v_dy[i]

    def _heading_local(self, node: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Baseline direction at s ∈ [0, length], from the baseline points HEADING_STEP_M
        before and after (clamped to it), as NuPlanMap.project_to_baseline."""
        before = np.maximum(s - HEADING_STEP_M, 0.0)
        after = np.minimum(s + HEADING_STEP_M, self.length_m[node])
        x, y = self._point_local(np.concatenate((node, node)), np.concatenate((before, after)))
        k = len(s)
        return np.arctan2(y[k:] - y[:k], x[k:] - x[:k])

    def _frame_local(self, node: np.ndarray, s: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = np.clip(s, 0.0, self.length_m[node])
        x, y = self._point_local(node, s)
        return x, y, self._heading_local(node, s)

    def _local(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points [P, 2] in the local frame (non-finite ones moved far off) and finite [P]."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2) - self.origin
        finite = np.isfinite(p[:, 0] + p[:, 1])
        if not finite.all():
            p = np.where(finite[:, None], p, -_FAR)
        return p, finite

    def lane_frame(self, node: np.ndarray, s: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, heading) float64[P]: the baseline point at arc length s (clamped to the
        baseline) of each node, in map CRS metres and radians; NaN where node is -1."""
        node, s = _nodes_and_s(node, s)
        ok = (node >= 0) & (self.length_m[np.maximum(node, 0)] > 0)
        x, y, h = self._frame_local(np.where(ok, node, 0), np.where(ok, s, 0.0))
        return (np.where(ok, x + self.origin[0], np.nan), np.where(ok, y + self.origin[1], np.nan),
                np.where(ok, h, np.nan))

    # -------------------------------------------------------------------------- per node

    def _build_nodes(self, m: NuPlanMap) -> None:
        n = self.n_nodes
        self.fid = m.node_fid.copy()
        self.is_connector = m.node_is_connector.copy()
        self.roadblock_fid = m.nodes["roadblock_fid"].to_numpy()
        self.lane_index = m.nodes["lane_index"].fill_null(-1).to_numpy()
        self.speed_limit_mps = m.node_speed_limit_mps.astype(np.float64)
        self.width_m = np.divide(shapely.area(m.node_polygon), self.length_m,
                                 out=np.full(n, np.nan), where=self.length_m > 0)
        self.left_node, self.right_node = m.node_left.copy(), m.node_right.copy()
        self.has_left, self.has_right = self.left_node >= 0, self.right_node >= 0

        # turns: the connector's turn_type_fid where it says straight / left / right, else the
        # total heading change of its baseline
        same = np.r_[False, self.sample_node[1:] == self.sample_node[:-1]]
        step = np.where(same, np.r_[0.0, _wrap(np.diff(self.sample_heading))], 0.0)
        self.turn_angle_rad = np.bincount(self.sample_node, weights=step, minlength=n)
        self.turn = np.where(self.turn_angle_rad > TURN_THRESHOLD_RAD, 1,
                             np.where(self.turn_angle_rad < -TURN_THRESHOLD_RAD, -1, 0))
        turn_type = np.full(n, -1)
        turn_type[m.n_lanes:] = m.lane_connectors.table["turn_type_fid"].fill_null(-1).to_numpy()
        for name, sign in (("STRAIGHT", 0), ("LEFT", 1), ("RIGHT", -1)):
            self.turn[turn_type == TURN_TYPES[name]] = sign
        self.turn[~self.is_connector] = 0

        self._successors = [m.successor_nodes(i) for i in range(n)]
        self.first_successor = np.array(
            [_straightest(succ, self.turn_angle_rad) for succ in self._successors], dtype=np.int64)

        # connectors crossing an intersection: their roadblock connector names one, or their
        # baseline's midpoint lies in one
        lgc = m.lane_group_connectors
        isec_fid = lgc.table["intersection_fid"].fill_null(-1).to_numpy()
        named = lgc.fids[(isec_fid >= 0) & np.isin(isec_fid, m.intersections.fids)]
        self.in_intersection = self.is_connector & np.isin(self.roadblock_fid, named)
        mid = np.flatnonzero(self.is_connector & (self.length_m > 0))
        x, y, _ = self.lane_frame(mid, self.length_m[mid] / 2)
        inside = m.region("intersections").contains(np.column_stack([x, y]))
        self.in_intersection[mid[inside]] = True

    # --------------------------------------------------------------------------- locating

    def _build_lane_grid(self) -> None:
        half = self.width_m / 2 + CORRIDOR_TOLERANCE_M
        half = np.where(half > 0, half, np.nan)[self._seg_node]  # NaN: no corridor
        a = self._seg_a
        self._grid = _SegmentGrid(a, a + self._seg_d, self._seg_node, np.nan_to_num(half),
                                  LANE_CELL_M, self.extent)
        # per-segment columns of the candidates; the last row is padding far away
        cols = [a[:, 0], a[:, 1], self._seg_d[:, 0], self._seg_d[:, 1],
                _inverse_square_length(self._seg_d), np.nan_to_num(half ** 2, nan=-1.0)]
        pad = [_FAR, _FAR, 0.0, 0.0, 0.0, -1.0]
        self._seg_cols = [np.r_[c, p] for c, p in zip(cols, pad, strict=True)]
        self._seg_node_pad = np.r_[self._seg_node, -1]
        end = ((self._seg_vertex == self._v_start[self._seg_node]).astype(np.int8)
               + 2 * (self._seg_vertex == self._last_segment[self._seg_node]))
        self._seg_end = end.astype(np.int8)  # 1: first segment of its baseline, 2: last
        self._seg_length = np.sqrt((self._seg_d ** 2).sum(axis=1))
        self._sample_local = self.sample_xy - self.origin
        self._sample_tree = cKDTree(self._sample_local)  # for points in no corridor

    def locate(self, xy: np.ndarray, heading_rad: np.ndarray | float | None = None) -> LaneFix:
        """Lane-graph node and baseline frame of each point (xy [P, 2], heading_rad [P]).

        The node is chosen as `NuPlanMap.lanes_at` chooses it. A node's corridor stands in for
        its polygon: the points within width / 2 (+ CORRIDOR_TOLERANCE_M) of its baseline,
        with flat ends. Where one corridor holds the point, that node wins. Where several do,
        the least ``distance + HEADING_WEIGHT_M_PER_RAD × |heading error|`` wins (distance
        alone without headings), with ties to the lowest node. The frame is exact, that of
        `NuPlanMap.project_to_baseline`.

        A point in no corridor is one where lanes_at finds no lane. It takes the cheapest of
        the 8 nearest baseline samples within LOCATE_RADIUS_M, else node -1. Its frame is then
        measured on the chords beside that sample, within about 1 cm of the baseline.
        Non-finite points get node -1.
        """
        p, finite = self._local(xy)
        count = len(p)
        heading = (None if heading_rad is None else
                   np.broadcast_to(np.asarray(heading_rad, dtype=np.float64), (count,)))
        seg = np.empty(count, dtype=np.int64)  # the chosen node's nearest segment (-1: none)
        t = np.empty(count)
        point, *entries = self._pick(p, seg, t)
        if len(point):
            at, seg[at], t[at] = self._break_tie(heading, point, *entries)
        in_lane = seg >= 0
        k = np.maximum(seg, 0)
        node = np.where(in_lane, self._seg_node[k], -1)
        s = self._v_s[self._seg_vertex[k]] + t * self._seg_length[k]
        ax, ay, dx, dy = (np.take(c, k) for c in self._seg_cols[:4])
        foot_x, foot_y = ax + t * dx, ay + t * dy
        off = np.flatnonzero(~in_lane & finite)
        if len(off):
            node[off], s[off] = self._locate_off_corridor(
                p[off], None if heading is None else heading[off])
            foot_x[off], foot_y[off] = self._point_local(np.maximum(node[off], 0), s[off])
        ok = node >= 0
        n0 = np.maximum(node, 0)
        lane_heading = self._heading_local(n0, s)
        lateral = (np.cos(lane_heading) * (p[:, 1] - foot_y)
                   - np.sin(lane_heading) * (p[:, 0] - foot_x))
        error = _wrap(heading - lane_heading) if heading is not None else np.full(count, np.nan)
        sample = self.node_sample_start[n0] + np.rint(s / self._sample_step[n0]).astype(np.int64)
        return LaneFix(node=node, s=np.where(ok, s, np.nan),
                       lateral=np.where(ok, lateral, np.nan),
                       heading_error=np.where(ok, error, np.nan),
                       lane_heading=np.where(ok, lane_heading, np.nan),
                       sample=np.where(ok, sample, -1))

    def _pick(self, p: np.ndarray, seg: np.ndarray, t: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For local points p [P, 2]: into seg, t [P] the nearest candidate segment whose
        node's corridor holds the point (-1: none) and its parameter; returns, for
        `_break_tie`, the corridor entries (point, segment, d², t) [M] of the points that
        several corridors hold, grouped by point, each point's in candidate order (by node).
        Compiled: `_lane_pick`."""
        args = (np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]),
                *self._grid.kernel_args(), *self._seg_cols, self._seg_node_pad, seg, t)
        size = 4 * len(p)  # ties are few: a point in two or three corridors
        while True:
            ties = (np.empty(size, np.int64), np.empty(size, np.int64), np.empty(size),
                    np.empty(size))
            n = _lane_pick(*args, *ties)
            if n <= size:
                return tuple(v[:n] for v in ties)
            size = n

    def _break_tie(self, heading: np.ndarray | None, point: np.ndarray, seg: np.ndarray,
                   d2: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points that several corridors hold, from their corridor entries [M] (grouped by
        point, then node): the points, the chosen node's nearest segment (-1 when no node
        holds the point after all) and its parameter t.

        A node holds a point when its corridor does, with flat ends as its polygon has. Of
        these nodes, the one with the least cost wins: the distance to its baseline +
        HEADING_WEIGHT_M_PER_RAD × |heading error at its nearest point|, with the lane heading
        taken as in project_to_baseline. Ties go to the lowest node. Compiled: `_tie_kernel`
        (the numpy version it replaces made ~30 array calls on a few hundred entries;
        without it `signals_for` on 15 candidates was ~4 % slower, measured; the tests
        keep it as the reference, tests/features/test_geometry.py).
        """
        n = len(point)
        out = np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n)
        has = heading is not None
        count = _tie_kernel(
            has, np.ascontiguousarray(heading if has else np.zeros(0), dtype=np.float64),
            point, seg, d2, t, self._seg_node, self._seg_end, self._seg_vertex,
            self._seg_length, self.length_m, self._lut, self._lut_start, self._last_segment,
            self._v_s, self._v_inv_span, self._v_x, self._v_dx, self._v_y, self._v_dy, *out)
        return tuple(v[:count] for v in out)

    def _locate_off_corridor(self, p: np.ndarray, heading: np.ndarray | None
                             ) -> tuple[np.ndarray, np.ndarray]:
        """(node, s) [n] of points in no corridor, from the nearest baseline samples."""
        n_samples = len(self.sample_s)
        if n_samples == 0:
            return np.full(len(p), -1), np.zeros(len(p))
        k = min(8, n_samples)
        dist, idx = self._sample_tree.query(p, k=k, distance_upper_bound=LOCATE_RADIUS_M)
        dist, idx = dist.reshape(len(p), k), idx.reshape(len(p), k)
        valid = idx < n_samples
        idx = np.where(valid, idx, 0)
        cost = np.where(valid, dist, np.inf)
        if heading is not None:
            cost += HEADING_WEIGHT_M_PER_RAD * np.abs(_wrap(heading[:, None]
                                                            - self.sample_heading[idx]))
        rows = np.arange(len(p))
        j = np.argmin(cost, axis=1)
        i = idx[rows, j]
        node = np.where(np.isfinite(cost[rows, j]), self.sample_node[i], -1)
        n0 = np.maximum(node, 0)
        first, last = self.node_sample_start[n0], self.node_sample_start[n0 + 1] - 1
        xy = self._sample_local
        best_s, best_d2 = self.sample_s[i].copy(), np.full(len(p), np.inf)
        for lo in (np.maximum(i - 1, first), i):  # the nearer chord beside the sample
            hi = np.minimum(lo + 1, last)
            d = xy[hi] - xy[lo]
            w = p - xy[lo]
            t = np.clip((w * d).sum(axis=1) * _inverse_square_length(d), 0.0, 1.0)
            d2 = ((w - t[:, None] * d) ** 2).sum(axis=1)
            nearer = d2 < best_d2
            best_d2 = np.where(nearer, d2, best_d2)
            chord_s = self.sample_s[lo] + t * (self.sample_s[hi] - self.sample_s[lo])
            best_s = np.where(nearer, chord_s, best_s)
        return node, np.where(node >= 0, best_s, 0.0)

    # ---------------------------------------------------------------------------- regions

    def has_region_grid(self, region: str) -> bool:
        """Whether the signed-distance grid of a region is built (queries on it are cheap)."""
        return region in self._regions

    def region_grid(self, region: str) -> _RegionGrid:
        """The signed-distance grid of "drivable" or of a polygon layer (built on first use:
        about 1 s for the drivable area of a generated town)."""
        if region not in self._regions:
            started = time.perf_counter()
            m = self.map
            polygon = m.drivable_area if region == "drivable" else m.region(region)
            cap = REGION_CAPS_M.get(region, DEFAULT_REGION_CAP_M)
            self._regions[region] = _RegionGrid(polygon, cap, self.origin, self.extent)
            log.info("%s: %s grid built in %.2f s", self.name, region,
                     time.perf_counter() - started)
        return self._regions[region]

    def signed_distance(self, region: str, xy: np.ndarray, cap: float | None = None
                        ) -> np.ndarray:
        """float64[P] metres from each point to the region's edge, positive inside.

        The result is clipped to ±cap. The default and largest cap is the region's
        REGION_CAPS_M value, or DEFAULT_REGION_CAP_M for other layers. Non-finite points
        give NaN.

        region: "drivable" (road_segments ∪ intersections ∪ generic_drivable_areas ∪
        carpark_areas, `NuPlanMap.drivable_area`) or a polygon layer, e.g. "intersections",
        "crosswalks" or "carpark_areas" (`NuPlanMap.region`). Wherever |distance| < cap, the
        result equals `Region.signed_distance` to float64 rounding.
        """
        grid = self.region_grid(region)
        cap = grid.cap if cap is None else float(cap)
        if not 0 < cap <= grid.cap:
            raise ValueError(f"cap {cap} m for {region!r}: expected 0 < cap ≤ {grid.cap} m, "
                             "the cap its grid is built for (REGION_CAPS_M)")
        p, finite = self._local(xy)
        return np.where(finite, grid.signed_distance(p, cap), np.nan)

    # -------------------------------------------------------------------- along the lanes

    def events(self, what: str) -> LaneEvents:
        """The intervals that `ahead` looks for: "stop_line", "crosswalk" or "intersection"."""
        if what not in self._events:
            raise ValueError(f"no lane events {what!r}; expected one of {sorted(self._events)}")
        return self._events[what]

    def _stop_line_events(self, m: NuPlanMap) -> LaneEvents:
        """Stop polygons that baselines cross (elongated ones at ≥ STOP_LINE_MIN_CROSSING_RAD).

        Kinds: a traffic light is type TRAFFIC_LIGHT, or a stop line that a connector's
        traffic_light_stop_line_fids picks. Then stop sign, then "other" (TURN_STOP, YIELD,
        UNKNOWN). PED_CROSSING polygons are left to the crosswalks.
        """
        sp = m.stop_polygons
        kind_of = sp.table["stop_polygon_type_fid"].fill_null(STOP_POLYGON_TYPES["UNKNOWN"])
        kind_of = kind_of.to_numpy()
        kind = np.full(len(sp), STOP_KINDS["other"])
        kind[kind_of == STOP_POLYGON_TYPES["PED_CROSSING"]] = STOP_KINDS["none"]
        kind[kind_of == STOP_POLYGON_TYPES["STOP_SIGN"]] = STOP_KINDS["stop_sign"]
        kind[(kind_of == STOP_POLYGON_TYPES["TRAFFIC_LIGHT"])
             | np.isin(sp.fids, m.connector_stop_lines["stop_line_fid"].to_numpy())
             ] = STOP_KINDS["traffic_light"]
        keep = kind != STOP_KINDS["none"]
        events = self._crossing_events(m, sp.geometry[keep], sp.fids[keep], kind[keep])
        axis, elongated = _long_axis(sp.geometry[keep])
        row = _rows_of(sp.fids[keep], events.fid)
        _, _, heading = self._frame_local(events.node, (events.s0 + events.s1) / 2)
        crossing = np.abs(np.sin(heading - axis[row])) >= np.sin(STOP_LINE_MIN_CROSSING_RAD)
        ok = crossing | ~elongated[row]
        return LaneEvents(events.node[ok], events.s0[ok], events.s1[ok], events.fid[ok],
                          events.kind[ok])

    def _crossing_events(self, m: NuPlanMap, polygons: np.ndarray, fids: np.ndarray,
                         kind: np.ndarray | None = None) -> LaneEvents:
        """[s0, s1] of each baseline on each polygon it meets."""
        lines = m.node_baseline
        poly, node = shapely.STRtree(lines).query(polygons, predicate="intersects")
        keep = self.length_m[node] > 0
        poly, node = poly[keep], node[keep]
        xy, pair = shapely.get_coordinates(shapely.intersection(lines[node], polygons[poly]),
                                           return_index=True)
        s = shapely.line_locate_point(lines[node[pair]], shapely.points(xy))
        s0, s1 = np.full(len(node), np.inf), np.full(len(node), -np.inf)
        np.minimum.at(s0, pair, s)
        np.maximum.at(s1, pair, s)
        found = np.isfinite(s0)
        kind = np.zeros(len(polygons), dtype=np.int64) if kind is None else kind
        return _sorted_events(node[found], s0[found], s1[found], fids[poly[found]],
                              kind[poly[found]])

    def _intersection_events(self) -> LaneEvents:
        nodes = np.flatnonzero(self.in_intersection & (self.length_m > 0))
        zeros = np.zeros(len(nodes), dtype=np.int64)
        return _sorted_events(nodes, zeros.astype(np.float64), self.length_m[nodes], zeros - 1,
                              zeros)

    def _chain(self, route_mask: np.ndarray | None) -> _Chain:
        """The successor choice, default or along a route; cached per route mask."""
        key = None if route_mask is None else np.asarray(route_mask, dtype=bool).tobytes()
        if key in self._chains:
            self._chains.move_to_end(key)
            return self._chains[key]
        if route_mask is None:
            chain = _Chain(self.first_successor, None, self.length_m)
        else:
            mask = np.asarray(route_mask, dtype=bool)
            if mask.shape != (self.n_nodes,):
                raise ValueError(f"route_mask has shape {mask.shape}; expected "
                                 f"({self.n_nodes},), as MapIndex.route_mask gives")
            chain = _Chain(self._route_successors(mask), mask, self.length_m)
        self._chains[key] = chain
        if len(self._chains) > _ROUTE_CACHE:
            self._chains.popitem(last=False)
        return chain

    def _route_successors(self, mask: np.ndarray) -> np.ndarray:
        """Per node, the first rule that applies:

        1. its straightest successor on the route;
        2. for a route lane without one, the successor that the nearest lane of its lane
           group has on the route;
        3. the default, the straightest successor.
        """
        nxt = np.array([_straightest(succ[mask[succ]], self.turn_angle_rad)
                        for succ in self._successors], dtype=np.int64)
        for lane in np.flatnonzero(mask & ~self.is_connector & (nxt < 0)):
            group = np.flatnonzero((self.roadblock_fid == self.roadblock_fid[lane])
                                   & ~self.is_connector & (nxt >= 0) & mask)
            if len(group):
                nearest = group[np.argmin(np.abs(self.lane_index[group] - self.lane_index[lane]))]
                nxt[lane] = nxt[nearest]
        return np.where(nxt >= 0, nxt, self.first_successor)

    def ahead(self, what: str, node: np.ndarray, s: np.ndarray,
              route_mask: np.ndarray | None = None, cap: float = DIST_CAP_M) -> Ahead:
        """The next stop line, intersection or crosswalk along the lanes from (node, s) [P].

        It follows the straightest successors, or the route's with a route mask. Distances
        saturate at cap (at most DIST_CAP_M). The events:

        * "stop_line": the start of the next stop line. `events("stop_line").kind[event]` gives
          its kind. The connector it controls is ``next_connector(node)`` of the result.
        * "intersection": the start of the next connector that crosses an intersection. It is
          0 on such a connector, and length - s on a lane leading into one.
        * "crosswalk": where the baseline enters the next crosswalk, 0 inside one.
        """
        if what == "route_end":
            raise ValueError('"route_end" has no events: use route_dist_to_end')
        events, chain = self.events(what), self._chain(route_mask)
        cap = min(float(cap), DIST_CAP_M)
        node, s = _nodes_and_s(node, s)
        ok = node >= 0
        n = np.where(ok, node, 0)
        s = np.clip(s, 0.0, self.length_m[n])
        dist = np.full(len(n), np.inf)
        event = np.full(len(n), -1, dtype=np.int64)
        if len(events):
            # an event on the node that the point has not left yet
            first, stop = self._event_start[what][n], self._event_start[what][n + 1]
            own = np.zeros(len(n), dtype=bool)
            for r in range(int((stop - first).max(initial=0))):
                row = np.minimum(first + r, len(events) - 1)
                hit = ~own & (first + r < stop) & (events.s1[row] >= s)
                event[hit], own[hit] = row[hit], True
            dist[own] = np.maximum(events.s0[event[own]] - s[own], 0.0)
            # else the first one downstream of the node's successor
            head_dist, head_event = chain.heads(what, events)
            nxt = chain.next[n]
            via = ~own & (nxt >= 0)
            dist[via] = self.length_m[n[via]] - s[via] + head_dist[nxt[via]]
            event[via] = head_event[nxt[via]]
        far = dist >= cap
        dist[far], event[far | ~ok] = cap, -1
        on = events.node[np.maximum(event, 0)] if len(events) else np.zeros(len(n), np.int64)
        return Ahead(dist_m=np.where(ok, dist, np.nan), event=event,
                     node=np.where(event >= 0, on, -1))

    def dist_ahead(self, what: str, node: np.ndarray, s: np.ndarray,
                   route_mask: np.ndarray | None = None, cap: float = DIST_CAP_M) -> np.ndarray:
        """float64[P] metres along the lanes from (node, s) to the next "stop_line",
        "intersection" or "crosswalk" (see `ahead`), or to the "route_end" (this needs
        route_mask; see `route_dist_to_end`)."""
        if what not in AHEAD:
            raise ValueError(f"dist_ahead({what!r}, …): expected one of {AHEAD}")
        if what == "route_end":
            if route_mask is None:
                raise ValueError('dist_ahead("route_end", …) needs route_mask '
                                 "(MapIndex.route_mask(roadblock_ids))")
            return self.route_dist_to_end(route_mask, node, s, cap)
        return self.ahead(what, node, s, route_mask, cap).dist_m

    def next_connector(self, node: np.ndarray, route_mask: np.ndarray | None = None
                       ) -> np.ndarray:
        """int64[P]: the node itself on a connector, else the connector it leads into (the
        straightest successor, or the route's). -1 where there is none, or for node -1."""
        node = np.asarray(node, dtype=np.int64)
        n = np.maximum(node, 0)
        nxt = self._chain(route_mask).next[n]
        lead = np.where((nxt >= 0) & self.is_connector[np.maximum(nxt, 0)], nxt, -1)
        return np.where(node < 0, -1, np.where(self.is_connector[n], n, lead))

    def curvature_ahead(self, sample: np.ndarray, horizon_m: float = 30.0,
                        route_mask: np.ndarray | None = None) -> np.ndarray:
        """float64[P] 1/m: the largest |baseline curvature| over the next horizon_m from a
        sample (`LaneFix.sample`) along the lanes (straightest or route successors). NaN for
        sample -1. Each (route, horizon) pair costs a table built on first use."""
        sample = np.asarray(sample, dtype=np.int64)
        table = self._chain(route_mask).curvature_ahead(self, float(horizon_m))
        return np.where(sample >= 0, table[np.maximum(sample, 0)], np.nan)

    # ------------------------------------------------------------------------------ route

    def route_mask(self, roadblock_ids: list[str]) -> np.ndarray:
        """bool[N]: the nodes of the route's roadblocks. These are `NuPlanMap.route_lanes`,
        with unknown ids skipped."""
        mask = np.zeros(self.n_nodes, dtype=bool)
        mask[self.map.route_lanes(list(roadblock_ids), strict=False).nodes] = True
        return mask

    def route_dist_to_end(self, route_mask: np.ndarray, node: np.ndarray, s: np.ndarray,
                          cap: float = DIST_CAP_M) -> np.ndarray:
        """float64[P] metres along route nodes from (node, s) to where the route ends.

        The route ends at the end of the last route node that route successors reach. A lane
        without a route successor borrows its neighbour's (see `_route_successors`). The
        distance saturates at cap. It is NaN off the route, or without node.
        """
        chain = self._chain(route_mask)
        node, s = _nodes_and_s(node, s)
        n = np.maximum(node, 0)
        s = np.clip(s, 0.0, self.length_m[n])
        dist = np.minimum(chain.to_end()[n] - s, min(float(cap), DIST_CAP_M))
        return np.where((node >= 0) & chain.route[n], dist, np.nan)


# -------------------------------------------------------------------------- successor chains


class _Chain:
    """One successor per node, and the along-lane tables that depend on that choice."""

    def __init__(self, nxt: np.ndarray, route: np.ndarray | None, length: np.ndarray) -> None:
        self.next = nxt  # int64[N], -1 none
        self.route = route  # bool[N] or None
        self.length = length
        self.saturated = DIST_CAP_M + float(length.max(initial=0.0)) + 1.0  # "beyond any cap"
        self._heads: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._curvature: dict[float, np.ndarray] = {}
        self._to_end: np.ndarray | None = None

    def _propagate(self, value: np.ndarray, fixed: np.ndarray, carried: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray | None]:
        """Fixed point of value[n] = min(length[n] + value[next[n]], saturated) where not
        fixed; `carried` is copied from next[n] alongside. One hop per sweep."""
        hop = (self.next >= 0) & ~fixed
        nxt = np.maximum(self.next, 0)
        for _ in range(len(self.next) + 1):
            new = np.where(hop, np.minimum(self.length + value[nxt], self.saturated), value)
            new_carried = None if carried is None else np.where(hop, carried[nxt], carried)
            if np.array_equal(new, value) and (
                    carried is None or np.array_equal(new_carried, carried)):
                break
            value, carried = new, new_carried
        return value, carried

    def heads(self, what: str, events: LaneEvents) -> tuple[np.ndarray, np.ndarray]:
        """Per node: metres from its start to the first event downstream, and that event."""
        if what not in self._heads:
            first = _first_per_node(events.node, events.s0, len(self.next))
            has = first >= 0
            dist = np.where(has, events.s0[np.maximum(first, 0)], self.saturated)
            dist, event = self._propagate(dist, has, first)
            self._heads[what] = (dist, np.where(dist >= self.saturated, -1, event))
        return self._heads[what]

    def to_end(self) -> np.ndarray:
        """Per route node: metres from its start to the route's end (saturated)."""
        if self._to_end is None:
            ends = (self.next < 0) | ~self.route[np.maximum(self.next, 0)]
            start = np.where(ends, self.length, self.saturated)
            self._to_end, _ = self._propagate(start, ends | ~self.route)
        return self._to_end

    def curvature_ahead(self, index: MapIndex, horizon: float) -> np.ndarray:
        """Per sample: max |curvature| over [s, s + horizon] along the chain."""
        if horizon in self._curvature:
            return self._curvature[horizon]
        kappa = np.abs(index.sample_curvature)
        node, s, start = index.sample_node, index.sample_s, index.node_sample_start
        count, length, step = len(kappa), index.length_m, index._sample_step
        # on the sample's own node
        own = kappa.copy()
        reach = int(np.minimum(np.diff(start), np.ceil(horizon / step) + 2).max(initial=0))
        for k in range(1, reach):
            j = np.minimum(np.arange(count) + k, count - 1)
            within = (node[j] == node) & (s[j] <= s + horizon + 1e-9)
            own = np.maximum(own, np.where(within, kappa[j], 0.0))
        # from each node's start, for horizons h = 0, 1, … ceil(horizon) metres: [N, H + 1]
        steps = int(np.ceil(horizon))
        h = np.arange(steps + 1, dtype=np.float64)
        prefix = _grouped_cummax(kappa, start)  # max so far along each node
        has = np.diff(start) > 0
        pos = start[:-1, None] + np.floor(np.minimum(h, length[:, None]) / step[:, None])
        pos = np.minimum(pos.astype(np.int64), np.maximum(start[1:] - 1, 0)[:, None])
        from_start = np.where(has[:, None], prefix[np.minimum(pos, max(count - 1, 0))], 0.0)
        nxt = np.maximum(self.next, 0)
        rest = h - length[:, None]  # horizon left after the node
        go = (self.next[:, None] >= 0) & (rest > 0)
        col = np.clip(np.ceil(rest), 0, steps).astype(np.int64)
        table = from_start
        for _ in range(len(self.next) + 1):
            new = np.maximum(from_start, np.where(go, table[nxt[:, None], col], 0.0))
            if np.array_equal(new, table):
                break
            table = new
        rest = horizon - (length[node] - s)
        col = np.clip(np.ceil(rest), 0, steps).astype(np.int64)
        beyond = np.where((rest > 0) & (self.next[node] >= 0), table[nxt[node], col], 0.0)
        self._curvature[horizon] = np.maximum(own, beyond)
        return self._curvature[horizon]


# ---------------------------------------------------------------------------- segment grids


class _SegmentGrid:
    """For each cell of a uniform grid (local frame), the segments that can be the nearest
    one of their group for some point of the cell within `radius` (`_candidates`).

    Lists are padded rows of int32 segment ids (padding: ``len(a)``) in tiers of lengths
    `_TIER_SIZES` (and the longest list). A cell's code is ``row << _TIER_BITS | tier``, or
    `_OUTSIDE` / `_INSIDE` for cells without candidates. Codes live in pages of 16 × 16
    cells, so an empty stretch of the map costs one int per page. With ``side_of`` (inside
    test of local points), region grids also get `sides`: per tier row +1 / -1 where the cell
    is inside / outside, 0 where the boundary crosses it.
    """

    def __init__(self, a: np.ndarray, b: np.ndarray, group: np.ndarray,
                 radius: float | np.ndarray, cell: float, extent: np.ndarray,
                 upper_bound: Callable[[np.ndarray], np.ndarray] | None = None,
                 side_of: Callable[[np.ndarray], np.ndarray] | None = None,
                 refine: int = _REFINE) -> None:
        self.cell = float(cell)
        self.nx, self.ny = (int(v) for v in np.ceil(extent / cell))
        self.px, self.py = -(-self.nx // _PAGE), -(-self.ny // _PAGE)
        self.pad = len(a)
        cell_id, seg, dmin = _candidates(a, b, group, radius, cell, self.nx, self.ny,
                                         upper_bound, refine)
        first = _run_starts(cell_id)
        cells, count = cell_id[first], np.diff(np.r_[first, len(cell_id)])
        sizes = [k for k in _TIER_SIZES if k < count.max(initial=0)]
        sizes.append(int(count.max(initial=1)))
        tier = np.searchsorted(sizes, count)
        row = np.zeros(len(cells), dtype=np.int64)
        self.tables = []
        for t, size in enumerate(sizes):
            members = np.flatnonzero(tier == t)
            row[members] = np.arange(len(members))
            self.tables.append(np.full((len(members), size), self.pad, dtype=np.int32))
        entry_cell = np.repeat(np.arange(len(cells)), count)
        rank = np.arange(len(cell_id)) - np.repeat(first, count)
        for t, table in enumerate(self.tables):
            sel = tier[entry_cell] == t
            table[row[entry_cell[sel]], rank[sel]] = seg[sel]
        # paged codes
        cx, cy = cells % self.nx, cells // self.nx
        page_of = (cy >> _PAGE_BITS) * self.px + (cx >> _PAGE_BITS)
        used = np.unique(page_of)
        self.page_table = np.full(self.px * self.py, _OUTSIDE, dtype=np.int32)
        self.page_table[used] = np.arange(len(used), dtype=np.int32)
        codes = np.full((max(len(used), 1), _PAGE * _PAGE), _OUTSIDE, dtype=np.int32)
        local = ((cy & (_PAGE - 1)) << _PAGE_BITS) | (cx & (_PAGE - 1))
        codes[self.page_table[page_of], local] = (row << _TIER_BITS) | tier
        if side_of is not None:
            crossed = np.zeros(len(cells), dtype=bool)
            crossed[entry_cell[dmin <= 1e-12]] = True
            self._fill_sides(side_of, codes, used, cells, crossed, tier, row)
        self.codes = codes.ravel()

    def _fill_sides(self, side_of: Callable[[np.ndarray], np.ndarray], codes: np.ndarray,
                    used: np.ndarray, cells: np.ndarray, crossed: np.ndarray, tier: np.ndarray,
                    row: np.ndarray) -> None:
        c = self.cell
        empty = np.flatnonzero(self.page_table < 0)  # pages without candidates: all one side
        centre = np.column_stack([(empty % self.px + 0.5) * _PAGE * c,
                                  (empty // self.px + 0.5) * _PAGE * c])
        self.page_table[empty[side_of(centre)]] = _INSIDE
        page, local = np.nonzero(codes[:len(used)] < 0)  # cells without candidates
        gx = (used[page] % self.px) * _PAGE + (local & (_PAGE - 1))
        gy = (used[page] // self.px) * _PAGE + (local >> _PAGE_BITS)
        inside = side_of(np.column_stack([(gx + 0.5) * c, (gy + 0.5) * c]))
        codes[page[inside], local[inside]] = _INSIDE
        centre = np.column_stack([(cells % self.nx + 0.5) * c, (cells // self.nx + 0.5) * c])
        side = np.where(side_of(centre), 1, -1).astype(np.int8)
        side[crossed] = 0
        self.sides = [np.zeros(len(table), dtype=np.int8) for table in self.tables]
        for t, sides in enumerate(self.sides):
            sides[row[tier == t]] = side[tier == t]

    def packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tier tables for compiled kernels: (base [tiers], width [tiers], ids), the rows
        of tier t in one flat int64 array from base[t], width[t] apart."""
        if not hasattr(self, "_packed"):
            width = np.array([t.shape[1] for t in self.tables], dtype=np.int64)
            rows = np.array([len(t) for t in self.tables], dtype=np.int64)
            base = np.r_[0, np.cumsum(rows * width)[:-1]].astype(np.int64)
            ids = np.concatenate([t.ravel() for t in self.tables]).astype(np.int64)
            self._packed = (base, width, ids)
        return self._packed

    def kernel_args(self) -> tuple:
        """The arguments of `_cell_code` after the point and of the tier lookup after it:
        (1 / cell, nx, ny, pages in x, page table, codes, base, width, ids)."""
        return (1.0 / self.cell, self.nx, self.ny, self.px, self.page_table, self.codes,
                *self.packed())


def _candidates(a: np.ndarray, b: np.ndarray, group: np.ndarray, radius: float | np.ndarray,
                cell: float, nx: int, ny: int,
                upper_bound: Callable[[np.ndarray], np.ndarray] | None, refine: int = _REFINE,
                chunk: int = 1 << 20) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cell id, segment, distance from the cell to the segment) of every listed entry,
    sorted by cell, group, segment.

    A segment k is listed for a cell when it may be the nearest segment of its group to some
    point p of the cell, at distance ≤ radius[k]. Three filters keep every such segment. In
    them, c is the cell centre, h half its diagonal and d_k the distance to segment k.

    1. d_k(c) - h ≤ radius, and d_k(c) - h ≤ upper_bound(c) + h, where upper_bound bounds
       the distance to the nearest segment.
    2. d_k(c) - h ≤ min_j d_j(c) + h, over the segments j of the group.
    3. At some sample q of a `refine` × `refine` lattice over the cell, with spacing g and
       r = g / √2: d_k(q) ≤ min_j d_j(q) + 2r, and d_k(q) ≤ radius + r. This holds because
       distances are 1-Lipschitz and every p lies within r of a sample.
    """
    n = len(a)
    if n == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, np.zeros(0)
    d = b - a
    inv = _inverse_square_length(d)
    radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,))
    lo = np.maximum(np.floor((np.minimum(a, b) - radius[:, None]) / cell).astype(np.int64), 0)
    hi = np.minimum(np.floor((np.maximum(a, b) + radius[:, None]) / cell).astype(np.int64),
                    [nx - 1, ny - 1])
    width = np.maximum(hi[:, 0] - lo[:, 0] + 1, 0)
    count = width * np.maximum(hi[:, 1] - lo[:, 1] + 1, 0)
    half_diag = cell * np.sqrt(0.5)
    parts = []
    ends = np.cumsum(count)
    first = 0
    while first < n:  # 1. each segment with the cells of its box grown by its radius
        last = int(np.searchsorted(ends, ends[first] - count[first] + chunk, side="right"))
        segs = np.arange(first, max(last, first + 1))
        first = segs[-1] + 1
        seg = np.repeat(segs, count[segs])
        k = np.arange(len(seg)) - np.repeat(np.cumsum(count[segs]) - count[segs], count[segs])
        cx, cy = lo[seg, 0] + k % width[seg], lo[seg, 1] + k // width[seg]
        centre_d = _seg_dist((cx + 0.5) * cell, (cy + 0.5) * cell, a[seg], d[seg], inv[seg])
        limit = radius[seg]
        if upper_bound is not None:
            cid, back = np.unique(cy * nx + cx, return_inverse=True)
            centres = np.column_stack([(cid % nx + 0.5) * cell, (cid // nx + 0.5) * cell])
            limit = np.minimum(limit, (upper_bound(centres) + half_diag)[back])
        keep = centre_d - half_diag <= limit
        parts.append((cy[keep] * nx + cx[keep], seg[keep], centre_d[keep]))
    cell_id, seg, centre_d = (np.concatenate(c) for c in zip(*parts, strict=True))
    order = np.lexsort((seg, group[seg], cell_id))
    cell_id, seg, centre_d = cell_id[order], seg[order], centre_d[order]
    start = _run_starts(cell_id, group[seg])  # 2. per (cell, group)
    bound = np.repeat(np.minimum.reduceat(centre_d, start), np.diff(np.r_[start, len(seg)]))
    keep = centre_d - half_diag <= bound + half_diag
    cell_id, seg = cell_id[keep], seg[keep]
    # 3. on the lattice, for (cell, group) runs of several segments, in chunks of whole runs;
    #    float32 offsets from the segments' starts, with slack for their rounding
    offsets = np.linspace(0.0, cell, refine)
    qx, qy = (o.ravel().astype(np.float32) for o in np.meshgrid(offsets, offsets))
    start = _run_starts(cell_id, group[seg])
    size = np.diff(np.r_[start, len(seg)])
    keep = np.repeat(size == 1, size)
    runs_at, run_size = start[size > 1], size[size > 1]
    ends = np.cumsum(run_size)
    i = 0
    while i < len(run_size):  # runs [i, j): at most chunk / samples pairs, at least one run
        j = max(int(np.searchsorted(ends, ends[i] - run_size[i] + chunk // len(qx),
                                    side="right")), i + 1)
        rows = np.repeat(runs_at[i:j] - (ends[i:j] - run_size[i:j]), run_size[i:j]) + np.arange(
            ends[i] - run_size[i], ends[j - 1])
        c, k = cell_id[rows], seg[rows]
        base_x, base_y = (c % nx) * cell - a[k, 0], (c // nx) * cell - a[k, 1]
        rounding = 1e-6 * (np.abs(base_x).max() + np.abs(base_y).max() + cell) + 1e-6
        slack = 2 * (cell / (refine - 1)) * np.sqrt(0.5) + rounding
        dx, dy = d[k, 0].astype(np.float32)[:, None], d[k, 1].astype(np.float32)[:, None]
        wx = base_x.astype(np.float32)[:, None] + qx
        wy = base_y.astype(np.float32)[:, None] + qy
        t = np.clip((wx * dx + wy * dy) * inv[k, None].astype(np.float32), 0.0, 1.0)
        wx -= t * dx
        wy -= t * dy
        d2 = wx * wx + wy * wy  # [pairs, samples]
        runs = np.r_[0, np.cumsum(run_size[i:j])[:-1]]
        limit = (np.sqrt(np.minimum.reduceat(d2, runs, axis=0)) + slack) ** 2
        limit = np.minimum(np.repeat(limit, run_size[i:j], axis=0),
                           ((radius[k] + slack) ** 2)[:, None])
        keep[rows] = (d2 <= limit).any(axis=1)
        i = j
    cell_id, seg = cell_id[keep], seg[keep]
    dmin = _seg_box_dist(a[seg], d[seg], inv[seg], (cell_id % nx) * cell, (cell_id // nx) * cell,
                         cell)
    return cell_id, seg, dmin


class _RegionGrid:
    """Exact signed distance to a `Region`'s edge within a cap, on a `_SegmentGrid`.

    The cell is 1 m for caps up to 10 m and 2 m above, which trades list length against
    build time.
    """

    def __init__(self, region: Region, cap: float, origin: np.ndarray, extent: np.ndarray
                 ) -> None:
        self.cap = float(cap)
        cell = 1.0 if cap <= 10.0 else 2.0
        polygon = shapely.orient_polygons(  # inside on the left of every ring
            shapely.simplify(region.polygon, 1e-7, preserve_topology=True), exterior_cw=False)
        a, b, normal_a, normal_b = _ring_segments(polygon, origin)
        upper = None
        if len(a):  # the nearest of samples along the edge bounds the distance to it
            tree = cKDTree(_densify(a, b, cell))

            def upper(centres: np.ndarray) -> np.ndarray:
                return tree.query(centres)[0]

        def side_of(p: np.ndarray) -> np.ndarray:
            if len(p) == 0 or shapely.is_empty(region.polygon):
                return np.zeros(len(p), dtype=bool)
            return shapely.contains_xy(region.polygon, p[:, 0] + origin[0], p[:, 1] + origin[1])

        self.grid = _SegmentGrid(a, b, np.zeros(len(a), dtype=np.int64), cap, cell, extent,
                                 upper_bound=upper, side_of=side_of, refine=_REGION_REFINE)
        d = b - a
        self.cols = [np.r_[a[:, 0], _FAR], np.r_[a[:, 1], _FAR], np.r_[d[:, 0], 0.0],
                     np.r_[d[:, 1], 0.0], np.r_[_inverse_square_length(d), 0.0]]
        self.normals = [np.r_[v, 0.0] for v in (*normal_a.T, *normal_b.T)]

    def signed_distance(self, p: np.ndarray, cap: float) -> np.ndarray:
        """Signed distances [P] of local points p [P, 2], clipped to ±cap: one compiled pass
        over the points (`_region_distance`), per point its cell's candidate segments."""
        g = self.grid
        if not hasattr(self, "_sides"):  # the sides of the tier rows, as the ids are packed
            self._side_base = np.r_[0, np.cumsum([len(t) for t in g.tables])[:-1]].astype(
                np.int64)
            self._sides = np.concatenate(g.sides).astype(np.int64)
        out = np.empty(len(p))
        _region_distance(np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]),
                         *g.kernel_args(), self._side_base, self._sides, *self.cols,
                         *self.normals, float(cap), out)
        return out


@njit(cache=True, nogil=True, inline="always")
def _cell_code(x, y, inv_cell, nx, ny, pages_x, page_table, codes):
    """The grid code of the cell of one local point: `_OUTSIDE` off the grid, the page's
    code for a page without candidates, else the cell's (row << _TIER_BITS | tier, or
    `_OUTSIDE` / `_INSIDE`). Truncation is floor on the map and its margin, which have
    non-negative local coordinates."""
    ix = int(x * inv_cell)
    iy = int(y * inv_cell)
    if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
        return _OUTSIDE
    page = page_table[(iy >> _PAGE_BITS) * pages_x + (ix >> _PAGE_BITS)]
    if page < 0:
        return page
    return codes[(page << 2 * _PAGE_BITS) | ((iy & (_PAGE - 1)) << _PAGE_BITS) | (ix & (_PAGE - 1))]


@njit(cache=True, nogil=True)
def _region_distance(px, py, inv_cell, nx, ny, pages_x, page_table, codes, base, width, ids,
                     side_base, sides, ax, ay, dx, dy, inv, nax, nay, nbx, nby, cap, out):
    """`_RegionGrid.signed_distance` per point: the cell code (`_cell_code`), the nearest of
    the cell's candidate segments (`_point_segment_1`), the side from the cell (or, in a cell
    the edge crosses, from that segment), clipped to ±cap. Cells without candidates give
    +cap inside and -cap outside."""
    tier_mask = (1 << _TIER_BITS) - 1
    for i in range(len(px)):
        code = _cell_code(px[i], py[i], inv_cell, nx, ny, pages_x, page_table, codes)
        if code < 0:
            out[i] = cap if code == _INSIDE else -cap
            continue
        tier, row = code & tier_mask, code >> _TIER_BITS
        start = base[tier] + row * width[tier]
        best, best_k, best_t = np.inf, -1, 0.0
        for j in range(start, start + width[tier]):
            k = ids[j]
            d2, t = _point_segment_1(px[i], py[i], ax[k], ay[k], dx[k], dy[k], inv[k])
            if d2 < best:
                best, best_k, best_t = d2, k, t
        side = float(sides[side_base[tier] + row])
        if side == 0.0:  # the edge crosses the cell: the side of the oriented nearest segment,
            # or at a vertex that of the sum of its edges' inward normals
            k, t = best_k, best_t
            wx, wy = px[i] - ax[k], py[i] - ay[k]
            if t <= 0.0:
                value = wx * nax[k] + wy * nay[k]
            elif t >= 1.0:
                value = (wx - dx[k]) * nbx[k] + (wy - dy[k]) * nby[k]
            else:
                value = dx[k] * wy - dy[k] * wx
            side = 1.0 if value > 0 else -1.0
        out[i] = min(max(side * np.sqrt(best), -cap), cap)


@njit(cache=True, nogil=True)
def _lane_pick(px, py, inv_cell, nx, ny, pages_x, page_table, codes, base, width, ids, ax, ay,
               dx, dy, inv, half2, seg_node, seg, t_out, tie_point, tie_seg, tie_d2, tie_t):
    """`MapIndex._pick` per point: of the cell's candidate segments, the nearest one whose
    corridor holds the point (d² ≤ half², `_point_segment`'s operations; the first on ties),
    else -1 with the first candidate's t. Where corridors of other nodes hold the point too,
    every holding candidate is written to the tie arrays (as long as they have room); returns
    how many there are."""
    tier_mask = (1 << _TIER_BITS) - 1
    n_ties = 0
    for i in range(len(px)):
        seg[i], t_out[i] = -1, 0.0
        code = _cell_code(px[i], py[i], inv_cell, nx, ny, pages_x, page_table, codes)
        if code < 0:
            continue
        tier, row = code & tier_mask, code >> _TIER_BITS
        start = base[tier] + row * width[tier]
        stop = start + width[tier]
        best, best_k, best_t, first_t = np.inf, -1, 0.0, 0.0
        for j in range(start, stop):
            k = ids[j]
            d2, t = _point_segment_1(px[i], py[i], ax[k], ay[k], dx[k], dy[k], inv[k])
            if j == start:
                first_t = t
            if d2 <= half2[k] and d2 < best:
                best, best_k, best_t = d2, k, t
        if best_k < 0:
            t_out[i] = first_t
            continue
        seg[i], t_out[i] = best_k, best_t
        several = False
        for j in range(start, stop):
            k = ids[j]
            if seg_node[k] != seg_node[best_k]:
                d2, t = _point_segment_1(px[i], py[i], ax[k], ay[k], dx[k], dy[k], inv[k])
                if d2 <= half2[k]:
                    several = True
                    break
        if not several:
            continue
        for j in range(start, stop):
            k = ids[j]
            d2, t = _point_segment_1(px[i], py[i], ax[k], ay[k], dx[k], dy[k], inv[k])
            if d2 <= half2[k]:
                if n_ties < len(tie_point):
                    tie_point[n_ties], tie_seg[n_ties] = i, k
                    tie_d2[n_ties], tie_t[n_ties] = d2, t
                n_ties += 1
    return n_ties


@njit(cache=True, nogil=True)
def _tie_kernel(has_heading, heading, point, seg, d2, t, seg_node, seg_end, seg_vertex,
                seg_length, length_m, lut, lut_start, last_segment, v_s, v_inv_span, v_x, v_dx,
                v_y, v_dy, out_point, out_seg, out_t):
    """`MapIndex._break_tie` over the entries (point, seg, d², t) [M], grouped by point then
    node: per point the winning node's nearest segment (-1: none) and t, into ``out_*``;
    returns the number of points. Per (point, node) run the entry of least d² (the first of
    equals), its cost sqrt(d²) (∞ beyond a flat end) + HEADING_WEIGHT_M_PER_RAD × |heading
    error|; per point the first run of least cost. The same operations as the numpy version
    (`_vertex_at`, `_point_local`, `_heading_local`, `_wrap`), so the same floats."""
    n = len(point)
    i = 0
    count = 0
    inv_lut = 1.0 / _LUT_STEP_M
    while i < n:
        pt = point[i]
        j = i
        while j < n and point[j] == pt:
            j += 1
        best, win_k, win_t = np.inf, -1, 0.0
        r = i
        first = True
        while r < j:  # one run per node
            node = seg_node[seg[r]]
            near, q = r, r + 1
            while q < j and seg_node[seg[q]] == node:
                if d2[q] < d2[near]:
                    near = q
                q += 1
            k, tk = seg[near], t[near]
            end = seg_end[k]
            if ((end & 1) > 0 and tk <= 0.0) or ((end & 2) > 0 and tk >= 1.0):
                cost = np.inf
            else:
                cost = np.sqrt(d2[near])
            if has_heading:
                s = v_s[seg_vertex[k]] + tk * seg_length[k]
                before = max(s - HEADING_STEP_M, 0.0)
                after = min(s + HEADING_STEP_M, length_m[node])
                xb, yb = _baseline_point(node, before, lut, lut_start, last_segment, v_s,
                                         v_inv_span, v_x, v_dx, v_y, v_dy, inv_lut)
                xa, ya = _baseline_point(node, after, lut, lut_start, last_segment, v_s,
                                         v_inv_span, v_x, v_dx, v_y, v_dy, inv_lut)
                error = (heading[pt] - np.arctan2(ya - yb, xa - xb) + np.pi) % (2 * np.pi) - np.pi
                cost += HEADING_WEIGHT_M_PER_RAD * abs(error)
            if first or cost < best:
                best, win_k, win_t, first = cost, k, tk, False
            r = q
        out_point[count] = pt
        out_seg[count] = win_k if np.isfinite(best) else -1
        out_t[count] = win_t
        count += 1
        i = j
    return count


@njit(cache=True, nogil=True, inline="always")
def _baseline_point(node, s, lut, lut_start, last_segment, v_s, v_inv_span, v_x, v_dx, v_y,
                    v_dy, inv_lut):
    """`MapIndex._point_local` of one node and s (`_vertex_at`'s lookup and steps)."""
    k = min(np.int64(s * inv_lut), lut_start[node + 1] - lut_start[node] - 1)
    i = lut[lut_start[node] + k]
    last = last_segment[node]
    top = len(v_s) - 1
    while i < last and v_s[min(i + 1, top)] <= s:
        i += 1
    frac = (s - v_s[i]) * v_inv_span[i]
    return v_x[i] + frac * v_dx[i], v_y[i] + frac * v_dy[i]


@njit(cache=True, nogil=True, inline="always")
def _point_segment_1(px, py, ax, ay, dx, dy, inv):
    """`_point_segment` of one point and one segment: (d², t), the same operations."""
    wx = px - ax
    wy = py - ay
    t = wx * dx
    t += wy * dy
    t *= inv
    t = min(max(t, 0.0), 1.0)
    wx -= t * dx
    wy -= t * dy
    return wx * wx + wy * wy, t


# ------------------------------------------------------------------------------ geometry kit


def _point_segment(px: np.ndarray, py: np.ndarray, ax: np.ndarray, ay: np.ndarray,
                   dx: np.ndarray, dy: np.ndarray, inv: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Squared distances from points (px, py) to segments a + t·d, and t ∈ [0, 1] (inv =
    1 / |d|², 0 for points); the points broadcast against the segments' arrays (e.g. [n, 1]
    against [n, K])."""
    wx = px - ax
    wy = py - ay
    t = wx * dx
    t += wy * dy
    t *= inv
    np.clip(t, 0.0, 1.0, out=t)
    wx -= t * dx
    wy -= t * dy
    wx *= wx
    wy *= wy
    wx += wy
    return wx, t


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


def _sorted_events(node: np.ndarray, s0: np.ndarray, s1: np.ndarray, fid: np.ndarray,
                   kind: np.ndarray) -> LaneEvents:
    order = np.lexsort((s0, s1, node))
    return LaneEvents(node[order].astype(np.int64), s0[order].astype(np.float64),
                      s1[order].astype(np.float64), fid[order].astype(np.int64),
                      kind[order].astype(np.int64))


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
    axis = np.where(l1 >= l2, np.arctan2(e1[:, 1], e1[:, 0]), np.arctan2(e2[:, 1], e2[:, 0]))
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
