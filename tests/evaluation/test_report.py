"""`flora report`'s tables and plots from a summary of hand-made records: Table II with
intervals, the paired differences with verdicts, the strictly-best shares, the ablations per
scorer as tables and plots."""

from __future__ import annotations

from pathlib import Path

import pytest
from eval_records import TYPES, config, make_records

from evaluation import report
from evaluation.summary import run_info, write_outputs

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture()
def written(tmp_path: Path):
    cfg = config(tmp_path)
    summary = write_outputs(cfg, make_records(cfg), run_info(3.0))
    return cfg, summary, tmp_path / "reports"


def _section(md: str, heading: str) -> str:
    part = md[md.index(f"## {heading}"):]
    return part[:part.find("\n## ", 3)]


def test_intervals_are_written_mean_low_high() -> None:
    assert report._iv({"mean": 0.8167, "low": 0.70431, "high": 0.8919, "n": 18}) == (
        "0.817 [0.704, 0.892]")
    assert report._iv({"mean": -0.109, "low": -0.216, "high": 0.033}, signed=True) == (
        "−0.109 [−0.216, +0.033]")
    assert report._iv({"mean": 0.5, "low": None, "high": None, "n": 1}) == "0.500"
    assert report._iv({"mean": None, "low": None, "high": None, "n": 0}) == "–"
    assert report._iv(None) == "–"


def test_the_report_reads_the_summary_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="eval_summary.json"):
        report.run(config(tmp_path))


def test_report_tables_and_plots(written) -> None:
    cfg, summary, reports = written
    paths = report.run(cfg)
    assert all(p.exists() for p in paths)
    md = (reports / "report.md").read_text()

    table = _section(md, "Table II")
    h = summary["headline"]
    all_row = next(line for line in table.splitlines() if line.startswith("| all |"))
    assert report._iv(h["cls_nr"]["sln"]) in all_row and report._iv(h["expert"]) in all_row
    assert "SLN − ER on CLS-NR: −0.050" in table and "worse" in table

    diffs = _section(md, "Paired differences against ER and NC")
    assert "| mode | type | scenarios | SLN − ER | crisp − ER | NC − ER | SLN − NC |" in diffs
    d = summary["differences"]["cls_r"]["stopping"]["sln-nc"]
    row = next(line for line in diffs.splitlines() if line.startswith("| CLS-R | stopping | 6 |"))
    assert row.endswith(f"| {report._iv(d, signed=True)} better |")
    assert diffs.count("| CLS-NR |") == 1 + len(TYPES)

    best = _section(md, "Share of scenarios where each scorer is strictly best")
    assert "| mode | type | scenarios | SLN | SLN crisp | ER | NC | tie |" in best
    assert "| CLS-NR | all | 12 | 0.000 [0.000, 0.000] | 0.000 [0.000, 0.000] | " \
           "1.000 [1.000, 1.000] |" in best

    abl = _section(md, "Ablations (non-reactive)")
    assert "SLN, ER on 6 test scenarios (3–3 per type)" in abl
    assert "| proposals per re-plan | SLN | SLN − default | ER | ER − default |" in abl
    assert "| 15 | " in abl and "+0.000 [+0.000, +0.000] cannot tell" in abl
    at = next(line for line in abl.splitlines() if line.startswith("| at |"))
    assert at.count("worse") == 2
    for name in ("num_proposals", "replan_hz", "proposer"):
        png = reports / "figures" / f"ablation_{name}.png"
        assert png.read_bytes().startswith(PNG)
        assert f"](figures/ablation_{name}.png)" in abl
    page = (reports / "report.html").read_text()
    assert page.count("data:image/png;base64,") >= 3
    # the sections that were there before still are
    for heading in ("Where the scores differ", "Simulation speed", "Learned θ (Table I)",
                    "Training curves"):
        assert f"## {heading}" in md


def test_ablation_plots_need_no_interval(tmp_path: Path) -> None:
    """One scenario per value (no interval): lines and bars without bands or error bars."""
    one = {"mean": 0.7, "low": None, "high": None, "n": 1}
    a = {"num_proposals": {"sln": {"3": one, "15": one}}, "replan_hz": {},
         "proposer": {"sln": {"pdm": one}, "er": {"at": one}}}
    out = report._ablation_plots(a, ["sln", "er"], tmp_path)
    assert [p.name for p, _ in out] == ["ablation_num_proposals.png", "ablation_proposer.png"]
    assert all(p.read_bytes().startswith(PNG) for p, _ in out)
