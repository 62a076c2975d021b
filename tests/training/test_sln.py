"""Scoring Logic Network semantics: soft operators, the temporal scan, hard (crisp) mode, and
the paper's Fig.-2 example."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from torch import nn

from training.sln import (
    Aggregation,
    ScoringLogicNetwork,
    soft_max,
    soft_min,
    suffix_soft_max,
    suffix_soft_min,
)

values = arrays(
    "float32", st.tuples(st.integers(1, 4), st.integers(1, 30)), elements=st.floats(-1, 1, width=32)
)


class PassThrough(nn.Module):
    """Test stand-in for the predicate layer: the inputs already are predicate values."""

    def __init__(self, p: int, members: int) -> None:
        super().__init__()
        self.num_predicates, self.members = p, members

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # [B, T, P] → [M, B, T, P]
        return x.expand(self.members, *x.shape)


@settings(max_examples=60, deadline=None)
@given(values)
def test_hard_mode_is_exact_min_max_and_negation(x) -> None:
    t = torch.from_numpy(x)
    assert torch.equal(soft_min(t, -1, 5.0, hard=True), t.amin(-1))
    assert torch.equal(soft_max(t, -1, 5.0, hard=True), t.amax(-1))
    rev = torch.flip(torch.cummin(torch.flip(t, [-1]), -1).values, [-1])
    assert torch.equal(suffix_soft_min(t, 5.0, hard=True), rev)
    assert torch.equal(suffix_soft_max(-t, 5.0, hard=True), -rev)  # ¬G¬ = F


@settings(max_examples=60, deadline=None)
@given(values, st.floats(0.5, 40.0))
def test_soft_values_stay_in_range_and_scan_matches_quadratic_reference(x, h) -> None:
    t = torch.from_numpy(x).double()
    # direct O(T²) reference: softmax-weighted average over t' ≥ t via a [T, T] mask
    T = t.shape[-1]
    mask = torch.triu(torch.ones(T, T, dtype=torch.bool))  # row t: t' ≥ t
    logits = torch.where(mask, -h * t[:, None, :], torch.tensor(-torch.inf, dtype=t.dtype))
    ref = (torch.softmax(logits, -1) * t[:, None, :]).sum(-1)
    got = suffix_soft_min(t, h)
    assert torch.allclose(got, ref, atol=1e-9)
    f = suffix_soft_max(t.float(), h)
    assert torch.isfinite(f).all()
    assert (f <= t.float().amax(-1, keepdim=True) + 1e-5).all()
    assert (f >= t.float().amin(-1, keepdim=True) - 1e-5).all()


def test_scan_is_overflow_free_at_h_40_in_float32() -> None:
    x = torch.tensor([[1.0, -1.0] * 40, [-1.0] + [1.0] * 79])
    for f in (suffix_soft_min, suffix_soft_max):
        assert torch.isfinite(f(x, 40.0)).all()


def test_chain_and_tree_aggregate_the_same_hard_formula_when_all_gates_agree() -> None:
    gen = torch.Generator().manual_seed(0)
    x = torch.rand(1, 5, 7, generator=gen) * 2 - 1
    for mode in ("chain", "tree"):
        agg = Aggregation(1, 7, mode, gen)
        with torch.no_grad():
            agg.gate.zero_()
            agg.gate[..., 0] = 1.0  # all ∧
        assert torch.equal(agg(x, 10.0, hard=True), x.amin(-1))
        with torch.no_grad():
            agg.gate[..., 0] = -1.0  # all ∨
        assert torch.equal(agg(x, 10.0, hard=True), x.amax(-1))


def _fig2_network() -> ScoringLogicNetwork:
    """Hand-set gates: P2 → (G P1 ∨ F P3) ≡ ¬P2 ∨ G P1 ∨ F P3 over predicates P1, P2, P3."""
    net = ScoringLogicNetwork(PassThrough(3, 1), members=1, temporal_layers=2, aggregation="tree")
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


@settings(max_examples=80, deadline=None)
@given(arrays("float32", (1, 6, 3), elements=st.floats(-1, 1, width=32)))
def test_fig2_example_evaluates_like_the_formula_in_hard_mode(x) -> None:
    net = _fig2_network()
    sig = torch.from_numpy(x)
    score, members = net(sig, hard=True)
    p1, p2, p3 = sig[0, :, 0], sig[0, :, 1], sig[0, :, 2]
    expected = torch.stack([-p2[0], p1.min(), p3.max()]).max()
    assert torch.allclose(score[0], expected) and torch.allclose(members[0, 0], expected)


def test_soft_network_output_in_range_and_differentiable() -> None:
    gen = torch.Generator().manual_seed(1)
    net = ScoringLogicNetwork(PassThrough(5, 4), members=4, aggregation="chain", seed=1)
    x = (torch.rand(8, 80, 5, generator=gen) * 2 - 1).requires_grad_()
    score, members = net(x)
    assert score.shape == (8,) and members.shape == (8, 4)
    assert (score.abs() <= 1).all() and (members.abs() <= 1).all()
    score.sum().backward()
    grads = [p.grad for p in net.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert x.grad.abs().sum() > 0


def test_beta_step_raises_and_weights_up_to_w_max() -> None:
    net = ScoringLogicNetwork(PassThrough(4, 2), members=2, seed=0)
    before = [layer.and_logits().clone() for layer in net.aggregation_layers()]
    for _ in range(1000):
        net.raise_and_weights(beta=0.01, w_max=1.5)
    for b, layer in zip(before, net.aggregation_layers(), strict=True):
        after = layer.and_logits()
        assert (
            torch.allclose(after, torch.full_like(after, 1.5)) and (after >= b.clamp(max=1.5)).all()
        )


def test_plain_scan_has_autograd_gradients_and_f_is_g_of_the_negation() -> None:
    from training.sln import suffix_soft_min_max

    gen = torch.Generator().manual_seed(3)
    x = (torch.rand(2, 3, 17, generator=gen, dtype=torch.float64) * 2 - 1).requires_grad_()
    torch.autograd.gradcheck(lambda v: suffix_soft_min_max(v, 7.0), (x,))
    g, f = suffix_soft_min_max(x, 7.0)
    assert torch.allclose(f, -suffix_soft_min_max(-x, 7.0)[0])  # F = ¬G¬
    assert (g <= f + 1e-12).all()


@pytest.mark.parametrize("last", [False, True])
def test_fused_temporal_layer_matches_the_plain_ops_in_value_and_gradient(last) -> None:
    """Training runs the temporal layers as fused autograd functions with analytic backward;
    evaluation and ONNX export run the plain ops. Both must agree, and the analytic gradient
    w.r.t. the input and the gate must match finite differences (gradcheck, float64)."""
    from training.sln import TemporalLayer, _TemporalReduce, _TemporalScan

    gen = torch.Generator().manual_seed(5)
    layer = TemporalLayer(2, 4, last=last).double()
    with torch.no_grad():
        layer.gate.copy_(torch.randn(2, 4, 3, generator=gen))
    x = (torch.rand(2, 4, 3, 11, generator=gen, dtype=torch.float64) * 2 - 1).requires_grad_()
    fused = layer(x, 7.0)  # grad enabled: the fused path
    with torch.no_grad():
        plain = layer(x, 7.0)
    assert torch.allclose(fused, plain, atol=1e-12)
    w = layer.gate.detach().softmax(-1)[:, :, None].requires_grad_()  # [M, P, 1, 3]
    fn = _TemporalReduce if last else _TemporalScan
    torch.autograd.gradcheck(lambda a, b: fn.apply(a, b, 7.0), (x, w))
