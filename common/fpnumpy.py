"""`common.fpmath` as numpy ufuncs: drop-ins for ``np.sin``, ``np.cos``, ``np.tan``,
``np.arctan``, ``np.arctan2``, ``np.arccos`` and ``np.hypot`` whose bits do not depend on the
CPU (broadcasting, float64 out). Each element is computed by the scalar kernel of the same
function, so arrays and scalars agree bit for bit."""

from __future__ import annotations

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
