"""Closed-loop simulation of a scorer-driven planner on a logged scenario (docs/method.md §6).

Every ``1 / replan_hz`` s the planner proposes candidates from the current ego state
(`evaluation.planning.proposals`), computes their signals with `features.signals.signals_for`
in the scene ahead, lets the scorer pick the best, and a controller
(`evaluation.planning.tracker`) tracks the chosen proposal on a kinematic bicycle model
(`evaluation.planning.bicycle`) at the log's 20 Hz until the next re-plan.

* **non-reactive** (CLS-NR): the other agents replay the log; the scene the candidates are
  scored in holds the agents' logged future (PDM's assumption).
* **reactive** (CLS-R): vehicles present at the start follow their logged paths with an IDM
  that brakes for the ego and for each other (`evaluation.planning.agents`); VRUs and static
  objects replay the log. The planner cannot know the IDM agents' future: it scores in a
  constant-velocity forecast of their current states (what PDM does in nuPlan's reactive
  challenge).

Traffic lights always come from the log.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from evaluation.planning.agents import _ReactiveAgents, _slice_tracks
from evaluation.planning.bicycle import bicycle_step, steer_of_yaw_rate
from evaluation.planning.proposals import EgoState, at_proposals, pdm_proposals
from evaluation.planning.tracker import control_step
from features.catalogue import SIGNAL_INDEX
from features.signals import AgentTracks, Plans, Scene, signals_for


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
    tie_break: str = "random"  # random | progress | first (`pick`)
    tie_tol: float = 1e-3
    seed: int = 0


PROGRESS = SIGNAL_INDEX["progress"]


def pick(scores: np.ndarray, signals: np.ndarray, rule: str, tol: float,
         rng: np.random.Generator) -> int:
    """The candidate the planner takes: the best score; candidates within ``tol`` of it are
    tied and ``rule`` decides among them (docs/method.md §6): ``random`` (seeded, uniform:
    the scorer's rules only, no preference of the planner), ``progress`` (the most distance
    driven over the plan: a rule outside the learned ones, an ablation) or ``first`` (the
    lowest candidate index: the slowest PDM proposal)."""
    s = np.nan_to_num(np.asarray(scores, dtype=np.float64), nan=-np.inf)
    tied = np.flatnonzero(s >= s.max() - tol) if np.isfinite(s.max()) else np.arange(len(s))
    if len(tied) == 1 or rule == "first":
        return int(tied[0])
    if rule == "random":
        return int(rng.choice(tied))
    if rule == "progress":
        return int(tied[np.argmax(signals[tied, -1, PROGRESS])])
    raise ValueError(f"tie_break {rule!r}: expected random, progress or first")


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
    # the wheels as the logged yaw rate has them, not straight: no steering spike at step 0
    # (docs/tuning.md, "Initial steering angle")
    steer = steer_of_yaw_rate(ego0.yaw_rate, v) if v > 1.0 else 0.0
    agents = _ReactiveAgents(scene.agents, dt) if cfg.reactive else None
    timing = {"proposals": 0.0, "signals": 0.0, "scoring": 0.0, "simulation": 0.0}
    chosen: list[int] = []
    rng = np.random.default_rng(cfg.seed)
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
            best = pick(scores, signals, cfg.tie_break, cfg.tie_tol, rng)
            chosen.append(best)
            plan = Plans(*(getattr(plans, f)[best] for f in ("x", "y", "heading", "speed",
                                                              "accel")))
            plan_start = k
            timing["proposals"] += t1 - t0
            timing["signals"] += t2 - t1
            timing["scoring"] += t3 - t2
        t3 = time.perf_counter()
        a, steer = control_step(plan, k - plan_start, x, y, h, v, a, steer, dt)
        x, y, h, v = bicycle_step(x, y, h, v, a, steer, dt)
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
