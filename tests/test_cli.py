"""The CLI: every command has --help; batch commands report bad input and go on."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline.cli import app

runner = CliRunner()
COMMANDS = [[], ["synth"], ["etl"], ["negatives"], ["train"], ["export"], ["compare"], ["ablate"],
            ["score"], ["rules"], ["rules", "show"], ["logs"], ["logs", "info"], ["import"],
            ["real-report"]]


@pytest.mark.parametrize("cmd", COMMANDS, ids=lambda c: " ".join(c) or "flora")
def test_every_command_has_help(cmd: list[str]) -> None:
    res = runner.invoke(app, [*cmd, "--help"])
    assert res.exit_code == 0 and "Usage" in res.output


def test_logs_info_batch_skips_a_bad_log_and_reports_it(synth_dir: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.db"
    bad.write_text("not a database")
    good = sorted((synth_dir / "logs").glob("*.db"))[:2]
    res = runner.invoke(app, ["logs", "info", str(bad), *map(str, good), "--json"])
    assert res.exit_code == 1  # something failed …
    out = res.stdout
    infos = json.loads(out[out.index("["):])  # … but the good logs were still summarised
    assert [Path(i["file"]).name for i in infos] == [g.name for g in good]
    assert "bad.db" in res.stderr and "not an SQLite database" in res.stderr
    assert "2 log(s) read, 1 skipped" in res.stderr


def test_config_errors_are_clear(tmp_path: Path) -> None:
    res = runner.invoke(app, ["synth", "--set", "synth.logs=-3", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "synth.logs" in res.stderr
    res = runner.invoke(app, ["synth", "--set", "nonsense", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "KEY=VALUE" in res.stderr


def test_export_of_a_model_dir_keeps_its_metrics_out_of_the_pipeline(tmp_path: Path) -> None:
    """`flora export --model-dir D` writes scorer.onnx, rules.json and its metrics into D; the
    pipeline's metrics (paths.metrics, what DVC tracks) stay untouched."""
    import torch

    from common.config import load_config
    from training.checkpoint import save_checkpoint
    from training.train import build_model

    root = Path(__file__).resolve().parents[1]
    names = ["InDrivable", "SafeTTC", "LeadClose"]
    cfg = load_config(root / "params.yaml", {"training.members": 2})
    torch.manual_seed(0)
    model_dir = tmp_path / "mine"
    save_checkpoint(model_dir / "ensemble.pt", build_model(cfg, names), cfg, "stopping", names,
                    None)
    pipeline_metrics = tmp_path / "pipeline_metrics"
    res = runner.invoke(app, [
        "export", "--scenario-type", "stopping", "--model-dir", str(model_dir), "--no-track",
        "--set", "training.members=2", "--set", f"paths.metrics={pipeline_metrics}",
        "--set", f"paths.predicates={tmp_path / 'no_windows'}"])
    assert res.exit_code == 0, res.output
    assert (model_dir / "scorer.onnx").exists() and (model_dir / "rules.json").exists()
    written = json.loads((model_dir / "export" / "stopping.json").read_text())
    assert written["onnx_max_abs_diff"] <= 1e-5
    assert not pipeline_metrics.exists()


def test_import_names_a_bad_source_or_folder(tmp_path: Path) -> None:
    res = runner.invoke(app, ["import", "waymo", str(tmp_path)])
    assert res.exit_code == 2 and "unknown source" in res.output
    res = runner.invoke(app, ["import", "all", str(tmp_path)])
    assert res.exit_code == 2 and "without SRC" in res.output
    res = runner.invoke(app, ["import", "commonroad", str(tmp_path / "missing"),
                              "--out", str(tmp_path / "out")])
    text = " ".join(res.output.split())  # the console wraps a long tmp path anywhere
    assert res.exit_code == 2 and "missing" in text and "no such file" in text
