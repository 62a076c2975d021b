"""nuPlan's closed-loop score (CLS) as pure functions of arrays (DESIGN §7).

A scenario's score is, as in nuPlan's ``closed_loop_*_weighted_average`` aggregator::

    score = Π multipliers × Σ wᵢ·sᵢ / Σ wᵢ
    multipliers: no_ego_at_fault_collisions ∈ {0, 0.5, 1}, drivable_area_compliance ∈ {0, 1},
                 driving_direction_compliance ∈ {0, 0.5, 1}, ego_is_making_progress ∈ {0, 1}
    weighted:    ego_progress_along_expert_route (5), time_to_collision_within_bound (5),
                 speed_limit_compliance (4), ego_is_comfortable (2)

Every definition follows the nuPlan devkit's metric code (``nuplan/planning/metrics/``: the
``state_extractors`` filters, ``within_bound_metric_base``, the collision classification of
``no_ego_at_fault_collisions``, the box propagation of ``time_to_collision_within_bound``, …)
and the thresholds of its simulation_metric configs, which are constants here because they
define the benchmark. `tests/evaluation/test_metrics.py` checks the values against the
devkit's own metric test scenes.

Conventions:

* Arrays are over the T steps of a scenario (``[T]``) or its agents (``[T, A]``).
* Units are SI; angles are radians, counter-clockwise; the map frame is the map's projected CRS.
* `EgoTrajectory` holds what a nuPlan ``EgoState`` holds: the rear-axle pose, and the rear-axle
  velocity and acceleration in the ego frame (x forward, y left).
* The ego box is nuPlan's Chrysler Pacifica, centred `EGO_CENTRE_OFFSET_M` ahead of the rear
  axle. Agents are `features.signals.AgentTracks`: boxes centred on (x, y).

The metrics that need the map take per-step arrays (`drivable_area_compliance`,
`driving_direction_compliance`, `speed_limit_compliance`, `progress_along_expert_route`). The
adapters at the end compute those arrays with `features.geometry.MapIndex`, and
`scenario_metrics` puts everything together for the simulator.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import shapely
from scipy.signal import savgol_filter

from features.geometry import CORRIDOR_TOLERANCE_M, MapIndex
from features.signals import (
    BICYCLE,
    CONE,
    EGO_CENTRE_OFFSET_M,
    EGO_FRONT_M,
    EGO_REAR_M,
    EGO_WIDTH_M,
    PEDESTRIAN,
    VEHICLE,
    AgentTracks,
    Plans,
)

# ------------------------------------------------------------ nuPlan's definitions (configs)

EGO_LENGTH_M = EGO_FRONT_M + EGO_REAR_M  # 5.176 m

# comfort (ego_*_statistics.yaml): every filtered value strictly inside its bounds
MIN_LON_ACCEL_MPS2, MAX_LON_ACCEL_MPS2 = -4.05, 2.40
MAX_ABS_LAT_ACCEL_MPS2 = 4.89
MAX_ABS_JERK_MPS3 = 8.37
MAX_ABS_LON_JERK_MPS3 = 4.13
MAX_ABS_YAW_RATE_RPS = 0.95
MAX_ABS_YAW_ACCEL_RPS2 = 1.93

# collisions (no_ego_at_fault_collisions.py, idm/utils.py)
STOPPED_EGO_SPEED_MPS = 5e-2  # ego at or below: a "stopped ego" collision
STOPPED_TRACK_SPEED_MPS = 5e-3  # agent at or below: a "stopped track" collision (and TTC's ego)
AHEAD_ANGLE_RAD = math.radians(20.0)  # bearing from the ego heading below this: ahead
BEHIND_ANGLE_RAD = math.radians(150.0)  # above this: behind
MAX_COLLISIONS = {"vru": 0, "vehicle": 0, "object": 1}  # allowed at-fault collisions per class

# time to collision (time_to_collision_within_bound_statistics.yaml)
TTC_STEP_S, TTC_HORIZON_S, LEAST_MIN_TTC_S = 0.1, 3.0, 0.95

# map-dependent ones
MAX_DRIVABLE_VIOLATION_M = 0.3
DIRECTION_COMPLIANCE_M, DIRECTION_VIOLATION_M, DIRECTION_HORIZON_S = 2.0, 6.0, 1.0
MAX_OVERSPEED_MPS = 2.23
SCORE_PROGRESS_THRESHOLD_M = 2.0
MIN_PROGRESS_RATIO = 0.2

# the score
CLS_MULTIPLIERS = ("no_ego_at_fault_collisions", "drivable_area_compliance",
                   "driving_direction_compliance", "ego_is_making_progress")
CLS_WEIGHTS: dict[str, float] = {"ego_progress_along_expert_route": 5.0,
                                 "time_to_collision_within_bound": 5.0,
                                 "speed_limit_compliance": 4.0, "ego_is_comfortable": 2.0}


# ----------------------------------------------------------------------------------- the ego


@dataclass(frozen=True)
class EgoTrajectory:
    """Ego states over T steps, as nuPlan's ``EgoState`` holds them; arrays [T] float64.

    ``vx``/``vy`` and ``ax``/``ay`` are the rear axle's velocity (m/s) and acceleration (m/s²)
    in the ego frame (x forward, y left), nuPlan's ``rear_axle_velocity_2d`` and
    ``rear_axle_acceleration_2d``. ``angular_velocity`` (rad/s) and ``angular_acceleration``
    (rad/s²) are the state's own: they only shift the acceleration to the box centre, as
    nuPlan's ``center_acceleration_2d`` does. Times are strictly increasing, equally spaced.
    """

    time_s: np.ndarray
    x: np.ndarray  # m, rear axle, map frame
    y: np.ndarray
    heading: np.ndarray  # rad
    vx: np.ndarray
    vy: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    angular_velocity: np.ndarray | None = None  # None: zeros (the devkit's test scenes)
    angular_acceleration: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.time_s, dtype=np.float64).reshape(-1)
        for name in ("time_s", "x", "y", "heading", "vx", "vy", "ax", "ay",
                     "angular_velocity", "angular_acceleration"):
            value = getattr(self, name)
            value = np.zeros_like(t) if value is None else np.asarray(value, dtype=np.float64)
            if value.shape != t.shape:
                raise ValueError(f"EgoTrajectory.{name}: expected shape {t.shape} (as time_s), "
                                 f"got {value.shape}")
            object.__setattr__(self, name, value)
        if len(t) > 1 and not (np.diff(t) > 0).all():
            raise ValueError("EgoTrajectory.time_s: expected strictly increasing times")

    @classmethod
    def from_poses(cls, time_s: np.ndarray, x: np.ndarray, y: np.ndarray,
                   heading: np.ndarray) -> EgoTrajectory:
        """States from rear-axle poses alone: velocities, accelerations and yaw rates by
        central differences (``np.gradient``), rotated into the ego frame."""
        t = np.asarray(time_s, dtype=np.float64)
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        h = np.unwrap(np.asarray(heading, dtype=np.float64))
        if len(t) < 2:
            raise ValueError(f"EgoTrajectory.from_poses: expected at least 2 poses, got {len(t)}")
        gvx, gvy = np.gradient(x, t), np.gradient(y, t)
        gax, gay = np.gradient(gvx, t), np.gradient(gvy, t)
        c, s = np.cos(h), np.sin(h)
        yaw_rate = np.gradient(h, t)
        return cls(t, x, y, np.asarray(heading, dtype=np.float64),
                   vx=c * gvx + s * gvy, vy=-s * gvx + c * gvy,
                   ax=c * gax + s * gay, ay=-s * gax + c * gay,
                   angular_velocity=yaw_rate, angular_acceleration=np.gradient(yaw_rate, t))

    @classmethod
    def from_plan(cls, plans: Plans, dt_s: float) -> EgoTrajectory:
        """States of a one-plan `Plans` (rear-axle pose, signed speed, longitudinal
        acceleration; [1, T]) stepped every ``dt_s``: a kinematic bicycle's, with no lateral
        velocity and lateral acceleration speed × yaw rate."""
        if plans.x.ndim != 2 or plans.x.shape[0] != 1:
            raise ValueError(f"EgoTrajectory.from_plan: expected one plan [1, T], got "
                             f"{plans.x.shape}")
        x, y, heading, speed, accel = (np.asarray(v[0], dtype=np.float64) for v in (
            plans.x, plans.y, plans.heading, plans.speed, plans.accel))
        t = np.arange(len(x)) * dt_s
        h = np.unwrap(heading)
        rate = np.gradient(h, t) if len(t) > 1 else np.zeros_like(t)
        rate_dot = np.gradient(rate, t) if len(t) > 1 else np.zeros_like(t)
        return cls(t, x, y, heading, vx=speed, vy=np.zeros_like(speed), ax=accel,
                   ay=speed * rate, angular_velocity=rate, angular_acceleration=rate_dot)

    @property
    def num_steps(self) -> int:
        return len(self.time_s)

    @property
    def speed(self) -> np.ndarray:
        """m/s [T]: nuPlan's ``dynamic_car_state.speed``, |rear-axle velocity|."""
        return np.hypot(self.vx, self.vy)

    @property
    def centre_xy(self) -> np.ndarray:
        """[T, 2] m: the centre of the ego box (nuPlan's ``ego_state.center``)."""
        return np.column_stack([self.x + EGO_CENTRE_OFFSET_M * np.cos(self.heading),
                                self.y + EGO_CENTRE_OFFSET_M * np.sin(self.heading)])

    @property
    def corners_xy(self) -> np.ndarray:
        """[T, 4, 2] m: the ego box's corners FL, RL, RR, FR (nuPlan's ``all_corners``)."""
        c = self.centre_xy
        return box_corners(c[:, 0], c[:, 1], self.heading, EGO_LENGTH_M, EGO_WIDTH_M)


# --------------------------------------------------------- kinematics (state_extractors.py)


def _check_steps(ego: EgoTrajectory, needed: int, what: str) -> None:
    if ego.num_steps < needed:
        raise ValueError(f"{what}: needs at least {needed} ego states (the devkit's "
                         f"Savitzky–Golay filter), got {ego.num_steps}")


def _filtered_acceleration(values: np.ndarray) -> np.ndarray:
    """nuPlan's ``extract_ego_acceleration``: Savitzky–Golay, order 2, window min(8, T)."""
    return np.round(savgol_filter(values, polyorder=2, window_length=min(8, len(values))), 8)


def _derivative(values: np.ndarray, time_s: np.ndarray, window: int, order: int,
                deriv: int) -> np.ndarray:
    """nuPlan's ``approximate_derivatives``: Savitzky–Golay derivative at the mean step."""
    return savgol_filter(values, polyorder=order, window_length=min(window, len(values)),
                         deriv=deriv, delta=float(np.diff(time_s).mean()))


def _phase_unwrap(heading: np.ndarray) -> np.ndarray:
    """nuPlan's ``phase_unwrap``: successive headings differ by at most π."""
    turns = np.zeros_like(heading)
    turns[1:] = np.cumsum(np.round(np.diff(heading) / (2 * np.pi)))
    return heading - 2 * np.pi * turns


def _centre_lon_acceleration(ego: EgoTrajectory) -> np.ndarray:
    """x of nuPlan's ``center_acceleration_2d`` (``get_acceleration_shifted``: the rear-axle
    acceleration plus the centre offset × (ω² + α), both terms along x, as the devkit has it)."""
    return ego.ax + EGO_CENTRE_OFFSET_M * (ego.angular_velocity ** 2 + ego.angular_acceleration)


def lon_acceleration(ego: EgoTrajectory) -> np.ndarray:
    """m/s² [T]: filtered longitudinal acceleration of the box centre (ego_lon_acceleration)."""
    _check_steps(ego, 3, "lon_acceleration")
    return _filtered_acceleration(_centre_lon_acceleration(ego))


def lat_acceleration(ego: EgoTrajectory) -> np.ndarray:
    """m/s² [T]: filtered lateral acceleration, + left (ego_lat_acceleration)."""
    _check_steps(ego, 3, "lat_acceleration")
    return _filtered_acceleration(ego.ay)


def acceleration(ego: EgoTrajectory) -> np.ndarray:
    """m/s² [T]: filtered |rear-axle acceleration| (ego_acceleration)."""
    _check_steps(ego, 3, "acceleration")
    return _filtered_acceleration(np.hypot(ego.ax, ego.ay))


def _jerk_of(filtered: np.ndarray, time_s: np.ndarray) -> np.ndarray:
    """nuPlan's ``extract_ego_jerk``: derivative (order 2, window min(15, T)) of a filtered
    acceleration."""
    return np.round(_derivative(filtered, time_s, window=15, order=2, deriv=1), 8)


def jerk(ego: EgoTrajectory) -> np.ndarray:
    """m/s³ [T]: derivative of the filtered acceleration magnitude (ego_jerk)."""
    return _jerk_of(acceleration(ego), ego.time_s)


def lon_jerk(ego: EgoTrajectory) -> np.ndarray:
    """m/s³ [T]: derivative of the filtered longitudinal acceleration (ego_lon_jerk)."""
    return _jerk_of(lon_acceleration(ego), ego.time_s)


def lat_jerk(ego: EgoTrajectory) -> np.ndarray:
    """m/s³ [T]: derivative of the filtered lateral acceleration (ego_lat_jerk)."""
    return _jerk_of(lat_acceleration(ego), ego.time_s)


def yaw_rate(ego: EgoTrajectory) -> np.ndarray:
    """rad/s [T]: Savitzky–Golay derivative (order 2, window min(5, T)) of the unwrapped
    heading (ego_yaw_rate)."""
    _check_steps(ego, 3, "yaw_rate")
    rate = _derivative(_phase_unwrap(ego.heading), ego.time_s, window=5, order=2, deriv=1)
    return np.round(rate, 8)


def yaw_acceleration(ego: EgoTrajectory) -> np.ndarray:
    """rad/s² [T]: second derivative (order 3, window min(5, T)) of the unwrapped heading
    (ego_yaw_acceleration)."""
    _check_steps(ego, 4, "yaw_acceleration")
    accel = _derivative(_phase_unwrap(ego.heading), ego.time_s, window=5, order=3, deriv=2)
    return np.round(accel, 8)


def mean_speed(ego: EgoTrajectory) -> float:
    """m/s: mean |rear-axle velocity| over the scenario (ego_mean_speed)."""
    return float(np.mean(ego.speed))


def summary_statistics(values: np.ndarray) -> dict[str, float]:
    """MAX, MIN, MEAN and P90 of a time series, as the devkit's ``metric_base`` reports them.

    P90 is the devkit's ``np.nanpercentile(values, 90, method='closest_observation')`` as the
    numpy it pins computed it (numpy < 2): index n·q − 1.5, rounded down only when that lands
    on an even integer. numpy ≥ 2 rounds the other way at such ties.
    """
    v = np.asarray(values, dtype=np.float64)
    finite = np.sort(v[~np.isnan(v)])
    index = len(finite) * 0.9 - 1.5
    below = math.floor(index)
    pick = below if index == below and below % 2 == 0 else below + 1
    p90 = float(finite[min(max(pick, 0), len(finite) - 1)]) if len(finite) else math.nan
    return {"max": float(np.nanmax(v)), "min": float(np.nanmin(v)),
            "mean": float(np.nanmean(v)), "p90": p90}


def within_bounds(values: np.ndarray, low: float = -math.inf, high: float = math.inf) -> bool:
    """Every value strictly between the bounds (``WithinBoundMetricBase._compute_within_bound``)."""
    v = np.asarray(values)
    return bool(np.all((v > low) & (v < high)))


def comfort_checks(ego: EgoTrajectory) -> dict[str, bool]:
    """The six within-bound checks that ego_is_comfortable combines."""
    return {
        "ego_lon_acceleration": within_bounds(lon_acceleration(ego), MIN_LON_ACCEL_MPS2,
                                              MAX_LON_ACCEL_MPS2),
        "ego_lat_acceleration": within_bounds(lat_acceleration(ego), -MAX_ABS_LAT_ACCEL_MPS2,
                                              MAX_ABS_LAT_ACCEL_MPS2),
        "ego_jerk": within_bounds(jerk(ego), -MAX_ABS_JERK_MPS3, MAX_ABS_JERK_MPS3),
        "ego_lon_jerk": within_bounds(lon_jerk(ego), -MAX_ABS_LON_JERK_MPS3,
                                      MAX_ABS_LON_JERK_MPS3),
        "ego_yaw_rate": within_bounds(yaw_rate(ego), -MAX_ABS_YAW_RATE_RPS, MAX_ABS_YAW_RATE_RPS),
        "ego_yaw_acceleration": within_bounds(yaw_acceleration(ego), -MAX_ABS_YAW_ACCEL_RPS2,
                                              MAX_ABS_YAW_ACCEL_RPS2),
    }


def is_comfortable(ego: EgoTrajectory) -> bool:
    """ego_is_comfortable: all six comfort checks pass."""
    return all(comfort_checks(ego).values())


# ------------------------------------------------------------------------------------- boxes


def box_corners(cx: np.ndarray, cy: np.ndarray, heading: np.ndarray, length: np.ndarray | float,
                 width: np.ndarray | float) -> np.ndarray:
    """[..., 4, 2] corners FL, RL, RR, FR of boxes centred on (cx, cy)."""
    c, s = np.cos(heading)[..., None], np.sin(heading)[..., None]
    half_l = (np.asarray(length, dtype=np.float64) / 2)[..., None] * np.array([1, -1, -1, 1])
    half_w = (np.asarray(width, dtype=np.float64) / 2)[..., None] * np.array([1, 1, -1, -1])
    return np.stack([cx[..., None] + c * half_l - s * half_w,
                     cy[..., None] + s * half_l + c * half_w], axis=-1)


def _boxes_collide(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...]) -> np.ndarray:
    """nuPlan's ``in_collision`` for pairs of boxes (cx, cy, heading, length, width), arrays
    broadcast to [P]: the bounding circles overlap and the polygons intersect (touching counts)."""
    both = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (*a, *b)))
    a, b = both[:5], both[5:]
    out = np.zeros(a[0].shape, dtype=bool)
    near = (np.hypot(a[0] - b[0], a[1] - b[1])
            < (np.hypot(a[3], a[4]) + np.hypot(b[3], b[4])) / 2)
    if near.any():
        pa = shapely.polygons(box_corners(*(v[near] for v in a)))
        pb = shapely.polygons(box_corners(*(v[near] for v in b)))
        out[near] = shapely.intersects(pa, pb)
    return out


def _agent_speed(agents: AgentTracks) -> np.ndarray:
    """m/s [T, A]: |velocity| of agents; 0 for static objects (nuPlan's StaticObject)."""
    return np.where(_is_static(agents)[None, :], 0.0, np.hypot(agents.vx, agents.vy))


def _is_static(agents: AgentTracks) -> np.ndarray:
    """bool [A]: cones, barriers, construction signs and generic objects."""
    return np.asarray(agents.category) >= CONE


def _bearing(ego: EgoTrajectory, agents: AgentTracks) -> np.ndarray:
    """rad [T, A]: angle between the ego heading and the rear axle → agent centre direction
    (``get_agent_relative_angle``)."""
    dx, dy = agents.x - ego.x[:, None], agents.y - ego.y[:, None]
    norm = np.hypot(dx, dy)
    with np.errstate(invalid="ignore", divide="ignore"):
        dot = (np.cos(ego.heading)[:, None] * dx + np.sin(ego.heading)[:, None] * dy) / norm
    return np.arccos(np.clip(dot, -1.0, 1.0))


# -------------------------------------------------------------------------------- collisions


class CollisionType(IntEnum):
    """nuPlan's ``CollisionType``."""

    STOPPED_EGO = 0
    STOPPED_TRACK = 1
    ACTIVE_FRONT = 2
    ACTIVE_REAR = 3
    ACTIVE_LATERAL = 4


@dataclass(frozen=True)
class Collision:
    """The first step at which the ego box meets one agent's box (later steps don't count)."""

    step: int
    agent: int  # column of AgentTracks
    kind: CollisionType
    agent_class: str  # "vru" | "vehicle" | "object"
    delta_v_mps: float  # nuPlan's ego_delta_v_collision: the collision's energy
    at_fault: bool


def _agent_class(category: int) -> str:
    if category in (PEDESTRIAN, BICYCLE):
        return "vru"
    return "vehicle" if category == VEHICLE else "object"


def find_collisions(ego: EgoTrajectory, agents: AgentTracks,
                    ego_in_multiple_lanes: np.ndarray | None = None) -> list[Collision]:
    """Every agent's first collision with the ego, classified as nuPlan does.

    Types: ego at ≤ 0.05 m/s → stopped ego; agent static or at ≤ 0.005 m/s → stopped track;
    agent centre more than 150° off the ego heading (seen from the rear axle) → active rear;
    the ego's front edge touches the agent → active front; else active lateral. At fault are
    active front and stopped track collisions, and lateral ones while the ego's corners are not
    in one lane or connected lanes (``ego_in_multiple_lanes`` bool [T], a map query:
    `ego_in_multiple_lanes_or_off_lanes`; None means never).
    """
    steps, n = agents.num_steps, agents.num_agents
    if steps != ego.num_steps:
        raise ValueError(f"agents have {steps} steps but the ego has {ego.num_steps}")
    if n == 0:
        return []
    multi = (np.zeros(steps, bool) if ego_in_multiple_lanes is None
             else np.asarray(ego_in_multiple_lanes, dtype=bool))
    centre = ego.centre_xy
    ego_box = (centre[:, 0, None], centre[:, 1, None], ego.heading[:, None], EGO_LENGTH_M,
               EGO_WIDTH_M)
    agent_box = (agents.x, agents.y, agents.heading, agents.length[None, :],
                 agents.width[None, :])
    touching = _boxes_collide(ego_box, agent_box) & agents.valid  # [T, A]
    hit = np.flatnonzero(touching.any(axis=0))
    first = touching.argmax(axis=0)
    speed, agent_speed = ego.speed, _agent_speed(agents)
    behind = _bearing(ego, agents) > BEHIND_ANGLE_RAD
    out = []
    for a in hit:  # one event per collided agent
        t = int(first[a])
        if speed[t] <= STOPPED_EGO_SPEED_MPS:
            kind = CollisionType.STOPPED_EGO
        elif agent_speed[t, a] <= STOPPED_TRACK_SPEED_MPS:
            kind = CollisionType.STOPPED_TRACK
        elif behind[t, a]:
            kind = CollisionType.ACTIVE_REAR
        elif _front_edge_touches(ego, t, agents, a):
            kind = CollisionType.ACTIVE_FRONT
        else:
            kind = CollisionType.ACTIVE_LATERAL
        at_fault = kind in (CollisionType.ACTIVE_FRONT, CollisionType.STOPPED_TRACK) or (
            kind == CollisionType.ACTIVE_LATERAL and bool(multi[t]))
        v_e, v_a = speed[t], agent_speed[t, a]
        cos = np.cos(ego.heading[t] - agents.heading[t, a])
        # ego_delta_v_collision with equal masses: half the closing speed
        delta_v = 0.5 * math.sqrt(max(v_e ** 2 + v_a ** 2 - 2 * v_e * v_a * cos, 0.0))
        out.append(Collision(t, int(a), kind, _agent_class(int(agents.category[a])), delta_v,
                             at_fault))
    return sorted(out, key=lambda c: (c.step, c.agent))


def _front_edge_touches(ego: EgoTrajectory, t: int, agents: AgentTracks, a: int) -> bool:
    corners = ego.corners_xy[t]
    front = shapely.linestrings(corners[[0, 3]])  # FL → FR
    box = shapely.polygons(box_corners(agents.x[t, a], agents.y[t, a], agents.heading[t, a],
                                        agents.length[a], agents.width[a]))
    return bool(shapely.intersects(front, box))


def at_fault_collision_score(collisions: Sequence[Collision]) -> float:
    """no_ego_at_fault_collisions: 1 without at-fault collisions, else Π over classes of
    max(0, 1 − n / (allowed + 1)): 0 for any vehicle or VRU, 0.5 for one object, 0 for two."""
    counts = {k: 0 for k in MAX_COLLISIONS}
    for c in collisions:
        counts[c.agent_class] += c.at_fault
    if not any(counts.values()):
        return 1.0
    return math.prod(max(0.0, 1.0 - counts[k] / (allowed + 1))
                     for k, allowed in MAX_COLLISIONS.items())


def at_fault_collisions(ego: EgoTrajectory, agents: AgentTracks,
                        ego_in_multiple_lanes: np.ndarray | None = None) -> float:
    """The no_ego_at_fault_collisions multiplier {0, 0.5, 1} of a scenario."""
    return at_fault_collision_score(find_collisions(ego, agents, ego_in_multiple_lanes))


# ------------------------------------------------------------------------- time to collision


def time_to_collision(ego: EgoTrajectory, agents: AgentTracks,
                      collisions: Sequence[Collision] | None = None,
                      ego_in_multiple_lanes: np.ndarray | None = None,
                      ego_in_intersection: np.ndarray | None = None,
                      step_s: float = TTC_STEP_S, horizon_s: float = TTC_HORIZON_S
                      ) -> np.ndarray:
    """s [T]: nuPlan's time to collision at each step, inf when none within the horizon.

    0 at steps with an at-fault collision. Otherwise, if the ego moves (> 0.005 m/s), the ego
    and the agents go on at constant speed along their headings. The agents considered are
    those not collided yet (at or before the step) that are ahead (within 20°), or not behind
    (within 150°) while the ego is in several lanes or in an intersection. The relevant ones
    are those whose box swept over the horizon meets the ego's. The TTC is the first
    k·step_s < horizon_s at which a relevant box meets the ego box.
    """
    steps = ego.num_steps
    ttc = np.full(steps, np.inf)
    if collisions is None:
        collisions = find_collisions(ego, agents, ego_in_multiple_lanes)
    flags = [np.zeros(steps, bool) if f is None else np.asarray(f, dtype=bool)
             for f in (ego_in_multiple_lanes, ego_in_intersection)]
    lateral_ok = flags[0] | flags[1]
    collided_at = np.full(agents.num_agents, steps)
    for c in collisions:
        collided_at[c.agent] = min(collided_at[c.agent], c.step)
        if c.at_fault:
            ttc[c.step] = 0.0
    if agents.num_agents == 0:
        return ttc
    bearing = _bearing(ego, agents)
    considered = (agents.valid & (np.arange(steps)[:, None] < collided_at[None, :])
                  & ((bearing < AHEAD_ANGLE_RAD)
                     | (lateral_ok[:, None] & ~(bearing > BEHIND_ANGLE_RAD))))
    considered &= ((ttc > 0) & (ego.speed > STOPPED_TRACK_SPEED_MPS))[:, None]
    t, a = np.nonzero(considered)  # [P] candidate (step, agent) pairs
    centre = ego.centre_xy[t]  # [P, 2]
    heading = ego.heading[t]
    e_move = np.column_stack([np.cos(heading), np.sin(heading)]) * (ego.speed[t] * step_s)[:, None]
    a_xy = np.column_stack([agents.x[t, a], agents.y[t, a]])
    a_heading = agents.heading[t, a]
    a_move = np.column_stack([np.cos(a_heading), np.sin(a_heading)]) * (
        _agent_speed(agents)[t, a] * step_s)[:, None]
    length, width = agents.length[a], agents.width[a]
    # 1. relevant agents: the boxes swept over the horizon overlap
    n = horizon_s / step_s
    e_swept = centre + n / 2 * e_move
    a_swept = a_xy + n / 2 * a_move
    keep = _boxes_collide(
        (e_swept[:, 0], e_swept[:, 1], heading, EGO_LENGTH_M + n * np.hypot(*e_move.T),
         EGO_WIDTH_M),
        (a_swept[:, 0], a_swept[:, 1], a_heading, length + n * np.hypot(*a_move.T), width))
    if not keep.any():
        return ttc
    t, centre, heading, e_move = t[keep], centre[keep], heading[keep], e_move[keep]
    a_xy, a_heading, a_move = a_xy[keep], a_heading[keep], a_move[keep]
    length, width = length[keep], width[keep]
    # 2. both move on at constant velocity, k = 1, 2, … steps (the devkit's np.arange)
    times = np.arange(step_s, horizon_s, step_s)  # [K]
    k = np.arange(1, len(times) + 1)[None, :, None]  # [1, K, 1]
    e_at = centre[:, None] + k * e_move[:, None]  # [P, K, 2]
    a_at = a_xy[:, None] + k * a_move[:, None]
    hits = _boxes_collide(
        (e_at[..., 0], e_at[..., 1], heading[:, None], EGO_LENGTH_M, EGO_WIDTH_M),
        (a_at[..., 0], a_at[..., 1], a_heading[:, None], length[:, None], width[:, None]))
    first = np.where(hits.any(axis=1), hits.argmax(axis=1), len(times))  # [P]
    per_step = np.full(steps, len(times))
    np.minimum.at(per_step, t, first)
    found = per_step < len(times)
    ttc[found] = times[per_step[found]]
    return ttc


def ttc_within_bound(ego: EgoTrajectory, agents: AgentTracks,
                     collisions: Sequence[Collision] | None = None,
                     ego_in_multiple_lanes: np.ndarray | None = None,
                     ego_in_intersection: np.ndarray | None = None,
                     least_min_ttc_s: float = LEAST_MIN_TTC_S, step_s: float = TTC_STEP_S,
                     horizon_s: float = TTC_HORIZON_S) -> bool:
    """time_to_collision_within_bound: the TTC exceeds ``least_min_ttc_s`` at every step."""
    ttc = time_to_collision(ego, agents, collisions, ego_in_multiple_lanes, ego_in_intersection,
                            step_s, horizon_s)
    return bool(np.all(least_min_ttc_s < ttc))


# ------------------------------------------------------------- map-dependent, over arrays


def drivable_area_compliance(max_corner_outside_m: np.ndarray,
                             max_violation_m: float = MAX_DRIVABLE_VIOLATION_M) -> float:
    """drivable_area_compliance: 0 if at some step a footprint corner lies ``max_violation_m``
    or more outside the drivable area (``max_corner_outside_m`` [T], ≥ 0; NaN unknown), else 1."""
    return float(not np.any(np.asarray(max_corner_outside_m) >= max_violation_m))


def _window_steps(time_s: np.ndarray, horizon_s: float) -> int:
    """The devkit's ``int(horizon / mean step)``, in integer microseconds as it computes it."""
    t_us = np.round(np.asarray(time_s, dtype=np.float64) * 1e6)
    return int(horizon_s * 1e6 / np.mean(np.diff(t_us))) if len(t_us) > 1 else 0


def driving_direction_compliance(progress_along_lane_m: np.ndarray, time_s: np.ndarray,
                                 compliance_m: float = DIRECTION_COMPLIANCE_M,
                                 violation_m: float = DIRECTION_VIOLATION_M,
                                 horizon_s: float = DIRECTION_HORIZON_S) -> float:
    """driving_direction_compliance ∈ {0, 0.5, 1}.

    ``progress_along_lane_m`` [T] is each step's progress along the baseline of the lane the
    ego centre is in (0 at the first step, on entering a lane and off lanes; `lane_progress_m`).
    Sums over the last int(horizon / step) + 1 steps give the most negative progress within
    the horizon: under ``compliance_m`` backwards → 1, under ``violation_m`` → 0.5, else 0.
    """
    return _direction_score(min_progress_over_horizon_m(progress_along_lane_m, time_s, horizon_s),
                            compliance_m, violation_m)


def min_progress_over_horizon_m(progress_along_lane_m: np.ndarray, time_s: np.ndarray,
                                horizon_s: float = DIRECTION_HORIZON_S) -> float:
    """m: the least progress along the lanes within any ``horizon_s`` window (≤ 0)."""
    p = np.asarray(progress_along_lane_m, dtype=np.float64)
    if len(p) == 0:
        return 0.0
    n = _window_steps(time_s, horizon_s)
    total = np.r_[0.0, np.cumsum(p)]
    i = np.arange(len(p))
    windows = total[i + 1] - total[np.maximum(0, i - n)]
    return -abs(float(windows.min())) + 0.0  # (+ 0.0: no -0.0)


def _direction_score(min_progress_m: float, compliance_m: float, violation_m: float) -> float:
    backwards = abs(min_progress_m)
    return 1.0 if backwards < compliance_m else 0.5 if backwards < violation_m else 0.0


def overspeed_mps(speed_mps: np.ndarray, speed_limit_mps: np.ndarray) -> np.ndarray:
    """m/s [T]: speed above the limit; 0 where the limit is unknown (NaN or 0) or not exceeded."""
    limit = np.asarray(speed_limit_mps, dtype=np.float64)
    known = np.isfinite(limit) & (limit != 0)
    return np.where(known, np.maximum(np.asarray(speed_mps) - np.where(known, limit, 0.0), 0.0),
                    0.0)


def speed_limit_compliance(speed_mps: np.ndarray, speed_limit_mps: np.ndarray,
                           time_s: np.ndarray,
                           max_overspeed_mps: float = MAX_OVERSPEED_MPS) -> float:
    """speed_limit_compliance ∈ [0, 1]: 1 without overspeeding, else
    max(0, 1 − Σ overspeed · mean step / (max_overspeed_mps · duration))."""
    over = overspeed_mps(speed_mps, speed_limit_mps)
    t = np.asarray(time_s, dtype=np.float64)
    if not (over > 0).any():
        return 1.0
    duration = float(t[-1] - t[0])
    if duration <= 0:
        return 1.0
    loss = over.sum() * np.diff(t).mean() / (max(max_overspeed_mps, 1e-3) * duration)
    return float(max(0.0, 1.0 - loss))


def speed_limit_violations(overspeed: np.ndarray, time_s: np.ndarray) -> dict[str, float]:
    """The devkit's violation statistics of an overspeed series [T]: each run of overspeeding
    steps is one violation, lasting until the next compliant step (or the last step).

    Returns count, max and min of the runs' maxima, and the runs' means weighted by duration.
    """
    over = np.asarray(overspeed, dtype=np.float64)
    t = np.asarray(time_s, dtype=np.float64)
    bad = np.r_[False, over > 0, False]
    starts = np.flatnonzero(~bad[:-1] & bad[1:])
    ends = np.flatnonzero(bad[:-1] & ~bad[1:])  # exclusive
    if len(starts) == 0:
        return {"count": 0, "max": 0.0, "min": 0.0, "mean": 0.0}
    peaks = np.array([over[s:e].max() for s, e in zip(starts, ends, strict=True)])
    means = np.array([over[s:e].mean() for s, e in zip(starts, ends, strict=True)])
    durations = t[np.minimum(ends, len(t) - 1)] - t[starts]
    weight = durations.sum()
    mean = float((means * durations).sum() / weight) if weight > 0 else math.nan
    return {"count": len(starts), "max": float(peaks.max()), "min": float(peaks.min()),
            "mean": mean}


def progress_along_expert_route(ego_progress_m: float, expert_progress_m: float | None,
                                threshold_m: float = SCORE_PROGRESS_THRESHOLD_M) -> float:
    """ego_progress_along_expert_route ratio ∈ [0, 1].

    0 if the ego went back more than ``threshold_m``; else
    min(1, max(ego, threshold) / max(expert, threshold)). 1 when the expert has no route
    (``expert_progress_m`` None: no lane could be assigned to it).
    """
    if expert_progress_m is None:
        return 1.0
    if ego_progress_m < -threshold_m:
        return 0.0
    return min(1.0, max(ego_progress_m, threshold_m) / max(expert_progress_m, threshold_m))


def ego_is_making_progress(progress_ratio: float,
                           min_ratio: float = MIN_PROGRESS_RATIO) -> float:
    """ego_is_making_progress: 1 if the progress ratio reaches ``min_ratio``, else 0."""
    return float(progress_ratio >= min_ratio)


# ------------------------------------------------------------------------------- the score


def closed_loop_score(metrics: Mapping[str, float],
                      weights: Mapping[str, float] = CLS_WEIGHTS,
                      multipliers: Sequence[str] = CLS_MULTIPLIERS) -> float:
    """Π multipliers × the weighted mean of the weighted metrics (all must be present)."""
    missing = [k for k in (*multipliers, *weights) if k not in metrics]
    if missing:
        raise KeyError(f"closed_loop_score: missing metrics {missing}")
    factor = math.prod(float(metrics[k]) for k in multipliers)
    total = sum(weights.values())
    return factor * sum(w * float(metrics[k]) for k, w in weights.items()) / total


def aggregate(scores: Sequence[Mapping[str, object]], by: str = "scenario_type"
              ) -> dict[str, dict[str, dict[str, float]]]:
    """Means of every numeric value (booleans as 0/1) per ``by`` group and over all scenarios.

    Returns ``{"per_type": {group: {key: mean, …, "num_scenarios": n}}, "overall": {…}}``. The
    overall mean is over scenarios, which is nuPlan's final score (type means weighted by
    their number of scenarios).
    """
    groups: dict[str, list[Mapping[str, object]]] = defaultdict(list)
    for s in scores:
        groups[str(s.get(by, "all"))].append(s)
    return {"per_type": {g: _means(rows) for g, rows in sorted(groups.items())},
            "overall": _means(scores)}


def _means(rows: Sequence[Mapping[str, object]]) -> dict[str, float]:
    values: dict[str, list[float]] = defaultdict(list)
    for row in rows:
        for key, value in row.items():
            if isinstance(value, bool | int | float | np.integer | np.floating):
                values[key].append(float(value))
    out = {k: float(np.nanmean(v)) if not np.all(np.isnan(v)) else math.nan
           for k, v in values.items()}
    out["num_scenarios"] = float(len(rows))
    return out


# --------------------------------------------------------------------- map adapters (MapIndex)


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


def route_progress_m(index: MapIndex, expert: EgoTrajectory,
                     trajectories: Sequence[EgoTrajectory]) -> list[float] | None:
    """m: each trajectory's progress along the route the expert drove, as the devkit's
    ``ego_progress_along_expert_route`` measures it (its ``PerFrameProgressAlongRouteComputer``
    over ``get_route_baseline_roadblock_linkedlist``): the sum of per-step progress of the
    ego centre along a chain of roadblocks, each measured on one baseline.

    The chain (`expert_roadblock_chain`): the roadblocks (lane groups, lane group connectors)
    the expert centre passed, in order, each with the baseline of the first of its lanes the
    expert was on. So a lane change within a roadblock adds no length, and a lane the expert
    touched twice is not walked twice (measuring along the concatenated baselines of every
    lane it touched inflated the expert's progress of 7 of the 18 default test scenarios up to
    30×: 434.8 m for 14.1 m driven). None when no lane could be assigned to the expert (the
    devkit then scores progress 1).
    """
    chain = expert_roadblock_chain(index, expert)
    if chain is None:
        return None
    return [_progress_along_chain(chain, traj.centre_xy) for traj in trajectories]


@dataclass(frozen=True)
class RoadblockChain:
    """The expert's route as roadblocks in order: ``polygon`` [K] (the roadblock's area) and
    ``baseline`` [K] (one of its lanes' centre lines) shapely geometries, ``node`` [K] (the
    lane-graph node whose baseline it is)."""

    polygon: np.ndarray
    baseline: np.ndarray
    node: np.ndarray


def expert_roadblock_chain(index: MapIndex, expert: EgoTrajectory) -> RoadblockChain | None:
    """The devkit's ``get_route`` → ``get_route_simplified`` →
    ``get_route_baseline_roadblock_linkedlist`` on the expert centre's poses.

    Per pose, a set of lanes / connectors: those of the pose before whose polygon holds it;
    if none and that set was one node, its successors whose polygons hold it (entering a fork,
    both branches until the expert leaves one); else the node `locate` picks (the devkit
    searches the map afresh, lanes before connectors; -1 off lanes gives an empty set). Then
    ``remove_extra_lane_connectors``: from the last pose back, a set that holds all of the next
    pose's nodes becomes that set, and connectors that do not lead into the next pose's lane
    are dropped. Consecutive sets that share a node are one entry; each new roadblock takes
    the baseline of its entry's first node. Not reproduced: the devkit's rule that keeps a
    junction pose within 5 m of the previous connector on it.
    """
    m = index.map
    located, _ = _lane_nodes(index, expert.centre_xy, expert.heading)
    if not (located >= 0).any():
        return None
    x, y = expert.centre_xy[:, 0], expert.centre_xy[:, 1]
    inside: dict[int, np.ndarray] = {}

    def holds(node: int, t: int) -> bool:
        if node not in inside:
            inside[node] = shapely.contains_xy(m.node_polygon[node], x, y)
        return bool(inside[node][t])

    route: list[list[int]] = []
    cur: list[int] = []
    for t, fresh in enumerate(located.tolist()):
        if cur:
            held = [n for n in cur if holds(n, t)]
            if not held and len(cur) == 1:
                held = [int(n) for n in m.successor_nodes(cur[0]) if holds(int(n), t)]
            cur = held
        if not cur:
            cur = [fresh] if fresh >= 0 else []
        route.append(cur)
    for i in range(len(route) - 2, -1, -1):  # remove_extra_lane_connectors, last to first
        here, after = route[i], route[i + 1]
        if len(here) <= 1:
            continue
        if len(here) > len(after) and all(n in here for n in after):
            route[i] = here = after
        if len(here) > 1 and after and not index.is_connector[after[0]]:
            into = set(m.predecessor_nodes(after[0]).tolist())
            keep = [n for n in here if n in into]
            if keep:
                route[i] = keep
    simplified: list[list[int]] = []
    for nodes in route:  # get_route_simplified
        if nodes and not (simplified and set(nodes) & set(simplified[-1])):
            simplified.append(nodes)
    chain, last_key = [], None
    for nodes in simplified:  # get_route_baseline_roadblock_linkedlist
        key = (int(index.roadblock_fid[nodes[0]]), bool(index.is_connector[nodes[0]]))
        if key != last_key:
            chain.append(nodes[0])
            last_key = key
    node = np.asarray(chain, dtype=np.int64)
    return RoadblockChain(np.array([_roadblock_polygon(index, int(n)) for n in node], object),
                          m.node_baseline[node], node)


def _roadblock_polygon(index: MapIndex, node: int) -> shapely.Geometry:
    """The area of the node's roadblock: its lane group's (lane group connector's) polygon,
    else the union of the roadblock's lane (connector) polygons."""
    m, fid, conn = index.map, int(index.roadblock_fid[node]), bool(index.is_connector[node])
    layer = m.layer("lane_group_connectors" if conn else "lane_groups_polygons")
    row = int(layer.rows_of(np.array([fid]))[0])
    if row >= 0 and not shapely.is_empty(layer.geometry[row]):
        return layer.geometry[row]
    members = np.flatnonzero((index.roadblock_fid == fid) & (index.is_connector == conn))
    return shapely.union_all(m.node_polygon[members])


def _progress_along_chain(chain: RoadblockChain, xy: np.ndarray) -> float:
    """m: the devkit's ``PerFrameProgressAlongRouteComputer`` summed over the poses xy [T, 2].

    While the current roadblock holds a pose, progress is the change of its projection on the
    roadblock's baseline. A pose outside it moves to the first later roadblock that holds it
    (the last one is only tested): the rest of the current baseline, plus the new baseline
    from the projection of the current one's end to the pose, plus, for each roadblock
    skipped on the way, its baseline between the projections of the ends of its neighbours.
    A pose no later roadblock holds adds nothing.
    """
    k = len(chain.node)
    x, y = xy[:, 0], xy[:, 1]
    inside = np.array([shapely.contains_xy(poly, x, y) for poly in chain.polygon])  # [K, T]
    points = shapely.points(xy)
    along = np.array([shapely.line_locate_point(b, points) for b in chain.baseline])  # [K, T]
    length = shapely.length(chain.baseline)
    first = shapely.points([shapely.get_coordinates(b)[0] for b in chain.baseline])
    last = shapely.points([shapely.get_coordinates(b)[-1] for b in chain.baseline])

    def project(j: int, point: shapely.Point) -> float:
        return float(shapely.line_locate_point(chain.baseline[j], point))

    cur, prev, total = 0, float(along[0, 0]), 0.0
    for t in range(1, len(xy)):
        if inside[cur, t]:
            total += float(along[cur, t]) - prev
            prev = float(along[cur, t])
            continue
        skipped, nxt = 0.0, cur + 1
        while nxt < k:
            if inside[nxt, t]:
                total += (float(length[cur]) - prev + float(along[nxt, t])
                          - project(nxt, last[cur]) + skipped)
                cur, prev = nxt, float(along[nxt, t])
                break
            if nxt == k - 1:
                break
            skipped += project(nxt, first[nxt + 1]) - project(nxt, last[nxt - 1])
            nxt += 1
    return total


def trajectory_of(plans: Plans, dt_s: float) -> EgoTrajectory:
    """The `EgoTrajectory` of a one-plan `Plans` (the simulator's or the log's ego)."""
    return EgoTrajectory.from_plan(plans, dt_s)


def scenario_metrics(ego: EgoTrajectory, agents: AgentTracks, expert: EgoTrajectory,
                     index: MapIndex, route_mask: np.ndarray | None = None
                     ) -> dict[str, float]:
    """Every CLS metric of one simulated scenario, its multipliers and its ``score``.

    ``ego`` is the simulated ego, ``expert`` the logged one over the same steps, ``agents``
    the agents the ego met (log replay or reactive) at those steps. ``route_mask`` (the
    mission route's nodes) is accepted but not used: nuPlan measures progress along the lanes
    the expert drove, not along the mission route.
    """
    del route_mask
    multi = ego_in_multiple_lanes_or_off_lanes(index, ego)
    collisions = find_collisions(ego, agents, multi)
    ttc = time_to_collision(ego, agents, collisions, multi, ego_in_intersection(index, ego))
    outside = corners_outside_drivable_m(index, ego)
    lane_progress = lane_progress_m(index, ego)
    limits = speed_limits_mps(index, ego)
    over = overspeed_mps(ego.speed, limits)
    progress = route_progress_m(index, expert, [ego, expert])
    ego_progress, expert_progress = (math.nan, None) if progress is None else progress
    ratio = progress_along_expert_route(ego_progress, expert_progress)
    comfort = comfort_checks(ego)
    metrics: dict[str, float] = {
        "no_ego_at_fault_collisions": at_fault_collision_score(collisions),
        "drivable_area_compliance": drivable_area_compliance(outside),
        "driving_direction_compliance": driving_direction_compliance(lane_progress, ego.time_s),
        "ego_is_making_progress": ego_is_making_progress(ratio),
        "ego_progress_along_expert_route": ratio,
        "time_to_collision_within_bound": float(np.all(LEAST_MIN_TTC_S < ttc)),
        "speed_limit_compliance": speed_limit_compliance(ego.speed, limits, ego.time_s),
        "ego_is_comfortable": float(all(comfort.values())),
    }
    metrics["score"] = closed_loop_score(metrics)
    metrics.update({
        "num_collisions": float(len(collisions)),
        "num_at_fault_collisions": float(sum(c.at_fault for c in collisions)),
        "min_time_to_collision_s": float(ttc.min()) if len(ttc) else math.inf,
        "max_corner_outside_drivable_m": float(outside.max()),
        "min_progress_along_lane_1s_m": min_progress_over_horizon_m(lane_progress, ego.time_s),
        "max_overspeed_mps": float(over.max()),
        "ego_progress_m": ego_progress,
        "expert_progress_m": math.nan if expert_progress is None else expert_progress,
        "mean_speed_mps": mean_speed(ego),
        **{f"{k}_within_bound": float(v) for k, v in comfort.items()},
    })
    return metrics
