"""The synthetic traffic's actors and what the simulator records: driver parameters, vehicles
(the ego among them), pedestrians, static objects, one 20 Hz frame and a whole run's result.

The ego's reference point is the rear axle (nuPlan's ego_pose); other agents' reference point
is their box centre (nuPlan's lidar_box).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from common import fpmath as fmath

DT = 0.05  # s, 20 Hz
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
        u3 = u * u * u  # powers as products: libm's pow depends on the CPU (common.fpmath)
        return self.d0 * (1 - (10 * u3 - 15 * u3 * u + 6 * u3 * u * u)) + self.lateral_bias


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
        return fmath.atan2(d[1], d[0])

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
