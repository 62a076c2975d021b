"""The evaluation's tables from its per-run records (docs/method.md §6): headline and per-type
closed-loop scores with bootstrap intervals over scenarios, the paired differences against ER
and NC with their verdicts, the strictly-best shares, the ablations per scorer, simulation
speed; and the three files `flora evaluate` writes.

    metrics/eval.json           the few figures compared across experiments (`dvc metrics show`)
    reports/eval_summary.json   every table of the summary (what `flora report` reads)
    reports/eval_scenarios.json every run's record
"""

from __future__ import annotations

import json
import logging
import socket
from dataclasses import asdict
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np

from common.config import FloraConfig
from evaluation.runs import DEFAULT_VARIANT, sim_config, variants
from evaluation.statistics import bootstrap_mean, paired_difference, strictly_best

logger = logging.getLogger(__name__)

MODE_KEYS = {"non_reactive": "cls_nr", "reactive": "cls_r"}
SCORERS = ("sln", "crisp", "er", "nc")  # the order of every table
PAIRS = (("sln", "er"), ("crisp", "er"), ("nc", "er"), ("sln", "nc"))  # a − b
ABLATION_BASE = "_ablation_base"  # the stage's default-configuration run where NR is no mode


def pair_key(a: str, b: str) -> str:
    """The key of the difference ``a − b``: "sln-er"."""
    return f"{a}-{b}"


def run_info(wall_s: float) -> dict:
    """When (UTC, to the second) and where the evaluation ran, and for how long."""
    now = datetime.now(UTC)
    return {"started": (now - timedelta(seconds=wall_s)).isoformat(timespec="seconds"),
            "host": socket.gethostname(), "wall_s": round(float(wall_s), 3)}


def write_outputs(cfg: FloraConfig, records: list[dict], info: dict) -> dict:
    """Write metrics/eval.json, reports/eval_summary.json and reports/eval_scenarios.json
    (each atomically; ``info``, the stage's `run_info`, in the first two); returns the full
    summary. The records go first: should a table fail, the simulations are not lost."""
    from common.atomic import write_json

    write_json(cfg.path("reports") / "eval_scenarios.json", records)
    summary = {**summarise(cfg, records), "run": info}
    write_json(cfg.path("reports") / "eval_summary.json", summary)
    write_json(cfg.path("metrics") / "eval.json", {**metrics_of(summary), "run": info})
    return summary


def metrics_of(summary: dict) -> dict:
    """The figures for `dvc metrics show`: headline per scorer and mode and the expert's (mean,
    interval), the paired differences per mode (mean, interval), the per-type means, and the
    number of scenarios. The rest stays in reports/eval_summary.json."""
    def iv(e: dict) -> dict:
        return {k: e[k] for k in ("mean", "low", "high")}

    h = summary["headline"]
    return {
        "scenarios": summary["scenarios"],
        "headline": {**{m: {s: iv(e) for s, e in h[m].items()} for m in MODE_KEYS.values()},
                     "expert": iv(h["expert"])},
        "differences": {m: {p: iv(d) for p, d in by_type["all"].items()}
                        for m, by_type in summary["differences"].items()},
        "per_type": {t: {m: {s: e["mean"] for s, e in entry[m].items()}
                         for m in MODE_KEYS.values()}
                     for t, entry in summary["per_type"].items()},
    }


class _Runs:
    """The records indexed by (scorer, mode, variant) → scenario → score."""

    def __init__(self, records: list[dict]) -> None:
        self.by: dict[tuple[str, str, str], dict[str, float]] = {}
        self.type_of: dict[str, str] = {}
        for r in records:
            runs = self.by.setdefault((r["scorer"], r["mode"], r["variant"]), {})
            if r["scenario_id"] in runs:
                logger.warning("%s: a second %s/%s/%s record; the first is kept",
                               r["scenario_id"], r["scorer"], r["mode"], r["variant"])
                continue
            runs[r["scenario_id"]] = float(r["score"])
            self.type_of[r["scenario_id"]] = r["scenario_type"]

    def scores(self, scorer: str, mode: str, variant: str = DEFAULT_VARIANT,
               typ: str | None = None) -> dict[str, float]:
        runs = self.by.get((scorer, mode, variant), {})
        return runs if typ is None else {k: v for k, v in runs.items()
                                         if self.type_of[k] == typ}


def _values(scores: dict[str, float]) -> list[float]:
    """The scores in scenario order: an interval must not depend on the records' order."""
    return [scores[k] for k in sorted(scores)]


def summarise(cfg: FloraConfig, records: list[dict]) -> dict:
    """Every table of the evaluation from its per-run records (reports/eval_summary.json but
    for ``run``)."""
    e = cfg.evaluation
    kw = {"resamples": e.bootstrap_resamples, "level": e.interval_level, "seed": e.seed}
    runs = _Runs(records)
    default = [r for r in records if r["variant"] == DEFAULT_VARIANT]
    present = {r["scorer"] for r in default}
    scorers = [s for s in SCORERS if s in present] + sorted(present - {*SCORERS, "expert"})
    types = [t for t in cfg.scenarios.types if any(r["scenario_type"] == t for r in default)]
    groups = [("all", None), *((t, t) for t in types)]

    def scores_of(typ: str | None) -> dict:
        return {
            **{MODE_KEYS[m]: {s: bootstrap_mean(_values(runs.scores(s, m, typ=typ)),
                                                **kw).as_dict() for s in scorers}
               for m in MODE_KEYS},
            "expert": bootstrap_mean(_values(runs.scores("expert", "log", typ=typ)),
                                     **kw).as_dict(),
        }

    per_type: dict[str, dict] = {}
    for typ in types:
        per_type[typ] = {
            "scenarios": len({r["scenario_id"] for r in default if r["scenario_type"] == typ}),
            **scores_of(typ),
            "complexity": _complexity(cfg.path("models") / typ / "rules.json"),
        }
    pairs = [(a, b) for a, b in PAIRS if a in present and b in present]
    differences = {
        MODE_KEYS[m]: {g: {pair_key(a, b): asdict(paired_difference(
            runs.scores(a, m, typ=t), runs.scores(b, m, typ=t), **kw)) for a, b in pairs}
            for g, t in groups}
        for m in MODE_KEYS}
    best = {
        MODE_KEYS[m]: {g: strictly_best({s: runs.scores(s, m, typ=t) for s in scorers},
                                        **kw).as_dict() for g, t in groups}
        for m in MODE_KEYS} if len(scorers) > 1 else {}
    return {
        "scenarios": len({r["scenario_id"] for r in default}),
        "headline": scores_of(None),
        "per_type": per_type,
        "differences": differences,
        "strictly_best": best,
        "ablations": _ablations(cfg, records, runs, kw),
        "speed": _speed(records, scorers),
        "intervals": {"method": "percentile bootstrap over scenarios", "level": e.interval_level,
                      "resamples": e.bootstrap_resamples, "seed": e.seed},
        "config": {"scenario_s": e.scenario_s, **asdict(sim_config(cfg))},
    }


def _ablations(cfg: FloraConfig, records: list[dict], runs: _Runs, kw: dict) -> dict:
    """Per axis (num_proposals, replan_hz, proposer), scorer and value: the non-reactive mean
    over the ablation scenarios with its interval, and its paired difference against the
    default configuration on the same scenarios."""
    names = variants(cfg)
    abl = [r for r in records if r["variant"] in names]
    ids = {r["scenario_id"] for r in abl}
    per_type: dict[str, int] = {}
    for i in sorted(ids):
        per_type[runs.type_of[i]] = per_type.get(runs.type_of[i], 0) + 1
    scorers = [s for s in SCORERS if any(r["scorer"] == s for r in abl)]
    out: dict = {"scenarios": len(ids), "scenarios_per_type": per_type, "scorers": scorers,
                 "vs_default": {}}
    for s in scorers:
        base = (runs.scores(s, "non_reactive") or runs.scores(s, "non_reactive", ABLATION_BASE))
        base = {k: v for k, v in base.items() if k in ids}
        for name in names:
            axis, value = name.split("=")
            got = runs.scores(s, "non_reactive", name)
            if not got:
                continue
            out.setdefault(axis, {}).setdefault(s, {})[value] = bootstrap_mean(
                _values(got), **kw).as_dict()
            out["vs_default"].setdefault(axis, {}).setdefault(s, {})[value] = asdict(
                paired_difference(got, base, **kw))
    return out


def _speed(records: list[dict], scorers: list[str]) -> dict:
    sims = [r for r in records if r.get("wall_s")]
    split: dict[str, float] = {}
    for r in sims:
        for k, v in r["timing_s"].items():
            split[k] = split.get(k, 0.0) + v
    speed = {
        scorer: (sum(r["sim_s"] for r in sims if r["scorer"] == scorer)
                 / max(sum(r["wall_s"] for r in sims if r["scorer"] == scorer), 1e-9))
        for scorer in scorers}
    return {"x_realtime_per_core": speed, "split_s": {k: round(v, 3) for k, v in split.items()}}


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
