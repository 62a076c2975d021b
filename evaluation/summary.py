"""The evaluation's tables from its per-run records: headline and per-type closed-loop scores,
ablations, simulation speed (docs/method.md §6)."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from common.config import FloraConfig
from evaluation.runs import DEFAULT_VARIANT, sim_config, variants


def _mean(xs: list[float]) -> float | None:
    return float(np.mean(xs)) if xs else None


def summarise(cfg: FloraConfig, records: list[dict]) -> dict:
    """Headline, per-type and ablation tables from the per-run records."""
    mode_key = {"non_reactive": "cls_nr", "reactive": "cls_r", "log": "expert"}
    default = [r for r in records if r["variant"] == DEFAULT_VARIANT]
    scorers = sorted({r["scorer"] for r in default if r["scorer"] != "expert"})
    headline: dict[str, dict] = {"cls_nr": {}, "cls_r": {}}
    for mode in ("non_reactive", "reactive"):
        for s in scorers:
            headline[mode_key[mode]][s] = _mean(
                [r["score"] for r in default if r["scorer"] == s and r["mode"] == mode])
    headline["expert"] = _mean([r["score"] for r in default if r["scorer"] == "expert"])
    per_type: dict[str, dict] = {}
    for typ in cfg.scenarios.types:
        rs = [r for r in default if r["scenario_type"] == typ]
        if not rs:
            continue
        entry: dict = {"scenarios": len({r["scenario_id"] for r in rs}),
                       "expert": _mean([r["score"] for r in rs if r["scorer"] == "expert"])}
        for mode in ("non_reactive", "reactive"):
            entry[mode_key[mode]] = {
                s: _mean([r["score"] for r in rs if r["scorer"] == s and r["mode"] == mode])
                for s in scorers}
        entry["complexity"] = _complexity(cfg.path("models") / typ / "rules.json")
        per_type[typ] = entry
    ablations: dict[str, dict] = {}
    abl_ids = {r["scenario_id"] for r in records if r["variant"] in variants(cfg)}
    for name in variants(cfg):
        axis, value = name.split("=")
        ablations.setdefault(axis, {})[value] = _mean(
            [r["score"] for r in records if r["variant"] == name])
    sims = [r for r in records if r.get("wall_s")]
    split: dict[str, float] = {}
    for r in sims:
        for k, v in r["timing_s"].items():
            split[k] = split.get(k, 0.0) + v
    speed = {
        scorer: (sum(r["sim_s"] for r in sims if r["scorer"] == scorer)
                 / max(sum(r["wall_s"] for r in sims if r["scorer"] == scorer), 1e-9))
        for scorer in scorers}
    return {
        "headline": headline,
        "per_type": per_type,
        "ablations": {"scenarios": len(abl_ids), **ablations},
        "speed": {"x_realtime_per_core": speed,
                  "split_s": {k: round(v, 3) for k, v in split.items()}},
        "config": {"scenario_s": cfg.evaluation.scenario_s, **asdict(sim_config(cfg))},
    }


def _complexity(rules_json: Path) -> dict | None:
    if not rules_json.exists():
        return None
    doc = json.loads(rules_json.read_text())
    ens = doc.get("ensemble", {})
    members = doc.get("members", [])
    sizes = [m["complexity"]["rules"] for m in members  # a ⊥ member's "⊤ → ⊥" is no rule set
             if (m.get("complexity") or {}).get("rules") is not None and not m.get("contradiction")]
    return {
        **(ens.get("complexity") or {}),
        "trivial": ens.get("trivial"),
        "contradiction": ens.get("contradiction"),
        "member_rules_median": float(np.median(sizes)) if sizes else None,
        "member_conflicts": len(ens.get("member_conflicts") or []),
        "bottom_members": sum(bool(m.get("contradiction")) for m in members),
    }
