"""Which scenarios the evaluation runs: a seeded pick from the test windows, or a fixed list
committed to the repository (as nuPlan's Val14 is a fixed list), so that runs on different
days and machines compare scenario by scenario (docs/method.md §6).

A list is JSON: ``{"version": 1, "scenario_s", "hz", "window_steps", "split", "scenarios":
[{"scenario_id", "scenario_type", "log_name", "map_name", "start_frame", "scenario_token"},
…]}``; ``scenario_id`` is the window id of the scenario's first window, ``scenario_token``
the nuPlan token of its tagged frame.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import polars as pl

from common.atomic import write_json
from common.config import FloraConfig
from common.errors import FloraInputError

logger = logging.getLogger(__name__)

LIST_VERSION = 1
COLUMNS = ["scenario_id", "scenario_type", "log_name", "map_name", "start_frame",
           "scenario_token"]


class ScenarioListError(FloraInputError):
    """A scenario list that is not one (message: the file and what is wrong)."""


def pick_scenarios(cfg: FloraConfig, data_dir: Path, logs_dir: Path,
                   per_type: int | None = None) -> pl.DataFrame:
    """Per type, a seeded pick of ``per_type`` (default ``evaluation.scenarios_per_type``)
    windows of the evaluated split whose log holds the scenario plus one proposal horizon,
    spread over distinct logs first; two scenarios of one log never overlap in time."""
    import pyarrow.dataset as ds

    e = cfg.evaluation
    per_type = e.scenarios_per_type if per_type is None else per_type
    need = int(round(e.scenario_s * cfg.etl.hz)) + cfg.etl.window_steps
    cols = ["window_id", "log_name", "map_name", "start_frame", "scenario_token", "split"]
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
            logger.warning("type %s: no %s window leaves %d frames of log", typ, e.split, need)
            continue
        order = rng.permutation(len(w))
        # round-robin over logs in the shuffled order: distinct logs first
        w = w[order].with_columns(pl.int_range(pl.len()).over("log_name").alias("_rank"))
        w = w.sort(["_rank"], maintain_order=True)
        picked.append(_without_overlaps(w, need, per_type))
        if len(picked[-1]) < per_type:
            logger.warning("type %s: %d of %d scenarios (not enough %s logs)", typ,
                           len(picked[-1]), per_type, e.split)
    return (pl.concat(picked).rename({"window_id": "scenario_id"})
            .select(COLUMNS))


def _without_overlaps(w: pl.DataFrame, length: int, limit: int) -> pl.DataFrame:
    """The first ``limit`` rows of ``w`` (in its order) whose frames [start, start + length)
    overlap no row taken before from the same log."""
    taken: dict[str, list[int]] = {}
    keep = []
    for i, (log, start) in enumerate(zip(w["log_name"], w["start_frame"], strict=True)):
        if len(keep) == limit:
            break
        if all(abs(start - s) >= length for s in taken.get(log, [])):
            taken.setdefault(log, []).append(start)
            keep.append(i)
    return w[keep]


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


def write_list(path: Path, cfg: FloraConfig, picked: pl.DataFrame, note: str) -> Path:
    """The picked scenarios as a list file (atomic)."""
    doc = {
        "version": LIST_VERSION,
        "note": note,
        "scenario_s": cfg.evaluation.scenario_s,
        "hz": cfg.etl.hz,
        "window_steps": cfg.etl.window_steps,
        "split": cfg.evaluation.split,
        "counts": dict(sorted(picked.group_by("scenario_type").len().iter_rows())),
        "scenarios": picked.sort("scenario_type", "scenario_id").to_dicts(),
    }
    write_json(Path(path), doc)
    return Path(path)


def read_list(path: Path, cfg: FloraConfig) -> pl.DataFrame:
    """The scenarios of a list file, checked against the configuration they will run under."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise ScenarioListError(f"{path}: scenario list not found "
                                "(write one with `flora scenarios --out FILE`)") from exc
    except json.JSONDecodeError as exc:
        raise ScenarioListError(f"{path}: not JSON ({exc})") from exc
    if not isinstance(doc, dict) or doc.get("version") != LIST_VERSION:
        raise ScenarioListError(f"{path}: expected a scenario list of version {LIST_VERSION}")
    for key, want in (("scenario_s", cfg.evaluation.scenario_s), ("hz", cfg.etl.hz),
                      ("window_steps", cfg.etl.window_steps)):
        if doc.get(key) != want:
            raise ScenarioListError(f"{path}: {key} {doc.get(key)!r}, but the configuration "
                                    f"runs {want!r}")
    rows = doc.get("scenarios")
    if not isinstance(rows, list) or not rows:
        raise ScenarioListError(f"{path}: field 'scenarios': expected a non-empty list")
    for i, row in enumerate(rows):
        missing = [c for c in COLUMNS if not isinstance(row, dict) or c not in row]
        if missing:
            raise ScenarioListError(f"{path}: scenarios[{i}] misses {missing}")
    ids = [r["scenario_id"] for r in rows]
    if len(set(ids)) != len(ids):
        raise ScenarioListError(f"{path}: scenario ids repeat")
    return pl.DataFrame(rows).select(COLUMNS).with_columns(pl.col("start_frame").cast(pl.Int64))
