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

import json
import logging
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import polars as pl

from common.config import FloraConfig

logger = logging.getLogger(__name__)

DEFAULT_VARIANT = "default"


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


def variants(cfg: FloraConfig) -> dict[str, dict]:
    """The ablation variants: name → SimConfig overrides (the default one included)."""
    e = cfg.evaluation
    out: dict[str, dict] = {}
    for n in e.ablation_num_proposals:
        out[f"num_proposals={n}"] = {"num_proposals": n}
    for hz in e.ablation_replan_hz:
        out[f"replan_hz={hz:g}"] = {"replan_hz": hz}
    for p in e.ablation_proposers:
        out[f"proposer={p}"] = {"proposer": p}
    return out


def _sim_config(cfg: FloraConfig, overrides: dict | None = None):
    from evaluation.planning.simulator import SimConfig

    e = cfg.evaluation
    o = {"num_proposals": e.num_proposals, "replan_hz": e.replan_hz, "proposer": e.proposer,
         **(overrides or {})}
    every = max(1, int(round(cfg.etl.hz / o["replan_hz"])))
    return SimConfig(
        steps=int(round(e.scenario_s * cfg.etl.hz)),
        horizon=cfg.etl.window_steps,
        replan_every=every,
        proposer=o["proposer"],
        num_proposals=o["num_proposals"],
        speed_fractions=tuple(e.proposals.speed_fractions),
        lateral_offsets_m=tuple(e.proposals.lateral_offsets_m),
        at_accels_mps2=tuple(e.proposals.at_accels_mps2),
        at_durations_s=tuple(e.proposals.at_durations_s),
    )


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
    base = _sim_config(cfg)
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
            sc = _sim_config(cfg, o)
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
    from common.atomic import write_json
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
    summary = summarise(cfg, records)
    summary["wall_s"] = time.perf_counter() - started
    write_json(cfg.path("metrics") / "eval.json", summary)
    write_json(cfg.path("reports") / "eval_scenarios.json", records)
    return summary


def _mean(xs: list[float]) -> float | None:
    return float(np.mean(xs)) if xs else None


def summarise(cfg: FloraConfig, records: list[dict]) -> dict:
    """Headline, per-type and ablation tables from the per-run records."""
    mode_key = {"non_reactive": "cls_nr", "reactive": "cls_r", "log": "expert"}
    default = [r for r in records if r["variant"] == DEFAULT_VARIANT]
    scorers = sorted({r["scorer"] for r in default if r["scorer"] != "expert"})
    headline: dict[str, dict] = {"cls_nr": {}, "cls_r": {}}
    for mode in ("non_reactive", "reactive"):
        for s in scorers:
            headline[mode_key[mode]][s] = _mean(
                [r["score"] for r in default if r["scorer"] == s and r["mode"] == mode])
    headline["expert"] = _mean([r["score"] for r in default if r["scorer"] == "expert"])
    per_type: dict[str, dict] = {}
    for typ in cfg.scenarios.types:
        rs = [r for r in default if r["scenario_type"] == typ]
        if not rs:
            continue
        entry: dict = {"scenarios": len({r["scenario_id"] for r in rs}),
                       "expert": _mean([r["score"] for r in rs if r["scorer"] == "expert"])}
        for mode in ("non_reactive", "reactive"):
            entry[mode_key[mode]] = {
                s: _mean([r["score"] for r in rs if r["scorer"] == s and r["mode"] == mode])
                for s in scorers}
        entry["complexity"] = _complexity(cfg.path("models") / typ / "rules.json")
        per_type[typ] = entry
    ablations: dict[str, dict] = {}
    abl_ids = {r["scenario_id"] for r in records if r["variant"] in variants(cfg)}
    for name in variants(cfg):
        axis, value = name.split("=")
        ablations.setdefault(axis, {})[value] = _mean(
            [r["score"] for r in records if r["variant"] == name])
    sims = [r for r in records if r.get("wall_s")]
    split: dict[str, float] = {}
    for r in sims:
        for k, v in r["timing_s"].items():
            split[k] = split.get(k, 0.0) + v
    speed = {
        scorer: (sum(r["sim_s"] for r in sims if r["scorer"] == scorer)
                 / max(sum(r["wall_s"] for r in sims if r["scorer"] == scorer), 1e-9))
        for scorer in scorers}
    return {
        "headline": headline,
        "per_type": per_type,
        "ablations": {"scenarios": len(abl_ids), **ablations},
        "speed": {"x_realtime_per_core": speed,
                  "split_s": {k: round(v, 3) for k, v in split.items()}},
        "config": {"scenario_s": cfg.evaluation.scenario_s, **asdict(_sim_config(cfg))},
    }


def _complexity(rules_json: Path) -> dict | None:
    if not rules_json.exists():
        return None
    doc = json.loads(rules_json.read_text())
    ens = doc.get("ensemble", {})
    members = doc.get("members", [])
    sizes = [m["complexity"]["rules"] for m in members  # a ⊥ member's "⊤ → ⊥" is no rule set
             if (m.get("complexity") or {}).get("rules") is not None and not m.get("contradiction")]
    return {
        **(ens.get("complexity") or {}),
        "trivial": ens.get("trivial"),
        "contradiction": ens.get("contradiction"),
        "member_rules_median": float(np.median(sizes)) if sizes else None,
        "member_conflicts": len(ens.get("member_conflicts") or []),
        "bottom_members": sum(bool(m.get("contradiction")) for m in members),
    }
