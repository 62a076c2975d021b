"""Rules of a trained Scoring Logic Network: crisp formulas, CNF, condition→action rules and
``rules.json`` (DESIGN §6).

    extract(model, member)        the crisp formula tree of a member (member=None: the ensemble)
    robustness(formula, values)   its hard semantics at t = 0 (min / max / −x), vectorised over N
    to_cnf(formula)               tree → simplified CNF (capped; 2-SAT pass; exact QM on ≤ 8 atoms)
    rules_of(cnf, kinds)          clause ¬c1 ∨ … ∨ ¬ck ∨ a1 ∨ … ∨ am  →  c1 ∧ … ∧ ck → a1 ∨ … ∨ am
    build_rules / write / load    the rules.json document, validated against rules.schema.json
    render / show_text            text with the learned θ (`flora rules show`)

Extraction concretises every gate exactly as the network's hard mode does (argmax of the
temporal selections, sign of the negation weights, ∧ when w∧ ≥ w∨), so
``robustness(extract(model, m), values)`` equals ``model.logic(x, hard=True)[m]`` bit for bit.
The two temporal layers compose outside-in: the last layer is the outer operator, evaluated at
t = 0 (layers G then F give ``F G p``); identity layers vanish and ``G G p`` is written ``G p``.

Atoms. A predicate under its temporal operators is one Boolean atom. On a finite window the
temporal classes are ``p`` (x₀), ``G p`` (min), ``F p`` (max) and any mix of G and F, which is the
last step's value (``G F p = F G p = x_{T−1}``): mixed atoms are written ``["G", "F"]``. Between
atoms of one predicate the theory ``G p → p → F p`` and ``G p → G F p → F p`` holds; the CNF
simplifier uses it (and only matters where one predicate appears under several operators, i.e.
in the ensemble). An atom is true when its value is > 0.

Each member has its own θ, so in the ensemble's formula the same predicate name under two
members' different θ is two different propositions (``F TurnLeft`` at θ = 0.1 rad/s and
``G ¬TurnLeft`` at θ = 0.3 rad/s hold together). There a predicate node carries the member whose
θ it reads (``{"op": "pred", "name": …, "member": m}``, written ``TurnLeft@m3``; members with
equal θ share the lowest one's); a predicate whose θ all members share (or that has none) stays
one atom. So the ensemble is ⊥ only where members with the same θ disagree, or a member is ⊥
itself, and ``robustness(extract(model), member_values(x, names))`` equals the hard network's
ensemble score bit for bit (x: each member's predicate values, [N, M, T, P]).
"""

from __future__ import annotations

import contextlib
import functools
import json
import logging
import os
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # torch is needed only to extract rules from a network, not to read them
    import torch

logger = logging.getLogger(__name__)


def _no_grad(fn):
    """torch.no_grad() without importing torch at module import (the scorer runtime reads
    rules.json and evaluates rules without torch)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        import torch

        with torch.no_grad():
            return fn(*args, **kwargs)

    return wrapper


SCHEMA_VERSION = 1
SCHEMA_PATH = Path(__file__).with_name("rules.schema.json")

Formula = dict[str, Any]  # {"op": "and"|"or"|"not"|"G"|"F", "args": [...]} | {"op": "pred", ...}
Literal = dict[str, Any]  # {"predicate": str, "temporal": [...], "negated": bool[, "member": int]}


class RulesSchemaError(ValueError):
    """A rules document that does not follow export/rules.schema.json (message: file + pointer)."""


@dataclass(frozen=True)
class CNFLimits:
    """Caps of the tree → CNF conversion (distributing ∨ over ∧ can grow exponentially).

    ``max_clauses`` / ``max_literals`` bound every intermediate CNF; ``max_pairs`` bounds the
    clause pairs one distribution step may form (the work), so a blow-up stops within ~0.1 s.
    """

    max_clauses: int = 5000
    max_literals: int = 50_000
    max_pairs: int = 200_000
    qm_max_atoms: int = 8  # exact Quine–McCluskey on connected residues of at most this many atoms
    sat_budget: int = 20_000  # DPLL decisions for ⊤/⊥ of a capped formula


DEFAULT_LIMITS = CNFLimits()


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


# ------------------------------------------------------------------------------ formula trees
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


# ------------------------------------------------------------------------------ extraction
def _names(model: Any, names: Sequence[str] | None) -> list[str]:
    if names is None:
        names = getattr(model.predicates, "names", None)
        if names is None:
            raise ValueError("model.predicates has no `names`: pass names=[...], one a predicate")
    names = list(names)
    if len(names) != model.predicates.num_predicates:
        raise ValueError(f"{len(names)} names for {model.predicates.num_predicates} predicates")
    return names


def _aggregate(items: list[Formula], logits: torch.Tensor, mode: str) -> Formula:
    """The formula of `training.sln.Aggregation` over ``items`` (gate logits [n−1, 2], ∧ first)."""
    if len(items) == 1:
        return items[0]
    ops = ["and" if a >= o else "or" for a, o in logits.tolist()]
    if mode == "chain":  # ((c1 ∘ c2) ∘ c3) ∘ …
        z = items[0]
        for i in range(1, len(items)):
            z = _nary(ops[i - 1], [z, items[i]])
        return z
    used, xs = 0, list(items)
    while len(xs) > 1:  # neighbours paired level by level; an odd one passes through
        pairs = len(xs) // 2
        ys = [_nary(ops[used + i], [xs[2 * i], xs[2 * i + 1]]) for i in range(pairs)]
        used += pairs
        xs = ys + xs[2 * pairs :]
    return xs[0]


def ensemble_theory(model: Any, names: Sequence[str]) -> dict[str, dict[int, float]]:
    """Predicate → {member: direction × θ} for the predicates whose value moves monotonically
    with their one θ (``model.predicates.theta_monotone()``) and whose θ differ between
    members: the order in which one member's atom implies another's (`_Atoms`)."""
    monotone = getattr(model.predicates, "theta_monotone", None)
    if monotone is None:
        return {}
    direction, thetas = monotone(), _thetas(model)
    out = {}
    for name, owner in zip(names, member_atoms(model, names), strict=True):
        if name not in direction or owner[0] is None:
            continue
        (key,) = [k for k in thetas if k.partition(".")[0] == name]
        out[name] = {m: direction[name] * thetas[key]["value"][m] for m in sorted(set(owner))}
    return out


def member_atoms(model: Any, names: Sequence[str]) -> list[list[int | None]]:
    """Per predicate, per member: the member whose θ the ensemble's atom of that predicate
    reads (the lowest-indexed member with the same θ values), or None for all members where
    every member has the same θ or the predicate has none (one shared atom)."""
    thetas = _thetas(model)
    out: list[list[int | None]] = []
    for name in names:
        keys = [k for k in thetas if k.partition(".")[0] == name]
        vectors = [tuple(thetas[k]["value"][m] for k in keys) for m in range(model.members)]
        if len(set(vectors)) <= 1:
            out.append([None] * model.members)
            continue
        first: dict[tuple[float, ...], int] = {}
        out.append([first.setdefault(v, m) for m, v in enumerate(vectors)])
    return out


@_no_grad
def _member_formula(
    model: Any, m: int, names: list[str], qualify: list[list[int | None]] | None = None
) -> Formula:
    """Member m's crisp formula; with ``qualify`` (`member_atoms`) its predicate nodes name the
    member whose θ they read, as the ensemble's formula needs."""
    import torch

    atoms = []
    selected = [layer.gate[m].argmax(-1).tolist() for layer in model.temporal]  # [L][P]: G F id
    for i, name in enumerate(names):
        node, last = pred(name, None if qualify is None else qualify[i][m]), None
        for layer_ops in selected:  # first layer innermost, last layer outermost (t = 0)
            op = layer_ops[i]
            if op == 2 or "GF"[op] == last:  # identity; G G = G, F F = F
                continue
            last = "GF"[op]
            node = _temporal(last, node)
        atoms.append(node)
    prop = model.propositional
    sign = torch.sign(prop.neg[m]).tolist()  # [C, 2]
    if any(s == 0 for pair in sign for s in pair):
        logger.warning(
            "member %d: a negation weight is exactly 0 (the input is erased); "
            "the rules read it as un-negated",
            m,
        )
    and_at = getattr(model, "crisp_and", 0.5)  # `PropositionalLayer.reads_and`
    is_and = prop.reads_and(and_at)[m].tolist()
    off = getattr(model, "crisp_off", 0.0)
    if off > 0:  # switched-off inputs of ∨ pairs (`PropositionalLayer.switched_off`)
        off_a, off_b = (v[m].tolist() for v in prop.switched_off(off, and_at))
    else:
        off_a = off_b = [False] * len(is_and)
    clusters = []
    for c, (j, k) in enumerate(zip(prop.j.tolist(), prop.k.tolist(), strict=True)):
        a = negate(atoms[j]) if sign[c][0] < 0 else atoms[j]
        b = negate(atoms[k]) if sign[c][1] < 0 else atoms[k]
        if off_a[c]:  # the pair reads b ∨ ¬b (a tautology: the CNF drops it)
            a = negate(b)
        elif off_b[c]:
            b = negate(a)
        clusters.append(_nary("and" if is_and[c] else "or", [a, b]))
    return _aggregate(clusters, model.aggregate.gate[m], model.aggregate.mode)


@_no_grad
def extract(model: Any, member: int | None = None, names: Sequence[str] | None = None) -> Formula:
    """The crisp formula of member ``member`` of a `ScoringLogicNetwork`, or (``None``) of the
    ensemble: the ensemble aggregation over all member formulas. ``names``: the predicates'
    names (default ``model.predicates.names``)."""
    names = _names(model, names)
    if member is not None:
        if not 0 <= member < model.members:
            raise IndexError(f"member {member}: the model has {model.members} members")
        return _member_formula(model, member, names)
    qualify = member_atoms(model, names)
    members = [_member_formula(model, m, names, qualify) for m in range(model.members)]
    return _aggregate(members, model.ensemble.gate[0], model.ensemble.mode)


# ------------------------------------------------------------------------------ robustness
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
                name = node["name"]  # plain values: one θ for every member's atom (DESIGN §6)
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


# ------------------------------------------------------------------------------ atoms & theory
_CLASS_RANK = {(): 0, ("G",): 1, ("F",): 2, ("G", "F"): 3}
# a ⇒ b between temporal classes of one predicate (value > 0 at t = 0)
_CLASS_IMPLIES = {
    (("G",), ()),
    ((), ("F",)),
    (("G",), ("G", "F")),
    (("G", "F"), ("F",)),
    (("G",), ("F",)),
}


def _canonical(ops: Sequence[str]) -> tuple[str, ...]:
    kinds = set(ops)
    return () if not kinds else (ops[0],) if len(kinds) == 1 else ("G", "F")


def _atom_of(node: Formula) -> tuple[str, int, tuple[str, ...]]:
    """(predicate, member whose θ it reads or −1 for a shared atom, temporal class)."""
    ops: list[str] = []
    while node["op"] in ("G", "F"):
        ops.append(node["op"])
        node = node["args"][0]
    if node["op"] != "pred":
        raise ValueError(
            "CNF: a temporal operator over a compound formula is not an atom "
            "(the network only puts G/F directly on predicates)"
        )
    return node["name"], int(node.get("member", -1)), _canonical(ops)


class _Atoms:
    """Atom table: literal 2i = atom i, 2i + 1 = ¬atom i; atoms sorted by predicate order (the
    model's names, else alphabetical), member, then temporal class, so sorted literals read in
    order.

    ``strength``: predicate → member → rank r, for predicates that rise monotonically with r
    (direction × θ, `ensemble_theory`): where r_i ≤ r_j, p read with member i's θ is ≤ p with
    member j's at every input, so each temporal class of the first implies that of the second.
    """

    def __init__(
        self,
        formula: Formula,
        order: Sequence[str] | None,
        strength: Mapping[str, Mapping[int, float]] | None = None,
    ) -> None:
        keys: set[tuple[str, int, tuple[str, ...]]] = set()
        stack = [formula]
        while stack:
            node = stack.pop()
            if node["op"] in ("pred", "G", "F"):
                keys.add(_atom_of(node))
            else:
                stack.extend(node.get("args", []))
        rank = {n: i for i, n in enumerate(order or ())}
        self.keys = sorted(
            keys, key=lambda k: (rank.get(k[0], len(rank)), k[0], k[1], _CLASS_RANK[k[2]])
        )
        self.index = {k: i for i, k in enumerate(self.keys)}
        # theory: imp[l] = literals of the same predicate (and θ) that l implies (both polarities)
        self.imp: dict[int, set[int]] = {}
        strength = strength or {}

        def below(name: str, mi: int, mj: int) -> bool:  # p with θ_i ≤ p with θ_j everywhere
            if mi == mj:
                return True
            r = strength.get(name)
            return r is not None and mi in r and mj in r and r[mi] <= r[mj]

        for i, (name_i, mi, ci) in enumerate(self.keys):
            for j, (name_j, mj, cj) in enumerate(self.keys):
                if (
                    i != j
                    and name_i == name_j
                    and (ci == cj or (ci, cj) in _CLASS_IMPLIES)
                    and below(name_i, mi, mj)
                ):
                    self.imp.setdefault(2 * i, set()).add(2 * j)  # a ⇒ b
                    self.imp.setdefault(2 * j + 1, set()).add(2 * i + 1)  # ¬b ⇒ ¬a
        self.impby: dict[int, set[int]] = {}
        for a, bs in self.imp.items():
            for b in bs:
                self.impby.setdefault(b, set()).add(a)

    def __len__(self) -> int:
        return len(self.keys)

    def lit(self, node: Formula, negated: bool) -> int:
        return 2 * self.index[_atom_of(node)] + int(negated)

    def literal(self, lit: int) -> Literal:
        name, member, cls = self.keys[lit >> 1]
        out: Literal = {"predicate": name, "temporal": list(cls), "negated": bool(lit & 1)}
        if member >= 0:
            out["member"] = member
        return out


# ------------------------------------------------------------------------------ tree → CNF
Clause = frozenset[int]
BOTTOM: list[Clause] = [frozenset()]  # ⊥: one empty clause; ⊤: no clauses


class CNFCapped(Exception):
    """The CNF would exceed `CNFLimits` (internal: the tree stays the stored form)."""


class _Converter:
    def __init__(self, atoms: _Atoms, limits: CNFLimits) -> None:
        self.atoms, self.limits = atoms, limits
        self.theory = bool(atoms.imp)
        self.presimplify = 4  # clauses of a disjunct from which it is simplified first

    def _reduce(self, c: Clause) -> Clause | None:
        """Modulo the theory: None if c is valid (¬l ⇒ m ∈ c), else c less literals l ⇒ m ∈ c."""
        if not self.theory:
            return c
        drop = set()
        for lit in c:
            if not self.atoms.imp.get(lit ^ 1, set()).isdisjoint(c):
                return None
            if not self.atoms.imp.get(lit, set()).isdisjoint(c):
                drop.add(lit)
        return c - drop if drop else c

    def subsume(self, clauses: Any) -> list[Clause]:
        """Drop duplicate and subsumed clauses (d ⊆ c, modulo the theory)."""
        uniq = sorted(set(clauses), key=lambda c: (len(c), sorted(c)))
        if uniq and not uniq[0]:
            return list(BOTTOM)
        kept: list[Clause] = []
        occ: dict[int, list[Clause]] = {}  # each kept clause indexed by its smallest literal
        for c in uniq:
            cs = c
            if self.theory:  # literals that imply one of c's: a clause of them implies c
                cs = c.union(*(self.atoms.impby.get(x, ()) for x in c))
            if any(d <= cs for x in cs for d in occ.get(x, ())):
                continue
            kept.append(c)
            occ.setdefault(min(c), []).append(c)
        return kept

    def _check(self, clauses: list[Clause]) -> list[Clause]:
        lim = self.limits
        if len(clauses) > lim.max_clauses:
            raise CNFCapped(f"more than {lim.max_clauses} clauses")
        if sum(map(len, clauses)) > lim.max_literals:
            raise CNFCapped(f"more than {lim.max_literals} literals")
        return clauses

    def _product(self, a: list[Clause], b: list[Clause]) -> list[Clause]:
        """(∧ a) ∨ (∧ b) = ∧ {x ∪ y}, without valid clauses."""
        if len(a) * len(b) > self.limits.max_pairs:
            raise CNFCapped(
                f"a distribution step of {len(a)} × {len(b)} clauses "
                f"(> {self.limits.max_pairs} pairs)"
            )
        out: set[Clause] = set()
        for x in a:
            for y in b:
                small, big = (x, y) if len(x) <= len(y) else (y, x)
                if any(lit ^ 1 in big for lit in small):
                    continue
                c = self._reduce(x | y)
                if c is not None:
                    out.add(c)
            if len(out) > self.limits.max_clauses:
                raise CNFCapped(f"more than {self.limits.max_clauses} clauses")
        return self._check(self.subsume(out))

    def clauses(self, node: Formula, negated: bool = False) -> list[Clause]:
        op = node["op"]
        if op == "not":
            return self.clauses(node["args"][0], not negated)
        if op in ("pred", "G", "F"):
            return [frozenset([self.atoms.lit(node, negated)])]
        if op not in ("and", "or"):
            raise ValueError(f"formula node with unknown op {op!r}")
        parts = [self.clauses(a, negated) for a in node["args"]]
        if (op == "and") != negated:  # a conjunction: union
            union = self.subsume(c for p in parts for c in p)
            if len(union) > self.limits.max_clauses:
                # too many (an ensemble's members flatten into one ∧ of ~10 × 780 pair
                # clauses): the 2-SAT pass shrinks them to what they force (~40 unit clauses
                # a member), an equivalent CNF
                union = _two_sat(union, self.atoms, self, _Stats())
            return self._check(union)
        # a disjunction: distribute, smallest parts first; a part of several clauses is first
        # simplified by the 2-SAT pass (a ⊥ part drops out, forced literals shrink the product)
        parts = [
            _two_sat(p, self.atoms, self, _Stats()) if len(p) >= self.presimplify else p
            for p in parts
        ]
        acc = list(BOTTOM)
        for p in sorted(parts, key=len):
            acc = self._product(acc, p)
            if not acc:  # ⊤ absorbs the rest
                break
        return acc


# ------------------------------------------------------------------------------ 2-SAT pass
def _bits(lits: Any) -> int:
    m = 0
    for x in lits:
        m |= 1 << x
    return m


def _closure(n_nodes: int, edges: dict[int, set[int]]) -> tuple[list[int], list[int], list[int]]:
    """SCCs (Tarjan, iterative) and reachability bitsets of an implication graph.

    Returns (comp [node] → SCC id, comp_reach [SCC] → bitset of nodes reachable from it,
    reach [node] → the same per node). SCC ids come out in reverse topological order.
    """
    index = [-1] * n_nodes
    low = [0] * n_nodes
    on = [False] * n_nodes
    comp = [-1] * n_nodes
    stack: list[int] = []
    comps: list[list[int]] = []
    counter = 0
    for root in range(n_nodes):
        if index[root] >= 0:
            continue
        work = [(root, iter(edges.get(root, ())))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on[root] = True
        while work:
            v, it = work[-1]
            pushed = False
            for w in it:
                if index[w] < 0:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on[w] = True
                    work.append((w, iter(edges.get(w, ()))))
                    pushed = True
                    break
                if on[w]:
                    low[v] = min(low[v], index[w])
            if pushed:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                members = []
                while True:
                    w = stack.pop()
                    on[w] = False
                    comp[w] = len(comps)
                    members.append(w)
                    if w == v:
                        break
                comps.append(members)
    comp_reach = [0] * len(comps)
    for cid, members in enumerate(comps):  # sinks first
        r = _bits(members)
        for v in members:
            for w in edges.get(v, ()):
                if comp[w] != cid:
                    r |= comp_reach[comp[w]]
        comp_reach[cid] = r
    return comp, comp_reach, [comp_reach[comp[v]] for v in range(n_nodes)]


@dataclass
class _Stats:
    clauses_in: int = 0
    forced: int = 0
    redundant: int = 0
    strengthened: int = 0
    qm_components: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


def _two_sat(clauses: list[Clause], atoms: _Atoms, conv: _Converter, stats: _Stats) -> list[Clause]:
    """Unit propagation and the implication graph of the 2-literal clauses (+ the theory):
    forced literals, ⊥ (x ≡ ¬x), redundant binary clauses (transitive reduction), and longer
    clauses implied by (or strengthened with) the implications."""
    n_nodes = 2 * len(atoms)
    true: set[int] = set()
    for _ in range(100):
        if clauses == BOTTOM:
            return list(BOTTOM)
        edges: dict[int, set[int]] = {a: set(bs) for a, bs in atoms.imp.items()}
        binary = [c for c in clauses if len(c) == 2]
        for c in binary:
            a, b = sorted(c)
            edges.setdefault(a ^ 1, set()).add(b)
            edges.setdefault(b ^ 1, set()).add(a)
        comp, comp_reach, reach = _closure(n_nodes, edges)
        if any(comp[2 * i] == comp[2 * i + 1] for i in range(len(atoms))):
            return list(BOTTOM)
        forced = {next(iter(c)) for c in clauses if len(c) == 1}
        forced |= {x ^ 1 for x in range(n_nodes) if reach[x] >> (x ^ 1) & 1}  # x ⇒ ¬x
        forced -= true
        if forced:
            mask = 0
            for x in forced:
                mask |= reach[x]
            new = {x for x in range(n_nodes) if mask >> x & 1}
            if any(x ^ 1 in new or x ^ 1 in true for x in new):
                return list(BOTTOM)
            true |= new
            kept = []
            for c in clauses:
                if not c.isdisjoint(true):
                    continue
                c = frozenset(x for x in c if x ^ 1 not in true)
                if not c:
                    return list(BOTTOM)
                kept.append(c)
            clauses = conv.subsume(kept)
            continue
        changed = False
        # longer clauses: drop if (l1 ∨ l2) ⊆ c is implied (¬l1 ⇒ l2); drop l1 if l1 ⇒ l2 ∈ c
        out: list[Clause] = []
        for c in clauses:
            if len(c) <= 2:
                out.append(c)
                continue
            m = _bits(c)
            if any(reach[x ^ 1] & (m & ~(1 << x)) for x in c):
                stats.redundant += 1
                changed = True
                continue
            keep = set(c)
            for x in sorted(c):
                if reach[x] & _bits(keep - {x}):
                    keep.discard(x)
            if len(keep) < len(c):
                stats.strengthened += 1
                changed = True
            out.append(frozenset(keep))
        if changed:
            clauses = conv.subsume(out)
            continue
        # binary clauses: transitive reduction of the condensation (a DAG): drop ¬a → b when b
        # is reachable through another successor, or when another clause / the theory gives the
        # same SCC edge
        succ: dict[int, set[int]] = {}
        for v, ws in edges.items():
            for w in ws:
                if comp[v] != comp[w]:
                    succ.setdefault(comp[v], set()).add(comp[w])
        theory_edges = {(comp[a], comp[b]) for a, bs in atoms.imp.items() for b in bs}
        groups: set[frozenset[tuple[int, int]]] = set()
        redundant = set()
        for c in sorted(binary, key=sorted):
            a, b = sorted(c)
            u, v = comp[a ^ 1], comp[b]
            if u == v:
                continue
            if any(w != v and comp_reach[w] >> b & 1 for w in succ.get(u, ())):
                redundant.add(c)
                continue
            key = frozenset({(u, v), (comp[b ^ 1], comp[a])})
            if (u, v) in theory_edges or key in groups:
                redundant.add(c)
                continue
            groups.add(key)
        stats.redundant += len(redundant)
        clauses = [c for c in clauses if c not in redundant]
        break
    # forced literals become unit clauses, less those the theory derives from another one
    stats.forced += len(true)
    units = [
        frozenset([x])
        for x in sorted(true)
        if not any(x in atoms.imp.get(y, ()) for y in true if y != x)
    ]
    return conv.subsume(units + clauses)


# ------------------------------------------------------------------------------ Quine–McCluskey
def _prime_implicants(on: set[int], dc: set[int], k: int) -> list[tuple[int, int]]:
    """Prime implicants (value, mask of free bits) of the function on ∪ dc over k bits."""
    terms = {(v, 0) for v in on | dc}
    primes: set[tuple[int, int]] = set()
    while terms:
        merged: set[tuple[int, int]] = set()
        used: set[tuple[int, int]] = set()
        for v, mask in terms:
            for bit in range(k):
                b = 1 << bit
                if mask & b or v & b:
                    continue
                if (v | b, mask) in terms:
                    merged.add((v, mask | b))
                    used.add((v, mask))
                    used.add((v | b, mask))
        primes |= terms - used
        terms = merged
    return sorted(p for p in primes if any((m & ~p[1]) == p[0] for m in on))


def _min_cover(
    on: list[int], primes: list[tuple[int, int]], k: int, budget: int = 20_000
) -> list[tuple[int, int]]:
    """Fewest primes covering ``on`` (then fewest literals): branch and bound, greedy-seeded."""
    covers = {m: [i for i, (v, mask) in enumerate(primes) if (m & ~mask) == v] for m in on}
    cost = [k - bin(mask).count("1") for _, mask in primes]

    def score(sel: list[int]) -> tuple[int, int]:
        return len(sel), sum(cost[i] for i in sel)

    # greedy seed
    left, greedy = set(on), []
    while left:
        best = max(
            range(len(primes)),
            key=lambda i: (sum((m & ~primes[i][1]) == primes[i][0] for m in left), -cost[i]),
        )
        greedy.append(best)
        left = {m for m in left if best not in covers[m]}
    best_sel = [greedy]
    nodes = [0]

    def search(left: frozenset[int], sel: list[int]) -> None:
        nodes[0] += 1
        if nodes[0] > budget or len(sel) + (1 if left else 0) > len(best_sel[0]):
            return
        if not left:
            if score(sel) < score(best_sel[0]):
                best_sel[0] = list(sel)
            return
        m = min(left, key=lambda x: len(covers[x]))
        for i in sorted(covers[m], key=lambda i: cost[i]):
            v, mask = primes[i]
            search(frozenset(x for x in left if (x & ~mask) != v), [*sel, i])

    search(frozenset(on), [])
    return [primes[i] for i in best_sel[0]]


def _qm(clauses: list[Clause], atoms: _Atoms, limits: CNFLimits, stats: _Stats) -> list[Clause]:
    """Exact minimum CNF of each connected residue of ≤ `qm_max_atoms` atoms (atoms linked by a
    clause or by the theory); assignments that break the theory are don't-cares."""
    parent = list(range(len(atoms)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for c in clauses:
        xs = [x >> 1 for x in c]
        for y in xs[1:]:
            parent[find(y)] = find(xs[0])
    for a, bs in atoms.imp.items():
        for b in bs:
            parent[find(b >> 1)] = find(a >> 1)
    groups: dict[int, list[Clause]] = {}
    for c in clauses:
        groups.setdefault(find(next(iter(c)) >> 1), []).append(c)
    out: list[Clause] = []
    for group in groups.values():
        vars_ = sorted({x >> 1 for c in group for x in c})
        if len(group) < 2 or len(vars_) > limits.qm_max_atoms:
            out.extend(group)
            continue
        k = len(vars_)
        pos = {v: i for i, v in enumerate(vars_)}
        theory = [
            (pos[a >> 1], a & 1, pos[b >> 1], b & 1)
            for a, bs in atoms.imp.items()
            for b in bs
            if a >> 1 in pos and b >> 1 in pos and not a & 1
        ]

        local = [[(pos[x >> 1], x & 1) for x in c] for c in group]  # (bit, negated)
        zeros, dc = set(), set()
        for bits in range(1 << k):
            if any(bits >> i & 1 and not bits >> j & 1 for i, _, j, _ in theory):
                dc.add(bits)
            elif not all(any((bits >> i & 1) != neg for i, neg in c) for c in local):
                zeros.add(bits)
        if not zeros:  # ⊤ on this residue
            stats.qm_components += 1
            continue
        if len(zeros) + len(dc) == 1 << k:  # ⊥
            return list(BOTTOM)
        cover = _min_cover(sorted(zeros), _prime_implicants(zeros, dc, k), k)
        # an implicant of ¬f (bits fixed to `value`) is the clause of the complemented literals
        new = [
            frozenset(2 * vars_[i] + (value >> i & 1) for i in range(k) if not mask >> i & 1)
            for value, mask in cover
        ]
        if (len(new), sum(map(len, new))) <= (len(group), sum(map(len, group))):
            stats.qm_components += 1
            out.extend(new)
        else:
            out.extend(group)
    return out


# ------------------------------------------------------------------------------ ⊤ / ⊥ when capped
def _satisfiable(clauses: list[list[int]], n_vars: int, budget: int) -> bool | None:
    """DPLL with two watched literals, no learning: True / False, None when ``budget``
    decisions did not decide. Literals 2v (v true) / 2v + 1."""
    value = [-1] * n_vars
    watches: list[list[int]] = [[] for _ in range(2 * n_vars)]
    cls = [list(c) for c in clauses]
    trail: list[int] = []

    def val(x: int) -> int:
        v = value[x >> 1]
        return -1 if v < 0 else v ^ (x & 1)

    def assign(x: int) -> bool:
        v = val(x)
        if v == 0:
            return False
        if v < 0:
            value[x >> 1] = 1 ^ (x & 1)
            trail.append(x)
        return True

    for i, c in enumerate(cls):
        if not c:
            return False
        if len(c) == 1:
            if not assign(c[0]):
                return False
        else:
            watches[c[0]].append(i)
            watches[c[1]].append(i)

    def propagate(head: int) -> bool:
        while head < len(trail):
            false = trail[head] ^ 1
            head += 1
            ws, keep = watches[false], []
            for n, i in enumerate(ws):
                c = cls[i]
                if c[0] == false:
                    c[0], c[1] = c[1], c[0]
                if val(c[0]) == 1:
                    keep.append(i)
                    continue
                for j in range(2, len(c)):
                    if val(c[j]) != 0:
                        c[1], c[j] = c[j], c[1]
                        watches[c[1]].append(i)
                        break
                else:
                    keep.append(i)
                    if not assign(c[0]):
                        keep.extend(ws[n + 1 :])
                        watches[false] = keep
                        return False
            watches[false] = keep
        return True

    stack: list[tuple[int, int, bool]] = []  # (trail size before, literal, second branch)
    head, nxt = 0, 0
    while True:
        if not propagate(head):
            while stack:
                size, x, second = stack.pop()
                for y in trail[size:]:
                    value[y >> 1] = -1
                    nxt = min(nxt, y >> 1)
                del trail[size:]
                if not second:
                    stack.append((size, x ^ 1, True))
                    assign(x ^ 1)
                    head = size
                    break
            else:
                return False
            continue
        head = len(trail)
        while nxt < n_vars and value[nxt] >= 0:
            nxt += 1
        if nxt == n_vars:
            return True
        budget -= 1
        if budget < 0:
            return None
        stack.append((len(trail), 2 * nxt, False))
        assign(2 * nxt)


def _falsifiable(formula: Formula, atoms: _Atoms, budget: int) -> bool | None:
    """Can ``formula`` be false (with theory-consistent atoms)? DPLL on the Tseitin encoding of
    ¬φ, deciding atoms first: every gate is then fixed by propagation (a partial evaluation of
    the tree), so conflicts show as soon as the decided atoms settle φ."""
    n = len(atoms)
    clauses: list[list[int]] = [[a ^ 1, b] for a, bs in atoms.imp.items() for b in bs if not a & 1]
    gates = [n]

    def enc(node: Formula, negated: bool) -> int:
        op = node["op"]
        if op == "not":
            return enc(node["args"][0], not negated)
        if op in ("pred", "G", "F"):
            return atoms.lit(node, negated)
        g = 2 * gates[0]
        gates[0] += 1
        kids = [enc(a, negated) for a in node["args"]]
        if (op == "and") == negated:  # g ↔ ∨ kids: as ¬g ↔ ∧ ¬kids
            g, kids = g ^ 1, [k ^ 1 for k in kids]
        clauses.extend([g ^ 1, k] for k in kids)  # g ↔ ∧ kids
        clauses.append([g, *(k ^ 1 for k in kids)])
        return g if (op == "and") != negated else g ^ 1

    with _deep():
        root = enc(formula, True)  # ¬φ
    clauses.append([root])
    return _satisfiable(clauses, gates[0], budget)


# ------------------------------------------------------------------------------ CNF result
@dataclass
class CNF:
    """A formula's simplified CNF. ``clauses`` is None when capped; [] is ⊤, [[]] is ⊥."""

    clauses: list[list[Literal]] | None
    capped: bool
    tautology: bool | None  # None: capped and undecided within the SAT budget
    contradiction: bool | None
    stats: dict[str, Any] = field(default_factory=dict)


def to_cnf(
    formula: Formula,
    names: Sequence[str] | None = None,
    limits: CNFLimits = DEFAULT_LIMITS,
    strength: Mapping[str, Mapping[int, float]] | None = None,
) -> CNF:
    """Tree → simplified CNF: negations pushed to the atoms, ∨ distributed over ∧ with valid
    and subsumed clauses dropped on the way (capped by ``limits``), then the 2-SAT pass and
    exact Quine–McCluskey on small residues. ``names`` orders the atoms (the model's order);
    ``strength`` orders atoms of one predicate under different members' θ (`_Atoms`)."""
    t0 = time.perf_counter()
    atoms = _Atoms(formula, names, strength)
    conv = _Converter(atoms, limits)
    stats = _Stats()
    try:
        with _deep():
            raw = conv.clauses(formula)
    except CNFCapped as e:
        found_false = _falsifiable(formula, atoms, limits.sat_budget)
        found_true = _falsifiable(negate(formula), atoms, limits.sat_budget)
        return CNF(
            None,
            True,
            None if found_false is None else not found_false,
            None if found_true is None else not found_true,
            {"capped": str(e), "atoms": len(atoms), "seconds": round(time.perf_counter() - t0, 4)},
        )
    stats.clauses_in = len(raw)
    clauses = _two_sat(raw, atoms, conv, stats)
    if clauses != BOTTOM:
        clauses = _qm(clauses, atoms, limits, stats)
        if clauses != BOTTOM:
            clauses = _two_sat(conv.subsume(clauses), atoms, conv, stats)
    contradiction: bool | None = clauses == BOTTOM
    if not contradiction and any(len(c) > 2 for c in clauses):
        # the 2-SAT pass decides 2-CNF; longer clauses can still be jointly unsatisfiable
        theory = [[a ^ 1, b] for a, bs in atoms.imp.items() for b in bs if not a & 1]
        sat = _satisfiable([sorted(c) for c in clauses] + theory, len(atoms), limits.sat_budget)
        contradiction = None if sat is None else not sat
        if contradiction:
            clauses = list(BOTTOM)
    clauses = sorted(clauses, key=lambda c: (len(c), sorted(c)))
    out = [[atoms.literal(x) for x in sorted(c)] for c in clauses]
    info = {
        **stats.as_dict(),
        "clauses_out": len(out),
        "atoms": len(atoms),
        "seconds": round(time.perf_counter() - t0, 4),
    }
    return CNF(out, False, not out, contradiction, info)


# ------------------------------------------------------------------------------ rules
def _kind_lookup(kinds: Mapping[str, str] | None) -> Any:
    from features.predicates import UnknownPredicateError, get

    def kind(name: str) -> str:
        if kinds and name in kinds:
            if kinds[name] not in ("condition", "action"):
                raise ValueError(f"kinds[{name!r}] = {kinds[name]!r}: expected condition or action")
            return kinds[name]
        try:
            return get(name).kind
        except UnknownPredicateError as e:
            raise UnknownPredicateError(
                f"{e}; pass kinds={{{name!r}: 'condition' | 'action'}} "
                "for predicates outside the catalogue"
            ) from None

    return kind


def literal_text(
    lit: Literal, theta: Mapping[str, Any] | None = None, units: Mapping[str, str] | None = None
) -> str:
    name, member = lit["predicate"], lit.get("member")
    body = " ".join(
        [*lit["temporal"], atom_name(name, member) + _theta_text(name, theta, units, member)]
    )
    return ("¬" + body) if lit["negated"] else body


def _flip(lit: Literal) -> Literal:
    return {**lit, "negated": not lit["negated"]}


def rule_text(
    rule: Mapping[str, Any],
    theta: Mapping[str, Any] | None = None,
    units: Mapping[str, str] | None = None,
) -> str:
    lhs = " ∧ ".join(literal_text(x, theta, units) for x in rule["if"]) or "⊤"
    rhs = " ∨ ".join(literal_text(x, theta, units) for x in rule["then"]) or "⊥"
    return f"{lhs} → {rhs}"


def rules_of(
    clauses: Sequence[Sequence[Literal]],
    kinds: Mapping[str, str] | None = None,
) -> list[dict[str, Any]]:
    """Each clause as a condition→action rule (double negation + De Morgan): its condition
    literals, negated, form the ``if`` conjunction, its action literals the ``then``
    disjunction. ``kinds`` overrides the catalogue's kind of a predicate name."""
    kind = _kind_lookup(kinds)
    rules = []
    for clause in clauses:
        rule = {
            "if": [_flip(x) for x in clause if kind(x["predicate"]) == "condition"],
            "then": [dict(x) for x in clause if kind(x["predicate"]) == "action"],
        }
        rule["text"] = rule_text(rule)
        rules.append(rule)
    return rules


def _predicates_in(node: Formula) -> set[str]:
    out, stack = set(), [node]
    while stack:
        x = stack.pop()
        if x["op"] == "pred":
            out.add(x["name"])
        else:
            stack.extend(x.get("args", []))
    return out


def describe(
    formula: Formula,
    names: Sequence[str] | None = None,
    kinds: Mapping[str, str] | None = None,
    limits: CNFLimits = DEFAULT_LIMITS,
    strength: Mapping[str, Mapping[int, float]] | None = None,
) -> dict[str, Any]:
    """The rules.json fields of one formula: formula, cnf, cnf_capped, rules, complexity
    (distinct condition / action predicates in the rules, #rules; from the tree when capped),
    trivial (≡ ⊤), contradiction (≡ ⊥) and the simplifier's statistics."""
    kind = _kind_lookup(kinds)
    cnf = to_cnf(formula, names, limits, strength)
    if cnf.clauses is None:
        rules, used, n_rules = [], _predicates_in(formula), None
    else:
        rules = rules_of(cnf.clauses, kinds)
        used = {x["predicate"] for r in rules for x in r["if"] + r["then"]}
        n_rules = len(rules)
    return {
        "formula": formula,
        "cnf": cnf.clauses,
        "cnf_capped": cnf.capped,
        "rules": rules,
        "complexity": {
            "conditions": sum(kind(n) == "condition" for n in used),
            "actions": sum(kind(n) == "action" for n in used),
            "rules": n_rules,
        },
        "trivial": cnf.tautology,
        "contradiction": cnf.contradiction,
        "simplification": cnf.stats,
    }


def member_conflicts(
    members: Sequence[Mapping[str, Any]], qualify: Mapping[str, Sequence[int | None]] | None = None
) -> list[dict[str, Any]]:
    """Why an ensemble that ∧-combines its members is ⊥: the atoms (predicate + temporal
    operators, read with the same θ) that some members force true and others force false (unit
    clauses of their CNFs). Typically predicates whose values on the demonstrations hover
    around 0, so members learned opposite signs. ``qualify``: predicate → per member, whose θ
    the ensemble's atom reads (`member_atoms`); members with different θ never conflict.
    Empty when the contradiction comes from longer clauses or from members that are ⊥
    themselves (their ``contradiction`` flag)."""
    forced: dict[tuple[str, int, tuple[str, ...]], dict[bool, list[int]]] = {}
    for m in members:
        for clause in m.get("cnf") or []:
            if len(clause) == 1:
                lit = clause[0]
                owner = (qualify or {}).get(lit["predicate"])
                theta_of = -1 if owner is None or owner[m["index"]] is None else owner[m["index"]]
                key = (lit["predicate"], theta_of, tuple(lit["temporal"]))
                forced.setdefault(key, {True: [], False: []})[not lit["negated"]].append(
                    m["index"]
                )
    return [
        {"predicate": p, "temporal": list(t), "true_in": v[True], "false_in": v[False]}
        for (p, _, t), v in sorted(forced.items())
        if v[True] and v[False]
    ]


# ------------------------------------------------------------------------------ fidelity
@_no_grad
def fidelity(model: Any, signals: Any, batch: int = 64) -> dict[str, Any]:
    """Crisp (hard) vs soft network on windows ``signals`` [N, T, S]: per member and for the
    ensemble, the fraction of windows where the signs agree and the mean |soft − crisp|."""
    import torch

    x = torch.as_tensor(np.asarray(signals, dtype=np.float32))
    was_training = model.training
    model.eval()
    try:
        soft, crisp = [], []
        for i in range(0, len(x), batch):
            s, m = model(x[i : i + batch])
            h, hm = model(x[i : i + batch], hard=True)
            soft.append(torch.cat([s[:, None], m], 1))  # [B, 1 + M]: ensemble, members
            crisp.append(torch.cat([h[:, None], hm], 1))
    finally:
        model.train(was_training)

    def stats(col: int) -> dict[str, float | None]:
        import torch

        if not soft:
            return {"sign_agreement": None, "mean_abs_diff": None}
        a, b = torch.cat(soft)[:, col].double(), torch.cat(crisp)[:, col].double()
        return {
            "sign_agreement": float((torch.sign(a) == torch.sign(b)).double().mean()),
            "mean_abs_diff": float((a - b).abs().mean()),
        }

    return {
        "windows": len(x),
        "ensemble": stats(0),
        "members": [stats(1 + m) for m in range(model.members)],
    }


# ------------------------------------------------------------------------------ the document
def _thetas(model: Any) -> dict[str, dict[str, Any]]:
    """ "Pred.θ" → {value: [per member], unit, init, range} (empty without a θ layer)."""
    layer = model.predicates
    if not hasattr(layer, "thetas"):
        return {}
    out = {}
    for key, spec in layer.thetas().items():
        v = spec["value"]
        values = [float(y) for y in v] if isinstance(v, list) else [float(v)] * model.members
        out[key] = {**spec, "value": values}
    return out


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
    thousands of nodes; jsonschema takes ~60 µs a node). `validate(..., exhaustive=True)` runs
    the schema itself, and the tests check that both agree."""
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
    """Check ``doc`` against export/rules.schema.json; raise `RulesSchemaError` naming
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


# ------------------------------------------------------------------------------ text
def _num(v: float) -> str:
    return f"{round(v, 3):g}" if abs(v) < 1e4 else f"{v:.4g}"


def _theta_text(
    name: str,
    theta: Mapping[str, Any] | None,
    units: Mapping[str, str] | None,
    member: int | None = None,
) -> str:
    """``[θ=…]`` of a predicate; θ given per member (a list) shows its range, or with
    ``member`` that member's value."""
    if not theta:
        return ""
    keys = [k for k in theta if k.partition(".")[0] == name]
    if not keys:
        return ""
    parts = []
    for k in keys:
        v = theta[k]
        vs = [float(x) for x in v] if isinstance(v, list | tuple) else [float(v)]
        if member is not None and len(vs) > member:
            vs = [vs[member]]
        lo, hi = _num(min(vs)), _num(max(vs))
        val = lo if lo == hi else f"{lo}…{hi}"
        unit = (units or {}).get(k)
        label = "θ" if len(keys) == 1 else f"θ_{k.partition('.')[2]}"
        parts.append(f"{label}={val}" + (f" {unit}" if unit and unit != "1" else ""))
    return "[" + ", ".join(parts) + "]"


def render(
    formula: Formula, theta: Mapping[str, Any] | None = None, units: Mapping[str, str] | None = None
) -> str:
    """Readable text: ``G SafeTTC[θ=3 s] ∨ ¬F Comfortable[…]``. ``theta``: "Pred.θ" → value
    (or a list over members: shown as min…max), ``units``: "Pred.θ" → unit."""

    def go(node: Formula) -> str:
        op = node["op"]
        if op == "pred":
            member = node.get("member")
            return atom_name(node["name"], member) + _theta_text(
                node["name"], theta, units, member
            )
        if op in ("not", "G", "F"):
            inner = go(node["args"][0])
            if node["args"][0]["op"] in ("and", "or"):
                inner = f"({inner})"
            return ("¬" if op == "not" else op + " ") + inner
        if not node["args"]:
            return "⊤" if op == "and" else "⊥"
        sep = " ∧ " if op == "and" else " ∨ "
        return sep.join(f"({go(a)})" if a["op"] in ("and", "or") else go(a) for a in node["args"])

    with _deep():
        return go(formula)


def _entry_text(
    title: str, e: Mapping[str, Any], theta: Any, units: Mapping[str, str], max_chars: int
) -> str:
    c, fid = e["complexity"], e.get("fidelity")
    flags = ["⊤ (trivial)"] if e["trivial"] else []
    flags += ["⊥ (contradiction)"] if e.get("contradiction") else []
    flags += ["CNF capped: the formula is kept as a tree"] if e["cnf_capped"] else []
    head = (
        f"{title}: {c['conditions']} condition / {c['actions']} action predicates, "
        f"{'—' if c['rules'] is None else c['rules']} rules"
    )
    if fid and fid.get("sign_agreement") is not None:
        head += (
            f"; fidelity: sign agreement {fid['sign_agreement']:.3f}, "
            f"mean |soft − crisp| {fid['mean_abs_diff']:.3g}"
        )
    lines = [head + (f"  [{', '.join(flags)}]" if flags else "")]
    if e.get("member_conflicts"):
        opposite = "; ".join(
            f"{''.join(f'{op} ' for op in c['temporal'])}{c['predicate']} (true in members "
            f"{', '.join(map(str, c['true_in']))}; false in {', '.join(map(str, c['false_in']))})"
            for c in e["member_conflicts"]
        )
        lines.append(f"  ⊥ because members force opposite values of: {opposite}")
    if e["cnf_capped"]:
        text = render(e["formula"], theta, units)
        if len(text) > max_chars:
            text = (
                f"{text[:max_chars]} … ({len(text) - max_chars} more characters: the "
                "whole tree is in rules.json)"
            )
        lines.append("  " + text)
    lines += [f"  {i}. {rule_text(r, theta, units)}" for i, r in enumerate(e["rules"], 1)]
    return "\n".join(lines)


def show_text(doc: Mapping[str, Any], members: bool = True, max_formula_chars: int = 2000) -> str:
    """The rules document as text (`flora rules show`): θ, the ensemble's rules, each member's
    (a capped formula is shown as its tree, cut at ``max_formula_chars``)."""
    units = {f"{p['name']}.{t['name']}": t["unit"] for p in doc["predicates"] for t in p["thetas"]}
    net = doc.get("network", {})
    lines = [
        f"Rules of scenario type {doc['scenario_type']} (rules.json schema "
        f"{doc['schema_version']}, training run {doc.get('training_run_id') or '—'}): "
        f"{len(doc['members'])} members, {net.get('aggregation', '?')} aggregation"
    ]
    thetas = [(p, t) for p in doc["predicates"] for t in p["thetas"]]
    if thetas:
        lines.append("Learned θ (min…max over members; init, range):")
        for p, t in thetas:
            lo, hi = _num(min(t["value"])), _num(max(t["value"]))
            lines.append(
                f"  {p['name']}.{t['name']} = {lo if lo == hi else f'{lo}…{hi}'} "
                f"{t['unit']}  (init {_num(t['init'])}, range [{_num(t['range'][0])}, "
                f"{_num(t['range'][1])}])"
            )
    lines.append(
        _entry_text(
            "Ensemble", doc["ensemble"], doc["ensemble"].get("theta"), units, max_formula_chars
        )
    )
    if members:
        for e in doc["members"]:
            lines.append(
                _entry_text(f"Member {e['index']}", e, e.get("theta"), units, max_formula_chars)
            )
    return "\n".join(lines) + "\n"
