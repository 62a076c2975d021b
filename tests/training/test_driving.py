"""The driving-rule network (docs/method.md §3–§5): the action pair space, ∨-only
action–condition pairs, fixed ∧ aggregation, straight-through gates, pruned pairs and shared
θ; every configuration's rules are still the hard network bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import nn

from export import rules as R
from training.sln import (
    AND_LOGITS,
    OR_LOGITS,
    ScoringLogicNetwork,
    gate_weights,
    literal_weights,
    num_clusters,
    pair_indices,
)

ACTIONS = ["A0", "A1", "A2"]
CONDITIONS = ["C0", "C1", "C2"]
KINDS = {**{a: "action" for a in ACTIONS}, **{c: "condition" for c in CONDITIONS}}


class PassThrough(nn.Module):
    """Stand-in predicate layer: the inputs are the predicate values, actions first."""

    def __init__(self, names: list[str], members: int, actions: int | None) -> None:
        super().__init__()
        self.names = tuple(names)
        self.num_predicates, self.members, self.num_actions = len(names), members, actions

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # [B, T, P] → [M, B, T, P]
        return x.expand(self.members, *x.shape)


def _driving(seed: int, members: int = 3, gates: str = "straight", layers: int = 2,
             mode: str = "tree") -> ScoringLogicNetwork:
    net = ScoringLogicNetwork(
        PassThrough(ACTIONS + CONDITIONS, members, len(ACTIONS)), members=members,
        temporal_layers=layers, aggregation=mode, seed=seed, pairs="driving",
        aggregate_ops="and", gates=gates)
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for t in net.temporal:
            t.gate.copy_(2 * torch.randn(t.gate.shape, generator=gen))
        net.propositional.neg.copy_(2 * torch.randn(net.propositional.neg.shape, generator=gen))
        net.propositional.gate.copy_(2 * torch.randn(net.propositional.gate.shape, generator=gen))
    net.fix_gates_()
    return net


def test_the_driving_pair_space_has_no_condition_pair() -> None:
    j, k = pair_indices(6, actions=3)
    assert all(a < 3 for a in j.tolist())  # every pair holds an action
    assert len(j) == num_clusters(6, 3) == 3 + 3 * 3
    assert len(pair_indices(6)[0]) == num_clusters(6) == 15
    with pytest.raises(ValueError, match="actions"):
        ScoringLogicNetwork(PassThrough(ACTIONS + CONDITIONS, 1, None), members=1,
                            pairs="driving")


def test_action_condition_pairs_stay_or_and_the_aggregation_stays_and() -> None:
    net = _driving(0)
    prop = net.propositional
    with torch.no_grad():  # an optimiser step moves every logit; the fix puts them back
        for layer in (prop, net.aggregate, net.ensemble):
            layer.gate.add_(torch.randn(layer.gate.shape))
    net.raise_and_weights(beta=1.0, w_max=2.0)  # the β step leaves fixed gates alone
    net.fix_gates_()
    assert torch.equal(prop.gate[:, prop.or_only],
                       torch.tensor(OR_LOGITS).expand_as(prop.gate[:, prop.or_only]))
    assert not bool(prop.reads_and()[:, prop.or_only].any())
    for layer in (net.aggregate, net.ensemble):
        assert torch.equal(layer.gate, torch.tensor(AND_LOGITS).expand_as(layer.gate))
    assert prop.or_only.tolist() == [k >= 3 for k in prop.k.tolist()]


def test_straight_gates_select_forward_and_pass_gradients() -> None:
    logits = torch.tensor([[0.3, -0.2, 0.1], [-1.0, 2.0, 0.0]], requires_grad=True)
    w = gate_weights(logits, straight=True)
    assert torch.equal(w.detach(), torch.tensor([[1.0, 0, 0], [0, 1.0, 0]]))
    (w * torch.tensor([1.0, 2.0, 3.0])).sum().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0  # the softmax's gradient
    v = torch.tensor([0.4, -2.0, 0.01], requires_grad=True)
    s = literal_weights(v, straight=True)
    assert torch.equal(s.detach(), torch.tensor([1.0, -1.0, 1.0]))
    s.sum().backward()
    assert torch.allclose(v.grad, 1 - torch.tanh(v.detach()) ** 2)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_straight_soft_network_has_the_signs_of_its_rules(seed: int) -> None:
    """With straight gates the soft network reads the gates as the rules do; only the soft
    min/max remain, so at h = 40 soft and crisp scores differ by little."""
    net = _driving(seed % 1000)
    net.hardness = 40.0
    x = torch.rand(32, 7, 6, generator=torch.Generator().manual_seed(seed)) * 2 - 1
    with torch.no_grad():
        soft, _ = net(x)
        hard, _ = net(x, hard=True)
    assert (soft - hard).abs().max() < 0.1


@torch.no_grad()
@pytest.mark.parametrize("gates", ["soft", "straight"])
def test_rules_equal_the_hard_network_with_pruned_pairs(gates: str) -> None:
    gen = torch.Generator().manual_seed(1)
    for seed in range(6):
        net = _driving(seed, gates=gates, layers=1 + seed % 3,
                       mode="tree" if seed % 2 else "chain")
        prop = net.propositional
        prop.pruned.copy_(torch.rand(prop.pruned.shape, generator=gen) < 0.5)
        x = torch.rand(16, 9, 6, generator=gen) * 2 - 1
        values = {n: x[..., i].numpy() for i, n in enumerate(ACTIONS + CONDITIONS)}
        score, members = net(x, hard=True)
        for m in range(net.members):
            assert np.array_equal(R.robustness(R.extract(net, m), values), members[:, m].numpy())
        assert np.array_equal(R.robustness(R.extract(net), values), score.numpy())
        atoms = torch.rand(net.members, 16, 6, generator=gen) * 2 - 1  # a pruned pair is ⊤
        for hard in (False, True):
            c = prop(atoms, net.hardness, hard)  # [M, B, C]
            assert bool((c.transpose(1, 2)[prop.pruned] == 1).all())


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_every_pair_clause_of_a_driving_member_holds_an_action(seed: int) -> None:
    """The member formula is an ∧ of its pairs: each one, as a clause, has an action literal
    (action–condition pairs are ∨; action–action pairs have only actions)."""
    net = _driving(seed % 1000, gates="soft")
    for m in range(net.members):
        f = R.extract(net, m)
        pairs = f["args"] if f["op"] == "and" else [f]
        for pair in pairs:
            leaves = pair["args"] if pair["op"] in ("and", "or") else [pair]
            names = {_name(x) for x in leaves}
            assert names & set(ACTIONS), R.render(pair)


def _name(node: dict) -> str:
    while node["op"] != "pred":
        node = node["args"][0]
    return node["name"]


def test_pruning_keeps_the_rules_the_demonstrations_test_and_hold() -> None:
    from training.train import prune_unsupported

    net = _driving(3, members=2)
    prop = net.propositional
    with torch.no_grad():  # identity temporal ops: atoms are the values at t = 0
        for t in net.temporal:
            t.gate.copy_(torch.tensor([0.0, 0.0, 5.0]).expand_as(t.gate))
        prop.neg.fill_(1.0)  # every literal positive: pairs read a ∨ c
    x = torch.zeros(100, 4, 6)
    x[..., 0] = 0.5  # A0 holds everywhere
    x[..., 1] = -0.5  # A1 never
    x[..., 2] = torch.where(torch.arange(100) < 50, 0.5, -0.5)[:, None]  # A2 half the time
    x[..., 3] = -0.5  # C0 false everywhere: "¬C0 → a" applies everywhere
    x[..., 4] = 0.5  # C1 true everywhere: "¬C1 → a" never applies
    x[..., 5] = torch.where(torch.arange(100) < 99, -0.5, 0.5)[:, None]  # C2: 99 % false
    stats = prune_unsupported(net, x, min_support=0.05, min_confidence=0.9)
    pairs = list(zip(prop.j.tolist(), prop.k.tolist(), strict=True))
    pruned = prop.pruned[0].tolist()
    for c, (j, k) in enumerate(pairs):
        name = f"{(ACTIONS + CONDITIONS)[j]}|{(ACTIONS + CONDITIONS)[k]}"
        if k == 4:  # the condition literal C1 is never false: no support
            assert pruned[c] and stats["support"][0, c] == 0, name
        elif k >= 3 and j == 0:  # A0 ∨ c: holds everywhere, supported where c is false
            assert not pruned[c], name
        elif (j, k) in ((1, 3), (1, 5)):  # A1 ∨ C0 fails everywhere; A1 ∨ C2 on 99 %
            assert pruned[c], name
    assert torch.isnan(stats["support"][0, ~prop.or_only]).all()
    assert not prop.pruned.all(1).any()  # a member keeps a pair
    net.aggregate_ops = "gated"
    with pytest.raises(ValueError, match="aggregate_ops"):
        prune_unsupported(net, x, 0.05)


def test_pruning_on_the_steps_own_windows_is_a_fresh_pruning_of_them() -> None:
    """`Pruning` reads the crisp paths the training forwards handed it: after two batches its
    ring holds exactly their windows, and (θ unchanged) it prunes as `prune_unsupported` does
    on those windows afresh; an evaluation (no grad) records nothing."""
    from types import SimpleNamespace

    from features.catalogue import SIGNAL_NAMES
    from features.predicates.layer import PredicateLayer
    from training.train import Pruning, prune_unsupported

    names = ["SafeTTC", "Comfortable", "Stop", "LeadClose", "TrafficLightRed", "AtStopLine"]
    layer = PredicateLayer(names, SIGNAL_NAMES, members=3, jitter=0.0, seed=0)
    net = ScoringLogicNetwork(layer, members=3, pairs="driving", aggregate_ops="and",
                              gates="straight", shared_inputs=True, seed=4)
    gen = torch.Generator().manual_seed(0)
    scale = torch.tensor([3.0] * len(SIGNAL_NAMES))
    pool, b1, b2 = (torch.randn(n, 12, len(SIGNAL_NAMES), generator=gen) * scale
                    for n in (8, 4, 4))
    t = SimpleNamespace(prune_windows=8, min_support=0.2, min_confidence=0.6)
    pruning = Pruning(net, pool, t, torch.Generator().manual_seed(1))
    pruning()  # the ring starts as a draw of the pool
    assert net.path_sink is not None
    for b in (b1, b2):
        net(b)  # a training forward: grad enabled, soft
    with torch.no_grad():
        net(pool)  # evaluation: not recorded
    seen = torch.cat([b1, b2])
    fresh = net.crisp_paths(seen)
    assert torch.equal(pruning.ring, fresh)  # 8 slots, 8 windows: the ring wrapped exactly
    pruning()
    reused = net.propositional.pruned.clone()
    stats = prune_unsupported(net, seen, t.min_support, t.min_confidence)
    assert torch.equal(reused, net.propositional.pruned)
    assert 0 < int(reused.sum()) < reused.numel()  # the case decides something
    assert torch.equal(net.atoms_from_paths(fresh), net.atoms(seen, hard=True))
    assert stats["confidence"].shape == reused.shape
    pruning.close()
    assert net.path_sink is None


def test_pruning_from_atoms_refuses_what_the_sign_counts_cannot_read() -> None:
    """`prune_unsupported(atoms=...)` counts from the atoms' signs, which a switched-off literal
    (crisp_off > 0) changes; `crisp_paths` needs the shared two-layer inputs."""
    from training.train import prune_unsupported

    net = _driving(1, gates="soft")
    net.crisp_off = 0.2
    with pytest.raises(ValueError, match=r"atoms=\.\.\.\) reads the atoms' signs: crisp_off 0"):
        prune_unsupported(net, None, 0.05, 0.9, atoms=torch.zeros(3, 6, 4))
    with pytest.raises(ValueError, match="crisp_paths needs shared inputs and 2 temporal layers"):
        net.crisp_paths(torch.zeros(4, 5, 6))


def test_shared_theta_keeps_one_theta_per_predicate() -> None:
    from common.config import load_config
    from features.catalogue import SIGNAL_NAMES
    from features.predicates.layer import PredicateLayer
    from training.train import tighten_

    layer = PredicateLayer(["SafeTTC", "Comfortable", "LeadClose"], SIGNAL_NAMES, members=3,
                           jitter=0.05, seed=2)
    net = ScoringLogicNetwork(layer, members=3, pairs="driving", aggregate_ops="and")
    assert layer.num_actions == 2
    x = torch.randn(4, 80, len(SIGNAL_NAMES))
    net(x)[0].sum().neg().backward()
    tighten_(net, 0.01, shared=True)
    theta = layer.theta_raw.detach()
    assert torch.equal(theta, theta[:1].expand_as(theta))
    assert all(v == [None] * 3 for v in R.member_atoms(net, list(layer.names)))
    cfg = load_config(overrides=["training.shared_theta=true"])
    assert cfg.training.shared_theta


@pytest.mark.parametrize(("option", "value"), [("pairs", "some"), ("aggregate_ops", "or"),
                                               ("gates", "hard")])
def test_an_unknown_network_option_is_named(option: str, value: str) -> None:
    with pytest.raises(ValueError, match=f"{option} '{value}'"):
        ScoringLogicNetwork(PassThrough(ACTIONS + CONDITIONS, 1, 3), members=1,
                            **{option: value})


def test_pruned_pairs_under_an_or_gate_are_refused_by_the_extraction() -> None:
    net = ScoringLogicNetwork(PassThrough(ACTIONS + CONDITIONS, 1, 3), members=1,
                              pairs="driving", aggregate_ops="gated")
    with torch.no_grad():
        net.aggregate.gate[..., 1] = 5.0  # every aggregation gate reads ∨
        net.propositional.pruned[0, 0] = True
    with pytest.raises(ValueError, match="member 0: pruned pairs"):
        R.extract(net, 0)


def test_temporal_bias_moves_each_predicate_toward_its_stricter_operator() -> None:
    from training.train import temporal_bias_

    net = _driving(4, members=2)
    prop = net.propositional
    p = net.predicates.num_predicates
    with torch.no_grad():
        for t in net.temporal:
            t.gate.zero_()
        prop.pruned.zero_()
        prop.neg.fill_(1.0)  # every literal positive …
        prop.neg[:, prop.j == 1, 0] = -1.0  # … but A1's, wherever it is the first literal
        prop.neg[:, prop.k == 1, 1] = -1.0
        prop.neg[:, prop.j == 2, 0] = 0.0  # A2 (first literal only) and C2 (second only)
        prop.neg[:, prop.k == 5, 1] = 0.0  # read with sign 0: neither operator moves
        prop.pruned[:, prop.j == 2] = True
    temporal_bias_(net, beta=0.5, w_max=0.75)
    for t in net.temporal:
        g = t.gate
        assert torch.equal(g[:, 1], torch.tensor([0.0, 0.5, 0.0]).expand(2, 3))  # F for ¬A1
        for q in (0, 3, 4):  # positive literals only: G
            assert torch.equal(g[:, q], torch.tensor([0.5, 0.0, 0.0]).expand(2, 3)), q
        assert torch.equal(g[:, 5], torch.zeros(2, 3))
        assert g.shape == (2, p, 3)
    temporal_bias_(net, beta=0.5, w_max=0.75)  # capped at w_max
    assert float(net.temporal[0].gate.detach().max()) == 0.75


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 2))
def test_the_shared_input_path_is_the_per_member_network(seed: int, layers: int) -> None:
    """Members that share θ read the predicates once and select among temporal paths computed
    once (`shared_inputs`): the same scores, soft and crisp, and the same gradients for θ
    (summed over members: one θ), the pairs and every temporal gate."""
    from features.catalogue import SIGNAL_NAMES
    from features.predicates.layer import PredicateLayer

    names = ["SafeTTC", "Comfortable", "KeepsPace", "LeadClose", "EgoSlow"]
    nets = []
    for shared in (False, True):
        layer = PredicateLayer(names, SIGNAL_NAMES, members=3)
        net = ScoringLogicNetwork(layer, members=3, temporal_layers=layers, seed=seed,
                                  pairs="driving", aggregate_ops="and", gates="straight",
                                  shared_inputs=shared)
        nets.append(net)
    nets[1].load_state_dict(nets[0].state_dict())
    gen = torch.Generator().manual_seed(seed)
    x = torch.randn(5, 12, len(SIGNAL_NAMES), generator=gen, dtype=torch.float32) * 5
    for hard in (False, True):
        with torch.no_grad():
            a, b = nets[0](x, hard)[0], nets[1](x, hard)[0]
        assert torch.allclose(a, b, atol=1e-6), hard
    for net in nets:
        net(x)[0].sum().neg().backward()
    grads = [{k: v.grad for k, v in n.named_parameters()} for n in nets]
    theta = grads[1]["predicates.theta_raw"]  # spread over the rows: Adam steps each alike
    assert torch.allclose(theta, theta[:1].expand_as(theta))
    for key in grads[0]:
        g0, g1 = grads[0][key], grads[1][key]
        if g0 is None:  # the fixed ∧ gates (the fused tree): no gradient in either
            assert g1 is None, key
            continue
        if key == "predicates.theta_raw":
            g0, g1 = g0.sum(0), g1.sum(0)
        assert torch.allclose(g0, g1, atol=1e-6, rtol=1e-4), key


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 9))
def test_the_crisp_shared_paths_equal_the_scans_exactly(seed: int, steps: int) -> None:
    """Crisp atoms of the shared-input path (min, max, first and last values, no scan) are
    bit-for-bit the per-member layers' suffix scans, for every choice of temporal gates."""
    from features.catalogue import SIGNAL_NAMES
    from features.predicates.layer import PredicateLayer

    names = ["SafeTTC", "Comfortable", "KeepsPace", "LeadClose", "EgoSlow"]
    nets = []
    for shared in (False, True):
        layer = PredicateLayer(names, SIGNAL_NAMES, members=6)
        nets.append(ScoringLogicNetwork(layer, members=6, temporal_layers=2, seed=seed,
                                        pairs="driving", aggregate_ops="and", gates="straight",
                                        shared_inputs=shared))
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for layer in nets[0].temporal:  # every (G, F, id) choice, some members alike
            layer.gate.copy_(torch.randn(layer.gate.shape, generator=gen) * 3)
    nets[1].load_state_dict(nets[0].state_dict())
    x = torch.randn(4, steps, len(SIGNAL_NAMES), generator=gen) * 5
    with torch.no_grad():
        a, b = nets[0].atoms(x, hard=True), nets[1].atoms(x, hard=True)
    assert torch.equal(a, b)


@pytest.mark.parametrize(("gates", "layers"), [("soft", 2), ("straight", 3)])
def test_shared_inputs_need_straight_gates_and_two_layers(gates: str, layers: int) -> None:
    with pytest.raises(ValueError, match="straight"):
        ScoringLogicNetwork(PassThrough(ACTIONS + CONDITIONS, 2, len(ACTIONS)), members=2,
                            temporal_layers=layers, pairs="driving", aggregate_ops="and",
                            gates=gates, shared_inputs=True)


@pytest.mark.parametrize("n", [2, 3, 7, 16, 41])
def test_the_fused_and_tree_is_the_gated_tree(n: int) -> None:
    """Training runs the fixed-∧ tree as one fused function (`_SoftMinTree`); it must equal
    the gated tree's value and gradient (its ∨ weight e^−60 is below float precision), and
    its analytic gradient finite differences (gradcheck, float64)."""
    from training.sln import Aggregation, _SoftMinTree

    gen = torch.Generator().manual_seed(n)
    agg = Aggregation(2, n, "tree", gen, fixed_and=True).double()
    x = (torch.rand(2, 3, n, generator=gen, dtype=torch.float64) * 2 - 1)
    x1, x2 = x.clone().requires_grad_(), x.clone().requires_grad_()
    fused = agg(x1, 7.0)
    agg.fixed_and = False  # the gated form with the same (∧) logits
    gated = agg(x2, 7.0)
    w = torch.randn(2, 3, generator=gen, dtype=torch.float64)
    (fused * w).sum().backward()
    (gated * w).sum().backward()
    assert torch.allclose(fused, gated, atol=1e-12)
    assert torch.allclose(x1.grad, x2.grad, atol=1e-12)
    torch.autograd.gradcheck(lambda v: _SoftMinTree.apply(v, 7.0), (x.clone().requires_grad_(),))


def test_the_shared_temporal_options_have_analytic_gradients() -> None:
    """`_SuffixGF` / `_ReduceGF` (the options computed once for all members) against finite
    differences, and against the plain scans' values."""
    from training.sln import _ReduceGF, _SuffixGF, soft_max, soft_min, suffix_soft_min_max

    gen = torch.Generator().manual_seed(7)
    x = (torch.rand(3, 2, 13, generator=gen, dtype=torch.float64) * 2 - 1).requires_grad_()
    torch.autograd.gradcheck(lambda v: _SuffixGF.apply(v, 7.0), (x,))
    torch.autograd.gradcheck(lambda v: _ReduceGF.apply(v, 7.0), (x,))
    torch.autograd.gradcheck(lambda v: _SuffixGF.apply(v, 7.0)[1], (x,))  # one output unused
    with torch.no_grad():
        g, f = _SuffixGF.apply(x, 7.0)
        g2, f2 = suffix_soft_min_max(x, 7.0)
        r, s = _ReduceGF.apply(x, 7.0)
    assert torch.allclose(g, g2) and torch.allclose(f, f2)
    assert torch.allclose(r, soft_min(x, -1, 7.0)) and torch.allclose(s, soft_max(x, -1, 7.0))


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_pruning_counts_from_the_sign_gram_are_the_pair_values_counts(seed: int) -> None:
    """`_pair_counts` (a Gram matrix of the atoms' sign indicators) counts what the crisp
    pair values say: the windows where each pair's second literal is < 0 and where its clause
    is > 0, with zero atoms and zero negation weights included."""
    from training.train import _pair_counts

    net = _driving(seed)
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        net.propositional.neg[0, :2, 0] = 0.0
        x = torch.randint(-2, 3, (3, 6, 9), generator=gen).float()  # [M, P, B], zeros too
        x[1] = torch.rand(6, 9, generator=gen) * 2 - 1
        prop = net.propositional
        lit = x.index_select(1, prop.k) * torch.sign(prop.neg[..., 1])[..., None]
        c = prop(x.transpose(1, 2), net.hardness, True, 0.0, 0.5)
        holds, sat = _pair_counts(prop, x, 0.5)
    assert torch.equal(holds, (lit < 0).sum(-1).float())
    assert torch.equal(sat, (c > 0).sum(1).float())
