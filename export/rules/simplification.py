"""`to_cnf`: the simplifier's passes in order (tree → CNF, 2-SAT, Quine–McCluskey, 2-SAT, SAT)
and their result, `CNF` (the clauses, or ⊤ / ⊥ decided by SAT where they were capped)."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from export.rules.atoms import BOTTOM, _Atoms
from export.rules.cnf import DEFAULT_LIMITS, CNFCapped, CNFLimits, _Converter, _Stats, _two_sat
from export.rules.formula import Formula, Literal, _deep, negate
from export.rules.qm import _qm
from export.rules.sat import _falsifiable, _satisfiable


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
