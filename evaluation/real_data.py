"""`flora real-report`: how the learned rules meet recorded human driving (docs/method.md §6).

Three parts, each from files the pipelines already wrote:

1. Table I from humans: the learned θ of Comfortable, FollowDistance, SpeedLimit, SafeTTC and
   Stop (rules.json, mean over members, per scenario type) of the real-trained and the
   synthetic-trained models, beside the FLoRA paper's learned Comfortable θ, nuPlan's bounds
   and the quantiles of the same quantity in the real demonstration windows (per source too).
2. Outside acceptance: the share of real demonstrations (all splits) that the synthetic-trained
   scorers accept (score > 0) and their AUROC against the perturbed versions of the same
   windows; the same for the real-trained scorers on held-out real windows (split test) and for
   the synthetic scorers on the synthetic test windows (the baseline); and the ensemble rules
   that rejected real demonstrations violate most often (`export.scorer.Scorer.explain`).
3. Closed loop on real scenes: the real evaluation's CLS-NR of SLN, ER, NC and the logged
   human (evaluation.summary's eval_summary.json, else its metrics file), if it ran.

Writes <out>/real_data.json (everything), real_data.md and real_data.html, and a small metrics
file of the headline figures. Windows are scored in batches, at most ``max_windows`` per type
and window set (a seeded uniform draw, stated in the document).
"""

from __future__ import annotations

import json
import math
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.config import FloraConfig
from common.sampling import seeded_draw
from evaluation.metrics.definitions import (
    LEAST_MIN_TTC_S,
    MAX_ABS_LAT_ACCEL_MPS2,
    MAX_LON_ACCEL_MPS2,
    MAX_OVERSPEED_MPS,
    MIN_LON_ACCEL_MPS2,
)
from evaluation.report import _Doc, _fmt, _iv
from evaluation.windows import CAP, STOPPED_MPS, human_values, load
from evaluation.windows import dataset_of as _dataset
from features.catalogue import SIGNAL_INDEX

# FLoRA paper, Table I: the Comfortable θ it learned on nuPlan (m/s²)
PAPER_COMFORT_MPS2 = {"forward": 1.1, "backward": 1.045, "left": 0.9, "right": 0.95}
PAPER_CITATION = "FLoRA paper, Table I (learned Comfortable θ on nuPlan)"
NUPLAN_CITATION = ("nuPlan's ego_is_comfortable, speed_limit_compliance and "
                   "time_to_collision_within_bound thresholds, "
                   "evaluation/metrics/definitions.py (checked in evaluation/metrics/comfort.py)")
# (predicate, θ, unit, sense): "≤" where the predicate holds below θ, "≥" above it
THETAS = (("Comfortable", "forward", "m/s²", "≤"), ("Comfortable", "backward", "m/s²", "≤"),
          ("Comfortable", "left", "m/s²", "≤"), ("Comfortable", "right", "m/s²", "≤"),
          ("FollowDistance", "headway", "s", "≥"), ("SpeedLimit", "tolerance", "m/s", "≤"),
          ("SafeTTC", "ttc", "s", "≥"), ("Stop", "speed", "m/s", "≤"))
KEYS = tuple(f"{p}.{t}" for p, t, _, _ in THETAS)
SENSE = {f"{p}.{t}": s for p, t, _, s in THETAS}
UNIT = {f"{p}.{t}": u for p, t, u, _ in THETAS}
NUPLAN_BOUNDS = {"Comfortable.forward": MAX_LON_ACCEL_MPS2,
                 "Comfortable.backward": -MIN_LON_ACCEL_MPS2,
                 "Comfortable.left": MAX_ABS_LAT_ACCEL_MPS2,
                 "Comfortable.right": MAX_ABS_LAT_ACCEL_MPS2,
                 "SpeedLimit.tolerance": MAX_OVERSPEED_MPS,  # over it, speed compliance is 0
                 "SafeTTC.ttc": LEAST_MIN_TTC_S}
QUANTILES = (1, 10, 50, 90, 99)  # %
SOURCES = ("av2", "nuscenes", "commonroad")
MAX_WINDOWS = 3000  # per type and window set
MAX_EXPLAINED = 300  # rejected demonstrations explained per type
BATCH = 128  # windows per ONNX run: 512 costs ~0.3 GB of arena for ~no speed
TOP_RULES = 5
# the window sets scored: synthetic scorers on every real window, real ones on the real test
# split, synthetic ones on their own test split (the baseline)
GROUPS = {"synthetic_on_real": "synthetic → real", "real_on_real_test": "real → real test",
          "synthetic_on_synthetic_test": "synthetic → synthetic test"}
CLOSED_LOOP_SCORERS = {"sln": "SLN", "er": "ER", "nc": "NC", "expert": "expert (log)"}


@dataclass(frozen=True)
class Inputs:
    """Where each part comes from; the synthetic ones are the default pipeline's outputs."""

    real_predicates: Path
    real_negatives: Path
    real_models: Path
    synthetic_models: Path
    synthetic_predicates: Path
    synthetic_negatives: Path
    real_eval: Path  # eval_summary.json (or the metrics eval.json) of the real evaluation


def source_of(log_name: str) -> str:
    """The dataset a log came from, by the prefix `flora import` gives its logs."""
    head = log_name.split("_", 1)[0]
    return head if head in SOURCES else "other"


def kind_of(log_name: str) -> str:
    """"agent-centric" for the logs `flora import` centres on an annotated car, else "ego"."""
    return "agent-centric" if "_agent-" in log_name else "ego"


# ---------------------------------------------------------------- 1. Table I from humans

def quantiles(values: np.ndarray) -> dict:
    """{"n", "p1", "p10", "p50", "p90", "p99"} (numpy's linear quantiles); None where empty."""
    v = np.asarray(values, dtype=np.float64)
    qs = np.percentile(v, QUANTILES) if len(v) else [None] * len(QUANTILES)
    return {"n": int(len(v)), **{f"p{q}": None if x is None else float(x)
                                 for q, x in zip(QUANTILES, qs, strict=True)}}


def learned_thetas(models: Path, types: list[str]) -> dict[str, dict[str, float]]:
    """Per type with a rules.json under ``models``, the mean over members of each θ of KEYS."""
    out: dict[str, dict[str, float]] = {}
    for typ in types:
        path = Path(models) / typ / "rules.json"
        if not path.exists():
            continue
        for p in json.loads(path.read_text())["predicates"]:
            for t in p["thetas"]:
                key = f"{p['name']}.{t['name']}"
                if key in KEYS:
                    out.setdefault(typ, {})[key] = float(np.mean(t["value"]))
    return out


# ---------------------------------------------------------------- 2. outside acceptance

def acceptance(pos: np.ndarray, neg: np.ndarray | None) -> dict:
    """Share of demonstrations accepted (score > 0) and the AUROC of demonstrations against
    the perturbed windows (None without negatives)."""
    from training.auroc import auroc

    pos = np.asarray(pos, dtype=np.float64)
    au = auroc(pos, np.asarray(neg, dtype=np.float64)) if neg is not None else float("nan")
    return {"windows": int(len(pos)), "accepted": int((pos > 0).sum()),
            "share": float((pos > 0).mean()) if len(pos) else None,
            "negatives": None if neg is None else int(len(neg)),
            "auroc": None if math.isnan(au) else au}


def score_batches(scorer, x: np.ndarray, batch: int = BATCH) -> np.ndarray:
    """The scorer's scores of windows [W, T, S] in batches of ``batch``."""
    if not len(x):
        return np.zeros(0, np.float32)
    return np.concatenate([scorer.score(x[i:i + batch]) for i in range(0, len(x), batch)])


def top_violations(scorer, x: np.ndarray, k: int = TOP_RULES, batch: int = BATCH // 4
                   ) -> list[dict]:
    """The ensemble rules violated most often by windows ``x``: [{"rule", "count"}], at most
    ``k``, most frequent first (ties by rule text); an ensemble that is ⊥ has none."""
    counts: Counter = Counter()
    for i in range(0, len(x), batch):
        for why in scorer.explain(x[i:i + batch], members=False):
            counts.update({v.rule for v in why})
    ranked = sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))[:k]
    return [{"rule": r, "count": n} for r, n in ranked]


def human_pass(root: Path, typ: str, batch: int = 4 * BATCH):
    """Per source, the human values of one type's windows (`human_values`, read in batches of
    ``batch`` windows), the steps and the steps on a lane of known limit; None where none."""
    dataset = _dataset(root, typ)
    if dataset is None:
        return None
    values: dict[str, dict[str, list[np.ndarray]]] = {}
    steps: Counter = Counter()
    known: Counter = Counter()
    for b in dataset.to_batches(columns=["signals", "log_name"], batch_size=batch,
                                batch_readahead=1, fragment_readahead=1):
        if not b.num_rows:
            continue
        x = b.column("signals").to_numpy_ndarray()
        src = np.array([source_of(n) for n in b.column("log_name").to_pylist()])
        limit = x[..., SIGNAL_INDEX["speed_limit"]]
        for s in np.unique(src):
            for k, v in human_values(x[src == s]).items():
                values.setdefault(s, {}).setdefault(k, []).append(v.astype(np.float32))
            steps[s] += limit[src == s].size
            known[s] += int((limit[src == s] != np.float32(CAP["speed_limit"])).sum())
    if not values:
        return None
    return ({s: {k: np.concatenate(v) for k, v in by.items()} for s, by in values.items()},
            steps, known)


def evaluate_group(scorer, windows, negatives, *, available: int, seed: int, explain: int,
                   by_source: bool) -> dict:
    """One scorer on windows drawn from one type's ``available`` ones: acceptance and AUROC
    over all (and per source and log kind; per perturbation kind), and the most violated
    rules of up to ``explain`` rejected windows. ``negatives`` (or None): the perturbed
    versions of the windows drawn, as `load` gives them."""
    x, meta = windows
    pos = score_batches(scorer, x)
    neg = None if negatives is None else score_batches(scorer, negatives[0])
    out = {"available": int(available), **acceptance(pos, neg)}
    if neg is not None and "perturbation" in negatives[1].columns:
        kinds = negatives[1]["perturbation"].to_numpy()
        out["per_perturbation"] = {str(k): acceptance(pos, neg[kinds == k])["auroc"]
                                   for k in sorted(set(kinds))}
    if by_source:
        names = meta["log_name"].to_list()
        neg_names = [] if negatives is None else negatives[1]["log_name"].to_list()
        for key, of, values in (("per_source", source_of, [*SOURCES, "other"]),
                                ("per_kind", kind_of, ["ego", "agent-centric"])):
            lab = np.array([of(n) for n in names])
            nlab = np.array([of(n) for n in neg_names])
            out[key] = {v: acceptance(pos[lab == v], None if neg is None else neg[nlab == v])
                        for v in values if (lab == v).any()}
    rejected = np.flatnonzero(pos <= 0)
    if explain and len(rejected):
        chosen = rejected[seeded_draw(len(rejected), explain, seed + 2)]
        out["violations"] = top_violations(scorer, x[chosen])
        out["explained"] = int(len(chosen))
    return out


# ---------------------------------------------------------------- 3. closed loop

def closed_loop(path: Path, metrics: Path | None = None) -> dict:
    """CLS-NR per type and over all of SLN, ER, NC and the logged expert, from the real
    evaluation's eval_summary.json (intervals) or, where only that exists, its metrics file
    (means; intervals over all only); {"absent": why} where neither exists."""
    for p in (path, metrics):
        if p is not None and Path(p).exists():
            doc = json.loads(Path(p).read_text())
            break
    else:
        return {"absent": f"{path}: no real closed-loop evaluation yet (run the real "
                          "pipeline's evaluate stage); nothing to show"}

    def row(entry: dict, expert: dict | None) -> dict:
        nr = entry.get("cls_nr") or {}
        r = {s: nr[s] if isinstance(nr[s], dict) else {"mean": nr[s]}
             for s in CLOSED_LOOP_SCORERS if s in nr}
        if expert is not None:
            r["expert"] = expert if isinstance(expert, dict) else {"mean": expert}
        return r

    h = doc["headline"]
    rows = {"all": row(h, h.get("expert"))}
    for typ, e in (doc.get("per_type") or {}).items():
        rows[typ] = row(e, e.get("expert"))
    diff = (doc.get("differences") or {}).get("cls_nr", {})
    sln_er = diff.get("all", {}).get("sln-er") if "all" in diff else diff.get("sln-er")
    return {"file": str(p), "scenarios": doc.get("scenarios"),
            "per_type_scenarios": {t: e.get("scenarios") for t, e in
                                   (doc.get("per_type") or {}).items()},
            "rows": rows, "sln_minus_er": sln_er}


# ---------------------------------------------------------------- the stage

def inputs_of(cfg: FloraConfig, **given: Path | None) -> Inputs:
    """The inputs with the defaults of `flora real-report`: the real ones from the (layered)
    config's paths, the synthetic ones the default pipeline's folders under the repository."""
    defaults = {"real_predicates": cfg.path("predicates"), "real_negatives": cfg.path("negatives"),
                "real_models": cfg.path("models"), "synthetic_models": cfg.resolve("models"),
                "synthetic_predicates": cfg.resolve("data/predicates"),
                "synthetic_negatives": cfg.resolve("data/negatives"),
                "real_eval": cfg.path("reports") / "eval_summary.json"}
    return Inputs(**{k: Path(given.get(k) or v) for k, v in defaults.items()})


def run(cfg: FloraConfig, inputs: Inputs, out_dir: Path | None = None,
        metrics_file: Path | None = None, max_windows: int = MAX_WINDOWS,
        max_explained: int = MAX_EXPLAINED, progress: bool = True) -> dict:
    """Compute the three parts and write real_data.json/.md/.html under ``out_dir`` (default
    paths.reports) and the headline figures to ``metrics_file`` (default
    <paths.metrics>/real_data.json); returns the full result."""
    from tqdm import tqdm

    from common.atomic import write_json, write_text
    from export.scorer import Scorer

    started = time.perf_counter()
    out_dir = Path(out_dir or cfg.path("reports"))
    metrics_file = Path(metrics_file or cfg.path("metrics") / "real_data.json")
    seed = cfg.evaluation.seed
    types = list(cfg.scenarios.types)
    values: dict[str, dict[str, list[np.ndarray]]] = {}  # θ → source → arrays
    per_type_q: dict[str, dict] = {}
    groups: dict[str, dict] = {g: {} for g in GROUPS}
    notes: list[str] = []
    steps: Counter = Counter()  # per source: steps, and steps on a lane of known limit
    known: Counter = Counter()

    def scorer_of(models: Path, typ: str):
        return Scorer.load(models / typ) if (models / typ / "scorer.onnx").exists() else None

    def group(scorer, windows_dir: Path, negatives_dir: Path, typ: str, split: str | None,
              **kw) -> dict | None:
        got = None if scorer is None else load(windows_dir, typ, split, max_windows, seed)
        if got is None:
            return None
        x, meta, available = got
        neg = load(negatives_dir, typ, split, max_windows, seed + 1,
                   set(meta["window_id"].to_list()))
        return evaluate_group(scorer, (x, meta), None if neg is None else neg[:2],
                              available=available, seed=seed, **kw)

    bar = tqdm(types, desc="real-report", unit="type", disable=not progress)
    for typ in bar:
        hp = human_pass(inputs.real_predicates, typ)
        if hp is not None:
            by_source, n_steps, n_known = hp
            steps.update(n_steps)
            known.update(n_known)
            per_type_q[typ] = {k: quantiles(np.concatenate([by[k] for by in by_source.values()]))
                               for k in KEYS}
            for s, by in by_source.items():
                for k, v in by.items():
                    values.setdefault(k, {}).setdefault(s, []).append(v)
        synth_scorer = scorer_of(inputs.synthetic_models, typ)
        for g, scorer, windows_dir, negatives_dir, split, kw in (
                ("synthetic_on_real", synth_scorer, inputs.real_predicates,
                 inputs.real_negatives, None, {"explain": max_explained, "by_source": True}),
                ("real_on_real_test", scorer_of(inputs.real_models, typ), inputs.real_predicates,
                 inputs.real_negatives, "test", {"explain": max_explained, "by_source": True}),
                ("synthetic_on_synthetic_test", synth_scorer, inputs.synthetic_predicates,
                 inputs.synthetic_negatives, "test", {"explain": 0, "by_source": False})):
            e = group(scorer, windows_dir, negatives_dir, typ, split, **kw)
            if e is not None:
                groups[g][typ] = e
    if not inputs.real_negatives.is_dir():
        notes.append(f"{inputs.real_negatives}: no real negatives, so no AUROC on real windows")
    human = {"all": {k: {**quantiles(np.concatenate([a for arrs in by.values() for a in arrs])),
                         "sense": SENSE[k]} for k, by in values.items()},
             "per_source": {s: {k: quantiles(np.concatenate(by[s])) for k, by in values.items()
                                if s in by} for s in sorted({s for by in values.values()
                                                             for s in by})},
             "per_type": per_type_q,
             "speed_limit_known": {s: known[s] / n for s, n in sorted(steps.items())}}
    result = {
        "inputs": {k: _rel(cfg, v) for k, v in vars(inputs).items()},
        "types": types,
        "sampling": {"max_windows_per_type": max_windows, "max_explained_per_type": max_explained,
                     "seed": seed, "batch": BATCH},
        "thetas": {"keys": list(KEYS), "units": UNIT, "sense": SENSE,
                   "paper": {f"Comfortable.{k}": v for k, v in PAPER_COMFORT_MPS2.items()},
                   "paper_citation": PAPER_CITATION, "nuplan": NUPLAN_BOUNDS,
                   "nuplan_citation": NUPLAN_CITATION,
                   "learned": {"real": learned_thetas(inputs.real_models, types),
                               "synthetic": learned_thetas(inputs.synthetic_models, types)},
                   "human": human, "stopped_below_mps": STOPPED_MPS},
        "imported": imported(cfg.path("real")),
        "acceptance": groups,
        "closed_loop": closed_loop(inputs.real_eval, _metrics_twin(cfg, inputs.real_eval)),
        "notes": notes,
    }
    if "file" in result["closed_loop"]:
        result["closed_loop"]["file"] = _rel(cfg, Path(result["closed_loop"]["file"]))
    result["run"] = {"wall_s": round(time.perf_counter() - started, 3)}
    doc = document(result)
    write_json(out_dir / "real_data.json", _finite(result))
    write_text(out_dir / "real_data.md", "\n".join(doc.md))
    write_text(out_dir / "real_data.html", doc.render_html())
    write_json(metrics_file, _finite(headline(result)))
    return result


def imported(real_dir: Path) -> dict:
    """Per source, what `flora import` wrote (its ``import_<source>.json``): logs, frames and
    what was left out; {} where nothing was imported there."""
    import json

    out = {}
    for path in sorted(Path(real_dir).glob("import_*.json")):
        d = json.loads(path.read_text())
        out[d["source"]] = {k: d.get(k) for k in (
            "ego_logs", "agent_centric_logs", "ego_frames", "agent_centric_frames", "maps",
            "skipped", "agent_candidates_left_out", "trimmed_samples")}
    return out


def headline(result: dict) -> dict:
    """The metrics file: per window set, acceptance pooled over types and per type, AUROC per
    type and its mean over types; the human p90 of the comfort quantities; the CLS-NR means."""
    out: dict = {}
    for g, by_type in result["acceptance"].items():
        n = sum(e["windows"] for e in by_type.values())
        aurocs = [e["auroc"] for e in by_type.values() if e.get("auroc") is not None]
        out[g] = {"accept": sum(e["accepted"] for e in by_type.values()) / n if n else None,
                  "auroc_mean": float(np.mean(aurocs)) if aurocs else None,
                  "per_type": {t: {"accept": e["share"], "auroc": e["auroc"]}
                               for t, e in by_type.items()}}
    human = result["thetas"]["human"]["all"]
    out["human_p90"] = {k: human[k]["p90"] for k in KEYS[:4] if k in human}
    cl = result["closed_loop"]
    out["closed_loop_nr"] = None if "absent" in cl else {
        s: (e or {}).get("mean") for s, e in cl["rows"]["all"].items()}
    return out


def _metrics_twin(cfg: FloraConfig, summary: Path) -> Path | None:
    """<paths.metrics>/eval.json where ``summary`` is the default <paths.reports>/
    eval_summary.json: the same evaluation's metrics file, read when the summary is absent."""
    return (cfg.path("metrics") / "eval.json"
            if Path(summary) == cfg.path("reports") / "eval_summary.json" else None)


def _rel(cfg: FloraConfig, p: Path) -> str:
    """A path relative to the repository where it lies inside it (no machine paths)."""
    p = Path(p).resolve()
    return p.relative_to(cfg.root.resolve()).as_posix() if p.is_relative_to(
        cfg.root.resolve()) else str(p)


def _finite(obj):
    """NaN and ±inf as None: strict JSON."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


# ---------------------------------------------------------------- the document

def document(result: dict) -> _Doc:
    doc = _Doc("FLoRA-pipeline on real driving: learned rules vs human demonstrations")
    _doc_imported(doc, result.get("imported", {}))
    _doc_thetas(doc, result)
    _doc_acceptance(doc, result)
    _doc_closed_loop(doc, result["closed_loop"])
    for note in result.get("notes", []):
        doc.para(f"Note: {note}.")
    doc.para(f"Computed in {result['run']['wall_s']:.0f} s.")
    return doc


def _doc_imported(doc: _Doc, imp: dict) -> None:
    doc.heading("What was imported")
    if not imp:
        doc.para("No import manifests (import_<source>.json) under paths.real.")
        return
    doc.table(["source", "maps", "ego logs", "agent-centric logs", "ego frames",
               "agent-centric frames", "recordings skipped", "cars left out"],
              [[src, len(d["maps"] or []), d["ego_logs"], d["agent_centric_logs"],
                d["ego_frames"], d["agent_centric_frames"], len(d["skipped"] or []),
                ", ".join(f"{v} {k}" for k, v in (d["agent_candidates_left_out"] or {}).items())]
               for src, d in imp.items()])
    doc.para("Ego logs follow the recording vehicle, agent-centric ones an annotated car of the "
             "recording with the rest, the recording vehicle included, as agents; 20 Hz frames.")


def _q3(q: dict | None, sense: str) -> str:
    """'p50 / p90 / p99' of a "≤" quantity, 'p1 / p10 / p50' of a "≥" one."""
    if not q or q.get("n", 0) == 0:
        return "–"
    ks = ("p50", "p90", "p99") if sense == "≤" else ("p1", "p10", "p50")
    return " / ".join(_fmt(q[k], 2) for k in ks)


def _doc_thetas(doc: _Doc, result: dict) -> None:
    t = result["thetas"]
    learned, human = t["learned"], t["human"]
    doc.heading("Table I from humans: learned θ beside recorded driving")

    def mean_over_types(which: str, key: str) -> float | None:
        vs = [v[key] for v in learned[which].values() if key in v]
        return float(np.mean(vs)) if vs else None

    rows = []
    for k in KEYS:
        q = human["all"].get(k) or {}
        rows.append([k, UNIT[k], t["paper"].get(k), NUPLAN_BOUNDS.get(k), q.get("n"),
                     *(q.get(f"p{p}") for p in QUANTILES),
                     mean_over_types("real", k), mean_over_types("synthetic", k)])
    doc.table(["θ", "unit", "paper", "nuPlan bound", "human n",
               *(f"human p{p}" for p in QUANTILES), "learned real (mean of types)",
               "learned synthetic (mean of types)"], rows)
    doc.para(
        f"'paper': {t['paper_citation']}. 'nuPlan bound': {t['nuplan_citation']}: the "
        "filtered accelerations stay strictly inside their bounds, speed compliance falls to 0 "
        f"at {MAX_OVERSPEED_MPS:g} m/s over the limit, the minimum TTC must exceed "
        f"{LEAST_MIN_TTC_S:g} s. Human: every step of every real demonstration window (all "
        "splits and types; windows overlap, so a step counts once per window that holds it): "
        "forward = accel_lon where > 0, backward = −accel_lon where < 0, "
        "left = accel_lat where > 0, right = −accel_lat where < 0, headway = time_headway "
        "where a lead exists (below its 10 s cap), tolerance = speed_over_limit where the "
        "lane's limit is known (the speed_limit channel reads exactly its 30 m/s cap where the "
        "map has none; those steps are left out), ttc where below its 10 s cap, stop speed = "
        "the slowest |speed| of each window whose slowest |speed| is below "
        f"{t['stopped_below_mps']:g} m/s (the top of Stop's θ range; tracked cars' speeds go "
        "negative where their heading flips). θ of a predicate that "
        "holds below it (Comfortable, SpeedLimit, Stop) compares with the high quantiles, θ of "
        "one that holds above it (FollowDistance, SafeTTC) with the low ones. Learned θ: the "
        "mean over the ensemble's members from rules.json, averaged over the types.")
    types = sorted(set(learned["real"]) | set(learned["synthetic"]) | set(human["per_type"]))
    if types:
        rows = []
        for k in KEYS:
            rows.append([k, "learned real"] + [learned["real"].get(ty, {}).get(k) for ty in types])
            rows.append([k, "learned synthetic"]
                        + [learned["synthetic"].get(ty, {}).get(k) for ty in types])
            rows.append([k, "human " + ("p50/p90/p99" if SENSE[k] == "≤" else "p1/p10/p50")]
                        + [_q3(human["per_type"].get(ty, {}).get(k), SENSE[k]) for ty in types])
        doc.table(["θ", "what", *types], rows)
        doc.para("Per scenario type: the learned θ (mean over members; '–' where the type has "
                 "no model or the predicate is not in it) and the human quantiles of the "
                 "type's real windows.")
    if human["per_source"]:
        srcs = list(human["per_source"])
        doc.table(["θ", *(f"{s} quantiles" for s in srcs), *(f"{s} n" for s in srcs)],
                  [[k, *(_q3(human["per_source"][s].get(k), SENSE[k]) for s in srcs),
                    *((human["per_source"][s].get(k) or {}).get("n") for s in srcs)]
                   for k in KEYS])
        lim = human.get("speed_limit_known") or {}
        doc.para("Per source (the log name's prefix): p50/p90/p99 of a quantity bounded "
                 "above, p1/p10/p50 of one bounded below (headway, TTC); n = steps (stop "
                 "speed: windows). Steps on a lane of known speed limit: "
                 + ", ".join(f"{s} {v:.1%}" for s, v in lim.items())
                 + "; elsewhere speed_limit reads 30 m/s, so HighSpeedLimit holds there.")


def _doc_acceptance(doc: _Doc, result: dict) -> None:
    s, acc = result["sampling"], result["acceptance"]
    doc.heading("Outside acceptance: do the scorers accept human driving?")
    types = [t for t in result.get("types", []) if any(t in by for by in acc.values())]
    types += sorted({t for by in acc.values() for t in by} - set(types))
    if not types:
        doc.para("No scorer and window set to evaluate (no models or no windows found).")
        return
    head = headline(result)
    header = ["type"]
    for g in GROUPS:
        header += [f"{GROUPS[g]}: windows", "accepted", "AUROC"]
    rows = [[t, *(c for g in GROUPS for c in (
        f"{acc[g][t]['windows']} of {acc[g][t]['available']}" if t in acc[g] else None,
        acc[g].get(t, {}).get("share"), acc[g].get(t, {}).get("auroc")))] for t in types]
    rows.append(["all", *(c for g in GROUPS for c in (
        sum(e["windows"] for e in acc[g].values()) or None, head[g]["accept"],
        head[g]["auroc_mean"]))])
    doc.table(header, rows)
    doc.para(
        "'synthetic → real': the synthetic-trained scorers on every real demonstration window "
        "(all splits); 'real → real test': the real-trained scorers on the held-out real "
        "windows; 'synthetic → synthetic test': the synthetic scorers on their own test "
        "windows, the baseline. A scorer accepts a window where its ensemble score is > 0. "
        "AUROC: P(score of a demonstration > score of a perturbed version of the "
        "demonstrations drawn), ties ½ ('–' where no negatives were written). At most "
        f"{s['max_windows_per_type']} windows (and as many negatives) per type and window set, "
        f"a uniform draw with seed {s['seed']}: 'windows' says how many of how many. 'all': "
        "the windows pooled over types, the AUROC averaged over types.")
    for key, what in (("per_source", "source"), ("per_kind", "log")):
        sub = [[GROUPS[g], t, v, a["windows"], a["share"], a["negatives"], a["auroc"]]
               for g in ("synthetic_on_real", "real_on_real_test")
               for t, e in acc[g].items() for v, a in (e.get(key) or {}).items()]
        if sub:
            doc.table(["scorers → windows", "type", what, "windows", "accepted", "negatives",
                       "AUROC"], sub)
    doc.para("Per source (the log name's prefix) and per log kind: 'ego' logs follow the "
             "recording vehicle, 'agent-centric' ones an annotated car of the recording.")
    kinds = sorted({k for g in GROUPS for e in acc[g].values()
                    for k in e.get("per_perturbation") or {}})
    if kinds:
        doc.table(["scorers → windows", "type", *kinds],
                  [[GROUPS[g], t, *((e.get("per_perturbation") or {}).get(k) for k in kinds)]
                   for g in GROUPS for t, e in acc[g].items() if e.get("per_perturbation")])
        doc.para("AUROC against each perturbation kind alone (the demonstrations drawn against "
                 "their perturbed versions of that kind): below 0.5, the scorer prefers the "
                 "perturbed plan to the human's.")
    viol = [[GROUPS[g], t, e.get("explained"), v["rule"], v["count"]]
            for g in ("synthetic_on_real", "real_on_real_test") for t, e in acc[g].items()
            for v in e.get("violations", [])]
    if viol:
        doc.table(["scorers → windows", "type", "rejected explained", "violated ensemble rule",
                   "count"], viol)
        doc.para(f"The {TOP_RULES} ensemble rules violated most often by rejected real "
                 f"demonstrations (at most {s['max_explained_per_type']} explained per type, "
                 "drawn with the same seed), as export.scorer.Scorer.explain gives them "
                 "(P@mK: the predicate with member K's θ). A type whose ensemble is ⊥ lists "
                 "none: its one rule fails every window alike.")


def _doc_closed_loop(doc: _Doc, cl: dict) -> None:
    doc.heading("Closed loop on real scenes (non-reactive)")
    if "absent" in cl:
        doc.para(f"Absent: {cl['absent']}.")
        return
    scorers = [s for s in CLOSED_LOOP_SCORERS if any(s in r for r in cl["rows"].values())]
    n = cl.get("per_type_scenarios") or {}
    doc.table(["type", "scenarios", *(CLOSED_LOOP_SCORERS[s] for s in scorers)],
              [[typ, cl["scenarios"] if typ == "all" else n.get(typ),
                *(_iv(r.get(s)) for s in scorers)] for typ, r in cl["rows"].items()])
    d = cl.get("sln_minus_er")
    doc.para(
        f"nuPlan's closed-loop score (CLS-NR: the other agents replay their logs) on held-out "
        f"real scenes, from {cl['file']}: mean with its bootstrap interval in brackets where "
        "the file has one; 'expert (log)' scores the logged human drive."
        + (f" SLN − ER over all: {_iv(d, signed=True)}"
           + (f", {d['verdict']}." if d.get("verdict") else ".") if d else ""))
