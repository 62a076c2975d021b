"""ER: the expert-rules baseline, a re-implementation of the PDM-Closed scorer (Dauner et al.
2023) on our signals [N, T, S]: multipliers no at-fault collision {0, 0.5, 1}, drivable area,
driving direction {0, 0.5, 1}, times the weighted mean of progress (5, relative to the best
candidate), TTC within 0.95 s (5) and comfort (2). Thresholds are nuPlan's."""

from __future__ import annotations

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
