"""`flora evaluate` and `flora report` end to end on the session's tiny synthetic logs, with the
expert-rules scorer (no trained model needed) and 3 s scenarios."""

from __future__ import annotations

import json
from pathlib import Path

from tiny_eval import tiny_eval_config

from evaluation import report, stage

ROOT = Path(__file__).resolve().parents[2]


def test_evaluate_then_report(synth_dir: Path, etl_small: Path, tmp_path: Path) -> None:
    cfg = tiny_eval_config(synth_dir, etl_small, tmp_path)
    summary = stage.run(cfg, progress=False)  # the full summary, as in eval_summary.json
    saved = json.loads((tmp_path / "reports" / "eval_summary.json").read_text())
    assert saved == json.loads(json.dumps(summary))
    metrics = json.loads((tmp_path / "metrics" / "eval.json").read_text())
    assert set(metrics) == {"scenarios", "headline", "differences", "per_type", "run"}
    assert metrics["run"] == summary["run"] and summary["run"]["wall_s"] > 0
    assert metrics["headline"]["cls_nr"]["er"] == {
        k: summary["headline"]["cls_nr"]["er"][k] for k in ("mean", "low", "high")}
    records = json.loads((tmp_path / "reports" / "eval_scenarios.json").read_text())
    scenarios = {r["scenario_id"] for r in records}
    assert len(scenarios) == sum(e["scenarios"] for e in summary["per_type"].values()) >= 3
    # per scenario: the logged expert, and ER in both modes
    assert len(records) == 3 * len(scenarios)
    for r in records:
        assert 0.0 <= r["score"] <= 1.0
    experts = [r["score"] for r in records if r["scorer"] == "expert"]
    assert min(experts) > 0.5  # the expert driver scores well on its own log
    for mode in ("cls_nr", "cls_r"):
        er = summary["headline"][mode]["er"]
        assert er["n"] == len(scenarios) and 0.0 <= er["low"] <= er["mean"] <= er["high"] <= 1.0
    assert summary["speed"]["x_realtime_per_core"]["er"] > 0
    paths = report.run(cfg)
    md = (tmp_path / "reports" / "report.md").read_text()
    assert "Table II" in md and "| all |" in md
    er = summary["headline"]["cls_nr"]["er"]  # a score with its interval
    assert f"{er['mean']:.3f} [{er['low']:.3f}, {er['high']:.3f}]".replace("-", "−") in md
    # the score's parts per scorer and mode: ER in both modes and the logged expert
    part = md[md.index("## Where the scores differ"):]
    assert "| ER | CLS-NR |" in part and "| ER | CLS-R |" in part and "| expert | log |" in part
    assert all(p.exists() for p in paths)
    assert "<table>" in (tmp_path / "reports" / "report.html").read_text()


def test_report_links_images_relative_to_its_folder(tmp_path: Path) -> None:
    """The Markdown report links the training curves (under models/, outside reports/) and the
    figures (inside it) by relative paths: an absolute path of the machine that wrote the
    report broke its images once the repository moved (it did, `/work/…/curves.png`)."""
    reports, models = tmp_path / "reports", tmp_path / "models" / "stopping"
    (reports / "figures").mkdir(parents=True)
    models.mkdir(parents=True)
    png = b"\x89PNG\r\n\x1a\n"  # the bytes are only base64-embedded, never decoded
    (models / "curves.png").write_bytes(png)
    (reports / "figures" / "bev.png").write_bytes(png)
    doc = report._Doc("t")
    doc.image(models / "curves.png", reports, "curves")
    doc.image(reports / "figures" / "bev.png", reports, "bev")
    links = [line[line.index("(") + 1:-1] for line in doc.md if line.startswith("![")]
    assert links == ["../models/stopping/curves.png", "figures/bev.png"]
    assert all((reports / link).resolve().read_bytes() == png for link in links)
