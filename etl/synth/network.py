"""Synthetic road networks in nuPlan's map model: the types (location style, lanes and lane
connectors, intersections, crosswalks, the whole town) and the polyline geometry they are
built from and driven on.

Everything here is pure geometry in the projected (metre) CRS of the location; the towns are
assembled in `etl.synth.towns`, and `etl.synth.layers` turns a network into GeoPackage layers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from common import fpmath as fmath
from common import fpnumpy as fnp

SAMPLE_M = 1.0  # spacing of centre-line samples


@dataclass(frozen=True)
class LocationStyle:
    """How roads look in one location (values inspired by the real nuPlan cities)."""

    map_name: str  # nuPlan map name, log.map_version
    log_location: str  # log.location
    map_version: str
    epsg: int
    origin_xy: tuple[float, float]  # UTM easting/northing of the town's south-west corner
    grid: tuple[int, int]  # nodes in x, y
    spacing_m: tuple[float, float]  # node spacing range
    lanes: tuple[int, ...]  # lanes per direction to draw from
    lane_width_m: tuple[float, float]
    speed_limits_mps: tuple[float, ...]
    signal_fraction: float  # share of intersections with traffic lights
    wiggle_m: float  # amplitude of road curvature between nodes
    corner_radius_m: float


@dataclass
class Lane:
    """A lane or a lane connector, with its centre line sampled every ~1 m (rear-axle path)."""

    fid: int
    centre: np.ndarray  # [K, 2] metres, projected CRS
    width_m: float
    speed_limit_mps: float
    lane_group_fid: int  # roadblock (lane group) or lane-group-connector fid
    lane_index: int = 0  # 0 = leftmost
    is_connector: bool = False
    exit_lane_fid: int = -1  # connectors: upstream lane
    entry_lane_fid: int = -1  # connectors: downstream lane
    turn: str = "STRAIGHT"
    intersection_fid: int = -1  # connectors: the intersection they cross
    stop_line_fid: int = -1  # lanes: stop line at their end, if any
    successors: list[int] = field(default_factory=list)
    predecessors: list[int] = field(default_factory=list)
    left_fid: int = -1  # adjacent lane in the same group (lanes only)
    right_fid: int = -1
    crosswalks: list[tuple[float, float, int]] = field(default_factory=list)  # (s0, s1, fid)
    s: np.ndarray = field(init=False)  # [K] cumulative arc length
    heading: np.ndarray = field(init=False)  # [K]
    kappa: np.ndarray = field(init=False)  # [K] signed curvature dθ/ds, 1/m (left +, smoothed)
    curvature: np.ndarray = field(init=False)  # [K] |kappa|

    def __post_init__(self) -> None:
        self.s = _arclength(self.centre)
        self.heading = _headings(self.centre)
        k = np.gradient(np.unwrap(self.heading)) / np.maximum(np.gradient(self.s), 1e-6)
        self.kappa = fnp.convolve(k, np.ones(5) / 5, mode="same")
        self.curvature = np.abs(self.kappa)

    @property
    def length_m(self) -> float:
        return float(self.s[-1])


@dataclass
class Intersection:
    fid: int
    node: int
    polygon: Polygon
    signalised: bool
    approaches: dict[int, int] = field(default_factory=dict)  # in lane group → phase (0/1)
    stop_lines: list[int] = field(default_factory=list)


@dataclass
class Crosswalk:
    fid: int
    polygon: Polygon
    intersection_fid: int
    axis: np.ndarray  # [2, 2] kerb points on the road's left (+1) and right (-1) side
    road: int
    at_start: bool  # the crosswalk is at the road's node a (else at node b)


@dataclass
class RoadNetwork:
    """A whole synthetic town."""

    style: LocationStyle
    lanes: dict[int, Lane]
    lane_groups: dict[int, list[int]]  # roadblock fid → lane fids, left to right
    lane_group_connectors: dict[int, tuple[int, int, int]]  # fid → (from group, to group, isec)
    intersections: dict[int, Intersection]
    stop_lines: dict[int, tuple[Polygon, str, int]]  # fid → (polygon, type name, lane fid)
    crosswalks: dict[int, Crosswalk]
    walkways: list[Polygon]
    walk_paths: dict[tuple[int, int], np.ndarray]  # (road, side ±1) → kerb-side path [K, 2], a→b
    road_polygons: list[Polygon]
    carparks: list[Polygon]
    parking_spots: np.ndarray  # [P, 3] x, y, heading of parked-car stalls
    shoulders: list[Polygon]
    boundaries: list[tuple[int, LineString, int]]  # (fid, line, type fid)
    lane_boundaries: dict[int, tuple[int, int]]  # lane fid → (left, right) boundary fid
    group_ends: dict[int, tuple[int, int]] = field(default_factory=dict)  # group → (from, to) node

    def drivable_area(self) -> Polygon:
        parts = self.road_polygons + [i.polygon for i in self.intersections.values()]
        return shapely.union_all(parts + self.carparks + self.shoulders)


# ------------------------------------------------------------------------------------ geometry


def _arclength(xy: np.ndarray) -> np.ndarray:
    d = fnp.hypot(*np.diff(xy, axis=0).T)
    return np.concatenate([[0.0], np.cumsum(d)])


def _headings(xy: np.ndarray) -> np.ndarray:
    d = np.gradient(xy, axis=0)
    return fnp.arctan2(d[:, 1], d[:, 0])


def resample(xy: np.ndarray, step: float = SAMPLE_M) -> np.ndarray:
    """Resample a polyline at (nearly) uniform arc-length spacing."""
    s = _arclength(xy)
    n = max(int(np.ceil(s[-1] / step)), 1) + 1
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s, xy[:, 0]), np.interp(t, s, xy[:, 1])])


def offset(xy: np.ndarray, d: float | np.ndarray) -> np.ndarray:
    """Offset a polyline by ``d`` metres to its left (negative = right)."""
    h = _headings(xy)
    normal = np.column_stack([-fnp.sin(h), fnp.cos(h)])
    return xy + normal * np.asarray(d)[..., None]


def bezier(p0: np.ndarray, h0: float, p1: np.ndarray, h1: float, k: float = 0.42) -> np.ndarray:
    """Cubic Bézier from p0 (heading h0) to p1 (heading h1), sampled every ~0.5 m."""
    dist = float(fnp.hypot(*(p1 - p0)))
    c0 = p0 + k * dist * np.array([fnp.cos(h0), fnp.sin(h0)])
    c1 = p1 - k * dist * np.array([fnp.cos(h1), fnp.sin(h1)])
    t = np.linspace(0.0, 1.0, max(int(dist / 0.5), 8))[:, None]
    r = 1 - t  # powers as products: numpy's power kernel depends on the CPU (common.fpmath)
    pts = r * r * r * p0 + 3 * r * r * t * c0 + 3 * r * t * t * c1 + t * t * t * p1
    return resample(pts, 0.5)


def strip(left: np.ndarray, right: np.ndarray) -> Polygon:
    """Polygon between two polylines of the same direction."""
    return shapely.make_valid(Polygon(np.vstack([left, right[::-1]]))).buffer(0)


def _wrap(a: np.ndarray | float) -> np.ndarray | float:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def _fillet(a: np.ndarray, corner: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    """Polyline a → corner → b with the corner replaced by a circular arc of ``radius``."""
    u = (a - corner) / fmath.hypot(*(a - corner))  # no BLAS dot: its kernel depends on the CPU
    v = (b - corner) / fmath.hypot(*(b - corner))
    half = fnp.arccos(np.clip(u[0] * v[0] + u[1] * v[1], -1, 1)) / 2
    t = radius / fnp.tan(half)  # tangent length from the corner
    p, q = corner + u * t, corner + v * t
    bis = (u + v) / fmath.hypot(*(u + v))
    centre = corner + bis * radius / fnp.sin(half)
    a0, a1 = fnp.arctan2(*(p - centre)[::-1]), fnp.arctan2(*(q - centre)[::-1])
    da = _wrap(a1 - a0)
    ang = a0 + np.linspace(0, 1, max(int(abs(da) * radius), 4)) * da
    arc = centre + radius * np.column_stack([fnp.cos(ang), fnp.sin(ang)])
    return resample(np.vstack([a, arc, b]))


# ------------------------------------------------------------------------- positions on a lane


def pose_on(lane: Lane, s: float, d: float = 0.0) -> tuple[float, float, float]:
    x = np.interp(s, lane.s, lane.centre[:, 0])
    y = np.interp(s, lane.s, lane.centre[:, 1])
    h = _interp_angle(s, lane.s, lane.heading)
    return x - d * fmath.sin(h), y + d * fmath.cos(h), h


def project(lane: Lane, xy: np.ndarray) -> float:
    """Arc length of the point of ``lane``'s centre line nearest to ``xy``."""
    i = int(np.argmin(fnp.hypot(*(lane.centre - xy).T)))
    best, best_d = float(lane.s[i]), math.inf
    for j in (i - 1, i):  # the two segments around the nearest vertex
        if j < 0 or j + 1 >= len(lane.centre):
            continue
        p, q = lane.centre[j], lane.centre[j + 1]
        seg = q - p
        along = (xy[0] - p[0]) * seg[0] + (xy[1] - p[1]) * seg[1]  # no BLAS dot (as above)
        u = float(np.clip(along / max(seg[0] * seg[0] + seg[1] * seg[1], 1e-12), 0.0, 1.0))
        d = float(fnp.hypot(*(p + u * seg - xy)))
        if d < best_d:
            best, best_d = float(lane.s[j] + u * (lane.s[j + 1] - lane.s[j])), d
    return best


def _interp_angle(s: float, s_arr: np.ndarray, ang: np.ndarray) -> float:
    c = np.interp(s, s_arr, fnp.cos(ang))
    si = np.interp(s, s_arr, fnp.sin(ang))
    return fmath.atan2(si, c)
