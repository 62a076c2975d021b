"""Benchmark: scorer latency (one call scores all candidates) for N = 1, 15, 256 candidates,
P = 83 predicates, M = 10 members, one thread: onnxruntime vs torch eager on the same model vs
the crisp rules evaluated in numpy and as an ONNX graph (`export.crisp.crisp_scorer`, what the
evaluation's crisp scorer runs), p50/p99 in one run, the calls interleaved (the box's
speed drifts). A second ONNX graph of the same model
in training's layout (`export.onnx._Scores`) shows what the deployed graph's rearrangement
(`export.onnx._LogicGraph`) gains:

    .venv/bin/python benchmarks/bench_scorer.py [--repeats 200]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from export import onnx as onnx_export
from export import rules
from export.crisp import crisp_scorer
from features.catalogue import SIGNAL_NAMES
from features.predicates import NAMES
from features.predicates.layer import PredicateLayer
from training.sln import ScoringLogicNetwork


def timeit(fns: dict[str, tuple], repeats: int) -> dict[str, np.ndarray]:
    """ms per call of each ``fns[name] = (fn, every)``, interleaved: round r times each fn
    whose ``r % every == 0``. The box's speed drifts over minutes, so implementations timed
    one after another would compare different speeds
    (docs/tuning.md, "Interleaved timing in bench_scorer")."""
    out: dict[str, list[float]] = {k: [] for k in fns}
    for fn, _ in fns.values():
        fn()  # warm-up
    for r in range(repeats):
        for name, (fn, every) in fns.items():
            if r % every == 0:
                t0 = time.perf_counter()
                fn()
                out[name].append(time.perf_counter() - t0)
    return {k: np.array(v) * 1e3 for k, v in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    torch.set_num_threads(1)
    names = list(NAMES)  # all 83
    layer = PredicateLayer(names, SIGNAL_NAMES, members=10, jitter=0.05)
    model = ScoringLogicNetwork(layer, members=10, hardness=30.0, aggregation="tree").eval()
    tmp = Path(tempfile.mkdtemp())
    meta = {
        "scenario_type": "bench",
        "signal_names": SIGNAL_NAMES,
        "window_steps": 80,
        "hz": 20.0,
        "training_run_id": "",
        "predicate_names": names,
    }
    onnx_export.export(model, tmp, meta)
    sess = onnx_export.session(tmp / "scorer.onnx", threads=1)
    example = torch.from_numpy(np.zeros((3, 80, len(SIGNAL_NAMES)), np.float32))
    onnx_export._export(onnx_export._Scores(model), example, tmp / "plain.onnx",
                        ["score", "member_scores"])
    plain = onnx_export.session(tmp / "plain.onnx", threads=1)
    preds = onnx_export.session(tmp / "predicates.onnx", threads=1)
    crisp_graph = onnx_export.session(
        crisp_scorer(model, 80, len(SIGNAL_NAMES)).SerializeToString(), threads=1)
    formula = rules.extract(model)  # the crisp ensemble formula
    rng = np.random.default_rng(0)
    rows = []
    for n in (1, 15, 256):
        x = rng.uniform(-5, 5, (n, 80, len(SIGNAL_NAMES))).astype(np.float32)
        xt = torch.from_numpy(x)
        want, got = plain.run(["score"], {"signals": x})[0], sess.run(["score"], {"signals": x})[0]
        assert np.abs(want - got).max() <= onnx_export.PARITY_TOL, "the two graphs differ"
        pv = preds.run(["predicates"], {"signals": x})[0]  # [N, M, T, P]: each member's θ
        with torch.no_grad():
            hard = model(xt, hard=True)[0].numpy()
        assert np.abs(crisp_graph.run(["score"], {"signals": x})[0] - hard).max() <= 1e-5

        def torch_call(xt=xt) -> None:
            with torch.no_grad():
                model(xt)

        t = timeit(
            {
                "onnx": (lambda x=x: sess.run(["score"], {"signals": x}), 1),
                "plain": (lambda x=x: plain.run(["score"], {"signals": x}), 1),
                "torch": (torch_call, 4),
                "crisp": (lambda pv=pv: rules.evaluate_all(formula, pv, names), 4),
                "crisp_graph": (lambda x=x: crisp_graph.run(["score"], {"signals": x}), 1),
            },
            args.repeats,
        )
        onnx_t, plain_t, torch_t, crisp_t = t["onnx"], t["plain"], t["torch"], t["crisp"]
        crisp_graph_t = t["crisp_graph"]
        for name, t in (
            ("onnxruntime (fused graph, 1 thread)", onnx_t),
            ("onnxruntime, training's layout (`_Scores`, 1 thread)", plain_t),
            ("torch eager (same model, 1 thread)", torch_t),
            ("crisp rules in numpy (ensemble formula, predicates given)", crisp_t),
            ("crisp rules, onnxruntime (hard-mode graph, 1 thread)", crisp_graph_t),
        ):
            rows.append(
                (n, name, np.median(t), np.percentile(t, 99), np.median(torch_t) / np.median(t))
            )
    print("\nP = 83, M = 10, T = 80, one thread\n")
    head = f"| {'N':>4s} | {'implementation':58s} | {'p50 ms':>8s} | {'p99 ms':>8s} |"
    print(f"{head} {'× vs torch':>10s} |")
    print(f"|{'-' * 6}|{'-' * 60}|{'-' * 10}|{'-' * 10}|{'-' * 12}|")
    for n, name, p50, p99, ratio in rows:
        print(f"| {n:4d} | {name:58s} | {p50:8.3f} | {p99:8.3f} | {ratio:10.1f} |")
    print("\ntarget: ONNX p50 ≤ 1 ms for N = 15 and ≥ 5× faster than torch eager")


if __name__ == "__main__":
    main()
