"""Benchmark: SLN training throughput (windows/s, one Adam step of batch 32 incl. the α/β steps)
for P = 40 and P = 83 predicates, M = 10 members, tree vs chain aggregation, and for P = 40 the
step of the configured method (params.yaml's `training`: driving pairs, straight gates, the
biases, with and without its pruning) on the per-member path and on the shared-input path
(members sharing θ read the predicates and temporal options once), against a naive reference
implementation (a Python loop over members, G/F through [T, T] masks) and the P = 40 tree step
(issue 23's baseline), all measured in the same run:

    .venv/bin/python benchmarks/bench_training.py [--steps 10] [--threads 2]

The first row runs with glibc's default malloc settings, the rest after
`common.allocator.retain_freed_memory()` (what every `flora` command does); the minor
page faults per step show the difference.
"""

from __future__ import annotations

import argparse
import resource
import time

import torch
from torch import nn

from common.allocator import retain_freed_memory
from features.catalogue import NUM_SIGNALS, SIGNAL_NAMES
from features.predicates import ACTION_NAMES, CONDITION_NAMES
from features.predicates.layer import PredicateLayer
from training.sln import ScoringLogicNetwork, pair_indices
from training.train import tighten_

T, B, M = 80, 32, 10


class NaiveSLN(nn.Module):
    """The straightforward implementation: one member at a time, G/F as softmax-weighted
    averages over explicit [T, T] masks, a left-fold chain of clusters."""

    def __init__(self, names: list[str], members: int, h: float) -> None:
        super().__init__()
        p = len(names)
        self.h = h
        self.preds = nn.ModuleList([PredicateLayer(names, SIGNAL_NAMES) for _ in range(members)])
        self.t_gates = nn.ParameterList(
            [nn.Parameter(torch.zeros(p, 3)) for _ in range(2 * members)]
        )
        j, k = pair_indices(p)
        self.j, self.k = j, k
        c = len(j)
        self.neg = nn.ParameterList([nn.Parameter(torch.ones(c, 2)) for _ in range(members)])
        self.gates = nn.ParameterList([nn.Parameter(torch.zeros(c, 2)) for _ in range(members)])
        self.agg = nn.ParameterList([nn.Parameter(torch.zeros(c - 1, 2)) for _ in range(members)])
        mask = torch.triu(torch.ones(T, T, dtype=torch.bool))
        self.register_buffer("mask", mask)

    def _soft(self, x: torch.Tensor, sign: float) -> torch.Tensor:  # x [B, P, T] → [B, P, T]
        logits = torch.where(self.mask, sign * self.h * x[..., None, :], torch.tensor(-torch.inf))
        return (torch.softmax(logits, -1) * x[..., None, :]).sum(-1)

    def forward(self, signals: torch.Tensor) -> torch.Tensor:
        scores = []
        for m in range(len(self.preds)):
            x = self.preds[m](signals).transpose(1, 2)  # [B, P, T]
            for layer in range(2):
                g = self.t_gates[2 * m + layer].softmax(-1)[None, :, :, None]
                x = (
                    g[..., 0, :] * self._soft(x, -1)
                    + g[..., 1, :] * self._soft(x, 1)
                    + g[..., 2, :] * x
                )
            x = x[..., 0]
            neg = torch.tanh(self.neg[m])
            a, b = x[:, self.j] * neg[:, 0], x[:, self.k] * neg[:, 1]
            w = self.gates[m].softmax(-1)
            lo = (
                a * torch.softmax(torch.stack([-self.h * a, -self.h * b]), 0)[0]
                + b * torch.softmax(torch.stack([-self.h * a, -self.h * b]), 0)[1]
            )
            hi = (
                a * torch.softmax(torch.stack([self.h * a, self.h * b]), 0)[0]
                + b * torch.softmax(torch.stack([self.h * a, self.h * b]), 0)[1]
            )
            c = w[:, 0] * lo + w[:, 1] * hi
            z = c[:, 0]
            wa = self.agg[m].softmax(-1)
            for i in range(1, c.shape[1]):
                zi = c[:, i]
                s_lo = torch.softmax(torch.stack([-self.h * z, -self.h * zi]), 0)
                s_hi = torch.softmax(torch.stack([self.h * z, self.h * zi]), 0)
                z = wa[i - 1, 0] * (z * s_lo[0] + zi * s_lo[1]) + wa[i - 1, 1] * (
                    z * s_hi[0] + zi * s_hi[1]
                )
            scores.append(z)
        return torch.stack(scores).min(0).values


def _faults() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def step_time(model: nn.Module, opt, x: torch.Tensor, steps: int, sln: bool
              ) -> tuple[float, float]:
    """(seconds, minor page faults) per step, after one untimed step."""
    def one() -> None:
        opt.zero_grad(set_to_none=True)
        out = model(x)
        s = out[0] if isinstance(out, tuple) else out
        (-s.mean()).backward()
        opt.step()
        if sln:
            tighten_(model, 1e-4)
            model.raise_and_weights(1e-2, 2.0)

    one()
    f0, t0 = _faults(), time.perf_counter()
    for _ in range(steps):
        one()
    return (time.perf_counter() - t0) / steps, (_faults() - f0) / steps


def driving_step_time(p: int, x: torch.Tensor, steps: int, prune: bool, shared: bool) -> float:
    """Seconds per step of the configured method (params.yaml's `training`: driving pairs,
    straight gates, shared θ, ∧ and temporal biases): `training.train.train_step`, with
    ``prune`` its pruning (`training.train.Pruning`, as training runs it) every `prune_every`
    steps on `prune_windows` windows, amortised. ``shared``: the shared-input network
    (predicates and temporal options once for all members, the pruning on the steps' own
    windows); else the per-member layers (the method's path before it: each pruning computes
    the predicates of a fresh draw)."""
    from pathlib import Path

    from common.config import load_config
    from training.train import Pruning, build_model, train_step

    cfg = load_config(Path(__file__).resolve().parents[1] / "params.yaml")
    t = cfg.training
    names = list(ACTION_NAMES) + list(CONDITION_NAMES[: p - len(ACTION_NAMES)])
    model = build_model(cfg, names)
    model.shared_inputs = shared
    opt = torch.optim.Adam(model.parameters(), lr=t.lr)
    pool = torch.randn(t.prune_windows, T, NUM_SIGNALS, generator=torch.Generator().manual_seed(1))
    pruning = Pruning(model, pool, t, torch.Generator().manual_seed(2))

    def one(i: int) -> None:
        if prune and i % t.prune_every == 0:
            pruning()
        train_step(model, opt, x, t)

    if prune:
        pruning()  # a run's first pruning (the ring's start), once per training
    one(1)
    t0 = time.perf_counter()
    for i in range(steps):
        one(i)
    return (time.perf_counter() - t0) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--threads", type=int, default=2, help="torch threads (target: 2 cores)")
    ap.add_argument("--naive-steps", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    x = torch.randn(B, T, NUM_SIGNALS)
    rows = []
    configured: dict[tuple[bool, bool], float] = {}
    tree40 = float("nan")  # today's step: P = 40, tree (issue 23's baseline)

    def sln(p: int, agg: str) -> tuple[nn.Module, torch.optim.Optimizer]:
        names = list(ACTION_NAMES) + list(CONDITION_NAMES[: p - len(ACTION_NAMES)])
        layer = PredicateLayer(names, SIGNAL_NAMES, members=M)
        model = ScoringLogicNetwork(layer, members=M, aggregation=agg, hardness=30.0)
        return model, torch.optim.Adam(model.parameters(), lr=1e-2)

    sec, faults = step_time(*sln(40, "tree"), x, args.steps, sln=True)  # glibc's defaults first
    rows.append((f"P=40, M={M}, tree, glibc malloc defaults", sec * 1e3, B / sec, "", faults))
    retained = retain_freed_memory()
    for p in (40, 83):
        names = list(ACTION_NAMES) + list(CONDITION_NAMES[: p - len(ACTION_NAMES)])
        for agg in ("tree", "chain"):
            steps = args.steps if agg == "tree" else max(2, args.steps // 5)
            sec, faults = step_time(*sln(p, agg), x, steps, sln=True)
            rows.append((f"P={p}, M={M}, {agg}", sec * 1e3, B / sec, None, faults))
        naive = NaiveSLN(names, M, 30.0)
        opt = torch.optim.Adam(naive.parameters(), lr=1e-2)
        sec, faults = step_time(naive, opt, x, args.naive_steps, sln=False)
        rows.append(
            (
                f"P={p}, M={M}, naive reference (member loop, [T,T] masks, chain)",
                sec * 1e3,
                B / sec,
                None,
                faults,
            )
        )
        tree_rate = rows[-3][2]
        rows[-3] = rows[-3][:3] + (f"{tree_rate / rows[-1][2]:.0f}× naive", rows[-3][4])
        rows[-2] = rows[-2][:3] + (f"{rows[-2][2] / rows[-1][2]:.1f}× naive", rows[-2][4])
        rows[-1] = rows[-1][:3] + ("1×", rows[-1][4])
        if p == 40:
            rows[0] = rows[0][:3] + (f"{rows[0][2] / rows[-1][2]:.0f}× naive", rows[0][4])
            naive_rate, tree40 = rows[-1][2], rows[-3][2]
            steps = max(args.steps, 8)  # whole prune periods
            for prune, label in ((False, "no pruning"), (True, "pruning amortised")):
                for shared, path in ((False, "per-member"), (True, "shared-input")):
                    sec = driving_step_time(p, x, steps, prune, shared)
                    configured[(prune, shared)] = B / sec
                    ratio = f"{B / sec / naive_rate:.0f}× naive"
                    rows.append((f"P={p}, M={M}, configured, {path}, {label}",
                                 sec * 1e3, B / sec, ratio, float("nan")))
    print(f"\nbatch {B}, T={T}, {args.threads} threads, one Adam step + α/β steps per batch; "
          f"freed memory retained after the first row: {retained}\n")
    print(f"| {'case':66s} | {'ms/step':>8s} | {'windows/s':>9s} | {'vs naive':>10s} "
          f"| {'faults/step':>11s} |")
    print(f"|{'-' * 68}|{'-' * 10}|{'-' * 11}|{'-' * 12}|{'-' * 13}|")
    for name, ms, rate, ratio, faults in rows:
        print(f"| {name:66s} | {ms:8.1f} | {rate:9.0f} | {ratio:>10s} | {faults:11.0f} |")
    print(f"\nP = 40, M = 10 (issue 23 target: ≥ 2.5× today's tree step, {tree40:.0f} "
          "windows/s in this run):")
    for prune, label in ((False, "no pruning"), (True, "pruning amortised")):
        old, new = configured[(prune, False)], configured[(prune, True)]
        print(f"  configured method, {label}: shared-input {new:.0f} windows/s = "
              f"{new / tree40:.2f}× the tree step, {new / old:.2f}× the per-member path")


if __name__ == "__main__":
    main()
