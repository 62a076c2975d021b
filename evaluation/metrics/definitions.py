"""nuPlan's metric definitions: the thresholds of its simulation_metric configs and the CLS
weights and multipliers, constants here because they define the benchmark."""

from __future__ import annotations

import math

from features.signals import EGO_FRONT_M, EGO_REAR_M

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
