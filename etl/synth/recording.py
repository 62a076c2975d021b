"""What the sensors record at a frame: the ego's rear-axle pose, the agents within
RECORD_RADIUS_M, the lights of nearby signalised intersections, and the ego's lead and stop
reason. A mixin of `etl.synth.traffic.Simulation`."""

from __future__ import annotations

import numpy as np
import shapely

from common import fpmath as fmath
from etl.synth.actors import Frame
from etl.synth.driver_model import lateral_heading
from etl.synth.network import pose_on

RECORD_RADIUS_M = 80.0  # agents recorded around the ego (perception range)


class RecorderMixin:
    """One `Frame` of the simulation's current state (state set up in ``Simulation.__init__``)."""

    def record(self) -> Frame:
        ego = self.ego
        x, y, h = pose_on(self.lanes[ego.lane], ego.s, ego.lateral())
        lat_h = lateral_heading(ego)
        h += lat_h
        agents = []
        for veh in self.vehicles:
            if veh.is_ego:
                continue
            vx, vy, vh = pose_on(self.lanes[veh.lane], veh.s, veh.lateral())
            if fmath.hypot(vx - x, vy - y) > RECORD_RADIUS_M:
                continue
            lat_h = lateral_heading(veh)
            hh, speed = vh + lat_h, veh.v / fmath.cos(lat_h)  # lateral motion adds to the speed
            agents.append(
                (
                    veh.uid,
                    veh.category,
                    vx,
                    vy,
                    hh,
                    speed * fmath.cos(hh),
                    speed * fmath.sin(hh),
                    veh.length,
                    veh.width,
                    veh.height,
                )
            )
        for p in self.peds:
            px, py = p.xy()
            if fmath.hypot(px - x, py - y) > RECORD_RADIUS_M:
                continue
            ph = p.heading()
            agents.append(
                (
                    p.uid,
                    "pedestrian",
                    px,
                    py,
                    ph,
                    p.v * fmath.cos(ph),
                    p.v * fmath.sin(ph),
                    p.length,
                    p.width,
                    p.height,
                )
            )
        for st in self.statics:
            if fmath.hypot(st.x - x, st.y - y) <= RECORD_RADIUS_M:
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
            np.array([x, y, h, ego.v / fmath.cos(lat_h), ego.a]),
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
