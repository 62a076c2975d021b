"""Benchmark: the deployed scorers of each trained type, N candidates (default 15: N val
windows of the type, the predicate tensors of `dvc repro`), one thread, p50 in one run with
the calls interleaved, all graphs built here from the type's ensemble.pt and rules.json:

* soft: the shared-input graph (`export.onnx._SharedLogicGraph`, what scorer.onnx ships for
  members that share θ) against the per-member graph of the same model
  (`export.onnx._LogicGraph` over every member's predicates, the export before it), and
  its parity against torch;
* crisp: the compiled rules (rules.onnx, `export.compiled`) against the network's hard-mode
  graph (`export.crisp.crisp_scorer`, the crisp scorer before it);
* ER (the expert rules, numpy) on the same candidates.

Targets (issue 23): soft ≥ 4× faster than the per-member graph, parity ≤ 1e−5 (item 2);
compiled ≤ 2× ER and ≥ 10× faster than the hard-mode graph (item 1).

    .venv/bin/python benchmarks/bench_deployed.py [--models models] [--repeats 300] [--n 15]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))  # bench_scorer's interleaved timing


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params", type=Path, default=REPO / "params.yaml")
    ap.add_argument("--models", type=Path, default=None, help="default: paths.models")
    ap.add_argument("--repeats", type=int, default=300)
    ap.add_argument("--n", type=int, default=15, help="candidates per call")
    args = ap.parse_args()

    import torch
    from bench_scorer import timeit  # a sibling script (sys.path above)

    from common.config import load_config
    from evaluation.baselines.expert_rules import ExpertRules
    from export import rules as rules_mod
    from export.compiled import compile_rules
    from export.crisp import crisp_scorer
    from export.onnx import (
        _LogicGraph,
        _predicates_proto,
        _shared_predicates_proto,
        _SharedLogicGraph,
    )
    from export.session import onnx_session
    from training.checkpoint import load_checkpoint
    from training.pooling import read_type_windows

    torch.set_num_threads(1)
    cfg = load_config(args.params)
    models = args.models or cfg.path("models")
    er = ExpertRules()
    rows = []
    for typ in cfg.scenarios.types:
        mdir = models / typ
        if not (mdir / "rules.json").exists():
            print(f"{typ}: no {mdir / 'rules.json'} (run `dvc repro` first)", file=sys.stderr)
            continue
        doc = rules_mod.load(mdir / "rules.json")
        t0 = time.perf_counter()
        compiled = compile_rules(doc)
        build_ms = (time.perf_counter() - t0) * 1e3
        model, ckpt = load_checkpoint(mdir / "ensemble.pt")
        hard = crisp_scorer(model, int(ckpt["window_steps"]), len(ckpt["signals"]))
        val, _ = read_type_windows(cfg, cfg.path("predicates"), typ, "val", False)
        x = np.ascontiguousarray(val[: args.n], dtype=np.float32)
        if len(x) < args.n:  # few val windows: repeat them
            x = np.ascontiguousarray(np.resize(val, (args.n, *val.shape[1:])), np.float32)
        steps, n_sig = int(ckpt["window_steps"]), len(ckpt["signals"])
        per_member, position = _predicates_proto(model, steps, n_sig)
        _LogicGraph(model, "x_rev", steps, "N", position).attach(per_member)
        if not _SharedLogicGraph.applies(model):
            print(f"{typ}: members do not share θ with straight gates: no shared graph",
                  file=sys.stderr)
            continue
        shared, position = _shared_predicates_proto(model, steps, n_sig)
        _SharedLogicGraph(model, "x_rev", steps, "N", position).attach(shared)
        s_comp = onnx_session(compiled.SerializeToString(), 1)
        s_hard = onnx_session(hard.SerializeToString(), 1)
        s_soft = onnx_session(shared.SerializeToString(), 1)
        s_old = onnx_session(per_member.SerializeToString(), 1)
        a = s_comp.run(["score"], {"signals": x})[0]
        b = s_hard.run(["score"], {"signals": x})[0]
        agree = float(np.mean(np.sign(a) == np.sign(b)))
        with torch.no_grad():
            want = model(torch.from_numpy(x.copy()))[0].numpy()
        parity = float(np.abs(s_soft.run(["score"], {"signals": x})[0] - want).max())
        t = timeit({
            "compiled": (lambda s=s_comp, x=x: s.run(["score"], {"signals": x}), 1),
            "hard": (lambda s=s_hard, x=x: s.run(["score"], {"signals": x}), 1),
            "soft": (lambda s=s_soft, x=x: s.run(["score"], {"signals": x}), 1),
            "soft_old": (lambda s=s_old, x=x: s.run(["score"], {"signals": x}), 1),
            "er": (lambda x=x: er.score(x), 1),
        }, args.repeats)
        p50 = {k: float(np.median(v)) for k, v in t.items()}
        rows.append((typ, len(doc["ensemble"]["rules"] or []), len(compiled.graph.node),
                     build_ms, p50, agree, parity))
    print(f"\nN = {args.n} val windows, one thread, p50 ms (calls interleaved)\n")
    print("| type | soft: shared graph | per-member graph | × | parity | crisp: compiled "
          "rules | hard-mode graph | × | sign agreement | ER | compiled / ER | rules |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for typ, n_rules, _, _, p, agree, parity in rows:
        print(f"| {typ} | {p['soft']:.3f} | {p['soft_old']:.3f} | "
              f"{p['soft_old'] / p['soft']:.1f} | {parity:.1e} | {p['compiled']:.3f} | "
              f"{p['hard']:.3f} | {p['hard'] / p['compiled']:.1f} | {agree:.3f} | "
              f"{p['er']:.3f} | {p['compiled'] / p['er']:.2f} | {n_rules} |")
    if rows:
        med = lambda f: float(np.median([f(r[4]) for r in rows]))  # noqa: E731
        print(f"\nmedian over types: soft per-member / shared "
              f"{med(lambda p: p['soft_old'] / p['soft']):.1f}× (target ≥ 4), hard / compiled "
              f"{med(lambda p: p['hard'] / p['compiled']):.1f}× (≥ 10), compiled / ER "
              f"{med(lambda p: p['compiled'] / p['er']):.2f} (≤ 2); worst parity "
              f"{max(r[6] for r in rows):.1e} (≤ 1e−5)")

if __name__ == "__main__":
    main()
