"""The planner's tie-break (`evaluation.planning.simulator.pick`) and the ranking
diagnostic's figures (`evaluation.ranking`)."""

from __future__ import annotations

import numpy as np
import pytest

from evaluation.planning.simulator import PROGRESS, pick
from evaluation.ranking import _distinct, add, ranking_table
from features.signals import Plans


def _signals(progress: list[float]) -> np.ndarray:
    s = np.zeros((len(progress), 80, 62), np.float32)
    s[:, -1, PROGRESS] = progress
    return s


def test_a_clear_best_wins_whatever_the_rule() -> None:
    rng = np.random.default_rng(0)
    for rule in ("random", "progress", "first"):
        assert pick(np.array([0.1, 0.5, 0.3]), _signals([9, 1, 5]), rule, 1e-3, rng) == 1


def test_ties_go_by_the_rule_never_silently_to_candidate_zero() -> None:
    scores = np.array([0.5, 0.5004, 0.2, 0.4999])  # 0, 1 and 3 tied within 1e-3
    sig = _signals([1.0, 3.0, 9.0, 7.0])
    assert pick(scores, sig, "first", 1e-3, np.random.default_rng(0)) == 0
    assert pick(scores, sig, "progress", 1e-3, np.random.default_rng(0)) == 3
    picks = [pick(scores, sig, "random", 1e-3, np.random.default_rng(s)) for s in range(300)]
    counts = np.bincount(picks, minlength=4)
    assert counts[2] == 0 and all(60 < counts[i] < 140 for i in (0, 1, 3))  # uniform
    again = [pick(scores, sig, "random", 1e-3, np.random.default_rng(s)) for s in range(300)]
    assert picks == again  # seeded
    assert pick(np.array([np.nan, 0.2]), sig[:2], "random", 1e-3,
                np.random.default_rng(0)) == 1  # NaN never wins
    with pytest.raises(ValueError, match="tie_break"):
        pick(scores, sig, "closest", 1e-3, np.random.default_rng(0))


def test_identical_proposals_share_a_label() -> None:
    t = np.linspace(0, 10, 80)
    paths = [t, t, t + 1.0, t + 0.005]
    plans = Plans(*(np.array(v) for v in (paths, np.zeros((4, 80)), np.zeros((4, 80)),
                                          np.ones((4, 80)), np.zeros((4, 80)))))
    assert _distinct(plans).tolist() == [0, 0, 2, 0]


def test_ranking_table_ratios() -> None:
    total: dict = {}
    add(total, {"proposals": 15, "accepted": 5, "er_accepted": 10, "accepted_of_er": 4,
                "replans": 1, "tied": 1, "first": 0.5, "same_as_sln": 1})
    add(total, {"proposals": 15, "accepted": 10, "er_accepted": 10, "accepted_of_er": 6,
                "replans": 1, "tied": 0, "first": 0.0, "same_as_sln": 0})
    row = ranking_table({("turn", "sln"): total})[("turn", "sln")]
    assert row == {"accept": 0.5, "accept_of_er": 0.5, "tied": 0.5, "first": 0.25,
                   "same_as_sln": 0.5, "replans": 2}
    empty = ranking_table({("turn", "er"): {"proposals": 0, "accepted": 0, "er_accepted": 0,
                                            "accepted_of_er": 0, "replans": 0, "tied": 0,
                                            "first": 0}})
    assert empty[("turn", "er")]["accept"] is None
