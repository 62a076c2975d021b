"""The other agents of the reactive closed loop (CLS-R): vehicles present at the start follow
their logged paths under an IDM that brakes for the ego and for each other; everything else
replays the log."""

from __future__ import annotations

import numpy as np

from evaluation.planning.proposals import (
    IDM_ACCEL_MPS2,
    IDM_DECEL_MPS2,
    IDM_DELTA,
    IDM_HEADWAY_S,
    IDM_MIN_GAP_M,
)
from features.signals import (
    EGO_CENTRE_OFFSET_M,
    EGO_HALF_LENGTH_M,
    EGO_WIDTH_M,
    VEHICLE,
    AgentTracks,
    Scene,
)


def _slice_tracks(a: AgentTracks, first: int, steps: int) -> AgentTracks:
    sl = slice(first, first + steps)
    return AgentTracks(a.x[sl], a.y[sl], a.heading[sl], a.vx[sl], a.vy[sl], a.valid[sl],
                       a.length, a.width, a.category,
                       None if a.on_crosswalk is None else a.on_crosswalk[sl])


class _ReactiveAgents:
    """Vehicles present at step 0 follow their logged paths under an IDM (leaders: the ego
    and the other vehicles in their corridor); everything else replays the log."""

    def __init__(self, log_agents: AgentTracks, dt: float) -> None:
        self.log, self.dt = log_agents, dt
        a = log_agents
        self.state = AgentTracks(*(np.array(v, copy=True) if isinstance(v, np.ndarray) else v
                                   for v in (a.x, a.y, a.heading, a.vx, a.vy, a.valid, a.length,
                                             a.width, a.category, a.on_crosswalk)))
        self.idm = np.flatnonzero((a.category == VEHICLE) & a.valid[0])
        # logged paths: cumulative arc length per step of each IDM vehicle [T, I]
        px, py = a.x[:, self.idm], a.y[:, self.idm]
        seg = np.hypot(np.diff(px, axis=0), np.diff(py, axis=0))
        # a path ends where its vehicle first leaves the log (it then waits there)
        seen = np.cumprod(a.valid[:, self.idm], axis=0).astype(bool)  # [T, I]
        seg = np.where(seen[1:], seg, 0.0)
        self.path_s = np.vstack([np.zeros((1, len(self.idm))), np.cumsum(seg, axis=0)])
        self.s = np.zeros(len(self.idm))  # progress along the logged path
        self.v = np.hypot(a.vx[0, self.idm], a.vy[0, self.idm])
        self.moving = self.path_s[-1] > 1.0  # parked cars stay parked
        # a vehicle that leaves the log before the end leaves the scene at its path's end
        self.leaves = ~a.valid[-1, self.idm]
        self.log_speed = np.hypot(a.vx[:, self.idm], a.vy[:, self.idm])  # [T, I]

    def _pose_at(self, s: np.ndarray) -> tuple[np.ndarray, ...]:
        """Interpolated logged pose at path progress s (per vehicle), and the log step."""
        cols = np.arange(len(self.idm))
        k = ((self.path_s < s[None, :]).sum(0) - 1).clip(0, self.path_s.shape[0] - 2)
        s0, s1 = self.path_s[k, cols], self.path_s[k + 1, cols]
        u = np.where(s1 > s0, (s - s0) / np.maximum(s1 - s0, 1e-9), 0.0).clip(0, 1)
        a, j = self.log, self.idm
        x = a.x[k, j] + u * (a.x[k + 1, j] - a.x[k, j])
        y = a.y[k, j] + u * (a.y[k + 1, j] - a.y[k, j])
        dh = (a.heading[k + 1, j] - a.heading[k, j] + np.pi) % (2 * np.pi) - np.pi
        return x, y, a.heading[k, j] + u * dh, k

    def step(self, k: int, ego: tuple[float, float, float, float]) -> None:
        """Advance from step k to k + 1 (the ego's pose at step k given)."""
        a, st, i = self.log, self.state, self.idm
        nxt = min(k + 1, a.num_steps - 1)
        # everything not IDM-driven replays the log at k + 1
        for name in ("x", "y", "heading", "vx", "vy", "valid"):
            getattr(st, name)[nxt] = getattr(a, name)[nxt]
        if len(i) == 0:
            return
        x, y, h, _ = self._pose_at(self.s)
        # leaders: other IDM vehicles, replayed vehicles, and the ego (box centre)
        ex, ey, eh, ev = ego
        cx = ex + EGO_CENTRE_OFFSET_M * np.cos(eh)
        cy = ey + EGO_CENTRE_OFFSET_M * np.sin(eh)
        ox = np.r_[st.x[k][st.valid[k]], cx]
        oy = np.r_[st.y[k][st.valid[k]], cy]
        ov = np.r_[np.hypot(st.vx[k], st.vy[k])[st.valid[k]], ev]
        ohalf = np.r_[st.length[st.valid[k]] / 2, EGO_HALF_LENGTH_M]
        owide = np.r_[st.width[st.valid[k]] / 2, EGO_WIDTH_M / 2]
        rel_x, rel_y = ox[None, :] - x[:, None], oy[None, :] - y[:, None]  # [I, O]
        lon = rel_x * np.cos(h)[:, None] + rel_y * np.sin(h)[:, None]
        lat = -rel_x * np.sin(h)[:, None] + rel_y * np.cos(h)[:, None]
        half = st.length[i] / 2
        ahead = (lon > 0.5) & (np.abs(lat) < st.width[i, None] / 2 + owide[None, :] + 0.3)
        gap = np.where(ahead, lon - half[:, None] - ohalf[None, :], np.inf)
        j = gap.argmin(1)
        g = gap[np.arange(len(i)), j]
        lead_v = np.where(np.isfinite(g), ov[j], 0.0)
        # desired speed: the log's at this point of the path, or at this time (so a vehicle
        # held back by the ego does not wait forever where its log twin waited)
        _, _, _, log_k = self._pose_at(self.s)
        cols = np.arange(len(i))
        v0 = np.maximum(self.log_speed[np.clip(log_k + 1, 0, a.num_steps - 1), cols],
                        self.log_speed[nxt, cols])
        vt = self.v
        sqrt_ab = 2 * np.sqrt(IDM_ACCEL_MPS2 * IDM_DECEL_MPS2)
        s_star = IDM_MIN_GAP_M + np.maximum(vt * IDM_HEADWAY_S + vt * (vt - lead_v) / sqrt_ab,
                                            0.0)
        free = np.where(v0 > 0.1, 1.0 - (vt / np.maximum(v0, 0.1)) ** IDM_DELTA, -vt)
        inter = np.where(np.isfinite(g), (s_star / np.maximum(g, 0.1)) ** 2, 0.0)
        acc = np.clip(IDM_ACCEL_MPS2 * (free - inter), -8.0, 3.0)
        # never faster than the log would take it (it stops where the log stops)
        v_new = np.clip(vt + acc * self.dt, 0.0, None)
        v_new = np.where(self.moving, v_new, 0.0)
        self.s = np.minimum(self.s + v_new * self.dt, self.path_s[-1])
        self.v = v_new
        x1, y1, h1, _ = self._pose_at(self.s)
        st.x[nxt, i], st.y[nxt, i], st.heading[nxt, i] = x1, y1, h1
        st.vx[nxt, i], st.vy[nxt, i] = v_new * np.cos(h1), v_new * np.sin(h1)
        st.valid[nxt, i] = ~(self.leaves & (self.s >= self.path_s[-1] - 1e-6) & self.moving)

    def forecast(self, k: int, steps: int, scene: Scene) -> Scene:
        """The scene the planner sees at step k: every agent at constant velocity from its
        current simulated state; lights from the log."""
        st = self.state
        t = np.arange(steps)[:, None] * self.dt
        valid = np.repeat(st.valid[k][None], steps, 0)
        tracks = AgentTracks(st.x[k] + st.vx[k] * t, st.y[k] + st.vy[k] * t,
                             np.repeat(st.heading[k][None], steps, 0),
                             np.repeat(st.vx[k][None], steps, 0),
                             np.repeat(st.vy[k][None], steps, 0), valid, st.length, st.width,
                             st.category)
        keep = np.flatnonzero(valid[0])
        tracks = AgentTracks(*(v[:, keep] for v in (tracks.x, tracks.y, tracks.heading,
                                                    tracks.vx, tracks.vy, tracks.valid)),
                             st.length[keep], st.width[keep], st.category[keep])
        lights = {n: s[k:k + steps] for n, s in scene.lights.items()}
        return Scene(scene.index, tracks, scene.dt_s, lights, scene.route_mask)

    def tracks(self, steps: int) -> AgentTracks:
        return _slice_tracks(self.state, 0, steps)
