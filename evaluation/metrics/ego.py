"""The ego trajectory: what a nuPlan ``EgoState`` holds, over the T steps of a scenario."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evaluation.metrics.boxes import box_corners
from evaluation.metrics.definitions import EGO_LENGTH_M
from features.signals import EGO_CENTRE_OFFSET_M, EGO_WIDTH_M, Plans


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
