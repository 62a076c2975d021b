"""A synthetic road network as the GeoPackage layers of `etl.nuplan.schema.MAP_LAYERS`, the
input of `etl.nuplan.map_writer.write_map`."""

from __future__ import annotations

import shapely
from shapely.geometry import LineString

from etl.nuplan.schema import INTERSECTION_TYPES, STOP_POLYGON_TYPES, TURN_TYPES
from etl.synth.network import RoadNetwork, offset, strip


def to_layers(net: RoadNetwork) -> dict[str, tuple[list, dict[str, list]]]:
    """The GeoPackage layers of `etl.nuplan.schema.MAP_LAYERS` for `write_map`."""
    lanes = [ln for ln in net.lanes.values() if not ln.is_connector]
    conns = [ln for ln in net.lanes.values() if ln.is_connector]
    lane_polys = [
        strip(offset(ln.centre, ln.width_m / 2), offset(ln.centre, -ln.width_m / 2)) for ln in lanes
    ]
    conn_polys = [
        shapely.buffer(LineString(c.centre), c.width_m / 2, cap_style="flat", join_style="bevel")
        for c in conns
    ]
    group_poly = {
        g: shapely.union_all(
            [lane_polys[i] for i, ln in enumerate(lanes) if ln.lane_group_fid == g]
        )
        for g in net.lane_groups
    }
    lgc_poly = {
        g: shapely.union_all([conn_polys[i] for i, c in enumerate(conns) if c.lane_group_fid == g])
        for g in net.lane_group_connectors
    }
    stop_of_lane = {ln.fid: ln.stop_line_fid for ln in lanes}
    s = net.style

    def seq(n: int, start: int) -> list[int]:
        return list(range(start, start + n))

    layers: dict[str, tuple[list, dict[str, list]]] = {
        "lanes_polygons": (
            lane_polys,
            {
                "fid": [ln.fid for ln in lanes],
                "lane_fid": [ln.fid for ln in lanes],
                "lane_group_fid": [ln.lane_group_fid for ln in lanes],
                "lane_index": [ln.lane_index for ln in lanes],
                "speed_limit_mps": [ln.speed_limit_mps for ln in lanes],
                "left_boundary_fid": [net.lane_boundaries[ln.fid][0] for ln in lanes],
                "right_boundary_fid": [net.lane_boundaries[ln.fid][1] for ln in lanes],
                "from_edge_fid": [net.group_ends[ln.lane_group_fid][0] for ln in lanes],
                "to_edge_fid": [net.group_ends[ln.lane_group_fid][1] for ln in lanes],
                "creator_id": ["flora-synth"] * len(lanes),
                "width": [ln.width_m for ln in lanes],
            },
        ),
        "lane_groups_polygons": (
            list(group_poly.values()),
            {
                "fid": list(group_poly),
                "from_edge_fid": [net.group_ends[g][0] for g in group_poly],
                "to_edge_fid": [net.group_ends[g][1] for g in group_poly],
                "left_boundary_fid": [-1] * len(group_poly),
                "right_boundary_fid": [-1] * len(group_poly),
            },
        ),
        "lane_connectors": (
            [LineString(c.centre) for c in conns],
            {
                "fid": [c.fid for c in conns],
                "exit_lane_fid": [c.exit_lane_fid for c in conns],
                "entry_lane_fid": [c.entry_lane_fid for c in conns],
                "exit_lane_group_fid": [net.lanes[c.exit_lane_fid].lane_group_fid for c in conns],
                "entry_lane_group_fid": [net.lanes[c.entry_lane_fid].lane_group_fid for c in conns],
                "lane_group_connector_fid": [c.lane_group_fid for c in conns],
                "speed_limit_mps": [c.speed_limit_mps for c in conns],
                "traffic_light_stop_line_fids": [
                    str(stop_of_lane[c.exit_lane_fid])
                    if net.intersections[c.intersection_fid].signalised
                    else ""
                    for c in conns
                ],
                "turn_type_fid": [TURN_TYPES[c.turn] for c in conns],
            },
        ),
        "lane_group_connectors": (
            list(lgc_poly.values()),
            {
                "fid": list(lgc_poly),
                "from_lane_group_fid": [net.lane_group_connectors[g][0] for g in lgc_poly],
                "to_lane_group_fid": [net.lane_group_connectors[g][1] for g in lgc_poly],
                "intersection_fid": [net.lane_group_connectors[g][2] for g in lgc_poly],
            },
        ),
        "baseline_paths": (
            [LineString(ln.centre) for ln in lanes + conns],
            {
                "fid": seq(len(lanes) + len(conns), 500_000),
                "lane_fid": [ln.fid for ln in lanes] + [-1] * len(conns),
                "lane_connector_fid": [-1] * len(lanes) + [c.fid for c in conns],
                "path_type_fid": [0] * len(lanes) + [1] * len(conns),
            },
        ),
        "boundaries": (
            [b for _, b, _ in net.boundaries],
            {
                "fid": [f for f, _, _ in net.boundaries],
                "boundary_type_fid": [t for _, _, t in net.boundaries],
            },
        ),
        "intersections": (
            [i.polygon for i in net.intersections.values()],
            {
                "fid": list(net.intersections),
                "intersection_type_fid": [
                    INTERSECTION_TYPES["TRAFFIC_LIGHT" if i.signalised else "STOP_SIGN"]
                    for i in net.intersections.values()
                ],
            },
        ),
        "stop_polygons": (
            [p for p, _, _ in net.stop_lines.values()],
            {
                "fid": list(net.stop_lines),
                "stop_polygon_type_fid": [
                    STOP_POLYGON_TYPES[k] for _, k, _ in net.stop_lines.values()
                ],
                "lane_fid": [lf for _, _, lf in net.stop_lines.values()],
            },
        ),
        "crosswalks": (
            [c.polygon for c in net.crosswalks.values()],
            {"fid": list(net.crosswalks), "creator_id": ["flora-synth"] * len(net.crosswalks)},
        ),
        "walkways": (
            net.walkways,
            {
                "fid": seq(len(net.walkways), 600_000),
                "creator_id": ["flora-synth"] * len(net.walkways),
            },
        ),
        "carpark_areas": (
            net.carparks,
            {
                "fid": seq(len(net.carparks), 700_000),
                "creator_id": ["flora-synth"] * len(net.carparks),
            },
        ),
        "generic_drivable_areas": (
            net.shoulders,
            {
                "fid": seq(len(net.shoulders), 750_000),
                "creator_id": ["flora-synth"] * len(net.shoulders),
            },
        ),
        "road_segments": (
            net.road_polygons,
            {
                "fid": seq(len(net.road_polygons), 800_000),
                "creator_id": ["flora-synth"] * len(net.road_polygons),
            },
        ),
        "gen_lane_connectors_scaled_width_polygons": (
            conn_polys,
            {"fid": seq(len(conns), 850_000), "lane_connector_fid": [c.fid for c in conns]},
        ),
        "meta": (
            [],
            {
                "key": ["projectedCoordSystem", "generator", "map_version"],
                "value": [f"EPSG:{s.epsg}", "flora synth", s.map_version],
            },
        ),
    }
    return layers
