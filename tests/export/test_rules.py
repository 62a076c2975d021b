"""Rule extraction (export/rules/): crisp formula = hard network, CNF simplification,
condition→action rules, rules.json schema, text."""

from __future__ import annotations

import itertools
import json
import math
import random
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import nn

from export import rules as R
from training.sln import ScoringLogicNetwork

FIG2_KINDS = {"P1": "action", "P2": "condition", "P3": "action"}


class PassThrough(nn.Module):
    """Test stand-in for the predicate layer: the inputs already are predicate values."""

    def __init__(self, names: list[str], members: int) -> None:
        super().__init__()
        self.names = tuple(names)
        self.num_predicates, self.members = len(names), members

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # [B, T, P] → [M, B, T, P]
        return x.expand(self.members, *x.shape)


def _fig2_network() -> ScoringLogicNetwork:
    """Hand-set gates: P2 → (G P1 ∨ F P3) ≡ ¬P2 ∨ G P1 ∨ F P3 over predicates P1, P2, P3
    (as tests/training/test_sln.py::_fig2_network)."""
    net = ScoringLogicNetwork(
        PassThrough(["P1", "P2", "P3"], 1), members=1, temporal_layers=2, aggregation="tree"
    )
    big = 10.0
    with torch.no_grad():
        first, last = net.temporal
        first.gate.copy_(torch.tensor([[[0, 0, big]] * 3]))  # identity everywhere
        last.gate.copy_(torch.tensor([[[big, 0, 0], [0, 0, big], [0, big, 0]]]))  # G P1, P2, F P3
        # pairs (P1,P2), (P1,P3), (P2,P3): G P1 ∨ ¬P2, G P1 ∨ F P3, ¬P2 ∨ F P3
        net.propositional.neg.copy_(torch.tensor([[[1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]]) * big)
        net.propositional.gate.copy_(torch.tensor([[[0.0, big]] * 3]))
        net.aggregate.gate.copy_(torch.tensor([[[0.0, big]] * 2]))
        net.ensemble.gate.copy_(torch.tensor([[[0.0, big]]]))
    return net


def _random_network(p: int, members: int, layers: int, mode: str, seed: int) -> ScoringLogicNetwork:
    names = [f"P{i}" for i in range(p)]
    net = ScoringLogicNetwork(
        PassThrough(names, members),
        members=members,
        temporal_layers=layers,
        aggregation=mode,
        seed=seed,
    )
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for param in net.parameters():
            param.copy_(2 * torch.randn(param.shape, generator=gen))
    return net


# ------------------------------------------------------------------------------ extraction
def test_fig2_network_extracts_to_the_papers_rule() -> None:
    net = _fig2_network()
    f = R.extract(net, 0)
    assert R.render(f) == "G P1 ∨ ¬P2 ∨ F P3"
    entry = R.describe(f, ["P1", "P2", "P3"], FIG2_KINDS)
    assert [r["text"] for r in entry["rules"]] == ["P2 → G P1 ∨ F P3"]
    rule = entry["rules"][0]
    assert rule["if"] == [{"predicate": "P2", "temporal": [], "negated": False}]
    assert rule["then"] == [
        {"predicate": "P1", "temporal": ["G"], "negated": False},
        {"predicate": "P3", "temporal": ["F"], "negated": False},
    ]
    assert entry["complexity"] == {"conditions": 1, "actions": 2, "rules": 1}
    assert entry["trivial"] is False and entry["contradiction"] is False
    assert R.extract(net) == f  # one member: the ensemble is the member


@torch.no_grad()
@pytest.mark.parametrize(("crisp_off", "crisp_and"), [(0.0, 0.5), (0.6, 0.5), (0.0, 0.8),
                                                      (0.6, 0.8)])
def test_extraction_equals_the_crisp_network_members_and_ensemble(
    crisp_off: float, crisp_and: float
) -> None:
    """Also with switched-off literals (crisp_off 0.6: ~a third of the negation gates of
    these random networks, 2·N(0, 1) weights) and with pairs read as ∨ below an ∧ weight of
    0.8 (crisp_and)."""
    gen = torch.Generator().manual_seed(7)
    switched = moved = 0
    for seed, (p, layers, mode) in enumerate(
        itertools.product((4, 5), (1, 2, 3), ("tree", "chain"))
    ):
        net = _random_network(p, members=3, layers=layers, mode=mode, seed=seed)
        net.crisp_off, net.crisp_and = crisp_off, crisp_and
        switched += sum(int(v.sum()) for v in net.propositional.switched_off(crisp_off, crisp_and))
        prop = net.propositional
        moved += int((prop.reads_and(0.5) & ~prop.reads_and(crisp_and)).sum())
        x = torch.rand(16, 9, p, generator=gen) * 2 - 1  # [B, T, P]
        values = {f"P{i}": x[..., i].numpy() for i in range(p)}
        members = net.logic(x.expand(3, *x.shape), hard=True).numpy()  # [M, B]
        score, member_scores = net(x, hard=True)
        for m in range(3):
            got = R.robustness(R.extract(net, m), values)
            assert got.dtype == np.float32 and np.array_equal(got, members[m]), (seed, m)
            assert np.array_equal(got, member_scores[:, m].numpy())
        ens = R.robustness(R.extract(net), values)
        assert np.array_equal(ens, score.numpy()), seed
        names = [f"P{i}" for i in range(p)]
        assert np.array_equal(R.evaluate_all(R.extract(net), x.numpy(), names), score.numpy())
    assert (switched > 20) == (crisp_off > 0)
    assert (moved > 20) == (crisp_and > 0.5)  # argmax ∧ pairs that read ∨


def test_an_undecided_pair_reads_or_the_reading_its_positive_soft_value_implies() -> None:
    """w∧·min + w∨·max ≤ max: where a soft pair is positive, so is its crisp ∨, whatever the
    weights; its argmax ∧ (w∧ = 0.53, as in a member of the default run that this made ⊥)
    can be false on every such input."""
    net = _fig2_network()
    prop = net.propositional
    with torch.no_grad():
        prop.gate[0, 0] = torch.tensor([math.log(0.53 / 0.47), 0.0])  # pair (P1, P2): w∧ 0.53
        prop.neg[0, 0] = torch.tensor([3.0, -3.0])  # P1 ∘ ¬P2
    assert prop.reads_and()[0, 0] and not prop.reads_and(0.6)[0, 0]
    gen = torch.Generator().manual_seed(5)
    x = torch.rand(4096, 3, generator=gen) * 2 - 1  # [B, P] atoms
    with torch.no_grad():
        soft = prop(x[None], 30.0)[0, :, 0]
        as_and = prop(x[None], 30.0, hard=True)[0, :, 0]
        as_or = prop(x[None], 30.0, hard=True, and_at=0.6)[0, :, 0]
    pos = soft > 0
    assert pos.sum() > 1000
    assert (as_or[pos] > 0).all()  # ∨ never contradicts a positive soft pair
    assert (as_and[pos] < 0).float().mean() > 0.2  # the argmax ∧ often does


def test_a_switched_off_literal_drops_its_or_pair_from_the_rules() -> None:
    """Fig. 2's pairs under an ∧ aggregation, (G P1 ∨ ¬P2) ∧ (G P1 ∨ F P3) ∧ (¬P2 ∨ F P3),
    with the ¬P2 input of the first pair almost closed (|tanh w| = 0.05): with crisp_off 0.1
    that pair reads G P1 ∨ ¬G P1 and vanishes from the rules; with crisp_off 0 (the plain
    sign(w)) it stays."""
    net = _fig2_network()
    with torch.no_grad():
        net.aggregate.gate.copy_(torch.tensor([[[10.0, 0.0]] * 2]))  # ∧ of the three pairs
        net.propositional.neg[0, 0, 1] = -float(np.arctanh(0.05))
    names = ["P1", "P2", "P3"]
    texts = [r["text"] for r in R.describe(R.extract(net, 0), names, FIG2_KINDS)["rules"]]
    assert sorted(texts) == ["P2 → F P3", "P2 → G P1", "⊤ → G P1 ∨ F P3"]
    net.crisp_off = 0.1
    entry = R.describe(R.extract(net, 0), names, FIG2_KINDS)
    assert sorted(r["text"] for r in entry["rules"]) == ["P2 → F P3", "⊤ → G P1 ∨ F P3"]
    # and the crisp network computes that formula
    x = torch.rand(32, 9, 3, generator=torch.Generator().manual_seed(3)) * 2 - 1
    score, _ = net(x, hard=True)
    values = {n: x[..., i].numpy() for i, n in enumerate(names)}
    assert np.array_equal(R.robustness(R.extract(net), values), score.detach().numpy())


def test_temporal_layers_compose_outside_in() -> None:
    net = _random_network(2, members=1, layers=2, mode="tree", seed=0)
    with torch.no_grad():
        first, last = net.temporal
        first.gate.copy_(torch.tensor([[[0.0, 5, 0], [5, 0, 0]]]))  # F, G
        last.gate.copy_(torch.tensor([[[5.0, 0, 0], [0, 0, 5]]]))  # G, identity
        net.propositional.neg.fill_(1.0)
        net.propositional.gate.copy_(torch.tensor([[[5.0, 0]]]))
    f = R.extract(net, 0)
    assert R.render(f) == "G F P0 ∧ G P1"  # layer 1 F then layer 2 G on P0; G then id on P1
    seq = np.array([0.5, -0.2, 0.9, -0.7], np.float32)
    assert R.robustness(
        {"op": "G", "args": [{"op": "F", "args": [R.pred("P0")]}]}, {"P0": seq}
    ) == pytest.approx(-0.7)  # G F p = the last step's value
    assert R.robustness(f, {"P0": seq, "P1": -seq}) == pytest.approx(-0.9)


def test_robustness_semantics_and_batch() -> None:
    x = np.array([[0.2, -0.5, 0.9], [0.4, 0.3, 0.1]], np.float32)  # [N=2, T=3]
    g, fe = {"op": "G", "args": [R.pred("a")]}, {"op": "F", "args": [R.pred("a")]}
    assert R.robustness(g, {"a": x}).tolist() == pytest.approx([-0.5, 0.1])
    assert R.robustness(fe, {"a": x}).tolist() == pytest.approx([0.9, 0.4])
    assert R.robustness(R.negate(g), {"a": x[0]}) == pytest.approx(0.5)
    both = {"op": "and", "args": [g, {"op": "or", "args": [R.pred("a"), R.negate(fe)]}]}
    assert isinstance(R.robustness(both, {"a": x[0]}), float)
    with pytest.raises(KeyError, match="'b'"):
        R.robustness(R.pred("b"), {"a": x})


# ------------------------------------------------------------------------------ CNF
A, B, C, D = (R.pred(n) for n in "abcd")


def _or(*xs):  # noqa: ANN001, ANN202
    return {"op": "or", "args": list(xs)}


def _and(*xs):  # noqa: ANN001, ANN202
    return {"op": "and", "args": list(xs)}


def _n(x):  # noqa: ANN001, ANN202
    return R.negate(x)


def _text(cnf: R.CNF) -> list[str]:
    return [" ∨ ".join(R.literal_text(x) for x in c) for c in cnf.clauses]


def test_cnf_drops_tautologies_and_subsumed_clauses() -> None:
    f = _and(_or(A, _n(A), B), _or(A, B), _or(A, B, C), _or(B, A))
    cnf = R.to_cnf(f)
    assert _text(cnf) == ["a ∨ b"]
    taut = R.to_cnf(_or(A, _and(_n(A), B), _n(B)))
    assert taut.clauses == [] and taut.tautology and not taut.contradiction


def test_cnf_two_sat_forced_literals_contradiction_and_redundancy() -> None:
    forced = R.to_cnf(_and(_or(A, B), _or(A, _n(B)), _or(_n(A), C), _or(C, D, B)))
    assert _text(forced) == ["a", "c"]
    bottom = R.to_cnf(_and(_or(A, B), _or(A, _n(B)), _or(_n(A), B), _or(_n(A), _n(B))))
    assert bottom.clauses == [[]] and bottom.contradiction and not bottom.tautology
    rules = R.rules_of(bottom.clauses, dict.fromkeys("ab", "action"))
    assert [r["text"] for r in rules] == ["⊤ → ⊥"]
    # ¬a ∨ c follows from a → b → c: removed; a → b strengthens (a ∨ b ∨ d) to (b ∨ d)
    chain = R.to_cnf(
        _and(_or(_n(A), B), _or(_n(B), C), _or(_n(A), C), _or(A, B, D)),
        limits=R.CNFLimits(qm_max_atoms=0),
    )
    assert _text(chain) == ["¬a ∨ b", "b ∨ d", "¬b ∨ c"]
    assert chain.stats["redundant"] >= 1 and chain.stats["strengthened"] >= 1


def test_cnf_unsatisfiable_beyond_two_sat_and_qm_is_bottom() -> None:
    xs = [R.pred(f"x{i}") for i in range(7)]
    cube = [
        _or(*(_n(v) if bits >> i & 1 else v for i, v in enumerate((A, B, C)))) for bits in range(8)
    ]  # all 8 sign patterns over a, b, c: unsatisfiable
    cnf = R.to_cnf(_and(*cube, _or(A, *xs)))  # one residue of 10 atoms: no QM
    assert cnf.clauses == [[]] and cnf.contradiction and cnf.stats["qm_components"] == 0


def test_cnf_quine_mccluskey_on_a_small_residue() -> None:
    f = _and(_or(A, B, C), _or(A, _n(B), C), _or(_n(A), B, D), _or(_n(A), _n(B), D))
    cnf = R.to_cnf(f)
    assert _text(cnf) == ["a ∨ c", "¬a ∨ d"] and cnf.stats["qm_components"] == 1
    assert _text(R.to_cnf(f, limits=R.CNFLimits(qm_max_atoms=0))) == [
        "a ∨ b ∨ c",
        "a ∨ ¬b ∨ c",
        "¬a ∨ b ∨ d",
        "¬a ∨ ¬b ∨ d",
    ]


def test_cnf_uses_the_temporal_theory_of_one_predicate() -> None:
    g, fe, now = ({"op": "G", "args": [A]}, {"op": "F", "args": [A]}, A)
    gf, fg = {"op": "G", "args": [fe]}, {"op": "F", "args": [g]}
    assert R.to_cnf(_or(_n(g), fe)).tautology  # G a → F a
    assert R.to_cnf(_or(_n(gf), fg)).tautology  # G F a = F G a on a finite window
    assert _text(R.to_cnf(_or(g, now, B))) == ["a ∨ b"]  # G a → a: G a ∨ a = a
    assert _text(R.to_cnf(_and(_or(g, B), _or(now, B)))) == ["G a ∨ b"]  # … implies a ∨ b
    assert R.to_cnf(_and(g, _n(fe))).contradiction


def test_or_heavy_blow_up_is_capped() -> None:
    # 2^30 clauses if expanded: the size cap must stop the conversion (without it this test
    # would not finish); its cost is measured in benchmarks, not asserted here
    atoms = [R.pred(f"x{i}") for i in range(60)]
    big = _or(*(_and(atoms[2 * i], _n(atoms[2 * i + 1])) for i in range(30)))
    entry = R.describe(big, kinds={f"x{i}": "action" for i in range(60)})
    assert entry["cnf_capped"] and entry["cnf"] is None and entry["rules"] == []
    assert entry["formula"] is big and entry["trivial"] is False and entry["contradiction"] is False
    assert entry["complexity"] == {"conditions": 0, "actions": 60, "rules": None}


def _random_formula(rng: random.Random, depth: int) -> dict:
    if depth == 0 or rng.random() < 0.25:
        node = R.pred(rng.choice("abcd"))
        for _ in range(rng.randint(0, 2)):
            node = {"op": rng.choice("GF"), "args": [node]}
        return _n(node) if rng.random() < 0.5 else node
    args = [_random_formula(rng, depth - 1) for _ in range(rng.randint(2, 3))]
    node = {"op": rng.choice(["and", "or"]), "args": args}
    return _n(node) if rng.random() < 0.2 else node


# every ±1 sequence of 3 steps of the 4 predicates: covers every theory-consistent assignment of
# the atoms p, G p, F p, G F p (values stay ±1, so the sign of the robustness is the truth value)
_ALL = np.array(list(itertools.product((-1.0, 1.0), repeat=12)), np.float32).reshape(-1, 4, 3)
_ALL_VALUES = {n: _ALL[:, i] for i, n in enumerate("abcd")}


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_cnf_is_equivalent_to_the_tree(seed: int) -> None:
    f = _random_formula(random.Random(seed), depth=4)
    truth = R.robustness(f, _ALL_VALUES) > 0
    cnf = R.to_cnf(f)
    assert np.array_equal(R.robustness(R.cnf_formula(cnf.clauses), _ALL_VALUES) > 0, truth)
    assert cnf.tautology == bool(truth.all()) and cnf.contradiction == bool(not truth.any())
    # rules are the clauses: a window satisfies the formula iff it violates no rule
    rules = R.rules_of(
        cnf.clauses, {"a": "condition", "b": "condition", "c": "action", "d": "action"}
    )
    ok = np.ones(len(_ALL), bool)
    for rule in rules:
        ok &= R.rule_robustness(rule, _ALL_VALUES) > 0
    assert np.array_equal(ok, truth)
    # capped (no distribution allowed): ⊤ / ⊥ come from the SAT search
    capped = R.to_cnf(f, limits=R.CNFLimits(max_pairs=0, max_clauses=1))
    if capped.capped:
        assert capped.tautology == bool(truth.all())
        assert capped.contradiction == bool(not truth.any())


# ------------------------------------------------------------------------------ rules, file, text
def test_trivially_true_network_is_flagged_and_has_no_rules() -> None:
    net = ScoringLogicNetwork(PassThrough(["P1", "P2", "P3"], 1), members=1, aggregation="tree")
    with torch.no_grad():
        net.propositional.neg.copy_(torch.tensor([[[1.0, 1.0], [-1.0, 1.0], [1.0, 1.0]]]))
        net.propositional.gate.copy_(torch.tensor([[[0.0, 1.0]] * 3]))  # (P1 ∨ P2), (¬P1 ∨ P3), …
        net.aggregate.gate.copy_(torch.tensor([[[0.0, 1.0]] * 2]))  # ∨ of all: ⊤ (P1 ∨ ¬P1)
    doc = R.build_rules(net, {"scenario_type": "toy"}, kinds=FIG2_KINDS)
    member = doc["members"][0]
    assert member["trivial"] is True and member["rules"] == [] and member["cnf"] == []
    assert member["complexity"] == {"conditions": 0, "actions": 0, "rules": 0}
    assert doc["ensemble"]["trivial"] is True
    R.validate(doc)


def test_rules_json_round_trip_and_schema_errors(tmp_path: Path) -> None:
    net = _fig2_network()
    sig = torch.rand(32, 6, 3, generator=torch.Generator().manual_seed(0)) * 2 - 1
    doc = R.build_rules(
        net,
        {"scenario_type": "fig2", "run_id": "r1", "signals": ["s"]},
        val_signals=sig,
        kinds=FIG2_KINDS,
    )
    assert doc["members"][0]["rules"][0]["text"] == "P2 → G P1 ∨ F P3"
    fid = doc["members"][0]["fidelity"]
    assert 0.0 <= fid["sign_agreement"] <= 1.0 and fid["mean_abs_diff"] >= 0.0
    path = R.write(tmp_path / "fig2" / "rules.json", doc)
    assert R.load(path) == json.loads(json.dumps(doc))
    assert not list(path.parent.glob(".*.tmp"))

    bad = json.loads(path.read_text())
    bad["members"][0]["cnf_capped"] = "no"
    path.write_text(json.dumps(bad))
    with pytest.raises(R.RulesSchemaError, match=r"rules\.json: /members/0/cnf_capped"):
        R.load(path)
    bad["members"][0]["cnf_capped"] = False
    bad["members"][0]["formula"]["args"][0] = {"op": "X", "args": []}
    path.write_text(json.dumps(bad))
    with pytest.raises(R.RulesSchemaError, match=r"/members/0/formula/args/0"):
        R.load(path)
    path.write_text(path.read_text()[:100])
    with pytest.raises(R.RulesSchemaError, match=rf"{path}: not valid JSON"):
        R.load(path)
    with pytest.raises(R.RulesSchemaError, match=r"x\.json: /: 'ensemble' is a required"):
        R.write(tmp_path / "x.json", {k: v for k, v in doc.items() if k != "ensemble"})
    assert not (tmp_path / "x.json").exists()


def test_catalogue_predicates_thetas_units_and_show_text() -> None:
    from features.catalogue import SIGNAL_NAMES
    from features.predicates.layer import PredicateLayer

    names = ["SafeTTC", "Comfortable", "TrafficLightRed", "InDrivable"]
    layer = PredicateLayer(names, SIGNAL_NAMES, members=2)
    net = ScoringLogicNetwork(layer, members=2, aggregation="tree", seed=3)
    with torch.no_grad():
        layer.theta_raw[1, 0] = 3.5  # member 1: SafeTTC.ttc
    sig = torch.randn(8, 5, len(SIGNAL_NAMES), generator=torch.Generator().manual_seed(1))
    doc = R.build_rules(net, {"scenario_type": "following"}, val_signals=sig)
    R.validate(doc)
    ttc = next(p for p in doc["predicates"] if p["name"] == "SafeTTC")
    assert ttc["kind"] == "action" and ttc["thetas"][0]["unit"] == "s"
    assert ttc["thetas"][0]["value"] == pytest.approx([3.0, 3.5])
    assert doc["members"][1]["theta"]["SafeTTC.ttc"] == pytest.approx(3.5)
    assert doc["ensemble"]["theta"]["SafeTTC.ttc"] == pytest.approx([3.0, 3.5])
    red = next(p for p in doc["predicates"] if p["name"] == "TrafficLightRed")
    assert red["kind"] == "condition" and red["thetas"] == []
    units = {"SafeTTC.ttc": "s"}
    lit = {"predicate": "SafeTTC", "temporal": ["G"], "negated": False}
    assert R.literal_text(lit, {"SafeTTC.ttc": 3.0}, units) == "G SafeTTC[θ=3 s]"
    assert R.literal_text(lit, {"SafeTTC.ttc": [3.0, 3.5]}, units) == "G SafeTTC[θ=3…3.5 s]"
    text = R.show_text(doc)
    assert "Ensemble:" in text and "Member 1:" in text and "SafeTTC.ttc = 3…3.5 s" in text
    # the crisp member formula is evaluated with the member's own predicate values
    x = layer(sig)  # [M, B, T, P]
    crisp = net.logic(x, hard=True).detach().numpy()
    for m in range(2):
        values = {n: x[m, ..., i].detach().numpy() for i, n in enumerate(names)}
        assert np.array_equal(R.robustness(doc["members"][m]["formula"], values), crisp[m])
    # … and the ensemble's with each member's: SafeTTC's atoms name the member whose θ they
    # read (θ differ), the θ-free TrafficLightRed and the others (equal θ) stay shared atoms
    ens = doc["ensemble"]["formula"]
    nodes, stack = [], [ens]
    while stack:
        node = stack.pop()
        nodes.append(node) if node["op"] == "pred" else stack.extend(node["args"])
    assert {n.get("member") for n in nodes if n["name"] == "SafeTTC"} == {0, 1}
    assert all("member" not in n for n in nodes if n["name"] != "SafeTTC")
    per_member = x.permute(1, 0, 2, 3).detach().numpy()  # [B, M, T, P], as predicates.onnx
    hard_score, _ = net(sig, hard=True)
    assert np.array_equal(R.evaluate_all(ens, per_member, names), hard_score.detach().numpy())
    # docs/architecture.md §5: name → values
    plain = {n: per_member[:, 0, :, i] for i, n in enumerate(names)}
    assert R.robustness(ens, plain).shape == (len(sig),)  # every member's atom with member 0's
    assert "SafeTTC@m1[θ=3.5 s]" in R.render(ens, doc["ensemble"]["theta"], units)
    R.validate(doc, exhaustive=True)  # the schema takes the member field too


def test_unknown_predicate_kind_needs_an_override() -> None:
    from features.predicates import UnknownPredicateError

    with pytest.raises(UnknownPredicateError, match="kinds="):
        R.describe(_or(A, B))


@torch.no_grad()
def test_deep_chain_formula_survives_every_step(tmp_path: Path) -> None:
    p = 24  # 276 clusters, gates alternating ∧ / ∨: the chain nests ~275 levels
    net = _random_network(p, members=1, layers=1, mode="chain", seed=1)
    with torch.no_grad():
        gates = torch.zeros_like(net.aggregate.gate)
        gates[0, 0::2, 0] = 1.0
        gates[0, 1::2, 1] = 1.0
        net.aggregate.gate.copy_(gates)
    names = [f"P{i}" for i in range(p)]
    x = torch.rand(4, 5, p, generator=torch.Generator().manual_seed(2)) * 2 - 1
    f = R.extract(net, 0)
    assert np.array_equal(
        R.robustness(f, {n: x[..., i].numpy() for i, n in enumerate(names)}),
        net(x, hard=True)[0].numpy(),
    )
    doc = R.build_rules(net, {"scenario_type": "deep"}, kinds=dict.fromkeys(names, "action"))
    assert R.load(R.write(tmp_path / "rules.json", doc))["members"][0]["formula"] == f
    assert R.render(f).count("(") > 100
    R.validate(doc, exhaustive=True)  # the schema's recursive $defs/formula copes too


_MUTATIONS = (
    "none",
    "bad_op",
    "no_op",
    "extra_key",
    "empty_args",
    "args_not_list",
    "bad_name",
    "name_not_str",
    "no_name",
    "pred_with_args",
    "not_a_node",
)


def _pointer_of(check) -> str | None:  # noqa: ANN001
    try:
        check()
    except R.RulesSchemaError as e:
        return str(e).split(": ")[1]
    return None


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(_MUTATIONS))
def test_fast_formula_check_agrees_with_the_schema(seed: int, mutation: str) -> None:
    rng = random.Random(seed)
    f = _random_formula(rng, depth=3)
    nodes, stack = [], [f]
    while stack:
        nodes.append(stack.pop())
        stack.extend(nodes[-1].get("args", []))
    x = rng.choice(nodes)
    if mutation == "bad_op":
        x["op"] = "X"
    elif mutation == "no_op":
        del x["op"]
    elif mutation == "extra_key":
        x["extra"] = 1
    elif mutation == "empty_args" and "args" in x:
        x["args"] = []
    elif mutation == "args_not_list" and "args" in x:
        x["args"] = "a"
    elif mutation in ("bad_name", "name_not_str", "no_name") and "name" in x:
        x["name"] = "" if mutation == "bad_name" else 3
        if mutation == "no_name":
            del x["name"]
    elif mutation == "pred_with_args" and "name" in x:
        x["args"] = []
    elif mutation == "not_a_node" and "args" in x:
        x["args"][0] = 5
    doc = R.build_rules(_fig2_network(), {"scenario_type": "fig2"}, kinds=FIG2_KINDS)
    doc["ensemble"]["formula"] = f
    fast = _pointer_of(lambda: R.validate(doc, "doc"))
    full = _pointer_of(lambda: R.validate(doc, "doc", exhaustive=True))
    assert fast == full


def test_contradictory_ensemble_names_the_atoms_its_members_disagree_on() -> None:
    """Two members that are each satisfiable — G P1 ∧ P2 and ¬G P1 ∧ P2 — ∧-combined: the
    ensemble is ⊥, and rules.json / `flora rules show` say which atom the members force to
    opposite values (what makes trained ensembles ⊥: predicates near 0 on the demos)."""
    net = ScoringLogicNetwork(
        PassThrough(["P1", "P2", "P3"], 2), members=2, temporal_layers=2, aggregation="tree"
    )
    big = 10.0
    with torch.no_grad():
        first, last = net.temporal
        first.gate.copy_(torch.tensor([[[0, 0, big]] * 3] * 2))  # identity
        last.gate.copy_(torch.tensor([[[big, 0, 0], [0, 0, big], [0, 0, big]]] * 2))  # G P1, P2, P3
        # pairs (P1,P2), (P1,P3), (P2,P3) as ∧; member 0: G P1 ∧ P2, member 1: ¬G P1 ∧ P2
        net.propositional.neg.copy_(
            torch.tensor([[[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]], [[-1.0, 1.0], [-1.0, 1.0],
                                                                  [1.0, 1.0]]]) * big
        )
        net.propositional.neg[:, 1:, 1] = big  # P3 as is; it is forced true in both members
        net.propositional.gate.copy_(torch.tensor([[[big, 0.0]] * 3] * 2))  # ∧
        net.aggregate.gate.copy_(torch.tensor([[[big, 0.0]] * 2] * 2))  # ∧
        net.ensemble.gate.copy_(torch.tensor([[[big, 0.0]]]))  # ∧ of the members
    doc = R.build_rules(net, {"scenario_type": "toy"}, kinds=FIG2_KINDS)
    assert [m["contradiction"] for m in doc["members"]] == [False, False]
    ens = doc["ensemble"]
    assert ens["contradiction"] is True
    assert ens["member_conflicts"] == [
        {"predicate": "P1", "temporal": ["G"], "true_in": [0], "false_in": [1]}
    ]
    R.validate(doc)
    text = R.show_text(doc)
    assert "⊥ because members force opposite values of: G P1 (true in members 0; false in 1)" in (
        text
    )
    assert "member_conflicts" not in doc["members"][0]


def test_members_with_different_theta_do_not_contradict_each_other() -> None:
    """F p at θ₀ and G ¬p at θ₁ are two propositions: members that force them are not a
    contradiction when their θ differ, and are one when the θ agree."""
    from features.catalogue import SIGNAL_NAMES
    from features.predicates.layer import PredicateLayer

    names = ["SafeTTC", "Comfortable"]
    layer = PredicateLayer(names, SIGNAL_NAMES, members=2)
    net = ScoringLogicNetwork(layer, members=2, temporal_layers=1, aggregation="tree", seed=0)
    big = 10.0
    with torch.no_grad():
        net.temporal[0].gate.copy_(torch.tensor([[[0.0, big, 0.0]] * 2] * 2))  # F on both
        # one pair (SafeTTC, Comfortable), ∧: member 0 F SafeTTC ∧ F Comfortable,
        # member 1 ¬F SafeTTC ∧ F Comfortable
        net.propositional.neg.copy_(torch.tensor([[[1.0, 1.0]], [[-1.0, 1.0]]]) * big)
        net.propositional.gate.copy_(torch.tensor([[[big, 0.0]]] * 2))
        net.ensemble.gate.copy_(torch.tensor([[[big, 0.0]]]))  # ∧ of the members
    kinds = {"SafeTTC": "action", "Comfortable": "action"}
    same = R.build_rules(net, {"scenario_type": "toy"}, kinds=kinds)
    assert same["ensemble"]["contradiction"] is True  # equal θ: one atom, forced both ways
    assert same["ensemble"]["member_conflicts"] == [
        {"predicate": "SafeTTC", "temporal": ["F"], "true_in": [0], "false_in": [1]}
    ]
    with torch.no_grad():
        layer.theta_raw[1, 0] += 0.5  # member 1 reads SafeTTC with another θ
    other = R.build_rules(net, {"scenario_type": "toy"}, kinds=kinds)
    ens = other["ensemble"]
    assert ens["contradiction"] is False and "member_conflicts" not in ens
    texts = sorted(r["text"] for r in ens["rules"])
    assert texts == ["⊤ → F Comfortable", "⊤ → F SafeTTC@m0", "⊤ → ¬F SafeTTC@m1"]
    R.validate(other)


def test_a_monotone_predicate_orders_the_members_atoms() -> None:
    """SafeTTC (ttc > θ) falls as θ rises: at a higher θ it implies itself at a lower one. So
    of two members forcing F SafeTTC the higher θ's rule remains, and F SafeTTC at a low θ with
    ¬F SafeTTC at a high one holds, where the other way round is ⊥."""
    from features.catalogue import SIGNAL_NAMES
    from features.predicates.layer import PredicateLayer

    names = ["SafeTTC", "Comfortable"]
    layer = PredicateLayer(names, SIGNAL_NAMES, members=2)
    assert layer.theta_monotone()["SafeTTC"] == -1
    net = ScoringLogicNetwork(layer, members=2, temporal_layers=1, aggregation="tree", seed=0)
    big, kinds = 10.0, {"SafeTTC": "action", "Comfortable": "action"}
    with torch.no_grad():
        net.temporal[0].gate.copy_(torch.tensor([[[0.0, big, 0.0]] * 2] * 2))  # F on both
        net.propositional.gate.copy_(torch.tensor([[[big, 0.0]]] * 2))  # ∧
        net.ensemble.gate.copy_(torch.tensor([[[big, 0.0]]]))
        layer.theta_raw[1, 0] += 0.5  # member 1: the higher θ of SafeTTC

    def ensemble(signs: list[list[float]]) -> dict:
        with torch.no_grad():
            net.propositional.neg.copy_(torch.tensor(signs)[:, None, :] * big)
        doc = R.build_rules(net, {"scenario_type": "toy"}, kinds=kinds)
        R.validate(doc)
        return doc["ensemble"]

    both = ensemble([[1.0, 1.0], [1.0, 1.0]])
    assert sorted(r["text"] for r in both["rules"]) == ["⊤ → F Comfortable", "⊤ → F SafeTTC@m1"]
    assert ensemble([[1.0, 1.0], [-1.0, 1.0]])["contradiction"] is False  # F p@low ∧ ¬F p@high
    assert ensemble([[-1.0, 1.0], [1.0, 1.0]])["contradiction"] is True  # ¬F p@low ∧ F p@high


@pytest.mark.parametrize(
    ("shape", "where"),
    [((4, 80, 3), "member_values"), ((4, 2, 80, 5), "member_values"), ((4, 80), "evaluate_all")],
)
def test_predicate_values_of_the_wrong_shape_are_named_in_the_error(shape, where) -> None:
    names = ["P1", "P2", "P3"]
    fn = R.member_values if where == "member_values" else (
        lambda x, n: R.evaluate_all(R.pred("P1"), x, n))
    with pytest.raises(ValueError, match=rf"{where}: predicate values of shape \(.*\), expected"):
        fn(np.zeros(shape, np.float32), names)
    if where == "member_values":  # the right shape gives every member's atom and the plain name
        values = R.member_values(np.zeros((4, 2, 80, 3), np.float32), names)
        assert set(values) == {"P1", "P2", "P3", *(R.atom_name(n, m) for n in names
                                                   for m in range(2))}
        assert all(v.shape == (4, 80) for v in values.values())
