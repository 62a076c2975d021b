"""A tiny hand-made nuPlan map shared by tests (the map reader's, the signals').

A two-lane eastbound road from the west enters a signalised 4-way intersection (a 20 m square
centred on the origin), with connectors straight (both lanes → the east road), left (left lane
→ the north road) and right (right lane → the south road); a crosswalk on the east leg, a
walkway along the west road, a carpark beside it. Local coordinates are offset to UTM 11N.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon, box

from etl.nuplan.schema import INTERSECTION_TYPES, STOP_POLYGON_TYPES, TURN_TYPES

X0, Y0 = 664_000.0, 3_997_000.0  # UTM 11N (Las Vegas), metres
NAME, VERSION = "us-nv-test-town", "1.0.0"

# fids
W_LEFT, W_RIGHT, E_LEFT, E_RIGHT, NORTH, SOUTH = 101, 102, 111, 112, 121, 131
C_STRAIGHT_L, C_STRAIGHT_R, C_LEFT, C_RIGHT = 201, 202, 203, 204
LG_W, LG_E, LG_N, LG_S = 301, 302, 303, 304
LGC_WE, LGC_WN, LGC_WS = 401, 402, 403
INTERSECTION, STOP_LIGHT, STOP_CROSSING, STOP_TURN = 701, 801, 802, 803


def _at(geom: shapely.Geometry) -> shapely.Geometry:
    return shapely.transform(geom, lambda c: c + [X0, Y0])


def _line(*pts: tuple[float, float]) -> LineString:
    return _at(LineString(pts))


def _arc(cx: float, cy: float, r: float, a0_deg: float, a1_deg: float, n: int = 25) -> LineString:
    a = np.radians(np.linspace(a0_deg, a1_deg, n))
    return _at(LineString(np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])))


def _box(x0: float, y0: float, x1: float, y1: float) -> Polygon:
    return _at(box(x0, y0, x1, y1))


BASELINES = {  # lane / connector fid → centre line in driving direction
    W_LEFT: _line((-60, -1.75), (-10, -1.75)),
    W_RIGHT: _line((-60, -5.25), (-10, -5.25)),
    E_LEFT: _line((10, -1.75), (60, -1.75)),
    E_RIGHT: _line((10, -5.25), (60, -5.25)),
    NORTH: _line((1.75, 10), (1.75, 60)),
    SOUTH: _line((-5.25, -10), (-5.25, -60)),
    C_STRAIGHT_L: _line((-10, -1.75), (10, -1.75)),
    C_STRAIGHT_R: _line((-10, -5.25), (10, -5.25)),
    C_LEFT: _arc(-10, 10, 11.75, -90, 0),  # (-10,-1.75) heading east → (1.75,10) heading north
    C_RIGHT: _arc(-10, -10, 4.75, 90, 0),  # (-10,-5.25) heading east → (-5.25,-10) heading south
}
LANE_POLYGONS = {
    W_LEFT: _box(-60, -3.5, -10, 0),
    W_RIGHT: _box(-60, -7, -10, -3.5),
    E_LEFT: _box(10, -3.5, 60, 0),
    E_RIGHT: _box(10, -7, 60, -3.5),
    NORTH: _box(0, 10, 3.5, 60),
    SOUTH: _box(-7, -60, -3.5, -10),
}
LANES = [  # fid, lane group, lane_index, speed limit
    (W_LEFT, LG_W, 0, 13.4),
    (W_RIGHT, LG_W, 1, 13.4),
    (E_LEFT, LG_E, 0, 15.6),
    (E_RIGHT, LG_E, 1, 15.6),
    (NORTH, LG_N, 0, 11.2),
    (SOUTH, LG_S, 0, 11.2),
]
CONNECTORS = [  # fid, exit (upstream) lane, entry (downstream) lane, group connector, turn,
    #               traffic_light_stop_line_fids
    (C_STRAIGHT_L, W_LEFT, E_LEFT, LGC_WE, "STRAIGHT", f"{STOP_CROSSING},{STOP_LIGHT}"),
    (C_STRAIGHT_R, W_RIGHT, E_RIGHT, LGC_WE, "STRAIGHT", f" {STOP_LIGHT}, "),
    (C_LEFT, W_LEFT, NORTH, LGC_WN, "LEFT", f"{STOP_CROSSING}, {STOP_LIGHT}, {STOP_TURN}"),
    (C_RIGHT, W_RIGHT, SOUTH, LGC_WS, "RIGHT", ""),
]
ROADS = [_box(-60, -7, -10, 7), _box(10, -7, 60, 7), _box(-7, 10, 7, 60), _box(-7, -60, 7, -10)]
CARPARK = _box(-50, -27, -30, -7)


def town_layers() -> dict:
    conn_poly = {c[0]: shapely.buffer(BASELINES[c[0]], 1.75, cap_style="flat") for c in CONNECTORS}
    bp_fids = list(BASELINES)
    lanes = [ln[0] for ln in LANES]
    return {
        "lanes_polygons": (
            [LANE_POLYGONS[f] for f in lanes],
            {
                "fid": lanes,
                "lane_fid": lanes,
                "lane_group_fid": [ln[1] for ln in LANES],
                "lane_index": [ln[2] for ln in LANES],
                "speed_limit_mps": [ln[3] for ln in LANES],
                "left_boundary_fid": [601] * 6,
                "right_boundary_fid": [602] * 6,
            },
        ),
        "lane_groups_polygons": (
            [
                _box(-60, -7, -10, 0),
                _box(10, -7, 60, 0),
                _box(0, 10, 3.5, 60),
                _box(-7, -60, -3.5, -10),
            ],
            {"fid": [LG_W, LG_E, LG_N, LG_S]},
        ),
        "lane_connectors": (
            [BASELINES[c[0]] for c in CONNECTORS],
            {
                "fid": [c[0] for c in CONNECTORS],
                "exit_lane_fid": [c[1] for c in CONNECTORS],
                "entry_lane_fid": [c[2] for c in CONNECTORS],
                "lane_group_connector_fid": [c[3] for c in CONNECTORS],
                "speed_limit_mps": [8.9, 8.9, 6.7, None],
                "traffic_light_stop_line_fids": [c[5] for c in CONNECTORS],
                "turn_type_fid": [TURN_TYPES[c[4]] for c in CONNECTORS],
            },
        ),
        "lane_group_connectors": (
            [
                shapely.union_all([conn_poly[c[0]] for c in CONNECTORS if c[3] == g])
                for g in (LGC_WE, LGC_WN, LGC_WS)
            ],
            {
                "fid": [LGC_WE, LGC_WN, LGC_WS],
                "from_lane_group_fid": [LG_W] * 3,
                "to_lane_group_fid": [LG_E, LG_N, LG_S],
                "intersection_fid": [INTERSECTION] * 3,
            },
        ),
        "baseline_paths": (
            [BASELINES[f] for f in bp_fids],
            {
                "fid": [500 + i for i in range(len(bp_fids))],
                "lane_fid": [f if f in lanes else None for f in bp_fids],
                "lane_connector_fid": [None if f in lanes else f for f in bp_fids],
            },
        ),
        "boundaries": (
            [_line((-60, 0), (-10, 0)), _line((-60, -7), (-10, -7))],
            {"fid": [601, 602], "boundary_type_fid": [1, 2]},
        ),
        "intersections": (
            [_box(-10, -10, 10, 10)],
            {"fid": [INTERSECTION], "intersection_type_fid": [INTERSECTION_TYPES["TRAFFIC_LIGHT"]]},
        ),
        # light line 1 m before the intersection; a far crossing line; a turn-stop line that
        # the left turn's baseline crosses at (-1.69, 1.69)
        "stop_polygons": (
            [_box(-12, -7, -11, 0), _box(-30, 20, -29, 21), _box(-2.5, 1, -1, 2.5)],
            {
                "fid": [STOP_LIGHT, STOP_CROSSING, STOP_TURN],
                "stop_polygon_type_fid": [
                    STOP_POLYGON_TYPES["TRAFFIC_LIGHT"],
                    STOP_POLYGON_TYPES["PED_CROSSING"],
                    STOP_POLYGON_TYPES["TURN_STOP"],
                ],
            },
        ),
        "crosswalks": ([_box(12, -7, 16, 7)], {"fid": [901]}),
        "walkways": (
            [
                _box(-60, 7, -10, 10),  # a Polygon and a MultiPolygon in one layer
                shapely.union_all([_box(10, 7, 60, 10), _box(10, -10, 60, -7)]),
            ],
            {"fid": [951, 952]},
        ),
        "carpark_areas": ([CARPARK], {"fid": [961]}),
        "road_segments": (ROADS, {"fid": [971, 972, 973, 974]}),
        "gen_lane_connectors_scaled_width_polygons": (
            [conn_poly[c[0]] for c in CONNECTORS],
            {"fid": [981, 982, 983, 984], "lane_connector_fid": [c[0] for c in CONNECTORS]},
        ),
        "meta": (
            [],
            {
                "key": ["projectedCoordSystem", "geographicCoordSystem"],
                "value": ["EPSG:32611", "EPSG:4326"],
            },
        ),
        # generic_drivable_areas left out: written empty
    }
