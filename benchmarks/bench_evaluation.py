"""Benchmark: closed-loop evaluation throughput. Scenarios per second and × real time per core
for each scorer; the scaling from 1 to 2 workers of the process pool (target ≥ 1.7×); Ray's
overhead against the pool on the same work (target ≤ 10 %); and what the decisive profile and a
Val14-sized run (1,118 scenarios × 5 scorers × 2 modes) take per core. One command, ratios from
the same run:

    .venv/bin/python benchmarks/bench_evaluation.py [--per-type 2] [--no-ray]
        [--params params.yaml [--params profiles/decisive/params.yaml]]

It runs `evaluation.stage.run_scenario` on scenarios of the configured data (the default
pipeline's test split, or the profile's list) with the trained models under `paths.models`.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
VAL14_SCENARIOS = 1118


def _jobs(cfg, rows, scorers: list[str]) -> list[tuple]:
    one = cfg.model_copy(update={"evaluation": cfg.evaluation.model_copy(update={
        "scorers": scorers, "ablation_scenarios_per_type": 0})})
    cfg_json = one.model_dump_json()
    return [(cfg_json, row, str(cfg.path("logs")), str(cfg.path("maps")),
             str(cfg.path("models")), False) for row in rows]


def _timed(jobs: list[tuple], workers: int, backend: str) -> tuple[float, list[dict]]:
    from common.pool import map_jobs
    from evaluation.stage import run_scenario

    t0 = time.perf_counter()
    out = map_jobs(run_scenario, jobs, workers, "bench", False, backend=backend)
    return time.perf_counter() - t0, out


def _signature(outs: list[dict]) -> list[tuple]:
    return sorted((r["scenario_id"], r["scorer"], r["mode"], r["score"])
                  for o in outs for r in o.get("records", []))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params", type=Path, action="append",
                    help="params files, layered in order (default: params.yaml)")
    ap.add_argument("--per-type", type=int, default=2, help="scenarios per type")
    ap.add_argument("--no-ray", action="store_true", help="skip the Ray comparison")
    args = ap.parse_args()

    from common.config import load_config
    from common.determinism import pin_cpu_kernels
    from evaluation.stage import scenario_jobs

    pin_cpu_kernels()  # as every flora command does
    cfg = load_config(args.params or [REPO / "params.yaml"])
    todo = scenario_jobs(cfg)
    rows = [r for t, g in todo.group_by("scenario_type", maintain_order=True)
            for r in g.head(args.per_type).iter_rows(named=True)]
    steps_s = cfg.evaluation.scenario_s
    print(f"{len(rows)} scenarios ({args.per_type} per type), {steps_s:g} s each, modes "
          f"{', '.join(cfg.evaluation.modes)}, {os.cpu_count()} cores")

    # per scorer, one worker: × real time per core and scenario-runs per second
    per_scorer = {}
    for scorer in cfg.evaluation.scorers:
        wall, outs = _timed(_jobs(cfg, rows, [scorer]), 1, "process")
        runs = [r for o in outs for r in o.get("records", []) if r["scorer"] == scorer]
        sim = sum(r["wall_s"] for r in runs)
        per_scorer[scorer] = {"runs": len(runs), "sim_wall_s": sim, "stage_wall_s": wall,
                              "x_realtime": len(runs) * steps_s / sim,
                              "runs_per_s": len(runs) / wall}
    print("\n| scorer | runs | × real time per core (simulation) | runs/s (incl. loading) |")
    print("|---|---|---|---|")
    for s, m in per_scorer.items():
        print(f"| {s} | {m['runs']} | {m['x_realtime']:.1f} | {m['runs_per_s']:.2f} |")

    # scaling and Ray, all scorers together
    jobs = _jobs(cfg, rows, list(cfg.evaluation.scorers))
    w1, out1 = _timed(jobs, 1, "process")
    w2, out2 = _timed(jobs, 2, "process")
    assert _signature(out1) == _signature(out2), "1 and 2 workers gave different scores"
    print("\n| executor | workers | wall s | scenarios/s | ratio |")
    print("|---|---|---|---|---|")
    print(f"| process pool | 1 | {w1:.1f} | {len(rows) / w1:.3f} | 1.00 (baseline) |")
    print(f"| process pool | 2 | {w2:.1f} | {len(rows) / w2:.3f} | {w1 / w2:.2f}× "
          "(target ≥ 1.7×) |")
    if not args.no_ray:
        import ray

        t0 = time.perf_counter()
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
                 object_store_memory=256 * 1024**2)
        start = time.perf_counter() - t0
        wr, outr = _timed(jobs, 2, "ray")
        ray.shutdown()
        assert _signature(outr) == _signature(out2), "Ray and the pool gave different scores"
        print(f"| Ray (local) | 2 | {wr:.1f} | {len(rows) / wr:.3f} | {wr / w2 - 1:+.1%} vs the "
              f"pool (target ≤ +10 %); +{start:.1f} s to start Ray |")

    # what the decisive profile took, what a Val14-sized run would take per core
    decisive = REPO / "metrics" / "decisive" / "eval.json"
    per_run = {s: m["sim_wall_s"] / m["runs"] for s, m in per_scorer.items()}
    val14 = VAL14_SCENARIOS * len(cfg.evaluation.modes) * sum(per_run.values())
    print()
    if decisive.exists():
        run = json.loads(decisive.read_text()).get("run", {})
        print(f"decisive profile (metrics/decisive/eval.json): {run.get('scenarios')} scenarios "
              f"in {run.get('wall_s', 0) / 60:.1f} min on {run.get('workers')} workers "
              f"({run.get('cpu', '?')}, {run.get('started', '?')})")
    times = ", ".join(f"{s} {t:.2f} s" for s, t in per_run.items())
    print(f"Val14-sized run ({VAL14_SCENARIOS} scenarios × {len(per_run)} simulated scorers × "
          f"{len(cfg.evaluation.modes)} modes, the logged expert replayed, no ablations): "
          f"{val14 / 3600:.1f} h per core at this run's times per 15 s run ({times})")


if __name__ == "__main__":
    main()
