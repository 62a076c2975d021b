"""The CLI: every command has --help; batch commands report bad input and go on."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline.cli import app

runner = CliRunner()
COMMANDS = [[], ["synth"], ["etl"], ["negatives"], ["train"], ["export"], ["compare"], ["ablate"],
            ["score"], ["rules"], ["rules", "show"], ["logs"], ["logs", "info"]]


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
