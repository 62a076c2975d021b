"""The ego's and the expert's progress along the route the expert drove: the devkit's chain
of roadblocks (``get_route_baseline_roadblock_linkedlist``) and the progress along it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely

from evaluation.metrics.ego import EgoTrajectory
from evaluation.metrics.map_queries import _lane_nodes
from features.geometry import MapIndex


def route_progress_m(index: MapIndex, expert: EgoTrajectory,
                     trajectories: Sequence[EgoTrajectory]) -> list[float] | None:
    """m: each trajectory's progress along the route the expert drove, as the devkit's
    ``ego_progress_along_expert_route`` measures it (its ``PerFrameProgressAlongRouteComputer``
    over ``get_route_baseline_roadblock_linkedlist``): the sum of per-step progress of the
    ego centre along a chain of roadblocks, each measured on one baseline.

    The chain (`expert_roadblock_chain`): the roadblocks (lane groups, lane group connectors)
    the expert centre passed, in order, each with the baseline of the first of its lanes the
    expert was on. So a lane change within a roadblock adds no length, and a lane the expert
    touched twice is not walked twice (docs/tuning.md, "Route progress along the devkit's
    roadblock chain"). None when no lane could be assigned to the expert (the devkit then scores
    progress 1).
    """
    chain = expert_roadblock_chain(index, expert)
    if chain is None:
        return None
    return [_progress_along_chain(chain, traj.centre_xy) for traj in trajectories]


@dataclass(frozen=True)
class RoadblockChain:
    """The expert's route as roadblocks in order: ``polygon`` [K] (the roadblock's area) and
    ``baseline`` [K] (one of its lanes' centre lines) shapely geometries, ``node`` [K] (the
    lane-graph node whose baseline it is)."""

    polygon: np.ndarray
    baseline: np.ndarray
    node: np.ndarray


def expert_roadblock_chain(index: MapIndex, expert: EgoTrajectory) -> RoadblockChain | None:
    """The devkit's ``get_route`` → ``get_route_simplified`` →
    ``get_route_baseline_roadblock_linkedlist`` on the expert centre's poses.

    Per pose, a set of lanes / connectors: those of the pose before whose polygon holds it;
    if none and that set was one node, its successors whose polygons hold it (entering a fork,
    both branches until the expert leaves one); else the node `locate` picks (the devkit
    searches the map afresh, lanes before connectors; -1 off lanes gives an empty set). Then
    ``remove_extra_lane_connectors``: from the last pose back, a set that holds all of the next
    pose's nodes becomes that set, and connectors that do not lead into the next pose's lane
    are dropped. Consecutive sets that share a node are one entry; each new roadblock takes
    the baseline of its entry's first node. Not reproduced: the devkit's rule that keeps a
    junction pose within 5 m of the previous connector on it.
    """
    m = index.map
    located, _ = _lane_nodes(index, expert.centre_xy, expert.heading)
    if not (located >= 0).any():
        return None
    x, y = expert.centre_xy[:, 0], expert.centre_xy[:, 1]
    inside: dict[int, np.ndarray] = {}

    def holds(node: int, t: int) -> bool:
        if node not in inside:
            inside[node] = shapely.contains_xy(m.node_polygon[node], x, y)
        return bool(inside[node][t])

    route: list[list[int]] = []
    cur: list[int] = []
    for t, fresh in enumerate(located.tolist()):
        if cur:
            held = [n for n in cur if holds(n, t)]
            if not held and len(cur) == 1:
                held = [int(n) for n in m.successor_nodes(cur[0]) if holds(int(n), t)]
            cur = held
        if not cur:
            cur = [fresh] if fresh >= 0 else []
        route.append(cur)
    for i in range(len(route) - 2, -1, -1):  # remove_extra_lane_connectors, last to first
        here, after = route[i], route[i + 1]
        if len(here) <= 1:
            continue
        if len(here) > len(after) and all(n in here for n in after):
            route[i] = here = after
        if len(here) > 1 and after and not index.is_connector[after[0]]:
            into = set(m.predecessor_nodes(after[0]).tolist())
            keep = [n for n in here if n in into]
            if keep:
                route[i] = keep
    simplified: list[list[int]] = []
    for nodes in route:  # get_route_simplified
        if nodes and not (simplified and set(nodes) & set(simplified[-1])):
            simplified.append(nodes)
    chain, last_key = [], None
    for nodes in simplified:  # get_route_baseline_roadblock_linkedlist
        key = (int(index.roadblock_fid[nodes[0]]), bool(index.is_connector[nodes[0]]))
        if key != last_key:
            chain.append(nodes[0])
            last_key = key
    node = np.asarray(chain, dtype=np.int64)
    return RoadblockChain(np.array([_roadblock_polygon(index, int(n)) for n in node], object),
                          m.node_baseline[node], node)


def _roadblock_polygon(index: MapIndex, node: int) -> shapely.Geometry:
    """The area of the node's roadblock: its lane group's (lane group connector's) polygon,
    else the union of the roadblock's lane (connector) polygons."""
    m, fid, conn = index.map, int(index.roadblock_fid[node]), bool(index.is_connector[node])
    layer = m.layer("lane_group_connectors" if conn else "lane_groups_polygons")
    row = int(layer.rows_of(np.array([fid]))[0])
    if row >= 0 and not shapely.is_empty(layer.geometry[row]):
        return layer.geometry[row]
    members = np.flatnonzero((index.roadblock_fid == fid) & (index.is_connector == conn))
    return shapely.union_all(m.node_polygon[members])


def _progress_along_chain(chain: RoadblockChain, xy: np.ndarray) -> float:
    """m: the devkit's ``PerFrameProgressAlongRouteComputer`` summed over the poses xy [T, 2].

    While the current roadblock holds a pose, progress is the change of its projection on the
    roadblock's baseline. A pose outside it moves to the first later roadblock that holds it
    (the last one is only tested): the rest of the current baseline, plus the new baseline
    from the projection of the current one's end to the pose, plus, for each roadblock
    skipped on the way, its baseline between the projections of the ends of its neighbours.
    A pose no later roadblock holds adds nothing.
    """
    k = len(chain.node)
    x, y = xy[:, 0], xy[:, 1]
    inside = np.array([shapely.contains_xy(poly, x, y) for poly in chain.polygon])  # [K, T]
    points = shapely.points(xy)
    along = np.array([shapely.line_locate_point(b, points) for b in chain.baseline])  # [K, T]
    length = shapely.length(chain.baseline)
    first = shapely.points([shapely.get_coordinates(b)[0] for b in chain.baseline])
    last = shapely.points([shapely.get_coordinates(b)[-1] for b in chain.baseline])

    def project(j: int, point: shapely.Point) -> float:
        return float(shapely.line_locate_point(chain.baseline[j], point))

    cur, prev, total = 0, float(along[0, 0]), 0.0
    for t in range(1, len(xy)):
        if inside[cur, t]:
            total += float(along[cur, t]) - prev
            prev = float(along[cur, t])
            continue
        skipped, nxt = 0.0, cur + 1
        while nxt < k:
            if inside[nxt, t]:
                total += (float(length[cur]) - prev + float(along[nxt, t])
                          - project(nxt, last[cur]) + skipped)
                cur, prev = nxt, float(along[nxt, t])
                break
            if nxt == k - 1:
                break
            skipped += project(nxt, first[nxt + 1]) - project(nxt, last[nxt - 1])
            nxt += 1
    return total
