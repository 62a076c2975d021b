"""The ego vehicle: its dimensions and footprint, and its kinematic channels (speed,
accelerations, jerk, yaw rate and acceleration, path curvature, progress)."""

from __future__ import annotations

import numpy as np

from common import fpnumpy as fnp
from features.signals.scene import Plans, _put

# Chrysler Pacifica (nuPlan's ego): rear axle → front / back bumper, width (docs/architecture.md §6)
EGO_FRONT_M, EGO_REAR_M, EGO_WIDTH_M = 4.049, 1.127, 2.297
EGO_HALF_LENGTH_M = (EGO_FRONT_M + EGO_REAR_M) / 2
EGO_CENTRE_OFFSET_M = (EGO_FRONT_M - EGO_REAR_M) / 2  # box centre ahead of the rear axle
FOOTPRINT_HALF_DIAGONAL_M = float(fnp.hypot(EGO_HALF_LENGTH_M, EGO_WIDTH_M / 2))


def _kinematics(p: Plans, dt: float, out: np.ndarray) -> dict:
    # np.unwrap changes nothing unless a step turns by π or more (or is NaN): skip it then
    turns = np.abs(np.diff(p.heading, axis=-1))
    heading = p.heading if (turns < np.pi).all() else np.unwrap(p.heading, axis=-1)
    yaw_rate = _d_dt(heading, dt)
    yaw_accel = _d_dt(yaw_rate, dt)
    jerk = _d_dt(p.accel, dt)
    ds = fnp.hypot(np.diff(p.x, axis=-1), np.diff(p.y, axis=-1))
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
    c, s = fnp.cos(p.heading), fnp.sin(p.heading)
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
    return _footprint_corners(p.x, p.y, fnp.cos(p.heading), fnp.sin(p.heading))


def _footprint_corners(x: np.ndarray, y: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """`footprint_corners` from the rear-axle positions and the heading's cosine and sine."""
    c, s = c[..., None], s[..., None]
    lon = np.array([EGO_FRONT_M, EGO_FRONT_M, -EGO_REAR_M, -EGO_REAR_M])
    lat = np.array([EGO_WIDTH_M, -EGO_WIDTH_M, -EGO_WIDTH_M, EGO_WIDTH_M]) / 2
    return np.stack([x[..., None] + c * lon - s * lat, y[..., None] + s * lon + c * lat], -1)
