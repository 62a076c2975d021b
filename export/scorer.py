"""The deployable scorer: what a planner loads to pick among candidate plans.

Imports onnxruntime, numpy and `features` only (no torch: a test proves it)::

    scorer = Scorer.load("models/stopping")
    scores = scorer.score(signals)            # float32 [N], higher is better
    why = scorer.explain(signals)             # per candidate: violated rules, worst first

``signals`` float32 [N, T, S] in the channel order of the model's metadata (use
`features.signals_for(scene, plans)`). One ``InferenceSession`` run scores all candidates; the
session is single-threaded by default (a planner owns its threads).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from export.session import ScorerInputError, check_signals, onnx_session

__all__ = ["Scorer", "ScorerInputError", "Violation", "check_signals", "onnx_session"]


@dataclass(frozen=True)
class Violation:
    member: int  # -1: the ensemble's rules
    rule: str  # rule text, e.g. "G SafeTTC → G Comfortable"
    robustness: float  # < 0: violated (how badly)


class Scorer:
    """An exported ensemble (scorer.onnx) with its rules (rules.json) for explanations."""

    def __init__(self, model_dir: Path, threads: int = 1) -> None:
        self.model_dir = Path(model_dir)
        path = self.model_dir / "scorer.onnx"
        if not path.exists():
            raise FileNotFoundError(f"{path}: no scorer.onnx (run `flora export` first)")
        self.threads = threads
        self._session = onnx_session(path, threads)
        meta = self._session.get_modelmeta().custom_metadata_map
        self.metadata = dict(meta)
        self.scenario_type = meta.get("scenario_type", "")
        self.signal_names: tuple[str, ...] = tuple(json.loads(meta["signal_names"]))
        self.predicate_names: tuple[str, ...] = tuple(json.loads(meta.get("predicate_names", "[]")))
        self.window_steps = int(meta["window_steps"])
        self.hz = float(meta["hz"])
        self._predicates = None
        self._rules = None

    @classmethod
    def load(cls, model_dir: Path | str, threads: int = 1) -> Scorer:
        return cls(Path(model_dir), threads)

    # ------------------------------------------------------------------ scoring

    def check(self, signals: np.ndarray) -> np.ndarray:
        """Validate ``signals``; returns a C-contiguous float32 view/copy."""
        return check_signals(signals, self.window_steps, self.signal_names)

    def check_names(self, names: list[str] | tuple[str, ...]) -> None:
        """Raise unless ``names`` is exactly the model's channel order."""
        if tuple(names) != self.signal_names:
            diff = next(
                (
                    i
                    for i, (a, b) in enumerate(zip(names, self.signal_names, strict=False))
                    if a != b
                ),
                min(len(names), len(self.signal_names)),
            )
            raise ScorerInputError(
                f"signal names differ from the model's at channel {diff}: got "
                f"{list(names)[diff : diff + 1]}, expected "
                f"{list(self.signal_names)[diff : diff + 1]}"
            )

    def score(self, signals: np.ndarray) -> np.ndarray:
        """Ensemble score per candidate, float32 [N] in [−1, 1] (higher = more expert-like)."""
        return self._session.run(["score"], {"signals": self.check(signals)})[0]

    def score_members(self, signals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(score [N], member_scores [N, M])."""
        s, m = self._session.run(["score", "member_scores"], {"signals": self.check(signals)})
        return s, m

    # ------------------------------------------------------------------ explanations

    @property
    def rules(self) -> dict:
        """The model's rules.json document (validated on first use)."""
        return self._load_rules()

    def _load_rules(self) -> dict:
        if self._rules is None:
            from export import rules

            self._rules = rules.load(self.model_dir / "rules.json")
        return self._rules

    def predicate_values(self, signals: np.ndarray) -> np.ndarray:
        """Predicate values of each member's θ: float32 [N, M, T, P]."""
        if self._predicates is None:
            self._predicates = onnx_session(self.model_dir / "predicates.onnx", self.threads)
        return self._predicates.run(["predicates"], {"signals": self.check(signals)})[0]

    def explain(self, signals: np.ndarray, members: bool = True) -> list[list[Violation]]:
        """Per candidate, the crisp rules it violates (robustness < 0), worst first.

        The ensemble's rules read each predicate with the θ of the member the literal names
        (``TurnLeft@m3``; a plain name: the θ all members share); with ``members`` each
        member's own rules are checked with its own θ too. A formula that is a contradiction
        (⊥) is skipped: its one rule "⊤ → ⊥" fails for every candidate alike and says nothing
        about any of them (rules.json's ``member_conflicts`` says why an ensemble is ⊥).
        """
        from export import rules as rules_mod

        doc = self._load_rules()
        values = self.predicate_values(signals)  # [N, M, T, P]
        names = list(self.predicate_names)
        out: list[list[Violation]] = [[] for _ in range(values.shape[0])]
        groups = [(-1, doc["ensemble"])]
        if members:
            groups += [(m["index"], m) for m in doc["members"]]
        for member, entry in groups:
            if entry.get("contradiction"):
                continue
            if member < 0:  # name → [N, T] with member 0's θ, name@m<k> with member k's
                per_pred = rules_mod.member_values(values, names)
            else:
                per_pred = {n: values[:, member, :, i] for i, n in enumerate(names)}
            for rule in entry.get("rules", []):
                rob = rules_mod.rule_robustness(rule, per_pred)  # [N]
                for i in np.flatnonzero(rob < 0):
                    out[i].append(Violation(member, rule["text"], float(rob[i])))
        for v in out:
            v.sort(key=lambda x: x.robustness)
        return out
