"""Hand-made evaluation records (the layout of `evaluation.stage.run_scenario`'s) for the unit
tests of the summary and the report: no simulation needed."""

from __future__ import annotations

from pathlib import Path

from common.config import FloraConfig, load_config
from evaluation.report import BREAKDOWN
from evaluation.runs import variants

ROOT = Path(__file__).resolve().parents[1]
TYPES = ("following", "stopping")
# the score per scorer of scenario i: ER best, SLN 0.05 below it, crisp equal to SLN on even
# scenarios, NC below them all
OFFSET = {"er": 0.0, "sln": -0.05, "nc": -0.2}


def config(tmp_path: Path, **overrides: object) -> FloraConfig:
    return load_config(ROOT / "params.yaml", {
        "paths.models": str(tmp_path / "models"),
        "paths.metrics": str(tmp_path / "metrics"),
        "paths.reports": str(tmp_path / "reports"),
        "paths.logs": str(tmp_path / "logs"),
        "evaluation.bootstrap_resamples": 500,
        "evaluation.ablation_scorers": ["sln", "er"],
        **overrides,
    })


def record(sid: str, typ: str, scorer: str, mode: str, variant: str, score: float) -> dict:
    parts = {k: 1.0 for k, _ in BREAKDOWN}
    return {"scenario_id": sid, "scenario_type": typ, "log_name": "log", "start_frame": 0,
            "scorer": scorer, "mode": mode, "variant": variant, "score": score, **parts,
            "wall_s": 0.5, "sim_s": 15.0, "timing_s": {"scoring": 0.2, "simulation": 0.3}}


def make_records(cfg: FloraConfig, per_type: int = 6, ablate: int = 3) -> list[dict]:
    """``per_type`` scenarios per type, every scorer in both modes and the expert; on the first
    ``ablate`` of each type, SLN and ER in every ablation variant (the score falls with the
    distance of the proposal count from 15; the AT proposer costs 0.3)."""
    out = []
    for typ in TYPES:
        for i in range(per_type):
            sid = f"{typ}/{i}"
            base = 0.6 + 0.05 * i
            out.append(record(sid, typ, "expert", "log", "default", 1.0))
            for mode in ("non_reactive", "reactive"):
                for s, off in OFFSET.items():
                    out.append(record(sid, typ, s, mode, "default", base + off))
                crisp = base + OFFSET["sln"] - (0.0 if i % 2 == 0 else 0.1)
                out.append(record(sid, typ, "crisp", mode, "default", crisp))
            if i >= ablate:
                continue
            for name, o in variants(cfg).items():
                for s in ("sln", "er"):
                    score = base + OFFSET[s] - 0.005 * abs(o.get("num_proposals", 15) - 15)
                    score -= 0.3 if o.get("proposer") == "at" else 0.0
                    score -= 0.01 * i * (o.get("replan_hz", 10.0) != 10.0)
                    out.append(record(sid, typ, s, "non_reactive", name, score))
    return out
