"""ONNX export of a trained ensemble: one graph, all M members fused, predicates inside.

``models/<type>/scorer.onnx`` (DESIGN §6 ⚑): input ``signals`` float32 [N, T, S] (N dynamic),
outputs ``score`` float32 [N] and ``member_scores`` float32 [N, M]; opset 18; metadata_props
``scenario_type``, ``signal_names`` (JSON list), ``window_steps``, ``hz``, ``schema_version``,
``training_run_id`` (+ ``predicate_names``, ``members``). A second small graph,
``predicates.onnx`` (``signals`` → ``predicates`` [N, M, T, P]), lets the runtime explain a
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

from training.sln import ScoringLogicNetwork

logger = logging.getLogger(__name__)

SCHEMA_VERSION = 1
OPSET = 18
PARITY_TOL = 1e-5


class _Scores(nn.Module):
    def __init__(self, model: ScoringLogicNetwork) -> None:
        super().__init__()
        self.model = model

    def forward(self, signals: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.model(signals)


SHIFT_FREE_MAX_HARDNESS = 40.0  # e^{±h·x} for x ∈ [−1, 1]: sums of 80 terms stay < 2e19


class _InferenceScores(nn.Module):
    """``model(signals)`` rearranged for onnxruntime: the same function (the export's parity
    check holds it to 1e−5), ~1.4× faster than training's layout for 15 candidates at P = 83,
    M = 10 (benchmarks/bench_scorer.py, which times both).

    * Time reversed and first ([T', M, P, N]): a reverse cumulative sum is then a plain
      CumSum along axis 0, which onnxruntime runs 3× faster than the triangular MatMul that
      training's layout needs (0.35 vs 1.1 ms for [80, 12450]).
    * The temporal layers run member by member: each member's [T, P, N] block (400 KB at
      N = 15, P = 83) stays in cache through the ~20 elementwise passes, where the whole
      [T, M, P, N] tensor (4 MB) goes to memory on each.
    * Broadcasts onnxruntime runs fast: the first layer's gates expanded to [1, 1, P, N] (so
      they broadcast over time only, not over the inner axis) and the last layer's sums over
      time as MatMuls (`_time_sum`); together 1.21–1.25× on the trained P = 40 models
      (following, stopping; measured against the previous graph in one process).
    * No max shift inside the exponentials: predicates and the temporal layers' outputs lie in
      [−1, 1], so for h ≤ 40 e^{±h·x} neither overflows nor leaves float32's normal range,
      and e^{−h·x} = 1 / e^{h·x}.
    """

    def __init__(self, model: ScoringLogicNetwork) -> None:
        super().__init__()
        self.model = model

    @staticmethod
    def applies(model: ScoringLogicNetwork) -> bool:
        return (
            hasattr(model.predicates, "predicate_major")
            and 0 < model.hardness <= SHIFT_FREE_MAX_HARDNESS
        )

    def forward(self, signals: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        m, h = self.model, self.model.hardness
        rows = m.predicates.predicate_major(torch.flip(signals, [1]))  # [M, P, N, T'], reversed
        x_all = rows.permute(0, 3, 1, 2)  # [M, T', P, N]: x_all[:, -1] is t = 0
        out = []
        for k in range(m.members):
            x = x_all[k : k + 1]  # [1, T', P, N]
            for layer in m.temporal:
                g = layer.gate[k : k + 1].softmax(-1)  # [1, P, 3]: G, F, identity
                up = torch.exp(x * h)  # weights of F (soft max); 1 / up those of G
                down = torch.reciprocal(up)
                if layer.last:  # t = 0: reductions over all steps
                    always = _time_sum(x * down) / _time_sum(down)  # [1, P, N]
                    eventually = _time_sum(x * up) / _time_sum(up)
                    x = always * g[..., 0:1] + eventually * g[..., 1:2] + x[:, -1] * g[..., 2:3]
                else:  # suffix t' ≥ t: a prefix sum of the reversed sequence
                    always = torch.cumsum(x * down, 1) / torch.cumsum(down, 1)
                    eventually = torch.cumsum(x * up, 1) / torch.cumsum(up, 1)
                    # gates expanded over N: [1, 1, P, N] broadcasts over time only
                    ge = g[:, None, :, :, None].expand(1, 1, g.shape[1], 3, x.shape[-1])
                    x = always * ge[..., 0, :] + eventually * ge[..., 1, :] + x * ge[..., 2, :]
            out.append(x)
        x = torch.cat(out, 0)  # [M, P, N]
        c = m.propositional(x.transpose(1, 2), h)  # [M, N, C]
        member = m.aggregate(c, h)  # [M, N]
        return m.ensemble(member.T[None], h)[0], member.T


def _time_sum(a: torch.Tensor) -> torch.Tensor:
    """[1, T, P, N] → [1, P, N]: the sum over time as a MatMul with a row of ones (one
    contiguous GEMV). ReduceSum over that outer axis took ~30 µs a node at P = 40, N = 15
    (onnxruntime profile); this form alone made the whole graph 1.10× faster (measured)."""
    t = a.shape[1]
    ones = torch.ones(1, t, dtype=a.dtype, device=a.device)
    return (ones @ a.reshape(t, -1)).reshape(a.shape[2:])[None]


class _Predicates(nn.Module):
    def __init__(self, model: ScoringLogicNetwork) -> None:
        super().__init__()
        self.layer = model.predicates

    def forward(self, signals: torch.Tensor) -> torch.Tensor:
        return self.layer(signals).permute(1, 0, 2, 3)  # [M, N, T, P] → [N, M, T, P]


def _export(module: nn.Module, example: torch.Tensor, path: Path, outputs: list[str]) -> None:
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


def _set_metadata(path: Path, meta: dict[str, str]) -> None:
    import onnx

    proto = onnx.load(str(path))
    del proto.metadata_props[:]
    for k, v in meta.items():
        proto.metadata_props.add(key=k, value=v)
    onnx.checker.check_model(proto, full_check=True)
    tmp = path.with_name(f".{path.name}.tmp")
    onnx.save(proto, str(tmp))
    os.replace(tmp, path)


def session(path: Path, threads: int = 1):
    """An onnxruntime session with ``threads`` intra-op threads (`export.scorer.onnx_session`)."""
    from export.scorer import onnx_session

    return onnx_session(path, threads)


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


def random_windows(n: int, steps: int, caps: np.ndarray, seed: int) -> np.ndarray:
    """Fresh random inputs in the catalogue's ranges (uniform in ±cap, caps default 10)."""
    rng = np.random.default_rng(seed)
    return (rng.uniform(-1, 1, (n, steps, len(caps))) * caps).astype(np.float32)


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
    graph = _InferenceScores(model) if _InferenceScores.applies(model) else _Scores(model)
    _export(graph, example, scorer, ["score", "member_scores"])
    _export(_Predicates(model), example, preds, ["predicates"])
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
        checks.append(np.ascontiguousarray(real[:256], dtype=np.float32))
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
