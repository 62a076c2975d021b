"""Tests of the nuPlan closed-loop metrics (`evaluation.metrics`).

The golden tests replay the nuPlan devkit's own metric test scenes
(``nuplan/planning/metrics/evaluation_metrics/common/test/json/``, motional/nuplan-devkit
@e9241677, Apache-2.0). Each scene's ``expected`` values were computed by the devkit's metric
code, so they are the reference these functions must reproduce. They are reference data of the
devkit, not of this project, and live outside the repository in
``../shared/nuplan_metric_fixtures/`` (its README.md describes them); where that directory is
missing, the golden tests fail with a message that says so (as the devkit-DB tests do).
Tolerances are the devkit's own (``metric_statistic_test``): statistics with atol 1e-2, time
series rounded to 2 decimals.

Scenes whose metric needs the devkit's Las Vegas map (drivable area, driving direction, route
progress, speed limit) are replayed from the map-derived intermediate values the devkit
reports; the hand-made tests below check the same functions on tiny arrays, and the map
adapters on the tiny test town.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from tiny_town import C_LEFT, NAME, NORTH, VERSION, W_LEFT, W_RIGHT, X0, Y0, town_layers

from etl.nuplan.map_writer import write_map
from etl.nuplan.maps import load_map
from evaluation import metrics as M
from features.geometry import MapIndex
from features.signals import CATEGORY_CODES, AgentTracks, Plans

FIXTURES = Path(__file__).resolve().parents[3] / "shared" / "nuplan_metric_fixtures"


def scene(name: str) -> dict:
    path = FIXTURES / name
    assert FIXTURES.is_dir(), (
        f"nuPlan devkit metric fixtures not found at {FIXTURES} (expected the shared checkout "
        "beside the repository): the golden tests cannot run without them")
    return json.loads(path.read_text())


def ego_of(d: dict) -> M.EgoTrajectory:
    """The devkit's ``setup_history``: rear-axle poses, rear-axle velocity and acceleration in
    the ego frame, no angular velocity."""
    states = [d["ego"], *d.get("ego_future_states", [])]

    def col(key: str, i: int) -> np.ndarray:
        return np.array([s[key][i] for s in states], dtype=np.float64)

    t = np.array([s["time_us"] for s in states]) / 1e6
    return M.EgoTrajectory(t, col("pose", 0), col("pose", 1), col("pose", 2),
                           col("velocity", 0), col("velocity", 1),
                           col("acceleration", 0), col("acceleration", 1))


def agents_of(d: dict) -> AgentTracks:
    """The devkit's ``from_scene_to_tracked_objects`` per step: boxes (width, length) =
    ``size``, speed along the heading; one column per (kind, id)."""
    worlds = [d["world"], *d.get("world_future_states", [])]
    kinds = {"vehicles": "vehicle", "bicycles": "bicycle", "pedestrians": "pedestrian"}
    columns: dict[tuple[str, int], tuple[float, float, int]] = {}
    for w in worlds:
        for kind, cat in kinds.items():
            for o in w.get(kind, []):
                width, length = o["box"].get("size", [0.5, 0.5])
                columns.setdefault((kind, o["id"]), (length, width, CATEGORY_CODES[cat]))
    keys = list(columns)
    shape = (len(worlds), len(keys))
    x, y, h, vx, vy = (np.zeros(shape) for _ in range(5))
    valid = np.zeros(shape, dtype=bool)
    for t, w in enumerate(worlds):
        for kind in kinds:
            for o in w.get(kind, []):
                j = keys.index((kind, o["id"]))
                x[t, j], y[t, j], h[t, j] = o["box"]["pose"]
                vx[t, j], vy[t, j] = o["speed"] * np.cos(h[t, j]), o["speed"] * np.sin(h[t, j])
                valid[t, j] = True
    length, width, category = (np.array([columns[k][i] for k in keys]) for i in range(3))
    return AgentTracks(x, y, h, vx, vy, valid, length.astype(float), width.astype(float),
                       category.astype(np.int64))


def assert_statistics(expected: list, actual: list) -> None:
    """The devkit's comparison: same types in order, values within atol 1e-2."""
    assert [t for t, _ in actual] == [t for t, _ in expected]
    for (kind, want), (_, got) in zip(expected, actual, strict=True):
        if kind == "BOOLEAN":
            assert bool(got) == bool(want), kind
        else:
            assert np.isclose(want, got, atol=1e-2), (kind, want, got)


# --------------------------------------------------------------------- golden: kinematics

KINEMATIC_SCENES = [  # scene, metric, within-bound thresholds the devkit's test used
    ("ego_acceleration/ego_acceleration.json", M.acceleration, None),
    ("ego_lon_acceleration/ego_lon_acceleration.json", M.lon_acceleration, (0.0, 10.0)),
    ("ego_lat_acceleration/ego_lat_acceleration.json", M.lat_acceleration, (-10.0, 10.0)),
    ("ego_jerk/ego_jerk.json", M.jerk, (-7.0, 7.0)),
    ("ego_lon_jerk/ego_lon_jerk.json", M.lon_jerk, (-8.0, 8.0)),
    ("ego_lat_jerk/ego_lat_jerk.json", M.lat_jerk, None),
    ("ego_yaw_rate/ego_yaw_rate.json", M.yaw_rate, (-5.0, 5.0)),
    ("ego_yaw_acceleration/ego_yaw_acceleration.json", M.yaw_acceleration, (-3.0, 3.0)),
]


@pytest.mark.parametrize(("name", "metric", "bounds"), KINEMATIC_SCENES,
                         ids=[s[0].split("/")[0] for s in KINEMATIC_SCENES])
def test_kinematic_metrics_match_the_devkit(name, metric, bounds) -> None:
    d = scene(name)
    ego = ego_of(d)
    values = metric(ego)
    series = d["expected"]["time_series"]
    assert (ego.time_s * 1e6).round().astype(int).tolist() == series["time_stamps"]
    assert np.round(values, 2).tolist() == series["values"]
    stats = M.summary_statistics(values)
    actual = [(k.upper(), stats[k.lower()]) for k, _ in d["expected"]["statistics"]
              if k != "BOOLEAN"]
    if bounds is not None:
        actual.append(("BOOLEAN", M.within_bounds(values, *bounds)))
    assert_statistics(d["expected"]["statistics"], actual)


def test_mean_speed_matches_the_devkit() -> None:
    d = scene("ego_mean_speed/ego_mean_speed.json")
    assert_statistics(d["expected"]["statistics"], [("VALUE", M.mean_speed(ego_of(d)))])


def test_comfort_of_the_devkit_comfort_scene() -> None:
    """Not golden: the devkit's test expects False only because it never computes the six
    sub-metrics it combines (their ``within_bound_status`` stays at its initial False). Their
    values on this scene are far inside nuPlan's bounds, so the scene is comfortable."""
    ego = ego_of(scene("ego_is_comfortable/ego_is_comfortable.json"))
    assert M.comfort_checks(ego) == dict.fromkeys(M.comfort_checks(ego), True)
    assert np.abs(M.lon_acceleration(ego)).max() < 0.6
    assert np.abs(M.jerk(ego)).max() < 0.5
    assert M.is_comfortable(ego)


# --------------------------------------------------------------------- golden: collisions

COLLISION_SCENES = {  # scene → (the ego is in several lanes, as the devkit's test says; types)
    "active_front_collision": (False, [M.CollisionType.ACTIVE_FRONT]),
    "active_lateral_collision": (True, [M.CollisionType.ACTIVE_LATERAL]),
    "active_rear_collision": (False, [M.CollisionType.ACTIVE_REAR]),
    "multiple_collisions": (False, [M.CollisionType.ACTIVE_LATERAL,
                                    M.CollisionType.ACTIVE_FRONT, M.CollisionType.ACTIVE_FRONT]),
    "no_collision": (False, []),
    "stopped_ego_collision": (False, [M.CollisionType.STOPPED_EGO]),
    "stopped_track_collision": (False, [M.CollisionType.STOPPED_TRACK]),
}


@pytest.mark.parametrize("name", list(COLLISION_SCENES))
def test_at_fault_collisions_match_the_devkit(name: str) -> None:
    """The devkit takes "ego in several lanes" from its map (its lane-change metric); its test
    of the lateral collision says the ego is changing lanes there, so that flag is given."""
    d = scene(f"no_ego_at_fault_collision/{name}.json")
    ego, agents = ego_of(d), agents_of(d)
    multi_lane, kinds = COLLISION_SCENES[name]
    collisions = M.find_collisions(ego, agents, np.full(ego.num_steps, multi_lane))
    assert [c.kind for c in collisions] == kinds
    at_fault = [c for c in collisions if c.at_fault]
    classes = {"vru": "VRUs", "vehicle": "vehicles", "object": "objects"}
    stats = [("BOOLEAN", not at_fault), ("COUNT", len(at_fault))]
    stats += [("COUNT", sum(c.agent_class == k for c in at_fault)) for k in classes]
    for k in classes:
        energy = [c.delta_v_mps for c in at_fault if c.agent_class == k]
        if energy:
            stats += [("MAX", max(energy)), ("MIN", min(energy)), ("MEAN", np.mean(energy))]
    assert_statistics(d["expected"]["statistics"], stats)
    assert M.at_fault_collision_score(collisions) == (1.0 if not at_fault else 0.0)


TTC_SCENES = ["ego_stopped", "in_collision", "no_collisions", "no_relevant_tracks",
              "time_to_collision_above_threshold"]


@pytest.mark.parametrize("name", TTC_SCENES)
def test_time_to_collision_matches_the_devkit(name: str) -> None:
    """With the devkit's map flags for these one-state scenes: the ego within one lane and
    outside intersections."""
    d = scene(f"time_to_collision_within_bound/{name}.json")
    p = d["metric_parameters"]
    ego, agents = ego_of(d), agents_of(d)
    ttc = M.time_to_collision(ego, agents, step_s=p["time_step_size"],
                              horizon_s=p["time_horizon"])
    assert np.round(ttc, 2).tolist() == d["expected"]["time_series"]["values"]
    within = M.ttc_within_bound(ego, agents, least_min_ttc_s=p["least_min_ttc"],
                                step_s=p["time_step_size"], horizon_s=p["time_horizon"])
    assert_statistics(d["expected"]["statistics"], [("MIN", ttc.min()), ("BOOLEAN", within)])


# ------------------------------------- golden: map-derived values the devkit reports

@pytest.mark.parametrize("name", ["ego_progress_along_expert_route", "ego_drives_backward",
                                  "ego_no_progress_along_expert_route", "ego_no_route"])
def test_progress_ratio_from_the_devkit_progress(name: str) -> None:
    """The devkit's route progress totals (expert, then ego; map-derived) give its ratio."""
    expected = scene(f"ego_progress_along_expert_route/{name}.json")["expected"]["statistics"]
    values = [v for k, v in expected if k == "VALUE"]
    if len(values) == 1:  # no route: only the expert's 0 m is reported
        ratio = M.progress_along_expert_route(0.0, None)
    else:
        ratio = M.progress_along_expert_route(values[1], values[0])
    assert np.isclose(ratio, expected[-1][1], atol=1e-2)
    assert M.ego_is_making_progress(ratio) == float(expected[-1][1] >= 0.2)


@pytest.mark.parametrize(("name", "violation_m"), [
    ("ego_does_not_drive_backward", 6.0), ("ego_drives_backward", 6.0),
    ("ego_slightly_drives_backward", 15.0)])  # the thresholds of the devkit's tests
def test_driving_direction_score_from_the_devkit_progress(name: str, violation_m: float) -> None:
    """The devkit's least progress within 1 s (map-derived) as one step's progress."""
    d = scene(f"driving_direction_compliance/{name}.json")
    value, min_progress = (v for _, v in d["expected"]["statistics"])
    time_s = ego_of(d).time_s
    progress = np.zeros(len(time_s))
    progress[-1] = min_progress
    assert M.min_progress_over_horizon_m(progress, time_s) == pytest.approx(min_progress)
    assert M.driving_direction_compliance(progress, time_s, violation_m=violation_m) == value


def test_speed_limit_violation_statistics_from_the_devkit_overspeed() -> None:
    """The devkit's overspeed series (speed − the map's limit) gives its violation statistics."""
    d = scene("speed_limit_compliance/speed_limit_violation.json")
    series = d["expected"]["time_series"]
    over, time_s = np.array(series["values"]), np.array(series["time_stamps"]) / 1e6
    stats = M.speed_limit_violations(over, time_s)
    assert_statistics(d["expected"]["statistics"], [
        ("COUNT", stats["count"]), ("MAX", stats["max"]), ("MIN", stats["min"]),
        ("MEAN", stats["mean"]), ("BOOLEAN", stats["count"] == 0)])
    # as speeds over a 1 m/s limit: 26.73 m/s·s over 4 s is far past 2.23 m/s → 0
    assert M.speed_limit_compliance(over + 1.0, np.ones_like(over), time_s) == 0.0


# ------------------------------------------------------------------ hand-made: kinematics


def _straight(speed_mps: np.ndarray, dt_s: float = 0.05) -> M.EgoTrajectory:
    x = np.r_[0.0, np.cumsum(speed_mps[:-1]) * dt_s]
    plans = Plans(x[None], np.zeros_like(x)[None], np.zeros_like(x)[None], speed_mps[None],
                  np.gradient(speed_mps, dt_s)[None])
    return M.trajectory_of(plans, dt_s)


def test_cruising_is_comfortable_and_hard_braking_is_not() -> None:
    cruise = _straight(np.full(80, 10.0))
    assert np.allclose(M.lon_acceleration(cruise), 0.0)
    assert M.is_comfortable(cruise)
    brake = _straight(np.maximum(10.0 - 6.0 * np.arange(80) * 0.05, 0.0))
    assert M.lon_acceleration(brake).min() < M.MIN_LON_ACCEL_MPS2
    checks = M.comfort_checks(brake)
    assert not checks["ego_lon_acceleration"] and not M.is_comfortable(brake)
    assert checks["ego_lat_acceleration"] and checks["ego_yaw_rate"]


def test_from_poses_derives_ego_frame_states() -> None:
    t = np.arange(40) * 0.05
    heading = np.full(40, np.pi / 2)  # driving north at 5 m/s
    ego = M.EgoTrajectory.from_poses(t, np.zeros(40), 5.0 * t, heading)
    assert np.allclose(ego.vx, 5.0) and np.allclose(ego.vy, 0.0)
    assert np.allclose(ego.speed, 5.0) and M.mean_speed(ego) == pytest.approx(5.0)
    assert np.allclose(ego.centre_xy[:, 0], 0.0)
    assert np.allclose(ego.centre_xy[:, 1] - ego.y, M.EGO_CENTRE_OFFSET_M)
    turning = M.EgoTrajectory.from_poses(t, 10 * np.cos(0.5 * t), 10 * np.sin(0.5 * t),
                                         0.5 * t + np.pi / 2)  # 10 m radius, 5 m/s
    assert np.allclose(M.yaw_rate(turning), 0.5)
    assert np.allclose(turning.ay[2:-2], 2.5, atol=1e-2)  # v²/r, to the left
    with pytest.raises(ValueError, match="strictly increasing"):
        M.EgoTrajectory.from_poses(t[::-1], np.zeros(40), t, heading)


def test_within_bounds_is_strict_and_p90_is_the_devkits() -> None:
    assert M.within_bounds([1.0, 2.0], 0.0, 3.0)
    assert not M.within_bounds([1.0, 3.0], 0.0, 3.0)
    stats = M.summary_statistics(np.array([-1.14, -0.26, 0.61, 1.49, 2.37]))
    assert stats["p90"] == 2.37 and stats["max"] == 2.37 and stats["min"] == -1.14


# ----------------------------------------------------------- hand-made: collisions and TTC


def _agents(x: list[float], category: list[str], speed: list[float] | None = None,
            steps: int = 1, length: float = 4.0, width: float = 2.0) -> AgentTracks:
    n = len(x)
    xs = np.tile(np.asarray(x, dtype=float), (steps, 1))
    v = np.tile(np.asarray(speed or [0.0] * n, dtype=float), (steps, 1))
    zeros = np.zeros((steps, n))
    return AgentTracks(xs, zeros.copy(), zeros.copy(), v, zeros.copy(), np.ones((steps, n), bool),
                       np.full(n, length), np.full(n, width),
                       np.array([CATEGORY_CODES[c] for c in category]))


def _ego_at(x: float, speed: float, steps: int = 1) -> M.EgoTrajectory:
    t = np.arange(steps) * 0.05
    z = np.zeros(steps)
    return M.EgoTrajectory(t, x + speed * t, z, z, np.full(steps, speed), z, z, z)


def test_collision_multiplier_by_agent_class() -> None:
    ego = _ego_at(0.0, 5.0)  # box from x = -1.127 to 4.049
    assert M.at_fault_collisions(ego, _agents([20.0], ["vehicle"])) == 1.0
    assert M.at_fault_collisions(ego, _agents([5.5], ["traffic_cone"], length=3.0)) == 0.5
    assert M.at_fault_collisions(ego, _agents([5.5, 4.5], ["barrier", "traffic_cone"],
                                              length=3.0)) == 0.0
    assert M.at_fault_collisions(ego, _agents([5.5], ["vehicle"], length=3.0)) == 0.0
    assert M.at_fault_collisions(ego, _agents([5.5], ["pedestrian"], length=3.0)) == 0.0
    rear = M.find_collisions(ego, _agents([-2.5], ["vehicle"], [8.0], length=3.0))
    assert [(c.kind, c.at_fault) for c in rear] == [(M.CollisionType.ACTIVE_REAR, False)]
    assert rear[0].delta_v_mps == pytest.approx(1.5)  # half of 8 − 5 m/s
    stopped = _ego_at(0.0, 0.0)
    assert M.at_fault_collisions(stopped, _agents([5.5], ["vehicle"], length=3.0)) == 1.0


def test_collision_counts_once_per_agent() -> None:
    ego = _ego_at(0.0, 5.0, steps=5)
    collisions = M.find_collisions(ego, _agents([6.0], ["vehicle"], [5.0], steps=5))
    assert [(c.step, c.kind) for c in collisions] == [(0, M.CollisionType.ACTIVE_FRONT)]


def test_time_to_collision_with_a_stopped_vehicle_ahead() -> None:
    # the gap from the front bumper (4.049) to the vehicle's back (13.0) closes at 1 m per step
    ego, agents = _ego_at(0.0, 10.0), _agents([15.0], ["vehicle"])
    assert M.time_to_collision(ego, agents)[0] == pytest.approx(0.9)
    assert not M.ttc_within_bound(ego, agents)
    far = _agents([16.0], ["vehicle"])
    assert M.time_to_collision(ego, far)[0] == pytest.approx(1.0)
    assert M.ttc_within_bound(ego, far)
    assert M.time_to_collision(ego, _agents([45.0], ["vehicle"]))[0] == math.inf
    assert M.time_to_collision(_ego_at(0.0, 0.0), agents)[0] == math.inf  # a stopped ego
    behind = _agents([-15.0], ["vehicle"], [20.0])  # behind: never considered
    assert M.time_to_collision(ego, behind)[0] == math.inf


# ------------------------------------------------------------ hand-made: map-derived metrics


def test_drivable_area_compliance() -> None:
    assert M.drivable_area_compliance(np.array([0.0, 0.5, 0.0])) == 0.0
    assert M.drivable_area_compliance(np.array([0.0, 0.29, 0.1])) == 1.0
    assert M.drivable_area_compliance(np.array([0.3])) == 0.0


def test_driving_direction_compliance() -> None:
    time_s = np.arange(61) * 0.05  # 3 s at 20 Hz
    back = np.zeros(61)
    back[20:40] = -3.0 / 20  # 3 m backwards within one second
    assert M.min_progress_over_horizon_m(back, time_s) == pytest.approx(-3.0)
    assert M.driving_direction_compliance(back, time_s) == 0.5
    assert M.driving_direction_compliance(back / 3, time_s) == 1.0  # 1 m
    assert M.driving_direction_compliance(back * 7 / 3, time_s) == 0.0  # 7 m
    forward = np.r_[0.0, np.full(60, 0.5)]
    assert M.driving_direction_compliance(forward, time_s) == 1.0


def test_speed_limit_compliance() -> None:
    time_s = np.arange(81) * 0.05  # 4 s
    speed = np.where(time_s <= 1.0 + 1e-9, 12.0, 9.0)  # 2 m/s over a 10 m/s limit for 21 steps
    limit = np.full(81, 10.0)
    loss = 21 * 2.0 * 0.05 / (M.MAX_OVERSPEED_MPS * 4.0)
    assert M.speed_limit_compliance(speed, limit, time_s) == pytest.approx(1 - loss)
    assert M.speed_limit_compliance(np.full(81, 9.0), limit, time_s) == 1.0
    assert M.speed_limit_compliance(speed, np.full(81, np.nan), time_s) == 1.0  # unknown
    stats = M.speed_limit_violations(M.overspeed_mps(speed, limit), time_s)
    assert stats["count"] == 1 and stats["max"] == pytest.approx(2.0)


def test_progress_ratio() -> None:
    assert M.progress_along_expert_route(10.0, 20.0) == 0.5
    assert M.progress_along_expert_route(30.0, 20.0) == 1.0
    assert M.progress_along_expert_route(1.0, 0.5) == 1.0  # both under 2 m
    assert M.progress_along_expert_route(-3.0, 20.0) == 0.0
    assert M.progress_along_expert_route(-1.0, 20.0) == 0.1
    assert M.progress_along_expert_route(5.0, None) == 1.0
    assert M.ego_is_making_progress(0.19) == 0.0 and M.ego_is_making_progress(0.2) == 1.0


# -------------------------------------------------------------------------- the score


def test_score_is_multipliers_times_weighted_mean() -> None:
    metrics = {"no_ego_at_fault_collisions": 1.0, "drivable_area_compliance": 1.0,
               "driving_direction_compliance": 0.5, "ego_is_making_progress": 1.0,
               "ego_progress_along_expert_route": 0.8, "time_to_collision_within_bound": 1.0,
               "speed_limit_compliance": 0.5, "ego_is_comfortable": 0.0}
    assert M.closed_loop_score(metrics) == pytest.approx(0.5 * (5 * 0.8 + 5 + 4 * 0.5) / 16)
    assert M.closed_loop_score({**metrics, "no_ego_at_fault_collisions": 0.0}) == 0.0
    perfect = dict.fromkeys(metrics, 1.0)
    assert M.closed_loop_score(perfect) == 1.0
    with pytest.raises(KeyError, match="speed_limit_compliance"):
        M.closed_loop_score({k: v for k, v in metrics.items() if k != "speed_limit_compliance"})


def test_aggregate_per_type_and_overall() -> None:
    rows = [{"scenario_type": "following", "score": 1.0, "ego_is_comfortable": True},
            {"scenario_type": "following", "score": 0.5, "ego_is_comfortable": False},
            {"scenario_type": "turn", "score": 0.0, "ego_is_comfortable": True, "name": "x"}]
    out = M.aggregate(rows)
    assert out["per_type"]["following"]["score"] == 0.75
    assert out["per_type"]["following"]["num_scenarios"] == 2
    assert out["per_type"]["turn"]["score"] == 0.0
    assert out["overall"]["score"] == pytest.approx(0.5)  # over scenarios, as nuPlan
    assert out["overall"]["ego_is_comfortable"] == pytest.approx(2 / 3)
    assert "name" not in out["overall"]


# -------------------------------------------------------------- map adapters (tiny town)


@pytest.fixture(scope="module")
def town(tmp_path_factory: pytest.TempPathFactory) -> MapIndex:
    root = tmp_path_factory.mktemp("maps")
    write_map(root, NAME, VERSION, town_layers())
    return MapIndex.of(load_map(root, NAME))


def _drive(x0: float, y: float, speed: float, heading: float = 0.0,
           seconds: float = 4.0) -> M.EgoTrajectory:
    """Rear axle along y (town coordinates) at ``speed`` along +x, heading ``heading``."""
    t = np.arange(int(round(seconds / 0.05))) * 0.05
    return M.EgoTrajectory.from_poses(t, X0 + x0 + speed * t, np.full(len(t), Y0 + y),
                                      np.full(len(t), heading))


def test_scenario_metrics_along_the_west_road(town: MapIndex) -> None:
    ego = _drive(-50.0, -5.25, 10.0)  # right lane, 13.4 m/s limit
    expert = _drive(-50.0, -5.25, 12.0)
    empty = AgentTracks.empty(ego.num_steps)
    out = M.scenario_metrics(ego, empty, expert, town)
    assert {k: out[k] for k in M.CLS_MULTIPLIERS} == dict.fromkeys(M.CLS_MULTIPLIERS, 1.0)
    assert out["ego_progress_m"] == pytest.approx(39.5)
    assert out["expert_progress_m"] == pytest.approx(47.4)
    assert out["ego_progress_along_expert_route"] == pytest.approx(39.5 / 47.4)
    assert out["speed_limit_compliance"] == 1.0 and out["ego_is_comfortable"] == 1.0
    expected = (5 * 39.5 / 47.4 + 5 + 4 + 2) / 16
    assert out["score"] == pytest.approx(expected)
    fast = _drive(-50.0, -5.25, 16.0, seconds=2.0)  # 2.6 m/s over the limit throughout
    assert M.scenario_metrics(fast, AgentTracks.empty(fast.num_steps), fast,
                              town)["speed_limit_compliance"] == 0.0


def test_map_adapters(town: MapIndex) -> None:
    ego = _drive(-50.0, -5.25, 10.0)
    assert not M.ego_in_multiple_lanes_or_off_lanes(town, ego).any()
    assert M.ego_in_multiple_lanes_or_off_lanes(town, _drive(-50.0, -3.5, 10.0)).all()
    assert np.allclose(M.corners_outside_drivable_m(town, ego), 0.0)
    # rear axle 1.9 m beyond the road's south edge (y = -7) in x ∈ [-30, -10] (no carpark)
    off = _drive(-25.0, -7.7, 1.0, seconds=1.0)
    outside = M.corners_outside_drivable_m(town, off)
    assert np.allclose(outside, 0.7 + M.EGO_WIDTH_M / 2)
    assert M.drivable_area_compliance(outside) == 0.0
    progress = M.lane_progress_m(town, ego)
    # 0.5 m a step; 0 at the start and, as the devkit counts, on entering the connector
    # (the centre passes x = -10 at the second-to-last step) and at the step after
    assert progress[0] == 0.0 and np.allclose(progress[1:-2], 0.5)
    assert np.all(progress[-2:] == 0.0)
    backwards = _drive(-20.0, -5.25, -5.0)  # heading east, rolling west at 5 m/s
    assert M.driving_direction_compliance(M.lane_progress_m(town, backwards),
                                          backwards.time_s) == 0.5  # 5.25 m within 1 s
    into = _drive(-20.0, -5.25, 10.0)  # the straight connector joins 13.4 and 15.6 m/s lanes
    limits = M.speed_limits_mps(town, into)
    assert limits[0] == pytest.approx(13.4) and limits[-1] == pytest.approx(15.6)
    assert np.nanmax(limits) == pytest.approx(15.6)
    inside = M.ego_in_intersection(town, into)
    assert not inside[0] and inside[int(1.5 / 0.05)]


# ------------------------------------------- route progress (the devkit's roadblock chain)


def _along(points, speed: float = 10.0) -> M.EgoTrajectory:
    """Rear axle along the polyline through ``points`` (town coordinates) at ``speed``,
    heading along it, every 0.05 s."""
    line = shapely.LineString(points)
    s = np.arange(0.0, line.length, speed * 0.05)
    xy = shapely.get_coordinates(shapely.line_interpolate_point(line, s))
    ahead = shapely.get_coordinates(shapely.line_interpolate_point(line, s + 0.5))
    heading = np.arctan2(*(ahead - xy)[:, ::-1].T)
    heading[-1] = heading[-2]
    return M.EgoTrajectory.from_poses(0.05 * np.arange(len(s)), X0 + xy[:, 0], Y0 + xy[:, 1],
                                      heading)


def _driven_m(traj: M.EgoTrajectory) -> float:
    return float(np.hypot(*np.diff(traj.centre_xy, axis=0).T).sum())


def test_route_progress_ignores_a_lane_change_within_the_roadblock(town: MapIndex) -> None:
    """A lane change inside the west road's lane group is progress along the road only: the
    roadblock is measured on one baseline. Walking the baselines of both lanes the expert
    touched, as this code once did, counted the right lane's 50 m and then the left's."""
    change = [(-55.0, -5.25), (-45.0, -5.25), (-35.0, -1.75), (-25.0, -1.75)]
    expert = _along(change)
    chain = M.expert_roadblock_chain(town, expert)
    assert chain is not None and chain.node.tolist() == [town.map.node_of(W_RIGHT)]
    (progress,) = M.route_progress_m(town, expert, [expert])
    dx = expert.centre_xy[-1, 0] - expert.centre_xy[0, 0]  # ~29.9 m along the road
    assert progress == pytest.approx(dx, abs=0.01) and _driven_m(expert) > dx + 0.5
    straight = _along([(-55.0, -1.75), (-25.0, -1.75)])  # an ego that stays in its lane
    assert M.route_progress_m(town, expert, [straight])[0] == pytest.approx(
        straight.centre_xy[-1, 0] - straight.centre_xy[0, 0], abs=0.01)


def test_route_progress_follows_the_branch_the_expert_took(town: MapIndex) -> None:
    """Entering the fork the centre lies in both the straight and the left connector; the
    route keeps both until it leaves one (the devkit's candidate sets, then
    remove_extra_lane_connectors), so the chain is the left turn only, and the expert's
    progress is the length it drove. An ego that goes straight leaves the route: only its
    progress up to there counts."""
    a = np.radians(np.linspace(-90.0, 0.0, 60))  # C_LEFT's arc, centre (-10, 10), r 11.75
    arc = np.column_stack([-10 + 11.75 * np.cos(a), 10 + 11.75 * np.sin(a)])
    expert = _along(np.vstack([[-40.0, -1.75], arc, [1.75, 30.0]]))
    chain = M.expert_roadblock_chain(town, expert)
    assert chain is not None
    assert chain.node.tolist() == [town.map.node_of(n) for n in (W_LEFT, C_LEFT, NORTH)]
    (progress,) = M.route_progress_m(town, expert, [expert])
    assert progress == pytest.approx(_driven_m(expert), rel=0.02)
    half = _along([(-40.0, -1.75), (-25.0, -1.75)])
    assert M.route_progress_m(town, expert, [half])[0] == pytest.approx(_driven_m(half), abs=0.1)
    straight = _along([(-40.0, -1.75), (30.0, -1.75)])
    gone = M.route_progress_m(town, expert, [straight])[0]
    assert 30.0 <= gone < 40.0 < _driven_m(straight)  # to the junction (x = -10) and a bit in
