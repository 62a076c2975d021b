"""Text with the learned θ: of a literal, a rule and a formula tree (`literal_text`,
`rule_text`, `render`), and of a whole rules document (`show_text`, `flora rules show`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from export.rules.formula import Formula, Literal, _deep, atom_name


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


def literal_text(
    lit: Literal, theta: Mapping[str, Any] | None = None, units: Mapping[str, str] | None = None
) -> str:
    name, member = lit["predicate"], lit.get("member")
    body = " ".join(
        [*lit["temporal"], atom_name(name, member) + _theta_text(name, theta, units, member)]
    )
    return ("¬" + body) if lit["negated"] else body


def rule_text(
    rule: Mapping[str, Any],
    theta: Mapping[str, Any] | None = None,
    units: Mapping[str, str] | None = None,
) -> str:
    lhs = " ∧ ".join(literal_text(x, theta, units) for x in rule["if"]) or "⊤"
    rhs = " ∨ ".join(literal_text(x, theta, units) for x in rule["then"]) or "⊥"
    return f"{lhs} → {rhs}"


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
