"""Long evaluation runs lose nothing: records stored as each scenario completes, a killed run
resumed with the same inputs ends with the records of an uninterrupted one, a scenario whose log
is broken is reported and skipped, and a committed scenario list is evaluated exactly."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from tiny_eval import tiny_eval_config

from evaluation import stage
from evaluation.scenarios import ScenarioListError, pick_scenarios, read_list, write_list

RUN_TIME_FIELDS = ("wall_s", "timing_s")


def _records(out: Path) -> list[dict]:
    rs = json.loads((out / "reports" / "eval_scenarios.json").read_text())
    return [{k: v for k, v in r.items() if k not in RUN_TIME_FIELDS} for r in rs]


@pytest.fixture(scope="module")
def uninterrupted(synth_dir: Path, etl_small: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("whole")
    stage.run(tiny_eval_config(synth_dir, etl_small, out), progress=False)
    return out


def test_a_killed_run_resumes_where_it_stopped(synth_dir, etl_small, uninterrupted, tmp_path,
                                              monkeypatch) -> None:
    cfg = tiny_eval_config(synth_dir, etl_small, tmp_path)
    real = stage.run_scenario
    calls = []

    def dies_on_the_third(job):
        calls.append(job[1]["scenario_id"])
        if len(calls) == 3:
            raise KeyboardInterrupt  # the run is killed while its third scenario runs
        return real(job)

    monkeypatch.setattr(stage, "run_scenario", dies_on_the_third)
    with pytest.raises(KeyboardInterrupt):
        stage.run(cfg, progress=False)
    stored = list((tmp_path / "reports" / "records").glob("*/*.json"))
    assert len(stored) == 2 and not (tmp_path / "metrics" / "eval.json").exists()

    resumed = []
    monkeypatch.setattr(stage, "run_scenario", lambda job: resumed.append(job) or real(job))
    summary = stage.run(cfg, progress=False)
    total = len(json.loads((uninterrupted / "reports" / "eval_scenarios.json").read_text())) // 3
    assert len(resumed) == total - 2  # the two finished scenarios are not run again
    assert summary["run"]["resumed"] == 2
    assert _records(tmp_path) == _records(uninterrupted)
    whole = json.loads((uninterrupted / "reports" / "eval_summary.json").read_text())
    for key in ("headline", "per_type", "differences", "strictly_best"):
        assert summary[key] == whole[key], key


def test_a_scenario_whose_log_is_broken_is_reported_and_skipped(synth_dir, etl_small,
                                                                uninterrupted, tmp_path) -> None:
    logs = tmp_path / "logs"
    shutil.copytree(synth_dir / "logs", logs)
    cfg = tiny_eval_config(synth_dir, etl_small, tmp_path, **{"paths.logs": str(logs)})
    picked = pick_scenarios(cfg, cfg.path("predicates"), logs)
    write_list(tmp_path / "list.json", cfg, picked, "test")
    broken = picked["log_name"][0]
    (logs / f"{broken}.db").write_bytes(b"not a database")
    cfg = tiny_eval_config(synth_dir, etl_small, tmp_path, **{"paths.logs": str(logs),
                                                    "evaluation.scenario_list":
                                                    str(tmp_path / "list.json")})
    summary = stage.run(cfg, progress=False)
    lost = set(picked.filter(picked["log_name"] == broken)["scenario_id"])
    assert set(summary["run"]["skipped"]) == lost
    assert all(broken in why or "database" in why for why in summary["run"]["skipped"].values())
    kept = {r["scenario_id"] for r in _records(tmp_path)}
    assert kept == set(picked["scenario_id"]) - lost and kept
    assert [r for r in _records(uninterrupted) if r["scenario_id"] in kept] == _records(tmp_path)


def test_a_committed_list_is_evaluated_exactly(synth_dir, etl_small, uninterrupted,
                                               tmp_path) -> None:
    cfg = tiny_eval_config(synth_dir, etl_small, tmp_path)
    picked = pick_scenarios(cfg, cfg.path("predicates"), cfg.path("logs"))
    path = write_list(tmp_path / "list.json", cfg, picked, "test")
    assert read_list(path, cfg).sort("scenario_id").equals(picked.sort("scenario_id"))
    listed = tiny_eval_config(synth_dir, etl_small, tmp_path,
                              **{"evaluation.scenario_list": str(path)})
    stage.run(listed, progress=False)
    assert _records(tmp_path) == _records(uninterrupted)


def test_a_list_for_other_scenario_lengths_is_refused(synth_dir, etl_small, tmp_path) -> None:
    cfg = tiny_eval_config(synth_dir, etl_small, tmp_path)
    path = write_list(tmp_path / "list.json", cfg,
                      pick_scenarios(cfg, cfg.path("predicates"), cfg.path("logs")), "test")
    longer = tiny_eval_config(synth_dir, etl_small, tmp_path, **{"evaluation.scenario_s": 15.0})
    with pytest.raises(ScenarioListError, match=r"list\.json: scenario_s 3\.0, but the "
                                                r"configuration runs 15\.0"):
        read_list(path, longer)
    (tmp_path / "bad.json").write_text('{"version": 1, "scenario_s": 3.0, "hz": 20.0, '
                                       '"window_steps": 80, "scenarios": [{"scenario_id": "a"}]}')
    with pytest.raises(ScenarioListError, match=r"bad\.json: scenarios\[0\] misses"):
        read_list(tmp_path / "bad.json", cfg)


def test_scenarios_of_one_log_never_overlap(synth_dir, etl_small, tmp_path) -> None:
    cfg = tiny_eval_config(synth_dir, etl_small, tmp_path, **{"evaluation.scenarios_per_type": 50})
    picked = pick_scenarios(cfg, cfg.path("predicates"), cfg.path("logs"))
    need = int(cfg.evaluation.scenario_s * cfg.etl.hz) + cfg.etl.window_steps
    for (_, _log), g in picked.group_by(["scenario_type", "log_name"]):
        starts = sorted(g["start_frame"].to_list())
        assert all(b - a >= need for a, b in zip(starts, starts[1:], strict=False))
