"""Scenes and plans from nuPlan logs: the adapter between `etl.nuplan.db` tables and the array
inputs of `features.signals.signals_for`."""

from __future__ import annotations

import numpy as np
import polars as pl

from etl.nuplan.log import NuPlanLog
from etl.nuplan.maps import NuPlanMap
from features.geometry import MapIndex
from features.signals import CATEGORY_CODES, LIGHT_CODES, NO_LIGHT, AgentTracks, Plans, Scene


def agent_tracks(agents: pl.DataFrame, first: int, steps: int) -> AgentTracks:
    """Agents of frames [first, first + steps) as padded [T, A] arrays (A = tracks seen)."""
    sub = agents.filter(pl.col("frame_index").is_between(first, first + steps - 1))
    if sub.is_empty():
        return AgentTracks.empty(steps)
    tracks = sub["track_token"].unique(maintain_order=False).sort()
    col = sub["track_token"].to_numpy()
    a = np.searchsorted(tracks.to_numpy(), col)
    t = sub["frame_index"].to_numpy() - first
    shape = (steps, len(tracks))

    def grid(name: str) -> np.ndarray:
        g = np.zeros(shape)
        g[t, a] = sub[name].to_numpy()
        return g

    valid = np.zeros(shape, bool)
    valid[t, a] = True
    dims = (
        sub.group_by("track_token")
        .agg(pl.col("length").median(), pl.col("width").median(), pl.col("category").first())
        .sort("track_token")
    )
    category = np.array(
        [
            CATEGORY_CODES.get(c, CATEGORY_CODES["generic_object"])
            for c in dims["category"].to_list()
        ],
        np.int64,
    )
    return AgentTracks(
        grid("x"),
        grid("y"),
        grid("heading"),
        grid("vx"),
        grid("vy"),
        valid,
        dims["length"].to_numpy().astype(float),
        dims["width"].to_numpy().astype(float),
        category,
    )


def light_states(
    lights: pl.DataFrame, m: NuPlanMap, first: int, steps: int
) -> dict[int, np.ndarray]:
    """Traffic-light status codes per connector node for frames [first, first + steps)."""
    sub = lights.filter(pl.col("frame_index").is_between(first, first + steps - 1))
    out: dict[int, np.ndarray] = {}
    if sub.is_empty():
        return out
    fids = sub["lane_connector_id"].to_numpy()
    uniq = np.unique(fids)
    nodes = {}
    for f in uniq:
        try:
            nodes[int(f)] = int(m.node_of(int(f), connector=True))
        except (KeyError, ValueError):
            nodes[int(f)] = -1  # a light for a connector the map does not have
    codes = np.array(
        [LIGHT_CODES.get(s, LIGHT_CODES["unknown"]) for s in sub["status"].to_list()], np.int8
    )
    t = sub["frame_index"].to_numpy() - first
    for f in uniq:
        node = nodes[int(f)]
        if node < 0:
            continue
        arr = np.full(steps, NO_LIGHT, np.int8)
        sel = fids == f
        arr[t[sel]] = codes[sel]
        out[node] = arr
    return out


def ego_plan(log: NuPlanLog, first: int, steps: int) -> Plans:
    """The logged ego trajectory over frames [first, first + steps) as one plan."""
    e = log.ego.slice(first, steps)
    return Plans(
        *(e[c].to_numpy()[None].astype(np.float64) for c in ("x", "y", "heading", "v_lon", "a_lon"))
    )


def log_scene(
    log: NuPlanLog,
    m: NuPlanMap,
    first: int,
    steps: int,
    roadblock_ids: list[str] | None,
    dt_s: float,
) -> Scene:
    """The environment of frames [first, first + steps): agents, lights, route."""
    index = MapIndex.of(m)
    route = index.route_mask(roadblock_ids) if roadblock_ids else None
    return Scene(
        index,
        agent_tracks(log.agents, first, steps),
        dt_s,
        light_states(log.traffic_lights, m, first, steps),
        route,
    )
