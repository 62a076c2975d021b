"""The rules.json document (docs/architecture.md §5): built from a trained ensemble
(`build_rules`), checked against rules.schema.json next to this file (`validate`), written
atomically and read back (`write`, `load`)."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import tempfile
import time
from collections.abc import Mapping, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

from export.rules.cnf import DEFAULT_LIMITS, CNFLimits
from export.rules.extract import _names, _thetas, ensemble_theory, extract, member_atoms
from export.rules.fidelity import fidelity
from export.rules.formula import _deep
from export.rules.ruleset import _kind_lookup, describe, member_conflicts

logger = logging.getLogger(__name__)


SCHEMA_VERSION = 1
SCHEMA_PATH = Path(__file__).with_name("rules.schema.json")


class RulesSchemaError(ValueError):
    """A rules document that does not follow export/rules/rules.schema.json (message: file +
    JSON pointer)."""


def _predicate_entries(
    names: list[str], thetas: dict[str, dict[str, Any]], kind: Any
) -> list[dict[str, Any]]:
    from features.predicates import UnknownPredicateError, get

    entries = []
    for name in names:
        try:
            p = get(name)
            category, formula = p.category, p.formula
        except UnknownPredicateError:
            category = formula = None
        entries.append(
            {
                "name": name,
                "kind": kind(name),
                "category": category,
                "formula": formula,
                "thetas": [
                    {
                        "name": key.partition(".")[2],
                        "unit": spec["unit"],
                        "init": float(spec["init"]),
                        "range": [float(r) for r in spec["range"]],
                        "value": spec["value"],
                    }
                    for key, spec in thetas.items()
                    if key.partition(".")[0] == name
                ],
            }
        )
    return entries


def build_rules(
    model: Any,
    checkpoint_meta: Mapping[str, Any],
    val_signals: Any = None,
    *,
    kinds: Mapping[str, str] | None = None,
    names: Sequence[str] | None = None,
    limits: CNFLimits = DEFAULT_LIMITS,
) -> dict[str, Any]:
    """The rules.json document of a trained ensemble (``checkpoint_meta``: the checkpoint dict
    of `training.checkpoint.load_checkpoint`; ``val_signals`` [N, T, S]: windows for fidelity)."""
    t0 = time.perf_counter()
    names = _names(model, names)
    kind = _kind_lookup(kinds)
    thetas = _thetas(model)
    fid = fidelity(model, val_signals) if val_signals is not None else None
    member_formulas = [extract(model, m, names) for m in range(model.members)]
    qualify = member_atoms(model, names)
    members = []
    for m, f in enumerate(member_formulas):
        entry = {
            "index": m,
            **describe(f, names, kinds, limits),
            "fidelity": fid["members"][m] if fid else None,
            "theta": {k: spec["value"][m] for k, spec in thetas.items()},
        }
        members.append(entry)
    ens_formula = extract(model, None, names)
    ensemble = {
        **describe(ens_formula, names, kinds, limits, ensemble_theory(model, names)),
        "fidelity": fid["ensemble"] if fid else None,
        "theta": {k: spec["value"] for k, spec in thetas.items()},
    }
    if ensemble["contradiction"]:
        ensemble["member_conflicts"] = member_conflicts(
            members, dict(zip(names, qualify, strict=True))
        )
    doc = {
        "schema_version": SCHEMA_VERSION,
        "scenario_type": str(checkpoint_meta.get("scenario_type", "unknown")),
        "training_run_id": checkpoint_meta.get("run_id"),
        "signals": list(checkpoint_meta.get("signals", [])),
        "window_steps": checkpoint_meta.get("window_steps"),
        "hz": checkpoint_meta.get("hz"),
        "network": {
            "members": model.members,
            "temporal_layers": len(model.temporal),
            "aggregation": model.aggregate.mode,
            "hardness": float(model.hardness),
            "crisp_off": float(getattr(model, "crisp_off", 0.0)),
            "crisp_and": float(getattr(model, "crisp_and", 0.5)),
        },
        "limits": {
            "max_clauses": limits.max_clauses,
            "max_literals": limits.max_literals,
            "max_pairs": limits.max_pairs,
            "qm_max_atoms": limits.qm_max_atoms,
        },
        "validation_windows": fid["windows"] if fid else None,
        "predicates": _predicate_entries(names, thetas, kind),
        "members": members,
        "ensemble": ensemble,
    }
    logger.info(
        "rules of %s: %d members (%d capped), %.2f s",
        doc["scenario_type"],
        len(members),
        sum(e["cnf_capped"] for e in members),
        time.perf_counter() - t0,
    )
    return doc


@lru_cache(maxsize=1)
def _validator() -> Any:
    import jsonschema

    schema = json.loads(SCHEMA_PATH.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _pointer(parts: Sequence[Any]) -> str:
    return "/" + "/".join(str(p).replace("~", "~0").replace("/", "~1") for p in parts)


_OPS = ("pred", "not", "G", "F", "and", "or")


def _formula_problem(node: Any) -> tuple[list[Any], str] | None:
    """The first violation of ``$defs/formula`` in a tree (path, message), found iteratively:
    the same rules as the schema, in linear time without recursion limits (a member's tree has
    thousands of nodes; docs/tuning.md, "Formula tree validation"). `validate(...,
    exhaustive=True)` runs the schema itself, and the tests check that both agree."""
    stack: list[tuple[Any, list[Any]]] = [(node, [])]
    while stack:
        x, path = stack.pop()
        if not isinstance(x, dict):
            return path, f"{x!r} is not of type 'object'"
        if "op" not in x:
            return path, "'op' is a required property"
        op = x["op"]
        if op not in _OPS:
            return path + ["op"], f"{op!r} is not one of {list(_OPS)}"
        allowed = ("op", "name", "member") if op == "pred" else ("op", "args")
        extra = [k for k in x if k not in allowed]
        if extra:
            return path, f"Additional properties are not allowed ({', '.join(map(repr, extra))})"
        if op == "pred":
            if "name" not in x:
                return path, "'name' is a required property"
            if not isinstance(x["name"], str) or not x["name"]:
                return path + ["name"], f"{x['name']!r} is not a non-empty string"
            member = x.get("member", 0)
            if isinstance(member, bool) or not isinstance(member, int) or member < 0:
                return path + ["member"], f"{member!r} is not an integer ≥ 0"
            continue
        if "args" not in x:
            return path, "'args' is a required property"
        args = x["args"]
        if not isinstance(args, list):
            return path + ["args"], f"{args!r} is not of type 'array'"
        if op in ("not", "G", "F") and len(args) != 1:
            return path + ["args"], f"{op} takes exactly one argument, got {len(args)}"
        stack.extend((a, [*path, "args", i]) for i, a in reversed(list(enumerate(args))))
    return None


def _schema_problem(doc: Any) -> tuple[list[Any], str, str, int] | None:
    """(path, message, schema path, number of problems) of the deepest jsonschema error."""
    with _deep():
        errors = list(_validator().iter_errors(doc))
    if not errors:
        return None
    leaves, stack = [], list(errors)  # a failed if/then holds its branch's errors: report the
    while stack:  # deepest one (a bad formula node, not the whole tree above it)
        e = stack.pop()
        stack.extend(e.context) if e.context else leaves.append(e)
    depth = max(len(x.absolute_path) for x in leaves)
    deepest = [x for x in reversed(leaves) if len(x.absolute_path) == depth]
    e = deepest[0]
    message = " / ".join(
        dict.fromkeys(x.message for x in deepest if x.absolute_path == e.absolute_path)
    )
    return list(e.absolute_path), message, _pointer(e.absolute_schema_path), len(errors)


def validate(
    doc: Any, source: str | os.PathLike = "<rules document>", exhaustive: bool = False
) -> None:
    """Check ``doc`` against export/rules/rules.schema.json; raise `RulesSchemaError` naming
    ``source`` and the JSON pointer of the problem. The formula trees are checked by
    `_formula_problem` (the schema's ``$defs/formula``, fast) unless ``exhaustive``."""
    stubbed, trees = doc, []
    if not exhaustive and isinstance(doc, dict):
        stub = {"op": "pred", "name": "formula"}
        stubbed = dict(doc)
        if isinstance(doc.get("members"), list):
            stubbed["members"] = list(doc["members"])
            for i, e in enumerate(doc["members"]):
                if isinstance(e, dict) and "formula" in e:
                    stubbed["members"][i] = {**e, "formula": stub}
                    trees.append((["members", i, "formula"], e["formula"]))
        if isinstance(doc.get("ensemble"), dict) and "formula" in doc["ensemble"]:
            stubbed["ensemble"] = {**doc["ensemble"], "formula": stub}
            trees.append((["ensemble", "formula"], doc["ensemble"]["formula"]))
    problem = _schema_problem(stubbed)
    if problem is not None:
        path, message, schema_path, n = problem
        message = message if len(message) <= 300 else message[:300] + "…"
        more = f" (and {n - 1} more problems)" if n > 1 else ""
        raise RulesSchemaError(
            f"{source}: {_pointer(path)}: {message} [schema {schema_path}]{more}"
        )
    for prefix, tree in trees:
        bad = _formula_problem(tree)
        if bad is not None:
            raise RulesSchemaError(
                f"{source}: {_pointer(prefix + bad[0])}: {bad[1]} [schema /$defs/formula]"
            )


def write(path: str | os.PathLike, doc: Mapping[str, Any]) -> Path:
    """Validate ``doc`` and write it to ``path`` atomically (temp file + rename)."""
    path = Path(path)
    validate(doc, path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _deep():
        text = json.dumps(doc, ensure_ascii=False, allow_nan=False, separators=(",", ":")) + "\n"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def load(path: str | os.PathLike) -> dict[str, Any]:
    """Read and validate a rules.json (`RulesSchemaError` with the path and JSON pointer)."""
    path = Path(path)
    try:
        with _deep():
            doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise RulesSchemaError(
            f"{path}: not valid JSON (line {e.lineno}, column {e.colno}): {e.msg}"
        ) from None
    except UnicodeDecodeError as e:
        raise RulesSchemaError(f"{path}: not UTF-8 text ({e})") from None
    validate(doc, path)
    return doc
