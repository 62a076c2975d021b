"""Rules of a trained Scoring Logic Network: crisp formulas, CNF, condition→action rules and
``rules.json`` (docs/architecture.md §5; the crisp reading: docs/method.md §5).

    extract(model, member)        the crisp formula tree of a member (member=None: the ensemble)
    robustness(formula, values)   its hard semantics at t = 0 (min / max / −x), vectorised over N
    to_cnf(formula)               tree → simplified CNF (capped; 2-SAT pass; exact QM on ≤ 8 atoms)
    rules_of(cnf, kinds)          clause ¬c1 ∨ … ∨ ¬ck ∨ a1 ∨ … ∨ am  →  c1 ∧ … ∧ ck → a1 ∨ … ∨ am
    build_rules / write / load    the rules.json document, validated against rules.schema.json
    render / show_text            text with the learned θ (`flora rules show`)

Modules, lowest first (each imports only those above it):

    formula         formula trees (JSON-ready dicts), their constructors, `_deep` recursion
    extract         the crisp formula of a network's members and ensemble (torch, lazily)
    robustness      hard semantics of formulas, literals and rules on predicate values
    atoms           the simplifier's atom table and the theory between temporal classes
    cnf             tree → CNF under `CNFLimits`, and the 2-SAT pass it calls on the way
    qm              exact Quine–McCluskey on small connected residues
    sat             DPLL: ⊤ / ⊥ of capped formulas and of CNFs beyond 2-SAT
    simplification  `to_cnf` (the passes in order) and its result `CNF`
    text            text of literals, rules, trees and whole documents (`show_text`)
    ruleset         clauses → condition → action rules; one formula's rules.json fields
    fidelity        crisp vs soft network on validation windows
    document        `build_rules`, the schema check (`validate`), `write`, `load`

The runtime (`export.scorer`) reads rules.json and evaluates rules through this package without
importing torch: torch is imported inside the functions that read a network.
"""

from export.rules.atoms import BOTTOM, Clause
from export.rules.cnf import DEFAULT_LIMITS, CNFCapped, CNFLimits
from export.rules.document import (
    SCHEMA_PATH,
    SCHEMA_VERSION,
    RulesSchemaError,
    build_rules,
    load,
    validate,
    write,
)
from export.rules.extract import ensemble_theory, extract, member_atoms
from export.rules.fidelity import fidelity
from export.rules.formula import Formula, Literal, atom_name, negate, pred
from export.rules.robustness import (
    cnf_formula,
    evaluate_all,
    literal_formula,
    member_values,
    robustness,
    rule_formula,
    rule_robustness,
)
from export.rules.ruleset import describe, member_conflicts, rules_of
from export.rules.simplification import CNF, to_cnf
from export.rules.text import literal_text, render, rule_text, show_text

__all__ = [
    "BOTTOM",
    "CNF",
    "DEFAULT_LIMITS",
    "SCHEMA_PATH",
    "SCHEMA_VERSION",
    "CNFCapped",
    "CNFLimits",
    "Clause",
    "Formula",
    "Literal",
    "RulesSchemaError",
    "atom_name",
    "build_rules",
    "cnf_formula",
    "describe",
    "ensemble_theory",
    "evaluate_all",
    "extract",
    "fidelity",
    "literal_formula",
    "literal_text",
    "load",
    "member_atoms",
    "member_conflicts",
    "member_values",
    "negate",
    "pred",
    "render",
    "robustness",
    "rule_formula",
    "rule_robustness",
    "rule_text",
    "rules_of",
    "show_text",
    "to_cnf",
    "validate",
    "write",
]
