"""Per-step signals on hand-made scenes with known answers (the tiny town of tests/tiny_town.py:
an eastbound two-lane road at y ∈ [-7, 0] (paved to y = 7) into a signalised intersection at
the origin, a crosswalk at x ∈ [12, 16] on the east leg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely
from agent_signals_reference import agent_signals
from hypothesis import given, settings
from hypothesis import strategies as st
from tiny_town import C_STRAIGHT_L, NAME, VERSION, X0, Y0, town_layers

from etl.nuplan.map_writer import write_map
from etl.nuplan.maps import load_map
from features.catalogue import NUM_SIGNALS, SIGNAL_INDEX, SIGNAL_NAMES, SIGNALS
from features.geometry import MapIndex
from features.signals import (
    CATEGORY_CODES,
    EGO_FRONT_M,
    LIGHT_CODES,
    AgentTracks,
    Plans,
    Scene,
    footprint_corners,
    signals_for,
)
from features.signals.agents import _agent_signals
from features.signals.ego import _kinematics
from features.signals.road import _map_signals

T, DT = 80, 0.05
TIME = np.arange(T) * DT


@pytest.fixture(scope="module")
def index(tmp_path_factory: pytest.TempPathFactory) -> MapIndex:
    root: Path = tmp_path_factory.mktemp("maps")
    write_map(root, NAME, VERSION, town_layers())
    return MapIndex.of(load_map(root, NAME))


def plan(x: np.ndarray, y: np.ndarray, dt: float = DT) -> Plans:
    """A plan through local points (heading and speed from the path)."""
    gx, gy = X0 + x, Y0 + y
    heading = np.arctan2(np.gradient(gy), np.gradient(gx))
    speed = np.hypot(np.gradient(gx, dt), np.gradient(gy, dt))
    return Plans(gx[None], gy[None], heading[None], speed[None], np.gradient(speed, dt)[None])


def agents(*tracks: tuple[str, np.ndarray, np.ndarray, float, float, float]) -> AgentTracks:
    """Tracks (category, x [T], y [T] local, heading, length, width)."""
    xs = np.stack([X0 + t[1] for t in tracks], 1)
    ys = np.stack([Y0 + t[2] for t in tracks], 1)
    head = np.stack([np.full(T, t[3]) for t in tracks], 1)
    vx, vy = np.gradient(xs, DT, axis=0), np.gradient(ys, DT, axis=0)
    return AgentTracks(
        xs,
        ys,
        head,
        vx,
        vy,
        np.ones(xs.shape, bool),
        np.array([t[4] for t in tracks]),
        np.array([t[5] for t in tracks]),
        np.array([CATEGORY_CODES[t[0]] for t in tracks]),
    )


def channel(sig: np.ndarray, name: str) -> np.ndarray:
    return sig[0, :, SIGNAL_INDEX[name]]


def test_catalogue_shape_and_finite_output(index: MapIndex) -> None:
    sc = Scene(index, AgentTracks.empty(T), DT)
    sig = signals_for(sc, plan(-55 + 5 * TIME, np.full(T, -1.75)))
    assert sig.shape == (1, T, NUM_SIGNALS) == (1, T, len(SIGNALS)) and sig.dtype == np.float32
    assert np.isfinite(sig).all()
    assert len(SIGNAL_NAMES) >= 40


def test_plan_leaving_the_road_has_negative_margin_at_the_right_steps(index: MapIndex) -> None:
    # along the left lane, then a drift to the north across the paved edge at y = 7
    x = -55 + 6 * TIME
    y = -1.75 + 12 * np.clip((TIME - 1.5) / 2.0, 0, 1) ** 2
    p = plan(x, y)
    sig = signals_for(Scene(index, AgentTracks.empty(T), DT), p)
    margin = channel(sig, "drivable_margin")
    # reference: shapely, exact, on the footprint corners
    road = shapely.union_all(
        [
            shapely.box(X0 - 60, Y0 - 7, X0 - 10, Y0 + 7),
            shapely.box(X0 - 10, Y0 - 10, X0 + 10, Y0 + 10),
        ]
    )
    corners = footprint_corners(p)[0]
    inside = np.array([all(road.covers(shapely.Point(c)) for c in cs) for cs in corners])
    assert (margin[:20] > 0.5).all()
    assert ((margin < 0) == ~inside).all()
    assert margin[-1] < -3.0  # well off the road at the end
    # exact value on a straight stretch: 7 − (y + half width) at the first off-road step
    k = int(np.argmax(~inside))
    ref = min(
        float(shapely.distance(road.exterior, shapely.Point(c)))
        for c in corners[k]
        if not road.covers(shapely.Point(c))
    )
    assert margin[k] == pytest.approx(-ref, abs=1e-4)


def test_braking_lead_gives_the_constant_velocity_ttc(index: MapIndex) -> None:
    ego_x = -58 + 10 * TIME  # 10 m/s in the left lane
    lead_v = np.maximum(10 - 4 * TIME, 0)  # brakes at 4 m/s² from 10 m/s
    lead_x = -58 + 45 + np.concatenate([[0], np.cumsum((lead_v[1:] + lead_v[:-1]) / 2 * DT)])
    sc = Scene(index, agents(("vehicle", lead_x, np.full(T, -1.75), 0.0, 4.6, 1.9)), DT)
    sig = signals_for(sc, plan(ego_x, np.full(T, -1.75)))
    gap = lead_x - 2.3 - (ego_x + EGO_FRONT_M)  # bumper to bumper
    v_lead = np.gradient(lead_x, DT)
    closing = np.gradient(ego_x, DT) - v_lead
    expected = np.where(closing > 1e-6, gap / np.where(closing > 1e-6, closing, 1), np.inf)
    expected = np.minimum(expected, 10.0)
    np.testing.assert_allclose(channel(sig, "lead_gap"), gap, atol=1e-3)
    np.testing.assert_allclose(channel(sig, "ttc"), expected, rtol=1e-3, atol=1e-3)
    assert channel(sig, "ttc")[40] < channel(sig, "ttc")[10]  # gets worse as the lead brakes
    np.testing.assert_allclose(channel(sig, "lead_speed"), v_lead, atol=1e-3)


def test_red_light_ahead_shows_in_the_light_channel(index: MapIndex) -> None:
    node = index.map.node_of(C_STRAIGHT_L, connector=True)
    ego_x = -50 + 5 * TIME
    red = np.full(T, LIGHT_CODES["red"], np.int8)
    red[60:] = LIGHT_CODES["green"]
    sc = Scene(index, AgentTracks.empty(T), DT, lights={int(node): red})
    sig = signals_for(sc, plan(ego_x, np.full(T, -1.75)))
    assert (channel(sig, "light_red")[:60] == 1).all() and (
        channel(sig, "light_red")[60:] == 0
    ).all()
    assert (channel(sig, "light_green")[60:] == 1).all()
    # the stop line (a polygon at x ∈ [-12, -11]) is reached by the front bumper at x = -12
    np.testing.assert_allclose(
        channel(sig, "stop_line_ahead"), -12 - (ego_x + EGO_FRONT_M), atol=1e-3
    )
    # the right lane's straight connector has no light in this scene: no red there
    sig_r = signals_for(sc, plan(ego_x, np.full(T, -5.25)))
    assert (channel(sig_r, "light_red") == 0).all()


def test_pedestrian_on_the_crosswalk_ahead_is_a_vru_in_path(index: MapIndex) -> None:
    ego_x = 12 - 30 + 4 * TIME  # approaching the crosswalk on the east leg
    ped = ("pedestrian", np.full(T, 14.0), np.linspace(-6.0, -1.0, T), np.pi / 2, 0.6, 0.6)
    sc = Scene(index, agents(ped), DT)
    sig = signals_for(sc, plan(ego_x, np.full(T, -1.75)))
    vru = channel(sig, "vru_in_path")
    # in the ego's corridor (|y + 1.75| < half widths + margin) the distance is to its box
    ped_y = np.linspace(-6.0, -1.0, T)
    in_corr = np.abs(ped_y + 1.75) < 2.297 / 2 + 0.3 + 0.3
    np.testing.assert_allclose(vru[in_corr], 14 - 0.3 - (ego_x[in_corr] + EGO_FRONT_M), atol=1e-3)
    assert (vru[~in_corr] == 100.0).all()
    assert (channel(sig, "vru_on_crosswalk") < 100).all()  # it stands on the crosswalk
    assert channel(sig, "dist_pedestrian").min() > 0 and channel(sig, "collision").max() == 0


def test_collision_flag_and_distances(index: MapIndex) -> None:
    ego_x = -50 + 5 * TIME
    car = ("vehicle", -50 + 5 * TIME + 2.0, np.full(T, -1.75), 0.0, 4.6, 1.9)  # overlapping
    cone = ("traffic_cone", np.full(T, -30.0), np.full(T, -4.0), 0.0, 0.4, 0.4)
    sig = signals_for(Scene(index, agents(car, cone), DT), plan(ego_x, np.full(T, -1.75)))
    assert (channel(sig, "collision") == 1).all() and (channel(sig, "dist_vehicle") == 0).all()
    # the cone: lateral gap from the ego's right side (y = -1.75 - 1.1485) to the cone (y + 0.2)
    d = channel(sig, "dist_cone")
    assert d.min() == pytest.approx((-1.75 - 2.297 / 2) - (-4.0 + 0.2), abs=1e-3)


def test_many_plans_are_scored_together_and_match_one_by_one(index: MapIndex) -> None:
    rng = np.random.default_rng(0)
    lead = ("vehicle", -30 + 8 * TIME, np.full(T, -1.75), 0.0, 4.6, 1.9)
    sc = Scene(index, agents(lead), DT)
    ps = [
        plan(-55 + v * TIME, np.full(T, -1.75) + off)
        for v, off in zip(rng.uniform(2, 12, 6), rng.uniform(-3, 1, 6), strict=True)
    ]
    stacked = Plans(
        *(
            np.concatenate([getattr(p, f) for p in ps])
            for f in ("x", "y", "heading", "speed", "accel")
        )
    )
    together = signals_for(sc, stacked)
    alone = np.concatenate([signals_for(sc, p) for p in ps])
    np.testing.assert_array_equal(together, alone)


def test_bad_plan_input_is_rejected_clearly(index: MapIndex) -> None:
    sc = Scene(index, AgentTracks.empty(T), DT)
    with pytest.raises(ValueError, match=r"\[N, T, 3\]"):
        signals_for(sc, np.zeros((T, 3)))
    bad = np.zeros((1, T, 3))
    bad[0, 5, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        signals_for(sc, bad)
    with pytest.raises(ValueError, match="steps"):
        signals_for(sc, np.zeros((1, T - 1, 3)))


def _random_agents(rng: np.random.Generator, count: int, ego_x: np.ndarray) -> AgentTracks:
    """Agents of every category around the ego's path, moving at constant random velocities
    (a quarter of them standing still)."""
    cats = rng.choice(list(CATEGORY_CODES), count)
    x0 = rng.uniform(ego_x.min() - 20, ego_x.max() + 40, count)
    y0 = rng.uniform(-12, 8, count)
    speed = np.where(rng.random(count) < 0.25, 0.0, rng.uniform(0.5, 15, count))
    head = rng.uniform(-np.pi, np.pi, count)
    vx, vy = speed * np.cos(head), speed * np.sin(head)
    xs, ys = X0 + x0 + np.outer(TIME, vx), Y0 + y0 + np.outer(TIME, vy)
    return AgentTracks(
        xs,
        ys,
        np.broadcast_to(head, xs.shape).copy(),
        np.broadcast_to(vx, xs.shape).copy(),
        np.broadcast_to(vy, xs.shape).copy(),
        rng.random(xs.shape) < 0.9,
        rng.uniform(0.5, 12, count),
        rng.uniform(0.5, 2.6, count),
        np.array([CATEGORY_CODES[c] for c in cats]),
    )


def test_signals_do_not_depend_on_the_order_of_the_agents(index: MapIndex) -> None:
    rng = np.random.default_rng(7)
    ego_x = -55 + 9 * TIME
    a = _random_agents(rng, 30, ego_x)
    order = rng.permutation(30)
    b = AgentTracks(
        *(getattr(a, f)[:, order] for f in ("x", "y", "heading", "vx", "vy", "valid")),
        a.length[order],
        a.width[order],
        a.category[order],
    )
    p = plan(ego_x, np.full(T, -1.75))
    sig_a, sig_b = signals_for(Scene(index, a, DT), p), signals_for(Scene(index, b, DT), p)
    # equal up to float32 summation order (lane_traffic_speed averages vehicles in order)
    np.testing.assert_allclose(sig_a, sig_b, rtol=1e-6, atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**16), count=st.integers(1, 40), n=st.integers(1, 4))
def test_agent_kernel_equals_the_numpy_reference(index: MapIndex, seed, count, n) -> None:
    """The compiled ego-vs-agent kernel against the numpy implementation it replaced
    (tests/features/agent_signals_reference.py): the same value in every channel, bit for bit,
    for random agents of every category around random (bent, offset, fast or slow) plans."""
    rng = np.random.default_rng(seed)
    speed = rng.uniform(0.0, 15.0, n)
    ego_x = -55 + np.outer(speed, TIME)
    bend = rng.uniform(-2, 2, n)[:, None] * np.sin(TIME / 4.0)[None]
    y = -1.75 + rng.uniform(-2, 2, n)[:, None] + bend
    many = [plan(ego_x[i], y[i]) for i in range(n)]
    p = Plans(*(np.concatenate([getattr(q, f) for q in many]) for f in Plans.__dataclass_fields__))
    scene = Scene(index, _random_agents(rng, count, ego_x.ravel()), DT)
    got = np.full((n, T, NUM_SIGNALS), np.nan, np.float32)
    ctx = _kinematics(p, DT, got)
    _map_signals(scene, p, ctx, got)
    want = got.copy()
    agent_signals(scene, p, ctx, want)
    _agent_signals(scene, p, ctx, got)
    for k, name in enumerate(SIGNAL_NAMES):
        np.testing.assert_array_equal(got[..., k], want[..., k], err_msg=name)


def _overlap(x: np.ndarray, v: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """τ-interval [lo, hi] where |x + v τ| < e; without speed always (inside) or never."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-e - x) / v, (e - x) / v
    inside = np.abs(x) < e
    lo = np.where(v == 0, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    hi = np.where(v == 0, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    return lo, hi


def test_ttc_is_the_earliest_overlap_over_all_agents(index: MapIndex) -> None:
    """Against a direct float64 solve of every (step, agent) pair, agent by agent and all
    together: the channel may skip pairs that cannot overlap within the cap, never one that
    can."""
    rng = np.random.default_rng(11)
    ego_x = -55 + 9 * TIME
    a = _random_agents(rng, 40, ego_x)
    p = plan(ego_x, np.full(T, -1.75))

    c, s = np.cos(p.heading[0])[:, None], np.sin(p.heading[0])[:, None]  # [T, 1]
    offset = (EGO_FRONT_M - 1.127) / 2  # footprint centre ahead of the rear axle
    dx = a.x - (p.x[0, :, None] + c * offset)
    dy = a.y - (p.y[0, :, None] + s * offset)
    lon, lat = dx * c + dy * s, dy * c - dx * s
    dh = a.heading - p.heading[0][:, None]
    cdh, sdh = np.abs(np.cos(dh)), np.abs(np.sin(dh))
    e_lon = (EGO_FRONT_M + 1.127) / 2 + a.length / 2 * cdh + a.width / 2 * sdh
    e_lat = 2.297 / 2 + a.length / 2 * sdh + a.width / 2 * cdh
    v_lon = a.vx * c + a.vy * s - p.speed[0][:, None]
    v_lat = a.vy * c - a.vx * s
    lo_lon, hi_lon = _overlap(lon, v_lon, e_lon)
    lo_lat, hi_lat = _overlap(lat, v_lat, e_lat)
    start = np.maximum(np.maximum(lo_lon, lo_lat), 0.0)
    hit = a.valid & (start <= np.minimum(hi_lon, hi_lat))
    expected = np.minimum(np.where(hit, start, np.inf), 10.0)  # [T, A]
    assert ((expected > 5) & (expected < 10)).sum() > 50  # overlaps up to the cap to find
    for j in range(a.num_agents):
        alone = AgentTracks(
            *(getattr(a, f)[:, j : j + 1] for f in ("x", "y", "heading", "vx", "vy", "valid")),
            a.length[j : j + 1],
            a.width[j : j + 1],
            a.category[j : j + 1],
        )
        ttc = channel(signals_for(Scene(index, alone, DT), p), "ttc")
        np.testing.assert_allclose(ttc, expected[:, j], atol=1e-3, err_msg=f"agent {j}")
    ttc = channel(signals_for(Scene(index, a, DT), p), "ttc")
    np.testing.assert_allclose(ttc, expected.min(1), atol=1e-3)


def test_ttc_of_a_pedestrian_reaching_the_path_late_from_the_side(index: MapIndex) -> None:
    ego_x = np.full(T, -50.0)  # standing; its footprint centre is 1.461 m ahead of the axle
    ped_y = -1.75 + 12 - 1.2 * TIME  # walking towards the ego's side at 1.2 m/s
    ped = ("pedestrian", np.full(T, -50 + 1.461), ped_y, -np.pi / 2, 0.6, 0.6)
    sig = signals_for(Scene(index, agents(ped), DT), plan(ego_x, np.full(T, -1.75)))
    gap = ped_y - (-1.75) - 2.297 / 2 - 0.3  # from the ego's left side to the box
    np.testing.assert_allclose(channel(sig, "ttc"), np.minimum(gap / 1.2, 10.0), atol=1e-3)
    assert channel(sig, "ttc")[0] > 8.5  # late in the horizon: a pair near the cap


def test_region_channels_do_not_depend_on_which_grids_are_built(index: MapIndex) -> None:
    """A region's grid is built on first use by a point near one of its features; after
    that every point is queried, and far ones must still come out at the cap."""
    fresh = MapIndex(index.map)
    far, entering = (
        plan(-60 + 2 * TIME, np.full(T, -1.75)),
        plan(-45 + 12 * TIME, np.full(T, -1.75)),
    )
    both = Plans(
        *(
            np.concatenate([getattr(far, f), getattr(entering, f)])
            for f in ("x", "y", "heading", "speed", "accel")
        )
    )
    sc = Scene(fresh, AgentTracks.empty(T), DT)
    assert not fresh.has_region_grid("intersections")
    first = signals_for(sc, both)
    assert fresh.has_region_grid("intersections")
    assert (first[0, :, SIGNAL_INDEX["in_intersection"]] == -10.0).all()
    np.testing.assert_array_equal(signals_for(sc, both), first)


def test_each_distance_channel_measures_its_own_categories(index: MapIndex) -> None:
    """One 1 m box of each category in the ego's lane ahead, nearest first in the order below:
    the static channel takes the nearest static object of any kind."""
    ego_x = np.full(T, -50.0)  # standing
    order = ["generic_object", "bicycle", "czone_sign", "vehicle", "traffic_cone"]
    order += ["pedestrian", "barrier"]
    gaps = {cat: 3.0 + 4 * k for k, cat in enumerate(order)}  # front bumper to box
    tracks = [
        (cat, np.full(T, -50 + EGO_FRONT_M + gap + 0.5), np.full(T, -1.75), 0.0, 1.0, 1.0)
        for cat, gap in gaps.items()
    ]
    sig = signals_for(Scene(index, agents(*tracks), DT), plan(ego_x, np.full(T, -1.75)))
    expected = {
        "dist_vehicle": gaps["vehicle"],
        "dist_pedestrian": gaps["pedestrian"],
        "dist_bicycle": gaps["bicycle"],
        "dist_static": gaps["generic_object"],
        "dist_cone": gaps["traffic_cone"],
        "dist_construction": gaps["czone_sign"],
        "static_in_path": gaps["generic_object"],
        "vru_in_path": gaps["bicycle"],
    }
    for name, gap in expected.items():
        np.testing.assert_allclose(channel(sig, name), gap, atol=1e-4, err_msg=name)


def test_heading_across_the_wrap_gives_a_smooth_yaw_rate(index: MapIndex) -> None:
    """A westbound plan turning through ±π: the yaw rate stays the turn's (np.unwrap's case)."""
    rate = 0.2  # rad/s, to the left
    heading = np.pi - 0.4 + rate * TIME
    x = X0 + 40 - 6 * TIME
    y = Y0 - 1.75 + np.zeros(T)
    wrapped = (heading + np.pi) % (2 * np.pi) - np.pi  # jumps from +π to -π mid-plan
    assert np.abs(np.diff(wrapped)).max() > np.pi
    p = Plans(x[None], y[None], wrapped[None], np.full((1, T), 6.0), np.zeros((1, T)))
    sig = signals_for(Scene(index, AgentTracks.empty(T), DT), p)
    np.testing.assert_allclose(channel(sig, "yaw_rate"), rate, atol=1e-5)
    np.testing.assert_allclose(channel(sig, "yaw_accel"), 0.0, atol=1e-3)
