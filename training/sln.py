"""Scoring Logic Network (SLN): a differentiable temporal-logic formula over predicates.

Read top to bottom against docs/method.md §3 / the FLoRA paper:

    predicates  P_θ(signals)             [M, B, T, P]   values in [-1, 1], θ per member
    temporal    L× {G, F, identity}      [M, B, T, P]   sequence to sequence; last layer: t = 0
    proposition ¬?a ∧/∨ ¬?b over pairs   [M, B, C]      C = P(P-1)/2 clusters
    aggregation ∧/∨ of neighbours        [M, B]         left-fold chain (paper) or balanced tree
    ensemble    ∧/∨ over members         [B]            one more aggregation over the M members

Soft semantics: ∧ / G = soft-min, ∨ / F = soft-max, ¬x = −x. Soft min/max are
softmax-weighted averages (`min ≈ Σ x·softmax(−h·x)`), so values stay inside [min, max] ⊂
[−1, 1]; ``hard=True`` gives exact min/max (the crisp semantics of the extracted rules).
Gates are softmax selections over learnable logits; negations are ``tanh(w)·x``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import Tensor, nn

# ------------------------------------------------------------------------------ soft operators


def soft_min(x: Tensor, dim: int, h: float, hard: bool = False) -> Tensor:
    """Σ x·softmax(−h·x) along ``dim`` (exact min when ``hard``)."""
    if hard:
        return x.amin(dim)
    return (x * torch.softmax(-h * x, dim=dim)).sum(dim)


def soft_max(x: Tensor, dim: int, h: float, hard: bool = False) -> Tensor:
    """Σ x·softmax(h·x) along ``dim`` (exact max when ``hard``)."""
    return -soft_min(-x, dim, h, hard)


def soft_min2(a: Tensor, b: Tensor, h: float, hard: bool = False) -> Tensor:
    """Soft min of two tensors (a·σ(h(b−a)) + b·σ(h(a−b)))."""
    if hard:
        return torch.minimum(a, b)
    w = torch.sigmoid(h * (b - a))
    return a * w + b * (1 - w)


def soft_max2(a: Tensor, b: Tensor, h: float, hard: bool = False) -> Tensor:
    return -soft_min2(-a, -b, h, hard)


def suffix_soft_min(x: Tensor, h: float, hard: bool = False) -> Tensor:
    """G along the last (time) axis: out[..., t] = soft-min over t' ≥ t, in O(T).

    Two reverse cumulative sums: Σ x·e^{−h(x − m)} / Σ e^{−h(x − m)} over t' ≥ t, where m is the
    sequence minimum, so every exponent is ≤ 0 (no overflow; with x ∈ [−1, 1] and h ≤ 40 the
    smallest term e^{−80} ≈ 1.8e−35 stays above float32's normal range). The reverse cumsums are
    matmuls with a constant triangular matrix (`_rcumsum`), which export to ONNX as MatMul.
    Hard mode (exact suffix min: the crisp rules, evaluation) is `_suffix_hard`.
    """
    if hard:
        return _suffix_hard(x, torch.minimum)
    return suffix_soft_min_max(x, h)[0]


def suffix_soft_max(x: Tensor, h: float, hard: bool = False) -> Tensor:
    """F along the last (time) axis: soft-max over t' ≥ t."""
    if hard:
        return _suffix_hard(x, torch.maximum)
    return suffix_soft_min_max(x, h)[1]


def _suffix_hard(x: Tensor, pick) -> Tensor:
    """Exact suffix min / max (``pick``: torch.minimum / maximum) over the last axis in
    ⌈log₂ T⌉ doubling steps, y_t ← pick(y_t, y_{t+s}) for s = 1, 2, 4, …: the same values
    as torch.cummin / cummax over a flip, faster
    (docs/tuning.md, "Hard suffix min / max by doubling")."""
    y = x.clone()
    n, s = x.shape[-1], 1
    while s < n:
        y[..., :-s] = pick(y[..., :-s], y[..., s:])  # the right side is computed first
        s *= 2
    return y


def _hard_paths(x: Tensor) -> Tensor:
    """x [..., T] → [..., 9, B]: the crisp values of the 9 paths through two temporal layers
    (index 3·op₁ + op₂; ops G, F, id; the last layer reduces the window, its id reads t = 0),
    without a scan. A suffix min is non-decreasing in t and a suffix max non-increasing, so
    F∘G and G∘F read x at the last step, G∘G, id∘G, G∘id are min x, F∘F, id∘F, F∘id max x,
    and id∘id is x at t = 0: the values the scans give, exactly (min / max only select)."""
    lo, hi, first, last = x.amin(-1), x.amax(-1), x[..., 0], x[..., -1]
    return torch.stack([lo, last, lo, last, hi, hi, lo, hi, first], -2)


def suffix_soft_min_max(x: Tensor, h: float) -> tuple[Tensor, Tensor]:
    """(G, F) along the last axis together: soft-min and soft-max over t' ≥ t.

    Plain ops (evaluation, ONNX export); training runs the temporal layer's fused autograd
    functions below, which compute the same values with an analytic backward.
    """
    e1, e2 = _weights(x.detach(), h, x)
    return _rcumsum(x * e1) / _rcumsum(e1), _rcumsum(x * e2) / _rcumsum(e2)


def _rcumsum(a: Tensor) -> Tensor:
    """Reverse cumulative sum over the last axis, Σ_{j ≥ t} a_j, as a matmul with a lower-
    triangular ones matrix: faster than flip → cumsum → flip
    (docs/tuning.md, "Reverse cumulative sum as a matmul")."""
    n = a.shape[-1]  # built per call (~10 µs; a cached tensor would leak out of ONNX tracing)
    return a @ torch.tril(torch.ones(n, n, dtype=a.dtype, device=a.device))  # [j, t]: j ≥ t


def _weights(shift_from: Tensor, h: float, x: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """e1 = exp(−h(x − min)), e2 = exp(h(x − max)) over the last axis: every exponent ≤ 0.
    The min/max come from ``shift_from`` (a detached copy of x in the plain path: the softmax
    is shift-invariant, so the shift carries no gradient)."""
    x = shift_from if x is None else x
    lo, hi = shift_from.amin(-1, keepdim=True), shift_from.amax(-1, keepdim=True)
    return torch.exp(torch.sub(x, lo).mul_(-h)), torch.exp(torch.sub(x, hi).mul_(h))


class _TemporalScan(torch.autograd.Function):
    """One sequence-to-sequence temporal layer, fused: y = w_G·G + w_F·F + w_id·x.

    x [M, P, B, T], w [M, P, 1, 3] (the softmaxed gate). With e = exp(−h·x) (shifted),
    D_t = Σ_{j≥t} e_j and G_t = Σ_{j≥t} x_j e_j / D_t:  ∂G_t/∂x_j = e_j (1 − h·x_j + h·G_t) / D_t
    for j ≥ t (F: h → −h), so the input gradient is e_j [(1 ∓ h·x_j)·A_j ± h·B_j] with A, B the
    prefix cumsums of g_G/D and g_G·G/D. One function instead of autograd's graph of ~20 ops
    cuts the temporal layer's memory traffic in training (benchmarks/bench_training.py).
    """

    @staticmethod
    def forward(ctx, x: Tensor, w: Tensor, h: float) -> Tensor:
        e1, e2 = _weights(x, h)
        d1, d2 = _rcumsum(e1), _rcumsum(e2)
        g = _rcumsum(torch.mul(x, e1)).div_(d1)  # G  [M, P, B, T]
        f = _rcumsum(torch.mul(x, e2)).div_(d2)  # F
        y = torch.mul(g, w[..., 0:1]).addcmul_(f, w[..., 1:2]).addcmul_(x, w[..., 2:3])
        ctx.save_for_backward(x, w, e1, e2, d1, d2, g, f)
        ctx.h = h
        return y

    @staticmethod
    def backward(ctx, gy: Tensor) -> tuple[Tensor, Tensor, None]:
        x, w, e1, e2, d1, d2, g, f = ctx.saved_tensors
        h = ctx.h
        gw = torch.stack([(gy * g).sum((2, 3)), (gy * f).sum((2, 3)), (gy * x).sum((2, 3))], -1)
        q1 = torch.mul(gy, w[..., 0:1]).div_(d1)
        q2 = torch.mul(gy, w[..., 1:2]).div_(d2)
        a1, a2 = q1.cumsum(-1), q2.cumsum(-1)
        b1, b2 = q1.mul_(g).cumsum(-1), q2.mul_(f).cumsum(-1)
        hx = x * h
        gx = torch.rsub(hx, 1.0).mul_(a1).add_(b1, alpha=h).mul_(e1)
        gx += hx.add_(1.0).mul_(a2).sub_(b2, alpha=h).mul_(e2)
        return gx.addcmul_(gy, w[..., 2:3]), gw[:, :, None], None


class _TemporalReduce(torch.autograd.Function):
    """The last temporal layer, fused: y = w_G·G(all t) + w_F·F(all t) + w_id·x(t = 0).

    x [M, P, B, T], w [M, P, 1, 3] → y [M, P, B]; ∂G/∂x_j = e_j (1 − h·x_j + h·G) / D
    (F: h → −h).
    """

    @staticmethod
    def forward(ctx, x: Tensor, w: Tensor, h: float) -> Tensor:
        e1, e2 = _weights(x, h)
        d1, d2 = e1.sum(-1), e2.sum(-1)
        g = (x * e1).sum(-1).div_(d1)  # [M, P, B]
        f = (x * e2).sum(-1).div_(d2)
        y = g * w[..., 0] + f * w[..., 1] + x[..., 0] * w[..., 2]
        ctx.save_for_backward(x, w, e1, e2, d1, d2, g, f)
        ctx.h = h
        return y

    @staticmethod
    def backward(ctx, gy: Tensor) -> tuple[Tensor, Tensor, None]:
        x, w, e1, e2, d1, d2, g, f = ctx.saved_tensors
        h = ctx.h
        gw = torch.stack([gy * g, gy * f, gy * x[..., 0]], -1).sum(2, keepdim=True)
        c1 = (gy * w[..., 0] / d1)[..., None]
        c2 = (gy * w[..., 1] / d2)[..., None]
        hx = x * h
        gx = torch.rsub(hx, 1.0).add_((h * g)[..., None]).mul_(e1).mul_(c1)
        gx += hx.add_(1.0).sub_((h * f)[..., None]).mul_(e2).mul_(c2)
        gx[..., 0] += gy * w[..., 2]
        return gx, gw, None


class _SuffixGF(torch.autograd.Function):
    """G and F of every suffix (x [..., T] → two [..., T]), fused, for the shared-input path
    (`ScoringLogicNetwork` with ``shared_inputs``): the scan of `_TemporalScan` without the
    gate mix, so each option is computed once for all members; the backward is the same
    analytic one, with the two options' cotangents in place of gy·w_G and gy·w_F."""

    @staticmethod
    def forward(ctx, x: Tensor, h: float) -> tuple[Tensor, Tensor]:
        e1, e2 = _weights(x, h)
        d1, d2 = _rcumsum(e1), _rcumsum(e2)
        g = _rcumsum(torch.mul(x, e1)).div_(d1)
        f = _rcumsum(torch.mul(x, e2)).div_(d2)
        ctx.save_for_backward(x, e1, e2, d1, d2, g, f)
        ctx.h = h
        return g, f

    @staticmethod
    def backward(ctx, gg: Tensor | None, gf: Tensor | None) -> tuple[Tensor, None]:
        x, e1, e2, d1, d2, g, f = ctx.saved_tensors
        h = ctx.h
        hx = x * h
        gx = torch.zeros_like(x)
        if gg is not None:
            q = gg / d1
            gx += torch.rsub(hx, 1.0).mul_(q.cumsum(-1)).add_(q.mul_(g).cumsum(-1), alpha=h
                                                              ).mul_(e1)
        if gf is not None:
            q = gf / d2
            gx += (hx + 1.0).mul_(q.cumsum(-1)).sub_(q.mul_(f).cumsum(-1), alpha=h).mul_(e2)
        return gx, None


class _ReduceGF(torch.autograd.Function):
    """G and F over the whole last axis (x [..., T] → two [...]), fused, for the shared-input
    path: `_TemporalReduce` without the gate mix."""

    @staticmethod
    def forward(ctx, x: Tensor, h: float) -> tuple[Tensor, Tensor]:
        e1, e2 = _weights(x, h)
        d1, d2 = e1.sum(-1), e2.sum(-1)
        g = (x * e1).sum(-1).div_(d1)
        f = (x * e2).sum(-1).div_(d2)
        ctx.save_for_backward(x, e1, e2, d1, d2, g, f)
        ctx.h = h
        return g, f

    @staticmethod
    def backward(ctx, gg: Tensor | None, gf: Tensor | None) -> tuple[Tensor, None]:
        x, e1, e2, d1, d2, g, f = ctx.saved_tensors
        h = ctx.h
        hx = x * h
        gx = torch.zeros_like(x)
        if gg is not None:
            gx += torch.rsub(hx, 1.0).add_((h * g)[..., None]).mul_(e1).mul_((gg / d1)[..., None])
        if gf is not None:
            gx += (hx + 1.0).sub_((h * f)[..., None]).mul_(e2).mul_((gf / d2)[..., None])
        return gx, None


def _path_q(u: Tensor, h: float) -> Tensor:
    """u [P, 3, B, T] layer 1's options → q [P, 3 (k), 3 (j), 3 (i), B]: for each option k and
    last-layer op j (G, F, identity), the op's Jacobian at option k against option i, summed
    over t (`_PathSelect`). G: ∂/∂u_t = e_t (1 − h·u_t + h·G) / D (F: h → −h); identity: δ_t0."""
    e1, e2 = _weights(u, h)
    d1, d2 = e1.sum(-1, keepdim=True), e2.sum(-1, keepdim=True)
    g = (u * e1).sum(-1, keepdim=True) / d1
    f = (u * e2).sum(-1, keepdim=True) / d2
    hu = u * h
    jg = torch.rsub(hu, 1.0).add_(h * g).mul_(e1).div_(d1)  # [P, K, B, T]
    jf = (hu + 1.0).sub_(h * f).mul_(e2).div_(d2)
    qg = torch.einsum("pkbt,pibt->pkib", jg, u)
    qf = torch.einsum("pkbt,pibt->pkib", jf, u)
    qi = u[None, ..., 0].expand(u.shape[1], -1, -1, -1).transpose(0, 1)  # [P, K, I, B]
    return torch.stack([qg, qf, qi], 2)


class _PathSelect(torch.autograd.Function):
    """Each member's temporal path (two layers), with the per-member network's gradients.

    w1, w2 [M, P, 3]: the straight gates' weights (one-hot forward); paths [P, 3, 3, B]: the
    value of every path (layer-1 op k, layer-2 op j); q [P, 3, 3, 3, B] (no gradient): for
    the path (k, j), ⟨∂(op j)/∂u at u = option k, option i⟩ over t. Forward: each member's
    selected path (a gather: the weights are one-hot). Backward: the paths get the members'
    cotangents, w2 each alternative layer-2 op's value on the selected option (autograd's
    gradient of Σ w1·w2·paths), and w1 the per-member layer's gradient: the cotangent at its
    output (gy times the selected layer-2 op's Jacobian) against each option, Σ_b gy·q."""

    @staticmethod
    def forward(ctx, w1: Tensor, w2: Tensor, paths: Tensor, q: Tensor) -> Tensor:
        k, j = w1.argmax(-1), w2.argmax(-1)  # [M, P]: the selected ops
        m_, p_, b_ = w1.shape[0], paths.shape[0], paths.shape[-1]
        flat = paths.reshape(p_, 9, b_)
        sel = (k * 3 + j).T  # [P, M]
        y = flat.gather(1, sel[..., None].expand(p_, m_, b_))  # [P, M, B]
        ctx.save_for_backward(k, j, paths, q)
        return y.transpose(0, 1)  # [M, P, B]

    @staticmethod
    def backward(ctx, gy: Tensor) -> tuple[Tensor, Tensor, Tensor, None]:
        k, j, paths, q = ctx.saved_tensors
        p_, b_ = paths.shape[0], paths.shape[-1]
        m_ = gy.shape[0]
        g = gy.transpose(0, 1)  # [P, M, B]
        sel = (k * 3 + j).T[..., None].expand(p_, m_, b_)
        g_paths = torch.zeros(p_, 9, b_, dtype=gy.dtype, device=gy.device)
        g_paths.scatter_add_(1, sel, g)
        # w2: Σ_b gy · paths[selected k, each j]
        on_k = paths.gather(1, k.T[:, :, None, None].expand(p_, m_, 3, b_))  # [P, M, 3, B]
        g_w2 = torch.einsum("pmb,pmjb->pmj", g, on_k).transpose(0, 1)
        # w1: Σ_b gy · q[selected k, selected j, each i]
        qs = q.reshape(p_, 9, 3, b_).gather(1, ((k * 3 + j).T)[:, :, None, None]
                                             .expand(p_, m_, 3, b_))  # [P, M, 3, B]
        g_w1 = torch.einsum("pmb,pmib->pmi", g, qs).transpose(0, 1)
        return g_w1, g_w2, g_paths.reshape(paths.shape), None


# ------------------------------------------------------------------------------ gates


def gate_weights(logits: Tensor, straight: bool = False) -> Tensor:
    """Selection weights of gate logits [..., k]: the softmax, or (``straight``) the one-hot of
    the argmax in the forward pass with the softmax's gradient (straight-through), so the soft
    network selects exactly what the crisp rules read (docs/method.md §3)."""
    soft = logits.softmax(-1)
    if not straight:
        return soft
    hard = nn.functional.one_hot(logits.argmax(-1), logits.shape[-1]).to(soft.dtype)
    return hard + (soft - soft.detach())  # forward: exactly the one-hot (s − s = 0)


def literal_weights(w: Tensor, straight: bool = False) -> Tensor:
    """Negation gates: tanh(w), or (``straight``) sign(w) forward with tanh's gradient."""
    t = torch.tanh(w)
    return t if not straight else torch.sign(w) + (t - t.detach())


# ------------------------------------------------------------------------------ layers


class TemporalLayer(nn.Module):
    """Per member and predicate, a 3-way selection over {G, F, identity}.

    ``last=True`` returns only t = 0 (ρ(·) = ρ(·, 0)), a plain reduction over time.
    """

    def __init__(self, members: int, predicates: int, last: bool, straight: bool = False
                 ) -> None:
        super().__init__()
        self.last, self.straight = last, straight
        self.gate = nn.Parameter(torch.zeros(members, predicates, 3))  # logits: G, F, id

    def weights(self) -> Tensor:
        """[M, P, 3] selection weights of G, F, identity (`gate_weights`)."""
        return gate_weights(self.gate, self.straight)

    def forward(self, x: Tensor, h: float, hard: bool = False) -> Tensor:
        # x: [M, P, B, T] (time last, natural order: index 0 is t = 0)
        g = self.weights()[:, :, None, :]  # [M, P, 1, 3]
        if hard:  # crisp: the selected operator only
            g = nn.functional.one_hot(self.gate.argmax(-1), 3).to(x.dtype)[:, :, None]
        if torch.is_grad_enabled() and not hard:  # training: fused forward + analytic backward
            fused = _TemporalReduce if self.last else _TemporalScan
            return fused.apply(x, g, h)
        if self.last:
            always = soft_min(x, -1, h, hard)  # [M, P, B]
            eventually = soft_max(x, -1, h, hard)
            now = x[..., 0]  # t = 0
            return g[..., 0] * always + g[..., 1] * eventually + g[..., 2] * now
        if hard:
            always, eventually = suffix_soft_min(x, h, True), suffix_soft_max(x, h, True)
        else:
            always, eventually = suffix_soft_min_max(x, h)  # [M, P, B, T]
        return g[..., 0:1] * always + g[..., 1:2] * eventually + g[..., 2:3] * x


def pair_indices(p: int, actions: int | None = None) -> tuple[Tensor, Tensor]:
    """All pairs j < k of p predicates (row-major: (0,1), (0,2), …, (p-2, p-1)); with
    ``actions`` (the first predicates are actions) only the pairs whose first member is one:
    action–action and action–condition pairs, no condition–condition pair."""
    j, k = torch.triu_indices(p, p, offset=1)
    if actions is not None:
        keep = j < actions
        j, k = j[keep], k[keep]
    return j, k


# a pair fixed to ∨: its gate logits (∧, ∨); softmax gives w∧ = e^−60 ≈ 9e−27, read as ∨ by
# every crisp threshold, and the same constants in every exported graph
OR_LOGITS = (-30.0, 30.0)
AND_LOGITS = (30.0, -30.0)  # a gate fixed to ∧ (`Aggregation` with ``fixed_and``)


class PropositionalLayer(nn.Module):
    """All C(P, 2) pairs (``pairs="all"``), or only the pairs that hold an action
    (``"driving"``: `pair_indices` with ``actions``); each input through a negation gate
    tanh(w)·x, the pair through a 2-way selection over {∧, ∨}. In ``driving`` an
    action–condition pair is fixed to ∨, ¬?c ∨ ¬?a: the implication "c → a" (or its
    variants), whose clause keeps its action literal through every CNF step, where c ∧ a
    would split into a rule over the condition alone (docs/method.md §3)."""

    def __init__(
        self,
        members: int,
        predicates: int,
        generator: torch.Generator,
        actions: int | None = None,
        straight: bool = False,
    ) -> None:
        super().__init__()
        self.straight = straight
        j, k = pair_indices(predicates, actions)
        self.register_buffer("j", j, persistent=False)
        self.register_buffer("k", k, persistent=False)
        c = len(j)
        # negation weights start away from 0 (tanh(0) would erase the input), random sign
        sign = torch.randint(0, 2, (members, c, 2), generator=generator) * 2 - 1
        self.neg = nn.Parameter(sign * (1.0 + 0.5 * torch.rand(members, c, 2, generator=generator)))
        self.gate = nn.Parameter(0.1 * torch.randn(members, c, 2, generator=generator))  # ∧, ∨
        or_only = k >= actions if actions is not None else torch.zeros(c, dtype=torch.bool)
        self.register_buffer("or_only", or_only, persistent=False)
        # [M, C] pairs read as ⊤ (value 1 in both semantics): rules without support in the
        # demonstrations (`training.train.prune_unsupported`), dropped from the ∧ aggregation
        self.register_buffer("pruned", torch.zeros(members, c, dtype=torch.bool))
        self.fix_gates_()

    @torch.no_grad()
    def fix_gates_(self) -> None:
        """Reset the ∨-only pairs' gate logits to `OR_LOGITS` (after every optimiser step)."""
        if bool(self.or_only.any()):
            self.gate[:, self.or_only] = self.gate.new_tensor(OR_LOGITS)

    def forward(
        self, x: Tensor, h: float, hard: bool = False, off: float = 0.0, and_at: float = 0.5
    ) -> Tensor:
        # x: [M, B, P] → clusters [M, B, C]
        neg = torch.sign(self.neg) if hard else self.literal_weights()  # [M, C, 2]
        # index_select, not x[:, :, j]: the same values, a faster backward (index_add, not
        # index_put; docs/tuning.md, "Pair gathers with index_select")
        a = x.index_select(2, self.j) * neg[:, None, :, 0]
        b = x.index_select(2, self.k) * neg[:, None, :, 1]
        if not hard:
            return self._unpruned(_gated(a, b, self.gate[:, None], h, hard, self.straight))
        if off > 0:  # switched-off literals (`switched_off`): their ∨ reads b ∨ ¬b
            off_a, off_b = self.switched_off(off, and_at)
            a = torch.where(off_a[:, None], -b, a)
            b = torch.where(off_b[:, None], -a, b)
        return self._unpruned(torch.where(self.reads_and(and_at)[:, None], torch.minimum(a, b),
                                          torch.maximum(a, b)))

    def literal_weights(self) -> Tensor:
        """[M, C, 2] the negation gates' factors (`literal_weights`)."""
        return literal_weights(self.neg, self.straight)

    def _unpruned(self, c: Tensor) -> Tensor:
        """Pruned pairs → 1 (⊤); c: [M, B, C]."""
        if not torch.compiler.is_compiling() and not bool(self.pruned.any()):
            return c  # (torch.export cannot branch on a buffer's values: it keeps the where)
        return torch.where(self.pruned[:, None], torch.ones((), dtype=c.dtype, device=c.device), c)

    def reads_and(self, and_at: float = 0.5) -> Tensor:
        """[M, C]: the crisp operator of each pair, ∧ where its ∧ weight is ≥ ``and_at``, else
        ∨ (0.5: the argmax of the gate, the plain reading of docs/method.md §5). A pair the
        soft network left undecided (w∧ ≈ w∨) mixes min and max; that mix is positive only
        where the max is, so the ∨ reading is the one the soft pair implies, while its argmax
        ∧ can be violated on every demonstration (docs/tuning.md, "training.crisp_and")."""
        if and_at == 0.5:
            return self.gate[..., 0] >= self.gate[..., 1]
        return self.gate[..., 0] - self.gate[..., 1] >= math.log(and_at / (1 - and_at))

    def switched_off(self, off: float, and_at: float = 0.5) -> tuple[Tensor, Tensor]:
        """[M, C] each: the crisp reading of an input whose negation gate is almost closed,
        |tanh(w)| < ``off``, in an ∨ pair. The soft network has switched that input off: its
        ∨ is then ≳ 0 whatever the input, never clearly violated, where the crisp sign(w)
        would restore the input at full strength. So the crisp pair reads as the tautology
        b ∨ ¬b of its other literal (both switched off: of the second), which the rule
        simplification drops. Only the first of the pair's inputs is marked when both are."""
        small = torch.tanh(self.neg).abs() < off  # [M, C, 2]
        is_or = ~self.reads_and(and_at)
        off_a = small[..., 0] & is_or
        return off_a, small[..., 1] & is_or & ~off_a


def _gated(a: Tensor, b: Tensor, logits: Tensor, h: float, hard: bool, straight: bool = False
           ) -> Tensor:
    """w∧·(a ∧ b) + w∨·(a ∨ b) with (w∧, w∨) = softmax(logits) (or one-hot when hard)."""
    if hard:
        return torch.where(
            logits[..., 0] >= logits[..., 1], torch.minimum(a, b), torch.maximum(a, b)
        )
    # soft-min2 = a·s + b·(1 − s) and soft-max2 = a·(1 − s) + b·s share s = σ(h(b − a)), so
    # w∧·min + w∨·max = b + (a − b)·u with u = w∨ + (w∧ − w∨)·s: one sigmoid, five ops
    w = gate_weights(logits, straight)
    d = a - b
    u = torch.sigmoid(d * -h).mul(w[..., 0] - w[..., 1]).add(w[..., 1])
    return torch.addcmul(b, d, u)


class _SoftMinTree(torch.autograd.Function):
    """The ``tree`` aggregation with every gate fixed to ∧, fused: level by level
    y = b + (a − b)·σ(−h(a − b)), the soft-min2 of neighbours (an odd last input passes
    through). The gates' ∨ weight e^−60 is below float32's resolution of these values, so
    this is the gated form's value; the backward is analytic (∂y/∂a = s − h·d·s·(1 − s),
    ∂y/∂b = 1 − ∂y/∂a) instead of autograd's graph of ~12 ops a level."""

    @staticmethod
    def forward(ctx, x: Tensor, h: float) -> Tensor:
        saved = []
        while x.shape[-1] > 1:
            n = x.shape[-1]
            pairs = n // 2
            a, b = x[..., 0 : 2 * pairs : 2], x[..., 1 : 2 * pairs : 2]
            d = a - b
            s = torch.sigmoid(d * -h)
            y = torch.addcmul(b, d, s)
            saved += [d, s]
            x = torch.cat([y, x[..., 2 * pairs :]], -1) if n % 2 else y
        ctx.save_for_backward(*saved)
        ctx.h = h
        return x[..., 0]

    @staticmethod
    def backward(ctx, gy: Tensor) -> tuple[Tensor, None]:
        saved, h = ctx.saved_tensors, ctx.h
        g = gy[..., None]
        for level in range(len(saved) // 2 - 1, -1, -1):
            d, s = saved[2 * level], saved[2 * level + 1]
            pairs = d.shape[-1]
            gl, rest = g[..., :pairs], g[..., pairs:]  # rest: the odd input passed through
            da = s - h * d * s * (1 - s)  # ∂y/∂a
            ga = gl * da
            out = torch.stack([ga, gl - ga], -1).flatten(-2)  # a, b interleaved
            g = torch.cat([out, rest], -1) if rest.shape[-1] else out
        return g, None


class Aggregation(nn.Module):
    """Gated ∧/∨ between neighbouring inputs, down to one value.

    ``chain``: the paper's left fold ((c1 ∘ c2) ∘ c3) ∘ …, n−1 gates applied in sequence.
    ``tree``: neighbours paired level by level (log₂ n levels, an odd one passes through),
    the same number of gates, vectorised per level.
    Gate logits: [M, n−1, 2] (∧, ∨); `and_logits()` lists every ∧ logit for the β step.
    """

    def __init__(
        self, members: int, inputs: int, mode: str, generator: torch.Generator,
        fixed_and: bool = False,
    ) -> None:
        super().__init__()
        if mode not in ("chain", "tree"):
            raise ValueError(f"aggregation mode {mode!r}: expected 'chain' or 'tree'")
        self.mode, self.inputs, self.fixed_and = mode, inputs, fixed_and
        self.gate = nn.Parameter(
            0.1 * torch.randn(members, max(inputs - 1, 1), 2, generator=generator)
        )
        self.fix_gates_()
        # tree: how many gates each level uses
        sizes, n = [], inputs
        while n > 1:
            sizes.append(n // 2)
            n = n - n // 2
        self.level_sizes = sizes

    def forward(self, x: Tensor, h: float, hard: bool = False) -> Tensor:
        # x: [M, B, n] → [M, B]
        if self.inputs == 1:
            return x[..., 0]
        if self.fixed_and and self.mode == "tree" and not hard and torch.is_grad_enabled():
            return _SoftMinTree.apply(x, h)  # training: the same values, one fused function
        g = self.gate[:, None]  # [M, 1, n-1, 2]
        if self.mode == "chain":
            z = x[..., 0]
            for i in range(1, self.inputs):
                z = _gated(z, x[..., i], g[:, :, i - 1], h, hard)
            return z
        used = 0
        while x.shape[-1] > 1:
            n = x.shape[-1]
            pairs = n // 2
            a, b = x[..., 0 : 2 * pairs : 2], x[..., 1 : 2 * pairs : 2]
            y = _gated(a, b, g[:, :, used : used + pairs], h, hard)
            used += pairs
            x = torch.cat([y, x[..., 2 * pairs :]], -1) if n % 2 else y
        return x[..., 0]

    def and_logits(self) -> Tensor:
        return self.gate[..., 0]

    @torch.no_grad()
    def fix_gates_(self) -> None:
        """``fixed_and``: every gate back to `AND_LOGITS` (after every optimiser step)."""
        if self.fixed_and:
            self.gate.copy_(self.gate.new_tensor(AND_LOGITS).expand_as(self.gate))


# ------------------------------------------------------------------------------ the network


class ScoringLogicNetwork(nn.Module):
    """An ensemble of M SLN members over a shared predicate layer with per-member θ.

    forward(signals [B, T, S]) → (score [B], member_scores [B, M]).
    """

    def __init__(
        self,
        predicate_layer: nn.Module,
        *,
        members: int = 10,
        temporal_layers: int = 2,
        hardness: float = 10.0,
        aggregation: str = "tree",
        seed: int = 0,
        crisp_off: float = 0.0,
        crisp_and: float = 0.5,
        pairs: str = "all",
        aggregate_ops: str = "gated",
        gates: str = "soft",
        shared_inputs: bool = False,
    ) -> None:
        super().__init__()
        if shared_inputs and (gates != "straight" or temporal_layers > 2):
            raise ValueError("shared_inputs needs gates='straight' (a soft gate mixes its "
                             "options before the next layer, so they cannot be shared) and "
                             "at most 2 temporal layers (`_PathSelect`)")
        if pairs not in ("all", "driving"):
            raise ValueError(f"pairs {pairs!r}: expected 'all' or 'driving'")
        if aggregate_ops not in ("gated", "and"):
            raise ValueError(f"aggregate_ops {aggregate_ops!r}: expected 'gated' or 'and'")
        if gates not in ("soft", "straight"):
            raise ValueError(f"gates {gates!r}: expected 'soft' or 'straight'")
        self.aggregate_ops, self.gates = aggregate_ops, gates
        straight = gates == "straight"  # temporal, negation and pair gates
        if straight:  # the soft network already reads sign(w) and argmax: so must the crisp
            crisp_off, crisp_and = 0.0, 0.5
        gen = torch.Generator().manual_seed(seed)
        self.predicates = predicate_layer  # [B, T, S] → [M, B, T, P]
        p = predicate_layer.num_predicates
        self.pairs = pairs
        actions = None
        if pairs == "driving":
            actions = getattr(predicate_layer, "num_actions", None)
            if not actions:
                raise ValueError("pairs='driving' needs a predicate layer whose first "
                                 "predicates are actions (`PredicateLayer.num_actions` ≥ 1)")
        self.members, self.hardness = members, hardness
        # every member reads member 0's θ (`training.shared_theta`), so the predicates and
        # each temporal option (G, F, identity per layer) are computed once (`_shared_atoms`)
        self.shared_inputs = bool(shared_inputs)
        # training's pruning (`training.train.Pruning`): handed each soft training batch's
        # crisp path values [P, 9, B], already computed from the forward's predicates
        self.path_sink: Callable[[Tensor], None] | None = None
        self.crisp_off = float(crisp_off)  # hard mode: `PropositionalLayer.switched_off`
        self.crisp_and = float(crisp_and)  # hard mode: `PropositionalLayer.reads_and`
        self.temporal = nn.ModuleList(
            [
                TemporalLayer(members, p, last=(i == temporal_layers - 1), straight=straight)
                for i in range(temporal_layers)
            ]
        )
        for layer in self.temporal:  # start undecided but not uniform: members differ
            nn.init.normal_(layer.gate, std=0.5, generator=gen)
        self.propositional = PropositionalLayer(members, p, gen, actions, straight)
        clusters = len(self.propositional.j)
        fixed = aggregate_ops == "and"
        self.aggregate = Aggregation(members, clusters, aggregation, gen, fixed)
        self.ensemble = Aggregation(1, members, aggregation, gen, fixed)

    def member_scores(self, signals: Tensor, hard: bool = False) -> Tensor:
        """[M, B] scores of each member."""
        return self._clauses(self.atoms(signals, hard), hard)

    def atoms(self, signals: Tensor, hard: bool = False) -> Tensor:
        """The propositional layer's inputs, signals [B, T, S] → [M, P, B]: the predicates
        through the temporal layers."""
        rows = getattr(self.predicates, "predicate_major", None)
        if rows is None:  # any [B, T, S] → [M, B, T, P] module (tests use stand-ins)
            x = self.predicates(signals).permute(0, 3, 1, 2).contiguous()
        elif self.shared_inputs:
            return self._shared_atoms(rows(signals, first_member=True)[0], hard)
        else:
            x = rows(signals)  # [M, P, B, T]: no transpose
        for layer in self.temporal:
            x = layer(x, self.hardness, hard)  # [M, P, B, T] … last: [M, P, B]
        return x

    def temporal_selection(self, hard: bool = False) -> Tensor:
        """[M, P, 3^L] the weight of each path through the temporal layers (index: the ops
        G, F, id of layer 1, 2, … as base-3 digits, layer 1 first); straight gates: one-hot
        forward."""
        w = None
        for layer in self.temporal:
            g = (nn.functional.one_hot(layer.gate.argmax(-1), 3).to(layer.gate.dtype)
                 if hard else layer.weights())  # [M, P, 3]
            w = g if w is None else (w[..., :, None] * g[..., None, :]).flatten(-2)
        return w

    def _shared_atoms(self, x: Tensor, hard: bool) -> Tensor:
        """x [P, B, T] (member 0's predicates) → [M, P, B]. Every path through the temporal
        layers is computed once, [P, 3^L, B], and each member selects its own (straight gates
        select one path, so the forward equals the per-member layers'). The gates' gradient
        is the selected path's cotangent times each alternative path's value
        (docs/method.md §3)."""
        if len(self.temporal) == 2 and hard:  # crisp: 4 distinct values, no scan (`_hard_paths`)
            return self.atoms_from_paths(_hard_paths(x))
        h = self.hardness
        cur = x[:, None]  # [P, K = 1, B, T]
        if len(self.temporal) == 2 and not hard and torch.is_grad_enabled():
            if self.path_sink is not None:
                self.path_sink(_hard_paths(x.detach()))
            g, f = _SuffixGF.apply(cur, h)
            opts = torch.cat([g, f, cur], 1)  # [P, 3, B, T]: layer 1's G, F, identity
            g, f = _ReduceGF.apply(opts, h)
            paths = torch.stack([g, f, opts[..., 0]], 2)  # [P, 3 (layer 1), 3 (layer 2), B]
            w1, w2 = (layer.weights() for layer in self.temporal)
            return _PathSelect.apply(w1, w2, paths, _path_q(opts.detach(), h))
        for layer in self.temporal:
            if layer.last:
                if hard:
                    g, f = cur.amin(-1), cur.amax(-1)
                elif torch.is_grad_enabled():
                    g, f = _ReduceGF.apply(cur, h)
                else:
                    g, f = soft_min(cur, -1, h), soft_max(cur, -1, h)
                cur = torch.stack([g, f, cur[..., 0]], 2).flatten(1, 2)  # [P, 3K, B]
            else:
                if hard:
                    g, f = _suffix_hard(cur, torch.minimum), _suffix_hard(cur, torch.maximum)
                elif torch.is_grad_enabled():
                    g, f = _SuffixGF.apply(cur, h)
                else:
                    g, f = suffix_soft_min_max(cur, h)
                cur = torch.stack([g, f, cur], 2).flatten(1, 2)  # [P, 3K, B, T]
        return torch.einsum("mpk,pkb->mpb", self.temporal_selection(hard), cur)

    def crisp_paths(self, signals: Tensor) -> Tensor:
        """Shared inputs with two temporal layers: signals [B, T, S] → the crisp value of
        every path through the temporal layers [P, 9, B] (`_hard_paths`), which
        `atoms_from_paths` turns into any gate setting's crisp atoms."""
        if not (self.shared_inputs and len(self.temporal) == 2):
            raise ValueError("crisp_paths needs shared inputs and 2 temporal layers")
        return _hard_paths(self.predicates.predicate_major(signals, first_member=True)[0])

    def atoms_from_paths(self, paths: Tensor) -> Tensor:
        """Crisp path values [P, 9, B] → the crisp atoms [M, P, B] of the members' current
        temporal gates (each member reads its argmax path)."""
        return torch.einsum("mpk,pkb->mpb", self.temporal_selection(True), paths)

    def _clauses(self, x: Tensor, hard: bool) -> Tensor:
        """Atoms [M, P, B] → member scores [M, B] (propositional layer, aggregation)."""
        c = self.propositional(x.transpose(1, 2), self.hardness, hard, self.crisp_off,
                               self.crisp_and)
        return self.aggregate(c, self.hardness, hard)  # [M, B]

    def logic(self, x: Tensor, hard: bool = False) -> Tensor:
        """The formula part: predicate values [M, B, T, P] → member scores [M, B]."""
        return self._logic(x.permute(0, 3, 1, 2).contiguous(), hard)

    def _logic(self, x: Tensor, hard: bool) -> Tensor:
        # x: [M, P, B, T], the predicate layer's own layout (time last for the scans)
        for layer in self.temporal:
            x = layer(x, self.hardness, hard)  # [M, P, B, T] … last: [M, P, B]
        return self._clauses(x, hard)

    def forward(self, signals: Tensor, hard: bool = False) -> tuple[Tensor, Tensor]:
        m = self.member_scores(signals, hard)  # [M, B]
        score = self.ensemble(m.T[None], self.hardness, hard)[0]  # [B]
        return score, m.T

    def aggregation_layers(self) -> list[Aggregation]:
        return [self.aggregate, self.ensemble]

    @torch.no_grad()
    def raise_and_weights(self, beta: float, w_max: float) -> None:
        """Algorithm 1's β step: every aggregation layer's ∧ weight w∧ ← min(w∧ + β, w_max)
        (gates fixed to ∧ stay as they are)."""
        for layer in self.aggregation_layers():
            if not layer.fixed_and:
                layer.gate[..., 0].add_(beta).clamp_(max=w_max)

    def fix_gates_(self) -> None:
        """The gates fixed by the structure back to their constants (after every step)."""
        self.propositional.fix_gates_()
        for layer in self.aggregation_layers():
            layer.fix_gates_()


def num_clusters(p: int, actions: int | None = None) -> int:
    """Pairs of the propositional layer: C(P, 2), or C(A, 2) + A·(P − A) with ``actions``."""
    if actions is None:
        return math.comb(p, 2)
    return math.comb(actions, 2) + actions * (p - actions)
