"""The vectorised torch `PredicateLayer`: a subset of the catalogue evaluated on signal tensors,
all predicates at once, the same graph in training, in the ONNX export and in the scorer."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import torch
from torch import Tensor, nn

from features.catalogue import SIGNAL_NAMES
from features.predicates.library import select
from features.predicates.terms import Predicate, Term


def _idx(values: Iterable[int]) -> Tensor:
    return torch.tensor(list(values), dtype=torch.long)


def _f32(values: Iterable[float]) -> Tensor:
    return torch.tensor(list(values), dtype=torch.float32)


class PredicateLayer(nn.Module):
    """Evaluates a subset of the catalogue on signal tensors, all predicates at once.

    ``forward(signals [B, T, S]) → [B, T, P]`` (or ``[M, B, T, P]`` with ``members=M``: one θ
    set per ensemble member, all computed together), contiguous. P follows `names`; S follows
    `signal_names` (default: the catalogue's channel order). θ is one raw parameter
    ``theta_raw`` (``[Θ]``, or ``[M, Θ]``; order `theta_names`), clamped to each θ's range in
    forward; `clamp_()` projects it in place (call it after an optimiser step).

    Vectorisation. Steps are flattened to R = B·T columns laid out last (``[.., rows, R]``), so
    every gather copies contiguous rows; the input rows are the channels plus |channel| for
    those read as |s|. Each term is one row ``a·x + c + b·θ`` (k, the term weight and the
    inequality's sign are folded into a, b, c), in two paths:

    * bulk — the predicates that are one plain term (68 of the 83): output row j directly;
    * general — the terms of the others: rows ``a·x + c + b·θ``, the θ·signal terms adding
      ``b2·θ·s2`` and the braking-distance terms ``e·max(σ·q, 0)²/θ`` (these few rows last);
      then clauses take the min over their terms and predicates the max over their clauses
      (single-entry groups are gathered; the others are gathered into a padded ``[groups,
      width]`` table, padding repeating an entry, which min/max ignore, and reduced), and the
      results replace their rows of the bulk.

    Only standard ops and no control flow on tensor values: exports to ONNX as it is. Inputs
    must be finite (the catalogue's caps make them so).
    """

    def __init__(
        self,
        names: Sequence[str],
        signal_names: Sequence[str] = SIGNAL_NAMES,
        members: int | None = None,
        jitter: float = 0.0,
        seed: int = 0,
    ) -> None:
        super().__init__()
        self.predicates = select(names)
        self.names = tuple(p.name for p in self.predicates)
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"PredicateLayer: duplicate predicate names in {list(names)}")
        self.signal_names = tuple(signal_names)
        channel = {s: i for i, s in enumerate(self.signal_names)}
        missing = sorted({s for p in self.predicates for s in p.signals} - set(channel))
        if missing:
            users = [p.name for p in self.predicates if set(p.signals) & set(missing)]
            raise ValueError(f"PredicateLayer: the input signal order lacks {missing} "
                             f"(read by {users})")
        self.members = members

        # θ: one vector, plus a constant-1 slot (index Θ) for terms without θ
        self.theta_specs = tuple((p, t) for p in self.predicates for t in p.thetas)
        self.theta_names = tuple(f"{p.name}.{t.name}" for p, t in self.theta_specs)
        slot = {(p.name, t.name): i for i, (p, t) in enumerate(self.theta_specs)}
        one = len(self.theta_specs)
        init = _f32(t.init for _, t in self.theta_specs)
        self._const("theta_lo", _f32(t.lo for _, t in self.theta_specs))
        self._const("theta_hi", _f32(t.hi for _, t in self.theta_specs))
        raw = init.clone() if members is None else init.expand(members, one).clone()
        if members is not None and jitter > 0:
            gen = torch.Generator().manual_seed(seed)
            noise = torch.randn(members, one, generator=gen)
            raw = raw + jitter * (self.theta_hi - self.theta_lo) * noise
            raw = torch.minimum(torch.maximum(raw, self.theta_lo), self.theta_hi)
        self.theta_raw = nn.Parameter(raw)

        # input rows: the S channels, then |channel| for each channel some term reads as |s|
        terms = [t for p in self.predicates for c in p.clauses for t in c]
        abs_channels = list(dict.fromkeys(channel[t.signal] for t in terms if t.absolute))
        self._const("abs_channels", _idx(abs_channels))
        row = {(c, False): c for c in range(len(self.signal_names))}
        row |= {(c, True): len(self.signal_names) + i for i, c in enumerate(abs_channels)}

        def coefficients(p: Predicate, t: Term) -> dict[str, Any]:
            g = p.scale * t.weight * t.sign  # the term's value = g·(lhs − rhs)
            th_slot = slot[(p.name, t.theta)] if t.theta else one
            return {
                "x": row[(channel[t.signal], t.absolute)], "a": g, "c": -g * t.const,
                "theta": th_slot,
                "b": -g * t.coef if t.theta and not (t.times or t.stopping) else 0.0,
                "b2": -g * t.coef if t.times else 0.0,
                "y": channel[t.times] if t.times else 0,
                "q": channel[t.stopping] if t.stopping else 0, "sq": t.stop_sign,
                "e": -g / 2.0 if t.stopping else 0.0,
                "div": th_slot if t.stopping else one,
            }

        bulk: list[dict[str, Any]] = []
        special: list[Predicate] = []
        for p in self.predicates:
            plain = len(p.clauses) == 1 and len(p.clauses[0]) == 1
            if plain and p.clauses[0][0].kind in ("linear", "abs"):
                bulk.append(coefficients(p, p.clauses[0][0]))
            else:  # computed by the general path
                special.append(p)
        self._register("bulk", bulk, "x a c theta b")

        self.has_general, self.n_extra = bool(special), 0
        if not special:
            return
        # general rows: plain terms first, then the n_extra θ·signal / braking-distance terms
        flat = [(p, t) for p in special for clause in p.clauses for t in clause]
        order = sorted(range(len(flat)), key=lambda i: flat[i][1].kind in ("scaled", "stopping"))
        general = [coefficients(*flat[i]) for i in order]
        position = {i: r for r, i in enumerate(order)}  # term number → general row
        self.n_extra = sum(flat[i][1].kind in ("scaled", "stopping") for i in order)
        self._register("gen", general, "x a c theta b")
        self._register("extra", general[len(general) - self.n_extra:], "theta b2 y q sq e div")

        clause_rows, pred_clauses, n = [], [], 0
        for p in special:
            pred_clauses.append([])
            for clause in p.clauses:
                pred_clauses[-1].append(len(clause_rows))
                clause_rows.append([position[n + k] for k in range(len(clause))])
                n += len(clause)
        clause_pos = self._table("clause", clause_rows)
        pred_pos = self._table("pred", [[clause_pos[c] for c in cs] for cs in pred_clauses])
        # [bulk rows; general results in internal order] → catalogue order: one gather, which
        # onnxruntime runs faster than an index_copy (docs/tuning.md, "Gather, not index_copy")
        internal = sorted(range(len(special)), key=lambda i: pred_pos[i])
        rank = {special[i].name: len(bulk) + r for r, i in enumerate(internal)}
        plain = iter(range(len(bulk)))
        self._const("final_order", _idx(rank[n] if n in rank else next(plain) for n in self.names))

    def _const(self, name: str, value: Tensor) -> None:
        """A constant table derived from the declarations (not saved: `state_dict()` holds only
        ``theta_raw``; rebuild the layer from its names to load one)."""
        self.register_buffer(name, value, persistent=False)

    def _register(self, prefix: str, rows: list[dict[str, Any]], keys: str) -> None:
        for key in keys.split():
            values = [r[key] for r in rows]
            if key in ("x", "theta", "y", "q", "div"):
                self._const(f"{prefix}_{key}", _idx(values))  # [N] row indices
            else:
                self._const(f"{prefix}_{key}", _f32(values)[:, None])  # [N, 1]

    def _table(self, what: str, groups: list[list[int]]) -> list[int]:
        """Index tables for group j = reduce(rows groups[j]); internally the single-entry
        groups come first, then the padded others. Returns each group's internal position."""
        singles = [j for j, g in enumerate(groups) if len(g) == 1]
        multis = [j for j, g in enumerate(groups) if len(g) > 1]
        width = max((len(groups[j]) for j in multis), default=1)
        padded = [i for j in multis for i in groups[j] + [groups[j][0]] * (width - len(groups[j]))]
        self._const(f"{what}_single", _idx(groups[j][0] for j in singles))
        self._const(f"{what}_multi", _idx(padded))
        setattr(self, f"_{what}_width", width if multis else 0)
        position = {j: i for i, j in enumerate(singles + multis)}
        return [position[j] for j in range(len(groups))]

    def _reduce(self, what: str, x: Tensor, op: str) -> Tensor:
        """[M, rows, R] → [M, groups, R] (internal order)."""
        out = x.index_select(1, getattr(self, f"{what}_single"))
        width = getattr(self, f"_{what}_width")
        if width:
            multi = x.index_select(1, getattr(self, f"{what}_multi")).unflatten(1, (-1, width))
            out = torch.cat([out, multi.amin(2) if op == "min" else multi.amax(2)], 1)
        return out

    @property
    def num_predicates(self) -> int:
        return len(self.names)

    @property
    def num_actions(self) -> int | None:
        """How many actions the layer has when they all come before the conditions (the
        catalogue order), else None (the driving pair space needs actions first)."""
        kinds = [p.kind for p in self.predicates]
        n = kinds.count("action")
        return n if all(k == "action" for k in kinds[:n]) else None

    @property
    def theta(self) -> Tensor:
        """θ clamped to its ranges, ``[Θ]`` or ``[M, Θ]``."""
        return torch.minimum(torch.maximum(self.theta_raw, self.theta_lo), self.theta_hi)

    @torch.no_grad()
    def clamp_(self) -> PredicateLayer:
        """Project the raw θ onto their ranges in place."""
        self.theta_raw.copy_(self.theta)
        return self

    def theta_monotone(self) -> dict[str, int]:
        """Predicate → +1 / −1 where its value rises / falls with its one θ at every input.

        A term's margin is sign·weight·(lhs − const − coef·θ), so it moves with θ as
        −sign·weight·coef; min (∧ over a clause's terms), max (∨ over clauses) and tanh keep a
        common direction. Listed: the predicates with one θ whose θ-terms are all linear and
        agree in direction (θ-free terms do not matter). Not listed: θ scaled by a signal or in
        a braking distance, or terms that disagree. The rules use it: ``p`` read with one
        member's θ implies ``p`` read with another's that it lies below of (export.rules).
        """
        out = {}
        for p in self.predicates:
            if len(p.thetas) != 1 or p.scale <= 0:
                continue
            directions = set()
            for term in (t for clause in p.clauses for t in clause if t.theta is not None):
                slope = -term.sign * term.weight * term.coef
                if term.kind in ("scaled", "stopping") or slope == 0:
                    directions.add(0)
                else:
                    directions.add(1 if slope > 0 else -1)
            if len(directions) == 1 and 0 not in directions:
                out[p.name] = directions.pop()
        return out

    def thetas(self) -> dict[str, dict[str, Any]]:
        """``"Pred.θ" → {value (a float, or a list over members), unit, init, range}``."""
        theta = self.theta.detach()
        values = (theta.T if theta.dim() == 2 else theta).tolist()
        return {
            name: {"value": v, "unit": t.unit, "init": t.init, "range": [t.lo, t.hi]}
            for name, (_, t), v in zip(self.theta_names, self.theta_specs, values, strict=True)
        }

    def forward(self, signals: Tensor) -> Tensor:
        """[B, T, S] → [B, T, P] (or [M, B, T, P] with members)."""
        out = self._rows(signals)  # [M, P, R]
        out = torch.tanh(out.transpose(1, 2).contiguous())  # [M, R, P]
        out = out.unflatten(1, signals.shape[:2])  # [M, B, T, P]
        return out if self.members is not None else out[0]

    def predicate_major(self, signals: Tensor, first_member: bool = False) -> Tensor:
        """[B, T, S] → [M, P, B, T] (M = 1 without members): the internal layout, no transpose
        (what the network's temporal scans want: time last). ``first_member``: member 0's θ
        only, [1, P, B, T] (members that share θ)."""
        return torch.tanh(self._rows(signals, first_member)).unflatten(2, signals.shape[:2])

    def _rows(self, signals: Tensor, first_member: bool = False) -> Tensor:
        """[B, T, S] → pre-tanh predicate values [M, P, R = B·T]."""
        _, _, n_sig = signals.shape
        s = signals.reshape(-1, n_sig).T  # [S, R] (a view)
        s = torch.cat([s, s.index_select(0, self.abs_channels).abs()], 0)  # [S + S_abs, R]
        theta = self.theta
        theta = theta.unsqueeze(0) if theta.dim() == 1 else theta  # [M, Θ]
        if first_member:  # member 0's values; the gradient spread over the members' rows
            mean = theta.mean(0, keepdim=True)  # (as each row's own would be), so Adam steps
            theta = theta[:1].detach() + (mean - mean.detach())  # every row alike
        theta = torch.cat([theta, theta.new_ones(theta.shape[0], 1)], 1)[..., None]  # [M,Θ+1,1]

        def rows(prefix: str) -> Tensor:  # a·x + c + b·θ → [M, N, R]
            th = theta.index_select(1, getattr(self, f"{prefix}_theta"))  # [M, N, 1]
            return torch.addcmul(getattr(self, f"{prefix}_c") + getattr(self, f"{prefix}_b") * th,
                                 getattr(self, f"{prefix}_a"),
                                 s.index_select(0, getattr(self, f"{prefix}_x")))

        out = rows("bulk")  # [M, P_bulk, R] (all P when none is general)
        if self.has_general:
            terms = rows("gen")  # [M, N, R]
            if self.n_extra:  # the last rows: + b2·θ·s2 + e·max(σ·q, 0)²/θ
                th = theta.index_select(1, self.extra_theta)  # [M, n_extra, 1]
                q = torch.relu(self.extra_sq * s.index_select(0, self.extra_q))
                extra = (self.extra_b2 * th * s.index_select(0, self.extra_y)
                         + self.extra_e * q * q / theta.index_select(1, self.extra_div))
                n_plain = terms.shape[1] - self.n_extra
                terms = torch.cat([terms[:, :n_plain], terms[:, n_plain:] + extra], 1)
            clauses = self._reduce("clause", terms, "min")  # [M, C, R]
            special = self._reduce("pred", clauses, "max")  # [M, P_general, R]
            out = torch.cat([out, special], 1).index_select(1, self.final_order)  # [M, P, R]
        return out
