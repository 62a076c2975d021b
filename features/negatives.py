"""`flora negatives` (stage): perturbed versions of the demonstrated windows, as predicate tensors.

For every val/test window all perturbation kinds (`features.perturbations.KINDS`) and for every
train window one kind (round robin) are scored through the same `signals_for` in the same
scene: these are the negatives of the discrimination metric (AUROC of demonstrations vs
perturbed plans, logged during training) and the training negatives of the neural-critic
baseline. A perturbation that barely changes the plan (e.g. braking while standing) is dropped.

Layout: ``<out>/scenario_type=<type>/part-<log>.parquet`` with the columns of
`features.tensors.negatives_schema`; ``window_id`` is the demonstration's.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from common import fpnumpy as fnp
from common.atomic import write_atomic, write_json
from common.config import FloraConfig
from common.errors import FloraInputError
from common.pool import map_jobs
from etl.nuplan.db import read_log
from etl.nuplan.maps import load_map
from etl.scenarios import window_starts
from features.etl import log_fingerprint, log_jobs
from features.perturbations import KINDS, perturb
from features.scenes import ego_plan, log_scene
from features.signals import Plans, signals_for
from features.tensors import negatives_schema

logger = logging.getLogger(__name__)

MIN_CHANGE_M = 0.5  # a perturbed plan must leave the demonstrated one by this much


def _slice(plan: Plans, first: int, steps: int) -> Plans:
    return Plans(
        *(
            getattr(plan, f)[:, first : first + steps]
            for f in ("x", "y", "heading", "speed", "accel")
        )
    )


def log_negatives(db: Path, maps_dir: Path, cfg: FloraConfig, split: str) -> dict[str, pa.Table]:
    """Perturbed windows of one log, one table per scenario type."""
    steps, dt = cfg.etl.window_steps, 1.0 / cfg.etl.hz
    log = read_log(db)
    if not log.window_readiness(steps, cfg.etl.hz).ok:
        return {}
    m = load_map(maps_dir, log.map_name)
    starts = window_starts(log, cfg.scenarios, window_steps=steps, stride=cfg.etl.stride).starts
    if starts.is_empty():
        return {}
    scenes = log.scenes.sort("first_frame")
    first = scenes["first_frame"].to_numpy()
    frame = starts["start_frame"].to_numpy()
    k = np.clip(np.searchsorted(first, frame, side="right") - 1, 0, None)
    rng = np.random.default_rng([cfg.etl.seed, int.from_bytes(db.stem.encode()[:8], "little")])
    kinds = list(KINDS) if split != "train" else None
    rows: dict[str, list] = {c: [] for c in ("row", "kind", "signals")}
    for scene_i in np.unique(k):
        sel = np.flatnonzero(k == scene_i)
        lo, hi = int(frame[sel].min()), int(frame[sel].max()) + steps
        ids = scenes["roadblock_ids"][int(scene_i)].to_list() if len(scenes) else None
        scene = log_scene(log, m, lo, hi - lo, ids, dt)
        expert = ego_plan(log, lo, hi - lo)
        for r in sel:
            off = int(frame[r]) - lo
            demo = _slice(expert, off, steps)
            window_kinds = kinds or [KINDS[r % len(KINDS)]]
            plans = [perturb(demo, kind, rng, dt) for kind in window_kinds]
            moved = [fnp.hypot(p.x - demo.x, p.y - demo.y).max() >= MIN_CHANGE_M for p in plans]
            plans = [p for p, ok in zip(plans, moved, strict=True) if ok]
            if not plans:
                continue
            stacked = Plans(
                *(
                    np.concatenate([getattr(p, f) for p in plans])
                    for f in ("x", "y", "heading", "speed", "accel")
                )
            )
            sig = signals_for(scene.window(off, steps), stacked)
            for kind, s in zip(
                [kd for kd, ok in zip(window_kinds, moved, strict=True) if ok], sig, strict=True
            ):
                rows["row"].append(int(r))
                rows["kind"].append(kind)
                rows["signals"].append(s)
    tables = {}
    if not rows["row"]:
        return tables
    idx = np.array(rows["row"])
    sig = np.stack(rows["signals"])
    meta = starts[idx]
    types = meta["scenario_type"].to_numpy()
    schema = negatives_schema(steps)
    for typ in sorted(set(types)):
        s = np.flatnonzero(types == typ)
        sub = meta[s]
        n = len(sub)
        tables[typ] = pa.table(
            {
                "window_id": [f"{db.stem}/{f:06d}/{typ}" for f in sub["start_frame"]],
                "log_name": [db.stem] * n,
                "scenario_token": sub["scenario_token"].to_list(),
                "scenario_tag": sub["scenario_tag"].to_list(),
                "location": [log.location] * n,
                "map_name": [log.map_name] * n,
                "start_timestamp_us": sub["start_timestamp_us"].to_list(),
                "start_frame": sub["start_frame"].to_list(),
                "split": [split] * n,
                "signals": pa.FixedShapeTensorArray.from_numpy_ndarray(
                    np.ascontiguousarray(sig[s])
                ),
                "perturbation": [rows["kind"][i] for i in s],
            },
            schema=schema,
        )
    return tables


def _process(args: tuple) -> tuple[str, dict[str, int], str | None]:
    db, maps_dir, out_dir, cfg_json, split = args
    cfg = FloraConfig.model_validate_json(cfg_json)
    db, out_dir = Path(db), Path(out_dir)
    marker = out_dir / "_logs" / f"{db.stem}.json"
    fp = log_fingerprint(db, cfg, Path(maps_dir))
    if marker.exists() and json.loads(marker.read_text()).get("fingerprint") == fp:
        return db.stem, json.loads(marker.read_text())["counts"], None
    try:
        tables = log_negatives(db, Path(maps_dir), cfg, split)
    except FloraInputError as exc:
        logger.warning("skipping %s: %s", db, exc)
        return db.stem, {}, str(exc)
    for part in out_dir.glob(f"scenario_type=*/part-{db.stem}.parquet"):
        if part.parent.name.split("=", 1)[1] not in tables:
            part.unlink()
    for typ, table in tables.items():
        write_atomic(
            out_dir / f"scenario_type={typ}" / f"part-{db.stem}.parquet",
            lambda p, t=table: pq.write_table(t, p, compression="zstd"),
        )
    counts = {t: tb.num_rows for t, tb in tables.items()}
    write_json(marker, {"fingerprint": fp, "counts": counts, "split": split})
    return db.stem, counts, None


def run(
    cfg: FloraConfig,
    *,
    logs_dir: Path | None = None,
    maps_dir: Path | None = None,
    out_dir: Path | None = None,
    workers: int | None = None,
    progress: bool = True,
) -> dict:
    """Write the perturbed windows of every log; returns a summary (also written as JSON)."""
    out_dir = Path(out_dir or cfg.path("negatives"))
    dbs, splits, jobs = log_jobs(cfg, logs_dir, maps_dir, out_dir)
    results = map_jobs(_process, jobs, workers or cfg.etl.workers, "negatives", progress,
                       backend=cfg.executor.backend, ray_address=cfg.executor.ray_address)
    current = {d.stem for d in dbs}
    for part in out_dir.glob("scenario_type=*/part-*.parquet"):
        if part.stem[len("part-") :] not in current:
            part.unlink()
    counts: dict[str, dict[str, int]] = {}
    for name, c, _ in sorted(results):
        for typ, n in c.items():
            counts.setdefault(typ, {}).setdefault(splits[name], 0)
            counts[typ][splits[name]] += n
    summary = {
        "kinds": list(KINDS),
        "counts": {t: dict(sorted(v.items())) for t, v in sorted(counts.items())},
        "skipped_logs": {n: r for n, _, r in sorted(results) if r},
    }
    write_json(out_dir / "summary.json", summary)
    return summary

