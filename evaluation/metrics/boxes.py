"""Oriented boxes: their corners and nuPlan's ``in_collision`` test between pairs of them."""

from __future__ import annotations

import numpy as np
import shapely


def box_corners(cx: np.ndarray, cy: np.ndarray, heading: np.ndarray, length: np.ndarray | float,
                 width: np.ndarray | float) -> np.ndarray:
    """[..., 4, 2] corners FL, RL, RR, FR of boxes centred on (cx, cy)."""
    c, s = np.cos(heading)[..., None], np.sin(heading)[..., None]
    half_l = (np.asarray(length, dtype=np.float64) / 2)[..., None] * np.array([1, -1, -1, 1])
    half_w = (np.asarray(width, dtype=np.float64) / 2)[..., None] * np.array([1, 1, -1, -1])
    return np.stack([cx[..., None] + c * half_l - s * half_w,
                     cy[..., None] + s * half_l + c * half_w], axis=-1)


def _boxes_collide(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...]) -> np.ndarray:
    """nuPlan's ``in_collision`` for pairs of boxes (cx, cy, heading, length, width), arrays
    broadcast to [P]: the bounding circles overlap and the polygons intersect (touching counts)."""
    both = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (*a, *b)))
    a, b = both[:5], both[5:]
    out = np.zeros(a[0].shape, dtype=bool)
    near = (np.hypot(a[0] - b[0], a[1] - b[1])
            < (np.hypot(a[3], a[4]) + np.hypot(b[3], b[4])) / 2)
    if near.any():
        pa = shapely.polygons(box_corners(*(v[near] for v in a)))
        pb = shapely.polygons(box_corners(*(v[near] for v in b)))
        out[near] = shapely.intersects(pa, pb)
    return out
