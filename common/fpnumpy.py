"""`common.fpmath` as numpy ufuncs: drop-ins for ``np.sin``, ``np.cos``, ``np.tan``,
``np.arctan``, ``np.arctan2``, ``np.arccos`` and ``np.hypot`` whose bits do not depend on the
CPU (broadcasting, float64 out). Each element is computed by the scalar kernel of the same
function, so arrays and scalars agree bit for bit."""

from __future__ import annotations

import numpy as np
from numba import vectorize

from common import fpmath

_ONE, _TWO = ["float64(float64)"], ["float64(float64, float64)"]


@vectorize(_ONE, cache=True, nopython=True)
def sin(x):
    return fpmath.sin(x)


@vectorize(_ONE, cache=True, nopython=True)
def cos(x):
    return fpmath.cos(x)


@vectorize(_ONE, cache=True, nopython=True)
def tan(x):
    return fpmath.tan(x)


@vectorize(_ONE, cache=True, nopython=True)
def arctan(x):
    return fpmath.atan(x)


@vectorize(_TWO, cache=True, nopython=True)
def arctan2(y, x):
    return fpmath.atan2(y, x)


@vectorize(_ONE, cache=True, nopython=True)
def arccos(x):
    return fpmath.acos(x)


@vectorize(_TWO, cache=True, nopython=True)
def hypot(x, y):
    return fpmath.hypot(x, y)


def convolve(a, v, mode: str = "full") -> np.ndarray:
    """``np.convolve`` of two 1-D float arrays without BLAS: numpy computes each output as a
    BLAS dot, whose kernel (and so its rounding) OpenBLAS picks per CPU model. Here the
    products are summed tap by tap in a fixed order (float64)."""
    a, v = np.asarray(a, np.float64), np.asarray(v, np.float64)
    if a.ndim != 1 or v.ndim != 1 or not len(a) or not len(v):
        raise ValueError("convolve: expected two non-empty 1-D arrays")
    if len(v) > len(a):
        a, v = v, a
    n, m = len(a), len(v)
    full = np.zeros(n + m - 1)
    for j in range(m):
        full[j : j + n] += v[j] * a
    if mode == "full":
        return full
    if mode == "same":
        start = (m - 1) // 2
        return full[start : start + n]
    if mode == "valid":
        return full[m - 1 : n]
    raise ValueError(f"convolve: mode {mode!r}, expected full, same or valid")
