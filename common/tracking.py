"""MLflow helpers: one sqlite backend, one experiment, lazy imports.

The tracking URI is ``$MLFLOW_TRACKING_URI`` or ``sqlite:///<absolute paths.mlflow_db>``
(absolute, so it survives ``dvc exp run --temp/--queue``; MLflow 3's file store is not used).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import warnings
from pathlib import Path

from common.config import FloraConfig


def tracking_uri(cfg: FloraConfig) -> str:
    uri = os.environ.get("MLFLOW_TRACKING_URI")
    return uri if uri else f"sqlite:///{cfg.path('mlflow_db')}"


def mlflow_client(cfg: FloraConfig):
    """``mlflow`` module configured for this project (imported on first use: it is slow)."""
    warnings.filterwarnings("ignore", message=".*noload.*")
    warnings.filterwarnings("ignore", category=DeprecationWarning, module="sqlalchemy")
    import logging

    import mlflow

    logging.getLogger("alembic").setLevel(logging.WARNING)
    mlflow.set_tracking_uri(tracking_uri(cfg))
    mlflow.set_experiment(cfg.training.experiment)
    return mlflow


def git_commit(root: Path) -> str:
    """HEAD of the repository at ``root`` (``"unknown"`` outside git)."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        )
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def file_digest(path: Path) -> str:
    """sha256 of a file (e.g. the predicate-tensor manifest a run trained on)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest() if Path(path).exists() else "missing"
