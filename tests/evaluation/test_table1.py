"""Table I where the truth is known (`evaluation.table1`): the generator's ranges come from the
generator, and a learned θ agrees inside them or near the demonstrations' quantile."""

from __future__ import annotations

import numpy as np

from etl.synth.actors import sample_driver
from evaluation import table1


def test_the_ranges_are_the_expert_draws_of_the_generator() -> None:
    ranges = table1.generator_ranges(draws=2000, seed=1)
    rng = np.random.default_rng(9)
    for _ in range(200):  # fresh draws fall inside (the draws' own min/max bound them closely)
        d = sample_driver(rng, expert=True)
        for field, (lo, hi) in ranges.items():
            assert lo - 0.01 <= getattr(d, field) <= hi + 0.01, field
    assert set(ranges) == {f for f, _, _ in table1.EXPERT_FIELDS.values()}


def test_agreement_in_range_or_near_the_quantile() -> None:
    ranges = {"a_max": (1.0, 1.3), "b_comf": (1.6, 2.2), "a_lat_max": (1.8, 2.4),
              "headway_s": (1.2, 2.0), "speed_factor": (0.88, 0.98)}
    values = {"Comfortable.forward": np.linspace(0, 2, 2001),  # p95 = 1.9
              "FollowDistance.headway": np.linspace(1, 11, 2001)}  # p5 = 1.5
    learned = {"a": {"Comfortable.forward": 1.2, "FollowDistance.headway": 0.5,
                     "SpeedLimit.tolerance": 0.0},
               "b": {"Comfortable.forward": 1.8, "FollowDistance.headway": 1.45}}
    rows = {r["theta"]: r for r in table1.rows(learned, values, (10.0, 20.0), ranges)}
    fwd, hw, tol = (rows[k] for k in ("Comfortable.forward", "FollowDistance.headway",
                                      "SpeedLimit.tolerance"))
    assert abs(fwd["quantiles"]["p95"] - 1.9) < 1e-9 and abs(hw["quantiles"]["p5"] - 1.5) < 1e-9
    assert fwd["learned"]["a"] == {"value": 1.2, "in_range": True, "near_quantile": False,
                                   "agrees": True}
    assert fwd["learned"]["b"]["near_quantile"] and fwd["learned"]["b"]["agrees"]  # |1.8−1.9|
    assert not hw["learned"]["a"]["agrees"] and hw["learned"]["b"]["in_range"]
    # the speed tolerance in m/s: (0.88 − 1) × 20 … (0.98 − 1) × 10, below the limit
    assert np.allclose(tol["generator"], (-2.4, -0.2)) and not tol["learned"]["a"]["agrees"]
    assert tol["samples"] == 0 and tol["quantiles"] == {}
    assert table1.truth("SpeedLimit.tolerance", ranges, None) is None
