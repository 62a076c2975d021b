"""The map-dependent metrics as functions of per-step arrays: drivable area, driving
direction, speed limit, the progress ratio along the expert route and making progress
(`evaluation.metrics.map_queries` and `evaluation.metrics.route` compute the arrays)."""

from __future__ import annotations

import math

import numpy as np

from evaluation.metrics.definitions import (
    DIRECTION_COMPLIANCE_M,
    DIRECTION_HORIZON_S,
    DIRECTION_VIOLATION_M,
    MAX_DRIVABLE_VIOLATION_M,
    MAX_OVERSPEED_MPS,
    MIN_PROGRESS_RATIO,
    SCORE_PROGRESS_THRESHOLD_M,
)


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
