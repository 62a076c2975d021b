"""Shared test set-up. This directory is on sys.path (pytest inserts a rootdir conftest's
directory), so tests import shared builders such as ``tiny_town``."""

from __future__ import annotations

from pathlib import Path

import pytest

from etl.synth.stage import run as synth_run

SYNTH_MAPS = ["us-nv-las-vegas-strip", "us-pa-pittsburgh-hazelwood"]


@pytest.fixture(scope="session")
def synth_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Four short synthetic logs (two per town) and their maps, made once per test session."""
    out = tmp_path_factory.mktemp("synth")
    synth_run(out, logs=4, seed=3, duration_s=45.0, locations=SYNTH_MAPS, workers=2, progress=False)
    return out


@pytest.fixture(scope="session")
def etl_small(synth_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Predicate tensors and negatives of the session's synthetic logs (stride 8)."""
    from common.config import load_config
    from features import etl, negatives

    cfg = load_config(Path(__file__).resolve().parents[1] / "params.yaml", {"etl.stride": 8})
    out = tmp_path_factory.mktemp("etl")
    kw = {
        "logs_dir": synth_dir / "logs",
        "maps_dir": synth_dir / "maps",
        "workers": 2,
        "progress": False,
    }
    etl.run(cfg, out_dir=out / "pred", **kw)
    negatives.run(cfg, out_dir=out / "neg", **kw)
    return out


@pytest.fixture(scope="session")
def _mlflow_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One migrated MLflow sqlite DB per session (migrating costs ~2 s; copying 0.06 s)."""
    import warnings

    warnings.filterwarnings("ignore", message=".*noload.*")
    import mlflow

    path = tmp_path_factory.mktemp("mlflow") / "template.db"
    mlflow.tracking.MlflowClient(f"sqlite:///{path}").search_experiments()
    return path


@pytest.fixture()
def mlflow_uri(_mlflow_template: Path, tmp_path: Path) -> str:
    import shutil

    db = tmp_path / "mlflow.db"
    shutil.copy(_mlflow_template, db)
    return f"sqlite:///{db}"
