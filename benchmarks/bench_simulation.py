"""Benchmark: closed-loop simulation speed (× real time per core) with 15 PDM-style proposals,
re-planning at 10 Hz, for each scorer, with the time split between proposals, signals,
scoring and simulation. One process, one thread (onnxruntime and numpy):

    .venv/bin/python benchmarks/bench_simulation.py [--scenarios 3] [--scenario-type stopping]

Each scene is warmed up first (a short untimed run per scorer: map grids, compiled kernels).
Scenarios are 15 s from the synthetic logs of params.yaml (paths.logs) and the scorers are the
type's exported models (paths.models): run `dvc repro` first. Where a model is missing an
untrained SLN of the type's predicates is exported on the fly (same graph size, same latency).
The ratio column compares each scorer's speed with the expert-rules scorer measured in the
same run (ER needs no model: its cost is the planner's floor). Target: SLN ≥ 10× real time.
Per re-plan it prints the wall time, the scoring and the rest, against the budget that 10× at
the re-planning rate leaves (10 ms at 10 Hz), and the speed SLN's run would reach with a free
scorer: where that is below 10× no scorer can meet the target on the machine.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from common.config import load_config
from etl.nuplan.db import read_log
from etl.nuplan.maps import load_map
from evaluation.baselines.expert_rules import ExpertRules
from evaluation.planning.proposals import EgoState
from evaluation.planning.simulator import SimConfig, simulate
from evaluation.scorers import SlnScorer, make_scorer
from features.scenes import log_scene


def _sln_dir(cfg, typ: str) -> Path:
    d = cfg.path("models") / typ
    if (d / "scorer.onnx").exists():
        return d
    import torch

    from export import onnx as onnx_export
    from features.catalogue import SIGNAL_NAMES
    from features.predicates import predicate_names
    from features.predicates.layer import PredicateLayer
    from training.sln import ScoringLogicNetwork

    names = predicate_names(cfg.predicates, typ)
    t = cfg.training
    torch.manual_seed(0)
    layer = PredicateLayer(names, SIGNAL_NAMES, members=t.members, jitter=t.theta_jitter)
    model = ScoringLogicNetwork(layer, members=t.members, hardness=t.hardness,
                                aggregation=t.aggregation).eval()
    tmp = Path(tempfile.mkdtemp())
    onnx_export.export(model, tmp, {"scenario_type": typ, "signal_names": SIGNAL_NAMES,
                                    "window_steps": 80, "hz": 20.0, "training_run_id": "",
                                    "predicate_names": names})
    return tmp


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenarios", type=int, default=3)
    ap.add_argument("--scenario-type", default="stopping")
    ap.add_argument("--params", default="params.yaml")
    args = ap.parse_args()
    cfg = load_config(args.params)
    dbs = sorted(cfg.path("logs").glob("*.db"))
    if not dbs:
        raise SystemExit(f"{cfg.path('logs')}: no logs; run `dvc repro` (or `flora synth`) first")
    model_dir = _sln_dir(cfg, args.scenario_type)
    scorers = {"er": ExpertRules(), "sln": SlnScorer(model_dir)}
    if (model_dir / "ensemble.pt").exists():  # the crisp rules (onnxruntime, hard mode)
        scorers["crisp"] = make_scorer("crisp", model_dir)
    if (model_dir / "critic.onnx").exists():
        scorers["nc"] = make_scorer("nc", model_dir)
    steps, horizon = int(cfg.evaluation.scenario_s * cfg.etl.hz), cfg.etl.window_steps
    sim = SimConfig(steps=steps, horizon=horizon,
                    replan_every=int(round(cfg.etl.hz / cfg.evaluation.replan_hz)))
    rows: dict[str, dict[str, float]] = {k: {} for k in scorers}
    for db in dbs[: args.scenarios]:
        log = read_log(db)
        m = load_map(cfg.path("maps"), log.map_name)
        f0 = min(200, len(log.frames) - steps - horizon)
        ids = log.scenes.sort("first_frame")["roadblock_ids"][0].to_list()
        scene = log_scene(log, m, f0, steps + horizon, ids, 1.0 / cfg.etl.hz)
        e = log.ego.slice(f0, 1).row(0, named=True)
        ego = EgoState(e["x"], e["y"], e["heading"], e["v_lon"], e["a_lon"], e["yaw_rate"])
        # warm-up, untimed: the map's lane and region grids are built on first use (once per
        # map and process) and the compiled kernels load; a planner pays that at start-up,
        # not per re-plan (docs/tuning.md, "Warm-up in bench_simulation")
        for scorer in scorers.values():
            warm = SimConfig(**{**sim.__dict__, "steps": 2 * sim.replan_every})
            simulate(scene, ego, scorer, warm, scene.route_mask)
        for name, scorer in scorers.items():
            for mode in (False, True):
                r = simulate(scene, ego, scorer, SimConfig(**{**sim.__dict__, "reactive": mode}),
                             scene.route_mask)
                for k, v in r.timing_s.items():
                    rows[name][k] = rows[name].get(k, 0.0) + v
                rows[name]["sim_s"] = rows[name].get("sim_s", 0.0) + steps / cfg.etl.hz
    parts = ("proposals", "signals", "scoring", "simulation")
    print(f"closed loop, {args.scenarios} scenarios × (non-reactive, reactive) × 15 s, "
          f"15 proposals at {cfg.evaluation.replan_hz:g} Hz, 1 thread")
    print(f"{'scorer':8} {'× real time':>12} {'vs ER':>7} "
          + " ".join(f"{p + ' %':>13}" for p in parts)
          + f" {'ms / re-plan':>13} {'scoring ms':>11} {'rest ms':>8}")
    er_speed = None
    replans = 2 * args.scenarios * -(-steps // sim.replan_every)  # re-plans at k % every == 0
    for name, r in rows.items():
        wall = sum(r[p] for p in parts)
        speed = r["sim_s"] / wall
        er_speed = er_speed or speed
        shares = " ".join(f"{100 * r[p] / wall:13.1f}" for p in parts)
        per = 1e3 * wall / replans
        score_ms = 1e3 * r["scoring"] / replans
        print(f"{name:8} {speed:12.1f} {speed / er_speed:7.2f} {shares} {per:13.2f} "
              f"{score_ms:11.2f} {per - score_ms:8.2f}")
    # 10× real time at the re-planning rate leaves this much wall time per re-plan, for
    # proposals, signals, scoring and the simulation steps in between together
    budget_ms = 1e3 * sim.replan_every / cfg.etl.hz / 10.0
    sln = rows["sln"]
    sln_speed = sln["sim_s"] / sum(sln[p] for p in parts)
    rest_ms = 1e3 * sum(rows["er"][p] for p in parts if p != "scoring") / replans
    print(f"budget per re-plan at 10× real time: {budget_ms:.1f} ms. SLN scoring "
          f"{1e3 * sln['scoring'] / replans:.1f} ms (15 candidates); everything else "
          f"{rest_ms:.1f} ms (ER's run), so a free scorer would reach "
          f"{sln['sim_s'] / (sum(sln[p] for p in parts) - sln['scoring']):.1f}× in SLN's run")
    print(f"target ≥ 10× real time with the SLN scorer: {'met' if sln_speed >= 10 else 'missed'}"
          f" ({sln_speed:.1f}×)")


if __name__ == "__main__":
    main()
