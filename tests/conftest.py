"""Shared test set-up. This directory is on sys.path (pytest inserts a rootdir conftest's
directory), so tests import shared builders such as ``tiny_town``."""

from __future__ import annotations

from pathlib import Path

import pytest

from etl.synth import run as synth_run

SYNTH_MAPS = ["us-nv-las-vegas-strip", "us-pa-pittsburgh-hazelwood"]


@pytest.fixture(scope="session")
def synth_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Four short synthetic logs (two per town) and their maps, made once per test session."""
    out = tmp_path_factory.mktemp("synth")
    synth_run(out, logs=4, seed=3, duration_s=45.0, locations=SYNTH_MAPS, workers=2, progress=False)
    return out
