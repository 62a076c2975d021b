"""`flora etl`: Parquet predicate tensors and the manifest (docs/architecture.md §3 layout),
determinism, resume, and bad logs reported and skipped."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

from common.config import load_config
from features.catalogue import SIGNAL_NAMES
from features.etl import run
from features.tensors import parquet_schema, read_windows

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def cfg():
    return load_config(REPO / "params.yaml", {"etl.stride": 8})


@pytest.fixture(scope="module")
def etl_out(synth_dir: Path, cfg, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("pred")
    manifest = run(
        cfg,
        logs_dir=synth_dir / "logs",
        maps_dir=synth_dir / "maps",
        out_dir=out,
        workers=2,
        progress=False,
    )
    return out, manifest


def _digests(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*.parquet"))
    }


def test_layout_schema_and_manifest(etl_out, cfg) -> None:
    out, manifest = etl_out
    parts = sorted(out.glob("scenario_type=*/part-*.parquet"))
    assert parts, "no partitions written"
    steps = cfg.etl.window_steps
    for part in parts:
        assert pq.read_schema(part).equals(parquet_schema(steps), check_metadata=False)
    dataset = ds.dataset(
        out,
        format="parquet",
        partitioning="hive",
        exclude_invalid_files=True,
        ignore_prefixes=["_", "."],
    )
    table = dataset.to_table(columns=["window_id", "scenario_type", "split", "signals"])
    assert set(table.column_names) == {"window_id", "scenario_type", "split", "signals"}
    ids = table.column("window_id").to_pylist()
    assert len(ids) == len(set(ids))
    saved = json.loads((out / "manifest.json").read_text())
    assert saved == manifest
    assert [s["name"] for s in saved["signals"]] == list(SIGNAL_NAMES)
    assert len(saved["predicates"]) == 84
    assert saved["window_steps"] == steps and saved["hz"] == cfg.etl.hz
    total = sum(sum(v.values()) for v in saved["counts"].values())
    assert total == len(ids)
    assert saved["skipped_logs"] == {} and saved["unmapped_tags"] == {}
    splits = {v["split"] for v in saved["logs"].values()}
    assert splits == {"train", "val", "test"}  # 4 logs: split by log


def test_tensor_round_trip(etl_out, cfg) -> None:
    out, manifest = etl_out
    typ = max(manifest["counts"], key=lambda t: sum(manifest["counts"][t].values()))
    signals, meta = read_windows(out, typ)
    assert signals.shape == (len(meta), cfg.etl.window_steps, len(SIGNAL_NAMES))
    assert signals.dtype == np.float32 and np.isfinite(signals).all()
    progress = signals[..., SIGNAL_NAMES.index("progress")]
    assert (progress[:, 0] == 0).all() and (np.diff(progress, axis=1) >= -1e-4).all()
    lat = signals[..., SIGNAL_NAMES.index("lateral_from_start_lane")]
    assert np.abs(lat[:, 0]).max() < 1e-4
    train, meta_train = read_windows(out, typ, "train")
    assert (meta_train["split"] == "train").all() and len(train) <= len(signals)


def test_rerun_is_byte_identical_and_resumes(etl_out, synth_dir: Path, cfg, tmp_path: Path) -> None:
    out, manifest = etl_out
    before = _digests(out)
    again = run(
        cfg,
        logs_dir=synth_dir / "logs",
        maps_dir=synth_dir / "maps",
        out_dir=out,
        workers=1,
        progress=False,
    )
    assert again == manifest and _digests(out) == before  # reused, untouched
    fresh = tmp_path / "fresh"
    run(
        cfg,
        logs_dir=synth_dir / "logs",
        maps_dir=synth_dir / "maps",
        out_dir=fresh,
        workers=1,
        progress=False,
    )
    assert _digests(fresh) == before  # recomputed from scratch: the same bytes
    # a killed run: one log's marker gone and a stray temp file; the re-run redoes that log only
    marker = sorted((fresh / "_logs").glob("*.json"))[0]
    marker.unlink()
    (fresh / "scenario_type=stopping").mkdir(exist_ok=True)
    stray = fresh / "scenario_type=stopping" / ".part-x.parquet.123.tmp"
    stray.write_bytes(b"partial")
    run(
        cfg,
        logs_dir=synth_dir / "logs",
        maps_dir=synth_dir / "maps",
        out_dir=fresh,
        workers=1,
        progress=False,
    )
    assert marker.exists() and _digests(fresh) == before


def test_bad_log_and_missing_map_are_skipped_with_reasons(
    synth_dir: Path, cfg, tmp_path: Path
) -> None:
    from etl.nuplan.db import read_log

    logs = tmp_path / "logs"
    logs.mkdir()
    by_town: dict[str, Path] = {}
    for db in sorted((synth_dir / "logs").glob("*.db")):
        by_town.setdefault(read_log(db, agents=False).map_name, db)
    assert len(by_town) == 2, "the session fixture has logs of two towns"
    (kept_town, kept), (missing, other) = sorted(by_town.items())
    good = [kept, other]
    for db in good:
        shutil.copy(db, logs / db.name)
    (logs / "broken.db").write_text("this is not a database")
    maps = tmp_path / "maps"
    shutil.copytree(synth_dir / "maps", maps)
    shutil.rmtree(maps / missing)  # the second log's town has no map here
    manifest = run(
        cfg, logs_dir=logs, maps_dir=maps, out_dir=tmp_path / "pred", workers=1, progress=False
    )
    skipped = manifest["skipped_logs"]
    assert set(skipped) == {"broken", good[1].stem}
    assert "not an SQLite database" in skipped["broken"] and "broken.db" in skipped["broken"]
    assert missing in skipped[good[1].stem]
    assert set(manifest["logs"]) == {good[0].stem}


def test_a_code_change_redoes_every_log(etl_out, synth_dir: Path, cfg, tmp_path: Path,
                                        monkeypatch) -> None:
    """The markers carry a hash of etl/ and features/: parts written by older code are redone,
    not reused (the DVC stage re-runs on a code change, and must not keep stale windows)."""
    import shutil

    from features import etl

    out, _ = etl_out
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    before = {m.name: json.loads(m.read_text())["fingerprint"] for m in (copy / "_logs").glob("*")}
    monkeypatch.setattr(etl, "code_fingerprint", lambda: "other code")
    run(cfg, logs_dir=synth_dir / "logs", maps_dir=synth_dir / "maps", out_dir=copy, workers=1,
        progress=False)
    after = {m.name: json.loads(m.read_text())["fingerprint"] for m in (copy / "_logs").glob("*")}
    assert after.keys() == before.keys() and all(after[k] != before[k] for k in before)
    assert _digests(copy) == _digests(out)  # the same code in fact: the same bytes


def test_a_map_change_redoes_the_logs_of_that_map_only(etl_out, synth_dir: Path, cfg,
                                                       tmp_path: Path) -> None:
    """The markers carry a hash of each log's map file too: after a map is edited, the logs
    recorded on it are redone and the others are reused."""
    import sqlite3

    from etl.nuplan.db import read_log_meta
    from etl.nuplan.maps import map_file

    out, _ = etl_out
    copy, maps = tmp_path / "copy", tmp_path / "maps"
    shutil.copytree(out, copy)
    shutil.copytree(synth_dir / "maps", maps)
    logs = sorted((synth_dir / "logs").glob("*.db"))
    on = {db.stem: read_log_meta(db).map_name for db in logs}
    edited = on[logs[0].stem]
    gpkg, _, _ = map_file(maps, edited)
    with sqlite3.connect(gpkg) as conn:  # new bytes, same map content
        conn.execute("CREATE TABLE flora_test_note (note TEXT)")
    before = {m.stem: json.loads(m.read_text())["fingerprint"] for m in (copy / "_logs").glob("*")}
    run(cfg, logs_dir=synth_dir / "logs", maps_dir=maps, out_dir=copy, workers=1, progress=False)
    after = {m.stem: json.loads(m.read_text())["fingerprint"] for m in (copy / "_logs").glob("*")}
    changed = {k for k in before if after[k] != before[k]}
    assert changed == {k for k in before if on[k] == edited}
    assert 0 < len(changed) < len(before)  # the synthetic logs use two maps
    assert _digests(copy) == _digests(out)
