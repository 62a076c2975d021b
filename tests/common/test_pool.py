"""The process pool and Ray run the same workers to the same results: a toy worker, the ETL's
Parquet files and the evaluation's records on the session's tiny synthetic logs.

Ray is an optional extra; where it is not installed these tests are skipped with that reason,
except in CI (``CI`` set), which installs ``.[ray]`` and must run them."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest
from tiny_eval import tiny_eval_config

from common.config import load_config
from common.pool import ExecutorError, iter_jobs, map_jobs

ROOT = Path(__file__).resolve().parents[2]

try:
    import ray  # noqa: F401

    HAVE_RAY = True
except ImportError:
    HAVE_RAY = False
    if os.environ.get("CI"):
        raise
needs_ray = pytest.mark.skipif(not HAVE_RAY, reason="Ray not installed: pip install '.[ray]'")


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray instance for the module (a start costs ~5 s): `iter_jobs` uses it and
    leaves it running."""
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             object_store_memory=128 * 1024**2)
    yield
    ray.shutdown()


# a worker the spawned processes and Ray's workers can import (this test module they cannot)
WORKER = json.dumps


def test_the_process_pool_yields_every_job_once() -> None:
    jobs = list(range(7))
    for workers in (1, 2):
        got = dict(iter_jobs(WORKER, jobs, workers, "t", False))
        assert got == {i: str(i) for i in jobs}


def test_an_unknown_backend_is_refused() -> None:
    with pytest.raises(ExecutorError, match="'spark': expected one of process, ray"):
        map_jobs(WORKER, [1], 1, "t", False, backend="spark")


@needs_ray
def test_ray_yields_every_job_once(local_ray) -> None:
    got = dict(iter_jobs(WORKER, list(range(7)), 2, "t", False, backend="ray"))
    assert got == {i: str(i) for i in range(7)}


def _digests(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@needs_ray
def test_the_etl_on_ray_writes_the_same_files(local_ray, synth_dir: Path, tmp_path) -> None:
    from features import etl

    logs = tmp_path / "logs"  # two of the four logs (the ETL of each is what is compared)
    logs.mkdir()
    for db in sorted((synth_dir / "logs").glob("*.db"))[:2]:
        (logs / db.name).symlink_to(db)
    kw = {"logs_dir": logs, "maps_dir": synth_dir / "maps", "workers": 2, "progress": False}
    pool = load_config(ROOT / "params.yaml", {"etl.stride": 8})
    on_ray = load_config(ROOT / "params.yaml", {"etl.stride": 8, "executor.backend": "ray"})
    etl.run(pool, out_dir=tmp_path / "pool", **kw)
    etl.run(on_ray, out_dir=tmp_path / "ray", **kw)
    assert _digests(tmp_path / "pool") == _digests(tmp_path / "ray")


@needs_ray
def test_the_evaluation_on_ray_gives_the_same_records(local_ray, synth_dir, etl_small,
                                                      tmp_path) -> None:
    from evaluation import stage

    def run(backend: str) -> list[dict]:
        out = tmp_path / backend
        cfg = tiny_eval_config(synth_dir, etl_small, tmp_path / backend, **{
            "evaluation.ablation_scenarios_per_type": 1, "evaluation.ablation_scorers": ["er"],
            "evaluation.ablation_num_proposals": [3], "evaluation.ablation_replan_hz": [10.0],
            "evaluation.ablation_proposers": ["pdm"], "evaluation.workers": 2,
            "executor.backend": backend})
        summary = stage.run(cfg, progress=False)
        assert summary["run"]["backend"] == backend
        records = json.loads((out / "reports" / "eval_scenarios.json").read_text())
        return [{k: v for k, v in r.items() if k not in ("wall_s", "timing_s")} for r in records]

    pool, on_ray = run("process"), run("ray")
    assert pool == on_ray and any(r["variant"] == "num_proposals=3" for r in pool)
