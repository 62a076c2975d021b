"""The synthetic towns: the three locations' road styles and the builder of a town.

A town is a jittered grid of nodes joined by two-way roads. Nodes of degree 3 and 4 become
intersections (signalised or all-way stop), grid corners become curved bends, and on "hilly"
locations the roads wiggle. Each road direction is one roadblock (lane group) of 1–3 lanes;
lane connectors join lanes through intersections (left / straight / right, turn lanes by
lane_index), with stop lines, crosswalks on every leg, walkways along every road, a carpark
beside one road and shoulders (generic drivable areas) on a few.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from common import fpnumpy as fnp
from etl.synth.network import (
    Crosswalk,
    Intersection,
    Lane,
    LocationStyle,
    RoadNetwork,
    _arclength,
    _fillet,
    _headings,
    _wrap,
    bezier,
    offset,
    resample,
    strip,
)

LOCATIONS: dict[str, LocationStyle] = {
    s.map_name: s
    for s in [
        LocationStyle(
            "us-nv-las-vegas-strip",
            "las_vegas",
            "9.15.1915",
            32611,
            (664_000.0, 3_996_500.0),
            (4, 3),
            (190.0, 240.0),
            (2, 2, 3),
            (3.4, 3.8),
            (13.4, 15.6, 17.9, 20.1),
            0.85,
            4.0,
            55.0,
        ),
        LocationStyle(
            "us-pa-pittsburgh-hazelwood",
            "pittsburgh",
            "9.17.1937",
            32617,
            (587_500.0, 4_472_500.0),
            (4, 3),
            (140.0, 180.0),
            (1, 1, 2),
            (3.0, 3.4),
            (8.9, 11.2, 13.4),
            0.5,
            9.0,
            40.0,
        ),
        LocationStyle(
            "us-ma-boston",
            "boston",
            "9.12.1817",
            32619,
            (329_500.0, 4_689_500.0),
            (4, 3),
            (150.0, 190.0),
            (1, 2, 2),
            (3.1, 3.5),
            (8.9, 11.2, 13.4, 15.6),
            0.65,
            6.0,
            45.0,
        ),
    ]
}


@dataclass
class _Road:
    """Two-way road between intersection nodes (or a bend) before trimming."""

    idx: int
    a: int
    b: int
    centre: np.ndarray  # [K, 2] from node a to node b
    lanes_ab: int
    lanes_ba: int
    width: float
    speed: float


class _Fids:
    def __init__(self, start: int) -> None:
        self.n = start

    def __call__(self) -> int:
        self.n += 1
        return self.n


def build_network(map_name: str, seed: int = 0) -> RoadNetwork:
    """Build the town of ``map_name`` (deterministic for a seed)."""
    style = LOCATIONS[map_name]
    rng = np.random.default_rng([seed, sum(map(ord, map_name))])
    nx, ny = style.grid
    gx = np.concatenate([[0.0], np.cumsum(rng.uniform(*style.spacing_m, nx - 1))])
    gy = np.concatenate([[0.0], np.cumsum(rng.uniform(*style.spacing_m, ny - 1))])
    origin = np.array(style.origin_xy)
    nodes = {}
    for i in range(nx):
        for j in range(ny):
            jitter = rng.uniform(-12, 12, 2) if 0 < i < nx - 1 and 0 < j < ny - 1 else 0.0
            nodes[(i, j)] = origin + np.array([gx[i], gy[j]]) + jitter
    node_id = {k: n for n, k in enumerate(sorted(nodes))}
    xy = {node_id[k]: v for k, v in nodes.items()}
    corners = {
        node_id[(0, 0)],
        node_id[(nx - 1, 0)],
        node_id[(0, ny - 1)],
        node_id[(nx - 1, ny - 1)],
    }

    # Grid edges; the two edges at a corner are merged into one road with a curved bend.
    edges = []
    for (i, j), n in node_id.items():
        if i + 1 < nx:
            edges.append((n, node_id[(i + 1, j)]))
        if j + 1 < ny:
            edges.append((n, node_id[(i, j + 1)]))
    roads: list[_Road] = []
    used = set()
    for c in sorted(corners):
        pair = [e for e in edges if c in e]
        (a1, b1), (a2, b2) = pair
        na = a1 if b1 == c else b1
        nb = a2 if b2 == c else b2
        line = _fillet(xy[na], xy[c], xy[nb], style.corner_radius_m)
        roads.append(_road(len(roads), na, nb, line, style, rng))
        used.update(pair)
    for a, b in edges:
        if (a, b) in used:
            continue
        line = resample(np.vstack([xy[a], xy[b]]))
        roads.append(_road(len(roads), a, b, line, style, rng))
    for r in roads:  # wiggle between nodes, flat near the intersections
        if style.wiggle_m > 0:
            s = _arclength(r.centre)
            taper = np.clip(np.minimum(s, s[-1] - s) / 45.0, 0, 1) ** 2
            amp = rng.uniform(0.4, 1.0) * style.wiggle_m * rng.choice([-1, 1])
            r.centre = resample(offset(r.centre, amp * taper * fnp.sin(np.pi * s / s[-1])))
        r.centre = _smooth(r.centre)
    return _assemble(style, xy, corners, roads, rng)


def _smooth(xy: np.ndarray, window: int = 15) -> np.ndarray:
    """Moving-average smoothing of a ~1 m-sampled polyline (ends kept), then resampling:
    removes the small kinks that offsetting and joining leave, which would show up as
    yaw-rate spikes in vehicles following the lanes."""
    pad = window // 2
    ext = np.vstack([2 * xy[0] - xy[pad:0:-1], xy, 2 * xy[-1] - xy[-2 : -pad - 2 : -1]])
    kern = np.ones(window) / window
    out = np.column_stack([fnp.convolve(ext[:, k], kern, mode="valid") for k in range(2)])
    return resample(out)


def _road(
    idx: int, a: int, b: int, line: np.ndarray, style: LocationStyle, rng: np.random.Generator
) -> _Road:
    n = int(rng.choice(style.lanes))
    return _Road(
        idx,
        a,
        b,
        line,
        n,
        n,
        float(rng.uniform(*style.lane_width_m)),
        float(rng.choice(style.speed_limits_mps)),
    )


def _assemble(
    style: LocationStyle,
    xy: dict[int, np.ndarray],
    corners: set[int],
    roads: list[_Road],
    rng: np.random.Generator,
) -> RoadNetwork:
    fid = _Fids(1000)
    lanes: dict[int, Lane] = {}
    groups: dict[int, list[int]] = {}
    group_ends: dict[int, tuple[int, int]] = {}
    boundaries: list[tuple[int, LineString, int]] = []
    lane_bounds: dict[int, tuple[int, int]] = {}
    road_polys: list[Polygon] = []
    walkways: list[Polygon] = []
    walk_paths: dict[tuple[int, int], np.ndarray] = {}
    shoulders: list[Polygon] = []
    crosswalks: dict[int, Crosswalk] = {}
    stop_lines: dict[int, tuple[Polygon, str, int]] = {}
    at_node: dict[int, list[tuple[int, int, float]]] = {}  # node → (road, sign, half width)
    for r in roads:
        for n, sign in ((r.a, 1), (r.b, -1)):
            at_node.setdefault(n, []).append((r.idx, sign, (r.lanes_ab + r.lanes_ba) * r.width / 2))
    isec_nodes = sorted(n for n, legs in at_node.items() if len(legs) >= 3)
    # Intersection radius: clear the widest crossing road, plus a crosswalk and a kerb radius.
    radius = {n: max(h for _, _, h in at_node[n]) + 9.0 for n in isec_nodes}
    isec_fid = {n: fid() for n in isec_nodes}
    signalised = {n: bool(rng.random() < style.signal_fraction) for n in isec_nodes}

    incoming: dict[int, list[int]] = {n: [] for n in isec_nodes}  # node → lane groups ending
    outgoing: dict[int, list[int]] = {n: [] for n in isec_nodes}
    end_points: dict[int, list[np.ndarray]] = {n: [] for n in isec_nodes}
    cw_width = 4.0
    for r in roads:
        s = _arclength(r.centre)
        s0 = radius.get(r.a, 0.0)
        s1 = s[-1] - radius.get(r.b, 0.0)
        keep = (s >= s0) & (s <= s1)
        centre = r.centre[keep]
        half = (r.lanes_ab + r.lanes_ba) * r.width / 2
        # the paved surface reaches 0.3 m past the outer lane lines (gutter)
        road_polys.append(strip(offset(centre, half + 0.3), offset(centre, -half - 0.3)))
        for n, idx in ((r.a, 0), (r.b, -1)):
            if n in end_points:
                end_points[n] += [offset(centre, half)[idx], offset(centre, -half)[idx]]
        # centre line (double yellow) and the two kerbs
        boundaries.append((fid(), LineString(centre), 2))
        # walkways along both kerbs; pedestrians walk 1.5 m behind the kerb
        for side in (1, -1):
            walkways.append(
                strip(offset(centre, side * (half + 3.0)), offset(centre, side * (half + 0.3)))
            )
            walk_paths[(r.idx, side)] = offset(centre, side * (half + 1.6))
        # a shoulder on some roads: the right kerb of the a→b direction gets 2.5 m of apron
        if rng.random() < 0.25 and len(centre) > 60:
            m = slice(len(centre) // 4, 3 * len(centre) // 4)
            shoulders.append(strip(offset(centre[m], -half), offset(centre[m], -half - 2.5)))
        for direction, n_lanes in ((1, r.lanes_ab), (-1, r.lanes_ba)):
            path = centre if direction == 1 else centre[::-1]
            g = fid()
            groups[g] = []
            start, end = (r.a, r.b) if direction == 1 else (r.b, r.a)
            group_ends[g] = (start, end)
            for k in range(n_lanes):  # k = 0 is the leftmost lane, next to the centre line
                left, right = -k * r.width, -(k + 1) * r.width
                lane = Lane(fid(), offset(path, (left + right) / 2), r.width, r.speed, g, k)
                lb, rb = fid(), fid()
                boundaries.append((lb, LineString(offset(path, left)), 2 if k == 0 else 0))
                boundaries.append(
                    (rb, LineString(offset(path, right)), 1 if k == n_lanes - 1 else 0)
                )
                lane_bounds[lane.fid] = (lb, rb)
                lanes[lane.fid] = lane
                groups[g].append(lane.fid)
            for a_, b_ in zip(groups[g][:-1], groups[g][1:], strict=False):
                lanes[a_].right_fid, lanes[b_].left_fid = b_, a_
            if end in incoming:
                incoming[end].append(g)
            if start in outgoing:
                outgoing[start].append(g)
        # crosswalks and stop lines at the intersection ends of this road
        for n, at_start in ((r.a, True), (r.b, False)):
            if n not in isec_fid:
                continue
            i0 = 0 if at_start else len(centre) - 1
            inward = -1 if at_start else 1  # direction of travel towards the node
            h = _headings(centre)[i0]
            t = np.array([fnp.cos(h), fnp.sin(h)]) * inward
            mid = centre[i0] - t * (cw_width / 2 + 0.5)
            nrm = np.array([-t[1], t[0]])
            c = fid()
            poly = Polygon(
                [
                    mid + nrm * (half + 0.8) + t * cw_width / 2,
                    mid - nrm * (half + 0.8) + t * cw_width / 2,
                    mid - nrm * (half + 0.8) - t * cw_width / 2,
                    mid + nrm * (half + 0.8) - t * cw_width / 2,
                ]
            )
            crosswalks[c] = Crosswalk(
                c,
                poly,
                isec_fid[n],
                np.array([mid + nrm * (half + 1.6) * inward, mid - nrm * (half + 1.6) * inward]),
                r.idx,
                at_start,
            )
    # stop lines at the end of every incoming lane, before the crosswalk
    intersections: dict[int, Intersection] = {}
    for n in isec_nodes:
        poly = shapely.convex_hull(shapely.multipoints(np.array(end_points[n])))
        isec = Intersection(isec_fid[n], n, poly, signalised[n])
        kind = "TRAFFIC_LIGHT" if signalised[n] else "STOP_SIGN"
        for g in incoming[n]:
            for lf in groups[g]:
                lane = lanes[lf]
                sl = fid()
                s_stop = lane.length_m - cw_width - 1.5
                i = int(np.searchsorted(lane.s, s_stop))
                p, hh = (
                    lane.centre[min(i, len(lane.centre) - 1)],
                    lane.heading[min(i, len(lane.s) - 1)],
                )
                t = np.array([fnp.cos(hh), fnp.sin(hh)])
                nrm = np.array([-t[1], t[0]]) * lane.width_m / 2
                stop_lines[sl] = (
                    Polygon([p + nrm, p - nrm, p - nrm + t * 0.6, p + nrm + t * 0.6]),
                    kind,
                    lf,
                )
                lane.stop_line_fid = sl
                isec.stop_lines.append(sl)
        intersections[isec.fid] = isec
    # lane connectors
    lgc: dict[int, tuple[int, int, int]] = {}
    for n in isec_nodes:
        isec = intersections[isec_fid[n]]
        headings_in = {}
        for g in incoming[n]:
            last = lanes[groups[g][0]]
            headings_in[g] = last.heading[-1]
        # two signal phases by approach axis: approaches roughly parallel share a phase
        ref = headings_in[incoming[n][0]]
        for g, h in headings_in.items():
            isec.approaches[g] = int(abs(fnp.sin(_wrap(h - ref))) > 0.7)
        for gi in incoming[n]:
            lin = groups[gi]
            moves = {}  # turn → (out group, out lanes)
            for go in outgoing[n]:
                if group_ends[go][1] == group_ends[gi][0]:
                    continue  # no U-turns
                d = float(_wrap(lanes[groups[go][0]].heading[0] - lanes[lin[0]].heading[-1]))
                turn = "STRAIGHT" if abs(d) < np.radians(35) else ("LEFT" if d > 0 else "RIGHT")
                moves[turn] = (go, groups[go])
            pairs: dict[str, list[tuple[int, int]]] = {t: [] for t in moves}
            for turn, (_go, lout) in moves.items():
                if turn == "STRAIGHT":  # lane k → k; a lane drop merges into the last lane
                    pairs[turn] = [(lin[k], lout[min(k, len(lout) - 1)]) for k in range(len(lin))]
                elif turn == "LEFT":  # turn lanes: leftmost turns left, rightmost turns right
                    pairs[turn] = [(lin[0], lout[0])]
                else:
                    pairs[turn] = [(lin[-1], lout[-1])]
            # no lane may dead-end (e.g. the middle lane of a T-junction's stem): it turns too
            used = {a_ for ps in pairs.values() for a_, _ in ps}
            for k, lf in enumerate(lin):
                if lf in used:
                    continue
                turn = (
                    "LEFT"
                    if (k < len(lin) / 2 and "LEFT" in moves) or "RIGHT" not in moves
                    else "RIGHT"
                )
                lout = moves[turn][1]
                j = min(k, len(lout) - 1) if turn == "LEFT" else max(len(lout) - len(lin) + k, 0)
                pairs[turn].append((lf, lout[j]))
            for turn, (go, _lout) in moves.items():
                cg = fid()
                lgc[cg] = (gi, go, isec.fid)
                for a_, b_ in pairs[turn]:
                    la, lb_ = lanes[a_], lanes[b_]
                    line = bezier(la.centre[-1], la.heading[-1], lb_.centre[0], lb_.heading[0])
                    speed = (
                        la.speed_limit_mps if turn == "STRAIGHT" else min(la.speed_limit_mps, 8.9)
                    )
                    c = Lane(fid(), line, la.width_m, speed, cg, 0, True, a_, b_, turn, isec.fid)
                    lanes[c.fid] = c
                    la.successors.append(c.fid)
                    lb_.predecessors.append(c.fid)
                    c.successors, c.predecessors = [b_], [a_]
    # the intersection surface covers every connector's swept lane width
    for isec in intersections.values():
        # (vehicles' front corners swing out in turns: leave them room, as real maps do)
        swept = [
            shapely.buffer(LineString(c.centre), c.width_m / 2 + 1.2, cap_style="flat",
                           join_style="bevel")
            for c in lanes.values()
            if c.is_connector and c.intersection_fid == isec.fid
        ]
        closed = shapely.union_all([isec.polygon, *swept]).buffer(0.5, join_style="bevel")
        isec.polygon = closed.buffer(-0.5, join_style="bevel")
    # crosswalk intervals along lanes and connectors (for yielding to pedestrians)
    cw_tree = shapely.STRtree([c.polygon for c in crosswalks.values()])
    cw_ids = list(crosswalks)
    for lane in lanes.values():
        line = LineString(lane.centre)
        for j in cw_tree.query(line, predicate="intersects"):
            inter = line.intersection(crosswalks[cw_ids[j]].polygon)
            if inter.is_empty:
                continue
            ss = [line.project(shapely.Point(p)) for p in shapely.get_coordinates(inter)]
            lane.crosswalks.append((min(ss), max(ss), cw_ids[j]))
        lane.crosswalks.sort()
    carparks, spots = _carpark(roads, radius, rng)
    return RoadNetwork(
        style,
        lanes,
        groups,
        lgc,
        intersections,
        stop_lines,
        crosswalks,
        walkways,
        walk_paths,
        road_polys,
        carparks,
        spots,
        shoulders,
        boundaries,
        lane_bounds,
        group_ends,
    )


def _carpark(
    roads: list[_Road], radius: dict[int, float], rng: np.random.Generator
) -> tuple[list[Polygon], np.ndarray]:
    """A surface carpark beside the middle of one straight road, with rows of stalls.

    The road passes through the carpark (like a shopping-centre access road), so traffic on it
    is `on_carpark`; parked cars stand in the stalls.
    """
    straight = [r for r in roads if r.a in radius and r.b in radius]
    r = straight[int(rng.integers(len(straight)))]
    c = resample(r.centre)
    s = _arclength(c)
    m = (s > s[-1] * 0.3) & (s < s[-1] * 0.7)
    part = c[m]
    half = (r.lanes_ab + r.lanes_ba) * r.width / 2
    side = 1 if rng.random() < 0.5 else -1
    # the carpark covers the road and 30 m to one side, beyond its walkway
    poly = strip(
        offset(part, side * (half + 32.0)) if side > 0 else offset(part, half),
        offset(part, -half) if side > 0 else offset(part, -half - 32.0),
    )
    spots = []
    h = _headings(part)
    for row_off in (half + 8.0, half + 14.0, half + 24.0):
        row = offset(part, side * row_off)
        for i in range(3, len(row) - 3, 3):
            spots.append([row[i, 0], row[i, 1], h[i] + side * np.pi / 2])
    return [poly], np.array(spots)
