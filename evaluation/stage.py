"""`flora evaluate`: closed-loop comparison of the scorers on held-out test scenarios.

The scenarios are a committed list (``evaluation.scenario_list``, `evaluation.scenarios`) or a
seeded pick of ``evaluation.scenarios_per_type`` test windows per type. Each starts a 15 s
closed-loop run per scorer (SLN, its crisp rules, ER, NC) and mode (non-reactive → CLS-NR,
reactive → CLS-R); the logged expert over the same 15 s is the reference. The ablations
(proposal count, re-planning rate, proposer) run the ``ablation_scorers`` non-reactively on the
first ``ablation_scenarios_per_type`` scenarios of each type. Scenarios run on a process pool
or on Ray (`common.pool`); each one's records are stored as it completes
(`evaluation.records`), so a restarted run skips what is done, and a scenario whose log or map
cannot be read is reported and skipped.

Outputs: ``metrics/eval.json`` (what `dvc metrics show` shows) and the report files of
`evaluation.summary`, with the run's time and host.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import polars as pl

from common.config import FloraConfig
from common.errors import FloraInputError
from evaluation.runs import DEFAULT_VARIANT, sim_config, variants

logger = logging.getLogger(__name__)

def load_scenario(db: Path, maps_dir: Path, start_frame: int, steps: int, dt_s: float):
    """(log, scene of ``steps`` frames from ``start_frame`` with its scene's route, the ego's
    state at the start) of one logged scenario."""
    from etl.nuplan.db import read_log
    from etl.nuplan.maps import load_map
    from evaluation.planning.proposals import EgoState
    from features.scenes import log_scene

    log = read_log(db)
    m = load_map(maps_dir, log.map_name)
    scenes = log.scenes.sort("first_frame")
    k = int(np.clip(np.searchsorted(scenes["first_frame"].to_numpy(), start_frame,
                                    side="right") - 1, 0, None))
    ids = scenes["roadblock_ids"][k].to_list() if len(scenes) else None
    scene = log_scene(log, m, start_frame, steps, ids, dt_s)
    e0 = log.ego.slice(start_frame, 1).row(0, named=True)
    return log, scene, EgoState(e0["x"], e0["y"], e0["heading"], e0["v_lon"], e0["a_lon"],
                                e0["yaw_rate"])


def run_scenario(job: tuple) -> dict:
    """Worker (spawn- and Ray-safe): every scorer × mode, the expert, and the ablations of one
    scenario. Returns ``{"scenario_id", "records": [one per run]}``, or ``{"scenario_id",
    "error"}`` where the scenario's log or map cannot be read."""
    cfg_json, row, logs_dir, maps_dir, models_dir, ablate = job
    cfg = FloraConfig.model_validate_json(cfg_json)
    try:
        return {"scenario_id": row["scenario_id"],
                "records": _scenario_records(cfg, row, logs_dir, maps_dir, models_dir, ablate)}
    except (FloraInputError, OSError) as exc:
        logger.warning("scenario %s skipped: %s", row["scenario_id"], exc)
        return {"scenario_id": row["scenario_id"], "error": f"{type(exc).__name__}: {exc}"}


def _scenario_records(cfg: FloraConfig, row: dict, logs_dir: str, maps_dir: str,
                      models_dir: str, ablate: bool) -> list[dict]:
    from dataclasses import replace

    from evaluation.metrics import scenario_metrics, trajectory_of
    from evaluation.planning.simulator import simulate
    from evaluation.scorers import make_scorer
    from features.scenes import ego_plan

    e = cfg.evaluation
    typ, f0 = row["scenario_type"], int(row["start_frame"])
    base = sim_config(cfg)
    dt = 1.0 / cfg.etl.hz
    log, scene, ego0 = load_scenario(Path(logs_dir) / f"{row['log_name']}.db", Path(maps_dir),
                                     f0, base.steps + base.horizon, dt)
    expert = trajectory_of(ego_plan(log, f0, base.steps), dt)
    log_agents = scene.window(0, base.steps).agents
    meta = {"scenario_id": row["scenario_id"], "scenario_type": typ,
            "log_name": row["log_name"], "start_frame": f0}
    records = [{**meta, "scorer": "expert", "mode": "log", "variant": DEFAULT_VARIANT,
                **scenario_metrics(expert, log_agents, expert, scene.index, scene.route_mask)}]
    model_dir = Path(models_dir) / typ
    scorers = {}
    for kind in e.scorers:
        try:
            scorers[kind] = make_scorer(kind, model_dir)
        except FileNotFoundError as exc:
            logger.warning("%s: scorer %s unavailable (%s)", model_dir, kind, exc)
    runs = [(kind, mode, DEFAULT_VARIANT, base) for kind in scorers for mode in e.modes]
    same_as_default = []  # (scorer, variant) of ablation variants that are the default run
    for kind in (k for k in e.ablation_scorers if k in scorers) if ablate else ():
        for name, o in variants(cfg).items():
            sc = sim_config(cfg, o)
            if sc != base:
                runs.append((kind, "non_reactive", name, sc))
            else:
                same_as_default.append((kind, name))
    if same_as_default and "non_reactive" not in e.modes:
        runs += [(kind, "non_reactive", "_ablation_base", base)
                 for kind in sorted({k for k, _ in same_as_default})]
    for kind, mode, variant, sc in runs:
        sc = replace(sc, reactive=(mode == "reactive"))
        started = time.perf_counter()
        r = simulate(scene, ego0, scorers[kind], sc, scene.route_mask)
        wall = time.perf_counter() - started
        ego = trajectory_of(r.as_plans(), dt)
        records.append({**meta, "scorer": kind, "mode": mode, "variant": variant,
                        "wall_s": wall, "sim_s": base.steps * dt,
                        "timing_s": r.timing_s,
                        **scenario_metrics(ego, r.agents, expert, scene.index,
                                           scene.route_mask)})
    for kind, name in same_as_default:
        src = next(r for r in records if r["scorer"] == kind and r["mode"] == "non_reactive"
                   and r["variant"] in (DEFAULT_VARIANT, "_ablation_base"))
        records.append({**src, "variant": name, "wall_s": 0.0, "sim_s": 0.0, "timing_s": {}})
    return records


def scenario_jobs(cfg: FloraConfig) -> pl.DataFrame:
    """The scenarios to run (the committed list, or the seeded pick) with their ``ablate``
    flag: the first ``ablation_scenarios_per_type`` of each type."""
    from evaluation.scenarios import pick_scenarios, read_list

    e = cfg.evaluation
    if e.scenario_list is not None:
        picked = read_list(cfg.resolve(e.scenario_list), cfg)
    else:
        picked = pick_scenarios(cfg, cfg.path("predicates"), cfg.path("logs"))
    return picked.with_columns(
        (pl.int_range(pl.len()).over("scenario_type") < e.ablation_scenarios_per_type)
        .alias("ablate"))


def run(cfg: FloraConfig, *, progress: bool = True) -> dict:
    """The stage: the scenarios, each simulated on a worker and its records stored as it
    completes (a restarted run skips the stored ones), then the summary and its files."""
    import datetime
    import os

    from common.pool import iter_jobs
    from evaluation.records import RecordStore, fingerprint
    from evaluation.summary import run_info, write_outputs

    e = cfg.evaluation
    started_at = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    started = time.perf_counter()
    todo = scenario_jobs(cfg)
    ids = todo["scenario_id"].to_list()
    store = RecordStore(cfg.path("reports") / "records",
                        fingerprint(cfg, todo["scenario_type"].to_list()))
    done = store.done(ids)
    cfg_json = cfg.model_dump_json()
    rows = [row for row in todo.iter_rows(named=True) if row["scenario_id"] not in done]
    jobs = [(cfg_json, row, str(cfg.path("logs")), str(cfg.path("maps")),
             str(cfg.path("models")), bool(row["ablate"])) for row in rows]
    if done:
        logger.info("%d of %d scenarios already done (%s)", len(done), len(ids), store.dir)
    failed = {}
    for _, out in iter_jobs(run_scenario, jobs, e.workers, "evaluate scenarios", progress,
                            unit="scenario", backend=cfg.executor.backend,
                            ray_address=cfg.executor.ray_address):
        if "error" in out:
            failed[out["scenario_id"]] = out["error"]
        else:
            store.put(out["scenario_id"], out["records"])
            done[out["scenario_id"]] = out["records"]
    if not failed:
        store.drop_others()
    records = [r for sid in ids if sid in done for r in done[sid]]
    records.sort(key=lambda r: (r["scenario_id"], r["scorer"], r["mode"], r["variant"]))
    info = {**run_info(time.perf_counter() - started), "started": started_at,
            "cpu": _cpu_model(), "cores": os.cpu_count(), "backend": cfg.executor.backend,
            "workers": e.workers, "scenarios": len(ids), "resumed": len(ids) - len(rows),
            "skipped": dict(sorted(failed.items()))}
    return write_outputs(cfg, records, info)


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine()
