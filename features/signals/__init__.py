"""Per-step signals of plans in a scene: `signals_for(scene, plans) → float32[N, T, S]`.

One function serves both uses (DESIGN §4): the ETL (N = 1, the logged ego path over a whole
log) and online scoring (N candidate plans in the same scene). Everything is vectorised over
plans, steps and agents with numpy; map queries go through `features.geometry.MapIndex`
(precomputed once per map), agent geometry is closed-form (separating-axis box distances,
analytic constant-velocity time to collision). Channel order and units: `features.catalogue`.

Frames: the plan's reference point is the rear axle (nuPlan's ego_pose); agents are boxes
centred on their reference point. Lateral quantities are positive to the left.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
from numba import njit

from features.catalogue import (
    DIST_CAP_M,
    MARGIN_CAP_M,
    NUM_SIGNALS,
    REGION_CAP_M,
    SIGNAL_INDEX,
    TIME_CAP_S,
)
from features.geometry import MapIndex

# Chrysler Pacifica (nuPlan's ego): rear axle → front / back bumper, width (DESIGN §2)
EGO_FRONT_M, EGO_REAR_M, EGO_WIDTH_M = 4.049, 1.127, 2.297
EGO_HALF_LENGTH_M = (EGO_FRONT_M + EGO_REAR_M) / 2
EGO_CENTRE_OFFSET_M = (EGO_FRONT_M - EGO_REAR_M) / 2  # box centre ahead of the rear axle
FOOTPRINT_HALF_DIAGONAL_M = float(np.hypot(EGO_HALF_LENGTH_M, EGO_WIDTH_M / 2))

# Agent category codes used in `AgentTracks.category`
CATEGORY_CODES: dict[str, int] = {
    "vehicle": 0,
    "bicycle": 1,
    "pedestrian": 2,
    "traffic_cone": 3,
    "barrier": 4,
    "czone_sign": 5,
    "generic_object": 6,
}
VEHICLE, BICYCLE, PEDESTRIAN, CONE, BARRIER, CZONE, GENERIC = range(7)
LIGHT_CODES = {"green": 0, "yellow": 1, "red": 2, "unknown": 3}
NO_LIGHT = -1

CORRIDOR_MARGIN_M = 0.3  # lateral clearance counted as "in the ego's path"
DEFAULT_LANE_WIDTH_M = 3.5


@dataclass
class AgentTracks:
    """Other agents over the T steps of a scene, padded to A tracks (``valid`` marks real data).

    Static objects are tracks with zero velocity. All arrays are [T, A] except ``category``,
    ``length`` and ``width`` ([A]).
    """

    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    valid: np.ndarray  # bool
    length: np.ndarray
    width: np.ndarray
    category: np.ndarray  # int codes, CATEGORY_CODES
    on_crosswalk: np.ndarray | None = None  # bool [T, A], filled by `Scene`

    @property
    def num_steps(self) -> int:
        return self.x.shape[0]

    @property
    def num_agents(self) -> int:
        return self.x.shape[1]

    @classmethod
    def empty(cls, steps: int) -> AgentTracks:
        z = np.zeros((steps, 0))
        return cls(
            z,
            z,
            z,
            z,
            z,
            np.zeros((steps, 0), bool),
            np.zeros(0),
            np.zeros(0),
            np.zeros(0, np.int64),
        )


#: Agent groups of the signals, as ranges of category codes (first, last): contiguous once the
#: agents are sorted by code
AGENT_GROUPS: dict[str, tuple[int, int]] = {
    "vehicle": (VEHICLE, VEHICLE),
    "bicycle": (BICYCLE, BICYCLE),
    "pedestrian": (PEDESTRIAN, PEDESTRIAN),
    "vru": (BICYCLE, PEDESTRIAN),
    "static": (CONE, GENERIC),
    "cone": (CONE, CONE),
    "construction": (BARRIER, CZONE),
}


@dataclass(frozen=True)
class _GroupedAgents:
    """The plan-independent agent arrays of a scene, agent-major and sorted by category.

    Agent-major ([A, 1, T], broadcasting against a plan's [N, T]) because every agent channel
    is a reduction over agents: along the leading axis numpy reduces whole [N, T] planes at a
    time, where along a short last axis it loops over N·T rows. Sorting by category code (a
    stable sort: same-category agents keep their order, so argmin ties resolve as before) makes
    each of `AGENT_GROUPS` a contiguous slice, i.e. a view.
    """

    x: np.ndarray  # float64 [A, 1, T] (UTM: differenced in float64 before going to float32)
    y: np.ndarray
    cos: np.ndarray  # float32 [A, 1, T], of the heading
    sin: np.ndarray
    vx: np.ndarray  # float32 [A, 1, T]
    vy: np.ndarray
    speed: np.ndarray
    accel: np.ndarray  # float32 [A, 1, T], d speed / dt
    valid: np.ndarray  # bool [A, 1, T]
    on_crosswalk: np.ndarray  # bool [A, 1, T]
    half_length: np.ndarray  # float32 [A, 1, 1]
    half_width: np.ndarray
    groups: dict[str, slice]  # AGENT_GROUPS → rows

    @classmethod
    def of(cls, a: AgentTracks, speed: np.ndarray, accel: np.ndarray) -> _GroupedAgents:
        order = np.argsort(a.category, kind="stable")
        code = a.category[order]

        def major(v: np.ndarray, dtype: type) -> np.ndarray:  # [T, A] → [A, 1, T]
            return np.ascontiguousarray(v[:, order].T[:, None, :], dtype)

        def per_agent(v: np.ndarray) -> np.ndarray:  # [A] → float32 [A, 1, 1]
            return (v[order] / 2).astype(np.float32)[:, None, None]

        f32 = np.float32
        groups = {
            name: slice(
                int(np.searchsorted(code, first, "left")), int(np.searchsorted(code, last, "right"))
            )
            for name, (first, last) in AGENT_GROUPS.items()
        }
        return cls(
            major(a.x, np.float64),
            major(a.y, np.float64),
            major(np.cos(a.heading), f32),
            major(np.sin(a.heading), f32),
            major(a.vx, f32),
            major(a.vy, f32),
            major(speed, f32),
            major(accel, f32),
            major(a.valid, bool),
            major(a.on_crosswalk, bool),
            per_agent(a.length),
            per_agent(a.width),
            groups,
        )


@dataclass
class Scene:
    """Everything a plan is scored against: the map, the agents' states and the traffic lights
    at each step of the horizon (known futures: the paper's and PDM's assumption), the route.
    """

    index: MapIndex
    agents: AgentTracks
    dt_s: float = 0.05
    lights: dict[int, np.ndarray] = field(default_factory=dict)  # connector node → status [T]
    route_mask: np.ndarray | None = None  # bool [num_nodes]
    _agent_accel: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        a = self.agents
        if a.on_crosswalk is None:
            if a.num_agents:
                xy = np.stack([a.x.ravel(), a.y.ravel()], -1)
                inside = self.index.signed_distance("crosswalks", xy, cap=1.0) > 0
                a.on_crosswalk = inside.reshape(a.x.shape) & a.valid & (a.category == PEDESTRIAN)
            else:
                a.on_crosswalk = np.zeros(a.x.shape, bool)
        speed = np.hypot(a.vx, a.vy)
        self._agent_accel = (
            np.gradient(speed, self.dt_s, axis=0) if a.num_steps > 1 else np.zeros_like(speed)
        ).astype(np.float32)
        self._grouped_agents = _GroupedAgents.of(a, speed, self._agent_accel)
        self._light_table = self._build_light_table()

    def window(self, first: int, steps: int) -> Scene:
        """The same scene restricted to steps [first, first + steps) (agents that never appear
        in the window are dropped)."""
        a = self.agents
        sl = slice(first, first + steps)
        keep = np.flatnonzero(a.valid[sl].any(0))
        sub = AgentTracks(
            a.x[sl][:, keep],
            a.y[sl][:, keep],
            a.heading[sl][:, keep],
            a.vx[sl][:, keep],
            a.vy[sl][:, keep],
            a.valid[sl][:, keep],
            a.length[keep],
            a.width[keep],
            a.category[keep],
            a.on_crosswalk[sl][:, keep],
        )
        lights = {k: v[sl] for k, v in self.lights.items()}
        return Scene(self.index, sub, self.dt_s, lights, self.route_mask)

    def _build_light_table(self) -> tuple[np.ndarray, np.ndarray]:
        """(sorted connector nodes [L], status codes [T, L]) for vectorised lookups."""
        nodes = np.array(sorted(self.lights), dtype=np.int64)
        steps = self.agents.num_steps
        table = np.full((steps, len(nodes)), NO_LIGHT, np.int8)
        for j, n in enumerate(nodes):
            table[:, j] = self.lights[int(n)][:steps]
        return nodes, table

    def light_status(self, t: np.ndarray, node: np.ndarray) -> np.ndarray:
        """Status code of connector ``node`` at step ``t`` (NO_LIGHT where it has none)."""
        nodes, table = self._light_table
        if len(nodes) == 0:
            return np.full(node.shape, NO_LIGHT, np.int8)
        j = np.clip(np.searchsorted(nodes, node), 0, len(nodes) - 1)
        hit = nodes[j] == node
        return np.where(hit, table[np.clip(t, 0, table.shape[0] - 1), j], NO_LIGHT)


@dataclass
class Plans:
    """N candidate plans of T steps: rear-axle pose, speed and longitudinal acceleration."""

    x: np.ndarray  # [N, T] float64
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    accel: np.ndarray

    @classmethod
    def from_array(cls, plans: np.ndarray, dt_s: float = 0.05) -> Plans:
        """``plans`` [N, T, 3] (x, y, heading) or [N, T, 5] (… speed, accel_lon)."""
        p = np.asarray(plans, dtype=np.float64)
        if p.ndim != 3 or p.shape[2] not in (3, 5):
            raise ValueError(
                f"plans: expected an array [N, T, 3] or [N, T, 5] "
                f"(x, y, heading[, speed, accel_lon]), got shape {p.shape}"
            )
        if not np.isfinite(p).all():
            raise ValueError("plans: contains NaN or inf")
        if p.shape[2] == 5:
            return cls(p[..., 0], p[..., 1], p[..., 2], p[..., 3], p[..., 4])
        speed, accel = speed_from_poses(p[..., 0], p[..., 1], p[..., 2], dt_s)
        return cls(p[..., 0], p[..., 1], p[..., 2], speed, accel)

    @property
    def shape(self) -> tuple[int, int]:
        return self.x.shape


def speed_from_poses(
    x: np.ndarray, y: np.ndarray, heading: np.ndarray, dt_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Signed speed along the heading and its derivative, by central differences ([N, T])."""
    vx, vy = np.gradient(x, dt_s, axis=-1), np.gradient(y, dt_s, axis=-1)
    speed = vx * np.cos(heading) + vy * np.sin(heading)
    return speed, np.gradient(speed, dt_s, axis=-1)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def signals_for(scene: Scene, plans: Plans | np.ndarray, aux: dict | None = None) -> np.ndarray:
    """Signals of every plan at every step: float32 [N, T, S], channel order `SIGNAL_NAMES`.

    ``plans`` have the same T as the scene's agents (step t of a plan happens at step t of
    the scene). Window-relative channels (``progress``, ``lateral_from_start_lane``) are taken
    relative to step 0. If ``aux`` is given it receives the lane association per step
    (``node``, ``lateral``, ``width``: [N, T]) so a caller can re-base windows of a long plan.
    """
    if not isinstance(plans, Plans):
        plans = Plans.from_array(plans, scene.dt_s)
    n, t = plans.shape
    if t != scene.agents.num_steps:
        raise ValueError(f"plans have {t} steps but the scene has {scene.agents.num_steps}")
    out = np.empty((n, t, NUM_SIGNALS), np.float32)
    ctx = _kinematics(plans, scene.dt_s, out)
    _map_signals(scene, plans, ctx, out)
    _agent_signals(scene, plans, ctx, out)
    if aux is not None:
        aux.update(node=ctx["node"], lateral=ctx["lateral"], width=ctx["lane_width"])
    return out


def _put(out: np.ndarray, name: str, value: np.ndarray) -> None:
    out[..., SIGNAL_INDEX[name]] = value


# ------------------------------------------------------------------------------ ego kinematics


def _kinematics(p: Plans, dt: float, out: np.ndarray) -> dict:
    # np.unwrap changes nothing unless a step turns by π or more (or is NaN): skip it then
    turns = np.abs(np.diff(p.heading, axis=-1))
    heading = p.heading if (turns < np.pi).all() else np.unwrap(p.heading, axis=-1)
    yaw_rate = _d_dt(heading, dt)
    yaw_accel = _d_dt(yaw_rate, dt)
    jerk = _d_dt(p.accel, dt)
    ds = np.hypot(np.diff(p.x, axis=-1), np.diff(p.y, axis=-1))
    progress = np.concatenate([np.zeros((p.x.shape[0], 1)), np.cumsum(ds, axis=-1)], axis=-1)
    moving = np.abs(p.speed) > 0.5
    curvature = np.where(moving, yaw_rate / np.where(moving, p.speed, 1.0), 0.0)
    _put(out, "speed", p.speed)
    _put(out, "accel_lon", p.accel)
    _put(out, "accel_lat", p.speed * yaw_rate)
    _put(out, "jerk_lon", jerk)
    _put(out, "yaw_rate", yaw_rate)
    _put(out, "yaw_accel", yaw_accel)
    _put(out, "path_curvature", curvature)
    _put(out, "progress", progress)
    c, s = np.cos(p.heading), np.sin(p.heading)
    cx = p.x + c * EGO_CENTRE_OFFSET_M  # footprint centre
    cy = p.y + s * EGO_CENTRE_OFFSET_M
    return {"cos": c, "sin": s, "cx": cx, "cy": cy, "curvature": curvature}


def _d_dt(f: np.ndarray, dt: float) -> np.ndarray:
    """Time derivative along the last axis, as ``np.gradient(f, dt, axis=-1)`` computes it
    (central differences inside, one-sided at the ends) without its per-call overhead."""
    if f.shape[-1] < 2 or not np.issubdtype(f.dtype, np.inexact):
        return np.gradient(f, dt, axis=-1)  # its errors and integer handling
    out = np.empty_like(f)
    out[..., 1:-1] = (f[..., 2:] - f[..., :-2]) / (2.0 * dt)
    out[..., 0] = (f[..., 1] - f[..., 0]) / dt
    out[..., -1] = (f[..., -1] - f[..., -2]) / dt
    return out


def footprint_corners(p: Plans) -> np.ndarray:
    """Ego footprint corners [N, T, 4, 2] (front-left, front-right, rear-right, rear-left)."""
    return _footprint_corners(p.x, p.y, np.cos(p.heading), np.sin(p.heading))


def _footprint_corners(x: np.ndarray, y: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """`footprint_corners` from the rear-axle positions and the heading's cosine and sine."""
    c, s = c[..., None], s[..., None]
    lon = np.array([EGO_FRONT_M, EGO_FRONT_M, -EGO_REAR_M, -EGO_REAR_M])
    lat = np.array([EGO_WIDTH_M, -EGO_WIDTH_M, -EGO_WIDTH_M, EGO_WIDTH_M]) / 2
    return np.stack([x[..., None] + c * lon - s * lat, y[..., None] + s * lon + c * lat], -1)


# ------------------------------------------------------------------------------ ego vs map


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


# ------------------------------------------------------------------------------ ego vs agents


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
                    if valid and np.float32(np.hypot(dx, dy)) < np.float32(20.0):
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
                centre = np.float32(np.hypot(lon, lat))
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
