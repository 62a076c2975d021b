"""Can a scorer rank the planner's proposals? At the logged ego states of evaluation scenarios
(one re-plan a second along the logged path), the proposals the closed loop would see (the
configured proposer, `evaluation.planning.simulator`), scored by every scorer
(docs/method.md §6, "Ranking the proposals").

Per scenario type and scorer:

* ``accept``: the share of proposals it accepts (score > 0);
* ``accept_of_er``: of the proposals ER accepts, the share it accepts too;
* ``tied``: the share of re-plans whose best score is tied (another proposal within
  ``evaluation.tie_tol``), where the planner's tie-break decides and not the scorer; only
  proposals that differ count (PDM's IDM gives several the same path when the ego is held
  behind a stopped lead or a red light: no scorer can tell those apart);
* ``first``: the share of re-plans whose best (ties: every tied one counted pro rata) is
  candidate 0, the slowest proposal with the −1 m offset;
* ``same_as_sln``: the share of re-plans where the scorer's best and SLN's can be the same
  proposal (their tied sets meet): for the crisp rules, whether they choose as the soft
  scorer does.

`benchmarks/diag_ranking.py` prints the table; `flora evaluate` does not run it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from common.config import FloraConfig

FIGURES = ("accept", "accept_of_er", "tied", "first", "same_as_sln")


def scenario_ranking(cfg: FloraConfig, row: dict, logs_dir: Path, maps_dir: Path,
                     scorers: dict[str, object], every_s: float = 1.0) -> dict[str, dict]:
    """Per scorer, the sums behind `FIGURES` over the re-plans of one scenario."""
    from evaluation.planning.proposals import EgoState
    from evaluation.planning.simulator import _propose
    from evaluation.runs import sim_config
    from evaluation.stage import load_scenario
    from features.signals import signals_for

    base = sim_config(cfg)
    dt = 1.0 / cfg.etl.hz
    f0 = int(row["start_frame"])
    log, scene, _ = load_scenario(Path(logs_dir) / f"{row['log_name']}.db", Path(maps_dir), f0,
                                  base.steps + base.horizon, dt)
    ego = log.ego.slice(f0, base.steps)
    e = cfg.evaluation
    out = {k: {"proposals": 0, "accepted": 0, "er_accepted": 0, "accepted_of_er": 0,
               "replans": 0, "tied": 0, "first": 0.0, "same_as_sln": 0} for k in scorers}
    step = max(1, int(round(every_s / dt)))
    for k in range(0, min(base.steps, len(ego)), step):
        r = ego.row(k, named=True)
        state = EgoState(r["x"], r["y"], r["heading"], max(r["v_lon"], 0.0), r["a_lon"],
                         r["yaw_rate"])
        window = scene.window(k, base.horizon)
        plans = _propose(window, state, scene.route_mask, base)  # as the closed loop does
        signals = signals_for(window, plans)
        distinct = _distinct(plans)
        scores = {name: np.asarray(s.score(signals), dtype=np.float64)
                  for name, s in scorers.items()}
        er_ok = scores["er"] > 0 if "er" in scores else None
        best = {name: np.flatnonzero(s >= s.max() - e.tie_tol) for name, s in scores.items()}
        for name, s in scores.items():
            o = out[name]
            tied = best[name]
            n_tied = len(np.unique(distinct[tied]))
            o["proposals"] += len(s)
            o["accepted"] += int((s > 0).sum())
            if er_ok is not None:
                o["er_accepted"] += int(er_ok.sum())
                o["accepted_of_er"] += int((s[er_ok] > 0).sum())
            o["replans"] += 1
            o["tied"] += int(n_tied > 1)
            o["first"] += float(0 in tied) / len(tied)
            o["same_as_sln"] += int(len(np.intersect1d(tied, best.get("sln", []))) > 0)
    return out


def _distinct(plans, tol_m: float = 0.01) -> np.ndarray:
    """[N] a label per proposal, equal for proposals whose paths are the same within
    ``tol_m`` at every step."""
    xy = np.stack([plans.x, plans.y], -1)  # [N, T, 2]
    labels = np.arange(len(xy))
    for i in range(len(xy)):
        for j in range(i):
            if labels[j] == j and np.abs(xy[i] - xy[j]).max() <= tol_m:
                labels[i] = j
                break
    return labels


def ranking_table(sums: dict[tuple[str, str], dict]) -> dict[tuple[str, str], dict]:
    """(type, scorer) → `FIGURES` from the summed counts (None where undefined)."""
    def ratio(a: float, b: float) -> float | None:
        return a / b if b else None

    return {key: {"accept": ratio(o["accepted"], o["proposals"]),
                  "accept_of_er": ratio(o["accepted_of_er"], o["er_accepted"]),
                  "tied": ratio(o["tied"], o["replans"]),
                  "first": ratio(o["first"], o["replans"]),
                  "same_as_sln": ratio(o.get("same_as_sln", 0), o["replans"]),
                  "replans": o["replans"]}
            for key, o in sums.items()}


def add(total: dict, part: dict) -> None:
    for k, v in part.items():
        total[k] = total.get(k, 0) + v
