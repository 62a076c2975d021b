"""The closed-loop score of one scenario and the means over scenarios.

A scenario's score is, as in nuPlan's ``closed_loop_*_weighted_average`` aggregator::

    score = Π multipliers × Σ wᵢ·sᵢ / Σ wᵢ
    multipliers: no_ego_at_fault_collisions ∈ {0, 0.5, 1}, drivable_area_compliance ∈ {0, 1},
                 driving_direction_compliance ∈ {0, 0.5, 1}, ego_is_making_progress ∈ {0, 1}
    weighted:    ego_progress_along_expert_route (5), time_to_collision_within_bound (5),
                 speed_limit_compliance (4), ego_is_comfortable (2)
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Mapping, Sequence

import numpy as np

from evaluation.metrics.definitions import CLS_MULTIPLIERS, CLS_WEIGHTS


def closed_loop_score(metrics: Mapping[str, float],
                      weights: Mapping[str, float] = CLS_WEIGHTS,
                      multipliers: Sequence[str] = CLS_MULTIPLIERS) -> float:
    """Π multipliers × the weighted mean of the weighted metrics (all must be present)."""
    missing = [k for k in (*multipliers, *weights) if k not in metrics]
    if missing:
        raise KeyError(f"closed_loop_score: missing metrics {missing}")
    factor = math.prod(float(metrics[k]) for k in multipliers)
    total = sum(weights.values())
    return factor * sum(w * float(metrics[k]) for k, w in weights.items()) / total


def aggregate(scores: Sequence[Mapping[str, object]], by: str = "scenario_type"
              ) -> dict[str, dict[str, dict[str, float]]]:
    """Means of every numeric value (booleans as 0/1) per ``by`` group and over all scenarios.

    Returns ``{"per_type": {group: {key: mean, …, "num_scenarios": n}}, "overall": {…}}``. The
    overall mean is over scenarios, which is nuPlan's final score (type means weighted by
    their number of scenarios).
    """
    groups: dict[str, list[Mapping[str, object]]] = defaultdict(list)
    for s in scores:
        groups[str(s.get(by, "all"))].append(s)
    return {"per_type": {g: _means(rows) for g, rows in sorted(groups.items())},
            "overall": _means(scores)}


def _means(rows: Sequence[Mapping[str, object]]) -> dict[str, float]:
    values: dict[str, list[float]] = defaultdict(list)
    for row in rows:
        for key, value in row.items():
            if isinstance(value, bool | int | float | np.integer | np.floating):
                values[key].append(float(value))
    out = {k: float(np.nanmean(v)) if not np.all(np.isnan(v)) else math.nan
           for k, v in values.items()}
    out["num_scenarios"] = float(len(rows))
    return out
