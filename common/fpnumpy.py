"""`common.fpmath` as numpy ufuncs: drop-ins for ``np.sin``, ``np.cos``, ``np.tan``,
``np.arctan``, ``np.arctan2``, ``np.arccos`` and ``np.hypot`` whose bits do not depend on the
CPU (broadcasting, float64 out). Each element is computed by the scalar kernel of the same
function, so arrays and scalars agree bit for bit."""

from __future__ import annotations

import numpy as np
from numba import vectorize

from common import fpmath

_ONE, _TWO = ["float64(float64)"], ["float64(float64, float64)"]


def _ufunc(kernel, signatures: list[str]):
    """The scalar kernel's own Python source compiled as a numpy ufunc (cached beside it)."""
    return vectorize(signatures, cache=True, nopython=True)(kernel.py_func)


sin = _ufunc(fpmath.sin, _ONE)
cos = _ufunc(fpmath.cos, _ONE)
tan = _ufunc(fpmath.tan, _ONE)
arctan = _ufunc(fpmath.atan, _ONE)
arctan2 = _ufunc(fpmath.atan2, _TWO)
arccos = _ufunc(fpmath.acos, _ONE)
hypot = _ufunc(fpmath.hypot, _TWO)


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
