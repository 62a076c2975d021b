"""The packages form layers in the order of the data, and every import points down:

    common (ground floor: config, tracking, allocator, atomic writes, the process pool, errors)
    → etl.nuplan (nuPlan I/O) → etl.tags (scenario-tag detectors, shared)
    → etl.scenarios, etl.synth, etl.real (windows; the synthetic generator; recorded-data import)
    → features → training → export → evaluation → pipeline (the CLI) → benchmarks

Inside `features` and `evaluation` the modules keep an order of their own (below). A module
may import its own layer and the layers under it, never one above (docs/architecture.md §2)."""

from __future__ import annotations

import pytest
from code_graph import imports_of, module_file, project_modules

# lowest first; a module's layer is that of the longest prefix naming it
LAYERS = [
    ["common"],
    ["etl.nuplan"],
    ["etl.tags"],
    ["etl.scenarios", "etl.synth", "etl.real"],
    ["features.catalogue"],
    ["features.geometry"],
    ["features.signals", "features.predicates", "features.tensors"],
    ["features.scenes", "features.perturbations"],
    ["features.etl"],
    ["features.negatives"],
    ["training"],
    ["export"],
    ["evaluation.metrics", "evaluation.planning", "evaluation.statistics"],
    ["evaluation.baselines", "evaluation.runs", "evaluation.scenarios", "evaluation.records"],
    ["evaluation.scorers", "evaluation.summary", "evaluation.windows"],
    ["evaluation.table1"],
    ["evaluation.stage"],
    ["evaluation.report", "evaluation.real_data", "evaluation.ranking"],
    ["pipeline"],
    ["benchmarks"],
]
_PACKAGE_FACES = {"etl", "features", "evaluation"}  # docstring-only packages above their parts


def layer_of(module: str) -> int:
    best, rank = -1, None
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best:
                best, rank = len(p), i
    if rank is None:
        raise AssertionError(f"{module}: in no layer of tests/test_layers.py (add it there)")
    return rank


MODULES = [m for m in project_modules() if m not in _PACKAGE_FACES]


def test_every_module_has_a_layer() -> None:
    for m in MODULES:
        layer_of(m)


@pytest.mark.parametrize("module", MODULES)
def test_imports_point_down(module: str) -> None:
    up = sorted(m for m in imports_of(module) if m not in _PACKAGE_FACES
                and layer_of(m) > layer_of(module))
    assert not up, f"{module_file(module)} imports {up} from a layer above its own"


def test_the_ground_floor_imports_no_other_project_package() -> None:
    for m in MODULES:
        if m.split(".")[0] == "common":
            assert {i.split(".")[0] for i in imports_of(m)} <= {"common"}, m


def test_no_import_cycles() -> None:
    """No two modules import each other, directly or through others (Tarjan's SCCs)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in imports_of(v):
            if w in _PACKAGE_FACES:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for m in MODULES:
        if m not in index:
            visit(m)
    assert not cycles, f"import cycles: {cycles}"


def test_pipeline_holds_only_the_cli() -> None:
    assert {m for m in MODULES if m.startswith("pipeline")} == {
        "pipeline", "pipeline.__main__", "pipeline.cli"}
