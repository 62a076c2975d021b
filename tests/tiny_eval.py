"""The configuration of a tiny closed-loop evaluation of the session's synthetic logs: the
expert-rules scorer (no trained model needed), 3 s scenarios, one per type, no ablations, one
worker; everything it writes under ``out``."""

from __future__ import annotations

from pathlib import Path

from common.config import FloraConfig, load_config

ROOT = Path(__file__).resolve().parents[1]


def tiny_eval_config(synth_dir: Path, etl_small: Path, out: Path, **over) -> FloraConfig:
    return load_config(ROOT / "params.yaml", {
        "paths.logs": str(synth_dir / "logs"),
        "paths.maps": str(synth_dir / "maps"),
        "paths.predicates": str(etl_small / "pred"),
        "paths.models": str(out / "models"),
        "paths.metrics": str(out / "metrics"),
        "paths.reports": str(out / "reports"),
        "evaluation.split": "train",  # the tiny set's test split may hold no log
        "evaluation.scorers": ["er"],
        "evaluation.scenario_s": 3.0,
        "evaluation.scenarios_per_type": 1,
        "evaluation.ablation_scenarios_per_type": 0,
        "evaluation.workers": 1,
        **over,
    })
