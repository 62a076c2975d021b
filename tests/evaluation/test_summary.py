"""evaluation.summary on hand-made records: the means and intervals, the paired differences
and their verdicts, the strictly-best shares, the ablations per scorer, the small metrics file
and the three files the stage writes."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
from eval_records import TYPES, config, make_records, record

from evaluation.summary import PAIRS, metrics_of, pair_key, run_info, summarise, write_outputs


@pytest.fixture()
def cfg(tmp_path: Path):
    return config(tmp_path)


def _default(records: list[dict], scorer: str, mode: str) -> list[float]:
    return [r["score"] for r in records
            if (r["scorer"], r["mode"], r["variant"]) == (scorer, mode, "default")]


def test_headline_and_per_type_means_with_intervals(cfg) -> None:
    records = make_records(cfg)
    s = summarise(cfg, records)
    assert s["scenarios"] == 12
    for mode, key in (("non_reactive", "cls_nr"), ("reactive", "cls_r")):
        for scorer in ("sln", "crisp", "er", "nc"):
            e = s["headline"][key][scorer]
            assert e["mean"] == pytest.approx(np.mean(_default(records, scorer, mode)))
            assert e["n"] == 12 and e["low"] < e["mean"] < e["high"]
    assert s["headline"]["expert"] == {"mean": 1.0, "low": 1.0, "high": 1.0, "n": 12}
    assert list(s["per_type"]) == list(TYPES)
    for typ in TYPES:
        t = s["per_type"][typ]
        assert t["scenarios"] == 6 and t["complexity"] is None  # no rules.json here
        assert t["cls_nr"]["er"]["n"] == 6
        assert t["cls_nr"]["er"]["mean"] == pytest.approx(0.6 + 0.05 * 2.5)
    assert s["intervals"] == {"method": "percentile bootstrap over scenarios", "level": 0.95,
                              "resamples": 500, "seed": cfg.evaluation.seed}


def test_paired_differences_and_verdicts(cfg) -> None:
    s = summarise(cfg, make_records(cfg))
    for key in ("cls_nr", "cls_r"):
        by_group = s["differences"][key]
        assert list(by_group) == ["all", *TYPES]
        assert set(by_group["all"]) == {pair_key(a, b) for a, b in PAIRS}
        d = by_group["all"]
        assert d["sln-er"]["mean"] == pytest.approx(-0.05)
        assert d["sln-er"]["high"] < 0 and d["sln-er"]["verdict"] == "worse"
        assert d["nc-er"]["verdict"] == "worse" and d["crisp-er"]["verdict"] == "worse"
        assert d["sln-nc"]["mean"] == pytest.approx(0.15) and d["sln-nc"]["verdict"] == "better"
        assert all(x["n"] == 12 and x["dropped"] == 0 for x in d.values())
        assert by_group["following"]["sln-er"]["n"] == 6


def test_strictly_best_shares(cfg) -> None:
    s = summarise(cfg, make_records(cfg))
    b = s["strictly_best"]["cls_nr"]["all"]
    assert b["n"] == 12 and b["shares"]["er"]["mean"] == 1.0 and b["tie"]["mean"] == 0.0
    assert {k: e["mean"] for k, e in b["shares"].items()} == {
        "sln": 0.0, "crisp": 0.0, "er": 1.0, "nc": 0.0}
    assert list(s["strictly_best"]["cls_r"]) == ["all", *TYPES]


def test_ablations_per_scorer_with_intervals(cfg) -> None:
    s = summarise(cfg, make_records(cfg))
    a = s["ablations"]
    assert a["scenarios"] == 6 and a["scenarios_per_type"] == {t: 3 for t in TYPES}
    assert a["scorers"] == ["sln", "er"]
    assert set(a["num_proposals"]) == {"sln", "er"}
    assert set(a["num_proposals"]["sln"]) == {"3", "5", "10", "15", "20", "30"}
    assert set(a["replan_hz"]["er"]) == {"20", "10", "5"} and set(a["proposer"]["sln"]) == {
        "pdm", "at"}
    three = a["num_proposals"]["sln"]["3"]
    assert three["n"] == 6 and three["low"] <= three["mean"] <= three["high"]
    assert three["mean"] == pytest.approx(0.6 + 0.05 - 0.05 - 0.06)
    # the default configuration's own value: exactly 0 against it; the AT proposer worse
    vs = a["vs_default"]
    assert {k: vs["num_proposals"]["er"]["15"][k] for k in ("mean", "low", "high", "n")} == {
        "mean": 0.0, "low": 0.0, "high": 0.0, "n": 6}
    assert vs["proposer"]["sln"]["at"]["verdict"] == "worse"
    assert vs["proposer"]["sln"]["at"]["mean"] == pytest.approx(-0.3)


def test_a_scorer_not_evaluated_has_no_differences(cfg) -> None:
    records = [r for r in make_records(cfg) if r["scorer"] != "nc"]
    s = summarise(cfg, records)
    assert set(s["differences"]["cls_nr"]["all"]) == {"sln-er", "crisp-er"}
    assert set(s["headline"]["cls_nr"]) == {"sln", "crisp", "er"}
    only_er = summarise(cfg, [r for r in records if r["scorer"] in ("er", "expert")])
    assert only_er["differences"]["cls_nr"]["all"] == {} and only_er["strictly_best"] == {}


def test_one_scenario_per_type_gives_no_interval(cfg) -> None:
    s = summarise(cfg, make_records(cfg, per_type=1, ablate=0))
    t = s["per_type"]["following"]
    assert t["cls_nr"]["sln"]["low"] is None and t["cls_nr"]["sln"]["mean"] is not None
    assert s["differences"]["cls_nr"]["following"]["sln-er"]["verdict"] == "cannot tell"
    assert s["headline"]["cls_nr"]["sln"]["n"] == 2 and s["ablations"]["scenarios"] == 0


def test_a_duplicate_record_is_reported_and_the_first_kept(cfg, caplog) -> None:
    records = make_records(cfg)
    first = next(r for r in records if r["scorer"] == "sln" and r["mode"] == "non_reactive")
    dup = record(first["scenario_id"], first["scenario_type"], "sln", "non_reactive",
                 "default", 0.0)
    with caplog.at_level(logging.WARNING, logger="evaluation.summary"):
        s = summarise(cfg, [*records, dup])
    assert "a second sln/non_reactive/default record" in caplog.text
    assert s["headline"]["cls_nr"]["sln"] == summarise(cfg, records)["headline"]["cls_nr"]["sln"]


def test_the_summary_is_deterministic(cfg) -> None:
    records = make_records(cfg)
    assert summarise(cfg, records) == summarise(cfg, list(reversed(records)))


def test_metrics_keep_only_the_figures_compared_across_experiments(cfg) -> None:
    s = {**summarise(cfg, make_records(cfg)), "run": run_info(1.0)}
    m = metrics_of(s)
    assert set(m) == {"scenarios", "headline", "differences", "per_type"}
    assert set(m["headline"]) == {"cls_nr", "cls_r", "expert"}
    assert m["headline"]["cls_nr"]["sln"] == {
        k: s["headline"]["cls_nr"]["sln"][k] for k in ("mean", "low", "high")}
    assert set(m["headline"]["expert"]) == {"mean", "low", "high"}
    assert set(m["differences"]) == {"cls_nr", "cls_r"}
    assert set(m["differences"]["cls_r"]) == {"sln-er", "crisp-er", "nc-er", "sln-nc"}
    assert set(m["differences"]["cls_r"]["sln-er"]) == {"mean", "low", "high"}
    assert m["per_type"]["stopping"]["cls_r"]["nc"] == s["per_type"]["stopping"]["cls_r"]["nc"][
        "mean"]


def test_write_outputs_writes_the_three_files(cfg, tmp_path: Path) -> None:
    records = make_records(cfg)
    info = run_info(12.5)
    assert set(info) == {"started", "host", "wall_s"} and info["wall_s"] == 12.5
    summary = write_outputs(cfg, records, info)
    read = lambda p: json.loads((tmp_path / p).read_text())  # noqa: E731
    assert read("reports/eval_summary.json") == json.loads(json.dumps(summary))
    assert summary["run"] == info
    assert read("metrics/eval.json") == json.loads(json.dumps({**metrics_of(summary),
                                                                "run": info}))
    assert read("reports/eval_scenarios.json") == records
    assert not list(tmp_path.rglob("*.tmp"))
