"""One seeded draw of a subset, shared by training (the train cap, the calibration sample)
and the evaluation (window caps, explained rejections), so the same cap and seed pick the
same windows everywhere."""

from __future__ import annotations

import numpy as np


def seeded_draw(n: int, cap: int | None, seed: int) -> np.ndarray:
    """Indices of at most ``cap`` of ``n`` items: a seeded uniform draw without replacement,
    in index order; all of them (``arange(n)``) where ``cap`` is None or ≥ n."""
    if cap is None or n <= cap:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, cap, replace=False))
