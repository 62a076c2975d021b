"""The compiled rules graph (`export.compiled`, rules.onnx): exactly the rules' hard robustness
(`export.rules.robustness`) on its own predicate values, those values the deployed scorer's,
and the crisp network's sign."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from export import rules as R
from export.compiled import compile_rules
from export.session import onnx_session
from features.catalogue import SIGNAL_NAMES
from features.predicates.layer import PredicateLayer
from training.sln import ScoringLogicNetwork

POOL = ["InDrivable", "SafeTTC", "Comfortable", "Stop", "KeepsPace", "CenterInLane",
        "TrafficLightRed", "LeadClose", "EgoFast", "InIntersection"]


def _run(doc: dict, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list, list]:
    proto = compile_rules(doc, predicates=True)
    meta = {p.key: p.value for p in proto.metadata_props}
    sess = onnx_session(proto.SerializeToString(), 1)
    score, per_rule, preds = sess.run(["score", "rule_robustness", "predicates"],
                                      {"signals": x})
    lean = onnx_session(compile_rules(doc).SerializeToString(), 1)  # the deployed variant
    assert [o.name for o in lean.get_outputs()] == ["score", "rule_robustness"]
    assert np.array_equal(lean.run(["score"], {"signals": x})[0], score)
    return score, per_rule, preds, json.loads(meta["predicate_names"]), json.loads(
        meta["theta_sets"])


def _values(preds: np.ndarray, names: list[str], sets: list) -> dict[str, np.ndarray]:
    """`robustness`'s values from the graph's predicates [N, K, T, P']."""
    out = {}
    for k, member in enumerate(sets):
        for i, n in enumerate(names):
            out[R.atom_name(n, member)] = preds[:, k, :, i]
    return out


def _driving_network(seed: int) -> ScoringLogicNetwork:
    layer = PredicateLayer(POOL[:7], SIGNAL_NAMES, members=3)  # one θ for all members
    net = ScoringLogicNetwork(layer, members=3, temporal_layers=2, hardness=30.0, seed=seed,
                              pairs="driving", aggregate_ops="and", gates="straight").eval()
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for t in net.temporal:
            t.gate.copy_(3 * torch.randn(t.gate.shape, generator=gen))
        net.propositional.neg.copy_(torch.randn(net.propositional.neg.shape, generator=gen))
        net.propositional.gate.copy_(3 * torch.randn(net.propositional.gate.shape,
                                                     generator=gen))
        net.propositional.pruned.copy_(torch.rand(net.propositional.pruned.shape,
                                                  generator=gen) < 0.8)
    net.fix_gates_()
    return net


def _ckpt(names: list[str]) -> dict:
    return {"scenario_type": "toy", "predicates": names, "signals": list(SIGNAL_NAMES),
            "window_steps": 80, "hz": 20.0, "run_id": "r"}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_driving_networks_rules_compile_to_their_robustness(tmp_path, seed: int) -> None:
    """A driving network's rules.json: the compiled score and every rule's robustness equal
    `export.rules.robustness` exactly; its predicates equal the deployed predicates.onnx's;
    its sign is the crisp network's (the simplification keeps the truth value)."""
    from export.onnx import _export_scorer, session

    net = _driving_network(seed)
    doc = R.build_rules(net, _ckpt(POOL[:7]))
    assert doc["ensemble"]["rules"], "a toy with rules to compile"
    x = np.random.default_rng(seed).normal(0, 2, (23, 80, len(SIGNAL_NAMES))).astype(np.float32)
    score, per_rule, preds, names, sets = _run(doc, x)
    assert sets == [None]  # shared θ: plain atoms only
    values = _values(preds, names, sets)
    rules = doc["ensemble"]["rules"]
    want = R.robustness(R.cnf_formula(doc["ensemble"]["cnf"]), values)
    assert np.array_equal(score, want.astype(np.float32))
    for i, rule in enumerate(rules):
        assert np.array_equal(per_rule[:, i], R.rule_robustness(rule, values))
    assert per_rule.shape == (23, len(rules)) and np.array_equal(score, per_rule.min(1))
    _export_scorer(net, torch.from_numpy(x[:3]), tmp_path / "scorer.onnx",
                   tmp_path / "predicates.onnx")
    deployed = session(tmp_path / "predicates.onnx").run(["predicates"], {"signals": x})[0]
    cols = [POOL.index(n) for n in names]
    assert np.abs(preds[:, 0] - deployed[:, 0][..., cols]).max() <= 1e-6
    with torch.no_grad():
        hard = net(torch.from_numpy(x), hard=True)[0].numpy()
    sure = np.abs(hard) > 1e-6
    assert sure.any() and np.array_equal(np.sign(score[sure]), np.sign(hard[sure]))


_TEMPORAL = st.sampled_from([[], ["G"], ["F"], ["G", "F"], ["F", "G"], ["G", "G"],
                             ["F", "F"]])


@st.composite
def _documents(draw) -> dict:
    """A rules.json with random rules over random predicates and θ sets: literals with any
    temporal chain of ≤ 2 operators, negated or not, plain or of a member whose θ differ."""
    names = draw(st.lists(st.sampled_from(POOL), min_size=2, max_size=6, unique=True))
    names = [n for n in POOL if n in names]
    layer = PredicateLayer(names, SIGNAL_NAMES, members=3, jitter=0.2,
                           seed=draw(st.integers(0, 99)))
    doc = R.build_rules(ScoringLogicNetwork(layer, members=3, seed=0), _ckpt(names))
    literal = st.fixed_dictionaries({
        "predicate": st.sampled_from(names), "temporal": _TEMPORAL, "negated": st.booleans(),
    }, optional={"member": st.sampled_from([1, 2])})
    rule = st.fixed_dictionaries({"if": st.lists(literal, max_size=2),
                                  "then": st.lists(literal, max_size=3)})
    rules = draw(st.lists(rule, min_size=0, max_size=12))
    doc["ensemble"] = {**doc["ensemble"], "rules": rules, "cnf_capped": False}
    return doc


@settings(max_examples=40, deadline=None)
@given(_documents(), st.integers(1, 17), st.integers(0, 2**31 - 1))
def test_compiled_rules_equal_their_robustness_exactly(doc: dict, n: int, seed: int) -> None:
    """Any rule list — repeated literals, a member's θ beside the shared one, empty rules
    (⊤ → ⊥: −inf), no rules (⊤: +inf) — compiles to exactly its robustness."""
    x = np.random.default_rng(seed).normal(0, 3, (n, 80, len(SIGNAL_NAMES))).astype(np.float32)
    score, per_rule, preds, names, sets = _run(doc, x)
    rules = doc["ensemble"]["rules"]
    assert per_rule.shape == (n, len(rules))
    values = _values(preds, names, sets)
    for i, rule in enumerate(rules):
        assert np.array_equal(per_rule[:, i], R.rule_robustness(rule, values))
    formula = {"op": "and", "args": [R.rule_formula(r) for r in rules]}
    assert np.array_equal(score, np.asarray(R.robustness(formula, values), np.float32)
                          * np.ones(n, np.float32))


def test_a_capped_cnf_or_an_unknown_predicate_is_a_clear_error() -> None:
    layer = PredicateLayer(POOL[:2], SIGNAL_NAMES, members=2)
    doc = R.build_rules(ScoringLogicNetwork(layer, members=2, seed=0), _ckpt(POOL[:2]))
    with pytest.raises(ValueError, match="capped"):
        compile_rules({**doc, "ensemble": {**doc["ensemble"], "cnf_capped": True}})
    bad = {"if": [], "then": [{"predicate": "Nope", "temporal": [], "negated": False}]}
    with pytest.raises(ValueError, match="Nope"):
        compile_rules({**doc, "ensemble": {**doc["ensemble"], "rules": [bad]}})


def test_a_rule_the_graph_cannot_read_names_what_is_wrong() -> None:
    """Three temporal operators, a member's θ that rules.json does not hold, a θ without a
    value: each a ValueError naming the operators, the member or the θ."""
    layer = PredicateLayer(POOL[:2], SIGNAL_NAMES, members=2)
    doc = R.build_rules(ScoringLogicNetwork(layer, members=2, seed=0), _ckpt(POOL[:2]))

    def with_rule(lit: dict, predicates: list | None = None) -> dict:
        return {**doc, "predicates": predicates or doc["predicates"],
                "ensemble": {**doc["ensemble"], "rules": [{"if": [], "then": [lit]}]}}

    deep = {"predicate": POOL[0], "temporal": ["G", "F", "G"], "negated": False}
    with pytest.raises(ValueError, match=r"temporal operators \['G', 'F', 'G'\]"):
        compile_rules(with_rule(deep))
    far = {"predicate": POOL[0], "temporal": ["G"], "negated": False, "member": 7}
    with pytest.raises(ValueError, match="InDrivable.margin' has 2 values, a literal reads "
                                         "member 7's"):
        compile_rules(with_rule(far))
    plain = {"predicate": POOL[0], "temporal": ["G"], "negated": False}
    no_theta = [{**p, "thetas": []} if p["name"] == POOL[0] else p for p in doc["predicates"]]
    with pytest.raises(ValueError, match="predicate θ 'InDrivable.margin' has no value"):
        compile_rules(with_rule(plain, no_theta))
