"""The candidate scorers compared in the evaluation, all on the same signals [N, T, S].

* `SlnScorer`: the learned ensemble (the exported ONNX graph, soft semantics).
* `CrispScorer`: its extracted rules with hard semantics (the network in hard mode).
* `ExpertRules` (ER): PDM-Closed's scorer re-implemented (`evaluation.baselines.expert_rules`).
* `CriticScorer` (NC): the neural-critic re-creation (`evaluation.baselines.critic`).

Every scorer returns one float per candidate, higher is better; the planner takes the argmax.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evaluation.baselines.expert_rules import ExpertRules


class SlnScorer:
    """The exported SLN ensemble (`export.scorer.Scorer`, onnxruntime, one thread)."""

    def __init__(self, model_dir: Path | str, threads: int = 1) -> None:
        from export.scorer import Scorer

        self.scorer = Scorer.load(model_dir, threads=threads)

    def score(self, signals: np.ndarray) -> np.ndarray:
        return self.scorer.score(signals)


class CrispScorer:
    """The ensemble's extracted rules with hard semantics: ``rules.onnx``, rules.json's rules
    compiled into one small graph (`export.compiled`: only the predicates and temporal
    literals the rules read, exactly their robustness), run by onnxruntime. Where the export
    wrote none (a capped CNF), the trained network in hard mode (argmax of every selection
    gate, sign of every negation weight, exact min/max: the formula before simplification,
    `export.crisp.crisp_scorer`; the same sign, tests/export/test_compiled.py)."""

    def __init__(self, model_dir: Path | str, threads: int = 1) -> None:
        from export.compiled import COMPILED_FILE
        from export.session import onnx_session

        path = Path(model_dir) / COMPILED_FILE
        self.model = None
        if path.exists():
            self.session = onnx_session(path, threads)
            return
        import torch

        from export.crisp import crisp_scorer
        from training.checkpoint import load_checkpoint

        torch.set_num_threads(threads)
        self.model, ckpt = load_checkpoint(Path(model_dir) / "ensemble.pt")
        self.session = None
        proto = crisp_scorer(self.model, int(ckpt["window_steps"]), len(ckpt["signals"]))
        if proto is not None:
            self.session = onnx_session(proto.SerializeToString(), threads)

    def score(self, signals: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(signals, dtype=np.float32)
        if self.session is not None:
            return self.session.run(["score"], {"signals": x})[0]
        import torch

        if not x.flags.writeable:  # torch.from_numpy warns on a read-only array
            x = x.copy()
        with torch.no_grad():
            score, _ = self.model(torch.from_numpy(x), hard=True)
        return score.numpy()


class CriticScorer:
    """The neural-critic baseline (`evaluation.baselines.critic.Critic`, onnxruntime)."""

    def __init__(self, model_dir: Path | str, threads: int = 1) -> None:
        from evaluation.baselines.critic import Critic

        self.critic = Critic.load(model_dir)

    def score(self, signals: np.ndarray) -> np.ndarray:
        return self.critic.score(signals)


def make_scorer(kind: str, model_dir: Path | str) -> object:
    """A scorer by name: sln | crisp | er | nc."""
    if kind == "er":
        return ExpertRules()
    if kind == "sln":
        return SlnScorer(model_dir)
    if kind == "crisp":
        return CrispScorer(model_dir)
    if kind == "nc":
        return CriticScorer(model_dir)
    raise ValueError(f"scorer {kind!r}: expected one of sln, crisp, er, nc")
