"""features.geometry: the vectorised map index against the exact shapely / NuPlanMap answers.

Two maps: a generated town (`flora synth`'s Las Vegas, built once per module) for accuracy on
thousands of points, and a tiny hand-made junction whose distances can be checked by hand:
a two-lane eastbound road (x -60 … -10) into a 20 m intersection centred on the origin, with
connectors straight (both lanes → the east road), left (left lane → the north road) and right
(right lane → the south road, no turn type in the file); a traffic-light stop line across the
west road at x = -12, a turn-stop square that the left turn crosses 8.2 m after its start, a
crosswalk across the east road at x = 12 … 16 and a stop-sign line across the north road at
y = 50. Local coordinates are offset to UTM 11N.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, box

from etl.nuplan.map_writer import write_map
from etl.nuplan.maps import NuPlanMap, load_map
from etl.nuplan.schema import INTERSECTION_TYPES, STOP_POLYGON_TYPES, TURN_TYPES
from etl.synth.stage import write_maps
from etl.synth.towns import build_network
from features.geometry import REGION_CAPS_M, STOP_KINDS, MapIndex

TOWN = "us-nv-las-vegas-strip"
X0, Y0 = 664_000.0, 3_997_000.0
W_LEFT, W_RIGHT, E_LEFT, E_RIGHT, NORTH, SOUTH = 101, 102, 111, 112, 121, 131
C_STRAIGHT_L, C_STRAIGHT_R, C_LEFT, C_RIGHT = 201, 202, 203, 204
LG_W, LG_E, LG_N, LG_S = 301, 302, 303, 304
LGC_WE, LGC_WN, LGC_WS = 401, 402, 403
STOP_LIGHT, STOP_SIGN, STOP_TURN, CROSSWALK, INTERSECTION = 801, 802, 803, 901, 701
LEFT_TURN_M = 11.75 * math.pi / 2  # quarter circle of radius 11.75 m
TURN_STOP_S = 11.75 * math.acos(9 / 11.75)  # where the left turn enters box(-2.5, 1, -1, 2.5)
RIGHT_TURN_M = 4.75 * math.pi / 2


def _at(geom: shapely.Geometry) -> shapely.Geometry:
    return shapely.transform(geom, lambda c: c + [X0, Y0])


def _arc(cx: float, cy: float, r: float, a0: float, a1: float) -> LineString:
    a = np.radians(np.linspace(a0, a1, 46))
    return _at(LineString(np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])))


def _junction_layers() -> dict:
    line = {W_LEFT: [(-60, -1.75), (-10, -1.75)], W_RIGHT: [(-60, -5.25), (-10, -5.25)],
            E_LEFT: [(10, -1.75), (60, -1.75)], E_RIGHT: [(10, -5.25), (60, -5.25)],
            NORTH: [(1.75, 10), (1.75, 60)], SOUTH: [(-5.25, -10), (-5.25, -60)],
            C_STRAIGHT_L: [(-10, -1.75), (10, -1.75)], C_STRAIGHT_R: [(-10, -5.25), (10, -5.25)]}
    baselines = {f: _at(LineString(p)) for f, p in line.items()}
    baselines[C_LEFT] = _arc(-10, 10, 11.75, -90, 0)
    baselines[C_RIGHT] = _arc(-10, -10, 4.75, 90, 0)
    lanes = [(W_LEFT, LG_W, 0), (W_RIGHT, LG_W, 1), (E_LEFT, LG_E, 0), (E_RIGHT, LG_E, 1),
             (NORTH, LG_N, 0), (SOUTH, LG_S, 0)]
    conns = [(C_STRAIGHT_L, W_LEFT, E_LEFT, LGC_WE, TURN_TYPES["STRAIGHT"], str(STOP_LIGHT)),
             (C_STRAIGHT_R, W_RIGHT, E_RIGHT, LGC_WE, TURN_TYPES["STRAIGHT"], str(STOP_LIGHT)),
             (C_LEFT, W_LEFT, NORTH, LGC_WN, TURN_TYPES["LEFT"], str(STOP_LIGHT)),
             (C_RIGHT, W_RIGHT, SOUTH, LGC_WS, None, "")]
    lane_poly = {f: shapely.buffer(baselines[f], 1.75, cap_style="flat") for f, _, _ in lanes}
    conn_poly = {c[0]: shapely.buffer(baselines[c[0]], 1.75, cap_style="flat") for c in conns}
    group = {g: shapely.union_all([lane_poly[f] for f, gg, _ in lanes if gg == g])
             for g in (LG_W, LG_E, LG_N, LG_S)}
    roads = [_at(box(-60, -7, -10, 7)), _at(box(10, -7, 60, 7)), _at(box(-7, 10, 7, 60)),
             _at(box(-7, -60, 7, -10))]
    return {
        "lanes_polygons": ([lane_poly[f] for f, _, _ in lanes], {
            "fid": [f for f, _, _ in lanes], "lane_fid": [f for f, _, _ in lanes],
            "lane_group_fid": [g for _, g, _ in lanes], "lane_index": [i for _, _, i in lanes],
            "speed_limit_mps": [13.4] * 6, "left_boundary_fid": [-1] * 6,
            "right_boundary_fid": [-1] * 6}),
        "lane_groups_polygons": (list(group.values()), {"fid": list(group)}),
        "lane_connectors": ([baselines[c[0]] for c in conns], {
            "fid": [c[0] for c in conns], "exit_lane_fid": [c[1] for c in conns],
            "entry_lane_fid": [c[2] for c in conns],
            "lane_group_connector_fid": [c[3] for c in conns],
            "speed_limit_mps": [13.4, 13.4, 8.9, None],
            "traffic_light_stop_line_fids": [c[5] for c in conns],
            "turn_type_fid": [c[4] for c in conns]}),
        "lane_group_connectors": (
            [shapely.union_all([conn_poly[c[0]] for c in conns if c[3] == g])
             for g in (LGC_WE, LGC_WN, LGC_WS)],
            {"fid": [LGC_WE, LGC_WN, LGC_WS], "from_lane_group_fid": [LG_W] * 3,
             "to_lane_group_fid": [LG_E, LG_N, LG_S], "intersection_fid": [INTERSECTION] * 3}),
        "baseline_paths": (list(baselines.values()), {
            "fid": list(range(500, 500 + len(baselines))),
            "lane_fid": [f if f < 200 else None for f in baselines],
            "lane_connector_fid": [f if f >= 200 else None for f in baselines]}),
        "intersections": ([_at(box(-10, -10, 10, 10))], {
            "fid": [INTERSECTION],
            "intersection_type_fid": [INTERSECTION_TYPES["TRAFFIC_LIGHT"]]}),
        "stop_polygons": ([_at(box(-12, -7, -11, 0)), _at(box(0, 50, 3.5, 50.6)),
                           _at(box(-2.5, 1, -1, 2.5))], {
            "fid": [STOP_LIGHT, STOP_SIGN, STOP_TURN],
            "stop_polygon_type_fid": [STOP_POLYGON_TYPES["TRAFFIC_LIGHT"],
                                      STOP_POLYGON_TYPES["STOP_SIGN"],
                                      STOP_POLYGON_TYPES["TURN_STOP"]]}),
        "crosswalks": ([_at(box(12, -7, 16, 7))], {"fid": [CROSSWALK]}),
        "road_segments": (roads, {"fid": [971, 972, 973, 974]}),
        "gen_lane_connectors_scaled_width_polygons": (
            [conn_poly[c[0]] for c in conns],
            {"fid": [981, 982, 983, 984], "lane_connector_fid": [c[0] for c in conns]}),
        "meta": ([], {"key": ["projectedCoordSystem"], "value": ["EPSG:32611"]}),
    }


@pytest.fixture(scope="module")
def town(tmp_path_factory: pytest.TempPathFactory) -> NuPlanMap:
    root = tmp_path_factory.mktemp("maps")
    write_maps(root, [TOWN], 0)
    return load_map(root, TOWN)


@pytest.fixture(scope="module")
def index(town: NuPlanMap) -> MapIndex:
    return MapIndex.of(town)


@pytest.fixture(scope="module")
def junction(tmp_path_factory: pytest.TempPathFactory) -> NuPlanMap:
    root = tmp_path_factory.mktemp("junction")
    write_map(root, "us-nv-junction", "1.0", _junction_layers())
    return load_map(root, "us-nv-junction")


@pytest.fixture(scope="module")
def jx(junction: NuPlanMap) -> MapIndex:
    return MapIndex.of(junction)


def _near_roads(index: MapIndex, n: int, sigma_m: float, seed: int) -> np.ndarray:
    """Points scattered around baseline samples, plus uniform ones over the map."""
    rng = np.random.default_rng(seed)
    around = index.sample_xy[rng.integers(0, len(index.sample_xy), n)]
    lo, hi = index.sample_xy.min(axis=0) - 60, index.sample_xy.max(axis=0) + 60
    return np.concatenate([around + rng.normal(0, sigma_m, (n, 2)),
                           rng.uniform(lo, hi, (n // 4, 2))])


# ------------------------------------------------------------------------ signed distance


@pytest.mark.parametrize("region", ["drivable", "intersections", "crosswalks", "carpark_areas"])
def test_signed_distance_is_exact_within_cap(town: NuPlanMap, index: MapIndex,
                                             region: str) -> None:
    exact = town.drivable_area if region == "drivable" else town.region(region)
    cap = REGION_CAPS_M[region]
    rng = np.random.default_rng(4)
    edge = shapely.line_interpolate_point(exact.boundary, rng.uniform(0, 1, 3000),
                                          normalized=True)
    pts = np.concatenate([_near_roads(index, 4000, 4.0, seed=1), shapely.get_coordinates(edge)
                          + rng.normal(0, cap / 2, (3000, 2))])
    want = exact.signed_distance(pts)
    got = index.signed_distance(region, pts)
    np.testing.assert_allclose(got, np.clip(want, -cap, cap), rtol=0, atol=1e-6)
    assert (np.abs(want) < cap).sum() > 1000  # the check covers many points inside the cap
    assert np.isin(got[np.abs(want) >= cap], [-cap, cap]).all()
    small = index.signed_distance(region, pts, cap=2.0)  # any smaller cap
    np.testing.assert_allclose(small, np.clip(want, -2.0, 2.0), rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match="expected 0 < cap"):
        index.signed_distance(region, pts[:3], cap=cap + 1)


@pytest.mark.parametrize("region", ["drivable", "crosswalks"])
def test_signed_distance_signs_at_the_edge(town: NuPlanMap, index: MapIndex,
                                           region: str) -> None:
    """Points 1 mm and 1 µm either side of every boundary edge (mid-edge and near vertices)."""
    exact = town.drivable_area if region == "drivable" else town.region(region)
    rings = shapely.get_rings(shapely.get_parts(exact.polygon))
    xy, ring = shapely.get_coordinates(rings, return_index=True)
    same = ring[1:] == ring[:-1]
    a, b = xy[:-1][same], xy[1:][same]
    normal = np.column_stack([b[:, 1] - a[:, 1], a[:, 0] - b[:, 0]])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    for t in (0.5, 0.02):
        for offset in (1e-3, 1e-6):
            on = a + t * (b - a)
            pts = np.concatenate([on + offset * normal, on - offset * normal])
            inside = exact.contains(pts)
            got = index.signed_distance(region, pts)
            assert ((got > 0) == inside).all()
            np.testing.assert_allclose(got, exact.signed_distance(pts), rtol=0, atol=1e-6)


def test_signed_distance_on_the_junction(junction: NuPlanMap, jx: MapIndex) -> None:
    pts = np.array([(-20, -5.0), (-20, -7.5), (6, 9), (-20, 12.0), (-110, 0), (14, 0),
                    (0, 0)]) + [X0, Y0]
    # 2 m inside the road's south edge; 0.5 m outside it; √2 m from the junction's inner
    # corner (7, 10); beyond the 5 m cap outside
    np.testing.assert_allclose(jx.signed_distance("drivable", pts[:5]),
                               [2.0, -0.5, math.sqrt(2), -5.0, -5.0], atol=1e-9)
    cap = REGION_CAPS_M["crosswalks"]  # the catalogue's cap (10 m): -12 m reads as -cap
    np.testing.assert_allclose(jx.signed_distance("crosswalks", pts[5:]), [2.0, max(-12.0, -cap)],
                               atol=1e-9)
    np.testing.assert_allclose(jx.signed_distance("intersections", pts[[0, 3, 6]], cap=9.0),
                               [-9.0, -9.0, 9.0], atol=1e-9)  # 10 m, 10.2 m, 10 m: clipped
    np.testing.assert_allclose(jx.signed_distance("intersections", pts[[6]] + [[3.0, 0.0]]),
                               [7.0], atol=1e-9)  # 3 m east of the centre: 7 m inside
    # empty layer: everything is outside
    assert (jx.signed_distance("carpark_areas", pts) == -REGION_CAPS_M["carpark_areas"]).all()


# ------------------------------------------------------------------------------ lanes


def _points_on_baselines(index: MapIndex, n: int, seed: int, noise_m: float
                         ) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    node = rng.integers(0, index.n_nodes, n)
    s = rng.uniform(0.05, 0.95, n) * index.length_m[node]
    x, y, h = index.lane_frame(node, s)
    lateral = rng.uniform(-1.0, 1.0, n)
    pts = np.column_stack([x - np.sin(h) * lateral, y + np.cos(h) * lateral])
    return pts + rng.normal(0, noise_m, (n, 2)), h + rng.normal(0, 0.1, n)


def test_lane_frame_follows_the_baseline(town: NuPlanMap, index: MapIndex) -> None:
    rng = np.random.default_rng(0)
    node = rng.integers(0, index.n_nodes, 2000)
    s = rng.uniform(-1, 1.05, 2000) * index.length_m[node]  # clamped to the baseline
    x, y, h = index.lane_frame(node, s)
    clamped = np.clip(s, 0, index.length_m[node])
    want = shapely.get_coordinates(shapely.line_interpolate_point(town.node_baseline[node],
                                                                  clamped))
    np.testing.assert_allclose(np.column_stack([x, y]), want, atol=1e-6)
    _, _, want_h = town.project_to_baseline(node, want)
    np.testing.assert_allclose(np.angle(np.exp(1j * (h - want_h))), 0.0, atol=1e-6)
    assert np.isnan(index.lane_frame(np.array([-1]), np.array([3.0]))[0]).all()


def test_locate_agrees_with_lanes_at_and_project_to_baseline(town: NuPlanMap,
                                                             index: MapIndex) -> None:
    pts, heading = _points_on_baselines(index, 5000, seed=2, noise_m=0.05)
    fix = index.locate(pts, heading)
    want = town.lanes_at(pts, heading_rad=heading)
    agree = fix.node == want
    assert agree.mean() >= 0.995
    ok = agree & (want >= 0)
    s, lateral, lane_heading = town.project_to_baseline(want[ok], pts[ok])
    np.testing.assert_allclose(fix.s[ok], s, atol=1e-3)
    np.testing.assert_allclose(fix.lateral[ok], lateral, atol=1e-3)
    np.testing.assert_allclose(np.angle(np.exp(1j * (fix.lane_heading[ok] - lane_heading))), 0,
                               atol=1e-3)
    np.testing.assert_allclose(fix.heading_error[ok],
                               np.angle(np.exp(1j * (heading[ok] - lane_heading))), atol=1e-3)
    # without headings the nearest baseline among the lanes holding the point wins, as there
    plain = index.locate(pts)
    assert (plain.node == town.lanes_at(pts)).mean() >= 0.999
    assert np.isnan(plain.heading_error).all()
    # samples: the nearest one on the node
    sample = fix.sample[ok]
    assert (index.sample_node[sample] == fix.node[ok]).all()
    assert (np.abs(index.sample_s[sample] - fix.s[ok]) <= 0.5 + 1e-9).all()


def _break_tie_numpy(index: MapIndex, heading, point, seg, d2, t):
    """The numpy `MapIndex._break_tie` that the compiled `_tie_kernel` replaced: the reference
    it must equal bit for bit (ETL outputs go through it)."""
    from features.geometry import HEADING_WEIGHT_M_PER_RAD
    from features.geometry.kit import _run_starts, _wrap

    node = index._seg_node[seg]
    start = _run_starts(point, node)  # one run per (point, node)
    run = np.repeat(np.arange(len(start)), np.diff(np.r_[start, len(seg)]))
    at_min = np.flatnonzero(d2 == np.minimum.reduceat(d2, start)[run])
    nearest = at_min[np.r_[True, run[at_min][1:] != run[at_min][:-1]]]  # entry of each run
    k, tk = seg[nearest], t[nearest]
    end = index._seg_end[k]
    capped = (((end & 1) > 0) & (tk <= 0.0)) | (((end & 2) > 0) & (tk >= 1.0))
    cost = np.where(capped, np.inf, np.sqrt(d2[nearest]))
    if heading is not None:
        s = index._v_s[index._seg_vertex[k]] + tk * index._seg_length[k]
        error = _wrap(heading[point[nearest]] - index._heading_local(node[nearest], s))
        cost += HEADING_WEIGHT_M_PER_RAD * np.abs(error)
    owner = point[nearest]
    first = _run_starts(owner)  # one group of runs per point
    best = np.minimum.reduceat(cost, first)
    winner = np.flatnonzero(cost == best[np.repeat(np.arange(len(first)),
                                                   np.diff(np.r_[first, len(cost)]))])
    winner = winner[np.r_[True, owner[winner][1:] != owner[winner][:-1]]]
    return owner[first], np.where(np.isfinite(best), k[winner], -1), tk[winner]


@pytest.mark.parametrize("with_heading", [True, False])
def test_compiled_tie_break_equals_the_numpy_reference(index: MapIndex, jx: MapIndex,
                                                       with_heading: bool) -> None:
    for ix, seed in ((index, 4), (jx, 5)):
        pts, heading = _points_on_baselines(ix, 4000, seed=seed, noise_m=1.5)
        heading = heading + np.random.default_rng(seed).normal(0, 0.6, len(heading))
        h = heading if with_heading else None
        p = ix._local(pts)[0]
        point, *entries = ix._pick(p, np.empty(len(p), np.int64), np.empty(len(p)))
        assert len(np.unique(point)) > 100  # many points in several corridors
        got, want = ix._break_tie(h, point, *entries), _break_tie_numpy(ix, h, point, *entries)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g, w)


def test_locate_disambiguates_by_heading_and_gives_up_far_away(junction: NuPlanMap,
                                                               jx: MapIndex) -> None:
    p = np.array([[-6.0, -1.5]]) + [X0, Y0]  # where the straight and left connectors overlap
    assert jx.locate(p, 0.0).node[0] == junction.node_of(C_STRAIGHT_L)
    assert jx.locate(p, 0.4).node[0] == junction.node_of(C_LEFT)
    pts = np.array([(-35, -1.0), (-35, 1.5), (-110, 0), (-35, 30)]) + [X0, Y0]
    fix = jx.locate(pts, np.zeros(4))
    w_left = junction.node_of(W_LEFT)
    # in the lane; 1.5 m beyond the lane edge (no lane holds it, the nearest one within 6 m
    # does); 50 m off the road; 30 m beside it
    assert fix.node.tolist() == [w_left, w_left, -1, -1]
    np.testing.assert_allclose(fix.s[:2], [25.0, 25.0], atol=1e-6)
    np.testing.assert_allclose(fix.lateral[:2], [0.75, 3.25], atol=1e-6)
    assert np.isnan(fix.s[2:]).all() and (fix.sample[2:] == -1).all()


# --------------------------------------------------------------------------- node arrays


def test_node_arrays_on_the_junction(junction: NuPlanMap, jx: MapIndex) -> None:
    node = {f: junction.node_of(f) for f in (W_LEFT, W_RIGHT, NORTH, C_STRAIGHT_L, C_LEFT,
                                             C_RIGHT)}
    np.testing.assert_allclose(jx.width_m[[node[W_LEFT], node[C_LEFT]]], 3.5, rtol=1e-3)
    np.testing.assert_allclose(jx.length_m[node[C_LEFT]], LEFT_TURN_M, rtol=1e-3)
    assert jx.turn[[node[W_LEFT], node[C_STRAIGHT_L], node[C_LEFT], node[C_RIGHT]]].tolist() == [
        0, 0, 1, -1]  # C_RIGHT has no turn type: its geometry decides
    assert jx.has_right[node[W_LEFT]] and not jx.has_left[node[W_LEFT]]
    assert jx.left_node[node[W_RIGHT]] == node[W_LEFT]
    assert jx.first_successor[node[W_LEFT]] == node[C_STRAIGHT_L]  # the straightest
    assert jx.first_successor[node[C_LEFT]] == node[NORTH]
    assert jx.in_intersection[jx.is_connector].all() and not jx.in_intersection[
        ~jx.is_connector].any()
    assert np.isnan(jx.speed_limit_mps[node[C_RIGHT]])
    # stop lines: the light across the west road at s = 48, the stop sign on the north road
    assert jx.stop_line_s[node[W_LEFT]] == pytest.approx(48.0)
    assert jx.stop_line_kind[[node[W_LEFT], node[W_RIGHT], node[NORTH]]].tolist() == [
        STOP_KINDS["traffic_light"]] * 2 + [STOP_KINDS["stop_sign"]]
    assert jx.stop_line_fid[node[NORTH]] == STOP_SIGN
    assert jx.stop_line_kind[node[C_LEFT]] == STOP_KINDS["other"]  # the turn-stop square
    assert jx.stop_line_s[node[C_LEFT]] == pytest.approx(TURN_STOP_S, abs=0.01)
    assert np.isnan(jx.stop_line_s[node[C_STRAIGHT_L]])


def test_stop_lines_and_crosswalks_of_the_generated_town(index: MapIndex) -> None:
    net = build_network(TOWN, 0)
    town = index.map
    kinds = {"TRAFFIC_LIGHT": STOP_KINDS["traffic_light"], "STOP_SIGN": STOP_KINDS["stop_sign"]}
    for fid, (_, kind, lane_fid) in net.stop_lines.items():
        node = town.node_of(lane_fid, connector=False)
        assert index.stop_line_fid[node] == fid and index.stop_line_kind[node] == kinds[kind]
        lane = net.lanes[lane_fid]  # the generator puts the line at this centre-line sample
        i = min(int(np.searchsorted(lane.s, lane.length_m - 4.0 - 1.5)), len(lane.s) - 1)
        assert index.stop_line_s[node] == pytest.approx(lane.s[i], abs=0.05)
        ahead = index.dist_ahead("stop_line", np.array([node, node]), np.array([0.0, 10.0]))
        np.testing.assert_allclose(ahead, np.minimum(index.stop_line_s[node] - [0.0, 10.0], 100))
    lanes = [ln for ln in net.lanes.values() if ln.crosswalks]
    events = index.events("crosswalk")
    assert sorted(set(events.node.tolist())) == sorted(
        town.node_of(ln.fid, connector=ln.is_connector) for ln in lanes)
    for lane in lanes:
        node = town.node_of(lane.fid, connector=lane.is_connector)
        mine = events.fid[events.node == node].tolist()
        assert sorted(mine) == sorted(c for _, _, c in lane.crosswalks)
        got = index.dist_ahead("crosswalk", np.array([node]), np.array([0.0]))[0]
        assert got == pytest.approx(min(lane.crosswalks[0][0], 100.0), abs=0.05)


# ------------------------------------------------------------------------- along the lanes


def test_dist_ahead_on_the_junction(junction: NuPlanMap, jx: MapIndex) -> None:
    n = {f: junction.node_of(f) for f in (W_LEFT, W_RIGHT, E_LEFT, NORTH, C_STRAIGHT_L,
                                          C_LEFT)}
    node = np.array([n[W_LEFT], n[W_LEFT], n[W_LEFT], n[C_STRAIGHT_L], n[E_LEFT], n[NORTH], -1])
    s = np.array([10.0, 48.3, 49.5, 5.0, 3.0, 45.0, 0.0])
    stop = jx.ahead("stop_line", node, s)
    # 48 - 10; inside the line's 1 m; past it (straight on: none within 100 m); …
    np.testing.assert_allclose(stop.dist_m[:-1], [38.0, 0.0, 100.0, 100.0, 100.0, 100.0])
    assert np.isnan(stop.dist_m[-1])
    assert stop.node.tolist() == [n[W_LEFT], n[W_LEFT], -1, -1, -1, -1, -1]
    assert jx.events("stop_line").kind[stop.event[0]] == STOP_KINDS["traffic_light"]
    crossing = jx.dist_ahead("intersection", node, s)
    np.testing.assert_allclose(crossing[:-1], [40.0, 1.7, 0.5, 0.0, 100.0, 100.0])
    crosswalk = jx.dist_ahead("crosswalk", node, s)
    np.testing.assert_allclose(crosswalk[:-1], [40 + 20 + 2, 1.7 + 22, 0.5 + 22, 17, 0, 100])
    # along a route that turns left: the turn stop, then the stop sign 40 m up the north road
    route = jx.route_mask([str(LG_W), str(LGC_WN), str(LG_N)])
    node = np.array([n[W_LEFT], n[W_LEFT], n[W_LEFT], n[C_LEFT]])
    stop = jx.ahead("stop_line", node, np.array([10.0, 48.3, 49.5, 11.0]), route_mask=route)
    np.testing.assert_allclose(stop.dist_m, [38.0, 0.0, 0.5 + TURN_STOP_S,
                                             LEFT_TURN_M - 11.0 + 40.0], atol=0.01)
    kinds = jx.events("stop_line").kind[stop.event].tolist()
    assert kinds == [STOP_KINDS[k] for k in ("traffic_light", "traffic_light", "other",
                                             "stop_sign")]
    assert stop.node.tolist() == [n[W_LEFT], n[W_LEFT], n[C_LEFT], n[NORTH]]
    # the connector that a lane's stop line controls: the next one on the way
    assert jx.next_connector(stop.node[:1], route).tolist() == [n[C_LEFT]]
    assert jx.dist_ahead("crosswalk", node[:1], s[:1], route_mask=route)[0] == 100.0
    assert jx.dist_ahead("stop_line", node[:1], s[:1], cap=20.0)[0] == 20.0


def test_next_connector_and_curvature_ahead(junction: NuPlanMap, jx: MapIndex) -> None:
    n = {f: junction.node_of(f) for f in (W_LEFT, E_LEFT, C_STRAIGHT_L, C_LEFT)}
    node = np.array([n[W_LEFT], n[C_LEFT], n[E_LEFT], -1])
    assert jx.next_connector(node).tolist() == [n[C_STRAIGHT_L], n[C_LEFT], -1, -1]
    route = jx.route_mask([str(LG_W), str(LGC_WN), str(LG_N)])
    assert jx.next_connector(node, route)[0] == n[C_LEFT]
    pts = np.array([(-50, -1.75), (-15, -1.75), (0.3, 5.0)]) + [X0, Y0]
    fix = jx.locate(pts, np.array([0.0, 0.0, 1.2]))
    straight = jx.curvature_ahead(fix.sample)
    np.testing.assert_allclose(straight[:2], 0.0, atol=1e-6)  # straight on: no curve
    turning = jx.curvature_ahead(fix.sample, route_mask=route)
    assert turning[0] == pytest.approx(0.0, abs=1e-6)  # 40 m before the turn
    assert turning[1] == pytest.approx(1 / 11.75, rel=0.05)  # 5 m before it
    assert turning[2] == pytest.approx(1 / 11.75, rel=0.05)  # in it
    assert np.isnan(jx.curvature_ahead(np.array([-1])))[0]


def test_route_mask_and_distance_to_its_end(junction: NuPlanMap, jx: MapIndex) -> None:
    ids = [str(LG_W), str(LGC_WN), str(LG_N), "999999"]  # an unknown id is skipped
    route = jx.route_mask(ids)
    assert np.flatnonzero(route).tolist() == sorted(junction.route_lanes(ids, strict=False).nodes)
    n = {f: junction.node_of(f) for f in (W_LEFT, W_RIGHT, E_LEFT, NORTH, C_LEFT)}
    node = np.array([n[W_LEFT], n[W_RIGHT], n[C_LEFT], n[NORTH], n[E_LEFT]])
    s = np.array([10.0, 30.0, 0.0, 20.0, 5.0])
    got = jx.route_dist_to_end(route, node, s)
    # W_RIGHT has no connector on the route: it borrows its neighbour's left turn
    np.testing.assert_allclose(got[:4], [100.0, 20 + LEFT_TURN_M + 50, LEFT_TURN_M + 50, 30.0],
                               rtol=1e-3)
    assert np.isnan(got[4])  # off the route
    np.testing.assert_allclose(jx.dist_ahead("route_end", node, s, route_mask=route), got)
    with pytest.raises(ValueError, match="needs route_mask"):
        jx.dist_ahead("route_end", node, s)


def test_route_on_the_generated_town(index: MapIndex) -> None:
    town = index.map
    rng = np.random.default_rng(3)
    lanes = np.flatnonzero(~index.is_connector)
    for lane in rng.choice(lanes, 10, replace=False):
        path = [int(lane), int(index.first_successor[lane])]  # lane → connector → lane
        path.append(int(index.first_successor[path[-1]]))
        ids = list(dict.fromkeys(str(index.roadblock_fid[p]) for p in path))
        route = index.route_mask(ids)
        assert sorted(np.flatnonzero(route)) == sorted(town.route_lanes(ids).nodes)
        length = index.length_m[path]
        node = np.array(path)
        s = np.array([length[0] - 5.0, 0.0, length[2] - 30.0])
        want = [5.0 + length[1] + length[2], length[1] + length[2], 30.0]
        np.testing.assert_allclose(index.route_dist_to_end(route, node, s),
                                   np.minimum(want, 100.0), rtol=1e-9)


def test_index_is_cached_per_map_and_takes_bad_points(town: NuPlanMap, index: MapIndex) -> None:
    assert MapIndex.of(town) is index and index.map is town
    assert len(index.width_m) == town.n_nodes == len(index.turn)
    pts = np.array([[np.nan, 0.0], [np.inf, 1.0], index.sample_xy[100]])
    assert np.isnan(index.signed_distance("drivable", pts)[:2]).all()
    fix = index.locate(pts, np.zeros(3))
    assert fix.node[:2].tolist() == [-1, -1] and fix.node[2] == index.sample_node[100]
    assert np.isnan(index.dist_ahead("stop_line", fix.node[:1], fix.s[:1])).all()
