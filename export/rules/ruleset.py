"""A formula's rules: its CNF's clauses as condition → action rules (`rules_of`), the rules.json
fields of one formula (`describe`), and why an ensemble is ⊥ (`member_conflicts`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from export.rules.cnf import DEFAULT_LIMITS, CNFLimits
from export.rules.formula import Formula, Literal
from export.rules.simplification import to_cnf
from export.rules.text import rule_text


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


def _flip(lit: Literal) -> Literal:
    return {**lit, "negated": not lit["negated"]}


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
