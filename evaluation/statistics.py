"""Uncertainty of the evaluation's figures: percentile-bootstrap intervals over scenarios
(docs/method.md §6).

Every interval resamples the scenarios with replacement (one ``rng.integers`` draw of
``[resamples, n]`` indices from ``seed``, so a seed gives the same interval on every run and
intervals over the same ``n`` scenarios share their resamples) and takes the ``level`` central
percentiles of the resampled means. The paired difference of two scorers resamples the
scenarios both ran, so what the scenarios share (their difficulty) cancels.

Small samples: n = 0 gives no mean and no interval; n = 1 gives the mean and no interval
(``low`` and ``high`` None), because one scenario shows nothing of the spread: a zero-width
interval there would read as certainty, and a difference of one scenario as "better".

numpy only: no project imports (the bottom layer of evaluation).
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

BETTER, WORSE, CANNOT_TELL = "better", "worse", "cannot tell"


@dataclass(frozen=True)
class Estimate:
    """A mean over ``n`` scenarios and its bootstrap interval (None where n < 2)."""

    mean: float | None
    low: float | None
    high: float | None
    n: int

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Difference(Estimate):
    """The paired difference ``a − b`` over the scenarios both sides ran; ``dropped`` counts
    the scenarios only one side ran."""

    dropped: int = 0
    verdict: str = CANNOT_TELL


@dataclass(frozen=True)
class BestShares:
    """Per scorer, the share of scenarios where it alone scores highest; ``tie`` the share
    where the highest score is shared (nobody is best there). Over the ``n`` scenarios every
    scorer ran; ``dropped`` counts the others."""

    shares: dict[str, Estimate]
    tie: Estimate
    n: int
    dropped: int

    def as_dict(self) -> dict:
        return {"shares": {k: v.as_dict() for k, v in self.shares.items()},
                "tie": self.tie.as_dict(), "n": self.n, "dropped": self.dropped}


def bootstrap_mean(values: Sequence[float] | np.ndarray, *, resamples: int = 10_000,
                   level: float = 0.95, seed: int = 0) -> Estimate:
    """The mean of ``values`` (one per scenario) with its percentile-bootstrap interval."""
    if resamples < 1 or not 0.0 < level < 1.0:
        raise ValueError(f"bootstrap: resamples {resamples} must be ≥ 1, level {level} in (0, 1)")
    x = np.asarray(values, dtype=np.float64).ravel()
    if not np.isfinite(x).all():
        raise ValueError("bootstrap: every value must be finite")
    n = int(x.size)
    if n == 0:
        return Estimate(None, None, None, 0)
    mean = float(x.mean())
    if n == 1:
        return Estimate(mean, None, None, 1)
    idx = np.random.default_rng(seed).integers(0, n, size=(resamples, n))
    low, high = np.quantile(x[idx].mean(axis=1), [(1.0 - level) / 2, (1.0 + level) / 2])
    return Estimate(mean, float(low), float(high), n)


def verdict(low: float | None, high: float | None) -> str:
    """"better" where the interval of a difference lies above 0, "worse" below, else
    "cannot tell" (no interval included)."""
    if low is None or high is None:
        return CANNOT_TELL
    return BETTER if low > 0 else WORSE if high < 0 else CANNOT_TELL


def paired_difference(a: Mapping[Hashable, float], b: Mapping[Hashable, float], *,
                      resamples: int = 10_000, level: float = 0.95, seed: int = 0
                      ) -> Difference:
    """``mean(a) − mean(b)`` over the scenarios (keys) both hold, its interval (scenarios
    resampled, the same ones on both sides) and the verdict on ``a`` against ``b``."""
    common = sorted(a.keys() & b.keys(), key=repr)  # repr: a fixed order for any key type
    d = np.array([a[k] - b[k] for k in common], dtype=np.float64)
    e = bootstrap_mean(d, resamples=resamples, level=level, seed=seed)
    return Difference(e.mean, e.low, e.high, e.n, dropped=len(a.keys() ^ b.keys()),
                      verdict=verdict(e.low, e.high))


def strictly_best(scores: Mapping[str, Mapping[Hashable, float]], *, resamples: int = 10_000,
                  level: float = 0.95, seed: int = 0) -> BestShares:
    """The share of scenarios where each scorer (``scores``: scorer → scenario → score) is
    strictly best, over the scenarios every scorer ran. Equal scores (exactly: scorers that
    drive the same trajectory score the same bits) make a tie: nobody is best there."""
    names = list(scores)
    keys = [set(scores[s]) for s in names]
    common = sorted(set.intersection(*keys), key=repr) if keys else []
    union = set.union(*keys) if keys else set()
    m = np.array([[scores[s][k] for s in names] for k in common],
                 dtype=np.float64).reshape(len(common), len(names))
    top = m == m.max(axis=1, initial=-np.inf, keepdims=True)
    alone = top.sum(axis=1) == 1
    kw = {"resamples": resamples, "level": level, "seed": seed}
    return BestShares(
        shares={s: bootstrap_mean((top[:, j] & alone).astype(np.float64), **kw)
                for j, s in enumerate(names)},
        tie=bootstrap_mean((~alone).astype(np.float64), **kw),
        n=len(common), dropped=len(union) - len(common))
