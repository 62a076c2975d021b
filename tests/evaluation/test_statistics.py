"""The bootstrap intervals of evaluation.statistics: against the closed form of a normal mean,
their coverage, the paired difference and its verdicts, the strictly-best shares."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evaluation.statistics import (
    BETTER,
    CANNOT_TELL,
    WORSE,
    Estimate,
    bootstrap_mean,
    paired_difference,
    strictly_best,
    verdict,
)

Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile


def test_interval_matches_the_closed_form_of_a_known_variance_sample() -> None:
    """A normal sample rescaled to mean μ and (population) σ exactly: the bootstrap's interval
    of the mean is μ ± z·σ/√n up to its Monte Carlo error (≈ 1.4 % of the half-width per end
    at 10 000 resamples) and the mean's skew (≈ 0 here): each end within 5 % of the
    half-width."""
    n, mu, sigma = 1000, 0.7, 0.2
    z = np.random.default_rng(1).standard_normal(n)
    x = mu + sigma * (z - z.mean()) / z.std()  # ddof 0: the bootstrap's plug-in variance
    e = bootstrap_mean(x, resamples=10_000, level=0.95, seed=0)
    half = Z95 * sigma / math.sqrt(n)
    assert e.n == n and e.mean == pytest.approx(mu, abs=1e-12)
    assert e.low == pytest.approx(mu - half, abs=0.05 * half)
    assert e.high == pytest.approx(mu + half, abs=0.05 * half)


def test_other_levels_match_the_closed_form_too() -> None:
    n, sigma = 1000, 1.0
    z = np.random.default_rng(2).standard_normal(n)
    x = sigma * (z - z.mean()) / z.std()
    for level, q in ((0.8, 1.2815515655446004), (0.99, 2.5758293035489004)):
        e = bootstrap_mean(x, resamples=10_000, level=level, seed=3)
        half = q * sigma / math.sqrt(n)
        assert e.low == pytest.approx(-half, abs=0.06 * half)
        assert e.high == pytest.approx(half, abs=0.06 * half)


def test_coverage_of_a_known_mean_over_many_samples() -> None:
    """1000 samples of 30 from N(0.5, 0.1²): the 95 % interval holds 0.5 in ~94 % of them (the
    percentile bootstrap of a small sample runs a little short: its plug-in variance and z in
    place of t give ≈ 93.6 % at n = 30); 0.91–0.97 is ± 4 standard errors of that share."""
    rng = np.random.default_rng(7)
    hits = 0
    trials = 1000
    for seed in range(trials):
        x = rng.normal(0.5, 0.1, size=30)
        e = bootstrap_mean(x, resamples=2000, seed=seed)
        hits += e.low <= 0.5 <= e.high
    assert 0.91 <= hits / trials <= 0.97


def test_a_seed_gives_the_same_interval_and_another_seed_another() -> None:
    x = np.random.default_rng(0).uniform(size=50)
    assert bootstrap_mean(x, seed=4) == bootstrap_mean(list(x), seed=4)
    assert bootstrap_mean(x, seed=4) != bootstrap_mean(x, seed=5)


def test_no_scenario_and_one_scenario() -> None:
    assert bootstrap_mean([]) == Estimate(None, None, None, 0)
    assert bootstrap_mean([0.25]) == Estimate(0.25, None, None, 1)
    d = paired_difference({"s": 0.9}, {"s": 0.1})
    assert (d.mean, d.low, d.high, d.n, d.verdict) == (pytest.approx(0.8), None, None, 1,
                                                       CANNOT_TELL)
    d = paired_difference({"s": 0.9}, {"t": 0.1})
    assert (d.mean, d.n, d.dropped, d.verdict) == (None, 0, 2, CANNOT_TELL)


def test_bad_input_is_refused() -> None:
    with pytest.raises(ValueError):
        bootstrap_mean([0.1, float("nan")])
    with pytest.raises(ValueError):
        bootstrap_mean([0.1, 0.2], level=1.0)
    with pytest.raises(ValueError):
        bootstrap_mean([0.1, 0.2], resamples=0)


def test_the_difference_of_a_scorer_with_itself_is_exactly_zero() -> None:
    a = {f"s{i}": v for i, v in enumerate(np.random.default_rng(0).uniform(size=40))}
    d = paired_difference(a, dict(a))
    assert (d.mean, d.low, d.high, d.n, d.dropped) == (0.0, 0.0, 0.0, 40, 0)
    assert d.verdict == CANNOT_TELL


def test_verdicts() -> None:
    rng = np.random.default_rng(0)
    b = {i: v for i, v in enumerate(rng.uniform(0.2, 0.8, size=40))}
    a = {i: v + 0.1 + rng.normal(0, 0.02) for i, v in b.items()}
    assert paired_difference(a, b).verdict == BETTER
    assert paired_difference(b, a).verdict == WORSE
    # differences of ±0.1 in turn: mean 0, the interval straddles it
    c = {i: v + (0.1 if i % 2 else -0.1) for i, v in b.items()}
    d = paired_difference(c, b)
    assert d.verdict == CANNOT_TELL and d.mean == pytest.approx(0.0, abs=1e-12)
    assert d.low < 0 < d.high
    assert verdict(0.01, 0.2) == BETTER and verdict(-0.2, -0.01) == WORSE
    assert verdict(0.0, 0.2) == CANNOT_TELL and verdict(None, None) == CANNOT_TELL


def test_the_pair_drops_and_counts_the_scenarios_one_side_lacks() -> None:
    a = {i: 0.1 * (i % 7) for i in range(10)}
    b = {i: 0.05 * (i % 5) for i in range(3, 13)}
    d = paired_difference(a, b)
    assert (d.n, d.dropped) == (7, 6)
    assert d.mean == pytest.approx(np.mean([a[i] - b[i] for i in range(3, 10)]))
    # the key order of the inputs does not matter
    assert paired_difference(dict(reversed(a.items())), b) == d


def test_strictly_best_with_ties() -> None:
    scores = {"sln": {1: 1.0, 2: 0.5, 3: 0.5, 4: 0.2, 5: 0.9},
              "er": {1: 0.9, 2: 0.5, 3: 0.7, 4: 0.2, 6: 1.0},
              "nc": {1: 0.1, 2: 0.1, 3: 0.1, 4: 0.2, 5: 0.0}}
    b = strictly_best(scores, resamples=500)
    assert (b.n, b.dropped) == (4, 2)  # scenarios 5 and 6: not every scorer ran them
    assert {s: e.mean for s, e in b.shares.items()} == {"sln": 0.25, "er": 0.25, "nc": 0.0}
    assert b.tie.mean == 0.5  # scenario 2 (SLN = ER) and 4 (all three)
    assert (b.shares["nc"].low, b.shares["nc"].high) == (0.0, 0.0)
    assert set(b.as_dict()) == {"shares", "tie", "n", "dropped"}


def test_strictly_best_of_nothing() -> None:
    b = strictly_best({"sln": {}, "er": {}})
    assert b.n == 0 and b.tie.mean is None and b.shares["sln"] == Estimate(None, None, None, 0)


scores = st.lists(st.floats(0.0, 1.0), min_size=2, max_size=40)


@settings(max_examples=60, deadline=None)
@given(scores, st.integers(0, 2**32 - 1))
def test_the_interval_holds_the_mean(xs: list[float], seed: int) -> None:
    e = bootstrap_mean(xs, resamples=1000, seed=seed)
    assert e.low - 1e-12 <= e.mean <= e.high + 1e-12
    assert min(xs) - 1e-12 <= e.low and e.high <= max(xs) + 1e-12


@settings(max_examples=60, deadline=None)
@given(scores, st.floats(-5.0, 5.0), st.integers(0, 2**32 - 1))
def test_shifting_every_value_shifts_the_interval(xs: list[float], c: float, seed: int) -> None:
    e = bootstrap_mean(xs, resamples=1000, seed=seed)
    s = bootstrap_mean([x + c for x in xs], resamples=1000, seed=seed)
    for got, want in ((s.mean, e.mean), (s.low, e.low), (s.high, e.high)):
        assert got == pytest.approx(want + c, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)), min_size=2, max_size=40),
       st.integers(0, 2**32 - 1))
def test_swapping_the_sides_negates_the_difference(pairs: list[tuple[float, float]],
                                                   seed: int) -> None:
    a = {i: p[0] for i, p in enumerate(pairs)}
    b = {i: p[1] for i, p in enumerate(pairs)}
    ab = paired_difference(a, b, resamples=1000, seed=seed)
    ba = paired_difference(b, a, resamples=1000, seed=seed)
    assert ba.mean == pytest.approx(-ab.mean, abs=1e-12)
    assert ba.low == pytest.approx(-ab.high, abs=1e-12)
    assert ba.high == pytest.approx(-ab.low, abs=1e-12)
    flip = {BETTER: WORSE, WORSE: BETTER, CANNOT_TELL: CANNOT_TELL}
    if min(abs(ab.low), abs(ab.high)) > 1e-9:  # clear of the boundary
        assert ba.verdict == flip[ab.verdict]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(*[st.sampled_from([0.0, 0.5, 0.8, 1.0])] * 3), min_size=1,
                max_size=30))
def test_the_shares_and_the_ties_add_up_to_one(rows: list[tuple[float, ...]]) -> None:
    names = ["sln", "er", "nc"]
    b = strictly_best({s: {i: r[j] for i, r in enumerate(rows)} for j, s in enumerate(names)},
                      resamples=200)
    assert sum(e.mean for e in b.shares.values()) + b.tie.mean == pytest.approx(1.0)
    for j, s in enumerate(names):
        alone = sum(r[j] > max(r[k] for k in range(3) if k != j) for r in rows)
        assert b.shares[s].mean == pytest.approx(alone / len(rows))
