"""The signal catalogue: per-step channels of a plan in its environment, in SI units.

One definition feeds the ETL (channel order of the predicate tensors), the manifest, the
predicates (which read channels by name) and the ONNX scorer's metadata. The order of
`SIGNALS` is the channel order of every `[.., T, S]` tensor.

Conventions: distances in metres, times in seconds, speeds m/s, accelerations m/s², angles rad,
flags are 0.0/1.0. Quantities that are undefined ("no lead vehicle") or very large take the
channel's ``cap`` (e.g. 100 m, 10 s), so every value is finite. Signed distances to regions
are positive inside the region. Lateral quantities are positive to the left.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Signal:
    name: str
    unit: str
    group: str  # "ego" | "map" | "agents"
    description: str
    cap: float | None = None  # saturation value (also the "not applicable" value)


DIST_CAP_M = 100.0
TIME_CAP_S = 10.0
MARGIN_CAP_M = 5.0
REGION_CAP_M = 10.0  # signed distances to intersections, crosswalks, carparks

SIGNALS: tuple[Signal, ...] = (
    # ---------------------------------------------------------------- ego kinematics
    Signal("speed", "m/s", "ego", "ego speed (rear axle)"),
    Signal("accel_lon", "m/s^2", "ego", "longitudinal acceleration (+ forward)"),
    Signal("accel_lat", "m/s^2", "ego", "lateral acceleration (+ left), speed × yaw rate"),
    Signal("jerk_lon", "m/s^3", "ego", "longitudinal jerk"),
    Signal("yaw_rate", "rad/s", "ego", "yaw rate (+ counter-clockwise)"),
    Signal("yaw_accel", "rad/s^2", "ego", "yaw acceleration"),
    Signal("path_curvature", "1/m", "ego", "curvature of the driven path (+ left)"),
    Signal("progress", "m", "ego", "distance driven since the first step of the plan"),
    # ---------------------------------------------------------------- ego vs map
    Signal(
        "drivable_margin",
        "m",
        "map",
        "signed distance of the ego footprint to the drivable-area edge (min over corners; "
        "+ inside)",
        MARGIN_CAP_M,
    ),
    Signal(
        "lane_offset",
        "m",
        "map",
        "lateral offset of the rear axle from the lane centre line (+ left)",
    ),
    Signal("heading_error", "rad", "map", "ego heading minus lane heading, wrapped to (-π, π]"),
    Signal("lane_width", "m", "map", "width of the current lane"),
    Signal("speed_limit", "m/s", "map", "speed limit of the current lane (cap when unknown)", 30.0),
    Signal("speed_over_limit", "m/s", "map", "speed minus the speed limit"),
    Signal(
        "in_intersection",
        "m",
        "map",
        "signed distance to the nearest intersection (+ inside)",
        REGION_CAP_M,
    ),
    Signal(
        "in_crosswalk",
        "m",
        "map",
        "signed distance of the footprint to the nearest crosswalk (+ overlapping)",
        REGION_CAP_M,
    ),
    Signal(
        "in_carpark",
        "m",
        "map",
        "signed distance to the nearest carpark area (+ inside)",
        REGION_CAP_M,
    ),
    Signal(
        "intersection_ahead",
        "m",
        "map",
        "distance along the lanes to the next intersection entry (0 inside one)",
        DIST_CAP_M,
    ),
    Signal(
        "crosswalk_ahead", "m", "map", "distance along the lanes to the next crosswalk", DIST_CAP_M
    ),
    Signal(
        "stop_line_ahead",
        "m",
        "map",
        "distance from the front bumper to the next stop line",
        DIST_CAP_M,
    ),
    Signal("light_red", "flag", "map", "the next signalised connector shows red"),
    Signal("light_yellow", "flag", "map", "the next signalised connector shows yellow"),
    Signal("light_green", "flag", "map", "the next signalised connector shows green"),
    Signal("stop_sign_ahead", "flag", "map", "the next stop line is a stop sign (not a light)"),
    Signal("lane_curvature_ahead", "1/m", "map", "max |curvature| of the lanes ahead within 30 m"),
    Signal("left_lane", "flag", "map", "a same-direction lane exists to the left"),
    Signal("right_lane", "flag", "map", "a same-direction lane exists to the right"),
    Signal("on_route", "flag", "map", "the rear axle is on the route's roadblocks"),
    Signal(
        "route_turn", "-1..1", "map", "turn of the next connector: +1 left, -1 right, 0 straight"
    ),
    Signal("route_end_ahead", "m", "map", "distance to the end of the route", DIST_CAP_M),
    Signal(
        "lateral_from_start_lane",
        "m",
        "map",
        "lateral displacement from the lane centre line the plan started in (+ left)",
    ),
    # ---------------------------------------------------------------- ego vs agents
    Signal(
        "lead_gap", "m", "agents", "bumper gap to the vehicle ahead in the ego's path", DIST_CAP_M
    ),
    Signal("lead_speed", "m/s", "agents", "speed of that vehicle (ego speed when none)"),
    Signal("lead_rel_speed", "m/s", "agents", "lead speed minus ego speed (0 when none)"),
    Signal("lead_accel", "m/s^2", "agents", "acceleration of the lead vehicle (0 when none)"),
    Signal("time_headway", "s", "agents", "lead gap / ego speed", TIME_CAP_S),
    Signal(
        "ttc",
        "s",
        "agents",
        "time to collision with anything in the ego's path (constant velocities)",
        TIME_CAP_S,
    ),
    Signal("dist_vehicle", "m", "agents", "footprint distance to the nearest vehicle", DIST_CAP_M),
    Signal(
        "dist_pedestrian", "m", "agents", "footprint distance to the nearest pedestrian", DIST_CAP_M
    ),
    Signal("dist_bicycle", "m", "agents", "footprint distance to the nearest bicycle", DIST_CAP_M),
    Signal(
        "dist_static", "m", "agents", "footprint distance to the nearest static object", DIST_CAP_M
    ),
    Signal(
        "dist_cone", "m", "agents", "footprint distance to the nearest traffic cone", DIST_CAP_M
    ),
    Signal(
        "dist_construction",
        "m",
        "agents",
        "footprint distance to the nearest barrier or construction sign",
        DIST_CAP_M,
    ),
    Signal(
        "vru_in_path",
        "m",
        "agents",
        "distance ahead to the nearest pedestrian/bicycle in the ego corridor",
        DIST_CAP_M,
    ),
    Signal(
        "vru_on_crosswalk",
        "m",
        "agents",
        "distance to the nearest pedestrian on a crosswalk",
        DIST_CAP_M,
    ),
    Signal(
        "static_in_path",
        "m",
        "agents",
        "distance ahead to the nearest static object in the ego corridor",
        DIST_CAP_M,
    ),
    Signal(
        "cut_in",
        "m",
        "agents",
        "distance ahead of the nearest vehicle moving into the ego corridor",
        DIST_CAP_M,
    ),
    Signal("trailing_gap", "m", "agents", "gap to the vehicle behind in the ego lane", DIST_CAP_M),
    Signal(
        "left_front_gap",
        "m",
        "agents",
        "gap to the nearest vehicle ahead in the left lane",
        DIST_CAP_M,
    ),
    Signal(
        "left_rear_gap",
        "m",
        "agents",
        "gap to the nearest vehicle behind in the left lane",
        DIST_CAP_M,
    ),
    Signal(
        "right_front_gap",
        "m",
        "agents",
        "gap to the nearest vehicle ahead in the right lane",
        DIST_CAP_M,
    ),
    Signal(
        "right_rear_gap",
        "m",
        "agents",
        "gap to the nearest vehicle behind in the right lane",
        DIST_CAP_M,
    ),
    Signal(
        "overtake_rel_pos",
        "m",
        "agents",
        "longitudinal position of the ego relative to the "
        "nearest slower vehicle in an adjacent lane (+ ego ahead)",
        DIST_CAP_M,
    ),
    Signal(
        "overtake_rel_speed", "m/s", "agents", "ego speed minus that vehicle's speed (0 if none)"
    ),
    Signal(
        "oncoming_vehicle",
        "m",
        "agents",
        "distance to the nearest oncoming vehicle ahead",
        DIST_CAP_M,
    ),
    Signal(
        "crossing_vehicle_time",
        "s",
        "agents",
        "time until a vehicle crossing the ego's path reaches it",
        TIME_CAP_S,
    ),
    Signal("vehicles_near", "count", "agents", "vehicles within 30 m"),
    Signal("vrus_near", "count", "agents", "pedestrians and bicycles within 20 m"),
    Signal(
        "long_vehicle_near",
        "m",
        "agents",
        "distance to the nearest vehicle longer than 8 m",
        DIST_CAP_M,
    ),
    Signal("fast_vehicle_speed", "m/s", "agents", "highest speed of a vehicle within 30 m"),
    Signal(
        "lane_traffic_speed",
        "m/s",
        "agents",
        "mean speed of the vehicles ahead in the ego lane within 50 m (ego speed when none)",
    ),
    Signal("collision", "flag", "agents", "the ego footprint overlaps an agent's box"),
)

SIGNAL_NAMES: tuple[str, ...] = tuple(s.name for s in SIGNALS)
SIGNAL_INDEX: dict[str, int] = {name: i for i, name in enumerate(SIGNAL_NAMES)}
NUM_SIGNALS = len(SIGNALS)

assert len(SIGNAL_INDEX) == NUM_SIGNALS, "duplicate signal names"


def manifest_entries() -> list[dict]:
    """The catalogue as JSON-ready records (name, unit, group, description, cap)."""
    return [
        {
            "name": s.name,
            "unit": s.unit,
            "group": s.group,
            "description": s.description,
            "cap": s.cap,
        }
        for s in SIGNALS
    ]
