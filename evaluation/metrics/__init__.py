"""nuPlan's closed-loop score (CLS) as pure functions of arrays (docs/method.md §6).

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
`driving_direction_compliance`, `speed_limit_compliance`, `progress_along_expert_route`);
`map_queries` and `route` compute those arrays with `features.geometry.MapIndex`, and
`scenario_metrics` puts everything together for the simulator.

Modules, lowest first:

* `definitions`: nuPlan's thresholds, the CLS weights and multipliers.
* `boxes`: oriented box corners and nuPlan's box-box collision test.
* `ego`: `EgoTrajectory`, the ego's states over a scenario.
* `comfort`: filtered accelerations, jerk and yaw (state_extractors) and the comfort checks.
* `collisions`: collisions and their at-fault classification, time to collision.
* `compliance`: drivable area, driving direction, speed limit, progress ratio, making progress
  as functions of per-step arrays.
* `score`: `closed_loop_score` of a scenario, `aggregate` means over scenarios.
* `map_queries`: the per-step map arrays of the ego (`MapIndex` → arrays).
* `route`: the expert's roadblock chain and the progress along it (`route_progress_m`).
* `scenario`: `trajectory_of` and `scenario_metrics`, every metric of a simulated scenario.
"""

from evaluation.metrics.boxes import box_corners
from evaluation.metrics.collisions import (
    CollisionType,
    at_fault_collision_score,
    at_fault_collisions,
    find_collisions,
    time_to_collision,
    ttc_within_bound,
)
from evaluation.metrics.comfort import (
    acceleration,
    comfort_checks,
    is_comfortable,
    jerk,
    lat_acceleration,
    lat_jerk,
    lon_acceleration,
    lon_jerk,
    mean_speed,
    summary_statistics,
    within_bounds,
    yaw_acceleration,
    yaw_rate,
)
from evaluation.metrics.compliance import (
    drivable_area_compliance,
    driving_direction_compliance,
    ego_is_making_progress,
    min_progress_over_horizon_m,
    overspeed_mps,
    progress_along_expert_route,
    speed_limit_compliance,
    speed_limit_violations,
)
from evaluation.metrics.definitions import (
    CLS_MULTIPLIERS,
    CLS_WEIGHTS,
    MAX_ABS_LON_JERK_MPS3,
    MAX_OVERSPEED_MPS,
    MIN_LON_ACCEL_MPS2,
)
from evaluation.metrics.ego import EgoTrajectory
from evaluation.metrics.map_queries import (
    corners_outside_drivable_m,
    ego_in_intersection,
    ego_in_multiple_lanes_or_off_lanes,
    lane_progress_m,
    speed_limits_mps,
)
from evaluation.metrics.route import expert_roadblock_chain, route_progress_m
from evaluation.metrics.scenario import scenario_metrics, trajectory_of
from evaluation.metrics.score import aggregate, closed_loop_score
from features.signals import EGO_CENTRE_OFFSET_M, EGO_WIDTH_M

__all__ = [
    "CLS_MULTIPLIERS",
    "CLS_WEIGHTS",
    "EGO_CENTRE_OFFSET_M",
    "EGO_WIDTH_M",
    "MAX_ABS_LON_JERK_MPS3",
    "MAX_OVERSPEED_MPS",
    "MIN_LON_ACCEL_MPS2",
    "CollisionType",
    "EgoTrajectory",
    "acceleration",
    "aggregate",
    "at_fault_collision_score",
    "at_fault_collisions",
    "box_corners",
    "closed_loop_score",
    "comfort_checks",
    "corners_outside_drivable_m",
    "drivable_area_compliance",
    "driving_direction_compliance",
    "ego_in_intersection",
    "ego_in_multiple_lanes_or_off_lanes",
    "ego_is_making_progress",
    "expert_roadblock_chain",
    "find_collisions",
    "is_comfortable",
    "jerk",
    "lane_progress_m",
    "lat_acceleration",
    "lat_jerk",
    "lon_acceleration",
    "lon_jerk",
    "mean_speed",
    "min_progress_over_horizon_m",
    "overspeed_mps",
    "progress_along_expert_route",
    "route_progress_m",
    "scenario_metrics",
    "speed_limit_compliance",
    "speed_limit_violations",
    "speed_limits_mps",
    "summary_statistics",
    "time_to_collision",
    "trajectory_of",
    "ttc_within_bound",
    "within_bounds",
    "yaw_acceleration",
    "yaw_rate",
]
