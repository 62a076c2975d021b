"""Benchmark: the crisp rules' scoring time for N candidates (default 15) per trained type, one
thread, in one run with the calls interleaved: the compiled rules (``rules.onnx``,
`export.compiled`, built here from each type's rules.json), the network's hard-mode graph
(`export.crisp.crisp_scorer`, what the crisp scorer ran before), the soft ensemble
(scorer.onnx) and the expert rules (ER, numpy) on the same candidates: N val windows of the
type (the predicate tensors of `dvc repro`). Targets (issue 23 item 1): compiled p50 ≤ 2× ER's
and ≥ 10× faster than the hard-mode graph.

    .venv/bin/python benchmarks/bench_rules.py [--models models] [--repeats 300] [--n 15]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def timeit(fns: dict, repeats: int) -> dict[str, np.ndarray]:
    """ms per call of each fn, interleaved round by round (the box's speed drifts)."""
    out: dict[str, list[float]] = {k: [] for k in fns}
    for fn in fns.values():
        fn()
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            out[name].append(time.perf_counter() - t0)
    return {k: np.array(v) * 1e3 for k, v in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params", type=Path, default=REPO / "params.yaml")
    ap.add_argument("--models", type=Path, default=None, help="default: paths.models")
    ap.add_argument("--repeats", type=int, default=300)
    ap.add_argument("--n", type=int, default=15, help="candidates per call")
    args = ap.parse_args()

    import torch

    from common.config import load_config
    from evaluation.baselines.expert_rules import ExpertRules
    from export import rules as rules_mod
    from export.compiled import compile_rules
    from export.crisp import crisp_scorer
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
        s_comp = onnx_session(compiled.SerializeToString(), 1)
        s_hard = onnx_session(hard.SerializeToString(), 1)
        s_soft = onnx_session(mdir / "scorer.onnx", 1)
        a = s_comp.run(["score"], {"signals": x})[0]
        b = s_hard.run(["score"], {"signals": x})[0]
        agree = float(np.mean(np.sign(a) == np.sign(b)))
        t = timeit({
            "compiled": lambda s=s_comp, x=x: s.run(["score"], {"signals": x}),
            "hard": lambda s=s_hard, x=x: s.run(["score"], {"signals": x}),
            "soft": lambda s=s_soft, x=x: s.run(["score"], {"signals": x}),
            "er": lambda x=x: er.score(x),
        }, args.repeats)
        p50 = {k: float(np.median(v)) for k, v in t.items()}
        rows.append((typ, len(doc["ensemble"]["rules"] or []), len(compiled.graph.node),
                     build_ms, p50, agree))
    print(f"\ncrisp rules, N = {args.n} val windows, one thread, p50 ms (calls interleaved)\n")
    print("| type | rules | nodes | build ms | compiled | hard-mode graph | soft scorer | ER "
          "| compiled / ER | hard / compiled | sign agreement |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for typ, n_rules, nodes, build, p, agree in rows:
        print(f"| {typ} | {n_rules} | {nodes} | {build:.0f} | {p['compiled']:.3f} | "
              f"{p['hard']:.3f} | {p['soft']:.3f} | {p['er']:.3f} | "
              f"{p['compiled'] / p['er']:.2f} | {p['hard'] / p['compiled']:.1f} | {agree:.3f} |")
    if rows:
        comp = np.array([r[4]["compiled"] for r in rows])
        print(f"\nall types: compiled / ER {np.median(comp / [r[4]['er'] for r in rows]):.2f}"
              f" (median), hard / compiled {np.median([r[4]['hard'] for r in rows] / comp):.1f}")
    print("target: compiled ≤ 2× ER and ≥ 10× faster than the hard-mode graph")


if __name__ == "__main__":
    main()
