"""Per-step signals of plans in a scene: `signals_for(scene, plans) → float32[N, T, S]`.

    scene    the inputs: AgentTracks, Scene (map, agents, lights, route), Plans, the category
             and light codes, speed_from_poses; `_put` (writes one output channel)
    ego      the ego's dimensions and footprint corners, its kinematic channels
    road     the ego-vs-map channels, lateral_from_start
    agents   the ego-vs-agent channels: the numba kernel over (plan, step, agent), time to
             collision
    compute  signals_for: kinematics, then map, then agents into one [N, T, S] array

Channel order and units: `features.catalogue`; the signals themselves: docs/method.md §2.
"""

from __future__ import annotations

from features.signals.agents import CORRIDOR_MARGIN_M
from features.signals.compute import signals_for
from features.signals.ego import (
    EGO_CENTRE_OFFSET_M,
    EGO_FRONT_M,
    EGO_HALF_LENGTH_M,
    EGO_REAR_M,
    EGO_WIDTH_M,
    footprint_corners,
)
from features.signals.road import lateral_from_start
from features.signals.scene import (
    BICYCLE,
    CATEGORY_CODES,
    CONE,
    LIGHT_CODES,
    NO_LIGHT,
    PEDESTRIAN,
    VEHICLE,
    AgentTracks,
    Plans,
    Scene,
    speed_from_poses,
)

__all__ = [
    "BICYCLE",
    "CATEGORY_CODES",
    "CONE",
    "CORRIDOR_MARGIN_M",
    "EGO_CENTRE_OFFSET_M",
    "EGO_FRONT_M",
    "EGO_HALF_LENGTH_M",
    "EGO_REAR_M",
    "EGO_WIDTH_M",
    "LIGHT_CODES",
    "NO_LIGHT",
    "PEDESTRIAN",
    "VEHICLE",
    "AgentTracks",
    "Plans",
    "Scene",
    "footprint_corners",
    "lateral_from_start",
    "signals_for",
    "speed_from_poses",
]
