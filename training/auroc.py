"""AUROC of demonstrations against perturbed plans, shared by training (`training.train`) and
the neural critic (`evaluation.baselines.critic_training`). A module of its own, with no
torch, so that the critic's DVC stage does not depend on the SLN's training code: a change
there would retrain the critics (whose 2-thread training is not bit-reproducible)."""

from __future__ import annotations

import numpy as np


def auroc(pos: np.ndarray, neg: np.ndarray) -> float:
    """P(score of a demonstration > score of a perturbed plan), ties count ½ (Mann–Whitney)."""
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    allv = np.concatenate([pos, neg])
    order = allv.argsort(kind="mergesort")
    ranks = np.empty(len(allv))
    sorted_v = allv[order]
    # average ranks for ties
    _, first, counts = np.unique(sorted_v, return_index=True, return_counts=True)
    avg = first + (counts - 1) / 2.0 + 1
    ranks[order] = np.repeat(avg, counts)
    u = ranks[: len(pos)].sum() - len(pos) * (len(pos) + 1) / 2
    return float(u / (len(pos) * len(neg)))
