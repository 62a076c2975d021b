"""`flora etl` (stage): nuPlan logs → scenario windows → per-step signals → Parquet predicate
tensors, in the layout that `features.tensors` defines and reads.

Per log the signals are computed once per nuPlan scene over all frames its windows cover (the
plan is the logged ego path, so every window is a slice), then the window-relative channels are
re-based on each window's first step. Logs run in a spawn-based process pool. Every file is
written to a temporary name and renamed, and a log's marker is written after its parts, so a
killed run leaves no partial file visible and a re-run redoes exactly the unfinished logs; the
same inputs give byte-identical files. A bad log is reported and skipped.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections import Counter
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from common.atomic import write_atomic, write_json
from common.config import FloraConfig
from common.errors import FloraInputError
from common.fingerprint import source_digest
from common.pool import map_jobs
from etl.nuplan.db import read_log, read_log_meta
from etl.nuplan.maps import load_map, map_file
from etl.scenarios import assign_splits, window_starts
from features.catalogue import SIGNAL_INDEX, SIGNAL_NAMES, manifest_entries
from features.scenes import ego_plan, log_scene
from features.signals import lateral_from_start, signals_for
from features.tensors import MARKERS, SCHEMA_VERSION, parquet_schema

logger = logging.getLogger(__name__)


@dataclass
class LogResult:
    log_name: str
    split: str
    counts: dict[str, int] = field(default_factory=dict)  # scenario type → windows
    unmapped: dict[str, int] = field(default_factory=dict)
    dropped_short: int = 0
    skipped: str | None = None  # reason
    reused: bool = False


def code_fingerprint() -> str:
    """sha256 of the source of the code that decides a window's content (common/, etl/,
    features/): part of every log's marker, so a re-run after a code change redoes the logs
    instead of keeping parts that the old code wrote."""
    return source_digest(("common", "etl", "features"))


def log_fingerprint(db: Path, cfg: FloraConfig, maps_dir: Path) -> str:
    """sha256 of what a log's windows depend on: the code, the log file, its map file and the
    ETL's parameters. A log or map that cannot be read gets a fingerprint all the same (the
    ETL then reports and skips the log)."""
    h = hashlib.sha256()
    h.update(code_fingerprint().encode())
    h.update(_file_digest(db.resolve(), *_stat_key(db)).encode())
    try:
        gpkg, _, _ = map_file(maps_dir, read_log_meta(db).map_name)
        h.update(_file_digest(gpkg.resolve(), *_stat_key(gpkg)).encode())
    except (FloraInputError, OSError) as exc:
        h.update(f"unreadable: {type(exc).__name__}".encode())
    h.update(
        json.dumps(
            {
                "etl": cfg.etl.model_dump(),
                "scenarios": cfg.scenarios.model_dump(),
                "signals": SIGNAL_NAMES,
                "schema": SCHEMA_VERSION,
            },
            sort_keys=True,
            default=str,
        ).encode()
    )
    return h.hexdigest()


def _stat_key(path: Path) -> tuple[int, int]:
    st = path.stat()
    return st.st_mtime_ns, st.st_size


@lru_cache(maxsize=64)
def _file_digest(path: Path, mtime_ns: int, size: int) -> str:
    """sha256 of a file's bytes, cached per (path, mtime, size): a worker hashes each map once,
    not once per log."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def log_windows(
    db: Path, maps_dir: Path, cfg: FloraConfig, split: str
) -> tuple[dict[str, pa.Table], LogResult]:
    """All windows of one log as one Arrow table per scenario type."""

    steps, hz = cfg.etl.window_steps, cfg.etl.hz
    log = read_log(db)
    result = LogResult(db.stem, split)
    ready = log.window_readiness(steps, hz)
    if not ready.ok:
        result.skipped = ready.reason
        return {}, result
    m = load_map(maps_dir, log.map_name)
    win = window_starts(log, cfg.scenarios, window_steps=steps, stride=cfg.etl.stride)
    result.unmapped = dict(win.unmapped)
    result.dropped_short = win.dropped_short
    starts = win.starts
    if starts.is_empty():
        return {}, result
    # which nuPlan scene (route) each start belongs to
    scenes = log.scenes.sort("first_frame")
    first = scenes["first_frame"].to_numpy()
    k = np.clip(np.searchsorted(first, starts["start_frame"].to_numpy(), side="right") - 1, 0, None)
    starts = starts.with_columns(pl.Series("scene", k))
    dt = 1.0 / hz
    blocks: list[np.ndarray] = []
    order: list[int] = []
    start_frame = starts["start_frame"].to_numpy()
    for scene_i in np.unique(k):
        rows = np.flatnonzero(k == scene_i)
        lo, hi = int(start_frame[rows].min()), int(start_frame[rows].max()) + steps
        ids = scenes["roadblock_ids"][int(scene_i)].to_list() if len(scenes) else None
        scene = log_scene(log, m, lo, hi - lo, ids, dt)
        aux: dict[str, np.ndarray] = {}
        sig = signals_for(scene, ego_plan(log, lo, hi - lo), aux=aux)[0]  # [T, S]
        off = start_frame[rows] - lo
        gather = off[:, None] + np.arange(steps)  # [W, steps]
        w = sig[gather]  # [W, steps, S]
        # window-relative channels: re-based on each window's first step
        prog = w[..., SIGNAL_INDEX["progress"]]
        w[..., SIGNAL_INDEX["progress"]] = prog - prog[:, :1]
        w[..., SIGNAL_INDEX["lateral_from_start_lane"]] = lateral_from_start(
            scene.index, aux["node"][0][gather], aux["lateral"][0][gather], aux["width"][0][gather]
        )
        blocks.append(w)
        order.extend(rows.tolist())
    signals = np.concatenate(blocks)[np.argsort(order)]
    tables = {}
    schema = parquet_schema(steps)
    for typ in sorted(set(starts["scenario_type"].to_list())):
        sel = np.flatnonzero(starts["scenario_type"].to_numpy() == typ)
        sub = starts[sel]
        n = len(sub)
        tensor = pa.FixedShapeTensorArray.from_numpy_ndarray(np.ascontiguousarray(signals[sel]))
        tables[typ] = pa.table(
            {
                "window_id": [
                    f"{log.meta.logfile or db.stem}/{f:06d}/{typ}" for f in sub["start_frame"]
                ],
                "log_name": [db.stem] * n,
                "scenario_token": sub["scenario_token"].to_list(),
                "scenario_tag": sub["scenario_tag"].to_list(),
                "location": [log.location] * n,
                "map_name": [log.map_name] * n,
                "start_timestamp_us": sub["start_timestamp_us"].to_list(),
                "start_frame": sub["start_frame"].to_list(),
                "split": [split] * n,
                "signals": tensor,
            },
            schema=schema,
        )
        result.counts[typ] = n
    return tables, result


def _process(args: tuple) -> LogResult:
    """Worker: one log → its part files and marker (spawn-safe top-level function)."""
    db, maps_dir, out_dir, cfg_json, split = args
    cfg = FloraConfig.model_validate_json(cfg_json)
    db, out_dir = Path(db), Path(out_dir)
    marker = out_dir / MARKERS / f"{db.stem}.json"
    fp = log_fingerprint(db, cfg, Path(maps_dir))
    if marker.exists():
        old = json.loads(marker.read_text())
        if old.get("fingerprint") == fp and all(
            (out_dir / f"scenario_type={t}" / f"part-{db.stem}.parquet").exists()
            for t in old["counts"]
        ):
            return LogResult(
                db.stem, split, old["counts"], old["unmapped"], old["dropped_short"], reused=True
            )
    try:
        tables, result = log_windows(db, Path(maps_dir), cfg, split)
    except FloraInputError as exc:
        logger.warning("skipping %s: %s", db, exc)
        return LogResult(db.stem, split, skipped=str(exc))
    for part in out_dir.glob(f"scenario_type=*/part-{db.stem}.parquet"):
        if part.parent.name.split("=", 1)[1] not in tables:
            part.unlink()  # a type this log no longer has
    for typ, table in tables.items():
        write_atomic(
            out_dir / f"scenario_type={typ}" / f"part-{db.stem}.parquet",
            lambda p, t=table: pq.write_table(t, p, compression="zstd"),
        )
    if result.skipped is None:
        write_json(
            marker,
            {
                "fingerprint": fp,
                "counts": result.counts,
                "unmapped": result.unmapped,
                "dropped_short": result.dropped_short,
                "split": split,
            },
        )
    return result


def run(
    cfg: FloraConfig,
    *,
    logs_dir: Path | None = None,
    maps_dir: Path | None = None,
    out_dir: Path | None = None,
    workers: int | None = None,
    progress: bool = True,
) -> dict:
    """Process every ``*.db`` under ``logs_dir``; returns (and writes) the manifest."""
    out_dir = Path(out_dir or cfg.path("predicates"))
    dbs, splits, jobs = log_jobs(cfg, logs_dir, maps_dir, out_dir)
    results: list[LogResult] = map_jobs(
        _process, jobs, workers or cfg.etl.workers, "etl logs", progress,
        backend=cfg.executor.backend, ray_address=cfg.executor.ray_address,
    )
    results.sort(key=lambda r: r.log_name)
    _remove_stale(out_dir, {d.stem for d in dbs})
    manifest = _manifest(cfg, results)
    write_json(out_dir / "manifest.json", manifest)
    return manifest


def log_jobs(
    cfg: FloraConfig, logs_dir: Path | None, maps_dir: Path | None, out_dir: Path
) -> tuple[list[Path], dict[str, str], list[tuple]]:
    """The logs under ``logs_dir``, their splits (by log) and one worker job per log."""
    logs_dir = Path(logs_dir or cfg.path("logs"))
    maps_dir = Path(maps_dir or cfg.path("maps"))
    dbs = sorted(logs_dir.glob("*.db"))
    if not dbs:
        raise FileNotFoundError(f"{logs_dir}: no *.db nuPlan logs found")
    splits = assign_splits([d.stem for d in dbs], cfg.etl.split, cfg.etl.seed)
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg_json = cfg.model_dump_json()
    return (
        dbs,
        splits,
        [(str(d), str(maps_dir), str(out_dir), cfg_json, splits[d.stem]) for d in dbs],
    )


def _remove_stale(out_dir: Path, current: set[str]) -> None:
    """Drop parts and markers of logs that are no longer in the input."""
    for part in out_dir.glob("scenario_type=*/part-*.parquet"):
        if part.stem[len("part-") :] not in current:
            part.unlink()
    for marker in (out_dir / MARKERS).glob("*.json"):
        if marker.stem not in current:
            marker.unlink()


def _manifest(cfg: FloraConfig, results: list[LogResult]) -> dict:
    counts: dict[str, dict[str, int]] = {}
    unmapped: Counter = Counter()
    for r in results:
        for typ, n in r.counts.items():
            counts.setdefault(typ, {}).setdefault(r.split, 0)
            counts[typ][r.split] += n
        unmapped.update(r.unmapped)
    from features.predicates import manifest_entries as predicate_entries  # torch: parent only

    predicates = predicate_entries()
    return {
        "schema_version": SCHEMA_VERSION,
        "window_steps": cfg.etl.window_steps,
        "hz": cfg.etl.hz,
        "stride": cfg.etl.stride,
        "scenario_mapping_version": cfg.scenarios.mapping_version,
        "signals": manifest_entries(),
        "predicates": predicates,
        "counts": {t: dict(sorted(v.items())) for t, v in sorted(counts.items())},
        "logs": {
            r.log_name: {"split": r.split, "windows": sum(r.counts.values())}
            for r in results
            if r.skipped is None
        },
        "unmapped_tags": dict(sorted(unmapped.items())),
        "dropped_short_windows": sum(r.dropped_short for r in results),
        "skipped_logs": {r.log_name: r.skipped for r in results if r.skipped},
    }
