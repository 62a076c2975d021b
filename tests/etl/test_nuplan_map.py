"""The nuPlan map reader and writer on a tiny hand-made map.

A two-lane eastbound road from the west enters a signalised 4-way intersection (a 20 m square
centred on the origin), with connectors straight (both lanes → the east road), left (left lane
→ the north road) and right (right lane → the south road); a crosswalk on the east leg, a
walkway along the west road, a carpark beside it. Local coordinates are offset to UTM 11N.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyogrio
import pytest
import shapely
from tiny_town import (  # noqa: F401  (shared with tests/features)
    BASELINES,
    C_LEFT,
    C_RIGHT,
    C_STRAIGHT_L,
    C_STRAIGHT_R,
    CARPARK,
    CONNECTORS,
    E_LEFT,
    E_RIGHT,
    INTERSECTION,
    LANE_POLYGONS,
    LANES,
    LG_E,
    LG_N,
    LG_S,
    LG_W,
    LGC_WE,
    LGC_WN,
    LGC_WS,
    NAME,
    NORTH,
    ROADS,
    SOUTH,
    STOP_CROSSING,
    STOP_LIGHT,
    STOP_TURN,
    VERSION,
    W_LEFT,
    W_RIGHT,
    X0,
    Y0,
    _arc,
    _at,
    _box,
    _line,
    town_layers,
)

from common.errors import MapError, MissingMapError
from etl.nuplan.map_writer import write_map
from etl.nuplan.maps import load_map, read_gpkg
from etl.nuplan.schema import MAPS_VERSION_FILE


@pytest.fixture(scope="module")
def maps_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("maps")
    write_map(root, NAME, VERSION, town_layers())
    write_map(root, "us-nv-test-wgs84", VERSION, town_layers(), storage_crs="EPSG:4326")
    return root


@pytest.fixture(scope="module")
def town(maps_root: Path):
    return load_map(maps_root, NAME)


def xy(*pts: tuple[float, float]) -> np.ndarray:
    return np.array(pts, dtype=np.float64) + [X0, Y0]


# ------------------------------------------------------------------------------ writing files


def test_writer_layout_json_and_deterministic_bytes(maps_root: Path, tmp_path: Path) -> None:
    gpkg = maps_root / NAME / VERSION / "map.gpkg"
    assert gpkg.is_file()
    assert json.loads((maps_root / MAPS_VERSION_FILE).read_text()) == {
        NAME: {"version": VERSION}, "us-nv-test-wgs84": {"version": VERSION}}
    assert {str(n) for n, _ in pyogrio.list_layers(gpkg)} >= {"generic_drivable_areas", "meta"}
    # fids are the GeoPackage feature ids; meta is an attribute table
    info = pyogrio.read_info(gpkg, layer="lanes_polygons")
    assert info["fid_column"] == "fid" and info["crs"] == "EPSG:32611"
    _, lanes = pyogrio.read_arrow(gpkg, layer="lanes_polygons", return_fids=True)
    assert lanes.column("fid").to_pylist() == [ln[0] for ln in LANES]
    assert pyogrio.read_info(gpkg, layer="meta")["geometry_type"] is None
    assert pyogrio.read_info(gpkg, layer="walkways")["geometry_type"] == "MultiPolygon"
    assert pyogrio.read_info(maps_root / "us-nv-test-wgs84" / VERSION / "map.gpkg",
                             layer="lanes_polygons")["crs"] == "EPSG:4326"
    # same input → same bytes; no temp files left; an existing entry keeps its other keys
    again = write_map(tmp_path, NAME, VERSION, town_layers())
    assert again.read_bytes() == gpkg.read_bytes()
    assert sorted(os.listdir(tmp_path / NAME)) == [VERSION]
    (tmp_path / MAPS_VERSION_FILE).write_text(json.dumps({NAME: {"version": "0", "layers": {}}}))
    write_map(tmp_path, NAME, "2.0", town_layers())
    assert json.loads((tmp_path / MAPS_VERSION_FILE).read_text()) == {
        NAME: {"version": "2.0", "layers": {}}}


def test_writer_rejects_bad_layers(tmp_path: Path) -> None:
    layers = town_layers()
    with pytest.raises(ValueError, match="unknown map layers"):
        write_map(tmp_path, NAME, VERSION, {**layers, "lanes": ([], {})})
    bad = {**layers, "lanes_polygons": (layers["lanes_polygons"][0],
                                        {**layers["lanes_polygons"][1], "lane_index": [0]})}
    with pytest.raises(ValueError, match="lanes_polygons: column lane_index has 1 values"):
        write_map(tmp_path, NAME, VERSION, bad)
    bad = {**layers, "road_segments": ([_line((0, 0), (1, 1))], {"fid": [1]})}
    with pytest.raises(ValueError, match="road_segments: 1 geometries are not Polygon"):
        write_map(tmp_path, NAME, VERSION, bad)
    assert not (tmp_path / NAME / VERSION / "map.gpkg").exists()


# ----------------------------------------------------------------------------- reading a map


def test_load_map_reads_layers_and_caches(maps_root: Path, town) -> None:
    assert (town.name, town.version, town.crs) == (NAME, VERSION, "EPSG:32611")
    assert load_map(maps_root, NAME) is town  # cached while the file is unchanged
    assert town.lanes_polygons.table["lane_index"].to_list() == [0, 1, 0, 1, 0, 0]
    assert town.lanes_polygons.geometry[0].equals(LANE_POLYGONS[W_LEFT])
    assert len(town.generic_drivable_areas) == 0
    assert town.in_layer("walkways", xy((-30, 8), (30, -8), (0, 0))).tolist() == [True, True, False]
    connector_polygons = town.gen_lane_connectors_scaled_width_polygons.table
    assert connector_polygons["left_boundary_fid"].null_count() == 4  # optional, not written
    assert town.intersections.table["intersection_type_fid"].to_list() == [1]
    point, row = town.features_at("crosswalks", xy((14, 0), (0, 0)))
    assert point.tolist() == [0] and town.crosswalks.fids[row].tolist() == [901]
    pts = xy((-11.5, -3), (-29.5, 20.5), (-1.75, 1.75), (0, 0))
    assert town.in_layer("stop_polygons", pts).tolist() == [True, True, True, False]
    assert town.in_layer("stop_polygons", pts, "TURN_STOP").tolist() == [False, False, True, False]


def test_drivable_area_and_signed_distance(town) -> None:
    for line in BASELINES.values():
        assert shapely.contains(town.drivable_area.polygon, line)
    assert not town.drivable_area.contains(xy((-110, 0)))[0]  # 50 m west of the road's end
    known = {  # point → metres to the drivable edge (positive inside)
        (-20, -1.75): 5.25,  # west road, 5.25 m from its south edge
        (-20, 12.0): -5.0,  # on the walkway, 5 m north of the road
        (0, 0): math.hypot(7, 10),  # intersection centre → nearest corner (±7, ±10) / (±10, ±7)
        (-40, -20): 7.0,  # carpark, 7 m above its south edge
        (-110, 0): -50.0,  # 50 m off-road
        (-35, 50): -28.0,  # between the west and north roads, 28 m from the north road
    }
    got = town.drivable_signed_distance(xy(*known))
    np.testing.assert_allclose(got, list(known.values()), atol=1e-3)
    crosswalk = town.layer_signed_distance("crosswalks", xy((14, 0), (20, 0)))
    np.testing.assert_allclose(crosswalk, [2.0, -4.0], atol=1e-3)


def test_reprojection_from_wgs84_storage(maps_root: Path, town) -> None:
    wgs = load_map(maps_root, "us-nv-test-wgs84")
    assert wgs.crs == "EPSG:32611"
    x, y = shapely.get_coordinates(wgs.baseline(C_LEFT)).T
    assert 663_000 < x.min() < x.max() < 665_000 and 3_996_000 < y.min() < y.max() < 3_998_000
    pts = xy((-20, -1.75), (-20, 12.0), (0, 0), (-40, -20), (-110, 0))
    np.testing.assert_allclose(wgs.drivable_signed_distance(pts),
                               [5.25, -5.0, math.hypot(7, 10), 7.0, -50.0], atol=0.05)
    assert wgs.successors(W_LEFT) == town.successors(W_LEFT)


def test_lane_graph(town) -> None:
    assert sorted(town.successors(W_LEFT)) == [C_STRAIGHT_L, C_LEFT]
    assert sorted(town.successors(W_RIGHT)) == [C_STRAIGHT_R, C_RIGHT]
    assert town.successors(C_LEFT) == [NORTH]  # entry_lane_fid = downstream lane
    assert town.predecessors(C_LEFT) == [W_LEFT]  # exit_lane_fid = upstream lane
    assert town.predecessors(E_RIGHT) == [C_STRAIGHT_R]
    assert town.successors(NORTH) == [] and town.predecessors(W_LEFT) == []
    # one hop through connectors: lane → connectors → lanes
    after = {town.successors(c)[0] for c in town.successors(str(W_LEFT))}  # str ids as the devkit's
    assert after == {E_LEFT, NORTH}
    # neighbours by lane_index (smaller = further left)
    assert town.right_neighbour(W_LEFT) == W_RIGHT and town.left_neighbour(W_RIGHT) == W_LEFT
    assert town.left_neighbour(W_LEFT) is None and town.right_neighbour(W_RIGHT) is None
    assert town.left_neighbour(NORTH) is None
    # attributes per lane / connector
    assert town.speed_limit_mps(E_LEFT) == pytest.approx(15.6)
    assert town.speed_limit_mps(C_LEFT) == pytest.approx(6.7)
    assert math.isnan(town.speed_limit_mps(C_RIGHT))
    assert town.baseline(C_RIGHT).equals(BASELINES[C_RIGHT])
    # stop lines as the devkit picks them from traffic_light_stop_line_fids: those crossing the
    # baseline, else the one nearest the connector's start
    assert town.stop_lines(C_LEFT) == [STOP_TURN]  # "802, 801, 803": 803 crosses it
    assert town.stop_lines(C_STRAIGHT_L) == [STOP_LIGHT]  # "802,801": none crosses, 801 nearest
    assert town.stop_lines(C_STRAIGHT_R) == [STOP_LIGHT]  # " 801, "
    assert town.stop_lines(C_RIGHT) == []  # "": no traffic light
    lines = town.connector_stop_lines
    straight = lines.filter(lines["connector_fid"] == C_STRAIGHT_L)
    assert straight["start_distance_m"].to_list() == [1.0]
    with pytest.raises(KeyError, match="no lane or lane connector with fid 999"):
        town.successors(999)


def test_route_lanes(town) -> None:
    route = town.route_lanes([str(LG_W), str(LGC_WN), str(LG_N)])
    assert route.fids.tolist() == [W_LEFT, W_RIGHT, C_LEFT, NORTH]
    assert route.is_connector.tolist() == [False, False, True, False]
    assert route.roadblock_pos.tolist() == [0, 0, 1, 2]
    assert shapely.contains_xy(route.polygon, *xy((-30, -1.75), (0, 5), (1.75, 40)).T).all()
    assert not shapely.contains_xy(route.polygon, *xy((30, -1.75))[0])
    with pytest.raises(MapError, match=r"roadblock ids \['12345'\]"):
        town.route_lanes([str(LG_W), "12345"])
    assert town.route_lanes([str(LG_W), "12345"], strict=False).roadblock_ids == (str(LG_W),)


def test_lanes_at_is_vectorised_over_points(town) -> None:
    rng = np.random.default_rng(0)
    pts, want, heading = [], [], []
    for fid, line in BASELINES.items():
        s = rng.uniform(0.2, 0.8, 200) * line.length
        p = shapely.get_coordinates(shapely.line_interpolate_point(line, s))
        ahead = shapely.get_coordinates(shapely.line_interpolate_point(line, s + 0.1))
        h = np.arctan2(*(ahead - p).T[::-1])
        if fid < 200:  # lanes: anywhere across their 3.5 m
            p = p + rng.uniform(-1.5, 1.5, (200, 1)) * np.column_stack([-np.sin(h), np.cos(h)])
        pts.append(p)
        want += [town.node_of(fid, connector=fid >= 200)] * 200
        heading.append(h)
    pts.append(xy(*rng.uniform(-60, -20, (100, 2))) + [0, -40])  # south of the carpark: nothing
    want += [-1] * 100
    heading.append(np.zeros(100))
    pts, heading = np.concatenate(pts), np.concatenate(heading)
    assert (town.lanes_at(pts, heading_rad=heading) == want).all()
    assert (town.lanes_at(pts) == want).all()  # without headings: nearest baseline wins
    # where straight and left connectors overlap, the heading decides
    p = xy((-6, -1.5))
    assert town.lanes_at(p, heading_rad=0.0)[0] == town.node_of(C_STRAIGHT_L)
    assert town.lanes_at(p, heading_rad=0.4)[0] == town.node_of(C_LEFT)
    # frame of the baseline: arc length, left-positive offset, heading
    s, lateral, h = town.project_to_baseline(np.array([town.node_of(W_LEFT), -1]),
                                             xy((-35, -1.0), (-35, -1.0)))
    np.testing.assert_allclose([s[0], lateral[0], h[0]], [25.0, 0.75, 0.0], atol=1e-9)
    assert np.isnan([s[1], lateral[1], h[1]]).all()


# ------------------------------------------------------------------------------- bad input


def _rewrite(src: Path, dst: Path, change: dict) -> None:
    """Copy a map.gpkg layer by layer; ``change`` maps a layer to None (drop) or a function
    of its Arrow table."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    for i, (layer, _) in enumerate(pyogrio.list_layers(src)):
        layer = str(layer)
        if layer in change and change[layer] is None:
            continue
        info = pyogrio.read_info(src, layer=layer)
        has_geometry = info["geometry_type"] is not None
        _, table = pyogrio.read_arrow(src, layer=layer, return_fids=has_geometry)
        if layer in change:
            table = change[layer](table)
        kw = {}
        if has_geometry:
            kw = dict(geometry_name="geom", geometry_type="Unknown", crs=info["crs"])
        pyogrio.write_arrow(table, dst, layer=layer, driver="GPKG", append=i > 0, **kw)


def _broken(maps_root: Path, tmp_path: Path, change: dict) -> Path:
    root = tmp_path / "maps"
    _rewrite(maps_root / NAME / VERSION / "map.gpkg", root / NAME / VERSION / "map.gpkg", change)
    (root / MAPS_VERSION_FILE).write_text(json.dumps({NAME: {"version": VERSION}}))
    return root


def test_missing_maps_root_pieces(maps_root: Path, tmp_path: Path) -> None:
    with pytest.raises(MissingMapError, match=f"{MAPS_VERSION_FILE}: maps version file not found"):
        load_map(tmp_path, NAME)
    with pytest.raises(MissingMapError, match=r"map 'sg-one-north' is not listed \(expected"):
        load_map(maps_root, "sg-one-north")
    (tmp_path / MAPS_VERSION_FILE).write_text(json.dumps({NAME: {"version": "9.9"}}))
    with pytest.raises(MissingMapError, match=r"9\.9/map\.gpkg: map file of"):
        load_map(tmp_path, NAME)


@pytest.mark.parametrize(("change", "match"), [
    ({"lane_connectors": None}, r"map\.gpkg \[layer lane_connectors\]: layer missing"),
    ({"lanes_polygons": lambda t: t.drop_columns(["lane_index"])},
     r"\[layer lanes_polygons, column lane_index\]: key column missing"),
    ({"meta": lambda t: t.filter(pc.not_equal(t["key"], "projectedCoordSystem"))},
     r"\[layer meta, column key\]: no row with key 'projectedCoordSystem'"),
    ({"lanes_polygons": lambda t: t.set_column(
        t.column_names.index("geom"), "geom",
        pa.array(shapely.to_wkb(shapely.boundary(shapely.from_wkb(t.column("geom").to_numpy(
            zero_copy_only=False))))))},
     r"\[layer lanes_polygons, column geom\]: 6 of 6 features have geometry \['LINESTRING'\]"
     r" \(expected MULTIPOLYGON or POLYGON\)"),
    ({"lane_connectors": lambda t: t.set_column(
        t.column_names.index("traffic_light_stop_line_fids"), "traffic_light_stop_line_fids",
        pa.array(["801", "x", "", ""]))},
     r"\[layer lane_connectors, column traffic_light_stop_line_fids\]: stop-line ids"),
])
def test_bad_gpkg_raises_map_error(maps_root: Path, tmp_path: Path, change: dict,
                                   match: str) -> None:
    root = _broken(maps_root, tmp_path, change)
    with pytest.raises(MapError, match=match):
        read_gpkg(root / NAME / VERSION / "map.gpkg", NAME, VERSION)
