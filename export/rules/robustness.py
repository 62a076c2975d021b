"""Hard (crisp) robustness at t = 0 of formulas, literals and rules: ∧ / G = min, ∨ / F = max,
¬x = −x, vectorised over N windows. The scorer runtime evaluates rules.json with it
(docs/architecture.md §5), without torch."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from export.rules.formula import (
    Formula,
    Literal,
    _deep,
    _node_key,
    _temporal,
    atom_name,
    negate,
    pred,
)


def _suffix(x: np.ndarray, op: str) -> np.ndarray:
    """G (min) / F (max) over t' ≥ t along the last axis."""
    acc = np.minimum if op == "G" else np.maximum
    return acc.accumulate(x[..., ::-1], axis=-1)[..., ::-1]


def _chain_key(node: Formula) -> tuple[str, ...] | None:
    ops: list[str] = []
    while node["op"] in ("G", "F"):
        ops.append(node["op"])
        node = node["args"][0]
    return (*ops, _node_key(node)) if node["op"] == "pred" else None


def _eval(
    node: Formula, values: Mapping[str, np.ndarray], memo: dict, now: bool = False
) -> np.ndarray:
    """Robustness of ``node`` at every step ([..., T]), or with ``now`` at t = 0 only ([...]):
    ∧ / ∨ / ¬ outside any temporal operator need nothing else, so they run on [N] instead of
    [N, T] (an ensemble's tree has ~30,000 of them)."""
    op = node["op"]
    if op in ("pred", "G", "F"):
        key = _chain_key(node)
        if now:  # G / F at t = 0: min / max over all steps, exactly the suffix's first value
            at0 = None if key is None else ("t=0", *key)
            if at0 is not None and at0 in memo:
                return memo[at0]
            if op == "pred":
                out = _eval(node, values, memo)[..., 0]
            else:
                inner = _eval(node["args"][0], values, memo)
                out = inner.min(-1) if op == "G" else inner.max(-1)
            if at0 is not None:
                memo[at0] = out
            return out
        if key is not None and key in memo:
            return memo[key]
        if op == "pred":
            name = _node_key(node)
            if name not in values:
                # plain values: one θ for every member's atom (docs/architecture.md §5)
                name = node["name"]
            if name not in values:
                raise KeyError(
                    f"robustness: no values for predicate {name!r} (given: {sorted(values)})"
                )
            out = values[name]
        else:
            out = _suffix(_eval(node["args"][0], values, memo), op)
        if key is not None:
            memo[key] = out
        return out
    if op == "not":
        return -_eval(node["args"][0], values, memo, now)
    if op in ("and", "or"):
        args = node["args"]
        if not args:  # empty ∧ = ⊤, empty ∨ = ⊥
            shape = next(iter(values.values())).shape if values else (1,)
            return np.full(shape[:-1] if now else shape, np.inf if op == "and" else -np.inf)
        reduce = np.minimum if op == "and" else np.maximum
        out = _eval(args[0], values, memo, now)
        for a in args[1:]:
            out = reduce(out, _eval(a, values, memo, now))
        return out
    raise ValueError(f"formula node with unknown op {op!r} (expected pred, not, G, F, and, or)")


def robustness(formula: Formula, values: Mapping[str, Any]) -> float | np.ndarray:
    """Hard (crisp) robustness at t = 0: ∧ / G = min, ∨ / F = max, ¬x = −x; G and F over
    t' ≥ t. ``values``: predicate name → array [T] (returns a float) or [N, T] (returns [N]).
    An ensemble's atom ``P@mK`` reads ``values["P@mK"]`` (member K's θ, `member_values`), and
    ``values["P"]`` where that is not given (one θ for all members: exact only if they agree)."""
    vals = {k: np.asarray(v) for k, v in values.items()}
    with _deep():
        out = np.asarray(_eval(formula, vals, {}, now=True))
    return float(out) if out.ndim == 0 else out


def member_values(predicate_values: Any, names: Sequence[str]) -> dict[str, np.ndarray]:
    """``values`` for `robustness` from each member's predicate values [N, M, T, P]: every
    ``name@m<k>`` (member k's θ) and the plain ``name`` (member 0's: a plain atom is one whose
    θ all members share)."""
    x = np.asarray(predicate_values)
    if x.ndim != 4 or x.shape[-1] != len(names):
        raise ValueError(
            f"member_values: predicate values of shape {x.shape}, expected "
            f"[N, M, T, {len(names)}] (P = len(names))"
        )
    out = {n: x[:, 0, :, i] for i, n in enumerate(names)}
    for m in range(x.shape[1]):
        out.update({atom_name(n, m): x[:, m, :, i] for i, n in enumerate(names)})
    return out


def evaluate_all(formula: Formula, predicate_values: Any, names: Sequence[str]) -> np.ndarray:
    """Robustness of ``formula`` on each of N windows: predicate_values [N, T, P] (one set of
    θ) or [N, M, T, P] (each member's θ, as the ensemble's formula needs) → [N]."""
    x = np.asarray(predicate_values)
    if x.ndim == 4 and x.shape[-1] == len(names):
        return np.asarray(robustness(formula, member_values(x, names)))
    if x.ndim != 3 or x.shape[-1] != len(names):
        raise ValueError(
            f"evaluate_all: predicate values of shape {x.shape}, expected "
            f"[N, T, {len(names)}] or [N, M, T, {len(names)}] (P = len(names))"
        )
    return np.asarray(robustness(formula, {n: x[..., i] for i, n in enumerate(names)}))


def literal_formula(lit: Literal) -> Formula:
    node = pred(lit["predicate"], lit.get("member"))
    for op in reversed(lit["temporal"]):  # temporal lists outer operator first
        node = _temporal(op, node)
    return negate(node) if lit["negated"] else node


def cnf_formula(clauses: Sequence[Sequence[Literal]]) -> Formula:
    """A CNF (list of clauses of literals) as a formula tree: ∧ of ∨ of literals."""
    return {
        "op": "and",
        "args": [{"op": "or", "args": [literal_formula(x) for x in c]} for c in clauses],
    }


def rule_formula(rule: Mapping[str, Any]) -> Formula:
    """``if → then`` as its clause ¬if₁ ∨ … ∨ then₁ ∨ …"""
    return {
        "op": "or",
        "args": [negate(literal_formula(x)) for x in rule["if"]]
        + [literal_formula(x) for x in rule["then"]],
    }


def rule_robustness(rule: Mapping[str, Any], values: Mapping[str, Any]) -> float | np.ndarray:
    """Robustness of one rule (< 0: violated); ``values`` as for `robustness`."""
    return robustness(rule_formula(rule), values)
