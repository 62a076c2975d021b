"""The entry: `signals_for(scene, plans) → float32[N, T, S]`, the per-step signals of plans in
a scene, in `features.catalogue`'s channel order and units.

One function serves both uses (docs/method.md §2): the ETL (N = 1, the logged ego path over a
whole log) and online scoring (N candidate plans in the same scene). Everything is vectorised
over plans, steps and agents: ego kinematics (`features.signals.ego`), then the map
(`features.signals.road`), then the agents (`features.signals.agents`).
"""

from __future__ import annotations

import numpy as np

from features.catalogue import NUM_SIGNALS
from features.signals.agents import _agent_signals
from features.signals.ego import _kinematics
from features.signals.road import _map_signals
from features.signals.scene import Plans, Scene


def signals_for(scene: Scene, plans: Plans | np.ndarray, aux: dict | None = None) -> np.ndarray:
    """Signals of every plan at every step: float32 [N, T, S], channel order `SIGNAL_NAMES`.

    ``plans`` have the same T as the scene's agents (step t of a plan happens at step t of
    the scene). Window-relative channels (``progress``, ``lateral_from_start_lane``) are taken
    relative to step 0. If ``aux`` is given it receives the lane association per step
    (``node``, ``lateral``, ``width``: [N, T]) so a caller can re-base windows of a long plan.
    """
    if not isinstance(plans, Plans):
        plans = Plans.from_array(plans, scene.dt_s)
    n, t = plans.shape
    if t != scene.agents.num_steps:
        raise ValueError(f"plans have {t} steps but the scene has {scene.agents.num_steps}")
    out = np.empty((n, t, NUM_SIGNALS), np.float32)
    ctx = _kinematics(plans, scene.dt_s, out)
    _map_signals(scene, plans, ctx, out)
    _agent_signals(scene, plans, ctx, out)
    if aux is not None:
        aux.update(node=ctx["node"], lateral=ctx["lateral"], width=ctx["lane_width"])
    return out
