"""dvc.yaml lists, for every stage, the repo's code the stage runs: a change to a module the
stage imports (at any depth, lazily inside a function too) re-runs it; a dep it does not
import is stale. Without this, an edit of e.g. `features/tensors.py` (read by `train`) left
`train` "unchanged" with outputs of the old code."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"etl", "features", "training", "export", "evaluation", "pipeline"}
# what each stage's command runs (`python -m pipeline <stage>` → pipeline/cli.py → this module)
ENTRY = {
    "synth": "etl.synth",
    "etl": "features.tensors",
    "negatives": "features.negatives",
    "train": "training.train",
    "export": "export.stage",
    "critic": "evaluation.critic",
    "evaluate": "evaluation.stage",
    "report": "evaluation.report",
}
# imported everywhere and not code whose change alters an output: the config is tracked
# through each stage's `params`, the tracking module only talks to MLflow, errors.py holds
# exception classes (messages)
NOT_DEPS = {"pipeline/config.py", "pipeline/tracking.py", "etl/errors.py"}


def _file(module: str) -> Path | None:
    for p in (ROOT / f"{module.replace('.', '/')}.py",
              ROOT / module.replace(".", "/") / "__init__.py"):
        if p.exists():
            return p
    return None


def _imports(path: Path) -> set[str]:
    """The repo modules ``path`` imports anywhere in its body (functions included)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names)  # `from pkg import mod`
    return {m for m in found if m.split(".")[0] in PACKAGES and _file(m)}


def code_of(entry: str) -> set[str]:
    """Repo-relative paths of every module ``entry`` imports, transitively."""
    seen, todo = set(), [entry]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo.extend(_imports(_file(m)))
    paths = {str(_file(m).relative_to(ROOT)) for m in seen}
    return {p for p in paths if not p.endswith("__init__.py")} - NOT_DEPS


def _declared(stage: dict) -> set[str]:
    body = stage.get("do", stage)
    return {d if isinstance(d, str) else next(iter(d)) for d in body["deps"]}


STAGES = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]


def test_every_stage_has_an_entry_module() -> None:
    assert set(STAGES) == set(ENTRY)


@pytest.mark.parametrize("stage", sorted(ENTRY))
def test_stage_deps_are_exactly_the_code_it_imports(stage: str) -> None:
    declared = {d for d in _declared(STAGES[stage]) if d.endswith(".py")}
    code = code_of(ENTRY[stage])
    missing, stale = sorted(code - declared), sorted(declared - code)
    assert not missing, f"dvc.yaml stage {stage!r} misses deps {missing}"
    assert not stale, f"dvc.yaml stage {stage!r} lists stale deps {stale}"


def test_the_critic_does_not_depend_on_the_sln_code() -> None:
    """Retraining a critic moves NC's scores a little (not bit-reproducible on 2 threads), so
    SLN edits must not retrain them: the shared pieces live in modules of their own
    (`export.graph`, `training.auroc`)."""
    code = code_of("evaluation.critic")
    assert not code & {"export/onnx.py", "training/sln.py", "training/train.py"}
