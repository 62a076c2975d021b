"""Microscopic traffic on a synthetic road network, at the 20 Hz frame clock of nuPlan.

Vehicles and bicycles follow lanes with the Intelligent Driver Model (IDM), change lanes with a
MOBIL-like rule (mandatory for turn lanes and closed lanes, discretionary to pass slow leaders),
obey traffic lights (with the yellow dilemma-zone rule) and all-way stops (full stop, first come
first served), yield to crossing conflicts inside intersections and to pedestrians on
crosswalks, slow down for curves, and keep space in the exit lane before entering an
intersection. Pedestrians walk along kerbs and cross on crosswalks with the walk phase.
Static objects (cones, barriers, construction signs, generic objects) close lanes or stand on
shoulders; parked cars fill the carpark.

The ego is one of the vehicles, driven by an "expert": per-log human-like parameters
(comfortable acceleration ~U(1.0, 1.3) m/s², headway ~U(1.2, 2.0) s, …), a jerk limit, and a
route through the town. Its reference point is the rear axle (nuPlan's ego_pose); other
agents' reference point is their box centre (nuPlan's lidar_box).

A "director" keeps traffic, pedestrians, bicycles and obstacles around the ego so that a short
log contains many situations; it only spawns agents out of the ego's immediate view.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import LineString

from etl.synth.network import Lane, RoadNetwork, offset, resample

DT = 0.05  # s, 20 Hz
RECORD_RADIUS_M = 80.0  # agents recorded around the ego (perception range)
EGO_LENGTH, EGO_WIDTH, EGO_HEIGHT = 5.176, 2.297, 1.777
EGO_FRONT, EGO_REAR = 4.049, 1.127  # rear axle → front / back bumper


@dataclass(frozen=True)
class DriverParams:
    """IDM / MOBIL parameters of one driver."""

    speed_factor: float  # desired speed / speed limit
    a_max: float  # m/s², comfortable acceleration
    b_comf: float  # m/s², comfortable deceleration
    headway_s: float
    s0_m: float  # standstill gap
    a_lat_max: float  # m/s², curve speed
    politeness: float
    lc_duration_s: float
    jerk_max: float  # m/s³ (inf = unlimited)
    stop_wait_s: float  # full stop at a stop sign before going


def sample_driver(rng: np.random.Generator, *, expert: bool = False) -> DriverParams:
    if expert:  # the demonstrator: obeys rules, keeps gaps, comfortable, human variation
        return DriverParams(
            float(rng.uniform(0.88, 0.98)),
            float(rng.uniform(1.0, 1.3)),
            float(rng.uniform(1.6, 2.2)),
            float(rng.uniform(1.2, 2.0)),
            float(rng.uniform(2.0, 3.0)),
            float(rng.uniform(1.8, 2.4)),
            0.5,
            float(rng.uniform(4.0, 5.5)),
            float(rng.uniform(1.5, 2.5)),
            float(rng.uniform(1.0, 2.0)),
        )
    return DriverParams(
        float(rng.uniform(0.8, 1.12)),
        float(rng.uniform(1.0, 2.2)),
        float(rng.uniform(1.5, 2.8)),
        float(rng.uniform(0.9, 2.0)),
        float(rng.uniform(1.5, 3.0)),
        float(rng.uniform(2.0, 3.2)),
        float(rng.uniform(0.1, 0.6)),
        float(rng.uniform(3.0, 5.0)),
        math.inf,
        float(rng.uniform(0.5, 1.5)),
    )


@dataclass
class Vehicle:
    """A lane-bound agent: car, truck, bus, bicycle, or the ego."""

    uid: int
    category: str  # "vehicle" | "bicycle"
    length: float
    width: float
    height: float
    driver: DriverParams
    lane: int
    s: float
    v: float
    a: float = 0.0
    is_ego: bool = False
    plan: deque = field(default_factory=deque)  # lane-group-connector fids to take, in order
    d0: float = 0.0  # lateral offset at the start of a lane change (decays to 0)
    lc_t: float = -1.0  # time since the lane change started (<0: none)
    lc_from: int = -1
    lc_cool: float = 0.0  # s until the next lane-change decision
    lateral_bias: float = 0.0  # bicycles ride near the right edge
    stopped_for: float = 0.0  # s standing at a stop line (all-way stop)
    arrival: float = math.inf  # time it arrived at the stop line
    committed: int = -1  # connector it is cleared to enter
    parked: bool = False
    alive: bool = True

    @property
    def front(self) -> float:  # from the reference point to the front bumper
        return EGO_FRONT if self.is_ego else self.length / 2

    @property
    def rear(self) -> float:
        return EGO_REAR if self.is_ego else self.length / 2

    def lateral(self) -> float:
        if self.lc_t < 0:
            return self.lateral_bias
        u = min(self.lc_t / self.driver.lc_duration_s, 1.0)
        return self.d0 * (1 - (10 * u**3 - 15 * u**4 + 6 * u**5)) + self.lateral_bias


@dataclass
class Pedestrian:
    uid: int
    path: np.ndarray  # [K, 2]
    s_path: np.ndarray  # [K] cumulative
    v_pref: float
    cross: tuple[float, float]  # s-interval of the path on the crosswalk
    crosswalk: int
    s: float = 0.0
    v: float = 0.0
    alive: bool = True
    width: float = 0.6
    length: float = 0.6
    height: float = 1.75

    def xy(self) -> np.ndarray:
        return np.array(
            [
                np.interp(self.s, self.s_path, self.path[:, 0]),
                np.interp(self.s, self.s_path, self.path[:, 1]),
            ]
        )

    def heading(self) -> float:
        i = min(int(np.searchsorted(self.s_path, self.s)), len(self.path) - 1)
        j = max(i - 1, 0) if i > 0 else 1
        d = self.path[max(i, j)] - self.path[min(i, j)]
        return math.atan2(d[1], d[0])

    @property
    def crossing(self) -> bool:
        return self.cross[0] - 0.3 <= self.s <= self.cross[1]


@dataclass
class Static:
    uid: int
    category: str
    x: float
    y: float
    heading: float
    length: float
    width: float
    height: float
    lane: int = -1  # blocks this lane at s (lane closures)
    s: float = 0.0


@dataclass
class Frame:
    """What the sensors record at one 20 Hz frame."""

    t: float
    ego: np.ndarray  # [x, y, heading, v, a]  (rear axle)
    agents: list[tuple[int, str, float, float, float, float, float, float, float, float]]
    # (uid, category, x, y, heading, vx, vy, length, width, height)
    lights: list[tuple[int, str]]  # (connector fid, status)
    ego_lane: int
    ego_lateral: float
    ego_s: float  # arc length along ego_lane
    lead_uid: int  # vehicle the ego follows (-1: none within 250 m)
    lead_gap: float  # bumper to bumper, m
    lead_v: float
    stop_reason: (
        str  # what the ego must stop for ahead: "", "light", "stop_sign", "pedestrian", "yield"
    )
    stop_gap: float  # m from the front bumper to where it must stop for that reason
    next_connector: int  # the connector the ego takes next (-1 if none in view)


@dataclass
class SimResult:
    frames: list[Frame]
    ego_lanes: np.ndarray  # [F] lane/connector fid
    ego_route_groups: list[int]  # lane groups and connector groups traversed, in order
    params: DriverParams


class TrafficLights:
    """Two-phase fixed-time plans per signalised intersection (green, yellow 3 s, all-red)."""

    YELLOW_S, ALL_RED_S = 3.0, 1.5

    def __init__(self, net: RoadNetwork, rng: np.random.Generator) -> None:
        self.net = net
        self.plans = {}
        for f, isec in net.intersections.items():
            if isec.signalised:
                g0, g1 = rng.uniform(14, 26), rng.uniform(12, 24)
                self.plans[f] = (g0, g1, rng.uniform(0, g0 + g1 + 9))

    def _phase_state(self, isec: int, phase: int, t: float) -> tuple[str, float]:
        """(status, seconds until it changes) of ``phase`` at time ``t``."""
        g0, g1, off = self.plans[isec]
        y, r = self.YELLOW_S, self.ALL_RED_S
        cycle = g0 + g1 + 2 * (y + r)
        u = (t + off) % cycle
        start = 0.0 if phase == 0 else g0 + y + r  # phase start within the cycle
        g = g0 if phase == 0 else g1
        w = (u - start) % cycle  # time since this phase's green began
        if w < g:
            return "green", g - w
        if w < g + y:
            return "yellow", g + y - w
        return "red", cycle - w

    WALK_S = 8.0  # pedestrians may start crossing in the first seconds of the parallel green

    def may_walk(self, connector: Lane, t: float, crossing_s: float) -> bool:
        """Walk signal for a crosswalk over the road of ``connector``'s approach: the first
        WALK_S of the other phase's green, if the crossing can be finished within that green."""
        isec = connector.intersection_fid
        group = self.net.lanes[connector.exit_lane_fid].lane_group_fid
        other = 1 - self.net.intersections[isec].approaches[group]
        status, left = self._phase_state(isec, other, t)
        g = self.plans[isec][other]
        return status == "green" and g - left < self.WALK_S and left > crossing_s

    def status(self, connector: Lane, t: float) -> tuple[str, float]:
        isec = connector.intersection_fid
        if isec not in self.plans:
            return "none", math.inf
        group = self.net.lanes[connector.exit_lane_fid].lane_group_fid
        return self._phase_state(isec, self.net.intersections[isec].approaches[group], t)


class Simulation:
    """One log's worth of traffic around an ego vehicle."""

    def __init__(
        self,
        net: RoadNetwork,
        rng: np.random.Generator,
        *,
        n_vehicles: int = 28,
        n_pedestrians: int = 14,
        n_bicycles: int = 3,
    ) -> None:
        self.net = net
        self.rng = rng
        self.t = 0.0
        self.lights = TrafficLights(net, rng)
        self.lanes = net.lanes
        self.fids = sorted(net.lanes)
        self.lane_idx = {f: i for i, f in enumerate(self.fids)}
        self.targets = (n_vehicles, n_pedestrians, n_bicycles)
        self._uid = 0
        self.vehicles: list[Vehicle] = []
        self.peds: list[Pedestrian] = []
        self.statics: list[Static] = []
        self._conflicts = self._connector_conflicts()
        self._group_connectors: dict[int, list[int]] = {}
        for ln in net.lanes.values():
            if not ln.is_connector:
                for c in ln.successors:
                    cg = net.lanes[c].lane_group_fid
                    if cg not in self._group_connectors.setdefault(ln.lane_group_fid, []):
                        self._group_connectors[ln.lane_group_fid].append(cg)
        self._crosswalk_guard = self._crosswalk_guards()
        self.ego = self._spawn_ego()
        self.ego_lanes: list[int] = []
        self.ego_info: tuple = (-1, math.inf, 0.0, "", math.inf, -1)
        self.ego_route: list[int] = []
        self._place_parked_cars()
        self._place_obstacles()

    # ---------------------------------------------------------------------------- set-up

    def _next_uid(self) -> int:
        self._uid += 1
        return self._uid

    def _connector_conflicts(self) -> dict[int, set[int]]:
        """Connectors whose swept paths cross or merge (not those in sequence)."""
        conns = [ln for ln in self.lanes.values() if ln.is_connector]
        polys = [
            shapely.buffer(
                LineString(c.centre[2:-2] if len(c.centre) > 6 else c.centre), c.width_m / 2 - 0.3
            )
            for c in conns
        ]
        tree = shapely.STRtree(polys)
        out: dict[int, set[int]] = {c.fid: set() for c in conns}
        a_idx, b_idx = tree.query(polys, predicate="intersects")
        for i, j in zip(a_idx, b_idx, strict=True):
            ci, cj = conns[i], conns[j]
            if (
                i != j
                and ci.intersection_fid == cj.intersection_fid
                and ci.exit_lane_fid != cj.exit_lane_fid
            ):
                out[ci.fid].add(cj.fid)
        for ci in conns:  # merges into the same exit lane always conflict
            for cj in conns:
                if ci.fid != cj.fid and ci.entry_lane_fid == cj.entry_lane_fid:
                    out[ci.fid].add(cj.fid)
        return out

    def _random_lane(self, *, min_len: float = 60.0) -> Lane:
        lanes = [ln for ln in self.lanes.values() if not ln.is_connector and ln.length_m > min_len]
        return lanes[int(self.rng.integers(len(lanes)))]

    def _spawn_ego(self) -> Vehicle:
        lane = self._random_lane(min_len=120.0)
        drv = sample_driver(self.rng, expert=True)
        v = lane.speed_limit_mps * drv.speed_factor * float(self.rng.uniform(0.0, 0.8))
        ego = Vehicle(
            0,
            "vehicle",
            EGO_LENGTH,
            EGO_WIDTH,
            EGO_HEIGHT,
            drv,
            lane.fid,
            float(self.rng.uniform(10, 40)),
            v,
            is_ego=True,
        )
        self.vehicles.append(ego)
        return ego

    def _place_parked_cars(self) -> None:
        spots = self.net.parking_spots
        if len(spots) == 0:
            return
        take = self.rng.random(len(spots)) < 0.6
        for x, y, h in spots[take]:
            self.statics.append(
                Static(
                    self._next_uid(),
                    "vehicle",
                    x,
                    y,
                    h,
                    float(self.rng.uniform(4.3, 5.1)),
                    1.9,
                    1.6,
                )
            )

    def _place_obstacles(self) -> None:
        """Lane closures with cones + barrier + construction sign on multi-lane roads, and
        objects on shoulders and at lane edges elsewhere."""
        groups = [g for g, ls in self.net.lane_groups.items() if len(ls) >= 2]
        self.rng.shuffle(groups)
        for g in groups[: max(2, len(groups) // 5)]:
            lane = self.lanes[self.net.lane_groups[g][-1]]  # rightmost lane closed
            if lane.length_m < 90:
                continue
            s0 = float(self.rng.uniform(35, lane.length_m - 50))
            length = float(self.rng.uniform(15, 30))
            kinds = ["czone_sign"] + ["traffic_cone"] * int(length // 4) + ["barrier"]
            for k, cat in enumerate(kinds):
                s = s0 + k * length / len(kinds)
                x, y, h = self._pose_on(lane, s, 0.6 if cat == "traffic_cone" else 0.0)
                dims = {
                    "traffic_cone": (0.4, 0.4, 0.7),
                    "barrier": (0.5, 2.5, 1.0),
                    "czone_sign": (0.6, 0.8, 1.5),
                }[cat]
                self.statics.append(
                    Static(
                        self._next_uid(),
                        cat,
                        x,
                        y,
                        h + (math.pi / 2 if cat == "barrier" else 0.0),
                        *dims,
                        lane=lane.fid,
                        s=s,
                    )
                )
        for poly in self.net.shoulders:  # objects standing on shoulders (drivable aprons)
            pts = shapely.get_coordinates(poly.centroid)
            cat = str(self.rng.choice(["traffic_cone", "barrier", "generic_object", "czone_sign"]))
            self.statics.append(
                Static(
                    self._next_uid(),
                    cat,
                    pts[0, 0],
                    pts[0, 1],
                    float(self.rng.uniform(-math.pi, math.pi)),
                    0.8,
                    0.8,
                    1.0,
                )
            )

    def _pose_on(self, lane: Lane, s: float, d: float = 0.0) -> tuple[float, float, float]:
        x = np.interp(s, lane.s, lane.centre[:, 0])
        y = np.interp(s, lane.s, lane.centre[:, 1])
        h = _interp_angle(s, lane.s, lane.heading)
        return x - d * math.sin(h), y + d * math.cos(h), h

    # ---------------------------------------------------------------------------- routing

    def _extend_plan(self, veh: Vehicle) -> None:
        """Keep at least 3 intersection decisions planned (random turns)."""
        group = self._group_after(veh)
        while len(veh.plan) < 3:
            options = self._group_connectors.get(group, [])
            if not options:
                return
            cg = options[int(self.rng.integers(len(options)))]
            veh.plan.append(cg)
            group = self.net.lane_group_connectors[cg][1]

    def _group_after(self, veh: Vehicle) -> int:
        if veh.plan:
            return self.net.lane_group_connectors[veh.plan[-1]][1]
        lane = self.lanes[veh.lane]
        return (
            self.lanes[lane.entry_lane_fid].lane_group_fid
            if lane.is_connector
            else lane.lane_group_fid
        )

    def _connector_from(self, lane_fid: int, cg: int) -> int:
        for c in self.lanes[lane_fid].successors:
            if self.lanes[c].lane_group_fid == cg:
                return c
        return -1

    def _next_connector(self, lane_fid: int, cg: int) -> int:
        """The connector taken from ``lane_fid`` for the planned group (else its first one)."""
        c = self._connector_from(lane_fid, cg)
        succ = self.lanes[lane_fid].successors
        return c if c >= 0 else (succ[0] if succ else -1)

    def _target_lanes(self, veh: Vehicle) -> list[int]:
        lane = self.lanes[veh.lane]
        if lane.is_connector or not veh.plan:
            return [veh.lane]
        cg = veh.plan[0]
        return [
            f for f in self.net.lane_groups[lane.lane_group_fid] if self._connector_from(f, cg) >= 0
        ]

    def _lookahead(self, veh: Vehicle, horizon: float = 140.0) -> list[tuple[int, float]]:
        """[(lane fid, offset of its start from the vehicle's reference point)] ahead."""
        out = [(veh.lane, -veh.s)]
        lane = self.lanes[veh.lane]
        off = lane.length_m - veh.s
        plan = list(veh.plan)
        cur = lane
        while off < horizon:
            if cur.is_connector:
                nxt = cur.entry_lane_fid
            else:
                nxt = self._next_connector(cur.fid, plan.pop(0) if plan else -1)
                if nxt < 0:
                    break
            out.append((nxt, off))
            cur = self.lanes[nxt]
            off += cur.length_m
        return out

    # ---------------------------------------------------------------------------- spawning

    def _director(self) -> None:
        """Keep traffic, pedestrians and bicycles around the ego; remove far agents."""
        ex, ey, _ = self._pose_on(self.lanes[self.ego.lane], self.ego.s)
        ego_xy = np.array([ex, ey])
        for veh in self.vehicles:
            if not veh.is_ego:
                x, y, _ = self._pose_on(self.lanes[veh.lane], veh.s)
                if math.hypot(x - ex, y - ey) > 260:
                    veh.alive = False
        for p in self.peds:
            if np.hypot(*(p.xy() - ego_xy)) > 200:
                p.alive = False
        self.vehicles = [v for v in self.vehicles if v.alive]
        self.peds = [p for p in self.peds if p.alive]
        n_veh, n_ped, n_bike = self.targets
        cars = sum(v.category == "vehicle" and not v.is_ego for v in self.vehicles)
        bikes = sum(v.category == "bicycle" for v in self.vehicles)
        for _ in range(2):
            if cars < n_veh:
                cars += self._spawn_vehicle(ego_xy, "vehicle")
            if bikes < n_bike:
                bikes += self._spawn_vehicle(ego_xy, "bicycle")
        if len(self.peds) < n_ped and self.rng.random() < 0.5:
            self._spawn_pedestrian(ego_xy)

    def _spawn_vehicle(self, ego_xy: np.ndarray, category: str) -> bool:
        """Spawn on a lane 50–220 m from the ego, out of its way, with a free gap."""
        lane = self._random_lane(min_len=40.0)
        s = float(self.rng.uniform(5, lane.length_m - 5))
        x, y, _ = self._pose_on(lane, s)
        dist = math.hypot(x - ego_xy[0], y - ego_xy[1])
        near_route = lane.lane_group_fid in self._ego_groups_ahead()
        lo = 45.0 if near_route else 60.0
        if not lo < dist < 220.0:
            return False
        if category == "bicycle":
            lane = self.lanes[self.net.lane_groups[lane.lane_group_fid][-1]]
        for o in self.vehicles:
            if o.lane == lane.fid and abs(o.s - s) < 18:
                return False
        for st in self.statics:
            if st.lane == lane.fid and abs(st.s - s) < 20:
                return False
        if category == "bicycle":
            drv = DriverParams(
                float(self.rng.uniform(4.0, 6.5)) / lane.speed_limit_mps,
                1.0,
                1.5,
                1.0,
                1.5,
                2.0,
                0.0,
                3.0,
                math.inf,
                1.0,
            )
            veh = Vehicle(
                self._next_uid(),
                "bicycle",
                1.8,
                0.7,
                1.7,
                drv,
                lane.fid,
                s,
                4.0,
                lateral_bias=-(lane.width_m / 2 - 0.8),
            )
        else:
            long = self.rng.random() < 0.1
            length = float(self.rng.uniform(9, 12.5)) if long else float(self.rng.uniform(4.2, 5.3))
            width = 2.55 if long else float(self.rng.uniform(1.8, 2.05))
            drv = sample_driver(self.rng)
            veh = Vehicle(
                self._next_uid(),
                "vehicle",
                length,
                width,
                3.2 if long else 1.6,
                drv,
                lane.fid,
                s,
                lane.speed_limit_mps * drv.speed_factor * 0.7,
            )
        self.vehicles.append(veh)
        self._extend_plan(veh)
        return True

    def _ego_groups_ahead(self) -> set[int]:
        return {self.lanes[f].lane_group_fid for f, _ in self._lookahead(self.ego, 300.0)}

    def _spawn_pedestrian(self, ego_xy: np.ndarray) -> None:
        """A pedestrian walks along a kerb to a crosswalk, crosses, and walks on.

        Crosswalks at the ego's next intersections are preferred (so crossings happen in
        view), but any crosswalk 20–150 m away may be used.
        """
        ahead = [f for f, off in self._lookahead(self.ego, 160.0) if self.lanes[f].crosswalks]
        cands = [cw for f in ahead for _, _, cw in self.lanes[f].crosswalks]
        if not cands or self.rng.random() < 0.5:
            cands = list(self.net.crosswalks)
        cw = self.net.crosswalks[cands[int(self.rng.integers(len(cands)))]]
        if sum(p.crosswalk == cw.fid for p in self.peds) >= 2:
            return  # a few pedestrians per crosswalk at a time
        side = 1 if self.rng.random() < 0.5 else -1
        kerb = self.net.walk_paths[(cw.road, side)]
        other = self.net.walk_paths[(cw.road, -side)]
        a = cw.axis[0] if side == 1 else cw.axis[1]
        b = cw.axis[1] if side == 1 else cw.axis[0]
        k0, k1 = float(self.rng.uniform(15, 45)), float(self.rng.uniform(15, 45))
        if cw.at_start:  # walk from further along the road towards its start
            before = _slice_by_length(kerb, 0.0, k0)[::-1]
            after = _slice_by_length(other, 0.0, k1)
        else:
            before = _slice_by_length(kerb[::-1], 0.0, k0)[::-1]
            after = _slice_by_length(other[::-1], 0.0, k1)
        path = resample(np.vstack([before, a, b, after]), 0.5)
        if np.hypot(*(path[0] - ego_xy)) < 25.0:
            return  # do not pop up next to the ego
        s_path = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
        ia = int(np.argmin(np.hypot(*(path - a).T)))
        ib = int(np.argmin(np.hypot(*(path - b).T)))
        self.peds.append(
            Pedestrian(
                self._next_uid(),
                path,
                s_path,
                float(self.rng.uniform(1.1, 1.6)),
                (float(s_path[ia]), float(s_path[ib])),
                cw.fid,
            )
        )

    # ---------------------------------------------------------------------------- dynamics

    def _idm(self, veh: Vehicle, v0: float, gap: float, v_lead: float) -> float:
        d = veh.driver
        v = veh.v
        s_star = d.s0_m + max(
            0.0, v * d.headway_s + v * (v - v_lead) / (2 * math.sqrt(d.a_max * d.b_comf))
        )
        free = 1 - (v / max(v0, 0.1)) ** 4
        inter = (s_star / max(gap, 0.1)) ** 2 if gap < 250 else 0.0
        return d.a_max * (free - inter)

    def _curve_speed(self, veh: Vehicle, ahead: list[tuple[int, float]]) -> float:
        """Highest speed from which the driver can slow comfortably for the curves ahead."""
        best = math.inf
        for f, off in ahead:
            lane = self.lanes[f]
            k = lane.curvature
            dist = off + lane.s
            m = (dist > -2) & (dist < 80)
            if not m.any():
                continue
            v_curve = np.sqrt(veh.driver.a_lat_max / np.maximum(k[m], 1e-4))
            v_ok = np.sqrt(v_curve**2 + 2 * veh.driver.b_comf * 0.7 * np.maximum(dist[m], 0.0))
            best = min(best, float(v_ok.min()))
        return best

    def _occupancy(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Entries (agent id, lane index, rear s, front s, speed) for all lane-bound things."""
        rows = []
        for i, veh in enumerate(self.vehicles):
            rows.append((i, self.lane_idx[veh.lane], veh.s - veh.rear, veh.s + veh.front, veh.v))
            if veh.lc_t >= 0 and veh.lc_from >= 0 and abs(veh.lateral()) > 0.8:
                s2 = self._project(self.lanes[veh.lc_from], self._xy(veh))
                rows.append((i, self.lane_idx[veh.lc_from], s2 - veh.rear, s2 + veh.front, veh.v))
        for st in self.statics:
            if st.lane >= 0:
                rows.append((-1 - st.uid, self.lane_idx[st.lane], st.s - 1.0, st.s + 1.0, 0.0))
        arr = np.array(rows, dtype=float).reshape(-1, 5)
        return arr[:, 0].astype(int), arr[:, 1].astype(int), arr[:, 2], arr[:, 3], arr[:, 4]

    def _xy(self, veh: Vehicle) -> np.ndarray:
        x, y, _ = self._pose_on(self.lanes[veh.lane], veh.s, veh.lateral())
        return np.array([x, y])

    def _project(self, lane: Lane, xy: np.ndarray) -> float:
        """Arc length of the point of ``lane``'s centre line nearest to ``xy``."""
        i = int(np.argmin(np.hypot(*(lane.centre - xy).T)))
        best, best_d = float(lane.s[i]), math.inf
        for j in (i - 1, i):  # the two segments around the nearest vertex
            if j < 0 or j + 1 >= len(lane.centre):
                continue
            p, q = lane.centre[j], lane.centre[j + 1]
            seg = q - p
            u = float(np.clip((xy - p) @ seg / max(seg @ seg, 1e-12), 0.0, 1.0))
            d = float(np.hypot(*(p + u * seg - xy)))
            if d < best_d:
                best, best_d = float(lane.s[j] + u * (lane.s[j + 1] - lane.s[j])), d
        return best

    def step(self) -> None:
        if int(round(self.t / DT)) % 10 == 0:
            self._director()
        for veh in self.vehicles:
            self._extend_plan(veh)
        owner, e_lane, e_rear, e_front, e_v = self._occupancy()
        ahead = [self._lookahead(v) for v in self.vehicles]
        n_l = len(self.fids)
        offsets = np.full((len(self.vehicles), n_l), np.inf)
        for i, path in enumerate(ahead):
            for f, off in path:
                offsets[i, self.lane_idx[f]] = min(offsets[i, self.lane_idx[f]], off)
            veh = self.vehicles[i]
            if veh.lc_from >= 0 and abs(veh.lateral()) > 0.5:  # still partly in the old lane
                s_from = self._project(self.lanes[veh.lc_from], self._xy(veh))
                offsets[i, self.lane_idx[veh.lc_from]] = -s_from
        gaps = offsets[:, e_lane] + e_rear[None, :]  # [V, E] rear of thing ahead − reference
        front = np.array([v.front for v in self.vehicles])
        gaps = gaps - front[:, None]
        gaps[owner[None, :] == np.arange(len(self.vehicles))[:, None]] = np.inf
        ends_behind = offsets[:, e_lane] + e_front[None, :] <= 0.0  # entirely behind us
        gaps[ends_behind] = np.inf
        lead_e = np.argmin(gaps, axis=1) if gaps.shape[1] else np.zeros(len(self.vehicles), int)
        occupied = self._occupied_connectors()
        accels = []
        for i, veh in enumerate(self.vehicles):
            gap = float(gaps[i, lead_e[i]]) if gaps.shape[1] else math.inf
            v_lead = float(e_v[lead_e[i]]) if gaps.shape[1] else 0.0
            lane = self.lanes[veh.lane]
            v0 = lane.speed_limit_mps * veh.driver.speed_factor
            if veh.category == "vehicle":
                v0 = min(v0, self._curve_speed(veh, ahead[i]))
            stop_gap, reason = self._stop_gap(veh, ahead[i], occupied)
            if veh.is_ego:
                lead = int(owner[lead_e[i]]) if gaps.shape[1] and math.isfinite(gap) else -1
                self.ego_info = (
                    self.vehicles[lead].uid if lead >= 0 else (-1 if lead == -1 else -lead - 1),
                    gap,
                    v_lead,
                    reason,
                    stop_gap,
                    veh.lane
                    if lane.is_connector
                    else (ahead[i][1][0] if len(ahead[i]) > 1 else -1),
                )
            a = self._idm(veh, v0, max(gap, 0.0), v_lead)
            if gap < 0.3:
                a = min(a, -veh.v / DT)
            if math.isfinite(stop_gap):
                a = min(a, self._stop_accel(veh, stop_gap))
            if math.isfinite(veh.driver.jerk_max) and a > -veh.driver.b_comf * 1.2:
                da = veh.driver.jerk_max * DT
                a = float(np.clip(a, veh.a - da, veh.a + da))
            accels.append(max(a, -8.0))
        for veh, a in zip(self.vehicles, accels, strict=True):
            self._advance(veh, a)
        self._lane_changes()
        self._walk()
        self.t += DT

    def _stop_accel(self, veh: Vehicle, gap: float) -> float:
        """Stop at a fixed point the way drivers do: coast, then brake at a roughly constant,
        comfortable rate (IDM alone brakes far too early and too long for a standing target)."""
        room = max(gap - 0.5, 0.05)
        b_req = veh.v**2 / (2 * room)
        if b_req < 0.6 * veh.driver.b_comf and room > veh.driver.s0_m:
            return math.inf  # not yet: keep driving
        return -min(b_req, 8.0) if veh.v > 0.05 else -veh.v / DT

    def _occupied_connectors(self) -> dict[int, list[Vehicle]]:
        out: dict[int, list[Vehicle]] = {}
        for veh in self.vehicles:
            if self.lanes[veh.lane].is_connector:
                out.setdefault(veh.lane, []).append(veh)
            if veh.committed >= 0 and veh.committed != veh.lane:
                out.setdefault(veh.committed, []).append(veh)
        return out

    def _stop_gap(
        self, veh: Vehicle, ahead: list[tuple[int, float]], occupied: dict[int, list[Vehicle]]
    ) -> tuple[float, str]:
        """Distance from the front bumper to the nearest place the driver must stop at, and why."""
        gap, reason = math.inf, ""
        # 1. intersection entry: stop line of the current lane when not cleared to go
        lane = self.lanes[veh.lane]
        if not lane.is_connector and len(ahead) > 1 and lane.stop_line_fid >= 0:
            conn = self.lanes[ahead[1][0]]
            to_line = lane.length_m - 5.5 - (veh.s + veh.front)
            if veh.committed != conn.fid and to_line > -1.0:
                decision = self._entry_decision(veh, conn, to_line, occupied)
                if decision == "stop":
                    gap = to_line
                    isec = self.net.intersections[conn.intersection_fid]
                    reason = self._why_stop(veh, conn, isec)
                elif decision == "go" and to_line < max(3.0, veh.v**2 / (2 * veh.driver.b_comf)):
                    veh.committed = conn.fid  # past the point of comfortable stopping
                    occupied.setdefault(conn.fid, []).append(veh)  # others see it this step
                    veh.stopped_for, veh.arrival = 0.0, math.inf
        # 2. pedestrians on crosswalks along the path
        for f, off in ahead[:3]:
            for s0, _s1, cw in self.lanes[f].crosswalks:
                d = off + s0 - veh.front - 1.0
                if d < -veh.front or d > 40:
                    continue
                if self._ped_conflict(cw, f, s0) and d > -0.5 and d < gap:
                    gap, reason = d, "pedestrian"
        return gap, reason

    def _why_stop(self, veh: Vehicle, conn: Lane, isec) -> str:
        if isec.signalised and self.lights.status(conn, self.t)[0] != "green":
            return "light"
        if not isec.signalised and veh.stopped_for < veh.driver.stop_wait_s:
            return "stop_sign"
        exit_lane = conn.entry_lane_fid
        if any(
            s0 < 10.0 and self._ped_conflict(cw, exit_lane, s0, horizon=True)
            for s0, _s1, cw in self.lanes[exit_lane].crosswalks
        ):
            return "pedestrian"
        return "yield"

    def _entry_decision(
        self, veh: Vehicle, conn: Lane, to_line: float, occupied: dict[int, list[Vehicle]]
    ) -> str:
        """ "go", "stop" (at the stop line) or "later" (too far to decide)."""
        if self._may_enter(veh, conn, to_line, occupied):
            return "go"
        return "stop" if to_line < 40.0 + veh.v**2 / veh.driver.b_comf else "later"

    def _may_enter(
        self, veh: Vehicle, conn: Lane, to_line: float, occupied: dict[int, list[Vehicle]]
    ) -> bool:
        isec = self.net.intersections[conn.intersection_fid]
        if isec.signalised:
            status, left = self.lights.status(conn, self.t)
            if status == "red":
                return False
            waiting_left = conn.turn == "LEFT" and to_line < 3.0 and veh.v < 0.5
            if status == "yellow" and not waiting_left:  # a waiting left-turner clears on yellow
                can_stop = to_line > veh.v**2 / (2 * veh.driver.b_comf) - 0.5
                if can_stop:
                    return False
        else:  # all-way stop: come to a full stop at the line, then first come first served
            if to_line > 3.5:
                return False
            if veh.v < 0.15:
                if veh.arrival == math.inf:
                    veh.arrival = self.t
                veh.stopped_for += DT
            if veh.stopped_for < veh.driver.stop_wait_s:
                return False
            for o in self.vehicles:
                if o is veh or o.arrival >= veh.arrival or o.committed >= 0:
                    continue
                ol = self.lanes[o.lane]
                if not ol.is_connector and ol.stop_line_fid in isec.stop_lines:
                    return False  # someone arrived earlier and waits
        if self.lights.status(conn, self.t)[0] == "green" and conn.turn == "LEFT":
            # permissive left: gap acceptance against oncoming traffic
            for o in self.vehicles:
                ol = self.lanes[o.lane]
                if o is veh or ol.is_connector or ol.stop_line_fid not in isec.stop_lines:
                    continue
                nxt = self._connector_from(o.lane, o.plan[0]) if o.plan else -1
                if (
                    nxt in self._conflicts[conn.fid]
                    and (ol.length_m - o.s) < max(o.v * 4.0, 8.0)
                    and o.v > 1.0
                ):
                    return False
        for c in self._conflicts[conn.fid]:
            if any(o is not veh for o in occupied.get(c, [])):
                return False
        # keep the box clear: room in the exit lane
        exit_lane = conn.entry_lane_fid
        for o in self.vehicles:
            if (
                o is not veh
                and o.lane == exit_lane
                and o.s - o.rear < veh.length + 3.0
                and o.v < 2.0
            ):
                return False
        for s0, _s1, cw in self.lanes[exit_lane].crosswalks:
            if s0 < 10.0 and self._ped_conflict(cw, exit_lane, s0, horizon=True):
                return False  # a pedestrian crossing where we would leave the intersection
        return True

    def _ped_conflict(self, cw: int, lane_fid: int, s0: float, horizon: bool = False) -> bool:
        """A pedestrian on (or stepping onto) crosswalk ``cw`` who has not yet cleared the lane."""
        lane = self.lanes[lane_fid]
        x, y, _ = self._pose_on(lane, s0)
        for p in self.peds:
            stepping_in = p.v > 0 and p.cross[0] - (2.5 if horizon else 1.0) <= p.s
            if p.crosswalk != cw or not (p.crossing or stepping_in) or p.s > p.cross[1]:
                continue  # waiting pedestrians do not hold up traffic
            # where the pedestrian's path meets the lane, and whether they are past it
            s_meet = p.s_path[int(np.argmin(np.hypot(*(p.path - (x, y)).T)))]
            if s_meet - p.s > -(lane.width_m / 2 + 1.0) and np.hypot(*(p.xy() - (x, y))) < 14.0:
                return True
        return False

    def _advance(self, veh: Vehicle, a: float) -> None:
        veh.a = a
        v_new = max(0.0, veh.v + a * DT)
        ds = (veh.v + v_new) / 2 * DT
        d = veh.lateral()
        if abs(d) > 0.01:  # off the centre line on a curve: the offset path is shorter/longer
            lane = self.lanes[veh.lane]
            ds /= max(1.0 - float(np.interp(veh.s, lane.s, lane.kappa)) * d, 0.5)
        if v_new == 0.0 and veh.v > 0:
            veh.a = -veh.v / DT
        veh.v = v_new
        veh.s += ds
        if veh.lc_t >= 0:
            veh.lc_t += DT * _lc_rate(veh.v)  # a lane change pauses when the vehicle stops
            if veh.lc_t >= veh.driver.lc_duration_s:
                veh.lc_t, veh.d0, veh.lc_from = -1.0, 0.0, -1
        veh.lc_cool = max(0.0, veh.lc_cool - DT)
        while veh.s >= self.lanes[veh.lane].length_m:
            lane = self.lanes[veh.lane]
            veh.s -= lane.length_m
            if lane.is_connector:
                nxt = lane.entry_lane_fid  # the connector stays `committed` until our tail is out
            else:
                planned = self._connector_from(lane.fid, veh.plan[0]) if veh.plan else -1
                nxt = self._next_connector(lane.fid, veh.plan[0] if veh.plan else -1)
                if planned < 0:  # missed the turn lane: went where this lane leads; re-plan
                    veh.plan.clear()
                elif veh.plan:
                    veh.plan.popleft()
                if nxt < 0:
                    veh.alive = False
                    return
                veh.lc_from = -1  # a lane change still under way finishes on the connector
            veh.lane = nxt
            if veh.is_ego:
                self.ego_route.append(self.lanes[nxt].lane_group_fid)
        if (
            veh.committed >= 0
            and not self.lanes[veh.lane].is_connector
            and self.lanes[veh.committed].entry_lane_fid == veh.lane
            and veh.s - veh.rear > 1.0
        ):
            veh.committed = -1  # the whole vehicle has left the intersection

    def _lane_changes(self) -> None:
        for veh in self.vehicles:
            lane = self.lanes[veh.lane]
            if veh.lc_t >= 0 or veh.lc_cool > 0 or lane.is_connector or veh.category != "vehicle":
                continue
            veh.lc_cool = 0.5
            targets = self._target_lanes(veh)
            if veh.lane not in targets and lane.length_m - veh.s < 35.0 and veh.plan:
                # too late for the turn lane: re-plan to where this lane goes
                c = self._next_connector(veh.lane, -1)
                if c >= 0:
                    veh.plan.clear()
                    veh.plan.append(self.lanes[c].lane_group_fid)
                continue
            if veh.s < 15.0 or lane.length_m - veh.s < 10.0 + veh.v * veh.driver.lc_duration_s:
                continue  # a lane change must end before the intersection
            mandatory = None
            if veh.lane not in targets and targets:
                idx = [self.lanes[t].lane_index for t in targets]
                mandatory = lane.left_fid if min(idx) < lane.lane_index else lane.right_fid
            blocked = any(st.lane == veh.lane and 0 < st.s - veh.s < 70 for st in self.statics)
            options = [mandatory] if mandatory is not None else []
            if blocked:
                options += [f for f in (lane.left_fid, lane.right_fid) if f >= 0]
            if not options:
                options = [f for f in (lane.left_fid, lane.right_fid) if f >= 0 and f in targets]
                discretionary = True
            else:
                discretionary = False
            if self._gap_ahead(veh) < 8.0 + veh.v:
                continue  # no room to swing out of the lane
            reach = veh.s + veh.v * veh.driver.lc_duration_s
            if (
                veh.v > 5.0
                and lane.curvature[(lane.s >= veh.s) & (lane.s <= reach)].max(initial=0) > 0.01
            ):
                continue  # no lane changes in a bend at speed
            # drivers also move over without a pressing reason now and then (to prepare a
            # later turn, to leave a busy lane): the ego about every 12 s on multi-lane roads
            whim = veh.is_ego and discretionary and self.rng.random() < 0.5 / 12.0
            for target in options:
                if target is None or target < 0:
                    continue
                ok, gain = self._lc_safe(veh, self.lanes[target])
                if ok and (not discretionary or gain > 0.5 or (whim and gain > -0.3)):
                    self._start_lane_change(veh, self.lanes[target])
                    break

    def _gap_ahead(self, veh: Vehicle) -> float:
        """Bumper gap to the nearest vehicle or obstacle ahead in the current lane."""
        gap = math.inf
        for o in self.vehicles:
            if o is not veh and o.lane == veh.lane and o.s > veh.s:
                gap = min(gap, o.s - o.rear - veh.s - veh.front)
        for st in self.statics:
            if st.lane == veh.lane and st.s > veh.s:
                gap = min(gap, st.s - 1.0 - veh.s - veh.front)
        return gap

    def _lc_safe(self, veh: Vehicle, target: Lane) -> tuple[bool, float]:
        """MOBIL: safe for the new follower, and the acceleration gain for the driver."""
        s_t = self._project(target, self._xy(veh))
        lead_gap, lead_v, fol_gap, fol = math.inf, 0.0, math.inf, None
        for o in self.vehicles:
            ol = self.lanes[o.lane]
            if o is veh:
                continue
            if o.lane == target.fid:
                ds = o.s - s_t
            elif ol.is_connector and ol.entry_lane_fid == target.fid:
                ds = o.s - ol.length_m - s_t  # about to come out of the intersection behind us
            else:
                continue
            if ds >= 0 and ds - o.rear - veh.front < lead_gap:
                lead_gap, lead_v = ds - o.rear - veh.front, o.v
            if ds < 0 and -ds - o.front - veh.rear < fol_gap:
                fol_gap, fol = -ds - o.front - veh.rear, o
        for st in self.statics:
            if st.lane == target.fid and -5 < st.s - s_t < 60:
                return False, 0.0
        cautious = 1.0 if veh.is_ego else 0.6  # the expert accepts only comfortable gaps
        if lead_gap < 2.0 + veh.v * veh.driver.headway_s * cautious or fol_gap < 3.0:
            return False, 0.0
        if fol is not None:
            b_new = self._idm(fol, target.speed_limit_mps * fol.driver.speed_factor, fol_gap, veh.v)
            if b_new < -2.5 * cautious or fol_gap < fol.v * 1.3 * cautious:
                return False, 0.0
        v0 = target.speed_limit_mps * veh.driver.speed_factor
        a_new = self._idm(veh, v0, lead_gap, lead_v)
        a_cur = veh.a
        return True, a_new - a_cur

    def _start_lane_change(self, veh: Vehicle, target: Lane) -> None:
        xy = self._xy(veh)
        s_t = self._project(target, xy)
        x, y, h = self._pose_on(target, s_t)
        d0 = -(xy[0] - x) * math.sin(h) + (xy[1] - y) * math.cos(h)
        veh.lc_from = veh.lane
        veh.lane, veh.s, veh.d0, veh.lc_t = target.fid, s_t, d0, 0.0
        veh.lc_cool = veh.driver.lc_duration_s + 2.0

    def _walk(self) -> None:
        for p in self.peds:
            v = p.v_pref
            if p.s < p.cross[0] - 0.3 and p.cross[0] - p.s < 1.0 + p.v_pref * DT * 2:
                if not self._may_cross(p):
                    v = 0.0
            p.v = v
            p.s += v * DT
            if p.s >= p.s_path[-1]:
                p.alive = False

    def _may_cross(self, p: Pedestrian) -> bool:
        cw = self.net.crosswalks[p.crosswalk]
        guard = self._crosswalk_guard.get(cw.fid)
        if guard is not None:  # signalised: walk signal
            crossing_s = (p.cross[1] - p.cross[0]) / p.v_pref
            return self.lights.may_walk(self.lanes[guard], self.t, crossing_s)
        # all-way stop: cross in a gap, when no vehicle is near the crosswalk (a vehicle that
        # waits for pedestrians gets its turn)
        mid = cw.axis.mean(axis=0)
        reach = np.hypot(*(cw.axis[1] - cw.axis[0])) / 2 + 10.0
        return all(np.hypot(*(self._xy(veh) - mid)) > reach for veh in self.vehicles)

    def _crosswalk_guards(self) -> dict[int, int]:
        """Signalised crosswalk → a connector leaving the crossed road's approach there."""
        out: dict[int, int] = {}
        for lane in self.lanes.values():
            if lane.is_connector or lane.stop_line_fid < 0:
                continue
            for _, _, cw in lane.crosswalks:
                c = self.net.crosswalks[cw]
                isec = self.net.intersections[c.intersection_fid]
                if (
                    isec.signalised
                    and lane.successors
                    and self.lanes[lane.successors[0]].intersection_fid == isec.fid
                ):
                    out[cw] = lane.successors[0]
        return out

    # ---------------------------------------------------------------------------- recording

    def record(self) -> Frame:
        ego = self.ego
        x, y, h = self._pose_on(self.lanes[ego.lane], ego.s, ego.lateral())
        lat_h = self._lateral_heading(ego)
        h += lat_h
        agents = []
        for veh in self.vehicles:
            if veh.is_ego:
                continue
            vx, vy, vh = self._pose_on(self.lanes[veh.lane], veh.s, veh.lateral())
            if math.hypot(vx - x, vy - y) > RECORD_RADIUS_M:
                continue
            lat_h = self._lateral_heading(veh)
            hh, speed = vh + lat_h, veh.v / math.cos(lat_h)  # lateral motion adds to the speed
            agents.append(
                (
                    veh.uid,
                    veh.category,
                    vx,
                    vy,
                    hh,
                    speed * math.cos(hh),
                    speed * math.sin(hh),
                    veh.length,
                    veh.width,
                    veh.height,
                )
            )
        for p in self.peds:
            px, py = p.xy()
            if math.hypot(px - x, py - y) > RECORD_RADIUS_M:
                continue
            ph = p.heading()
            agents.append(
                (
                    p.uid,
                    "pedestrian",
                    px,
                    py,
                    ph,
                    p.v * math.cos(ph),
                    p.v * math.sin(ph),
                    p.length,
                    p.width,
                    p.height,
                )
            )
        for st in self.statics:
            if math.hypot(st.x - x, st.y - y) <= RECORD_RADIUS_M:
                agents.append(
                    (
                        st.uid,
                        st.category,
                        st.x,
                        st.y,
                        st.heading,
                        0.0,
                        0.0,
                        st.length,
                        st.width,
                        st.height,
                    )
                )
        lights = []
        for isec in self.net.intersections.values():
            if not isec.signalised or isec.polygon.centroid.distance(shapely.Point(x, y)) > 120:
                continue
            for c in self.lanes.values():
                if c.is_connector and c.intersection_fid == isec.fid:
                    lights.append((c.fid, self.lights.status(c, self.t)[0]))
        self.ego_lanes.append(ego.lane)
        lead_uid, lead_gap, lead_v, reason, stop_gap, nxt = self.ego_info
        return Frame(
            self.t,
            np.array([x, y, h, ego.v / math.cos(lat_h), ego.a]),
            agents,
            lights,
            ego.lane,
            ego.lateral(),
            ego.s,
            lead_uid,
            lead_gap,
            lead_v,
            reason,
            stop_gap,
            nxt,
        )

    def _lateral_heading(self, veh: Vehicle) -> float:
        """Heading of the motion relative to the lane during a lane change."""
        if veh.lc_t < 0 or veh.v < 1e-3:
            return 0.0
        u = min(veh.lc_t / veh.driver.lc_duration_s, 1.0)
        rate = _lc_rate(veh.v)
        dd = -veh.d0 * (30 * u**2 - 60 * u**3 + 30 * u**4) * rate / veh.driver.lc_duration_s
        return math.atan2(dd, veh.v)


def simulate(
    net: RoadNetwork, rng: np.random.Generator, duration_s: float, warmup_s: float = 8.0
) -> SimResult:
    """Run traffic for ``warmup_s`` (not recorded), then record ``duration_s`` at 20 Hz."""
    sim = Simulation(net, rng)
    for _ in range(int(warmup_s / DT)):
        sim.step()
    sim.ego_lanes.clear()
    sim.ego_route = [sim.lanes[sim.ego.lane].lane_group_fid]
    frames = []
    for _ in range(int(round(duration_s / DT))):
        frames.append(sim.record())
        sim.step()
    return SimResult(frames, np.array(sim.ego_lanes), sim.ego_route, sim.ego.driver)


# -------------------------------------------------------------------------------- helpers


def _lc_rate(v: float) -> float:
    """Progress rate of a lane change: full speed above 2.5 m/s, slower when crawling."""
    return min(1.0, v / 2.5)


def _interp_angle(s: float, s_arr: np.ndarray, ang: np.ndarray) -> float:
    c = np.interp(s, s_arr, np.cos(ang))
    si = np.interp(s, s_arr, np.sin(ang))
    return math.atan2(si, c)


def _slice_by_length(xy: np.ndarray, s0: float, s1: float) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    m = (s >= s0) & (s <= s1)
    return xy[m] if m.sum() >= 2 else xy[:2]


__all__ = ["DT", "DriverParams", "Frame", "SimResult", "Simulation", "simulate", "offset"]
