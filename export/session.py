"""What every deployed scorer shares at run time (the SLN scorer, its crisp rules, the neural
critic): an onnxruntime session and the check of the candidate signals. onnxruntime + numpy
only."""

from __future__ import annotations

from pathlib import Path

import numpy as np


class ScorerInputError(ValueError):
    """Signals of the wrong shape, dtype, channel order, or with NaN/inf."""


def onnx_session(path: Path | bytes, threads: int = 1):
    """An onnxruntime CPU session with ``threads`` intra-op threads (1 is fastest for our small
    graphs, and a planner owns its threads) and full graph optimisation."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    model = path if isinstance(path, bytes) else str(path)  # a file, or a serialised model
    return ort.InferenceSession(model, opts, providers=["CPUExecutionProvider"])


def check_signals(
    signals: np.ndarray,
    window_steps: int,
    signal_names: tuple[str, ...],
    error: type[ScorerInputError] = ScorerInputError,
) -> np.ndarray:
    """Validate candidate signals [N ≥ 1, T, S] against a model's metadata (shape, dtype,
    NaN/inf) and return a C-contiguous float32 array; raises ``error`` (a ScorerInputError)."""
    if not isinstance(signals, np.ndarray):
        raise error(f"signals: expected a numpy array, got {type(signals).__name__}")
    if signals.ndim != 3:
        raise error(
            f"signals: expected shape [N, {window_steps}, {len(signal_names)}], got "
            f"{list(signals.shape)}"
        )
    n, t, s = signals.shape
    if n < 1 or t != window_steps or s != len(signal_names):
        raise error(
            f"signals: expected shape [N ≥ 1, {window_steps}, {len(signal_names)}], got "
            f"{[n, t, s]} (channels must be {', '.join(signal_names[:4])}, … in metadata order)"
        )
    if signals.dtype != np.float32:
        if not np.issubdtype(signals.dtype, np.floating):
            raise error(f"signals: expected float32, got {signals.dtype}")
        signals = signals.astype(np.float32)
    bad = ~np.isfinite(signals)
    if bad.any():
        cand, step, ch = np.argwhere(bad)[0]
        raise error(
            f"signals: {int(bad.sum())} NaN/inf values, first at candidate {cand}, step "
            f"{step}, channel {ch} ({signal_names[ch]!r})"
        )
    return np.ascontiguousarray(signals)
