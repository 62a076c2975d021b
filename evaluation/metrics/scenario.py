"""Every CLS metric of one simulated scenario, put together from the modules of the package
for the simulator's rollouts."""

from __future__ import annotations

import math

import numpy as np

from evaluation.metrics.collisions import (
    at_fault_collision_score,
    find_collisions,
    time_to_collision,
)
from evaluation.metrics.comfort import comfort_checks, mean_speed
from evaluation.metrics.compliance import (
    drivable_area_compliance,
    driving_direction_compliance,
    ego_is_making_progress,
    min_progress_over_horizon_m,
    overspeed_mps,
    progress_along_expert_route,
    speed_limit_compliance,
)
from evaluation.metrics.definitions import LEAST_MIN_TTC_S
from evaluation.metrics.ego import EgoTrajectory
from evaluation.metrics.map_queries import (
    corners_outside_drivable_m,
    ego_in_intersection,
    ego_in_multiple_lanes_or_off_lanes,
    lane_progress_m,
    speed_limits_mps,
)
from evaluation.metrics.route import route_progress_m
from evaluation.metrics.score import closed_loop_score
from features.geometry import MapIndex
from features.signals import AgentTracks, Plans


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
