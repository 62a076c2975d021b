"""Proposals, the expert-rules scorer and the closed loop on the tiny town of
tests/tiny_town.py (eastbound two-lane road at y ∈ [-7, 0], lanes centred at y = -1.75 (left)
and -5.25 (right), a signalised intersection at the origin, speed limit 13.4 m/s)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tiny_town import C_STRAIGHT_L, NAME, VERSION, X0, Y0, town_layers

from etl.nuplan.map_writer import write_map
from etl.nuplan.maps import load_map
from evaluation.baselines.expert_rules import ExpertRules
from evaluation.planning.proposals import (
    Centreline,
    EgoState,
    at_proposals,
    pdm_grid,
    pdm_proposals,
)
from evaluation.planning.simulator import SimConfig, simulate
from features.catalogue import SIGNAL_INDEX
from features.geometry import MapIndex
from features.signals import (
    CATEGORY_CODES,
    EGO_FRONT_M,
    LIGHT_CODES,
    AgentTracks,
    Scene,
    signals_for,
)

T, DT = 80, 0.05
LEFT_Y = -1.75


@pytest.fixture(scope="module")
def index(tmp_path_factory: pytest.TempPathFactory) -> MapIndex:
    root: Path = tmp_path_factory.mktemp("maps")
    write_map(root, NAME, VERSION, town_layers())
    return MapIndex.of(load_map(root, NAME))


def car(x: np.ndarray, y: np.ndarray, heading: float = 0.0) -> AgentTracks:
    """One vehicle (4.5 × 2 m) along local x [T], y [T]."""
    xs, ys = (X0 + x)[:, None], (Y0 + y)[:, None]
    return AgentTracks(xs, ys, np.full(xs.shape, heading), np.gradient(xs, DT, axis=0),
                       np.gradient(ys, DT, axis=0), np.ones(xs.shape, bool), np.array([4.5]),
                       np.array([2.0]), np.array([CATEGORY_CODES["vehicle"]]))


def ego_at(x: float, speed: float, y: float = LEFT_Y) -> EgoState:
    return EgoState(X0 + x, Y0 + y, 0.0, speed)


def _project_reference(line: Centreline, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centreline.project in plain numpy: the nearer foot on the two segments around the
    nearest vertex (first on a tie), one point at a time."""
    out_s, out_lat = [], []
    for p in pts:
        k = int(np.argmin(((line.xy - p) ** 2).sum(1)))
        best = (np.inf, 0.0, 0.0)
        for seg in (max(k - 1, 0), min(k, len(line.s) - 2)):
            a, d = line.xy[seg], line.xy[seg + 1] - line.xy[seg]
            length = max(float(np.hypot(*d)), 1e-9)
            u = min(max(float((p - a) @ d) / length**2, 0.0), 1.0)
            d2 = float(((p - a - u * d) ** 2).sum())
            r = p - a
            if d2 < best[0]:
                best = (d2, line.s[seg] + u * length, float(d[0] * r[1] - d[1] * r[0]) / length)
        out_s.append(best[1])
        out_lat.append(best[2])
    return np.array(out_s), np.array(out_lat)


def test_centreline_projection_is_the_nearest_foot_around_the_nearest_vertex() -> None:
    rng = np.random.default_rng(3)
    for trial in range(20):
        k = int(rng.integers(2, 120))
        h = np.cumsum(rng.normal(0, 0.2, k))
        step = rng.uniform(0.3, 1.0, k)
        step[0] = 0.0
        xy = np.column_stack([np.cumsum(step * np.cos(h)), np.cumsum(step * np.sin(h))])
        line = Centreline(xy, np.cumsum(step), h, np.zeros(k, int), 10.0, 0.0)
        pts = xy[rng.integers(0, k, (6, 25))] + rng.normal(0, [1.0, 10.0][trial % 2], (6, 25, 2))
        pts[:, 5:12] = pts[:, 5:6]  # a point repeated in a row reuses its result: still exact
        s, lat = line.project(pts)
        assert s.shape == lat.shape == (6, 25)
        want_s, want_lat = _project_reference(line, pts.reshape(-1, 2))
        np.testing.assert_allclose(s.ravel(), want_s, rtol=0, atol=1e-9)
        np.testing.assert_allclose(lat.ravel(), want_lat, rtol=0, atol=1e-9)
    # a straight line along x: s is x (clamped to the ends), lateral is y (+ left)
    line = Centreline(np.column_stack([np.arange(11.0), np.zeros(11)]), np.arange(11.0),
                      np.zeros(11), np.zeros(11, int), 10.0, 0.0)
    s, lat = line.project(np.array([[3.25, 2.0], [7.5, -1.5], [-4.0, 1.0], [12.0, 0.5]]))
    assert s.tolist() == [3.25, 7.5, 0.0, 10.0] and lat.tolist() == [2.0, -1.5, 1.0, 0.5]


def test_pdm_grid_has_the_requested_count_of_distinct_proposals() -> None:
    f, o = pdm_grid([0.2, 0.4, 0.6, 0.8, 1.0], [-1.0, 0.0, 1.0], 15)
    assert len(f) == 15 and set(np.round(f, 2)) == {0.2, 0.4, 0.6, 0.8, 1.0}
    for count in (3, 5, 10, 20, 30):
        f, o = pdm_grid([0.2, 0.4, 0.6, 0.8, 1.0], [-1.0, 0.0, 1.0], count)
        assert len(f) == count == len({(a, b) for a, b in zip(f, o, strict=True)})
        assert 0.0 in o and f.max() == 1.0  # the centre line at full speed is always there


def test_pdm_proposals_start_at_the_ego_and_reach_their_offsets_and_speeds(index) -> None:
    scene = Scene(index, AgentTracks.empty(T), DT)
    ego = ego_at(-55.0, 8.0)
    plans, grid = pdm_proposals(scene, ego, None, 15)
    assert plans.shape == (15, T)
    np.testing.assert_allclose(plans.x[:, 0], ego.x)
    np.testing.assert_allclose(plans.y[:, 0], ego.y)
    np.testing.assert_allclose(plans.heading[:, 0], 0.0, atol=1e-9)
    # straight road: the final lateral position is the lane centre + the offset
    np.testing.assert_allclose(plans.y[:, -1] - Y0, LEFT_Y + grid[:, 1], atol=0.05)
    # on an empty road each IDM converges towards its fraction of the 13.4 m/s limit
    target = grid[:, 0] * 13.4
    assert (np.abs(plans.speed[:, -1] - target) < 0.35 * np.maximum(target, 3.0)).all()
    assert (np.diff(plans.x, axis=1) >= -1e-9).all()  # never backwards
    jerk = np.abs(np.diff(plans.accel, axis=1)) / DT
    assert jerk.max() <= 4.0 + 1e-6  # comfortable on a free road


def test_idm_stops_behind_a_stopped_lead_and_for_a_red_light(index) -> None:
    ego = ego_at(-58.0, 10.0)
    lead = car(np.full(T, -25.0), np.full(T, LEFT_Y))  # stopped 33 m ahead in the ego's lane
    plans, grid = pdm_proposals(Scene(index, lead, DT), ego, None, 15)
    centre = grid[:, 1] == 0.0
    front = plans.x[centre] - X0 + EGO_FRONT_M
    assert (front.max(1) < -25.0 - 2.25).all()  # behind the lead's rear bumper
    assert (plans.speed[centre, -1] < 3.5).all()  # 10 m/s → nearly stopped within 4 s
    # a red light at the straight connector: the centre proposals stop at the stop line
    node = index.map.node_of(C_STRAIGHT_L, connector=True)
    red = {int(node): np.full(T, LIGHT_CODES["red"], np.int8)}
    plans, grid = pdm_proposals(Scene(index, AgentTracks.empty(T), DT, lights=red),
                                ego_at(-45.0, 10.0), None, 15)
    front = plans.x[grid[:, 1] == 0.0] - X0 + EGO_FRONT_M
    assert front.max() < -10.0 and front.max() > -20.0  # the connector starts at x = -10


def test_idm_stops_for_a_yellow_light_only_where_it_comfortably_can(index) -> None:
    node = index.map.node_of(C_STRAIGHT_L, connector=True)
    yellow = {int(node): np.full(T, LIGHT_CODES["yellow"], np.int8)}
    scene = Scene(index, AgentTracks.empty(T), DT, lights=yellow)
    # 31 m before the stop line at 10 m/s (braking distance at 3 m/s² ≈ 17 m): it stops
    plans, grid = pdm_proposals(scene, ego_at(-45.0, 10.0), None, 15)
    assert (plans.x[grid[:, 1] == 0.0] - X0 + EGO_FRONT_M).max() < -10.0
    # 6 m before it at 10 m/s: it cannot stop comfortably and goes on
    plans, grid = pdm_proposals(scene, ego_at(-20.0, 10.0), None, 15)
    fast = (grid[:, 1] == 0.0) & (grid[:, 0] == 1.0)
    assert (plans.x[fast, -1] - X0 + EGO_FRONT_M > 0.0).all()


def test_at_proposals_hold_speed_after_their_duration(index) -> None:
    scene = Scene(index, AgentTracks.empty(T), DT)
    plans, grid = at_proposals(scene, ego_at(-55.0, 5.0), None, 15)
    assert plans.shape == (15, T) and (plans.speed >= 0).all()
    for n, (a, dur) in enumerate(grid):
        k = int(round(dur / DT))
        if k < T - 1:
            assert np.ptp(plans.speed[n, k + 1:]) < 1e-9  # held
        expected = max(5.0 + a * min(dur, (T - 1) * DT), 0.0)
        assert abs(plans.speed[n, -1] - expected) < 0.06


def test_expert_rules_reject_leaving_the_road_and_reward_progress(index) -> None:
    ego = ego_at(-55.0, 8.0, y=-5.25)  # right lane, edge at y = -7: −1 m puts a corner off
    scene = Scene(index, AgentTracks.empty(T), DT)
    plans, grid = pdm_proposals(scene, ego, None, 15)
    sig = signals_for(scene, plans)
    er = ExpertRules()
    terms, score = er.terms(sig), er.score(sig)
    margin = sig[..., SIGNAL_INDEX["drivable_margin"]].min(1)
    np.testing.assert_array_equal(terms["drivable"], (margin >= -0.3).astype(float))
    assert (score[terms["drivable"] == 0] == 0).all()
    assert (score >= 0).all() and (score <= 1).all()
    # −1 m leaves the road once past the carpark (x ∈ [-50, -30], drivable beside the lane):
    # all but the slowest, which is still beside it at the end
    off = grid[:, 1] == -1.0
    assert (terms["drivable"][off & (grid[:, 0] >= 0.4)] == 0).all()
    assert terms["drivable"][off & (grid[:, 0] == 0.2)] == 1
    assert (terms["drivable"][grid[:, 1] >= 0.0] == 1).all()
    # progress is relative to the best candidate: the fastest on-road ones get 1
    best = np.argmax(score)
    assert terms["progress"][best] == 1.0 and grid[best, 0] == 1.0 and score[best] == 1.0


def test_closed_loop_follows_the_lane_and_brakes_for_a_stopped_car(index) -> None:
    steps = 100
    x_lead = np.full(steps + T, -20.0)
    lead = car(x_lead, np.full(steps + T, LEFT_Y))
    scene = Scene(index, lead, DT)
    r = simulate(scene, ego_at(-58.0, 8.0), ExpertRules(), SimConfig(steps=steps), None)
    assert len(r.x) == steps and len(r.chosen) == steps // 2
    # stays near the lane (offset proposals may be chosen to pass) and never hits the car
    assert (np.abs(r.y - Y0 - LEFT_Y) < 2.0).all()
    assert (r.x - X0 + EGO_FRONT_M < -20.0 - 2.25).all()
    assert (r.speed >= 0).all() and np.isfinite(r.x).all()
    assert set(r.timing_s) == {"proposals", "signals", "scoring", "simulation"}


def test_reactive_agents_brake_for_the_ego_where_log_replay_would_hit_it(index) -> None:
    """A car behind the ego drives through the ego's position in the log; as an IDM agent
    it must stop behind the slow ego instead."""
    steps = 120
    t = np.arange(steps + T) * DT
    follower = car(-60.0 + 12.0 * t, np.full(len(t), LEFT_Y))

    class Slow:  # always the slowest proposal
        def score(self, signals: np.ndarray) -> np.ndarray:
            return -signals[:, -1, SIGNAL_INDEX["progress"]]

    scene = Scene(index, follower, DT)
    cfg = SimConfig(steps=steps, reactive=True)
    r = simulate(scene, ego_at(-45.0, 3.0), Slow(), cfg, None)
    ego_rear = r.x - X0 - 1.127
    car_front = r.agents.x[:, 0] - X0 + 2.25
    assert (car_front < ego_rear).all()  # never reached the ego
    assert r.agents.x[-1, 0] - X0 < -60.0 + 12.0 * (steps - 1) * DT - 5.0  # it was held back
    replay = simulate(scene, ego_at(-45.0, 3.0), Slow(), SimConfig(steps=steps), None)
    assert (replay.agents.x[:, 0] - X0 + 2.25 > replay.x - X0 - 1.127).any()  # the log hits


def test_closed_loop_releases_the_brake_within_nuplans_comfort_bounds(index) -> None:
    """nuPlan reads the jerk as a Savitzky–Golay derivative that overshoots a kink in the
    acceleration, most at the first step: with the actuator at 4 m/s³ an ego that starts
    braking at -1.4 m/s² and releases the brake reads 4.11 m/s³ at step 0, at the edge of the
    4.13 bound (and past it once steering adds to it). Now it reads under 3/4 of the bound,
    and every comfort check passes."""
    from evaluation import metrics as M

    class CentreFastest:  # the centred proposal that gets furthest (no weaving between plans)
        def score(self, signals: np.ndarray) -> np.ndarray:
            last = signals[:, -1]
            return last[:, SIGNAL_INDEX["progress"]] - 100 * np.abs(
                last[:, SIGNAL_INDEX["lane_offset"]])

    start = EgoState(X0 - 58.0, Y0 + LEFT_Y, 0.0, 8.0, -1.4)
    r = simulate(Scene(index, AgentTracks.empty(80 + T), DT), start, CentreFastest(),
                 SimConfig(steps=80), None)
    assert r.accel[0] == -1.4 and r.accel[-1] > 0.0  # released, then accelerated
    ego = M.trajectory_of(r.as_plans(), DT)
    assert np.abs(M.lon_jerk(ego)).max() <= 0.75 * M.MAX_ABS_LON_JERK_MPS3
    assert M.comfort_checks(ego) == dict.fromkeys(M.comfort_checks(ego), True)


def test_closed_loop_stops_within_nuplans_comfort_bounds(index) -> None:
    """Stopping at 8 m/s behind a stopped car 38 m ahead: with the old controller (4 m/s³,
    steering at up to 1 rad/s whatever the speed) nuPlan read a longitudinal jerk of 13.4
    m/s³, most of it the yaw acceleration its box-centre shift adds; now the actuator stays
    within its 4 m/s³ braking and 2.5 m/s³ release (no emergency), releases the brake as it
    slows (|a| ≤ √(2 J v)), and the read jerk is under 0.9 of the bound."""
    from evaluation import metrics as M
    from evaluation.planning.tracker import BRAKE_JERK_MPS3, JERK_LIMIT_MPS3

    steps = 200
    lead = car(np.full(steps + T, -20.0), np.full(steps + T, LEFT_Y))
    r = simulate(Scene(index, lead, DT), ego_at(-58.0, 8.0), ExpertRules(),
                 SimConfig(steps=steps), None)
    assert (r.x - X0 + EGO_FRONT_M < -20.0 - 2.25).all() and r.speed[-1] < 0.05
    jerk = np.diff(r.accel) / DT
    assert jerk.min() >= -BRAKE_JERK_MPS3 - 1e-9 and jerk.max() <= JERK_LIMIT_MPS3 + 1e-9
    assert (np.abs(r.accel) <= np.sqrt(2 * JERK_LIMIT_MPS3 * r.speed) + 1e-9).all()
    ego = M.trajectory_of(r.as_plans(), DT)
    assert np.abs(M.lon_jerk(ego)).max() <= 0.9 * M.MAX_ABS_LON_JERK_MPS3


def test_closed_loop_starts_with_the_wheels_of_the_logged_yaw_rate(index) -> None:
    """On the left-turn connector (radius 11.75 m) at 5 m/s, ω = v / R: the wheels start at
    atan(L / R), not straight (straight wheels mid-turn turned at the rate limit in the first
    steps, a yaw-acceleration spike)."""
    from evaluation.planning.bicycle import WHEELBASE_M

    r_turn, v = 11.75, 5.0
    a = np.radians(-60.0)  # a third of the way round the arc centred on (-10, 10)
    start = EgoState(X0 - 10 + r_turn * np.cos(a), Y0 + 10 + r_turn * np.sin(a), a + np.pi / 2,
                     v, 0.0, v / r_turn)
    r = simulate(Scene(index, AgentTracks.empty(4 + T), DT), start, ExpertRules(),
                 SimConfig(steps=4), None)
    assert r.steer[0] == pytest.approx(np.arctan(WHEELBASE_M / r_turn))
