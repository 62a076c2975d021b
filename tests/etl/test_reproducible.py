"""The same bytes on every machine (docs/architecture.md §8): `flora synth`, `flora etl` and
`flora negatives` write identical files whatever vector path the CPU offers. One short log is
made twice, once as this machine runs it and once with every dispatcher forced to its
baseline: numpy's float kernels (``NPY_DISABLE_CPU_FEATURES``), OpenBLAS's
(``OPENBLAS_CORETYPE``), glibc's libm variants (``GLIBC_TUNABLES`` without FMA, AVX2, AVX-512)
and numba's code generation (``NUMBA_CPU_NAME=generic``); then every file is compared. Before
`common.fpmath` two 20 s logs differed under the numpy setting alone."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

ROOT = Path(__file__).resolve().parents[2]


def _baseline_env(tmp: Path) -> dict[str, str]:
    return {
        # every dispatch target of numpy this CPU has (disabling an absent one is an error)
        "NPY_DISABLE_CPU_FEATURES": " ".join(f for f in __cpu_dispatch__ if __cpu_features__[f]),
        "OPENBLAS_CORETYPE": "Prescott",
        "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX512F,-AVX512DQ",
        "NUMBA_CPU_NAME": "generic",
        "NUMBA_CACHE_DIR": str(tmp / "numba-generic"),  # not the default host-CPU cache
    }


def _run(out: Path, extra_env: dict[str, str]) -> dict[str, str]:
    env = {**os.environ, **extra_env, "DVC_NO_ANALYTICS": "1"}
    flora = [sys.executable, "-m", "pipeline"]
    synth, logs, maps = out / "synth", out / "synth" / "logs", out / "synth" / "maps"
    for cmd in (["synth", "--out", str(synth), "--logs", "1", "--duration", "20", "--workers", "1"],
                ["etl", "--logs", str(logs), "--maps", str(maps), "--out", str(out / "pred"),
                 "--workers", "1", "--set", "etl.stride=8"],
                ["negatives", "--logs", str(logs), "--maps", str(maps), "--out", str(out / "neg"),
                 "--workers", "1", "--set", "etl.stride=8"]):
        subprocess.run([*flora, *cmd], cwd=ROOT, env=env, check=True, capture_output=True,
                       timeout=600)
    return {str(p.relative_to(out)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(out.rglob("*")) if p.is_file()}


def test_synth_etl_and_negatives_do_not_depend_on_the_cpus_vector_path(tmp_path: Path) -> None:
    here = _run(tmp_path / "host", {})
    baseline = _run(tmp_path / "baseline", _baseline_env(tmp_path))
    assert any(k.endswith(".db") for k in here) and any(k.endswith(".gpkg") for k in here)
    assert any(k.startswith("pred/") and k.endswith(".parquet") for k in here)
    assert any(k.startswith("neg/") and k.endswith(".parquet") for k in here)
    differ = sorted(k for k in here if here[k] != baseline.get(k))
    assert here.keys() == baseline.keys() and not differ, differ
