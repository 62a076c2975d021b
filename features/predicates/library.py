"""The predicate catalogue: 21 action + 63 condition predicates over one step's signals, and
its lookups (by name, the manifest, the per-scenario-type selection of params.yaml).

One definition, three uses (docs/method.md §2): each `Predicate` below is declared once — name,
kind, category, learnable thresholds θ (init, range, unit), fixed scale k and its margin as a
small formula (`features.predicates.terms`) — and that declaration gives the manifest entry and
the rule text (`formula`), the torch value (`Predicate.value`, a per-predicate reference) and the
vectorised, ONNX-exportable `features.predicates.layer.PredicateLayer` that training and the
scorer run.

Scale k: ``1 / (a typical deviation of the signal around its threshold)``, so one typical
deviation gives tanh(1) ≈ 0.76 (distances of tens of metres: 0.1 /m; accelerations: 1–2 s²/m;
yaw rates: 10 s/rad; flags: 10, i.e. ±0.9999).

Order: `CATALOGUE` is actions first (the 20 that every model uses), then the conditions in the
groups of docs/method.md §2 (traffic control, road & route, vehicles, VRU & static, ego state).
Importing it needs no torch.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

from features.catalogue import DIST_CAP_M
from features.predicates.terms import (
    CATEGORIES,
    KINDS,
    Predicate,
    UnknownPredicateError,
    _p,
    any_of,
    flag,
    ge,
    le,
    no_flag,
    th,
)

if TYPE_CHECKING:
    from common.config import PredicatesConfig

FLAG_K = 10.0  # scale of pure flag predicates: tanh(±5) = ±0.9999
# above every posted limit (65 mph = 29.06 m/s) and below the unknown-limit cap (30 m/s)
UNKNOWN_LIMIT_MPS = 29.5
REFERENCE_LIMIT_MPS = 13.4  # KeepsPace's limit where none is known: 30 mph, a city street's
PACE_FREE_M = 40.0  # KeepsPace: what lies farther ahead does not ask the ego to slow down
_FREE_ROAD = {"lead_gap": 100.0, "stop_line_ahead": 100.0, "light_red": 0.0,
              "stop_sign_ahead": 0.0, "vru_in_path": 100.0, "static_in_path": 100.0,
              "lane_curvature_ahead": 0.0, "route_end_ahead": 100.0}

ACT, COND = KINDS
SAF, COM, EFF, ENV = CATEGORIES
HALF_PI = math.pi / 2

# ------------------------------------------------------------------------------ 21 actions
ACTIONS: tuple[Predicate, ...] = (
    _p("InDrivable", ACT, SAF, 2.0, ge("drivable_margin", "margin", coef=-1.0),
       [th("margin", 0.3, 0.1, 0.5, "m")],
       {"drivable_margin": 1.0}, {"drivable_margin": -1.0},
       "The ego footprint is inside the drivable area, or out by at most θ."),
    _p("NoCollision", ACT, SAF, 2.0,
       [*(ge(d, "clearance") for d in
          ("dist_vehicle", "dist_pedestrian", "dist_bicycle", "dist_static")),
        no_flag("collision", weight=4.0)],
       [th("clearance", 0.0, 0.0, 0.5, "m")],
       {"dist_vehicle": 5.0, "dist_pedestrian": 8.0, "dist_bicycle": 20.0, "dist_static": 3.0,
        "collision": 0.0},
       {"dist_vehicle": 0.0, "dist_pedestrian": 8.0, "dist_bicycle": 20.0, "dist_static": 3.0,
        "collision": 1.0},
       "The footprint keeps more than θ from every vehicle, VRU and static object (dist_static "
       "covers cones and barriers too) and overlaps no agent box."),
    _p("SafeTTC", ACT, SAF, 1.0, ge("ttc", "ttc"), [th("ttc", 3.0, 1.0, 5.0, "s")],
       {"ttc": 5.0}, {"ttc": 1.0},
       "Time to collision with anything in the ego's path is at least θ."),
    _p("SpeedLimit", ACT, SAF, 1.0, le("speed_over_limit", "tolerance"),
       [th("tolerance", 0.5, 0.0, 3.0, "m/s")],
       {"speed_over_limit": -2.0}, {"speed_over_limit": 3.0},
       "Speed is at most the lane's speed limit + θ."),
    _p("Comfortable", ACT, COM, 1.0,
       [le("accel_lon", "forward"), ge("accel_lon", "backward", coef=-1.0),
        le("accel_lat", "left"), ge("accel_lat", "right", coef=-1.0)],
       [th("forward", 1.0, 0.0, 5.0, "m/s^2"), th("backward", 1.0, 0.0, 5.0, "m/s^2"),
        th("left", 0.5, 0.0, 5.0, "m/s^2"), th("right", 0.5, 0.0, 5.0, "m/s^2")],
       {"accel_lon": 0.2, "accel_lat": 0.1}, {"accel_lon": -3.0, "accel_lat": 0.0},
       "Forward, backward, left and right acceleration each stay within their θ."),
    _p("SmoothSteering", ACT, COM, 3.0, le("yaw_accel", "yaw_accel", absolute=True),
       [th("yaw_accel", 0.3, 0.1, 2.0, "rad/s^2")],
       {"yaw_accel": 0.0}, {"yaw_accel": -1.0},
       "The absolute yaw acceleration is at most θ."),
    _p("AccelerateNormal", ACT, COM, 2.0, ge("accel_lon", "accel"),
       [th("accel", 0.5, 0.2, 2.0, "m/s^2")],
       {"accel_lon": 1.0}, {"accel_lon": 0.0},
       "The ego accelerates by at least θ."),
    _p("AccelerateHard", ACT, COM, 1.0, ge("accel_lon", "accel"),
       [th("accel", 2.5, 1.5, 4.0, "m/s^2")],
       {"accel_lon": 3.5}, {"accel_lon": 1.0},
       "The ego accelerates hard, by at least θ."),
    _p("DecelerateNormal", ACT, COM, 2.0, le("accel_lon", "decel", coef=-1.0),
       [th("decel", 0.5, 0.2, 2.0, "m/s^2")],
       {"accel_lon": -1.0}, {"accel_lon": 0.0},
       "The ego decelerates by at least θ."),
    _p("DecelerateHard", ACT, SAF, 1.0, le("accel_lon", "decel", coef=-1.0),
       [th("decel", 3.0, 2.0, 5.0, "m/s^2")],
       {"accel_lon": -4.5}, {"accel_lon": -1.0},
       "The ego brakes hard, by at least θ."),
    _p("Cruise", ACT, EFF, 3.0,
       [le("accel_lon", "accel", absolute=True), ge("speed", const=1.0, weight=0.33)],
       [th("accel", 0.3, 0.1, 1.0, "m/s^2")],
       {"accel_lon": 0.0, "speed": 10.0}, {"accel_lon": 1.0, "speed": 10.0},
       "The ego keeps its speed (|a_lon| ≤ θ) while moving faster than 1 m/s."),
    _p("Stop", ACT, EFF, 3.0, le("speed", "speed"), [th("speed", 0.3, 0.1, 1.0, "m/s")],
       {"speed": 0.1}, {"speed": 2.0},
       "The ego is (nearly) stopped: speed at most θ."),
    _p("Start", ACT, EFF, 1.0, ge("speed", "speed"), [th("speed", 1.5, 0.5, 4.0, "m/s")],
       {"speed": 3.0}, {"speed": 0.0},
       "The ego moves at least θ (used with F after a stop)."),
    _p("TurnLeft", ACT, ENV, 10.0, ge("yaw_rate", "rate"), [th("rate", 0.1, 0.05, 0.5, "rad/s")],
       {"yaw_rate": 0.3}, {"yaw_rate": 0.0},
       "The ego turns left: yaw rate at least θ."),
    _p("TurnRight", ACT, ENV, 10.0, le("yaw_rate", "rate", coef=-1.0),
       [th("rate", 0.1, 0.05, 0.5, "rad/s")],
       {"yaw_rate": -0.3}, {"yaw_rate": 0.0},
       "The ego turns right: yaw rate at most −θ."),
    _p("ChangeLaneLeft", ACT, EFF, 1.0,
       ge("lateral_from_start_lane", "fraction", times="lane_width"),
       [th("fraction", 0.5, 0.3, 0.9, "lane widths")],
       {"lateral_from_start_lane": 3.0, "lane_width": 3.5},
       {"lateral_from_start_lane": 0.2, "lane_width": 3.5},
       "The ego has moved left of its start lane's centre line by at least θ lane widths."),
    _p("ChangeLaneRight", ACT, EFF, 1.0,
       le("lateral_from_start_lane", "fraction", coef=-1.0, times="lane_width"),
       [th("fraction", 0.5, 0.3, 0.9, "lane widths")],
       {"lateral_from_start_lane": -3.0, "lane_width": 3.5},
       {"lateral_from_start_lane": 0.2, "lane_width": 3.5},
       "The ego has moved right of its start lane's centre line by at least θ lane widths."),
    _p("CenterInLane", ACT, COM, 2.0, le("lane_offset", "offset", absolute=True),
       [th("offset", 0.5, 0.1, 1.5, "m")],
       {"lane_offset": 0.1}, {"lane_offset": 1.2},
       "The rear axle is within θ of the lane centre line."),
    _p("FollowDistance", ACT, SAF, 1.0, ge("time_headway", "headway"),
       [th("headway", 1.5, 0.5, 3.0, "s")],
       {"time_headway": 3.0}, {"time_headway": 0.5},
       "Time headway to the lead vehicle is at least θ (true with no lead: headway is capped "
       "at 10 s)."),
    _p("Overtaking", ACT, EFF, 1.0,
       [ge("overtake_rel_speed", "rel_speed"),
        le("overtake_rel_pos", const=10.0, absolute=True, weight=0.2)],
       [th("rel_speed", 1.0, 0.5, 3.0, "m/s")],
       {"overtake_rel_pos": 2.0, "overtake_rel_speed": 3.0},
       {"overtake_rel_pos": -100.0, "overtake_rel_speed": 0.0},
       "The ego is alongside (within 10 m) a slower vehicle in an adjacent lane and faster than "
       "it by at least θ: the per-step part of passing it; the crossing of the relative "
       "position through 0 is left to the temporal layers."),
    # efficiency: demonstrations keep pace where the road lets them, crawling plans do not
    # (issue 22 item 8): speed ≥ θ·limit, unless the road ahead asks for less (a lead, a
    # red light or stop sign, a VRU or an object in the path, a sharp bend, the route's end
    # within PACE_FREE_M), the exemptions the demonstrations slow down for, or the ego is
    # gaining pace (accel ≥ 0.3 m/s²: after a turn, a stop or a pull-away the demonstrations
    # are below the pace while they accelerate back to it). An unknown limit
    # reads as the 30 m/s cap: the pace is then taken against REFERENCE_LIMIT_MPS (weight 2:
    # w·limit near 30 m/s stays within float32 parity of the ONNX graph's a·s + c). k 0.3 /
    # (m/s): graded over the few m/s between the proposals' speeds, so among plans that keep
    # pace the faster scores higher (docs/tuning.md, "Pace and temporal bias")
    _p("KeepsPace", ACT, EFF, 0.3,
       any_of([ge("speed", "fraction", times="speed_limit")],
              [ge("speed_limit", const=UNKNOWN_LIMIT_MPS, weight=2.0),
               ge("speed", "fraction", coef=REFERENCE_LIMIT_MPS)],
              [le("lead_gap", const=PACE_FREE_M, weight=0.1)],
              [le("stop_line_ahead", const=PACE_FREE_M, weight=0.1),
               flag("light_red", weight=FLAG_K)],
              [le("stop_line_ahead", const=PACE_FREE_M, weight=0.1),
               flag("stop_sign_ahead", weight=FLAG_K)],
              [le("vru_in_path", const=PACE_FREE_M, weight=0.1)],
              [le("static_in_path", const=PACE_FREE_M, weight=0.1)],
              [ge("lane_curvature_ahead", const=0.04, weight=50.0)],
              [le("route_end_ahead", const=PACE_FREE_M, weight=0.1)],
              [ge("accel_lon", const=0.3, weight=3.0)]),
       [th("fraction", 0.5, 0.2, 0.9, "× speed limit")],
       {**_FREE_ROAD, "speed": 8.0, "speed_limit": 13.0, "accel_lon": 0.0},
       {**_FREE_ROAD, "speed": 2.0, "speed_limit": 13.0, "accel_lon": 0.0},
       "Speed is at least θ × the lane's speed limit (the pace the demonstrations keep), "
       "unless within 40 m ahead there is a lead vehicle, a stop line with a red light or a "
       "stop sign, a pedestrian, bicycle or object in the path, or the route's end, or the "
       "lanes ahead bend sharply (curvature ≥ 0.04 /m), or the ego accelerates (≥ 0.3 m/s²) "
       "back towards the pace; where the limit is unknown (the "
       "channel's 30 m/s cap), θ × 13.4 m/s (30 mph, urban)."),
)

# ------------------------------------------------------------------------------ 63 conditions
_TRAFFIC_CONTROL = (
    _p("TrafficLightRed", COND, SAF, FLAG_K, flag("light_red"), [],
       {"light_red": 1.0}, {"light_red": 0.0},
       "The ego's next signalised connector shows red."),
    _p("TrafficLightYellow", COND, SAF, FLAG_K, flag("light_yellow"), [],
       {"light_yellow": 1.0}, {"light_yellow": 0.0},
       "The ego's next signalised connector shows yellow."),
    _p("TrafficLightGreen", COND, ENV, FLAG_K, flag("light_green"), [],
       {"light_green": 1.0}, {"light_green": 0.0},
       "The ego's next signalised connector shows green."),
    _p("NearStopLine", COND, ENV, 0.2, le("stop_line_ahead", "dist"),
       [th("dist", 15.0, 5.0, 40.0, "m")],
       {"stop_line_ahead": 5.0}, {"stop_line_ahead": 40.0},
       "The next stop line is at most θ ahead of the front bumper."),
    _p("AtStopLine", COND, ENV, 1.0, le("stop_line_ahead", "dist"),
       [th("dist", 3.0, 0.5, 8.0, "m")],
       {"stop_line_ahead": 1.0}, {"stop_line_ahead": 10.0},
       "The front bumper is at the next stop line: at most θ before it."),
    _p("StopSignAhead", COND, ENV, FLAG_K, flag("stop_sign_ahead"), [],
       {"stop_sign_ahead": 1.0}, {"stop_sign_ahead": 0.0},
       "The next stop line is controlled by a stop sign (not a light)."),
    _p("InIntersection", COND, ENV, 1.0, ge("in_intersection"), [],
       {"in_intersection": 2.0}, {"in_intersection": -10.0},
       "Part of the footprint is inside an intersection."),
    _p("ApproachingIntersection", COND, ENV, 0.2,
       [le("intersection_ahead", "dist"), le("in_intersection", weight=5.0)],
       [th("dist", 25.0, 5.0, 60.0, "m")],
       {"intersection_ahead": 15.0, "in_intersection": -15.0},
       {"intersection_ahead": 80.0, "in_intersection": -50.0},
       "The next intersection entry is at most θ ahead and the ego is not yet inside one."),
    _p("OnCrosswalk", COND, SAF, 1.0, ge("in_crosswalk"), [],
       {"in_crosswalk": 1.0}, {"in_crosswalk": -10.0},
       "The footprint overlaps a crosswalk."),
    _p("CrosswalkAhead", COND, SAF, 0.1, le("crosswalk_ahead", "dist"),
       [th("dist", 20.0, 5.0, 50.0, "m")],
       {"crosswalk_ahead": 5.0}, {"crosswalk_ahead": 60.0},
       "The next crosswalk along the lanes is at most θ ahead."),
    _p("InCarpark", COND, ENV, 1.0, ge("in_carpark"), [],
       {"in_carpark": 3.0}, {"in_carpark": -20.0},
       "Part of the footprint is inside a carpark area."),
)

_ROAD_AND_ROUTE = (
    _p("LaneCurvatureHigh", COND, COM, 100.0, ge("lane_curvature_ahead", "curvature"),
       [th("curvature", 0.02, 0.005, 0.1, "1/m")],
       {"lane_curvature_ahead": 0.05}, {"lane_curvature_ahead": 0.0},
       "The lanes ahead (within 30 m) bend with |curvature| at least θ."),
    _p("NarrowLane", COND, COM, 2.0, le("lane_width", "width"), [th("width", 3.2, 2.5, 4.0, "m")],
       {"lane_width": 2.8}, {"lane_width": 4.0},
       "The current lane is at most θ wide."),
    _p("HighSpeedLimit", COND, EFF, 0.5, ge("speed_limit", "limit"),
       [th("limit", 15.0, 10.0, 25.0, "m/s")],
       {"speed_limit": 20.0}, {"speed_limit": 10.0},
       "The current lane's speed limit is at least θ (an unknown limit reads as 30 m/s)."),
    _p("LowSpeedLimit", COND, EFF, 0.5, le("speed_limit", "limit"),
       [th("limit", 9.0, 5.0, 15.0, "m/s")],
       {"speed_limit": 6.0}, {"speed_limit": 13.0},
       "The current lane's speed limit is at most θ."),
    _p("LeftLaneAvailable", COND, EFF, FLAG_K, flag("left_lane"), [],
       {"left_lane": 1.0}, {"left_lane": 0.0},
       "A same-direction lane exists to the left."),
    _p("RightLaneAvailable", COND, EFF, FLAG_K, flag("right_lane"), [],
       {"right_lane": 1.0}, {"right_lane": 0.0},
       "A same-direction lane exists to the right."),
    _p("OnRoute", COND, EFF, FLAG_K, flag("on_route"), [],
       {"on_route": 1.0}, {"on_route": 0.0},
       "The rear axle is on the route's roadblocks."),
    _p("RouteTurnsLeft", COND, ENV, FLAG_K, ge("route_turn", const=0.5), [],
       {"route_turn": 1.0}, {"route_turn": 0.0},
       "The next connector of the route turns left."),
    _p("RouteTurnsRight", COND, ENV, FLAG_K, le("route_turn", const=-0.5), [],
       {"route_turn": -1.0}, {"route_turn": 0.0},
       "The next connector of the route turns right."),
    _p("RouteStraight", COND, ENV, FLAG_K, le("route_turn", const=0.5, absolute=True), [],
       {"route_turn": 0.0}, {"route_turn": 1.0},
       "The next connector of the route goes straight."),
    _p("DrivableMarginSmall", COND, SAF, 2.0, le("drivable_margin", "margin"),
       [th("margin", 1.0, 0.2, 3.0, "m")],
       {"drivable_margin": 0.5}, {"drivable_margin": 3.0},
       "The footprint is within θ of the drivable-area edge (or outside it)."),
    _p("WrongWay", COND, SAF, 2.0, ge("heading_error", "heading", absolute=True),
       [th("heading", round(HALF_PI, 4), round(math.pi / 4, 4), round(3 * math.pi / 4, 4), "rad")],
       {"heading_error": 3.0}, {"heading_error": 0.1},
       "The ego heads against its lane: |heading error| at least θ (π/2)."),
    _p("OnPickupDropoff", COND, ENV, 0.5, ge("in_carpark", "dist", coef=-1.0),
       [th("dist", 5.0, 0.0, 9.0, "m")],  # in_carpark saturates at -10 m (REGION_CAP_M)
       {"in_carpark": -2.0}, {"in_carpark": -10.0},
       "Approximation (no pick-up/drop-off channel in the catalogue): the footprint is in or "
       "within θ of a carpark area, where nuPlan's pick-up/drop-off zones lie."),
    _p("NearRouteEnd", COND, EFF, 0.1, le("route_end_ahead", "dist"),
       [th("dist", 20.0, 5.0, 50.0, "m")],
       {"route_end_ahead": 5.0}, {"route_end_ahead": 80.0},
       "The end of the route is at most θ ahead."),
)


def _adjacent(name: str, channel: str, side: str, where: str) -> Predicate:
    return _p(name, COND, SAF, 0.2, le(channel, "gap"), [th("gap", 15.0, 5.0, 40.0, "m")],
              {channel: 5.0}, {channel: 50.0},
              f"A vehicle {where} in the {side} lane is at most θ away.")


def _can_change(name: str, side: str) -> Predicate:
    lane, front, rear = f"{side}_lane", f"{side}_front_gap", f"{side}_rear_gap"
    return _p(name, COND, EFF, 0.3, [flag(lane, weight=20.0), ge(front, "gap"), ge(rear, "gap")],
              [th("gap", 10.0, 3.0, 30.0, "m")],
              {lane: 1.0, front: 30.0, rear: 30.0}, {lane: 1.0, front: 30.0, rear: 2.0},
              f"A {side} lane exists and the gaps to the vehicles ahead and behind in it are both "
              "at least θ.")


_VEHICLES = (
    _p("LeadVehicle", COND, ENV, 0.1, le("lead_gap", "gap"), [th("gap", 50.0, 20.0, 90.0, "m")],
       {"lead_gap": 20.0}, {"lead_gap": 100.0},
       "A vehicle ahead in the ego's path is at most θ away."),
    _p("LeadClose", COND, SAF, 0.3, le("lead_gap", "gap"), [th("gap", 10.0, 3.0, 25.0, "m")],
       {"lead_gap": 4.0}, {"lead_gap": 30.0},
       "The lead vehicle is close: gap at most θ."),
    _p("LeadSlower", COND, EFF, 1.0, le("lead_rel_speed", "rel_speed", coef=-1.0),
       [th("rel_speed", 1.0, 0.2, 3.0, "m/s")],
       {"lead_rel_speed": -3.0}, {"lead_rel_speed": 0.0},
       "The lead vehicle is slower than the ego by at least θ (false with no lead)."),
    _p("LeadStopped", COND, EFF, 2.0,
       [le("lead_speed", "speed"), le("lead_gap", const=50.0, weight=0.1)],
       [th("speed", 0.5, 0.1, 2.0, "m/s")],
       {"lead_speed": 0.0, "lead_gap": 10.0}, {"lead_speed": 0.0, "lead_gap": 100.0},
       "A lead vehicle within 50 m moves at most θ (the gap term excludes 'no lead', where "
       "lead_speed reads as the ego speed)."),
    _p("LeadBraking", COND, SAF, 1.0, le("lead_accel", "decel", coef=-1.0),
       [th("decel", 1.0, 0.3, 4.0, "m/s^2")],
       {"lead_accel": -2.5}, {"lead_accel": 0.0},
       "The lead vehicle decelerates by at least θ."),
    _p("TrailingClose", COND, SAF, 0.3, le("trailing_gap", "gap"), [th("gap", 8.0, 3.0, 20.0, "m")],
       {"trailing_gap": 3.0}, {"trailing_gap": 30.0},
       "A vehicle behind in the ego lane is at most θ away."),
    _p("CutIn", COND, SAF, 0.1, le("cut_in", "dist"), [th("dist", 20.0, 5.0, 50.0, "m")],
       {"cut_in": 8.0}, {"cut_in": 100.0},
       "A vehicle moving into the ego corridor is at most θ ahead."),
    _p("CutInBehind", COND, SAF, 0.5, le("trailing_gap", "gap"), [th("gap", 4.0, 1.0, 10.0, "m")],
       {"trailing_gap": 1.5}, {"trailing_gap": 20.0},
       "Approximation (the catalogue's cut_in looks ahead only): a vehicle is very close behind "
       "in the ego lane (gap at most θ), as right after one merges in behind."),
    _adjacent("VehicleLeftFront", "left_front_gap", "left", "ahead"),
    _adjacent("VehicleLeftRear", "left_rear_gap", "left", "behind"),
    _adjacent("VehicleRightFront", "right_front_gap", "right", "ahead"),
    _adjacent("VehicleRightRear", "right_rear_gap", "right", "behind"),
    _can_change("CanChangeLaneLeft", "left"),
    _can_change("CanChangeLaneRight", "right"),
    _p("MultipleVehiclesNear", COND, ENV, 1.0, ge("vehicles_near", "count", const=-0.5),
       [th("count", 4.0, 2.0, 10.0, "vehicles")],
       {"vehicles_near": 5.0}, {"vehicles_near": 2.0},
       "At least θ vehicles are within 30 m (−0.5 so that an integer count equal to θ holds)."),
    _p("LongVehicleNear", COND, SAF, 0.1, le("long_vehicle_near", "dist"),
       [th("dist", 20.0, 5.0, 50.0, "m")],
       {"long_vehicle_near": 10.0}, {"long_vehicle_near": 100.0},
       "A vehicle longer than 8 m is at most θ from the footprint."),
    _p("HighSpeedVehicleNear", COND, SAF, 0.5, ge("fast_vehicle_speed", "speed"),
       [th("speed", 20.0, 10.0, 30.0, "m/s")],
       {"fast_vehicle_speed": 25.0}, {"fast_vehicle_speed": 10.0},
       "A vehicle within 30 m drives at least θ."),
    _p("OncomingVehicle", COND, SAF, 0.1, le("oncoming_vehicle", "dist"),
       [th("dist", 30.0, 10.0, 80.0, "m")],
       {"oncoming_vehicle": 15.0}, {"oncoming_vehicle": 100.0},
       "An oncoming vehicle ahead is at most θ away."),
    _p("CrossingVehicle", COND, SAF, 1.0, le("crossing_vehicle_time", "time"),
       [th("time", 4.0, 1.0, 8.0, "s")],
       {"crossing_vehicle_time": 2.0}, {"crossing_vehicle_time": 10.0},
       "A vehicle crossing the ego's path reaches it within θ."),
    _p("StalledTraffic", COND, EFF, 1.0,
       [le("lane_traffic_speed", "speed"), le("lead_gap", const=50.0, weight=0.1)],
       [th("speed", 1.0, 0.2, 3.0, "m/s")],
       {"lane_traffic_speed": 0.2, "lead_gap": 10.0},
       {"lane_traffic_speed": 10.0, "lead_gap": 10.0},
       "The vehicles ahead in the ego lane (within 50 m) move at most θ on average (the gap "
       "term excludes 'no vehicles', where the channel reads as the ego speed)."),
)

_VRU_AND_STATIC = (
    _p("PedestrianNear", COND, SAF, 0.3, le("dist_pedestrian", "dist"),
       [th("dist", 10.0, 2.0, 30.0, "m")],
       {"dist_pedestrian": 3.0}, {"dist_pedestrian": 40.0},
       "A pedestrian is at most θ from the footprint."),
    _p("BikeNear", COND, SAF, 0.3, le("dist_bicycle", "dist"), [th("dist", 10.0, 2.0, 30.0, "m")],
       {"dist_bicycle": 3.0}, {"dist_bicycle": 40.0},
       "A bicycle is at most θ from the footprint."),
    _p("VRUCrossing", COND, SAF, 0.1,
       [le("vru_on_crosswalk", "dist"), le("vru_in_path", "dist")],
       [th("dist", 20.0, 5.0, 50.0, "m")],
       {"vru_on_crosswalk": 10.0, "vru_in_path": 10.0},
       {"vru_on_crosswalk": 10.0, "vru_in_path": 100.0},
       "A VRU on a crosswalk and a VRU in the ego corridor ahead, both within θ: someone "
       "crossing in front of the ego."),
    _p("VRUInPath", COND, SAF, 0.1, le("vru_in_path", "dist"), [th("dist", 30.0, 5.0, 60.0, "m")],
       {"vru_in_path": 10.0}, {"vru_in_path": 100.0},
       "A pedestrian or bicycle in the ego corridor is at most θ ahead."),
    _p("MultipleVRUs", COND, SAF, 1.0, ge("vrus_near", "count", const=-0.5),
       [th("count", 3.0, 2.0, 10.0, "VRUs")],
       {"vrus_near": 4.0}, {"vrus_near": 1.0},
       "At least θ pedestrians and bicycles are within 20 m."),
    _p("VRUInCrosswalk", COND, SAF, 0.1, le("vru_on_crosswalk", "dist"),
       [th("dist", 30.0, 5.0, 60.0, "m")],
       {"vru_on_crosswalk": 10.0}, {"vru_on_crosswalk": 100.0},
       "A pedestrian on a crosswalk is at most θ from the footprint."),
    _p("StaticObstacleAhead", COND, SAF, 0.1, le("dist_static", "dist"),
       [th("dist", 30.0, 5.0, 60.0, "m")],
       {"dist_static": 10.0}, {"dist_static": 100.0},
       "Approximation (no 'ahead in any lane' channel for static objects): a static object is "
       "at most θ from the footprint."),
    _p("StaticObstacleInLane", COND, SAF, 0.1, le("static_in_path", "dist"),
       [th("dist", 30.0, 5.0, 60.0, "m")],
       {"static_in_path": 10.0}, {"static_in_path": 100.0},
       "A static object in the ego corridor is at most θ ahead."),
    _p("ConstructionZoneNear", COND, ENV, 0.1, le("dist_construction", "dist"),
       [th("dist", 20.0, 5.0, 50.0, "m")],
       {"dist_construction": 5.0}, {"dist_construction": 100.0},
       "A barrier or construction sign is at most θ from the footprint."),
    _p("TrafficConeNear", COND, ENV, 0.3, le("dist_cone", "dist"),
       [th("dist", 10.0, 2.0, 30.0, "m")],
       {"dist_cone": 3.0}, {"dist_cone": 50.0},
       "A traffic cone is at most θ from the footprint."),
)

_EGO_STATE = (
    _p("EgoStopped", COND, EFF, 3.0, le("speed", "speed"), [th("speed", 0.3, 0.1, 1.0, "m/s")],
       {"speed": 0.0}, {"speed": 2.0},
       "The ego is stopped: speed at most θ."),
    _p("EgoSlow", COND, EFF, 1.0, le("speed", "speed"), [th("speed", 3.0, 1.0, 6.0, "m/s")],
       {"speed": 1.0}, {"speed": 8.0},
       "The ego is slow: speed at most θ."),
    _p("EgoFast", COND, EFF, 0.5, ge("speed", "speed"), [th("speed", 12.0, 6.0, 25.0, "m/s")],
       {"speed": 16.0}, {"speed": 5.0},
       "The ego is fast: speed at least θ."),
    _p("EgoOverSpeed", COND, SAF, 1.0, ge("speed_over_limit", "tolerance"),
       [th("tolerance", 1.0, 0.0, 5.0, "m/s")],
       {"speed_over_limit": 3.0}, {"speed_over_limit": -2.0},
       "The ego exceeds the speed limit by at least θ."),
    _p("CanStop", COND, SAF, 0.2,
       any_of([ge("stop_line_ahead", "decel", stopping="speed")],
              [ge("stop_line_ahead", const=DIST_CAP_M - 1.0, weight=5.0)]),
       [th("decel", 3.0, 1.0, 6.0, "m/s^2")],
       {"stop_line_ahead": 50.0, "speed": 10.0}, {"stop_line_ahead": 10.0, "speed": 15.0},
       "The ego can stop before the next stop line braking at θ: distance ≥ v²/(2θ) (smooth, "
       "and = distance at v = 0); true when there is no stop line within 100 m."),
    _p("CanStart", COND, EFF, 0.5, [ge("lead_gap", "gap"), no_flag("light_red", weight=10.0)],
       [th("gap", 5.0, 2.0, 15.0, "m")],
       {"lead_gap": 20.0, "light_red": 0.0}, {"lead_gap": 20.0, "light_red": 1.0},
       "Nothing holds the ego: no lead vehicle within θ and the next light is not red."),
    _p("CanCruise", COND, EFF, 0.1, ge("lead_gap", "gap"), [th("gap", 30.0, 10.0, 80.0, "m")],
       {"lead_gap": 60.0}, {"lead_gap": 10.0},
       "No lead vehicle within θ: the ego may keep its speed."),
    _p("CanDecelerateNormal", COND, SAF, 0.2,
       ge("lead_gap", "decel", stopping="lead_rel_speed", stop_sign=-1.0),
       [th("decel", 2.0, 0.5, 4.0, "m/s^2")],
       {"lead_gap": 30.0, "lead_rel_speed": -5.0}, {"lead_gap": 5.0, "lead_rel_speed": -10.0},
       "Decelerating at θ is enough for the lead vehicle: gap ≥ closing speed²/(2θ)."),
)

CONDITIONS: tuple[Predicate, ...] = (
    *_TRAFFIC_CONTROL, *_ROAD_AND_ROUTE, *_VEHICLES, *_VRU_AND_STATIC, *_EGO_STATE
)
CATALOGUE: tuple[Predicate, ...] = ACTIONS + CONDITIONS  # actions first, then conditions
NAMES: tuple[str, ...] = tuple(p.name for p in CATALOGUE)
ACTION_NAMES: tuple[str, ...] = tuple(p.name for p in ACTIONS)
CONDITION_NAMES: tuple[str, ...] = tuple(p.name for p in CONDITIONS)
_BY_NAME: dict[str, Predicate] = {p.name: p for p in CATALOGUE}
assert len(_BY_NAME) == len(CATALOGUE), "duplicate predicate names"


def get(name: str) -> Predicate:
    """The predicate called `name` (UnknownPredicateError with close matches otherwise)."""
    return select([name])[0]


def select(names: Iterable[str]) -> tuple[Predicate, ...]:
    """The predicates called `names`, in that order; all unknown names are reported at once."""
    names = list(names)
    unknown = [n for n in names if n not in _BY_NAME]
    if unknown:
        hints = {n: difflib.get_close_matches(n, NAMES, n=2) for n in unknown}
        hint = "; ".join(f"{n!r}: did you mean {h}?" for n, h in hints.items() if h)
        raise UnknownPredicateError(
            f"unknown predicate(s) {unknown}" + (f" ({hint})" if hint else "")
            + f"; the catalogue (features/predicates/library.py) defines {len(NAMES)}: "
            + ", ".join(NAMES)
        )
    return tuple(_BY_NAME[n] for n in names)


def manifest_entries() -> list[dict[str, Any]]:
    """The catalogue as JSON-ready records, in catalogue order (actions first)."""
    return [p.manifest_entry() for p in CATALOGUE]


def predicate_names(cfg_predicates: PredicatesConfig, scenario_type: str) -> list[str]:
    """All 21 actions + the conditions params.yaml selects for `scenario_type`, in catalogue
    order. ``scenario_type="all"`` gives the "all types" model's set (``all_types``)."""
    if scenario_type == "all":
        chosen = cfg_predicates.all_types
        conditions = CONDITION_NAMES if chosen == "all" else chosen
    else:
        if scenario_type not in cfg_predicates.conditions:
            raise KeyError(
                f"params.yaml predicates.conditions has no entry for scenario type "
                f"{scenario_type!r}; it lists {sorted(cfg_predicates.conditions)}"
            )
        conditions = cfg_predicates.conditions[scenario_type]
    chosen_preds = select(conditions)
    bad = [p.name for p in chosen_preds if p.kind != "condition"]
    if bad:
        raise UnknownPredicateError(f"predicates.conditions.{scenario_type}: {bad} are actions")
    wanted = {p.name for p in chosen_preds}
    return [*ACTION_NAMES, *(n for n in CONDITION_NAMES if n in wanted)]

