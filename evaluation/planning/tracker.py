"""The controller that tracks the chosen proposal: speed feedback and pure pursuit, through
the steering-rate and jerk limits that keep the ego within nuPlan's comfort bounds."""

from __future__ import annotations

import numpy as np

from evaluation.planning.bicycle import MAX_STEER_RAD, WHEELBASE_M
from features.signals import Plans

MAX_STEER_RATE_RADPS = 1.0
# … and at speed less while the wheels are near their command: the steering rate keeps the yaw
# acceleration it causes, v·δ̇ / (L cos²δ), under this. nuPlan's yaw-acceleration bound is
# 1.93 rad/s², but its longitudinal acceleration of the box centre adds the centre offset × the
# yaw acceleration (the devkit's get_acceleration_shifted), so 0.7 rad/s² keeps that term at
# ≤ 1.2 m/s², half the 2.40 bound. Further off than STEER_CATCH_UP_RAD the full rate applies
# (the steering's emergency; docs/tuning.md, "Steering catch-up")
YAW_ACCEL_LIMIT_RPS2 = 0.7
STEER_CATCH_UP_RAD = 0.1
ACCEL_LIMITS_MPS2 = (-9.0, 2.0)  # braking: emergency; accelerating: below nuPlan's 2.40 bound
# the longitudinal actuator's jerk limits. Releasing the brake and accelerating: 2.5 m/s³,
# under nuPlan's 4.13 because its Savitzky–Golay jerk (window 15, order 2) overshoots at the
# series start. Building up braking: 4.0 (docs/tuning.md, "Tracker jerk limits"), …
JERK_LIMIT_MPS3 = 2.5
BRAKE_JERK_MPS3 = 4.0
EMERGENCY_JERK_MPS3 = 30.0  # … and lifted for braking harder than this:
EMERGENCY_DECEL_MPS2 = 3.0
SPEED_GAIN = 1.0  # 1/s: longitudinal tracking feedback on top of the plan's acceleration
LOOKAHEAD_S = 0.8  # pure pursuit: look-ahead time …
MIN_LOOKAHEAD_M = 3.0  # … and distance


def control_step(plan: Plans, j: int, x: float, y: float, h: float, v: float, a: float,
                 steer: float, dt: float) -> tuple[float, float]:
    """(acceleration, steering angle) of the next ``dt``: `_track`'s commands from the plan's
    step j, the steering moved at most its rate and the acceleration at most its jerk."""
    a_cmd, steer_cmd = _track(plan, j, x, y, h, v)
    rate = MAX_STEER_RATE_RADPS
    if v > 0.1 and abs(steer_cmd - steer) <= STEER_CATCH_UP_RAD:
        rate = min(rate, YAW_ACCEL_LIMIT_RPS2 * WHEELBASE_M * np.cos(steer) ** 2 / v)
    steer = float(np.clip(steer + np.clip(steer_cmd - steer, -rate * dt, rate * dt),
                          -MAX_STEER_RAD, MAX_STEER_RAD))
    if a_cmd < -EMERGENCY_DECEL_MPS2:
        down = up = EMERGENCY_JERK_MPS3
    else:  # a comfortable stop: the brake released at the jerk limit ends at v = 0, a = 0
        down, up = BRAKE_JERK_MPS3, JERK_LIMIT_MPS3
        a_cmd = max(a_cmd, -float(np.sqrt(2.0 * JERK_LIMIT_MPS3 * max(v, 0.0))))
    a = float(np.clip(np.clip(a_cmd, a - down * dt, a + up * dt), *ACCEL_LIMITS_MPS2))
    if v + a * dt < 0.0:  # no reversing: stop exactly
        a = -v / dt
    return a, steer


def _track(plan: Plans, j: int, x: float, y: float, h: float, v: float) -> tuple[float, float]:
    """Acceleration and steering that follow the plan from its step j: speed feedback with
    the plan's acceleration as feed-forward, and pure pursuit on the plan's path."""
    t = plan.x.shape[0]
    nxt = min(j + 1, t - 1)
    a_cmd = float(plan.accel[nxt] + SPEED_GAIN * (plan.speed[nxt] - v))
    lookahead = max(MIN_LOOKAHEAD_M, LOOKAHEAD_S * v)
    dx, dy = plan.x[j:] - x, plan.y[j:] - y
    ahead = dx * np.cos(h) + dy * np.sin(h)
    dist = np.hypot(dx, dy)
    far = np.flatnonzero((dist >= lookahead) & (ahead > 0))
    if len(far):
        i = far[0]
    else:  # the plan ends (or stops) within the look-ahead: aim at its last point
        i = len(dx) - 1
        if dist[i] < 0.5:
            return a_cmd, 0.0
    alpha = np.arctan2(dy[i], dx[i]) - h
    ld = max(dist[i], 1e-3)
    return a_cmd, float(np.arctan2(2 * WHEELBASE_M * np.sin(alpha), ld))
