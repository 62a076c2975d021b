"""ONNX export of a trained ensemble: one graph, all M members fused, predicates inside.

``models/<type>/scorer.onnx`` (docs/architecture.md §4 ⚑; members that share θ with straight
gates: `_SharedLogicGraph`, the predicates and temporal paths once): input ``signals``
float32 [N, T, S] (N dynamic), outputs ``score`` float32 [N] and ``member_scores`` float32
[N, M]; opset 18; metadata_props ``scenario_type``, ``signal_names`` (JSON list),
``window_steps``, ``hz``, ``schema_version``, ``training_run_id`` (+ ``predicate_names``,
``members``). A second graph, ``predicates.onnx`` (``signals`` → ``predicates``
[N, M, T, P]), lets the runtime explain a
score with the crisp rules without slowing down scoring.

At export the onnxruntime outputs are compared with torch on fresh random windows and on real
windows; the largest absolute difference must be ≤ 1e−5 and is recorded.
"""

from __future__ import annotations

import json
import logging
import os
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from export.graph import OPSET, PARITY_TOL, SCHEMA_VERSION, random_windows, session
from export.graph import Nodes as _Nodes
from export.graph import save as _save
from export.graph import set_metadata as _set_metadata
from training.sln import ScoringLogicNetwork, gate_weights

logger = logging.getLogger(__name__)



class _Scores(nn.Module):
    def __init__(self, model: ScoringLogicNetwork) -> None:
        super().__init__()
        self.model = model

    def forward(self, signals: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.model(signals)


SHIFT_FREE_MAX_HARDNESS = 40.0  # e^{±h·x} for x ∈ [−1, 1]: sums of 80 terms stay < 2e19


class _PredicateGraph(_Nodes):
    """The predicate layer (`features.predicates.layer.PredicateLayer`: rows a·s + c + b·θ, the
    general predicates' min over a clause's terms and max over clauses, tanh) as ONNX
    nodes: signals [N, T, S] → ``x_rev`` [M, T', P, N], time reversed (index T − 1 is t = 0),
    each member's clamped θ folded into constants. The predicates lie in the layer's
    internal order (the one-term rows, then the general ones): predicate p at index
    ``position[p]``; the logic graphs read them through that permutation instead of a
    gather back to the catalogue order.

    * written node by node in milliseconds, not by torch.export, whose import and trace
      take seconds a type (docs/tuning.md, "ONNX graphs written node by node").
    * the training layer's layout, [S, N·T'] and then [M, rows, N·T']: every row is one
      Gather of that small tensor, scaled there, and meets the members' constants only in
      the Add that broadcasts it to all members, along the long N·T' axis; no gather back to
      the catalogue order (the layouts tried: docs/tuning.md, "Predicate graph layout").
    """

    prefix = "p"

    def __init__(self, layer, steps: int, signals: str = "signals", reverse: bool = True
                 ) -> None:
        """``reverse`` False: time in its natural order (index 0 is t = 0)."""
        super().__init__()
        self.steps, self.reverse = steps, reverse
        with torch.no_grad():
            self.output = self._build(layer, signals)

    @staticmethod
    def applies(model: ScoringLogicNetwork) -> bool:
        """The catalogue's predicate layer with one θ per member (a shared θ, or a stand-in
        layer, goes through torch.export of the training graph instead)."""
        from features.predicates.layer import PredicateLayer

        layer = model.predicates
        return isinstance(layer, PredicateLayer) and layer.members == model.members

    def _build(self, L, signals: str) -> str:
        ints = self.ints
        theta = L.theta  # [M, Θ], clamped to its ranges
        theta = torch.cat([theta, theta.new_ones(theta.shape[0], 1)], 1)  # + the constant-1 slot
        m = theta.shape[0]
        steps = self.steps
        s = (self.op("Slice", signals, ints([-1]), ints([-(2**63)]), ints([1]), ints([-1]))
             if self.reverse else signals)
        s = self.op("Reshape", s, ints([-1, len(L.signal_names)]))
        s = self.op("Transpose", s, perm=[1, 0])  # [S, N·T'], time reversed if self.reverse
        if len(L.abs_channels):  # rows S…: |channel| where a term reads |s|
            s = self.op("Concat", s, self.op("Abs", self.op(
                "Gather", s, ints(L.abs_channels.numpy()), axis=0)), axis=0)

        def rows(prefix: str, sel: slice = slice(None)) -> str:  # a·s + (c + b·θ): [M, R, N·T']
            x, a = getattr(L, f"{prefix}_x")[sel], getattr(L, f"{prefix}_a")[sel, 0]
            th = theta.index_select(1, getattr(L, f"{prefix}_theta")[sel])  # [M, R]
            cm = getattr(L, f"{prefix}_c")[sel, 0] + getattr(L, f"{prefix}_b")[sel, 0] * th
            v = self.op("Mul", self.op("Gather", s, ints(x.numpy()), axis=0),
                        self.const(a.numpy().reshape(-1, 1)))  # [R, N·T']
            return self.op("Add", v, self.const(cm.numpy().reshape(m, -1, 1)))

        def reduce(what: str, x: str, kind: str) -> str:  # `PredicateLayer._reduce`, axis 1
            single, width = getattr(L, f"{what}_single"), getattr(L, f"_{what}_width")
            parts = [self.op("Gather", x, ints(single.numpy()), axis=1)] if len(single) else []
            if width:
                multi = getattr(L, f"{what}_multi").numpy()
                y = self.op("Reshape", self.op("Gather", x, ints(multi), axis=1),
                            ints([0, len(multi) // width, width, -1]))
                parts.append(self.op(kind, y, ints([2]), keepdims=0))
            return parts[0] if len(parts) == 1 else self.op("Concat", *parts, axis=1)

        n_bulk = len(L.bulk_x)
        out = [rows("bulk")] if n_bulk else []
        self.position = np.arange(L.num_predicates)
        if L.has_general:
            n_gen, n_extra = len(L.gen_x), L.n_extra
            terms = [rows("gen", slice(0, n_gen - n_extra))] if n_gen > n_extra else []
            if n_extra:  # + b2·θ·s2 + e·max(σ·q, 0)²/θ
                th = theta.index_select(1, L.extra_theta)  # [M, E]
                b2 = (L.extra_b2[:, 0] * th).numpy().reshape(m, -1, 1)
                y = self.op("Mul", self.op("Gather", s, ints(L.extra_y.numpy()), axis=0),
                            self.const(b2))  # [M, E, N·T']
                q = self.op("Relu", self.op("Mul", self.op(
                    "Gather", s, ints(L.extra_q.numpy()), axis=0),
                    self.const(L.extra_sq.numpy().reshape(-1, 1))))  # [E, N·T']
                qq = self.op("Mul", self.op("Mul", q, self.const(
                    L.extra_e.numpy().reshape(-1, 1))), q)  # e·q·q
                div = theta.index_select(1, L.extra_div).numpy().reshape(m, -1, 1)
                extra = self.op("Add", y, self.op("Div", qq, self.const(div)))
                terms.append(self.op("Add", rows("gen", slice(n_gen - n_extra, n_gen)), extra))
            terms = terms[0] if len(terms) == 1 else self.op("Concat", *terms, axis=1)
            out.append(reduce("pred", reduce("clause", terms, "ReduceMin"), "ReduceMax"))
            self.position = L.final_order.numpy()
        x = out[0] if len(out) == 1 else self.op("Concat", *out, axis=1)
        x = self.op("Reshape", self.op("Tanh", x), ints([0, 0, -1, steps]))  # [M, P, N, T']
        self.time_last = x  # the same values [M, P, N, T'] (the compiled rules read these)
        return self.op("Transpose", x, perm=[0, 3, 1, 2])  # [M, T', P, N], internal order

    def model(self, n_signals: int, members: int, batch: str = "N"):
        """A ModelProto: input ``signals`` [N, T, S], output ``x_rev`` [M, T', P, N]."""
        steps = self.steps
        from onnx import TensorProto, helper

        if not any(n.output[0] == "x_rev" for n in self.nodes):  # a second call: already there
            self.nodes.append(helper.make_node("Identity", [self.output], ["x_rev"]))
        return super().model(
            "flora_scorer",
            [helper.make_tensor_value_info("signals", TensorProto.FLOAT,
                                           [batch, steps, n_signals])],
            [helper.make_tensor_value_info("x_rev", TensorProto.FLOAT,
                                           [members, steps, len(self.position), batch])])


class _LogicGraph(_Nodes):
    """The formula part of the deployed scorer, written as ONNX nodes: predicates
    [M, T', P, N] → ``score`` [N], ``member_scores`` [N, M]. The same function as
    ``model(signals)`` (the export's parity check holds it to 1e−5), written node by node:

    * written node by node in milliseconds, not by tracing the ~700-node member loop with
      torch.export (docs/tuning.md, "ONNX graphs written node by node").
    * constants folded at export: softmaxed gates, tanh of the negation weights, w∧ − w∨.
    * time reversed and first: a reverse cumulative sum is a plain CumSum along axis 1,
      which onnxruntime runs faster than a triangular MatMul.
    * member by member through the temporal layers: each member's [T, P, N] block (400 KB
      at N = 15, P = 83) stays in cache through the ~20 elementwise passes, where the whole
      [M, T, P, N] tensor (4 MB) would go to memory on each.
    * broadcasts onnxruntime runs fast: the first layers' gates expanded to [1, 1, P, N]
      (they broadcast over time only), the last layer's sums over time as MatMuls with a row
      of ones, not a ReduceSum over that outer axis.
    * pairs last in the propositional layer ([M, N, C]): its gates broadcast as rows; both
      inputs of every pair come from one Gather along P; the clusters are stored in
      `tree_order`, so every tree level pairs contiguous halves instead of strided slices.
    * no max shift inside the exponentials: predicates and the temporal layers' outputs lie
      in [−1, 1], so for h ≤ 40 e^{±h·x} neither overflows nor leaves float32's normal
      range, and e^{−h·x} = 1 / e^{h·x}.

    The speed of each choice: docs/tuning.md, "Logic graph arrangement".
    """

    def __init__(self, model: ScoringLogicNetwork, x: str, steps: int, batch_dim: str,
                 position: np.ndarray | None = None) -> None:
        """``x`` [M, T', P, N] holds predicate p at index ``position[p]`` of its P axis (the
        predicate graph's internal order; default: the catalogue order)."""
        super().__init__()
        self.steps, self.batch_dim, self.members = steps, batch_dim, model.members
        p = model.predicates.num_predicates
        self.position = np.arange(p) if position is None else np.asarray(position)
        self.stored = np.argsort(self.position)  # the predicate at each stored index
        with torch.no_grad():
            self._build(model, x)

    @staticmethod
    def applies(model: ScoringLogicNetwork) -> bool:
        return _PredicateGraph.applies(model) and 0 < model.hardness <= SHIFT_FREE_MAX_HARDNESS

    def _pair(self, a: str, b: str, logits: torch.Tensor, straight: bool = False) -> str:
        """One gated ∧/∨ of a and b, ``logits`` [..., 2] broadcast against them:
        `training.sln._gated`, b + (a − b)·u with u = σ(−h·(a − b))·(w∧ − w∨) + w∨."""
        w = gate_weights(logits, straight).numpy()  # [..., 2]
        d = self.op("Sub", a, b)
        u = self.op("Sigmoid", self.op("Mul", d, self.neg_h))
        u = self.op("Add", self.op("Mul", u, self.const(w[..., 0] - w[..., 1])),
                    self.const(w[..., 1]))
        return self.op("Add", b, self.op("Mul", d, u))

    def _aggregate(self, x: str, n: int, axis: int, logits: torch.Tensor, in_tree_order: bool
                   ) -> str:
        """`training.sln.Aggregation` of the n inputs along ``axis`` of ``x`` down to one (the
        axis kept, size 1). ``logits`` [..., n − 1, 2]: the gates, their pair axis at
        ``axis`` and size-1 axes where they broadcast against the inputs. A tree whose inputs
        are stored in `tree_order` pairs contiguous halves, cheaper than strided slices of the
        last axis (docs/tuning.md, "Logic graph arrangement")."""

        def take(start: int, end: int, step: int = 1) -> str:
            return self.op("Slice", x, self.ints([start]), self.ints([end]), self.ints([axis]),
                           self.ints([step]))

        if n == 1:
            return x
        if self.mode == "chain":  # the paper's left fold: n − 1 gates in sequence
            z = take(0, 1)
            for i in range(1, n):
                z = self._pair(z, take(i, i + 1), logits.narrow(axis, i - 1, 1))
            return z
        used = 0  # balanced tree: neighbours paired level by level, an odd one passes through
        while n > 1:
            pairs = n // 2
            if in_tree_order:  # slot q holds the pair tree_order(next level)[q]
                slots = torch.tensor(tree_order(n - pairs)[:pairs]) + used
                y = self._pair(take(0, pairs), take(pairs, 2 * pairs),
                               logits.index_select(axis, slots))
            else:
                y = self._pair(take(0, 2 * pairs, 2), take(1, 2 * pairs, 2),
                               logits.narrow(axis, used, pairs))
            used += pairs
            x = self.op("Concat", y, take(2 * pairs, n), axis=axis) if n % 2 else y
            n -= pairs
        return x

    def _time_sum(self, a: str) -> str:
        """[1, T', P, N] → [1, P, N]: the sum over time as one GEMV with a row of ones."""
        flat = self.op("Reshape", a, self.ints([self.steps, -1]))  # [T', P·N]
        return self.op("Reshape", self.op("MatMul", self.ones, flat), self.ints([1, self.p, -1]))

    def _build(self, model: ScoringLogicNetwork, x_all: str) -> None:
        m = model
        self.mode = m.aggregate.mode
        self.p = m.predicates.num_predicates
        self.ones = self.const(np.ones((1, self.steps)))
        self.neg_h = self.const(-m.hardness)
        x = self._temporal(m, x_all)  # [M, P, N]
        self._clauses(m, x, None)

    def _temporal(self, m: ScoringLogicNetwork, x_all: str) -> str:
        """Predicates [M, T', P, N] through the temporal layers → atoms [M, P, N]."""
        from onnx import helper

        n_members, p, h = m.members, self.p, self.const(m.hardness)
        n_axis = self.op("Slice", self.op("Shape", x_all), self.ints([3]), self.ints([4]))
        gate_shape = self.op("Concat", self.ints([1, 1, p]), n_axis, axis=0)  # [1, 1, P, N]
        self._n += 1  # one [1, T', P, N] block per member
        blocks = [f"sln/Split_{self._n}_{k}" for k in range(n_members)]
        self.nodes.append(helper.make_node("Split", [x_all, self.ints([1] * n_members)], blocks,
                                           axis=0))
        out = []
        for k, x in enumerate(blocks):
            for layer in m.temporal:
                g = layer.weights()[k].numpy()[self.stored]  # [P, 3]: G, F, identity
                up = self.op("Exp", self.op("Mul", x, h))  # weights of F; 1 / up those of G
                down = self.op("Reciprocal", up)
                if layer.last:  # t = 0: reductions over all steps → [1, P, N]
                    always = self.op("Div", self._time_sum(self.op("Mul", x, down)),
                                     self._time_sum(down))
                    eventually = self.op("Div", self._time_sum(self.op("Mul", x, up)),
                                         self._time_sum(up))
                    now = self.op("Gather", x, self.ints([self.steps - 1]), axis=1)  # t = 0
                    now = self.op("Reshape", now, self.ints([1, p, -1]))
                    gates = [self.const(g[:, i].reshape(1, p, 1)) for i in range(3)]
                else:  # suffix t' ≥ t: a prefix sum of the reversed sequence → [1, T', P, N]
                    axis = self.ints(1)
                    always = self.op("Div", self.op("CumSum", self.op("Mul", x, down), axis),
                                     self.op("CumSum", down, axis))
                    eventually = self.op("Div", self.op("CumSum", self.op("Mul", x, up), axis),
                                         self.op("CumSum", up, axis))
                    now = x
                    gates = [self.op("Expand", self.const(g[:, i].reshape(1, 1, p, 1)),
                                     gate_shape) for i in range(3)]  # [1, 1, P, N]
                y = self.op("Mul", always, gates[0])
                y = self.op("Add", y, self.op("Mul", eventually, gates[1]))
                x = self.op("Add", y, self.op("Mul", now, gates[2]))
            out.append(x)  # [1, P, N]
        return self.op("Concat", *out, axis=0)  # [M, P, N]

    def _clauses(self, m: ScoringLogicNetwork, x: str, gather: np.ndarray | None) -> None:
        """Atoms → ``score``, ``member_scores``: the propositional layer and the aggregations.
        ``x`` [M, P, N] (``gather`` None), or the rows [Q, N] that ``gather`` [M, P] indexes
        (each member's atom of each predicate, catalogue order)."""
        from onnx import helper

        n_members = m.members
        # propositional layer: every pair j < k, each input through tanh(w)·x, then ∧/∨. Both
        # inputs in one Gather along P, then pairs last ([M, N, 2C]): the gates broadcast as
        # rows, which onnxruntime runs fastest (docs/tuning.md, "Logic graph arrangement")
        prop = m.propositional
        neg = prop.literal_weights().detach().numpy()  # [M, C, 2]
        c = neg.shape[1]
        order = torch.tensor(tree_order(c) if self.mode == "tree" else range(c))
        pairs = torch.cat([prop.j[order], prop.k[order]])  # the clusters in tree order
        neg = neg[:, order.numpy()]
        if gather is None:
            both = self.op("Gather", x, self.ints(self.position[pairs.numpy()]), axis=1)
        else:  # one Gather of each member's rows: [M, 2C, N]
            both = self.op("Gather", x, self.ints(gather[:, pairs.numpy()]), axis=0)
        both = self.op("Transpose", both, perm=[0, 2, 1])  # [M, N, 2C]: a, then b
        both = self.op("Mul", both, self.const(neg.transpose(0, 2, 1).reshape(n_members, 1, 2 * c)))
        a, b = self.op("Slice", both, self.ints([0]), self.ints([c]), self.ints([2])), \
            self.op("Slice", both, self.ints([c]), self.ints([2 * c]), self.ints([2]))
        clusters = self._pair(a, b, prop.gate[:, None, order], prop.straight)  # [M, N, C]
        if bool(prop.pruned.any()):
            clusters = self._pruned_true(clusters, prop.pruned[:, order].numpy()[:, None])
        member = self._aggregate(clusters, c, 2, m.aggregate.gate[:, None], True)
        member = self.op("Reshape", member, self.ints([n_members, -1]))  # [M, N]
        score = self._aggregate(member, n_members, 0, m.ensemble.gate[0, :, None], False)
        self.nodes.append(helper.make_node("Reshape", [score, self.ints([-1])], ["score"]))
        self.nodes.append(helper.make_node("Transpose", [member], ["member_scores"], perm=[1, 0]))

    def _pruned_true(self, clusters: str, pruned: np.ndarray) -> str:
        """Pruned pairs read ⊤ (1): clusters·(1 − mask) + mask, exact for a 0/1 mask shaped to
        broadcast against ``clusters``."""
        mask = pruned.astype(np.float32)
        return self.op("Add", self.op("Mul", clusters, self.const(1.0 - mask)), self.const(mask))

    def attach(self, proto) -> None:
        """Append the nodes to ``proto`` (whose only output is the predicates the graph
        reads): its outputs become ``score`` [N] and ``member_scores`` [N, M]."""
        from onnx import TensorProto, helper

        graph = proto.graph
        graph.node.extend(self.nodes)
        graph.initializer.extend(self.inits)
        del graph.output[:]
        graph.output.extend([
            helper.make_tensor_value_info("score", TensorProto.FLOAT, [self.batch_dim]),
            helper.make_tensor_value_info("member_scores", TensorProto.FLOAT,
                                          [self.batch_dim, self.members]),
        ])


class _SharedLogicGraph(_LogicGraph):
    """`_LogicGraph` for members that share θ with straight gates (``model.shared_inputs``):
    the predicates once, [1, T', P, N] (member 0's θ, `_shared_predicates_proto`),
    and each path through the temporal layers that some member's kept pair reads, once
    (straight gates select one path per member and predicate: the training network's
    `_shared_atoms`); a pruned pair reads ⊤ whatever its inputs, so the paths only pruned
    pairs read are not computed (their inputs point at row 0). Then the propositional layer
    and the aggregations of `_LogicGraph`, each member gathering its atoms from those rows."""

    @staticmethod
    def applies(model: ScoringLogicNetwork) -> bool:
        return (_LogicGraph.applies(model) and bool(getattr(model, "shared_inputs", False))
                and model.gates == "straight" and len(model.temporal) <= 2)

    def _build(self, model: ScoringLogicNetwork, x_all: str) -> None:
        m = model
        self.mode = m.aggregate.mode
        p, steps = m.predicates.num_predicates, self.steps
        self.p = p
        self.neg_h = self.const(-m.hardness)
        h = self.const(m.hardness)
        # each member's path per predicate (catalogue order): base-3 digits G, F, identity
        ops = [layer.gate.argmax(-1).numpy() for layer in m.temporal]  # [M, P] each
        while len(ops) < 2:  # one layer: the identity first
            ops.insert(0, np.full_like(ops[0], 2))
        prop = m.propositional
        live = np.zeros((m.members, p), bool)  # predicates some kept pair of the member reads
        keep = ~prop.pruned.numpy()  # [M, C]
        for col in (prop.j.numpy(), prop.k.numpy()):
            for k in range(m.members):
                live[k, col[keep[k]]] = True
        # [T, P, N] (time first, natural order, stored order): suffix sums (CumSum reversed)
        # and sums over time along the outer axis, vectorised over the contiguous rows; no
        # reversed copy of the signals (a Slice with step −1 was a twentieth of the graph)
        base = self.op("Reshape", x_all, self.ints([steps, p, -1]))
        paths = sorted({(int(self.position[q]), int(ops[0][k, q]), int(ops[1][k, q]))
                        for k in range(m.members) for q in range(p) if live[k, q]})
        if not paths:  # everything pruned: the score is 1 whatever the atoms read
            paths = [(0, 2, 2)]

        def exp_weights(x: str, op: int) -> str:  # e^{−h·x} (G) or e^{h·x} (F)
            return self.op("Exp", self.op("Mul", x, h if op == 1 else self.neg_h))

        # layer 1 per (row, op): G, F (suffix soft min / max) or the identity
        first = {}
        for a in (0, 1):
            rows = sorted({r for r, op, _ in paths if op == a})
            if not rows:
                continue
            x = self.op("Gather", base, self.ints(rows), axis=1)  # [T', R, N]
            w = exp_weights(x, a)
            axis = self.ints(0)
            y = self.op("Div", self.op("CumSum", self.op("Mul", x, w), axis, reverse=1),
                        self.op("CumSum", w, axis, reverse=1))
            first.update({(r, a): (y, i) for i, r in enumerate(rows)})
        # layer 2 (t = 0) per layer-1 output: G, F (soft min / max over time) or t = 0
        parts, row_of = [], {}
        for a in (2, 0, 1):
            for b in (0, 1, 2):
                chosen = [(r, aa, bb) for r, aa, bb in paths if aa == a and bb == b]
                if not chosen:
                    continue
                if a == 2:
                    y = self.op("Gather", base, self.ints([r for r, _, _ in chosen]), axis=1)
                else:
                    y = self.op("Gather", first[(chosen[0][0], a)][0], self.ints(
                        [first[(r, a)][1] for r, _, _ in chosen]), axis=1)  # [T', q, N]
                if b == 2:
                    y = self.op("Gather", y, self.ints(0), axis=0)  # t = 0: [q, N]
                else:
                    w = exp_weights(y, b)
                    y = self.op("Div", self.op("ReduceSum", self.op("Mul", y, w),
                                               self.ints([0]), keepdims=0),
                                self.op("ReduceSum", w, self.ints([0]), keepdims=0))
                parts.append(y)
                row_of.update({c: len(row_of) + i for i, c in enumerate(chosen)})
        rows = parts[0] if len(parts) == 1 else self.op("Concat", *parts, axis=0)  # [Q, N]
        gather = np.zeros((m.members, p), np.int64)  # dead (pruned-only) atoms: row 0
        for k in range(m.members):
            for q in range(p):
                key = (int(self.position[q]), int(ops[0][k, q]), int(ops[1][k, q]))
                if live[k, q]:
                    gather[k, q] = row_of[key]
        self._clauses(m, rows, gather)


class _Predicates(nn.Module):
    def __init__(self, model: ScoringLogicNetwork) -> None:
        super().__init__()
        self.layer = model.predicates

    def forward(self, signals: torch.Tensor) -> torch.Tensor:
        return self.layer(signals).permute(1, 0, 2, 3)  # [M, N, T, P] → [N, M, T, P]


def tree_order(n: int) -> list[int]:
    """The storage order of a tree aggregation's n inputs in which every level pairs the
    first half with the second: level pairs (2i, 2i + 1) are stored at slots q and p + q
    (p = n // 2, pair i = the next level's order[q]), an odd last input last. Each order
    ends with n − 1, so the odd input that passes through stays last on the next level."""
    if n == 1:
        return [0]
    p = n // 2
    nxt = tree_order(n - p)[:p]
    return [2 * i for i in nxt] + [2 * i + 1 for i in nxt] + ([n - 1] if n % 2 else [])


def _export(module: nn.Module, example: torch.Tensor, path: Path, outputs: list[str]) -> None:
    """torch.export → ONNX at ``path`` (atomic)."""
    module.eval()
    n = torch.export.Dim("N", min=1, max=100_000)
    tmp = path.with_name(f".{path.name}.tmp")
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        program = torch.onnx.export(
            module,
            (example,),
            dynamo=True,
            opset_version=OPSET,
            input_names=["signals"],
            output_names=outputs,
            dynamic_shapes={"signals": {0: n}},
            verbose=False,
        )
        program.save(str(tmp))
    os.replace(tmp, path)


def _export_scorer(
    model: ScoringLogicNetwork, example: torch.Tensor, path: Path, predicates_path: Path
) -> None:
    """scorer.onnx and predicates.onnx: `_PredicateGraph` (θ inside) then `_LogicGraph` for
    the rest of the scorer, and a gather + reverse + transpose of the same predicates for
    predicates.onnx; no torch.export. Where the graphs do not apply, both through
    torch.export of the training graph."""
    if not _LogicGraph.applies(model):
        _export(_Scores(model), example, path, ["score", "member_scores"])
        _export(_Predicates(model), example, predicates_path, ["predicates"])
        return
    proto, position = _predicates_proto(model, example.shape[1], example.shape[2])
    batch = proto.graph.input[0].type.tensor_type.shape.dim[0].dim_param or "N"
    preds = type(proto)()
    preds.CopyFrom(proto)
    _natural_predicates(preds, "x_rev", batch, model.members, position)
    _save(preds, predicates_path)
    if _SharedLogicGraph.applies(model):  # one θ: the predicates of member 0 only
        proto, position = _shared_predicates_proto(model, example.shape[1], example.shape[2])
        _SharedLogicGraph(model, "x_rev", example.shape[1], batch, position).attach(proto)
    else:
        _LogicGraph(model, "x_rev", example.shape[1], batch, position).attach(proto)
    _save(proto, path)


def _shared_predicates_proto(model: ScoringLogicNetwork, steps: int, n_signals: int):
    """(ModelProto signals → ``x_rev`` [1, T, P, N], member 0's predicates in natural time
    (the name kept: index 0 is t = 0 here), ``position``):
    the predicate graph of a one-member copy of the layer with member 0's θ
    (`_SharedLogicGraph`)."""
    from features.predicates.layer import PredicateLayer

    layer = model.predicates
    one = PredicateLayer(layer.names, layer.signal_names, members=1)
    with torch.no_grad():
        one.theta_raw.copy_(layer.theta[:1])
    g = _PredicateGraph(one, steps, reverse=False)
    return g.model(n_signals, 1), g.position


def _predicates_proto(model: ScoringLogicNetwork, steps: int, n_signals: int):
    """(ModelProto signals [N, steps, n_signals] → ``x_rev`` [M, T', P, N], ``position`` of
    each predicate on P)."""
    g = _PredicateGraph(model.predicates, steps)
    return g.model(n_signals, model.members), g.position


def _natural_predicates(proto, x_rev: str, batch: str, members: int,
                        position: np.ndarray) -> None:
    """Turn the graph whose output is ``x_rev`` [M, T', P, N] (predicate p at ``position[p]``)
    into predicates.onnx: output ``predicates`` [N, M, T, P], time and predicates in their
    natural order."""
    from onnx import TensorProto, helper, numpy_helper

    g = proto.graph
    for name, value in (("pred/start", [-1]), ("pred/end", [-(2**63)]), ("pred/axis", [1]),
                        ("pred/step", [-1]), ("pred/position", position)):
        g.initializer.append(numpy_helper.from_array(np.array(value, np.int64), name))
    g.node.extend([
        helper.make_node("Gather", [x_rev, "pred/position"], ["pred/natural"], axis=2),
        helper.make_node("Slice", ["pred/natural", "pred/start", "pred/end", "pred/axis",
                                   "pred/step"], ["pred/forward"]),  # time back: [M, T, P, N]
        helper.make_node("Transpose", ["pred/forward"], ["predicates"], perm=[3, 0, 1, 2]),
    ])
    del g.output[:]
    g.output.append(helper.make_tensor_value_info(
        "predicates", TensorProto.FLOAT, [batch, members, None, None]))


def parity(model: ScoringLogicNetwork, path: Path, inputs: list[np.ndarray]) -> float:
    """Largest |onnxruntime − torch| over both outputs and all ``inputs`` ([N, T, S] each)."""
    sess = session(path)
    worst = 0.0
    model.eval()
    for x in inputs:
        with torch.no_grad():
            s, m = model(torch.from_numpy(x))
        got_s, got_m = sess.run(["score", "member_scores"], {"signals": x})
        worst = max(
            worst, float(np.abs(got_s - s.numpy()).max()), float(np.abs(got_m - m.numpy()).max())
        )
    return worst


def export(
    model: ScoringLogicNetwork,
    out_dir: Path,
    meta: dict,
    real: np.ndarray | None = None,
    seed: int = 0,
) -> dict:
    """Write scorer.onnx and predicates.onnx into ``out_dir``; returns the parity report.

    ``meta``: scenario_type, signal_names, window_steps, hz, training_run_id, predicate_names.
    Raises ``RuntimeError`` if onnxruntime and torch differ by more than 1e−5.
    """
    from features.catalogue import SIGNALS

    out_dir.mkdir(parents=True, exist_ok=True)
    steps = int(meta["window_steps"])
    s = len(meta["signal_names"])
    caps = np.array([sig.cap if sig.cap is not None else 10.0 for sig in SIGNALS], np.float32)[:s]
    example = torch.from_numpy(random_windows(3, steps, caps, seed))
    scorer, preds = out_dir / "scorer.onnx", out_dir / "predicates.onnx"
    _export_scorer(model, example, scorer, preds)
    props = {
        "scenario_type": str(meta["scenario_type"]),
        "signal_names": json.dumps(list(meta["signal_names"])),
        "window_steps": str(steps),
        "hz": str(meta["hz"]),
        "schema_version": str(SCHEMA_VERSION),
        "training_run_id": str(meta.get("training_run_id") or ""),
        "predicate_names": json.dumps(list(meta["predicate_names"])),
        "members": str(model.members),
    }
    _set_metadata(scorer, props)
    _set_metadata(preds, props)
    checks = [random_windows(n, steps, caps, seed + n) for n in (1, 37, 256)]
    if real is not None and len(real):
        checks.append(np.array(real[:256], dtype=np.float32))  # a writable copy (torch reads it)
    diff = parity(model, scorer, checks)
    sess = session(preds)
    with torch.no_grad():
        want = model.predicates(torch.from_numpy(checks[1])).permute(1, 0, 2, 3).numpy()
    diff_p = float(np.abs(sess.run(["predicates"], {"signals": checks[1]})[0] - want).max())
    report = {
        "max_abs_diff": diff,
        "max_abs_diff_predicates": diff_p,
        "tolerance": PARITY_TOL,
        "checked_windows": int(sum(len(c) for c in checks)),
        "real_windows": int(0 if real is None else min(len(real), 256)),
        "opset": OPSET,
    }
    if diff > PARITY_TOL or diff_p > PARITY_TOL:
        raise RuntimeError(
            f"{scorer}: onnxruntime differs from torch by {max(diff, diff_p):.2e} "
            f"(tolerance {PARITY_TOL:g})"
        )
    return report
