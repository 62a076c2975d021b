"""Formula trees as JSON-ready dicts (the form rules.json stores), their constructors, and
`_deep`: the trees nest deeper than Python's default recursion limit allows."""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Iterator, Sequence
from typing import Any

Formula = dict[str, Any]  # {"op": "and"|"or"|"not"|"G"|"F", "args": [...]} | {"op": "pred", ...}
Literal = dict[str, Any]  # {"predicate": str, "temporal": [...], "negated": bool[, "member": int]}


@contextlib.contextmanager
def _deep(limit: int = 20_000) -> Iterator[None]:
    """Allow deep recursion (a chain aggregation of mixed gates nests up to C(P, 2) levels)."""
    old = sys.getrecursionlimit()
    if old < limit:
        sys.setrecursionlimit(limit)
    try:
        yield
    finally:
        sys.setrecursionlimit(old)


def pred(name: str, member: int | None = None) -> Formula:
    """A predicate node; ``member``: whose θ it reads (ensemble formulas, where θ differ)."""
    return {"op": "pred", "name": name} if member is None else {
        "op": "pred", "name": name, "member": int(member)}


def atom_name(name: str, member: int | None = None) -> str:
    """The key of a predicate's values in `robustness`'s ``values``: ``name``, or
    ``name@m<member>`` for a member's own θ (see `member_values`)."""
    return name if member is None else f"{name}@m{member}"


def _node_key(node: Formula) -> str:
    return atom_name(node["name"], node.get("member"))


def negate(x: Formula) -> Formula:
    """¬x (¬¬x = x exactly: −(−x) = x)."""
    return x["args"][0] if x["op"] == "not" else {"op": "not", "args": [x]}


def _temporal(op: str, x: Formula) -> Formula:
    return {"op": op, "args": [x]}


def _is_literal(x: Formula) -> bool:
    while x["op"] in ("not", "G", "F"):
        x = x["args"][0]
    return x["op"] == "pred"


def _nary(op: str, args: Sequence[Formula]) -> Formula:
    """``op`` of ``args``, flattening nested ``op`` nodes and repeated literal arguments
    (exact: min and max are associative, commutative and idempotent)."""
    flat: list[Formula] = []
    seen: set[str] = set()
    for a in args:
        for b in a["args"] if a["op"] == op else [a]:
            if _is_literal(b):
                key = json.dumps(b, sort_keys=True)
                if key in seen:
                    continue
                seen.add(key)
            flat.append(b)
    return flat[0] if len(flat) == 1 else {"op": op, "args": flat}
