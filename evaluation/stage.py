"""`flora evaluate`: closed-loop comparison of the scorers on held-out test scenarios.

For each scenario type, ``evaluation.scenarios_per_type`` test-split windows (seeded pick,
distinct logs first; never tuned on) start a 15 s closed-loop run per scorer (SLN, its crisp
rules, ER, NC) and mode (non-reactive → CLS-NR, reactive → CLS-R); the logged expert over the
same 15 s is the reference. The ablations (proposal count, re-planning rate, proposer) run the
SLN scorer non-reactively on ``ablation_scenarios_per_type`` of them.

Outputs: ``metrics/eval.json`` (headline and per-type scores, ablations, simulation speed;
what `dvc metrics show` shows) and ``<reports>/eval_scenarios.json`` (every run's metrics).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import polars as pl

from common.config import FloraConfig
from evaluation.runs import DEFAULT_VARIANT, sim_config, variants

logger = logging.getLogger(__name__)

def pick_scenarios(cfg: FloraConfig, data_dir: Path, logs_dir: Path) -> pl.DataFrame:
    """Test windows that start a scenario: per type, a seeded pick of windows whose log holds
    the scenario plus one proposal horizon, spread over distinct logs first."""
    import pyarrow.dataset as ds

    e = cfg.evaluation
    need = int(round(e.scenario_s * cfg.etl.hz)) + cfg.etl.window_steps
    cols = ["window_id", "log_name", "map_name", "start_frame", "split"]
    rows = []
    for typ in cfg.scenarios.types:
        part = Path(data_dir) / f"scenario_type={typ}"
        if not part.exists():
            logger.warning("%s: no windows of type %s", data_dir, typ)
            continue
        t = ds.dataset(part, format="parquet").to_table(
            columns=cols, filter=ds.field("split") == e.split)
        rows.append(pl.from_arrow(t).with_columns(pl.lit(typ).alias("scenario_type")))
    if not rows:
        raise FileNotFoundError(f"{data_dir}: no {e.split} windows of any scenario type")
    windows = pl.concat(rows).sort("window_id")
    frames = _log_frames(logs_dir, windows["log_name"].unique().to_list())
    windows = windows.with_columns(
        pl.col("log_name").replace_strict(frames, default=0).alias("log_frames"))
    windows = windows.filter(pl.col("start_frame") + need <= pl.col("log_frames"))
    rng = np.random.default_rng(e.seed)
    picked = []
    for typ in cfg.scenarios.types:
        w = windows.filter(pl.col("scenario_type") == typ)
        if w.is_empty():
            logger.warning("type %s: no test window leaves %d frames of log", typ, need)
            continue
        order = rng.permutation(len(w))
        # round-robin over logs in the shuffled order: distinct logs first
        w = w[order].with_columns(pl.int_range(pl.len()).over("log_name").alias("_rank"))
        w = w.sort(["_rank"], maintain_order=True).head(e.scenarios_per_type)
        picked.append(w.drop("_rank"))
    return pl.concat(picked)


def _log_frames(logs_dir: Path, names: list[str]) -> dict[str, int]:
    from etl.nuplan.db import read_log_meta

    out = {}
    for name in names:
        db = Path(logs_dir) / f"{name}.db"
        try:
            out[name] = int(read_log_meta(db).n_frames)
        except Exception as exc:  # a bad log: reported, its scenarios skipped
            logger.warning("%s: skipped (%s)", db, exc)
            out[name] = 0
    return out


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


def run_scenario(job: tuple) -> list[dict]:
    """Worker (spawn-safe): every scorer × mode, the expert, and the ablations of one
    scenario. Returns one record per run."""
    from dataclasses import replace

    from evaluation.metrics import scenario_metrics, trajectory_of
    from evaluation.planning.simulator import simulate
    from evaluation.scorers import make_scorer
    from features.scenes import ego_plan

    cfg_json, row, logs_dir, maps_dir, models_dir, ablate = job
    cfg = FloraConfig.model_validate_json(cfg_json)
    e = cfg.evaluation
    typ, f0 = row["scenario_type"], int(row["start_frame"])
    base = sim_config(cfg)
    dt = 1.0 / cfg.etl.hz
    log, scene, ego0 = load_scenario(Path(logs_dir) / f"{row['log_name']}.db", Path(maps_dir),
                                     f0, base.steps + base.horizon, dt)
    expert = trajectory_of(ego_plan(log, f0, base.steps), dt)
    log_agents = scene.window(0, base.steps).agents
    meta = {"scenario_id": row["window_id"], "scenario_type": typ, "log_name": row["log_name"],
            "start_frame": f0}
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
    same_as_default = []  # ablation variants that are the default configuration
    if ablate and "sln" in scorers:
        for name, o in variants(cfg).items():
            sc = sim_config(cfg, o)
            if sc != base:
                runs.append(("sln", "non_reactive", name, sc))
            else:
                same_as_default.append(name)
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
    if same_as_default and "non_reactive" not in e.modes:
        runs_nr = simulate(scene, ego0, scorers["sln"], base, scene.route_mask)
        records.append({**meta, "scorer": "sln", "mode": "non_reactive",
                        "variant": "_ablation_base", "wall_s": 0.0, "sim_s": 0.0,
                        "timing_s": {}, **scenario_metrics(
                            trajectory_of(runs_nr.as_plans(), dt), runs_nr.agents, expert,
                            scene.index, scene.route_mask)})
    for name in same_as_default:
        src = next(r for r in records if r["scorer"] == "sln" and r["mode"] == "non_reactive"
                   and r["variant"] in (DEFAULT_VARIANT, "_ablation_base"))
        records.append({**src, "variant": name, "wall_s": 0.0, "sim_s": 0.0, "timing_s": {}})
    return records


def run(cfg: FloraConfig, *, progress: bool = True) -> dict:
    """The stage: pick scenarios, simulate (spawn pool), write metrics/eval.json."""
    from common.pool import map_jobs

    e = cfg.evaluation
    data_dir, logs_dir = cfg.path("predicates"), cfg.path("logs")
    picked = pick_scenarios(cfg, data_dir, logs_dir)
    first_per_type = picked.with_columns(
        (pl.int_range(pl.len()).over("scenario_type") < e.ablation_scenarios_per_type)
        .alias("ablate"))
    cfg_json = cfg.model_dump_json()
    jobs = [(cfg_json, row, str(logs_dir), str(cfg.path("maps")), str(cfg.path("models")),
             bool(row["ablate"])) for row in first_per_type.iter_rows(named=True)]
    started = time.perf_counter()
    records = [r for rs in map_jobs(run_scenario, jobs, e.workers, "evaluate scenarios",
                                    progress, unit="scenario") for r in rs]
    records.sort(key=lambda r: (r["scenario_id"], r["scorer"], r["mode"], r["variant"]))
    from evaluation.summary import run_info, write_outputs

    return write_outputs(cfg, records, run_info(time.perf_counter() - started))
