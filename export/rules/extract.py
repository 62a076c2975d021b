"""The crisp formula of a trained Scoring Logic Network, member by member and for the
ensemble (docs/method.md §5).

Extraction concretises every gate exactly as the network's hard mode does (argmax of the
temporal selections, sign of the negation weights, ∧ when w∧ ≥ w∨), so
``robustness(extract(model, m), values)`` equals ``model.logic(x, hard=True)[m]`` bit for bit.
The two temporal layers compose outside-in: the last layer is the outer operator, evaluated at
t = 0 (layers G then F give ``F G p``); identity layers vanish and ``G G p`` is written ``G p``.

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

import functools
import logging
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from export.rules.formula import Formula, _nary, _temporal, negate, pred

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


def _names(model: Any, names: Sequence[str] | None) -> list[str]:
    if names is None:
        names = getattr(model.predicates, "names", None)
        if names is None:
            raise ValueError("model.predicates has no `names`: pass names=[...], one a predicate")
    names = list(names)
    if len(names) != model.predicates.num_predicates:
        raise ValueError(f"{len(names)} names for {model.predicates.num_predicates} predicates")
    return names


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
    pruned = prop.pruned[m].tolist() if hasattr(prop, "pruned") else [False] * len(is_and)
    gate = model.aggregate.gate[m]
    if any(pruned) and not bool((gate[:, 0] >= gate[:, 1]).all()):
        raise ValueError(f"member {m}: pruned pairs (⊤) need an all-∧ aggregation")
    for c, (j, k) in enumerate(zip(prop.j.tolist(), prop.k.tolist(), strict=True)):
        if pruned[c]:  # ⊤ in an ∧: dropped
            continue
        a = negate(atoms[j]) if sign[c][0] < 0 else atoms[j]
        b = negate(atoms[k]) if sign[c][1] < 0 else atoms[k]
        if off_a[c]:  # the pair reads b ∨ ¬b (a tautology: the CNF drops it)
            a = negate(b)
        elif off_b[c]:
            b = negate(a)
        clusters.append(_nary("and" if is_and[c] else "or", [a, b]))
    if any(pruned):  # all ∧: the tree flattens to one ∧ of the kept pairs
        return _nary("and", clusters)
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
