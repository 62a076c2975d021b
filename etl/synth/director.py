"""Who is on the road: the ego's start, parked cars, lane closures and shoulder objects, and the
"director" that keeps traffic, bicycles and pedestrians around the ego (spawning only out of
its view) and removes agents far from it. A mixin of `etl.synth.traffic.Simulation`."""

from __future__ import annotations

import math

import numpy as np
import shapely

from common import fpmath as fmath
from common import fpnumpy as fnp
from etl.synth.actors import (
    EGO_HEIGHT,
    EGO_LENGTH,
    EGO_WIDTH,
    DriverParams,
    Static,
    Vehicle,
    sample_driver,
)
from etl.synth.network import Lane, pose_on


class DirectorMixin:
    """Spawning and removal of agents (uses the state set up in ``Simulation.__init__``)."""

    def _next_uid(self) -> int:
        self._uid += 1
        return self._uid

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
                x, y, h = pose_on(lane, s, 0.6 if cat == "traffic_cone" else 0.0)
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

    def _director(self) -> None:
        """Keep traffic, pedestrians and bicycles around the ego; remove far agents."""
        ex, ey, _ = pose_on(self.lanes[self.ego.lane], self.ego.s)
        ego_xy = np.array([ex, ey])
        for veh in self.vehicles:
            if not veh.is_ego:
                x, y, _ = pose_on(self.lanes[veh.lane], veh.s)
                if fmath.hypot(x - ex, y - ey) > 260:
                    veh.alive = False
        for p in self.peds:
            if fnp.hypot(*(p.xy() - ego_xy)) > 200:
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
        x, y, _ = pose_on(lane, s)
        dist = fmath.hypot(x - ego_xy[0], y - ego_xy[1])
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
        self.routes.extend_plan(veh)
        return True

    def _ego_groups_ahead(self) -> set[int]:
        return {self.lanes[f].lane_group_fid for f, _ in self.routes.lookahead(self.ego, 300.0)}
