"""Collisions of the ego with the agents, classified as nuPlan's no_ego_at_fault_collisions
does, and nuPlan's time to collision (time_to_collision_within_bound)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import shapely

from evaluation.metrics.boxes import _boxes_collide, box_corners
from evaluation.metrics.definitions import (
    AHEAD_ANGLE_RAD,
    BEHIND_ANGLE_RAD,
    EGO_LENGTH_M,
    LEAST_MIN_TTC_S,
    MAX_COLLISIONS,
    STOPPED_EGO_SPEED_MPS,
    STOPPED_TRACK_SPEED_MPS,
    TTC_HORIZON_S,
    TTC_STEP_S,
)
from evaluation.metrics.ego import EgoTrajectory
from features.signals import BICYCLE, CONE, EGO_WIDTH_M, PEDESTRIAN, VEHICLE, AgentTracks

# -------------------------------------------------------------------------------- collisions


def _agent_speed(agents: AgentTracks) -> np.ndarray:
    """m/s [T, A]: |velocity| of agents; 0 for static objects (nuPlan's StaticObject)."""
    return np.where(_is_static(agents)[None, :], 0.0, np.hypot(agents.vx, agents.vy))


def _is_static(agents: AgentTracks) -> np.ndarray:
    """bool [A]: cones, barriers, construction signs and generic objects."""
    return np.asarray(agents.category) >= CONE


def _bearing(ego: EgoTrajectory, agents: AgentTracks) -> np.ndarray:
    """rad [T, A]: angle between the ego heading and the rear axle → agent centre direction
    (``get_agent_relative_angle``)."""
    dx, dy = agents.x - ego.x[:, None], agents.y - ego.y[:, None]
    norm = np.hypot(dx, dy)
    with np.errstate(invalid="ignore", divide="ignore"):
        dot = (np.cos(ego.heading)[:, None] * dx + np.sin(ego.heading)[:, None] * dy) / norm
    return np.arccos(np.clip(dot, -1.0, 1.0))


class CollisionType(IntEnum):
    """nuPlan's ``CollisionType``."""

    STOPPED_EGO = 0
    STOPPED_TRACK = 1
    ACTIVE_FRONT = 2
    ACTIVE_REAR = 3
    ACTIVE_LATERAL = 4


@dataclass(frozen=True)
class Collision:
    """The first step at which the ego box meets one agent's box (later steps don't count)."""

    step: int
    agent: int  # column of AgentTracks
    kind: CollisionType
    agent_class: str  # "vru" | "vehicle" | "object"
    delta_v_mps: float  # nuPlan's ego_delta_v_collision: the collision's energy
    at_fault: bool


def _agent_class(category: int) -> str:
    if category in (PEDESTRIAN, BICYCLE):
        return "vru"
    return "vehicle" if category == VEHICLE else "object"


def find_collisions(ego: EgoTrajectory, agents: AgentTracks,
                    ego_in_multiple_lanes: np.ndarray | None = None) -> list[Collision]:
    """Every agent's first collision with the ego, classified as nuPlan does.

    Types: ego at ≤ 0.05 m/s → stopped ego; agent static or at ≤ 0.005 m/s → stopped track;
    agent centre more than 150° off the ego heading (seen from the rear axle) → active rear;
    the ego's front edge touches the agent → active front; else active lateral. At fault are
    active front and stopped track collisions, and lateral ones while the ego's corners are not
    in one lane or connected lanes (``ego_in_multiple_lanes`` bool [T], a map query:
    `ego_in_multiple_lanes_or_off_lanes`; None means never).
    """
    steps, n = agents.num_steps, agents.num_agents
    if steps != ego.num_steps:
        raise ValueError(f"agents have {steps} steps but the ego has {ego.num_steps}")
    if n == 0:
        return []
    multi = (np.zeros(steps, bool) if ego_in_multiple_lanes is None
             else np.asarray(ego_in_multiple_lanes, dtype=bool))
    centre = ego.centre_xy
    ego_box = (centre[:, 0, None], centre[:, 1, None], ego.heading[:, None], EGO_LENGTH_M,
               EGO_WIDTH_M)
    agent_box = (agents.x, agents.y, agents.heading, agents.length[None, :],
                 agents.width[None, :])
    touching = _boxes_collide(ego_box, agent_box) & agents.valid  # [T, A]
    hit = np.flatnonzero(touching.any(axis=0))
    first = touching.argmax(axis=0)
    speed, agent_speed = ego.speed, _agent_speed(agents)
    behind = _bearing(ego, agents) > BEHIND_ANGLE_RAD
    out = []
    for a in hit:  # one event per collided agent
        t = int(first[a])
        if speed[t] <= STOPPED_EGO_SPEED_MPS:
            kind = CollisionType.STOPPED_EGO
        elif agent_speed[t, a] <= STOPPED_TRACK_SPEED_MPS:
            kind = CollisionType.STOPPED_TRACK
        elif behind[t, a]:
            kind = CollisionType.ACTIVE_REAR
        elif _front_edge_touches(ego, t, agents, a):
            kind = CollisionType.ACTIVE_FRONT
        else:
            kind = CollisionType.ACTIVE_LATERAL
        at_fault = kind in (CollisionType.ACTIVE_FRONT, CollisionType.STOPPED_TRACK) or (
            kind == CollisionType.ACTIVE_LATERAL and bool(multi[t]))
        v_e, v_a = speed[t], agent_speed[t, a]
        cos = np.cos(ego.heading[t] - agents.heading[t, a])
        # ego_delta_v_collision with equal masses: half the closing speed
        delta_v = 0.5 * math.sqrt(max(v_e ** 2 + v_a ** 2 - 2 * v_e * v_a * cos, 0.0))
        out.append(Collision(t, int(a), kind, _agent_class(int(agents.category[a])), delta_v,
                             at_fault))
    return sorted(out, key=lambda c: (c.step, c.agent))


def _front_edge_touches(ego: EgoTrajectory, t: int, agents: AgentTracks, a: int) -> bool:
    corners = ego.corners_xy[t]
    front = shapely.linestrings(corners[[0, 3]])  # FL → FR
    box = shapely.polygons(box_corners(agents.x[t, a], agents.y[t, a], agents.heading[t, a],
                                        agents.length[a], agents.width[a]))
    return bool(shapely.intersects(front, box))


def at_fault_collision_score(collisions: Sequence[Collision]) -> float:
    """no_ego_at_fault_collisions: 1 without at-fault collisions, else Π over classes of
    max(0, 1 − n / (allowed + 1)): 0 for any vehicle or VRU, 0.5 for one object, 0 for two."""
    counts = {k: 0 for k in MAX_COLLISIONS}
    for c in collisions:
        counts[c.agent_class] += c.at_fault
    if not any(counts.values()):
        return 1.0
    return math.prod(max(0.0, 1.0 - counts[k] / (allowed + 1))
                     for k, allowed in MAX_COLLISIONS.items())


def at_fault_collisions(ego: EgoTrajectory, agents: AgentTracks,
                        ego_in_multiple_lanes: np.ndarray | None = None) -> float:
    """The no_ego_at_fault_collisions multiplier {0, 0.5, 1} of a scenario."""
    return at_fault_collision_score(find_collisions(ego, agents, ego_in_multiple_lanes))


# ------------------------------------------------------------------------- time to collision


def time_to_collision(ego: EgoTrajectory, agents: AgentTracks,
                      collisions: Sequence[Collision] | None = None,
                      ego_in_multiple_lanes: np.ndarray | None = None,
                      ego_in_intersection: np.ndarray | None = None,
                      step_s: float = TTC_STEP_S, horizon_s: float = TTC_HORIZON_S
                      ) -> np.ndarray:
    """s [T]: nuPlan's time to collision at each step, inf when none within the horizon.

    0 at steps with an at-fault collision. Otherwise, if the ego moves (> 0.005 m/s), the ego
    and the agents go on at constant speed along their headings. The agents considered are
    those not collided yet (at or before the step) that are ahead (within 20°), or not behind
    (within 150°) while the ego is in several lanes or in an intersection. The relevant ones
    are those whose box swept over the horizon meets the ego's. The TTC is the first
    k·step_s < horizon_s at which a relevant box meets the ego box.
    """
    steps = ego.num_steps
    ttc = np.full(steps, np.inf)
    if collisions is None:
        collisions = find_collisions(ego, agents, ego_in_multiple_lanes)
    flags = [np.zeros(steps, bool) if f is None else np.asarray(f, dtype=bool)
             for f in (ego_in_multiple_lanes, ego_in_intersection)]
    lateral_ok = flags[0] | flags[1]
    collided_at = np.full(agents.num_agents, steps)
    for c in collisions:
        collided_at[c.agent] = min(collided_at[c.agent], c.step)
        if c.at_fault:
            ttc[c.step] = 0.0
    if agents.num_agents == 0:
        return ttc
    bearing = _bearing(ego, agents)
    considered = (agents.valid & (np.arange(steps)[:, None] < collided_at[None, :])
                  & ((bearing < AHEAD_ANGLE_RAD)
                     | (lateral_ok[:, None] & ~(bearing > BEHIND_ANGLE_RAD))))
    considered &= ((ttc > 0) & (ego.speed > STOPPED_TRACK_SPEED_MPS))[:, None]
    t, a = np.nonzero(considered)  # [P] candidate (step, agent) pairs
    centre = ego.centre_xy[t]  # [P, 2]
    heading = ego.heading[t]
    e_move = np.column_stack([np.cos(heading), np.sin(heading)]) * (ego.speed[t] * step_s)[:, None]
    a_xy = np.column_stack([agents.x[t, a], agents.y[t, a]])
    a_heading = agents.heading[t, a]
    a_move = np.column_stack([np.cos(a_heading), np.sin(a_heading)]) * (
        _agent_speed(agents)[t, a] * step_s)[:, None]
    length, width = agents.length[a], agents.width[a]
    # 1. relevant agents: the boxes swept over the horizon overlap
    n = horizon_s / step_s
    e_swept = centre + n / 2 * e_move
    a_swept = a_xy + n / 2 * a_move
    keep = _boxes_collide(
        (e_swept[:, 0], e_swept[:, 1], heading, EGO_LENGTH_M + n * np.hypot(*e_move.T),
         EGO_WIDTH_M),
        (a_swept[:, 0], a_swept[:, 1], a_heading, length + n * np.hypot(*a_move.T), width))
    if not keep.any():
        return ttc
    t, centre, heading, e_move = t[keep], centre[keep], heading[keep], e_move[keep]
    a_xy, a_heading, a_move = a_xy[keep], a_heading[keep], a_move[keep]
    length, width = length[keep], width[keep]
    # 2. both move on at constant velocity, k = 1, 2, … steps (the devkit's np.arange)
    times = np.arange(step_s, horizon_s, step_s)  # [K]
    k = np.arange(1, len(times) + 1)[None, :, None]  # [1, K, 1]
    e_at = centre[:, None] + k * e_move[:, None]  # [P, K, 2]
    a_at = a_xy[:, None] + k * a_move[:, None]
    hits = _boxes_collide(
        (e_at[..., 0], e_at[..., 1], heading[:, None], EGO_LENGTH_M, EGO_WIDTH_M),
        (a_at[..., 0], a_at[..., 1], a_heading[:, None], length[:, None], width[:, None]))
    first = np.where(hits.any(axis=1), hits.argmax(axis=1), len(times))  # [P]
    per_step = np.full(steps, len(times))
    np.minimum.at(per_step, t, first)
    found = per_step < len(times)
    ttc[found] = times[per_step[found]]
    return ttc


def ttc_within_bound(ego: EgoTrajectory, agents: AgentTracks,
                     collisions: Sequence[Collision] | None = None,
                     ego_in_multiple_lanes: np.ndarray | None = None,
                     ego_in_intersection: np.ndarray | None = None,
                     least_min_ttc_s: float = LEAST_MIN_TTC_S, step_s: float = TTC_STEP_S,
                     horizon_s: float = TTC_HORIZON_S) -> bool:
    """time_to_collision_within_bound: the TTC exceeds ``least_min_ttc_s`` at every step."""
    ttc = time_to_collision(ego, agents, collisions, ego_in_multiple_lanes, ego_in_intersection,
                            step_s, horizon_s)
    return bool(np.all(least_min_ttc_s < ttc))
