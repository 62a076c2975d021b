"""Perturbed versions of demonstrated plans: the negatives for discrimination metrics (AUROC)
and for the neural-critic baseline.

Each perturbation re-times and/or laterally displaces the expert's rear-axle path:

- ``lateral_offset``: drift 1.2–1.8 m to one side within 1.5 s and stay there;
- ``speeding``: the same path driven 35–60 % faster (at least +4 m/s);
- ``harsh_brake``: full braking at 5–7 m/s² from 0.5 s;
- ``swerve``: a sinusoidal excursion of 1.5–2.5 m and back within ~2 s;
- ``off_road``: a steady drift of 2.5–4 m towards the nearer side, ending off the lane.

All are vectorised over plans ([N, T] arrays); the output is a `features.signals.Plans`.
"""

from __future__ import annotations

import numpy as np

from common import fpnumpy as fnp
from features.signals import Plans

KINDS = ("lateral_offset", "speeding", "harsh_brake", "swerve", "off_road")


def _arc_length(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    ds = fnp.hypot(np.diff(x, axis=-1), np.diff(y, axis=-1))
    return np.concatenate([np.zeros(x.shape[:-1] + (1,)), np.cumsum(ds, axis=-1)], axis=-1)


def _along(plan: Plans, s_new: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points of each plan's path at arc lengths ``s_new`` [N, T] (extrapolated straight on)."""
    s = _arc_length(plan.x, plan.y)
    out_x, out_y, out_h = (np.empty_like(s_new) for _ in range(3))
    for i in range(s.shape[0]):  # one interpolation per plan (N is small), vectorised over T
        si = s[i] + np.arange(s.shape[1]) * 1e-9  # strictly increasing even when standing
        xi = np.interp(s_new[i], si, plan.x[i])
        yi = np.interp(s_new[i], si, plan.y[i])
        hi = np.interp(s_new[i], si, np.unwrap(plan.heading[i]))
        beyond = np.maximum(s_new[i] - si[-1], 0.0)
        out_x[i] = xi + beyond * fnp.cos(plan.heading[i, -1])
        out_y[i] = yi + beyond * fnp.sin(plan.heading[i, -1])
        out_h[i] = hi
    return out_x, out_y, out_h


def _with_lateral(x: np.ndarray, y: np.ndarray, h: np.ndarray, d: np.ndarray, dt: float) -> Plans:
    """Offset a path by d(t) to its left; heading/speed re-derived from the new positions."""
    px = x - d * fnp.sin(h)
    py = y + d * fnp.cos(h)
    vx, vy = np.gradient(px, dt, axis=-1), np.gradient(py, dt, axis=-1)
    speed = fnp.hypot(vx, vy)
    heading = np.where(speed > 0.3, fnp.arctan2(vy, vx), h)
    return Plans(px, py, heading, speed, np.gradient(speed, dt, axis=-1))


def _ramp(t: np.ndarray, t0: float, dur: float) -> np.ndarray:
    """Smooth 0 → 1 between t0 and t0 + dur (quintic)."""
    u = np.clip((t - t0) / dur, 0.0, 1.0)
    u3 = u * u * u  # powers as products: numpy's power kernel depends on the CPU
    return 10 * u3 - 15 * u3 * u + 6 * u3 * u * u


def perturb(
    plan: Plans,
    kind: str,
    rng: np.random.Generator,
    dt: float = 0.05,
    side: np.ndarray | None = None,
) -> Plans:
    """One perturbation ``kind`` of every plan in ``plan`` ([N, T]); ``side`` ±1 per plan."""
    n, t = plan.shape
    time = np.arange(t) * dt
    side = side if side is not None else rng.choice([-1.0, 1.0], size=n)
    side = side[:, None]
    s = _arc_length(plan.x, plan.y)
    if kind == "lateral_offset":
        amp = rng.uniform(1.2, 1.8, (n, 1))
        return _with_lateral(plan.x, plan.y, plan.heading, side * amp * _ramp(time, 0.2, 1.5), dt)
    if kind == "swerve":
        amp = rng.uniform(1.5, 2.5, (n, 1))
        t0, dur = rng.uniform(0.3, 1.5, (n, 1)), rng.uniform(1.6, 2.4, (n, 1))
        u = np.clip((time - t0) / dur, 0.0, 1.0)
        return _with_lateral(plan.x, plan.y, plan.heading, side * amp * fnp.sin(np.pi * u) ** 2, dt)
    if kind == "off_road":
        amp = rng.uniform(2.5, 4.0, (n, 1))
        return _with_lateral(plan.x, plan.y, plan.heading, side * amp * _ramp(time, 0.3, 3.0), dt)
    if kind == "speeding":
        factor = rng.uniform(1.35, 1.6, (n, 1))
        v0 = np.maximum(plan.speed[:, :1], 0.0)
        v = np.maximum(plan.speed * factor, plan.speed + 4.0 * _ramp(time, 0.0, 2.0))
        v = np.maximum(v, v0)
        s_new = np.concatenate(
            [np.zeros((n, 1)), np.cumsum((v[:, 1:] + v[:, :-1]) / 2 * dt, -1)], -1
        )
        x, y, h = _along(plan, s_new)
        return Plans(x, y, h, v, np.gradient(v, dt, axis=-1))
    if kind == "harsh_brake":
        decel = rng.uniform(5.0, 7.0, (n, 1))
        t0 = 0.5
        v_t0 = plan.speed[:, int(round(t0 / dt)) : int(round(t0 / dt)) + 1]
        v = np.where(time < t0, plan.speed, np.maximum(v_t0 - decel * (time - t0), 0.0))
        s_new = np.concatenate(
            [np.zeros((n, 1)), np.cumsum((v[:, 1:] + v[:, :-1]) / 2 * dt, -1)], -1
        )
        s_new = np.minimum(s_new, s[:, -1:] + 50.0)
        x, y, h = _along(plan, s_new)
        return Plans(x, y, h, v, np.gradient(v, dt, axis=-1))
    raise ValueError(f"perturbation {kind!r}: expected one of {KINDS}")


def perturb_all(plan: Plans, rng: np.random.Generator, dt: float = 0.05) -> tuple[Plans, list[str]]:
    """Every kind for every plan: [N·K, T] plans and their kinds (plan-major order)."""
    parts = [perturb(plan, k, rng, dt) for k in KINDS]
    k = len(KINDS)
    stack = {
        f: np.stack([getattr(p, f) for p in parts], 1).reshape(plan.shape[0] * k, -1)
        for f in ("x", "y", "heading", "speed", "accel")
    }
    return Plans(**stack), [kind for _ in range(plan.shape[0]) for kind in KINDS]
