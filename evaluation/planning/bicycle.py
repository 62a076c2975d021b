"""The ego's kinematic bicycle about the rear axle (nuPlan's Chrysler Pacifica): wheelbase,
steering range, and one semi-implicit Euler step at the log's rate."""

from __future__ import annotations

import numpy as np

WHEELBASE_M = 3.089  # Chrysler Pacifica (nuPlan's ego)
MAX_STEER_RAD = np.pi / 3


def steer_of_yaw_rate(yaw_rate: float, v: float) -> float:
    """rad: the steering angle that turns at ``yaw_rate`` at speed ``v`` (ω = v tan δ / L),
    within the steering range."""
    return float(np.clip(np.arctan(WHEELBASE_M * yaw_rate / v), -MAX_STEER_RAD, MAX_STEER_RAD))


def bicycle_step(x: float, y: float, h: float, v: float, a: float, steer: float, dt: float
                 ) -> tuple[float, float, float, float]:
    """(x, y, heading, speed) after ``dt`` at acceleration ``a`` and steering angle ``steer``
    (semi-implicit Euler: midpoint speed and heading); the heading wrapped to [-π, π)."""
    v_next = v + a * dt
    v_mid = 0.5 * (v + v_next)
    h_next = h + v_mid * np.tan(steer) / WHEELBASE_M * dt
    h_mid = 0.5 * (h + h_next)
    x, y = x + v_mid * np.cos(h_mid) * dt, y + v_mid * np.sin(h_mid) * dt
    h, v = float((h_next + np.pi) % (2 * np.pi) - np.pi), v_next
    return x, y, h, v
