"""The crisp rules as an ONNX graph: the trained network in hard mode (argmax of every
selection gate, sign of every negation weight, exact min/max) over the deployed scorer's
predicate graph. The evaluation's crisp scorer runs it (`crisp_scorer`); it is built in memory
from ``ensemble.pt`` in milliseconds, not shipped as a file.
"""

from __future__ import annotations

import numpy as np
import torch

from export.onnx import _LogicGraph, _PredicateGraph, _predicates_proto, tree_order
from training.sln import ScoringLogicNetwork


class _CrispGraph(_LogicGraph):
    """The crisp reading of the formula part (``model(signals, hard=True)``, the extracted
    rules before simplification) as ONNX nodes over the same predicates [M, T', P, N]:
    argmax of every selection gate, sign of every negation weight (with the model's
    ``crisp_off`` / ``crisp_and`` readings), exact min/max. The evaluation's crisp scorer
    runs it (`crisp_scorer`); torch eager in hard mode was its slowest scorer.

    * members and predicates flattened into the outer axis, [M·P, T', N]: each temporal
      operator runs once, on the rows whose gate selects it, gathered as contiguous blocks
      (one Gather each, along the outer axis: docs/tuning.md, "Crisp graph"), concatenated
      in that order; the next gather's indices go through the permutation, so no Gather
      restores it.
    * G and F over t' ≥ t (no CumMin / CumMax op in ONNX): a prefix min / max of the
      reversed sequence in ⌈log₂ T⌉ doubling steps, min(y, y shifted by s) with ±inf padding.
    * a switched-off literal reads as the negated other input of its pair: folded into the
      pair's gather indices and signs.
    """

    @staticmethod
    def applies(model: ScoringLogicNetwork) -> bool:
        return _PredicateGraph.applies(model)

    def _pair(self, a: str, b: str, logits: torch.Tensor) -> str:
        """`training.sln._gated` in hard mode: ∧ (min) where the ∧ logit is ≥ the ∨ one, else
        ∨ (max), as s·min(s·a, s·b) with s = ±1: exact, and faster in onnxruntime than a
        Where with a broadcast condition (docs/tuning.md, "Crisp graph")."""
        s = self.const(_and_sign(logits))
        return self.op("Mul", self.op("Min", self.op("Mul", a, s), self.op("Mul", b, s)), s)

    def _scan(self, y: str, kind: str) -> str:
        """Prefix min / max along axis 1 of [k, T', N] (the suffix G / F in natural time)."""
        pad = self.const(np.inf if kind == "Min" else -np.inf)
        s = 1
        while s < self.steps:
            head = self.op("Slice", y, self.ints([0]), self.ints([self.steps - s]), self.ints([1]))
            shifted = self.op("Pad", head, self.ints([0, s, 0, 0, 0, 0]), pad)
            y = self.op(kind, y, shifted)
            s *= 2
        return y

    def _build(self, model: ScoringLogicNetwork, x_all: str) -> None:
        from onnx import helper

        m = model
        self.mode = m.aggregate.mode
        n_members, p, steps = m.members, m.predicates.num_predicates, self.steps
        x = self.op("Transpose", x_all, perm=[0, 2, 1, 3])  # [M, P, T', N]
        x = self.op("Reshape", x, self.ints([n_members * p, steps, -1]))  # [M·P, T', N]
        at = (np.arange(n_members)[:, None] * p + self.position).ravel()  # row of member·P + p
        for layer in m.temporal:
            pick = layer.gate.argmax(-1).reshape(-1).numpy()  # [M·P]: 0 G, 1 F, 2 identity
            parts, cols = [], []
            for which in range(3):
                idx = np.flatnonzero(pick == which)
                if not len(idx):
                    continue
                rows = at[idx]
                y = x if np.array_equal(rows, np.arange(len(at))) else self.op(
                    "Gather", x, self.ints(rows), axis=0)
                if layer.last:  # t = 0 (index T' − 1, time reversed) → [k, N]
                    y = (self.op("ReduceMin", y, self.ints([1]), keepdims=0) if which == 0 else
                         self.op("ReduceMax", y, self.ints([1]), keepdims=0) if which == 1 else
                         self.op("Gather", y, self.ints(steps - 1), axis=1))
                elif which < 2:
                    y = self._scan(y, "Min" if which == 0 else "Max")
                parts.append(y)
                cols.append(idx)
            x = parts[0] if len(parts) == 1 else self.op("Concat", *parts, axis=0)
            at = np.argsort(np.concatenate(cols))
        # x: [M·P, N], row at[member·P + predicate]. Propositional layer: literal = sign · one
        # predicate of the member
        prop = m.propositional
        sign = torch.sign(prop.neg).numpy()  # [M, C, 2]
        c = sign.shape[1]
        ia = np.broadcast_to(prop.j.numpy(), (n_members, c)).copy()
        ib = np.broadcast_to(prop.k.numpy(), (n_members, c)).copy()
        ca, cb = sign[..., 0].copy(), sign[..., 1].copy()
        if m.crisp_off > 0:  # a = where(off_a, −b, a), then b = where(off_b, −a, b)
            off_a, off_b = (t.numpy() for t in prop.switched_off(m.crisp_off, m.crisp_and))
            ia, ca = np.where(off_a, ib, ia), np.where(off_a, -cb, ca)
            ib, cb = np.where(off_b, ia, ib), np.where(off_b, -ca, cb)
        # ∧ pairs: min(a, b); ∨ pairs: max = −min(−a, −b), the −1 folded into the literal signs
        s_pair = np.where(prop.reads_and(m.crisp_and).numpy(), 1.0, -1.0)  # [M, C]
        order = np.array(tree_order(c) if self.mode == "tree" else range(c))
        first = np.arange(n_members)[:, None] * p  # flat index of each member's predicate 0
        index = at[np.concatenate([(first + ia)[:, order].ravel(), (first + ib)[:, order].ravel()])]
        signs = np.concatenate([(s_pair * ca)[:, order].ravel(), (s_pair * cb)[:, order].ravel()])
        both = self.op("Transpose", self.op("Gather", x, self.ints(index), axis=0),
                       perm=[1, 0])  # [N, 2·M·C]
        both = self.op("Mul", both, self.const(signs[None]))
        mc = n_members * c
        a, b = (self.op("Reshape", self.op("Slice", both, self.ints([lo]), self.ints([lo + mc]),
                                           self.ints([1])), self.ints([-1, n_members, c]))
                for lo in (0, mc))  # [N, M, C] each
        clusters = self.op("Mul", self.op("Min", a, b), self.const(s_pair[:, order][None]))
        if bool(prop.pruned.any()):
            clusters = self._pruned_true(clusters, prop.pruned.numpy()[:, order][None])
        member = self._aggregate(clusters, c, 2, m.aggregate.gate[None], True)
        member = self.op("Reshape", member, self.ints([-1, n_members]))  # [N, M]
        score = self._aggregate(member, n_members, 1, m.ensemble.gate, False)  # [N, 1]
        self.nodes.append(helper.make_node("Reshape", [score, self.ints([-1])], ["score"]))
        self.nodes.append(helper.make_node("Identity", [member], ["member_scores"]))


def _and_sign(logits: torch.Tensor) -> np.ndarray:
    """+1 where a gate's ∧ logit is ≥ its ∨ logit (the hard ∧), else −1: [...] of [..., 2]."""
    return np.where((logits[..., 0] >= logits[..., 1]).numpy(), 1.0, -1.0).astype(np.float32)


def crisp_scorer(model: ScoringLogicNetwork, steps: int, n_signals: int):
    """The crisp scorer of ``model`` as an onnx ModelProto (``signals`` [N, ``steps``,
    ``n_signals``] → ``score`` [N], ``member_scores`` [N, M]): the deployed scorer's
    predicate graph with `_CrispGraph` for the logic, built in memory (milliseconds);
    ``None`` where the model's predicate layer has no such graph."""
    import onnx

    if not _CrispGraph.applies(model):
        return None
    proto, position = _predicates_proto(model, steps, n_signals)
    batch = proto.graph.input[0].type.tensor_type.shape.dim[0].dim_param or "N"
    _CrispGraph(model, "x_rev", steps, batch, position).attach(proto)
    onnx.checker.check_model(proto, full_check=True)
    return proto
