"""NC: the neural-critic baseline's runtime, ``Critic.load(model_dir).score(signals)``.

onnxruntime + numpy only (torch is imported only to train and export the critic, in
`evaluation.baselines.critic_training`), single-threaded, with the input checks of
`export.scorer.Scorer`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from export.session import ScorerInputError, onnx_session
from export.session import check_signals as _check_signals

MODEL_FILE = "critic.onnx"
MODEL_NAME = "NC neural critic (re-creation)"
SCORE_DEFINITION = "tanh(logit / 2), in (-1, 1), higher = more expert-like"


class CriticInputError(ScorerInputError):
    """Signals of the wrong shape, dtype or with NaN/inf (a `ScorerInputError`)."""


def check_signals(
    signals: np.ndarray, window_steps: int, signal_names: tuple[str, ...]
) -> np.ndarray:
    """Validate candidate signals [N ≥ 1, T, S] as `export.scorer.Scorer` does; raises
    `CriticInputError`."""
    return _check_signals(signals, window_steps, signal_names, CriticInputError)


class Critic:
    """An exported critic (``critic.onnx``) in onnxruntime::

    critic = Critic.load("models/stopping")
    scores = critic.score(signals)  # float32 [N] in (−1, 1), higher is better
    """

    def __init__(self, model_dir: Path, threads: int = 1) -> None:
        self.model_dir = Path(model_dir)
        path = self.model_dir / MODEL_FILE
        if not path.exists():
            raise FileNotFoundError(f"{path}: no {MODEL_FILE} (run `flora critic` first)")
        self._session = onnx_session(path, threads)
        meta = self._session.get_modelmeta().custom_metadata_map
        self.metadata = dict(meta)
        self.scenario_type = meta.get("scenario_type", "")
        self.signal_names: tuple[str, ...] = tuple(json.loads(meta["signal_names"]))
        self.window_steps = int(meta["window_steps"])
        self.hz = float(meta["hz"])

    @classmethod
    def load(cls, model_dir: Path | str, threads: int = 1) -> Critic:
        return cls(Path(model_dir), threads)

    def check(self, signals: np.ndarray) -> np.ndarray:
        """Validate ``signals`` [N, T, S]; returns a C-contiguous float32 array."""
        return check_signals(signals, self.window_steps, self.signal_names)

    def score(self, signals: np.ndarray) -> np.ndarray:
        """Critic score per candidate, float32 [N] in (−1, 1) (higher = more expert-like)."""
        return self._session.run(["score"], {"signals": self.check(signals)})[0]
