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

How the pieces compose: `Simulation` (here) holds the state (network, generator, clock, agent
lists, lights, routes) and runs a step. Its behaviours are mixins, one module each, that share
that state through ``self`` and call one another: `DirectorMixin` (etl.synth.director: spawning
and removal), `PedestrianMixin` (etl.synth.pedestrians), `RightOfWayMixin`
(etl.synth.right_of_way: stop lines, lights, yielding), `LaneChangeMixin`
(etl.synth.lane_changes) and `RecorderMixin` (etl.synth.recording: one frame). What needs no
agent state is a plain object or function: `Routes` (etl.synth.routes: turn plans and
look-ahead), `TrafficLights` (etl.synth.lights), the driver model (etl.synth.driver_model) and
positions on a lane (`pose_on`, `project` in etl.synth.network). Every random draw comes from
the one generator, in the order of ``__init__`` and `step`, so a seed always gives the same log.
"""

from __future__ import annotations

import math

import numpy as np

from etl.synth.actors import DT, Pedestrian, SimResult, Static, Vehicle
from etl.synth.director import DirectorMixin
from etl.synth.driver_model import _lc_rate, curve_speed, idm, stop_accel
from etl.synth.lane_changes import LaneChangeMixin
from etl.synth.lights import TrafficLights
from etl.synth.network import RoadNetwork, pose_on, project
from etl.synth.pedestrians import PedestrianMixin, crosswalk_guards
from etl.synth.recording import RecorderMixin
from etl.synth.right_of_way import RightOfWayMixin, connector_conflicts
from etl.synth.routes import Routes


class Simulation(DirectorMixin, PedestrianMixin, RightOfWayMixin, LaneChangeMixin, RecorderMixin):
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
        self._conflicts = connector_conflicts(self.lanes)
        self.routes = Routes(net, rng)
        self._crosswalk_guard = crosswalk_guards(net)
        self.ego = self._spawn_ego()
        self.ego_lanes: list[int] = []
        self.ego_info: tuple = (-1, math.inf, 0.0, "", math.inf, -1)
        self.ego_route: list[int] = []
        self._place_parked_cars()
        self._place_obstacles()

    def _occupancy(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Entries (agent id, lane index, rear s, front s, speed) for all lane-bound things."""
        rows = []
        for i, veh in enumerate(self.vehicles):
            rows.append((i, self.lane_idx[veh.lane], veh.s - veh.rear, veh.s + veh.front, veh.v))
            if veh.lc_t >= 0 and veh.lc_from >= 0 and abs(veh.lateral()) > 0.8:
                s2 = project(self.lanes[veh.lc_from], self._xy(veh))
                rows.append((i, self.lane_idx[veh.lc_from], s2 - veh.rear, s2 + veh.front, veh.v))
        for st in self.statics:
            if st.lane >= 0:
                rows.append((-1 - st.uid, self.lane_idx[st.lane], st.s - 1.0, st.s + 1.0, 0.0))
        arr = np.array(rows, dtype=float).reshape(-1, 5)
        return arr[:, 0].astype(int), arr[:, 1].astype(int), arr[:, 2], arr[:, 3], arr[:, 4]

    def _xy(self, veh: Vehicle) -> np.ndarray:
        x, y, _ = pose_on(self.lanes[veh.lane], veh.s, veh.lateral())
        return np.array([x, y])

    def step(self) -> None:
        if int(round(self.t / DT)) % 10 == 0:
            self._director()
        for veh in self.vehicles:
            self.routes.extend_plan(veh)
        owner, e_lane, e_rear, e_front, e_v = self._occupancy()
        ahead = [self.routes.lookahead(v) for v in self.vehicles]
        n_l = len(self.fids)
        offsets = np.full((len(self.vehicles), n_l), np.inf)
        for i, path in enumerate(ahead):
            for f, off in path:
                offsets[i, self.lane_idx[f]] = min(offsets[i, self.lane_idx[f]], off)
            veh = self.vehicles[i]
            if veh.lc_from >= 0 and abs(veh.lateral()) > 0.5:  # still partly in the old lane
                s_from = project(self.lanes[veh.lc_from], self._xy(veh))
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
                v0 = min(v0, curve_speed(self.lanes, veh, ahead[i]))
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
            a = idm(veh, v0, max(gap, 0.0), v_lead)
            if gap < 0.3:
                a = min(a, -veh.v / DT)
            if math.isfinite(stop_gap):
                a = min(a, stop_accel(veh, stop_gap))
            if math.isfinite(veh.driver.jerk_max) and a > -veh.driver.b_comf * 1.2:
                da = veh.driver.jerk_max * DT
                a = float(np.clip(a, veh.a - da, veh.a + da))
            accels.append(max(a, -8.0))
        for veh, a in zip(self.vehicles, accels, strict=True):
            self._advance(veh, a)
        self._lane_changes()
        self._walk()
        self.t += DT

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
                planned = self.routes.connector_from(lane.fid, veh.plan[0]) if veh.plan else -1
                nxt = self.routes.next_connector(lane.fid, veh.plan[0] if veh.plan else -1)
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


__all__ = ["Simulation", "simulate"]
