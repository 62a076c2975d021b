"""Diagnostic: do the scorers rank the planner's proposals? At the logged ego states of the
evaluation's scenarios (a re-plan a second along the logged path, the configured PDM
proposals), per type and scorer: the share of proposals accepted (score > 0), the share of
ER's accepted ones it accepts too, the share of re-plans whose best score is tied within
``evaluation.tie_tol``, and the share whose best is candidate 0 (`evaluation.ranking`).
Targets (issue 22): SLN accepts ≥ 50 % of what ER accepts and is tied on ≤ 10 % of re-plans;
the crisp rules choose as SLN does (``same_as_sln``) on ≥ 90 %.

    .venv/bin/python benchmarks/diag_ranking.py
        [--params params.yaml [--params profiles/decisive/params.yaml]] [--per-type N]
        [--split val] [--scorers sln,crisp,er,nc] [--json out.json]

``--split val`` (with the default profile's seeded pick) is the one to tune on; the decisive
list is test scenarios.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params", type=Path, action="append",
                    help="params files, layered in order (default: params.yaml)")
    ap.add_argument("--per-type", type=int, default=None,
                    help="scenarios per type (default: the configured list or pick)")
    ap.add_argument("--split", default=None, help="evaluation.split of a seeded pick (val/test)")
    ap.add_argument("--scorers", default="sln,crisp,er,nc")
    ap.add_argument("--models", type=Path, default=None, help="models root (default: paths.models)")
    ap.add_argument("--json", type=Path, default=None, help="also write the table here")
    args = ap.parse_args()

    from tqdm import tqdm

    from common.config import load_config
    from common.determinism import pin_cpu_kernels
    from evaluation.ranking import FIGURES, add, ranking_table, scenario_ranking
    from evaluation.scorers import make_scorer
    from evaluation.stage import scenario_jobs

    pin_cpu_kernels()
    sets = [f"evaluation.split={args.split}"] if args.split else []
    if args.per_type:
        sets += [f"evaluation.scenarios_per_type={args.per_type}"]
    cfg = load_config(args.params or [REPO / "params.yaml"], sets)
    if args.per_type and cfg.evaluation.scenario_list is not None:
        cfg = cfg.model_copy(update={"evaluation": cfg.evaluation.model_copy(
            update={"scenario_list": None})})
    rows = scenario_jobs(cfg).to_dicts()
    kinds = args.scorers.split(",")
    models = args.models or cfg.path("models")
    sums: dict[tuple[str, str], dict] = {}
    loaded: dict[str, dict] = {}
    for row in tqdm(rows, desc="scenarios", unit="scenario"):
        typ = row["scenario_type"]
        if typ not in loaded:
            loaded = {typ: {k: make_scorer(k, Path(models) / typ) for k in kinds}}
        part = scenario_ranking(cfg, row, cfg.path("logs"), cfg.path("maps"), loaded[typ])
        for k, o in part.items():
            add(sums.setdefault((typ, k), {}), o)
            add(sums.setdefault(("all", k), {}), o)
    table = ranking_table(sums)
    head = f"{'type':<12} {'scorer':<6} " + " ".join(f"{f:>13}" for f in FIGURES) + "  replans"
    print(head)
    print("-" * len(head))
    for (typ, k), v in sorted(table.items(), key=lambda kv: (kv[0][0] == "all", kv[0])):
        cells = " ".join(f"{v[f]:>13.3f}" if v[f] is not None else f"{'–':>13}" for f in FIGURES)
        print(f"{typ:<12} {k:<6} {cells}  {v['replans']:>7}")
    sln = table.get(("all", "sln"))
    if sln and sln["accept_of_er"] is not None:
        print(f"\nSLN accepts {sln['accept_of_er']:.1%} of ER's accepted proposals "
              f"(target ≥ 50 %), tied on {sln['tied']:.1%} of re-plans (target ≤ 10 %)")
    if args.json:
        args.json.write_text(json.dumps({f"{t}/{k}": v for (t, k), v in table.items()},
                                        indent=1))


if __name__ == "__main__":
    main()
