"""What `signals_for` reads: the agents' tracks, the scene (map, agents, traffic lights, route)
and the plans, with the category and light codes they use; `_put`, which writes one channel of
its output.

Frames: the plan's reference point is the rear axle (nuPlan's ego_pose); agents are boxes
centred on their reference point. Lateral quantities are positive to the left.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from common import fpnumpy as fnp
from features.catalogue import SIGNAL_INDEX
from features.geometry import MapIndex

# Agent category codes used in `AgentTracks.category`
CATEGORY_CODES: dict[str, int] = {
    "vehicle": 0,
    "bicycle": 1,
    "pedestrian": 2,
    "traffic_cone": 3,
    "barrier": 4,
    "czone_sign": 5,
    "generic_object": 6,
}
VEHICLE, BICYCLE, PEDESTRIAN, CONE, BARRIER, CZONE, GENERIC = range(7)
LIGHT_CODES = {"green": 0, "yellow": 1, "red": 2, "unknown": 3}
NO_LIGHT = -1


@dataclass
class AgentTracks:
    """Other agents over the T steps of a scene, padded to A tracks (``valid`` marks real data).

    Static objects are tracks with zero velocity. All arrays are [T, A] except ``category``,
    ``length`` and ``width`` ([A]).
    """

    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    valid: np.ndarray  # bool
    length: np.ndarray
    width: np.ndarray
    category: np.ndarray  # int codes, CATEGORY_CODES
    on_crosswalk: np.ndarray | None = None  # bool [T, A], filled by `Scene`

    @property
    def num_steps(self) -> int:
        return self.x.shape[0]

    @property
    def num_agents(self) -> int:
        return self.x.shape[1]

    @classmethod
    def empty(cls, steps: int) -> AgentTracks:
        z = np.zeros((steps, 0))
        return cls(
            z,
            z,
            z,
            z,
            z,
            np.zeros((steps, 0), bool),
            np.zeros(0),
            np.zeros(0),
            np.zeros(0, np.int64),
        )


#: Agent groups of the signals, as ranges of category codes (first, last): contiguous once the
#: agents are sorted by code
AGENT_GROUPS: dict[str, tuple[int, int]] = {
    "vehicle": (VEHICLE, VEHICLE),
    "bicycle": (BICYCLE, BICYCLE),
    "pedestrian": (PEDESTRIAN, PEDESTRIAN),
    "vru": (BICYCLE, PEDESTRIAN),
    "static": (CONE, GENERIC),
    "cone": (CONE, CONE),
    "construction": (BARRIER, CZONE),
}


@dataclass(frozen=True)
class _GroupedAgents:
    """The plan-independent agent arrays of a scene, agent-major and sorted by category.

    Agent-major ([A, 1, T], broadcasting against a plan's [N, T]) because every agent channel
    is a reduction over agents: along the leading axis numpy reduces whole [N, T] planes at a
    time, where along a short last axis it loops over N·T rows. Sorting by category code (a
    stable sort: same-category agents keep their order, so argmin ties resolve as before) makes
    each of `AGENT_GROUPS` a contiguous slice, i.e. a view.
    """

    x: np.ndarray  # float64 [A, 1, T] (UTM: differenced in float64 before going to float32)
    y: np.ndarray
    cos: np.ndarray  # float32 [A, 1, T], of the heading
    sin: np.ndarray
    vx: np.ndarray  # float32 [A, 1, T]
    vy: np.ndarray
    speed: np.ndarray
    accel: np.ndarray  # float32 [A, 1, T], d speed / dt
    valid: np.ndarray  # bool [A, 1, T]
    on_crosswalk: np.ndarray  # bool [A, 1, T]
    half_length: np.ndarray  # float32 [A, 1, 1]
    half_width: np.ndarray
    groups: dict[str, slice]  # AGENT_GROUPS → rows

    @classmethod
    def of(cls, a: AgentTracks, speed: np.ndarray, accel: np.ndarray) -> _GroupedAgents:
        order = np.argsort(a.category, kind="stable")
        code = a.category[order]

        def major(v: np.ndarray, dtype: type) -> np.ndarray:  # [T, A] → [A, 1, T]
            return np.ascontiguousarray(v[:, order].T[:, None, :], dtype)

        def per_agent(v: np.ndarray) -> np.ndarray:  # [A] → float32 [A, 1, 1]
            return (v[order] / 2).astype(np.float32)[:, None, None]

        f32 = np.float32
        groups = {
            name: slice(
                int(np.searchsorted(code, first, "left")), int(np.searchsorted(code, last, "right"))
            )
            for name, (first, last) in AGENT_GROUPS.items()
        }
        return cls(
            major(a.x, np.float64),
            major(a.y, np.float64),
            major(fnp.cos(a.heading), f32),
            major(fnp.sin(a.heading), f32),
            major(a.vx, f32),
            major(a.vy, f32),
            major(speed, f32),
            major(accel, f32),
            major(a.valid, bool),
            major(a.on_crosswalk, bool),
            per_agent(a.length),
            per_agent(a.width),
            groups,
        )


@dataclass
class Scene:
    """Everything a plan is scored against: the map, the agents' states and the traffic lights
    at each step of the horizon (known futures: the paper's and PDM's assumption), the route.
    """

    index: MapIndex
    agents: AgentTracks
    dt_s: float = 0.05
    lights: dict[int, np.ndarray] = field(default_factory=dict)  # connector node → status [T]
    route_mask: np.ndarray | None = None  # bool [num_nodes]
    _agent_accel: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        a = self.agents
        if a.on_crosswalk is None:
            if a.num_agents:
                xy = np.stack([a.x.ravel(), a.y.ravel()], -1)
                inside = self.index.signed_distance("crosswalks", xy, cap=1.0) > 0
                a.on_crosswalk = inside.reshape(a.x.shape) & a.valid & (a.category == PEDESTRIAN)
            else:
                a.on_crosswalk = np.zeros(a.x.shape, bool)
        speed = fnp.hypot(a.vx, a.vy)
        self._agent_accel = (
            np.gradient(speed, self.dt_s, axis=0) if a.num_steps > 1 else np.zeros_like(speed)
        ).astype(np.float32)
        self._grouped_agents = _GroupedAgents.of(a, speed, self._agent_accel)
        self._light_table = self._build_light_table()

    def window(self, first: int, steps: int) -> Scene:
        """The same scene restricted to steps [first, first + steps) (agents that never appear
        in the window are dropped)."""
        a = self.agents
        sl = slice(first, first + steps)
        keep = np.flatnonzero(a.valid[sl].any(0))
        sub = AgentTracks(
            a.x[sl][:, keep],
            a.y[sl][:, keep],
            a.heading[sl][:, keep],
            a.vx[sl][:, keep],
            a.vy[sl][:, keep],
            a.valid[sl][:, keep],
            a.length[keep],
            a.width[keep],
            a.category[keep],
            a.on_crosswalk[sl][:, keep],
        )
        lights = {k: v[sl] for k, v in self.lights.items()}
        return Scene(self.index, sub, self.dt_s, lights, self.route_mask)

    def _build_light_table(self) -> tuple[np.ndarray, np.ndarray]:
        """(sorted connector nodes [L], status codes [T, L]) for vectorised lookups."""
        nodes = np.array(sorted(self.lights), dtype=np.int64)
        steps = self.agents.num_steps
        table = np.full((steps, len(nodes)), NO_LIGHT, np.int8)
        for j, n in enumerate(nodes):
            table[:, j] = self.lights[int(n)][:steps]
        return nodes, table

    def light_status(self, t: np.ndarray, node: np.ndarray) -> np.ndarray:
        """Status code of connector ``node`` at step ``t`` (NO_LIGHT where it has none)."""
        nodes, table = self._light_table
        if len(nodes) == 0:
            return np.full(node.shape, NO_LIGHT, np.int8)
        j = np.clip(np.searchsorted(nodes, node), 0, len(nodes) - 1)
        hit = nodes[j] == node
        return np.where(hit, table[np.clip(t, 0, table.shape[0] - 1), j], NO_LIGHT)


@dataclass
class Plans:
    """N candidate plans of T steps: rear-axle pose, speed and longitudinal acceleration."""

    x: np.ndarray  # [N, T] float64
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    accel: np.ndarray

    @classmethod
    def from_array(cls, plans: np.ndarray, dt_s: float = 0.05) -> Plans:
        """``plans`` [N, T, 3] (x, y, heading) or [N, T, 5] (… speed, accel_lon)."""
        p = np.asarray(plans, dtype=np.float64)
        if p.ndim != 3 or p.shape[2] not in (3, 5):
            raise ValueError(
                f"plans: expected an array [N, T, 3] or [N, T, 5] "
                f"(x, y, heading[, speed, accel_lon]), got shape {p.shape}"
            )
        if not np.isfinite(p).all():
            raise ValueError("plans: contains NaN or inf")
        if p.shape[2] == 5:
            return cls(p[..., 0], p[..., 1], p[..., 2], p[..., 3], p[..., 4])
        speed, accel = speed_from_poses(p[..., 0], p[..., 1], p[..., 2], dt_s)
        return cls(p[..., 0], p[..., 1], p[..., 2], speed, accel)

    @property
    def shape(self) -> tuple[int, int]:
        return self.x.shape


def speed_from_poses(
    x: np.ndarray, y: np.ndarray, heading: np.ndarray, dt_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Signed speed along the heading and its derivative, by central differences ([N, T])."""
    vx, vy = np.gradient(x, dt_s, axis=-1), np.gradient(y, dt_s, axis=-1)
    speed = vx * fnp.cos(heading) + vy * fnp.sin(heading)
    return speed, np.gradient(speed, dt_s, axis=-1)


def _put(out: np.ndarray, name: str, value: np.ndarray) -> None:
    out[..., SIGNAL_INDEX[name]] = value
