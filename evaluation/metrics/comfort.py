"""The ego's kinematics as nuPlan's ``state_extractors`` filter them (accelerations, jerk, yaw
rate and acceleration) and the six within-bound checks of ego_is_comfortable."""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import savgol_filter

from evaluation.metrics.definitions import (
    MAX_ABS_JERK_MPS3,
    MAX_ABS_LAT_ACCEL_MPS2,
    MAX_ABS_LON_JERK_MPS3,
    MAX_ABS_YAW_ACCEL_RPS2,
    MAX_ABS_YAW_RATE_RPS,
    MAX_LON_ACCEL_MPS2,
    MIN_LON_ACCEL_MPS2,
)
from evaluation.metrics.ego import EgoTrajectory
from features.signals import EGO_CENTRE_OFFSET_M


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
