"""`flora report`: the evaluation as one HTML page and one Markdown file (docs/method.md §6).

Sections: Table II (per type: rule complexity, CLS-NR and CLS-R of every scorer and the logged
expert, each a mean with its bootstrap interval), the paired differences against ER and NC with
their verdicts, the share of scenarios each scorer is strictly best on, where the scores
differ, the ablations per scorer (proposal count, re-planning rate, proposer; tables and plots),
simulation speed, the learned θ (the catalogue's initial value and range next to ours: the
paper's Table I values are not part of this project's inputs), training curves, and bird's-eye
plots of one evaluated scenario per type at its first re-plan: every candidate, the one the SLN
picks, and the rules the others violate. The same tables feed both files; they come from
reports/eval_summary.json (evaluation.summary) and reports/eval_scenarios.json.
"""

from __future__ import annotations

import base64
import html
import json
import logging
import os
from pathlib import Path

import numpy as np

from common.config import FloraConfig

logger = logging.getLogger(__name__)

SCORER_LABELS = {"sln": "SLN", "crisp": "SLN crisp", "er": "ER", "nc": "NC", "expert": "expert"}
PAIR_LABELS = {"sln-er": "SLN − ER", "crisp-er": "crisp − ER", "nc-er": "NC − ER",
               "sln-nc": "SLN − NC"}
MODE_LABELS = {"cls_nr": "CLS-NR", "cls_r": "CLS-R"}


def _iv(e: dict | None, signed: bool = False) -> str:
    """A mean and its interval, ``0.817 [0.704, 0.892]``; the mean alone where there is no
    interval (one scenario), "–" where there is no mean."""
    if not e or e.get("mean") is None:
        return "–"
    f = "+.3f" if signed else ".3f"
    text = f"{e['mean']:{f}}".replace("-", "−")
    if e.get("low") is None or e.get("high") is None:
        return text
    return text + f" [{e['low']:{f}}, {e['high']:{f}}]".replace("-", "−")


def _fmt(v: object, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


class _Doc:
    """Builds the Markdown and the HTML side by side."""

    def __init__(self, title: str) -> None:
        self.md: list[str] = [f"# {title}", ""]
        self.html: list[str] = [f"<h1>{html.escape(title)}</h1>"]

    def heading(self, text: str) -> None:
        self.md += [f"## {text}", ""]
        self.html.append(f"<h2>{html.escape(text)}</h2>")

    def para(self, text: str) -> None:
        self.md += [text, ""]
        self.html.append(f"<p>{html.escape(text)}</p>")

    def table(self, header: list[str], rows: list[list[object]]) -> None:
        cells = [[_fmt(c) for c in r] for r in rows]
        self.md.append("| " + " | ".join(header) + " |")
        self.md.append("|" + "|".join("---" for _ in header) + "|")
        self.md += ["| " + " | ".join(r) + " |" for r in cells]
        self.md.append("")
        head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>"
                       for r in cells)
        self.html.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")

    def image(self, path: Path, rel_to: Path, caption: str) -> None:
        """The Markdown links the image relative to ``rel_to`` (the report's folder), with
        ``..`` where it lies elsewhere (the training curves under models/), so the report
        still shows it after the repository moves; the HTML embeds it."""
        rel = Path(os.path.relpath(path.resolve(), rel_to.resolve()))
        self.md += [f"![{caption}]({rel.as_posix()})", ""]
        data = base64.b64encode(path.read_bytes()).decode()
        self.html.append(f'<figure><img src="data:image/png;base64,{data}" '
                         f'alt="{html.escape(caption)}"><figcaption>{html.escape(caption)}'
                         "</figcaption></figure>")

    def render_html(self) -> str:
        style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;}"
                 "table{border-collapse:collapse;margin:1em 0;}td,th{border:1px solid #ccc;"
                 "padding:3px 8px;text-align:right;}th{background:#eee;}img{max-width:100%;}")
        return (f"<!doctype html><html><head><meta charset='utf-8'><style>{style}</style>"
                "<title>FLoRA-pipeline report</title></head><body>" + "\n".join(self.html)
                + "</body></html>")


def _read_json(path: Path) -> dict | list | None:
    return json.loads(path.read_text()) if path.exists() else None


def run(cfg: FloraConfig) -> list[Path]:
    """Write <reports>/report.md, report.html and figures/; returns their paths."""
    from common.atomic import write_atomic

    reports = cfg.path("reports")
    figures = reports / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    summary = _read_json(reports / "eval_summary.json")
    if summary is None:
        raise FileNotFoundError(f"{reports / 'eval_summary.json'}: run `flora evaluate` first")
    records = _read_json(reports / "eval_scenarios.json") or []
    doc = _Doc("FLoRA-pipeline: learned scoring rules vs expert rules and a neural critic")
    _table_ii(doc, cfg, summary)
    _differences(doc, summary)
    _strictly_best(doc, summary)
    _breakdown(doc, records)
    _ablations(doc, summary, reports, figures)
    _speed(doc, summary)
    _thetas(doc, cfg)
    _curves(doc, cfg, reports)
    for path, caption in _bird_eye_plots(cfg, records, figures):
        doc.image(path, reports, caption)
    md, page = reports / "report.md", reports / "report.html"
    write_atomic(md, lambda p: Path(p).write_text("\n".join(doc.md)))
    write_atomic(page, lambda p: Path(p).write_text(doc.render_html()))
    return [page, md]


def _table_ii(doc: _Doc, cfg: FloraConfig, summary: dict) -> None:
    doc.heading("Table II: rule complexity and closed-loop scores per scenario type")
    h = summary["headline"]
    scorers = sorted(h["cls_nr"], key=lambda s: list(SCORER_LABELS).index(s))
    header = ["type", "scenarios", "#cond", "#action", "#rules", "trivial", "⊥", "⊥ members",
              "member #rules (median)"]
    header += [f"{SCORER_LABELS[s]} {m}" for m in ("CLS-NR", "CLS-R") for s in scorers]
    header.append("expert (log)")
    rows = []
    for typ, e in summary["per_type"].items():
        c = e.get("complexity") or {}
        bottom = bool(c.get("contradiction"))  # the ensemble's "⊤ → ⊥" is not a rule set
        rows.append([typ, e["scenarios"]]
                    + ([None] * 3 if bottom else
                       [c.get("conditions"), c.get("actions"), c.get("rules")])
                    + [c.get("trivial"), c.get("contradiction"), c.get("bottom_members"),
                       c.get("member_rules_median")]
                    + [_iv(e[m].get(s)) for m in ("cls_nr", "cls_r") for s in scorers]
                    + [_iv(e["expert"])])
    rows.append(["all", summary["scenarios"]]
                + [None] * 7 + [_iv(h[m].get(s)) for m in ("cls_nr", "cls_r") for s in scorers]
                + [_iv(h["expert"])])
    doc.table(header, rows)
    means = {m: {s: e["mean"] for s, e in h[m].items()} for m in ("cls_nr", "cls_r")}
    best = {m: max(((v, s) for s, v in means[m].items() if v is not None),
                   default=(None, None)) for m in ("cls_nr", "cls_r")}
    d = summary.get("differences", {}).get("cls_nr", {}).get("all", {}).get("sln-er")
    verdict = (f"SLN − ER on CLS-NR: {_iv(d, signed=True)}, {d['verdict']}" if d else
               "SLN vs ER: not both evaluated")
    iv = summary.get("intervals", {})
    doc.para(
        f"{verdict}. Best CLS-NR mean: "
        f"{SCORER_LABELS.get(best['cls_nr'][1], '–')} {_fmt(best['cls_nr'][0])}; best CLS-R: "
        f"{SCORER_LABELS.get(best['cls_r'][1], '–')} {_fmt(best['cls_r'][0])}. Scores are "
        "nuPlan's closed-loop score (multipliers × weighted mean), averaged over the test "
        f"scenarios of each type ({cfg.evaluation.scenario_s:g} s each), with their "
        f"{_fmt(iv.get('level', 0.95) * 100, 0)} % intervals in brackets "
        f"({iv.get('method', 'bootstrap')}, {iv.get('resamples')} resamples; none where a type "
        "has one scenario). "
        "'#rules' is empty "
        "where the ensemble's CNF was capped or the ensemble is trivial (⊤) or contradictory "
        "(⊥: members force some atom, read with the same θ, to opposite values, listed in "
        "rules.json under member_conflicts, or members are ⊥ themselves; the crisp scorer then "
        "rejects every candidate). The ensemble's rules read each predicate with a member's "
        "own θ, written P@mK where members' θ differ (one θ-monotone predicate's atoms imply "
        "each other, so only the tightest of them stays); 'member #rules' is the median over "
        "the rule sets of the members that are not ⊥ themselves, '⊥ members' how many are.")


# the score's parts, in nuPlan's order, and two plain numbers that explain progress
BREAKDOWN = (
    ("no_ego_at_fault_collisions", "no at-fault collision"),
    ("drivable_area_compliance", "drivable area"),
    ("driving_direction_compliance", "driving direction"),
    ("ego_is_making_progress", "making progress"),
    ("ego_progress_along_expert_route", "progress ratio"),
    ("time_to_collision_within_bound", "TTC ok"),
    ("speed_limit_compliance", "speed limit"),
    ("ego_is_comfortable", "comfortable"),
    ("mean_speed_mps", "mean speed m/s"),
    ("ego_progress_m", "progress m"),
)
MODES = {"non_reactive": "CLS-NR", "reactive": "CLS-R", "log": "log"}


def _breakdown(doc: _Doc, records: list[dict]) -> None:
    """Where the scores differ: the mean of every part of nuPlan's score per scorer and mode
    (default variant), and the parts where SLN trails ER, largest effect on the score first."""
    from evaluation.metrics import CLS_MULTIPLIERS, CLS_WEIGHTS

    groups: dict[tuple[str, str], list[dict]] = {}
    for r in records:
        if r.get("variant") == "default" and r.get("mode") in MODES:
            groups.setdefault((r["scorer"], r["mode"]), []).append(r)
    if not groups:
        return
    doc.heading("Where the scores differ")
    means = {g: {k: float(np.mean([r[k] for r in rs if k in r])) if any(k in r for r in rs)
                 else None for k, _ in (("score", ""), *BREAKDOWN)}
             for g, rs in groups.items()}
    order = sorted(groups, key=lambda g: (list(MODES).index(g[1]),
                                          list(SCORER_LABELS).index(g[0])
                                          if g[0] in SCORER_LABELS else 99))
    doc.table(["scorer", "mode", "scenarios", "score"] + [label for _, label in BREAKDOWN],
              [[SCORER_LABELS.get(g[0], g[0]), MODES[g[1]], len(groups[g]), means[g]["score"]]
               + [means[g][k] for k, _ in BREAKDOWN] for g in order])
    text = ("Means over the test scenarios (1 = every scenario passes; the progress ratio is "
            "the ego's progress over the expert's, capped at 1). A multiplier (collision, "
            "drivable area, direction, making progress) scales the whole score; the weighted "
            f"parts enter with weights {', '.join(f'{w:g}' for w in CLS_WEIGHTS.values())} "
            f"of {sum(CLS_WEIGHTS.values()):g}.")
    for mode in ("non_reactive", "reactive"):
        sln, er = means.get(("sln", mode)), means.get(("er", mode))
        if sln is None or er is None:
            continue
        # first-order effect on the mean score of each part's gap: a multiplier's gap times
        # ER's weighted mean, a weighted part's gap times its weight share
        weighted = sum(w * er[k] for k, w in CLS_WEIGHTS.items()) / sum(CLS_WEIGHTS.values())
        effect = {k: (er[k] - sln[k]) * (weighted if k in CLS_MULTIPLIERS else
                                         CLS_WEIGHTS[k] / sum(CLS_WEIGHTS.values()))
                  for k in (*CLS_MULTIPLIERS, *CLS_WEIGHTS)}
        label = dict(BREAKDOWN)
        gaps = [f"{label[k]} {_fmt(sln[k])} vs {_fmt(er[k])} (≈ {_fmt(e)} of the score)"
                for k, e in sorted(effect.items(), key=lambda kv: -kv[1]) if e > 1e-9]
        text += (f" {MODES[mode]}: SLN {_fmt(sln['score'])} vs ER {_fmt(er['score'])}; "
                 + (f"SLN trails on {'; '.join(gaps)}" if gaps else "SLN trails ER on no part")
                 + f"; mean speed {_fmt(sln['mean_speed_mps'], 1)} vs "
                 f"{_fmt(er['mean_speed_mps'], 1)} m/s.")
    doc.para(text)


def _scorer_order(names) -> list[str]:
    return sorted(names, key=lambda s: list(SCORER_LABELS).index(s) if s in SCORER_LABELS else 99)


def _differences(doc: _Doc, summary: dict) -> None:
    """The paired differences (SLN − ER, crisp − ER, NC − ER, SLN − NC) per mode and type."""
    diffs = summary.get("differences") or {}
    pairs = [p for p in PAIR_LABELS
             if any(p in by_group.get("all", {}) for by_group in diffs.values())]
    if not pairs:
        return
    doc.heading("Paired differences against ER and NC")
    rows = []
    for mode, by_group in diffs.items():
        for group, by_pair in by_group.items():
            n = max((d["n"] for d in by_pair.values()), default=0)
            rows.append([MODE_LABELS.get(mode, mode), group, n]
                        + [f"{_iv(by_pair[p], signed=True)} {by_pair[p]['verdict']}"
                           if p in by_pair else "–" for p in pairs])
    doc.table(["mode", "type", "scenarios", *(PAIR_LABELS[p] for p in pairs)], rows)
    doc.para("Each cell: the mean over the scenarios both scorers ran of the difference of "
             "their closed-loop scores, its interval (the scenarios resampled, the same ones "
             "on both sides), and the verdict: 'better' where the whole interval lies above 0, "
             "'worse' where it lies below, else 'cannot tell' (always so for one scenario). "
             "The percentile bootstrap runs short on few scenarios: at 2 its interval is the "
             "range of the two differences, which holds the true mean about half the time, so "
             "a type's verdict needs about 10 scenarios or more to be read as one.")


def _strictly_best(doc: _Doc, summary: dict) -> None:
    best = summary.get("strictly_best") or {}
    if not best:
        return
    doc.heading("Share of scenarios where each scorer is strictly best")
    scorers = _scorer_order({s for by_group in best.values() for b in by_group.values()
                             for s in b["shares"]})
    rows = [[MODE_LABELS.get(mode, mode), group, b["n"]]
            + [_iv(b["shares"].get(s)) for s in scorers] + [_iv(b["tie"])]
            for mode, by_group in best.items() for group, b in by_group.items()]
    doc.table(["mode", "type", "scenarios", *(SCORER_LABELS.get(s, s) for s in scorers),
               "tie"], rows)
    doc.para("A scorer is strictly best on a scenario where its score is higher than every "
             "other scorer's; where the highest score is shared (often: two scorers that drive "
             "the same trajectory score the same), nobody is, and the scenario counts as a "
             "tie. Over the scenarios every scorer ran; the shares and the ties add up to 1.")


ABLATION_AXES = (("num_proposals", "proposals per re-plan"),
                 ("replan_hz", "re-planning rate (Hz)"), ("proposer", "proposer"),
                 ("tie_break", "tie-break among scores within evaluation.tie_tol (random: "
                               "the rules only; progress, first: a planner's rule)"))


def _ablations(doc: _Doc, summary: dict, reports: Path, figures: Path) -> None:
    a = summary.get("ablations", {})
    scorers = _scorer_order(a.get("scorers", []))
    doc.heading("Ablations (non-reactive)")
    per_type = a.get("scenarios_per_type") or {}
    fewest = min(per_type.values(), default=0)
    doc.para(f"{', '.join(SCORER_LABELS.get(s, s) for s in scorers) or 'No scorer'} on "
             f"{a.get('scenarios', 0)} test scenarios ({fewest}–{max(per_type.values(), default=0)}"
             " per type), each value with its interval and its paired difference against the "
             "default configuration on the same scenarios."
             + (" Fewer than 10 scenarios of some type: read the intervals as rough."
                if per_type and fewest < 10 else ""))
    vs = a.get("vs_default", {})
    for axis, label in ABLATION_AXES:
        if axis not in a:
            continue
        by_scorer = a[axis]
        values = sorted({v for s in scorers for v in by_scorer.get(s, {})}, key=_order)
        header = [label]
        for s in scorers:
            header += [SCORER_LABELS.get(s, s), f"{SCORER_LABELS.get(s, s)} − default"]
        rows = []
        for v in values:
            row: list[object] = [v]
            for s in scorers:
                d = vs.get(axis, {}).get(s, {}).get(v)
                row += [_iv(by_scorer.get(s, {}).get(v)),
                        f"{_iv(d, signed=True)} {d['verdict']}" if d else "–"]
            rows.append(row)
        doc.table(header, rows)
    for path, caption in _ablation_plots(a, scorers, figures):
        doc.image(path, reports, caption)


def _ablation_plots(a: dict, scorers: list[str], figures: Path) -> list[tuple[Path, str]]:
    """Score against #proposals and against the re-planning rate (one line per scorer, its
    interval as a band), and the proposers as grouped bars with the intervals as error bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = []
    for axis, label in ABLATION_AXES[:2]:
        if not a.get(axis):
            continue
        fig, ax = plt.subplots(figsize=(6, 4))
        for s in scorers:
            pts = sorted(((float(v), e) for v, e in a[axis].get(s, {}).items()
                          if e.get("mean") is not None), key=lambda p: p[0])
            if not pts:
                continue
            xs = [x for x, _ in pts]
            line, = ax.plot(xs, [e["mean"] for _, e in pts], marker="o",
                            label=SCORER_LABELS.get(s, s))
            band = [(x, e) for x, e in pts if e.get("low") is not None]
            if band:
                ax.fill_between([x for x, _ in band], [e["low"] for _, e in band],
                                [e["high"] for _, e in band], color=line.get_color(), alpha=0.2)
        ax.set_xlabel(label)
        ax.set_ylabel("CLS-NR")
        ax.set_xticks(sorted({float(v) for s in scorers for v in a[axis].get(s, {})}))
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        path = figures / f"ablation_{axis}.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        out.append((path, f"CLS-NR against the {label}: mean over the ablation scenarios, "
                          "its interval shaded"))
    if a.get("proposer"):
        values = sorted({v for s in scorers for v in a["proposer"].get(s, {})}, key=_order)
        fig, ax = plt.subplots(figsize=(6, 4))
        width = 0.8 / max(len(scorers), 1)
        for j, s in enumerate(scorers):
            es = [a["proposer"].get(s, {}).get(v) or {} for v in values]
            xs = [i + (j - (len(scorers) - 1) / 2) * width for i in range(len(values))]
            means = [e.get("mean") if e.get("mean") is not None else np.nan for e in es]
            err = [[e["mean"] - e["low"] if e.get("low") is not None else 0.0 for e in es],
                   [e["high"] - e["mean"] if e.get("high") is not None else 0.0 for e in es]]
            ax.bar(xs, means, width, yerr=err, capsize=3, label=SCORER_LABELS.get(s, s))
        ax.set_xticks(range(len(values)), values)
        ax.set_xlabel("proposer")
        ax.set_ylabel("CLS-NR")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3, axis="y")
        path = figures / "ablation_proposer.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        out.append((path, "CLS-NR per proposer: mean over the ablation scenarios, its interval "
                          "as error bars"))
    return out


def _order(key: str) -> tuple[int, float | str]:
    """Numbers in numeric order, then names."""
    try:
        return 0, float(key)
    except ValueError:
        return 1, key


def _speed(doc: _Doc, summary: dict) -> None:
    s = summary.get("speed", {})
    doc.heading("Simulation speed")
    doc.table(["scorer", "× real time per core"],
              [[SCORER_LABELS.get(k, k), v] for k, v in s.get("x_realtime_per_core", {}).items()])
    split = s.get("split_s", {})
    total = sum(split.values()) or 1.0
    doc.table(["part", "seconds", "share"], [[k, v, v / total] for k, v in split.items()])


def _thetas(doc: _Doc, cfg: FloraConfig) -> None:
    doc.heading("Learned θ (Table I)")
    doc.para("The paper's Table I values are not part of this project's inputs; the catalogue's "
             "initial value and range (features/predicates, docs/method.md §2) stand next to "
             "the learned value: mean over the 10 members, per scenario type.")
    per_type: dict[str, dict[str, float]] = {}
    meta: dict[str, tuple] = {}
    for typ in cfg.scenarios.types:
        rules = _read_json(cfg.path("models") / typ / "rules.json")
        if not rules:
            continue
        for p in rules["predicates"]:
            for t in p["thetas"]:
                key = f"{p['name']}.{t['name']}"
                meta[key] = (t["unit"], t["init"], t["range"])
                per_type.setdefault(typ, {})[key] = float(np.mean(t["value"]))
    types = list(per_type)
    rows = [[k, meta[k][0], meta[k][1], f"[{_fmt(meta[k][2][0], 2)}, {_fmt(meta[k][2][1], 2)}]"]
            + [per_type[t].get(k) for t in types] for k in sorted(meta)]
    doc.table(["θ", "unit", "init", "range", *types], rows)
    _thetas_against_the_generator(doc, cfg, per_type)


def _thetas_against_the_generator(doc: _Doc, cfg: FloraConfig,
                                  learned: dict[str, dict[str, float]]) -> None:
    """The θ whose truth the synthetic generator knows, beside its experts' range and the
    quantiles of the demonstrations' train windows (`evaluation.table1`)."""
    from evaluation import table1

    values, limits = table1.demonstration_values(cfg.path("predicates"), list(learned))
    if not values:
        doc.para(f"No train windows under {cfg.path('predicates').name}: the comparison with "
                 "the generator's experts is in the default pipeline's report.")
        return
    found = table1.rows(learned, values, limits)
    doc.heading("Learned θ against the synthetic experts (where the truth is known)")
    doc.para("The generator's range: what `etl.synth.actors.sample_driver` draws for the "
             "demonstrator (asked of it, 20,000 draws). Quantiles: of the quantity over the "
             "demonstrations' train windows (≤ 2,000 a type; the 5 % / 1 % tail where the "
             "predicate holds above θ). ✓: the learned θ lies in the generator's range or within "
             f"{table1.AGREE_WITHIN:.0%} of the 95 % (5 %) quantile.")
    types = [t for t in learned if any(t in r["learned"] for r in found)]
    head = ["θ", "the expert's", "generator range", "demonstrations p50 / p90 (p10) / p99 (p1)",
            *types]
    body = []
    for r in found:
        g = r["generator"]
        q = r["quantiles"]
        tail = ("p90", "p99") if r["sense"] == "≤" else ("p10", "p1")
        qs = " / ".join(_fmt(q.get(k), 2) for k in ("p50", *tail)) if q else "–"
        cells = []
        for t in types:
            e = r["learned"].get(t)
            cells.append("–" if e is None
                         else f"{_fmt(e['value'], 2)} {'✓' if e['agrees'] else '✗'}")
        body.append([r["theta"], r["meaning"],
                     "–" if g is None else f"[{_fmt(g[0], 2)}, {_fmt(g[1], 2)}]", qs, *cells])
    doc.table(head, body)
    bad = [(r["theta"], t) for r in found for t, e in r["learned"].items() if not e["agrees"]]
    total = sum(len(r["learned"]) for r in found)
    doc.para(f"{total - len(bad)} of {total} learned values agree."
             + (" SpeedLimit.tolerance cannot: the experts stay 2–12 % below the limit (a "
                "negative tolerance) and the catalogue's θ range starts at 0."
                if any(k == "SpeedLimit.tolerance" for k, _ in bad) else ""))


def _whole(v: float | None) -> int | None:
    return None if v is None else int(round(v))


def _curves(doc: _Doc, cfg: FloraConfig, reports: Path) -> None:
    doc.heading("Training curves")
    rows = []
    for typ in cfg.scenarios.types:
        m = _read_json(cfg.path("models") / typ / "train_report.json") or {}
        c = _read_json(cfg.path("models") / typ / "critic_report.json") or {}
        rows.append([typ, m.get("train_windows"), m.get("epochs"), m.get("epochs_to_converge"),
                     _whole(m.get("train_seconds")), _whole(m.get("windows_per_s")),
                     m.get("val_score"),
                     m.get("auroc"), m.get("trivial_fraction"), c.get("val_auroc")])
    doc.table(["type", "SLN train windows", "SLN epochs", "epochs to converge (best val loss)",
               "train s", "windows/s", "SLN val score", "SLN val AUROC", "trivial members",
               "NC val AUROC"], rows)
    for typ in cfg.scenarios.types:
        png = cfg.path("models") / typ / "curves.png"
        if png.exists():
            doc.image(png, reports, f"{typ}: training curves")


def _bird_eye_plots(cfg: FloraConfig, records: list[dict], figures: Path
                    ) -> list[tuple[Path, str]]:
    """One plot per type: the first evaluated scenario at its first re-plan."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from evaluation.metrics import box_corners
    from evaluation.planning.proposals import pdm_proposals
    from evaluation.scorers import SlnScorer
    from evaluation.stage import load_scenario
    from features.signals import Plans, footprint_corners, signals_for

    out = []
    seen = set()
    for r in records:
        typ = r["scenario_type"]
        if typ in seen or r["scorer"] != "expert":
            continue
        seen.add(typ)
        model_dir = cfg.path("models") / typ
        if not (model_dir / "scorer.onnx").exists():
            continue
        _, scene, ego = load_scenario(cfg.path("logs") / f"{r['log_name']}.db", cfg.path("maps"),
                                      int(r["start_frame"]), cfg.etl.window_steps,
                                      1.0 / cfg.etl.hz)
        m = scene.index.map
        plans, _ = pdm_proposals(scene, ego, scene.route_mask, cfg.evaluation.num_proposals,
                                 cfg.evaluation.proposals.speed_fractions,
                                 cfg.evaluation.proposals.lateral_offsets_m)
        sig = signals_for(scene, plans)
        sln = SlnScorer(model_dir)
        scores = sln.score(sig)
        best = int(np.argmax(scores))
        # the ensemble's rules, and the members' own where the ensemble is ⊥ (explain skips
        # a ⊥ formula): "m3:" marks a member's rule
        bottom = bool(sln.scorer.rules["ensemble"].get("contradiction"))
        violations = sln.scorer.explain(sig, members=bottom)
        fig, ax = plt.subplots(figsize=(7, 7))
        win = 45.0
        _draw_map(ax, m, ego, win)
        a = scene.agents
        seen_now = np.flatnonzero(a.valid[0])
        for c in box_corners(a.x[0, seen_now], a.y[0, seen_now], a.heading[0, seen_now],
                             a.length[seen_now], a.width[seen_now]):  # [4, 2] each
            ax.fill(c[:, 0], c[:, 1], color="tab:orange", alpha=0.6)
        for n in range(plans.shape[0]):
            ax.plot(plans.x[n], plans.y[n], color="tab:green" if n == best else "0.5",
                    lw=2.5 if n == best else 0.8, zorder=3 if n == best else 2)
        ego_c = footprint_corners(Plans(*(np.array([[v]]) for v in (
            ego.x, ego.y, ego.heading, ego.speed, ego.accel))))[0, 0]
        ax.fill(ego_c[:, 0], ego_c[:, 1], color="tab:blue", zorder=4)
        lines = [f"{n}: {scores[n]:.2f} " + ", ".join(
                     (f"m{v.member}: " if v.member >= 0 else "") + v.rule
                     for v in violations[n][:2]) for n in range(len(scores))]
        ax.text(0.01, 0.99, "\n".join(lines), transform=ax.transAxes, va="top", fontsize=6,
                family="monospace", bbox={"facecolor": "white", "alpha": 0.8})
        ax.set_xlim(ego.x - win, ego.x + win)
        ax.set_ylim(ego.y - win, ego.y + win)
        ax.set_aspect("equal")
        ax.set_title(f"{typ}: {r['scenario_id']} (green: SLN's choice)", fontsize=8)
        path = figures / f"bev_{typ}.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        out.append((path, f"{typ}: candidates at the first re-plan, the SLN's choice in green; "
                          "per candidate its score and the violated rules (worst first)"))
    return out


def _draw_map(ax, m, ego, win: float) -> None:
    """Drivable area (grey) and lane baselines within the view."""
    import shapely

    view = shapely.box(ego.x - win, ego.y - win, ego.x + win, ego.y + win)
    clip = shapely.intersection(m.drivable_area.polygon, view)
    for poly in getattr(clip, "geoms", [clip]):
        if poly.is_empty or poly.geom_type != "Polygon":
            continue
        xs, ys = poly.exterior.xy
        ax.fill(xs, ys, color="0.92", zorder=0)
        for ring in poly.interiors:
            xs, ys = ring.xy
            ax.fill(xs, ys, color="white", zorder=0)
    lines = m.node_baseline
    for g in lines[shapely.intersects(lines, view)]:
        xs, ys = g.xy
        ax.plot(xs, ys, color="0.75", lw=0.5, zorder=1)
