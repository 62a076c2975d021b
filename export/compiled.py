"""The crisp rules compiled into a minimal ONNX graph: ``rules.onnx`` beside ``scorer.onnx``.

Built from the ``rules.json`` document alone (its predicates' θ, its ensemble's simplified
rules) and the predicate catalogue, not from the network:

* only the predicates the rules read, each computed once per θ it is read with (one θ set with
  shared θ; an ensemble's ``P@mK`` atoms add member K's), by the deployed scorer's predicate
  graph (`export.onnx._PredicateGraph`) over a layer of just those predicates;
* each distinct temporal literal once, at t = 0 and without a scan: G and G G a ReduceMin
  over the window, F and F F a ReduceMax, G F and F G the value at the window's last step
  (exact on a finite window: the suffix max falls and the suffix min rises with t), a bare
  predicate its value at t = 0;
* every rule "c₁ ∧ … → a₁ ∨ …" as its clause's max over signed literals (padded to one width
  with a repeat of its first literal: max is idempotent), the score as the min over rules.

Outputs: ``score`` [N] (exactly `export.rules.robustness` of the rules on the graph's own
predicate values: min, max and negation are exact in float32), ``rule_robustness`` [N, R] (the
order of ``rules.json``'s ensemble rules: < 0 violated, what `export.scorer.Scorer.explain`
reports) and, in the checks' variant, ``predicates`` [N, K, T, P'] (the predicates it read,
``predicate_names`` of its metadata, with each θ set of ``theta_sets``: null for the shared
θ, K for member K's).
Importing this module needs no torch; building a graph does.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from export.graph import OPSET, Nodes

COMPILED_FILE = "rules.onnx"


def _literals(rule: Mapping[str, Any]) -> list[tuple[dict, bool]]:
    """A rule's clause as (literal, negate it) pairs: ¬if₁ ∨ … ∨ then₁ ∨ …"""
    return [(x, True) for x in rule["if"]] + [(x, False) for x in rule["then"]]


def _theta_sets(doc: Mapping[str, Any], rules: Sequence[Mapping[str, Any]]
                ) -> tuple[list[str], list[int | None]]:
    """The predicates the rules read (catalogue order of ``doc["predicates"]``) and the θ sets
    they are read with: ``None`` (a plain atom: the θ all members share, member 0's value) and
    each member K that a ``P@mK`` literal names."""
    used = {x["predicate"] for r in rules for x, _ in _literals(r)}
    names = [p["name"] for p in doc["predicates"] if p["name"] in used]
    unknown = sorted(used - set(names))
    if unknown:
        raise ValueError(f"rules.json: rules read predicates {unknown} that its 'predicates' "
                         f"list does not declare")
    members = sorted({x["member"] for r in rules for x, _ in _literals(r)
                      if x.get("member") is not None})
    return names, [None, *members]


def _theta_rows(doc: Mapping[str, Any], layer, sets: Sequence[int | None]) -> np.ndarray:
    """[K, Θ] raw θ of ``layer`` (its ``theta_names`` order) for each θ set, from
    rules.json's per-member values."""
    value = {}
    for p in doc["predicates"]:
        for t in p["thetas"]:
            v = t["value"]
            value[f"{p['name']}.{t['name']}"] = v if isinstance(v, list) else [v]
    rows = np.zeros((len(sets), len(layer.theta_names)), np.float32)
    for i, key in enumerate(layer.theta_names):
        if key not in value:
            raise ValueError(f"rules.json: predicate θ {key!r} has no value")
        for k, member in enumerate(sets):
            vals = value[key]
            m = 0 if member is None else member
            if m >= len(vals):
                raise ValueError(f"rules.json: θ {key!r} has {len(vals)} values, a literal "
                                 f"reads member {m}'s")
            rows[k, i] = vals[m]
    return rows


class _RulesGraph(Nodes):
    """The rules' nodes over the predicate graph's values ``rows`` [K, P', N, T'] (time last and
    reversed: index T' − 1 is t = 0; predicate p at ``position[p]``)."""

    prefix = "rules"

    def __init__(self, rows: str, steps: int, position: np.ndarray, n_pred: int,
                 sets: Sequence[int | None], names: Sequence[str],
                 rules: Sequence[Mapping[str, Any]], signals: str = "signals") -> None:
        super().__init__()
        self.steps = steps
        self._build(rows, position, n_pred, list(sets), list(names), rules, signals)

    def _build(self, rows: str, position: np.ndarray, n_pred: int, sets: list,
               names: list[str], rules: Sequence[Mapping[str, Any]], signals: str) -> None:
        from onnx import TensorProto, helper

        steps = self.steps
        pred_at = {n: i for i, n in enumerate(names)}
        set_at = {m: k for k, m in enumerate(sets)}
        # base rows [K·P', N, T']: θ set k, predicate p at row k·P' + position[p]
        base = self.op("Reshape", rows, self.ints([len(sets) * n_pred, -1, steps]))

        def row(lit: Mapping[str, Any]) -> int:
            return set_at[lit.get("member")] * n_pred + int(position[pred_at[lit["predicate"]]])

        # distinct atoms: (row, temporal operators outer first)
        atoms = list(dict.fromkeys((row(x), tuple(x["temporal"])) for r in rules
                                   for x, _ in _literals(r)))
        for _, ops in atoms:
            if len(ops) > 2 or any(o not in ("G", "F") for o in ops):
                raise ValueError(f"rules.json: temporal operators {list(ops)}: the compiled "
                                 f"graph reads at most two of G / F")

        def gather(src: str, idx: list[int], n_rows: int | None) -> str:
            if n_rows is not None and idx == list(range(n_rows)):
                return src
            return self.op("Gather", src, self.ints(idx), axis=0)

        # atom values at t = 0, [a, N] per kind. On a finite window two operators collapse
        # exactly (min and max are exact): G G = G and F F = F; G F p = min over t of the
        # suffix max, which falls with t, so its value at the last step, p(T − 1); F G p
        # likewise (the suffix min rises with t). No scan is needed.
        kinds = {(): "now", ("G",): "min", ("F",): "max", ("G", "G"): "min",
                 ("F", "F"): "max", ("G", "F"): "last", ("F", "G"): "last"}
        parts, atom_at = [], {}
        for kind in ("min", "max", "now", "last"):
            chosen = [a for a in atoms if kinds[a[1]] == kind]
            if not chosen:
                continue
            g = gather(base, [r for r, _ in chosen], len(sets) * n_pred)  # [a, N, T']
            parts.append(
                self.op("ReduceMin", g, self.ints([2]), keepdims=0) if kind == "min" else
                self.op("ReduceMax", g, self.ints([2]), keepdims=0) if kind == "max" else
                self.op("Gather", g, self.ints(steps - 1 if kind == "now" else 0), axis=2))
            atom_at.update({a: len(atom_at) + i for i, a in enumerate(chosen)})
        n_atoms = len(atom_at)
        width = max((len(_literals(r)) for r in rules), default=0)
        if any(not _literals(r) for r in rules):  # "⊤ → ⊥": −inf for every candidate
            shape = self.op("Shape", signals, start=0, end=1)  # [N]
            parts.append(self.op("Unsqueeze", self.op(
                "ConstantOfShape", shape, value=helper.make_tensor("v", TensorProto.FLOAT, [1],
                                                                   [-np.inf])),
                self.ints([0])))
            width = max(width, 1)
        if rules:
            a = parts[0] if len(parts) == 1 else self.op("Concat", *parts, axis=0)  # [A(+1), N]
            index, sign = [], []
            for r in rules:
                lits = [(atom_at[(row(x), tuple(x["temporal"]))], -1.0 if neg ^ bool(
                    x["negated"]) else 1.0) for x, neg in _literals(r)] or [(n_atoms, 1.0)]
                lits += [lits[0]] * (width - len(lits))
                index += [i for i, _ in lits]
                sign += [s for _, s in lits]
            lit = self.op("Mul", self.op("Gather", a, self.ints(index), axis=0),
                          self.const(np.array(sign, np.float32)[:, None]))  # [R·W, N]
            lit = self.op("Reshape", lit, self.ints([len(rules), width, -1]))
            per_rule = self.op("ReduceMax", lit, self.ints([1]), keepdims=0)  # [R, N]
            score = self.op("ReduceMin", per_rule, self.ints([0]), keepdims=0)  # [N]
            self.nodes.append(helper.make_node("Transpose", [per_rule], ["rule_robustness"],
                                               perm=[1, 0]))
        else:  # ⊤: no rule constrains anything
            shape = self.op("Shape", signals, start=0, end=1)
            score = self.op("ConstantOfShape", shape,
                            value=helper.make_tensor("v", TensorProto.FLOAT, [1], [np.inf]))
            none = self.op("ConstantOfShape", self.op("Concat", shape, self.ints([0]), axis=0),
                           value=helper.make_tensor("v", TensorProto.FLOAT, [1], [0.0]))
            self.nodes.append(helper.make_node("Identity", [none], ["rule_robustness"]))  # [N, 0]
        self.nodes.append(helper.make_node("Identity", [score], ["score"]))


def compile_rules(doc: Mapping[str, Any], predicates: bool = False):
    """``rules.json``'s ensemble rules as an onnx ModelProto: ``signals`` [N, T, S] (the
    document's channel order) → ``score`` [N], ``rule_robustness`` [N, R] and, with
    ``predicates``, ``predicates`` [N, K, T, P'] (module docstring; onnxruntime runs every node
    whatever the outputs asked for, so the deployed graph leaves it out: 15 % of its time).
    Raises ValueError on a document the graph cannot read (a capped CNF has no rule list)."""
    import onnx
    import torch
    from onnx import TensorProto, helper

    from export.onnx import _PredicateGraph
    from features.predicates.layer import PredicateLayer

    ens = doc["ensemble"]
    if ens.get("cnf_capped") or ens.get("rules") is None:
        raise ValueError(f"rules.json of {doc.get('scenario_type')!r}: the ensemble's CNF is "
                         "capped, so it has no complete rule list to compile")
    rules = list(ens["rules"])
    steps, signal_names = int(doc["window_steps"]), list(doc["signals"])
    names, sets = _theta_sets(doc, rules)
    if not names:  # ⊤ or ⊥ alone: a predicate graph needs one predicate to read
        names = [doc["predicates"][0]["name"]]
    layer = PredicateLayer(names, signal_names, members=len(sets))
    with torch.no_grad():
        layer.theta_raw.copy_(torch.from_numpy(_theta_rows(doc, layer, sets)))
    preds = _PredicateGraph(layer, steps)
    graph = _RulesGraph(preds.time_last, steps, preds.position, len(names), sets, names, rules)
    g = Nodes()
    g.prefix = "out"
    outputs = [helper.make_tensor_value_info("score", TensorProto.FLOAT, ["N"]),
               helper.make_tensor_value_info("rule_robustness", TensorProto.FLOAT,
                                             ["N", len(rules)])]
    if predicates:  # [N, K, T, P'] of every θ set, natural time and order
        natural = g.op("Gather", preds.output, g.ints(preds.position), axis=2)  # [K, T', P', N]
        fwd = g.op("Slice", natural, g.ints([-1]), g.ints([-(2**63)]), g.ints([1]),
                   g.ints([-1]))
        g.nodes.append(helper.make_node("Transpose", [fwd], ["predicates"], perm=[3, 0, 1, 2]))
        outputs.append(helper.make_tensor_value_info("predicates", TensorProto.FLOAT,
                                                     ["N", len(sets), steps, len(names)]))
    nodes = preds.nodes + graph.nodes + g.nodes
    inits = preds.inits + graph.inits + g.inits
    proto_graph = helper.make_graph(
        nodes, "flora_rules",
        [helper.make_tensor_value_info("signals", TensorProto.FLOAT,
                                       ["N", steps, len(signal_names)])],
        outputs, inits)
    proto = helper.make_model(proto_graph, opset_imports=[helper.make_opsetid("", OPSET)],
                              producer_name="flora-pipeline")
    proto.ir_version = 10
    for k, v in {"scenario_type": str(doc.get("scenario_type", "")),
                 "signal_names": json.dumps(signal_names), "window_steps": str(steps),
                 "hz": str(doc.get("hz")), "predicate_names": json.dumps(names),
                 "theta_sets": json.dumps(sets),
                 "rules": str(len(rules)), "training_run_id": str(doc.get("training_run_id"))
                 }.items():
        proto.metadata_props.add(key=k, value=v)
    onnx.checker.check_model(proto, full_check=True)
    return proto
