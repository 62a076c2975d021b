"""`common.fpmath` / `common.fpnumpy`: numpy's and libm's results to within a few ulp, math's
quadrants and signed zeros, and the same bits everywhere (a golden digest over a fixed grid:
a CPU whose vector path changed a single bit would fail it)."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common import fpmath as fm
from common import fpnumpy as fnp

ANGLES = st.floats(-1e4, 1e4, allow_nan=False, allow_subnormal=True)
UNIT = st.floats(-1.0, 1.0, allow_nan=False)


def _ulps(a: float, b: float) -> float:
    return abs(a - b) / math.ulp(max(abs(b), 1e-300))


def _close(got: float, want: float, x: float, ulps: float = 3) -> bool:
    """Within ``ulps`` of the result, or (near a zero of sin / cos, where the reduction by π/2
    leaves a tiny remainder) within 2⁻¹⁰⁰·max(1, |x|) absolutely."""
    return _ulps(got, want) <= ulps or abs(got - want) <= 2.0**-100 * max(1.0, abs(x))


@settings(deadline=None)
@given(ANGLES)
def test_sin_cos_tan_atan_are_within_3_ulp_of_libm(x: float) -> None:
    assert _close(fm.sin(x), math.sin(x), x) and _close(fm.cos(x), math.cos(x), x)
    assert _ulps(fm.atan(x), math.atan(x)) <= 1
    if abs(math.cos(x)) > 1e-6:  # tan's pole amplifies the ulps of cos
        assert _close(fm.tan(x), math.tan(x), x, ulps=4)


@pytest.mark.parametrize("k", [1, 2, 3, 4, 100, 1000, 6000])
def test_near_multiples_of_half_pi(k: int) -> None:
    for x in (k * math.pi / 2, math.nextafter(k * math.pi / 2, 0.0)):
        assert _close(fm.sin(x), math.sin(x), x) and _close(fm.cos(x), math.cos(x), x)


@settings(deadline=None)
@given(ANGLES, ANGLES)
def test_atan2_and_hypot_are_within_1_ulp(y: float, x: float) -> None:
    assert _ulps(fm.atan2(y, x), math.atan2(y, x)) <= 1 or fm.atan2(y, x) == math.atan2(y, x)
    assert _ulps(fm.hypot(x, y), math.hypot(x, y)) <= 1 or x == y == 0


@settings(deadline=None)
@given(UNIT)
def test_acos_is_within_2_ulp(x: float) -> None:
    assert _ulps(fm.acos(x), math.acos(x)) <= 2


@pytest.mark.parametrize("y", [0.0, -0.0, 1.0, -1.0, math.inf, -math.inf, math.nan])
@pytest.mark.parametrize("x", [0.0, -0.0, 1.0, -1.0, math.inf, -math.inf, math.nan])
def test_atan2_keeps_maths_quadrants_signed_zeros_and_infinities(y: float, x: float) -> None:
    got, want = fm.atan2(y, x), math.atan2(y, x)
    if math.isnan(want):
        assert math.isnan(got)
    else:
        assert got == want and math.copysign(1, got) == math.copysign(1, want)


def test_special_values() -> None:
    assert math.isnan(fm.sin(math.inf)) and math.isnan(fm.cos(-math.inf))
    assert math.isnan(fm.acos(1.5)) and fm.acos(1.0) == 0.0 and fm.acos(-1.0) == math.pi
    assert fm.hypot(math.inf, math.nan) == math.inf
    assert math.copysign(1, fm.sin(-0.0)) < 0 and fm.cos(0.0) == 1.0


def test_ufuncs_broadcast_and_agree_with_the_scalar_kernels_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-10, 10, (2, 500))
    for vec, scalar, args in [
        (fnp.sin, fm.sin, (x,)), (fnp.cos, fm.cos, (x,)), (fnp.tan, fm.tan, (x,)),
        (fnp.arctan, fm.atan, (x,)), (fnp.arctan2, fm.atan2, (y, x)),
        (fnp.arccos, fm.acos, (x / 10,)), (fnp.hypot, fm.hypot, (x, y)),
    ]:
        out = vec(*args)
        assert out.dtype == np.float64 and out.shape == x.shape
        assert out.tobytes() == np.array([scalar(*a) for a in zip(*args, strict=True)]).tobytes()
    assert fnp.arctan2(y[:, None], x[None, :3]).shape == (500, 3)
    assert fnp.sin(np.float32(0.5)) == fm.sin(0.5)  # float32 in: computed in float64


def test_the_same_bits_on_every_machine() -> None:
    """A digest of every function on a fixed grid. It was computed once and must never change:
    if it does on some machine, that machine's arithmetic differs (or the code changed: then
    every synthetic log changes too, and dvc.lock with it)."""
    x = np.linspace(-50.0, 50.0, 20_001)
    y = np.linspace(-7.0, 9.0, 20_001)[::-1]
    parts = [fnp.sin(x), fnp.cos(x), fnp.tan(x), fnp.arctan(x), fnp.arctan2(y, x),
             fnp.arccos(x / 50.0), fnp.hypot(x, y)]
    digest = hashlib.sha256(b"".join(p.tobytes() for p in parts)).hexdigest()
    assert digest == GOLDEN


GOLDEN = "49e7eaa1732c2600e608b70f769f2fd2ad38aac56b3439b4f17dcd405374fda8"
