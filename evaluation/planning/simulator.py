"""Closed-loop simulation of a scorer-driven planner on a logged scenario (DESIGN §7).

Every ``1 / replan_hz`` s the planner proposes candidates from the current ego state
(`evaluation.proposals`), computes their signals with `features.signals.signals_for` in the
scene ahead, lets the scorer pick the best, and a controller tracks the chosen proposal on a
kinematic bicycle model at the log's 20 Hz until the next re-plan.

* **non-reactive** (CLS-NR): the other agents replay the log; the scene the candidates are
  scored in holds the agents' logged future (PDM's assumption).
* **reactive** (CLS-R): vehicles present at the start follow their logged paths with an IDM
  that brakes for the ego and for each other; VRUs and static objects replay the log. The
  planner cannot know the IDM agents' future: it scores in a constant-velocity forecast of
  their current states (what PDM does in nuPlan's reactive challenge).

Traffic lights always come from the log.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from evaluation.planning.proposals import (
    IDM_ACCEL_MPS2,
    IDM_DECEL_MPS2,
    IDM_DELTA,
    IDM_HEADWAY_S,
    IDM_MIN_GAP_M,
    EgoState,
    at_proposals,
    pdm_proposals,
)
from features.signals import (
    EGO_CENTRE_OFFSET_M,
    EGO_HALF_LENGTH_M,
    EGO_WIDTH_M,
    VEHICLE,
    AgentTracks,
    Plans,
    Scene,
    signals_for,
)

WHEELBASE_M = 3.089  # Chrysler Pacifica (nuPlan's ego)
MAX_STEER_RAD = np.pi / 3
MAX_STEER_RATE_RADPS = 1.0
# … and at speed less while the wheels are near their command: the steering rate keeps the yaw
# acceleration it causes, v·δ̇ / (L cos²δ), under this. nuPlan's yaw-acceleration bound is
# 1.93 rad/s², but its longitudinal acceleration of the box centre adds the centre offset × the
# yaw acceleration (the devkit's get_acceleration_shifted), so 0.7 rad/s² keeps that term at
# ≤ 1.2 m/s², half the 2.40 bound. Further off than STEER_CATCH_UP_RAD the full rate applies
# (the steering's emergency: at 0.7 alone one of 18 train scenarios left the drivable area)
YAW_ACCEL_LIMIT_RPS2 = 0.7
STEER_CATCH_UP_RAD = 0.1
ACCEL_LIMITS_MPS2 = (-9.0, 2.0)  # braking: emergency; accelerating: below nuPlan's 2.40 bound
# the longitudinal actuator's jerk limits. Releasing the brake and accelerating: 2.5 m/s³.
# nuPlan's bound is 4.13, but it reads the jerk as a Savitzky–Golay derivative (window 15,
# order 2) of a filtered acceleration, which at the series start extrapolates its fit: a
# 4.0 m/s³ ramp from step 0 read as up to 5.8 (the ego released the log's braking in its first
# steps and failed ego_lon_jerk at step 0 in most scenarios, measured). Building up braking:
# 4.0 (at 2.5 one train scenario's SLN run hit a car), …
JERK_LIMIT_MPS3 = 2.5
BRAKE_JERK_MPS3 = 4.0
EMERGENCY_JERK_MPS3 = 30.0  # … and lifted for braking harder than this:
EMERGENCY_DECEL_MPS2 = 3.0
SPEED_GAIN = 1.0  # 1/s: longitudinal tracking feedback on top of the plan's acceleration
LOOKAHEAD_S = 0.8  # pure pursuit: look-ahead time …
MIN_LOOKAHEAD_M = 3.0  # … and distance


class CandidateScorer(Protocol):
    """What the planner needs of a scorer: one score per candidate, higher is better."""

    def score(self, signals: np.ndarray) -> np.ndarray: ...


@dataclass
class Rollout:
    """One closed-loop run: the ego and agents at every simulated step (the log's rate)."""

    time_s: np.ndarray  # [K]
    x: np.ndarray  # [K] rear axle
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    accel: np.ndarray
    steer: np.ndarray
    agents: AgentTracks  # what the ego shared the road with, [K, A]
    chosen: np.ndarray  # [R] index of the chosen candidate at each re-plan
    timing_s: dict[str, float] = field(default_factory=dict)

    def as_plans(self) -> Plans:
        return Plans(*(v[None] for v in (self.x, self.y, self.heading, self.speed, self.accel)))


@dataclass(frozen=True)
class SimConfig:
    steps: int  # simulated steps (scenario seconds × 20)
    horizon: int = 80  # steps of each proposal / scene window
    replan_every: int = 2  # steps between re-plans (10 Hz at 20 Hz)
    reactive: bool = False
    proposer: str = "pdm"  # pdm | at
    num_proposals: int = 15
    speed_fractions: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)
    lateral_offsets_m: tuple[float, ...] = (-1.0, 0.0, 1.0)
    at_accels_mps2: tuple[float, ...] = (-4.0, -2.0, -1.0, 0.0, 1.0)
    at_durations_s: tuple[float, ...] = (1.0, 2.0, 4.0)


def simulate(
    scene: Scene, ego0: EgoState, scorer: CandidateScorer, cfg: SimConfig,
    route_mask: np.ndarray | None = None,
) -> Rollout:
    """Run the closed loop over ``cfg.steps`` steps of ``scene`` (which must hold at least
    ``cfg.steps + cfg.horizon`` steps of logged agents and lights, step 0 = the start)."""
    if scene.agents.num_steps < cfg.steps + cfg.horizon:
        raise ValueError(f"scene has {scene.agents.num_steps} steps: need {cfg.steps} "
                         f"simulated + {cfg.horizon} of horizon")
    dt = scene.dt_s
    k_total = cfg.steps
    xs, ys, hs, vs, accs, steers = (np.zeros(k_total) for _ in range(6))
    x, y, h, v, a = ego0.x, ego0.y, ego0.heading, max(ego0.speed, 0.0), ego0.accel
    # the wheels as the logged yaw rate has them (a bicycle's ω = v tan δ / L); started straight
    # mid-turn, the ego turned them at the rate limit in its first steps, a yaw-acceleration
    # spike that nuPlan's comfort metrics read at step 0 (measured)
    steer = (float(np.clip(np.arctan(WHEELBASE_M * ego0.yaw_rate / v), -MAX_STEER_RAD,
                           MAX_STEER_RAD)) if v > 1.0 else 0.0)
    agents = _ReactiveAgents(scene.agents, dt) if cfg.reactive else None
    timing = {"proposals": 0.0, "signals": 0.0, "scoring": 0.0, "simulation": 0.0}
    chosen: list[int] = []
    plan: Plans | None = None
    plan_start = 0
    for k in range(k_total):
        xs[k], ys[k], hs[k], vs[k], accs[k], steers[k] = x, y, h, v, a, steer
        if k % cfg.replan_every == 0:
            t0 = time.perf_counter()
            window = (agents.forecast(k, cfg.horizon, scene) if agents is not None
                      else scene.window(k, cfg.horizon))
            ego = EgoState(x, y, h, v, a)
            plans = _propose(window, ego, route_mask, cfg)
            t1 = time.perf_counter()
            signals = signals_for(window, plans)
            t2 = time.perf_counter()
            scores = np.asarray(scorer.score(signals), dtype=np.float64)
            t3 = time.perf_counter()
            best = int(np.argmax(np.nan_to_num(scores, nan=-np.inf)))
            chosen.append(best)
            plan = Plans(*(getattr(plans, f)[best] for f in ("x", "y", "heading", "speed",
                                                              "accel")))
            plan_start = k
            timing["proposals"] += t1 - t0
            timing["signals"] += t2 - t1
            timing["scoring"] += t3 - t2
        t3 = time.perf_counter()
        a_cmd, steer_cmd = _track(plan, k - plan_start, x, y, h, v)
        rate = MAX_STEER_RATE_RADPS
        if v > 0.1 and abs(steer_cmd - steer) <= STEER_CATCH_UP_RAD:
            rate = min(rate, YAW_ACCEL_LIMIT_RPS2 * WHEELBASE_M * np.cos(steer) ** 2 / v)
        steer = float(np.clip(steer + np.clip(steer_cmd - steer, -rate * dt, rate * dt),
                              -MAX_STEER_RAD, MAX_STEER_RAD))
        if a_cmd < -EMERGENCY_DECEL_MPS2:
            down = up = EMERGENCY_JERK_MPS3
        else:  # a comfortable stop: the brake released at the jerk limit ends at v = 0, a = 0
            down, up = BRAKE_JERK_MPS3, JERK_LIMIT_MPS3
            a_cmd = max(a_cmd, -float(np.sqrt(2.0 * JERK_LIMIT_MPS3 * max(v, 0.0))))
        a = float(np.clip(np.clip(a_cmd, a - down * dt, a + up * dt), *ACCEL_LIMITS_MPS2))
        if v + a * dt < 0.0:  # no reversing: stop exactly
            a = -v / dt
        # kinematic bicycle about the rear axle (semi-implicit Euler)
        v_next = v + a * dt
        v_mid = 0.5 * (v + v_next)
        h_next = h + v_mid * np.tan(steer) / WHEELBASE_M * dt
        h_mid = 0.5 * (h + h_next)
        x, y = x + v_mid * np.cos(h_mid) * dt, y + v_mid * np.sin(h_mid) * dt
        h, v = float((h_next + np.pi) % (2 * np.pi) - np.pi), v_next
        if agents is not None:
            agents.step(k, (xs[k], ys[k], hs[k], vs[k]))
        timing["simulation"] += time.perf_counter() - t3
    shared = (agents.tracks(k_total) if agents is not None
              else _slice_tracks(scene.agents, 0, k_total))
    return Rollout(np.arange(k_total) * dt, xs, ys, hs, vs, accs, steers, shared,
                   np.asarray(chosen), timing)


def _propose(window: Scene, ego: EgoState, route_mask: np.ndarray | None, cfg: SimConfig
             ) -> Plans:
    if cfg.proposer == "at":
        return at_proposals(window, ego, route_mask, cfg.num_proposals,
                            list(cfg.at_accels_mps2), list(cfg.at_durations_s))[0]
    return pdm_proposals(window, ego, route_mask, cfg.num_proposals,
                         list(cfg.speed_fractions), list(cfg.lateral_offsets_m))[0]


def _track(plan: Plans, j: int, x: float, y: float, h: float, v: float) -> tuple[float, float]:
    """Acceleration and steering that follow the plan from its step j: speed feedback with
    the plan's acceleration as feed-forward, and pure pursuit on the plan's path."""
    t = plan.x.shape[0]
    nxt = min(j + 1, t - 1)
    a_cmd = float(plan.accel[nxt] + SPEED_GAIN * (plan.speed[nxt] - v))
    lookahead = max(MIN_LOOKAHEAD_M, LOOKAHEAD_S * v)
    dx, dy = plan.x[j:] - x, plan.y[j:] - y
    ahead = dx * np.cos(h) + dy * np.sin(h)
    dist = np.hypot(dx, dy)
    far = np.flatnonzero((dist >= lookahead) & (ahead > 0))
    if len(far):
        i = far[0]
    else:  # the plan ends (or stops) within the look-ahead: aim at its last point
        i = len(dx) - 1
        if dist[i] < 0.5:
            return a_cmd, 0.0
    alpha = np.arctan2(dy[i], dx[i]) - h
    ld = max(dist[i], 1e-3)
    return a_cmd, float(np.arctan2(2 * WHEELBASE_M * np.sin(alpha), ld))


def _slice_tracks(a: AgentTracks, first: int, steps: int) -> AgentTracks:
    sl = slice(first, first + steps)
    return AgentTracks(a.x[sl], a.y[sl], a.heading[sl], a.vx[sl], a.vy[sl], a.valid[sl],
                       a.length, a.width, a.category,
                       None if a.on_crosswalk is None else a.on_crosswalk[sl])


class _ReactiveAgents:
    """Vehicles present at step 0 follow their logged paths under an IDM (leaders: the ego
    and the other vehicles in their corridor); everything else replays the log."""

    def __init__(self, log_agents: AgentTracks, dt: float) -> None:
        self.log, self.dt = log_agents, dt
        a = log_agents
        self.state = AgentTracks(*(np.array(v, copy=True) if isinstance(v, np.ndarray) else v
                                   for v in (a.x, a.y, a.heading, a.vx, a.vy, a.valid, a.length,
                                             a.width, a.category, a.on_crosswalk)))
        self.idm = np.flatnonzero((a.category == VEHICLE) & a.valid[0])
        # logged paths: cumulative arc length per step of each IDM vehicle [T, I]
        px, py = a.x[:, self.idm], a.y[:, self.idm]
        seg = np.hypot(np.diff(px, axis=0), np.diff(py, axis=0))
        # a path ends where its vehicle first leaves the log (it then waits there)
        seen = np.cumprod(a.valid[:, self.idm], axis=0).astype(bool)  # [T, I]
        seg = np.where(seen[1:], seg, 0.0)
        self.path_s = np.vstack([np.zeros((1, len(self.idm))), np.cumsum(seg, axis=0)])
        self.s = np.zeros(len(self.idm))  # progress along the logged path
        self.v = np.hypot(a.vx[0, self.idm], a.vy[0, self.idm])
        self.moving = self.path_s[-1] > 1.0  # parked cars stay parked
        # a vehicle that leaves the log before the end leaves the scene at its path's end
        self.leaves = ~a.valid[-1, self.idm]
        self.log_speed = np.hypot(a.vx[:, self.idm], a.vy[:, self.idm])  # [T, I]

    def _pose_at(self, s: np.ndarray) -> tuple[np.ndarray, ...]:
        """Interpolated logged pose at path progress s (per vehicle), and the log step."""
        cols = np.arange(len(self.idm))
        k = ((self.path_s < s[None, :]).sum(0) - 1).clip(0, self.path_s.shape[0] - 2)
        s0, s1 = self.path_s[k, cols], self.path_s[k + 1, cols]
        u = np.where(s1 > s0, (s - s0) / np.maximum(s1 - s0, 1e-9), 0.0).clip(0, 1)
        a, j = self.log, self.idm
        x = a.x[k, j] + u * (a.x[k + 1, j] - a.x[k, j])
        y = a.y[k, j] + u * (a.y[k + 1, j] - a.y[k, j])
        dh = (a.heading[k + 1, j] - a.heading[k, j] + np.pi) % (2 * np.pi) - np.pi
        return x, y, a.heading[k, j] + u * dh, k

    def step(self, k: int, ego: tuple[float, float, float, float]) -> None:
        """Advance from step k to k + 1 (the ego's pose at step k given)."""
        a, st, i = self.log, self.state, self.idm
        nxt = min(k + 1, a.num_steps - 1)
        # everything not IDM-driven replays the log at k + 1
        for name in ("x", "y", "heading", "vx", "vy", "valid"):
            getattr(st, name)[nxt] = getattr(a, name)[nxt]
        if len(i) == 0:
            return
        x, y, h, _ = self._pose_at(self.s)
        # leaders: other IDM vehicles, replayed vehicles, and the ego (box centre)
        ex, ey, eh, ev = ego
        cx = ex + EGO_CENTRE_OFFSET_M * np.cos(eh)
        cy = ey + EGO_CENTRE_OFFSET_M * np.sin(eh)
        ox = np.r_[st.x[k][st.valid[k]], cx]
        oy = np.r_[st.y[k][st.valid[k]], cy]
        ov = np.r_[np.hypot(st.vx[k], st.vy[k])[st.valid[k]], ev]
        ohalf = np.r_[st.length[st.valid[k]] / 2, EGO_HALF_LENGTH_M]
        owide = np.r_[st.width[st.valid[k]] / 2, EGO_WIDTH_M / 2]
        rel_x, rel_y = ox[None, :] - x[:, None], oy[None, :] - y[:, None]  # [I, O]
        lon = rel_x * np.cos(h)[:, None] + rel_y * np.sin(h)[:, None]
        lat = -rel_x * np.sin(h)[:, None] + rel_y * np.cos(h)[:, None]
        half = st.length[i] / 2
        ahead = (lon > 0.5) & (np.abs(lat) < st.width[i, None] / 2 + owide[None, :] + 0.3)
        gap = np.where(ahead, lon - half[:, None] - ohalf[None, :], np.inf)
        j = gap.argmin(1)
        g = gap[np.arange(len(i)), j]
        lead_v = np.where(np.isfinite(g), ov[j], 0.0)
        # desired speed: the log's at this point of the path, or at this time (so a vehicle
        # held back by the ego does not wait forever where its log twin waited)
        _, _, _, log_k = self._pose_at(self.s)
        cols = np.arange(len(i))
        v0 = np.maximum(self.log_speed[np.clip(log_k + 1, 0, a.num_steps - 1), cols],
                        self.log_speed[nxt, cols])
        vt = self.v
        sqrt_ab = 2 * np.sqrt(IDM_ACCEL_MPS2 * IDM_DECEL_MPS2)
        s_star = IDM_MIN_GAP_M + np.maximum(vt * IDM_HEADWAY_S + vt * (vt - lead_v) / sqrt_ab,
                                            0.0)
        free = np.where(v0 > 0.1, 1.0 - (vt / np.maximum(v0, 0.1)) ** IDM_DELTA, -vt)
        inter = np.where(np.isfinite(g), (s_star / np.maximum(g, 0.1)) ** 2, 0.0)
        acc = np.clip(IDM_ACCEL_MPS2 * (free - inter), -8.0, 3.0)
        # never faster than the log would take it (it stops where the log stops)
        v_new = np.clip(vt + acc * self.dt, 0.0, None)
        v_new = np.where(self.moving, v_new, 0.0)
        self.s = np.minimum(self.s + v_new * self.dt, self.path_s[-1])
        self.v = v_new
        x1, y1, h1, _ = self._pose_at(self.s)
        st.x[nxt, i], st.y[nxt, i], st.heading[nxt, i] = x1, y1, h1
        st.vx[nxt, i], st.vy[nxt, i] = v_new * np.cos(h1), v_new * np.sin(h1)
        st.valid[nxt, i] = ~(self.leaves & (self.s >= self.path_s[-1] - 1e-6) & self.moving)

    def forecast(self, k: int, steps: int, scene: Scene) -> Scene:
        """The scene the planner sees at step k: every agent at constant velocity from its
        current simulated state; lights from the log."""
        st = self.state
        t = np.arange(steps)[:, None] * self.dt
        valid = np.repeat(st.valid[k][None], steps, 0)
        tracks = AgentTracks(st.x[k] + st.vx[k] * t, st.y[k] + st.vy[k] * t,
                             np.repeat(st.heading[k][None], steps, 0),
                             np.repeat(st.vx[k][None], steps, 0),
                             np.repeat(st.vy[k][None], steps, 0), valid, st.length, st.width,
                             st.category)
        keep = np.flatnonzero(valid[0])
        tracks = AgentTracks(*(v[:, keep] for v in (tracks.x, tracks.y, tracks.heading,
                                                    tracks.vx, tracks.vy, tracks.valid)),
                             st.length[keep], st.width[keep], st.category[keep])
        lights = {n: s[k:k + steps] for n, s in scene.lights.items()}
        return Scene(scene.index, tracks, scene.dt_s, lights, scene.route_mask)

    def tracks(self, steps: int) -> AgentTracks:
        return _slice_tracks(self.state, 0, steps)
