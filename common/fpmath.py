"""Trigonometry whose bits do not depend on the CPU: drop-ins for ``math.sin`` … ``math.hypot``.

numpy picks its float64 ``arctan2``, ``arccos``, ``tan``, ``power``, ``exp``, ``log`` … kernels
by the CPU's vector extensions, glibc picks FMA or SSE2 variants of ``sin``, ``cos``, ``atan2``
…, and OpenBLAS picks a ``dot`` kernel per CPU model: each gives last-bit differences between
machines, which the synthetic logs amplified into different files (docs/architecture.md §8).
These functions use only IEEE-754 +, −, ×, ÷ and √, each correctly rounded everywhere, compiled
by numba without fast-math (so no fused multiply-add), so the same input gives the same bits on
any x86-64 (or other IEEE-754) machine. `common.fpnumpy` has them as numpy ufuncs.

The algorithms are fdlibm's (Sun Microsystems, freely distributable; as in FreeBSD's libm):
Cody–Waite reduction by π/2 in three parts and the minimax kernels on [−π/4, π/4] for sin and
cos, the table-and-polynomial arctan, atan2 and acos built on it. They agree with numpy's to within
3 ulp for |x| < 2²⁰·π/2 (angles, headings; tests/common/test_fpmath.py); larger arguments stay
deterministic but lose accuracy, which no caller here needs.
"""

from __future__ import annotations

import math

from numba import njit

# π/2 in three pieces with 33 significant bits each: n·P1 and n·P2 are exact for |n| < 2²⁰
_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
_PI = 3.14159265358979311600e00
_PI_LO = 1.22464679914735317720e-16
_PIO2_HI = 1.57079632679489655800e00

_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11

_ATAN_HI = (4.63647609000806093515e-01, 7.85398163397448278999e-01,
            9.82793723247329054082e-01, 1.57079632679489655800e00)
_ATAN_LO = (2.26987774529616870924e-17, 3.06161699786838301793e-17,
            1.39033110312309984516e-17, 6.12323399573676603587e-17)
_AT0, _AT1, _AT2 = (3.33333333333329318027e-01, -1.99999999998764832476e-01,
                    1.42857142725034663711e-01)
_AT3, _AT4, _AT5 = (-1.11111104054623557880e-01, 9.09088713343650656196e-02,
                    -7.69187620504482999495e-02)
_AT6, _AT7, _AT8 = (6.66107313738753120669e-02, -5.83357013379057348645e-02,
                    4.97687799461593236017e-02)
_AT9, _AT10 = -3.65315727442169155270e-02, 1.62858201153657823623e-02


@njit(cache=True, nogil=True, inline="always")
def _ksin(x: float) -> float:
    """sin on [−π/4, π/4]."""
    z = x * x
    w = z * z
    r = _S2 + z * (_S3 + z * _S4) + z * w * (_S5 + z * _S6)
    return x + z * x * (_S1 + z * r)


@njit(cache=True, nogil=True, inline="always")
def _kcos(x: float) -> float:
    """cos on [−π/4, π/4]."""
    z = x * x
    w = z * z
    r = z * (_C1 + z * (_C2 + z * _C3)) + w * w * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + z * r)


@njit(cache=True, nogil=True, inline="always")
def _reduce(x: float) -> tuple[float, int]:
    """x = r + n·π/2 with |r| ≲ π/4; returns (r, n mod 4)."""
    n = math.floor(x * _INV_PIO2 + 0.5)
    r = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_3
    return r, int(n - 4.0 * math.floor(n * 0.25))


@njit(cache=True, nogil=True)
def sin(x: float) -> float:
    if not math.isfinite(x):
        return x - x  # nan
    if abs(x) < 2.0**-27:  # sin x = x to double precision (and keeps −0)
        return x
    if abs(x) < 0.7853981633974483:
        return _ksin(x)
    r, q = _reduce(x)
    if q == 0:
        return _ksin(r)
    if q == 1:
        return _kcos(r)
    if q == 2:
        return -_ksin(r)
    return -_kcos(r)


@njit(cache=True, nogil=True)
def cos(x: float) -> float:
    if not math.isfinite(x):
        return x - x
    if abs(x) < 0.7853981633974483:
        return _kcos(x)
    r, q = _reduce(x)
    if q == 0:
        return _kcos(r)
    if q == 1:
        return -_ksin(r)
    if q == 2:
        return -_kcos(r)
    return _ksin(r)


@njit(cache=True, nogil=True)
def tan(x: float) -> float:
    return sin(x) / cos(x)


@njit(cache=True, nogil=True)
def atan(x: float) -> float:
    if math.isnan(x):
        return x
    sign = -1.0 if x < 0.0 or (x == 0.0 and math.copysign(1.0, x) < 0.0) else 1.0
    a = abs(x)
    if a < 0.4375:
        k = -1
    elif a < 0.6875:
        k, a = 0, (2.0 * a - 1.0) / (2.0 + a)
    elif a < 1.1875:
        k, a = 1, (a - 1.0) / (a + 1.0)
    elif a < 2.4375:
        k, a = 2, (a - 1.5) / (1.0 + 1.5 * a)
    else:
        k, a = 3, -1.0 / a
    z = a * a
    w = z * z
    s1 = z * (_AT0 + w * (_AT2 + w * (_AT4 + w * (_AT6 + w * (_AT8 + w * _AT10)))))
    s2 = w * (_AT1 + w * (_AT3 + w * (_AT5 + w * (_AT7 + w * _AT9))))
    if k < 0:
        return sign * (a - a * (s1 + s2))
    return sign * (_ATAN_HI[k] - ((a * (s1 + s2) - _ATAN_LO[k]) - a))


@njit(cache=True, nogil=True)
def atan2(y: float, x: float) -> float:
    """``math.atan2``'s quadrants and signed zeros; ±π/2, ±π/4, ±3π/4 at infinities."""
    if math.isnan(x) or math.isnan(y):
        return x + y
    y_neg = y < 0.0 or (y == 0.0 and math.copysign(1.0, y) < 0.0)
    x_neg = x < 0.0 or (x == 0.0 and math.copysign(1.0, x) < 0.0)
    if y == 0.0:
        if x_neg:
            return -_PI if y_neg else _PI
        return y
    if x == 0.0 or (math.isinf(y) and not math.isinf(x)):
        return -_PIO2_HI if y_neg else _PIO2_HI
    if math.isinf(x):
        if math.isinf(y):
            z = 0.25 * _PI if not x_neg else 0.75 * _PI
            return -z if y_neg else z
        z = _PI if x_neg else 0.0
        return -z if y_neg else z
    z = atan(abs(y / x))
    if not x_neg:
        return -z if y_neg else z
    z = _PI - (z - _PI_LO)
    return -z if y_neg else z


@njit(cache=True, nogil=True)
def acos(x: float) -> float:
    """Returns nan outside [−1, 1] (``math.acos`` raises)."""
    if not abs(x) <= 1.0:
        return math.nan
    return atan2(math.sqrt((1.0 - x) * (1.0 + x)), x)


@njit(cache=True, nogil=True)
def hypot(x: float, y: float) -> float:
    """√(x² + y²), scaled by a power of two (exact) where the squares would under- or
    overflow."""
    if math.isinf(x) or math.isinf(y):
        return math.inf
    a, b = abs(x), abs(y)
    m = max(a, b)
    s = 1.0  # a power of two: scaling by it is exact
    if m > 2.0**500:
        s = 2.0**-600
    elif 0.0 < m < 2.0**-500:
        s = 2.0**600
    a, b = a * s, b * s
    return math.sqrt(a * a + b * b) / s
