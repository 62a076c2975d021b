"""The repo's import graph, read from the source (``ast``, nothing imported): which project
modules each module imports, anywhere in its body (lazy imports inside functions too).
`test_dvc.py` checks the stages' deps with it, `test_layers.py` the direction of imports."""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("common", "etl", "features", "training", "export", "evaluation", "pipeline",
            "benchmarks")


def module_file(module: str) -> Path | None:
    """``etl.nuplan.db`` → etl/nuplan/db.py (or the package's __init__.py); None if absent."""
    for p in (ROOT / f"{module.replace('.', '/')}.py",
              ROOT / module.replace(".", "/") / "__init__.py"):
        if p.exists():
            return p
    return None


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def project_modules() -> list[str]:
    """Every module of the project's packages (tests excluded)."""
    return sorted(module_name(p) for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


@cache
def imports_of(module: str) -> frozenset[str]:
    """The project modules ``module`` imports (``from pkg import mod`` counts as ``pkg.mod``)."""
    path = module_file(module)
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            if node.level:
                raise AssertionError(f"{path}: relative import; the project imports absolutely")
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names)
    return frozenset(m for m in found if m.split(".")[0] in PACKAGES and module_file(m))


def is_face(path: Path) -> bool:
    """A package's ``__init__.py`` that holds only a docstring: no code a stage runs."""
    body = ast.parse(path.read_text()).body
    return path.name == "__init__.py" and all(
        isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant) for n in body
    )


def code_of(entry: str) -> set[str]:
    """Repo-relative paths of every module ``entry`` imports, transitively (itself included),
    less the packages' docstring-only __init__ files."""
    seen, todo = set(), [entry]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo.extend(imports_of(m))
    paths = {module_file(m) for m in seen}
    return {str(p.relative_to(ROOT)) for p in paths if not is_face(p)}
