"""The candidate scorers compared in the evaluation, all on the same signals [N, T, S].

* `SlnScorer`: the learned ensemble (the exported ONNX graph, soft semantics).
* `CrispScorer`: its extracted rules with hard semantics (the network in hard mode).
* `ExpertRules` (ER): a re-implementation of the PDM-Closed scorer (Dauner et al. 2023) on our
  signals: multipliers no at-fault collision {0, 0.5, 1}, drivable area, driving direction
  {0, 0.5, 1}, times the weighted mean of progress (5, relative to the best candidate), TTC
  within 0.95 s (5) and comfort (2). Thresholds are nuPlan's.
* `CriticScorer` (NC): the neural-critic re-creation (`evaluation.critic`).

Every scorer returns one float per candidate, higher is better; the planner takes the argmax.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from features.catalogue import SIGNAL_INDEX

# nuPlan / PDM thresholds
DRIVABLE_TOLERANCE_M = 0.3
WRONG_WAY_WINDOW_S = 1.0
WRONG_WAY_OK_M, WRONG_WAY_HALF_M = 2.0, 6.0
TTC_BOUND_S = 0.95
STOPPED_MPS = 0.05
MIN_PROGRESS_M = 5.0  # PDM: below this best progress every candidate gets full progress
COMFORT = {  # channel: (low, high)
    "accel_lon": (-4.05, 2.40),
    "accel_lat": (-4.89, 4.89),
    "jerk_lon": (-4.13, 4.13),
    "yaw_rate": (-0.95, 0.95),
    "yaw_accel": (-1.93, 1.93),
}
WEIGHTS = {"progress": 5.0, "ttc": 5.0, "comfort": 2.0}


def _ch(signals: np.ndarray, name: str) -> np.ndarray:
    return signals[..., SIGNAL_INDEX[name]].astype(np.float64)


class ExpertRules:
    """PDM-Closed's scorer on the signals of the candidates (ER)."""

    def __init__(self, dt_s: float = 0.05) -> None:
        self.dt_s = dt_s

    def terms(self, signals: np.ndarray) -> dict[str, np.ndarray]:
        """Each multiplier and weighted term per candidate, [N] each."""
        speed = _ch(signals, "speed")
        moving = speed > STOPPED_MPS
        touches = lambda name: (_ch(signals, name) <= 0.0) & moving  # noqa: E731
        hit_road_user = touches("dist_vehicle") | touches("dist_pedestrian") | touches(
            "dist_bicycle")
        hit_static = touches("dist_static")
        collision = np.where(hit_road_user.any(1), 0.0, np.where(hit_static.any(1), 0.5, 1.0))
        drivable = (_ch(signals, "drivable_margin").min(1) >= -DRIVABLE_TOLERANCE_M).astype(float)
        # metres driven against the lane direction within any 1 s window
        against = np.maximum(-speed * np.cos(_ch(signals, "heading_error")), 0.0) * self.dt_s
        w = max(1, int(round(WRONG_WAY_WINDOW_S / self.dt_s)))
        c = np.concatenate([np.zeros((len(signals), 1)), np.cumsum(against, 1)], 1)
        worst = (c[:, w:] - c[:, :-w]).max(1) if c.shape[1] > w else c[:, -1]
        direction = np.where(worst <= WRONG_WAY_OK_M, 1.0,
                             np.where(worst <= WRONG_WAY_HALF_M, 0.5, 0.0))
        progress = _ch(signals, "progress")[:, -1]
        best = progress.max(initial=0.0)
        progress_ratio = (np.clip(progress / best, 0.0, 1.0) if best > MIN_PROGRESS_M
                          else np.ones_like(progress))
        ttc_ok = ~((_ch(signals, "ttc") < TTC_BOUND_S) & moving).any(1)
        comfort = np.ones(len(signals), bool)
        for name, (lo, hi) in COMFORT.items():
            x = _ch(signals, name)
            comfort &= ((x >= lo) & (x <= hi)).all(1)
        return {"collision": collision, "drivable": drivable, "direction": direction,
                "progress": progress_ratio, "ttc": ttc_ok.astype(float),
                "comfort": comfort.astype(float)}

    def score(self, signals: np.ndarray) -> np.ndarray:
        t = self.terms(signals)
        weighted = sum(WEIGHTS[k] * t[k] for k in WEIGHTS) / sum(WEIGHTS.values())
        return (t["collision"] * t["drivable"] * t["direction"] * weighted).astype(np.float32)


class SlnScorer:
    """The exported SLN ensemble (`export.scorer.Scorer`, onnxruntime, one thread)."""

    def __init__(self, model_dir: Path | str, threads: int = 1) -> None:
        from export.scorer import Scorer

        self.scorer = Scorer.load(model_dir, threads=threads)

    def score(self, signals: np.ndarray) -> np.ndarray:
        return self.scorer.score(signals)


class CrispScorer:
    """The ensemble's extracted rules with hard semantics: the trained network in hard mode
    (argmax of every selection gate, sign of every negation weight, exact min/max), which is
    the formula `export.rules` extracts before simplification (tests/export/test_rules.py
    checks the two agree), each member with its own θ. Run by onnxruntime: the deployed
    scorer's predicate graph with the crisp logic graph (`export.onnx.crisp_scorer`, built
    at load in milliseconds); torch eager where the model's predicate layer has no graph."""

    def __init__(self, model_dir: Path | str, threads: int = 1) -> None:
        import torch

        from export.onnx import crisp_scorer
        from training.train import load_checkpoint

        torch.set_num_threads(threads)
        self.model, ckpt = load_checkpoint(Path(model_dir) / "ensemble.pt")
        self.session = None
        proto = crisp_scorer(self.model, int(ckpt["window_steps"]), len(ckpt["signals"]))
        if proto is not None:
            from export.scorer import onnx_session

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
    """The neural-critic baseline (`evaluation.critic.Critic`, onnxruntime)."""

    def __init__(self, model_dir: Path | str, threads: int = 1) -> None:
        from evaluation.critic import Critic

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
