"""Benchmark features.geometry.MapIndex against the exact shapely / NuPlanMap queries.

Builds the index of one map (build times per part), then times, on the same points in the
same run, each query of the index and its reference: signed distances (`Region.
signed_distance`, shapely STRtree + GEOS) and lane association (`NuPlanMap.lanes_at` +
`project_to_baseline`). Points: ``--points`` (default 4,800 = 15 plans × 80 steps × 4
corners) scattered around lane centre lines, headings along the lanes.

    .venv/bin/python benchmarks/bench_geometry.py [--maps DIR] [--map NAME] [--points N]

Without ``--maps`` it uses data/synth/maps when present, else generates the map (seed 0) in
a temporary folder.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from etl.nuplan.maps import NuPlanMap, load_map  # noqa: E402
from etl.synth.stage import write_maps  # noqa: E402
from features.geometry import LOCATE_RADIUS_M, REGION_CAPS_M, MapIndex  # noqa: E402

REGIONS = ("drivable", "intersections", "crosswalks", "carpark_areas")


def p50_ms(fn: Callable[[], object], repeat: int) -> float:
    """Median wall time of fn() in milliseconds (after one warm-up call)."""
    fn()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def points_near_roads(index: MapIndex, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Points within a few metres of lane centre lines and headings along the lanes."""
    rng = np.random.default_rng(seed)
    sample = rng.integers(0, len(index.sample_s), count)
    heading = index.sample_heading[sample]
    lateral = rng.normal(0.0, 1.5, count)
    xy = index.sample_xy[sample] + lateral[:, None] * np.column_stack(
        [-np.sin(heading), np.cos(heading)]
    )
    return xy + rng.normal(0.0, 0.3, (count, 2)), heading + rng.normal(0.0, 0.1, count)


def open_map(maps: Path | None, name: str, tmp: Path) -> NuPlanMap:
    if maps is None:
        maps = REPO / "data" / "synth" / "maps"
        if not (maps / name).is_dir():
            maps = tmp / "maps"
            write_maps(maps, [name], 0)
    return load_map(maps, name)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=Path, default=None, help="nuPlan maps root")
    parser.add_argument("--map", default="us-nv-las-vegas-strip", help="map name")
    parser.add_argument("--points", type=int, default=4800)
    parser.add_argument("--repeat", type=int, default=50, help="timed calls of the index")
    parser.add_argument("--repeat-reference", type=int, default=5, help="of the references")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        m = open_map(args.maps, args.map, Path(tmp))
        for region in REGIONS:  # the references' own caches, not part of the index
            (m.drivable_area if region == "drivable" else m.region(region))
        m.node_tree  # noqa: B018

        start = time.perf_counter()
        index = MapIndex(m)
        build = {"lanes, events, successors": time.perf_counter() - start}
        for region in REGIONS:
            start = time.perf_counter()
            index.region_grid(region)
            build[f"{region} grid (cap {REGION_CAPS_M[region]:g} m)"] = time.perf_counter() - start
        print(
            f"map {m.name}: {m.n_lanes} lanes, {m.n_nodes - m.n_lanes} connectors, "
            f"{len(index.sample_s)} baseline samples"
        )
        print("\n| build | s |\n|---|---:|")
        for part, seconds in build.items():
            print(f"| {part} | {seconds:.2f} |")
        print(f"| **total** | **{sum(build.values()):.2f}** |")

        xy, heading = points_near_roads(index, args.points, seed=0)
        print(
            f"\n{args.points} points near roads; p50 of {args.repeat} calls (index) and "
            f"{args.repeat_reference} (reference), same run\n"
        )
        print("| query | index ms | reference ms | speed-up | accuracy |\n|---|---:|---:|---:|---|")
        for region in REGIONS:
            exact = m.drivable_area if region == "drivable" else m.region(region)
            cap = REGION_CAPS_M[region]
            ours = p50_ms(lambda r=region: index.signed_distance(r, xy), args.repeat)
            ref = p50_ms(lambda e=exact: e.signed_distance(xy), args.repeat_reference)
            want = np.clip(exact.signed_distance(xy), -cap, cap)
            error = np.abs(index.signed_distance(region, xy) - want).max()
            inside = int((np.abs(want) < cap).sum())
            print(
                f"| signed_distance {region} | {ours:.3f} | {ref:.1f} | {ref / ours:.0f}× | "
                f"max err {error:.1e} m ({inside} within ±{cap:g} m) |"
            )

        def reference_locate() -> None:
            node = m.lanes_at(xy, heading_rad=heading)
            m.project_to_baseline(node, xy)

        ours = p50_ms(lambda: index.locate(xy, heading), args.repeat)
        ref = p50_ms(reference_locate, args.repeat_reference)
        fix = index.locate(xy, heading)
        want = m.lanes_at(xy, heading_rad=heading)
        in_lane = want >= 0
        agree = fix.node[in_lane] == want[in_lane]
        ok = (fix.node == want) & in_lane
        s, lateral, _ = m.project_to_baseline(want[ok], xy[ok])
        error = max(np.abs(fix.s[ok] - s).max(), np.abs(fix.lateral[ok] - lateral).max())
        print(
            f"| locate (vs lanes_at + project_to_baseline) | {ours:.3f} | {ref:.1f} | "
            f"{ref / ours:.0f}× | same node for {agree.mean():.2%} of the {in_lane.sum()} "
            f"points in a lane, s/lateral max err {error:.1e} m there; "
            f"{int((fix.node[~in_lane] >= 0).sum())} of {int((~in_lane).sum())} points "
            f"in no lane get one within {LOCATE_RADIUS_M:g} m |"
        )

        node, s = fix.node, fix.s
        route = index.route_mask([str(r) for r in dict.fromkeys(index.roadblock_fid[:20])])
        for label, fn in [
            ("lane_frame", lambda: index.lane_frame(node, s)),
            ('dist_ahead "stop_line"', lambda: index.dist_ahead("stop_line", node, s)),
            (
                'dist_ahead "crosswalk" (route)',
                lambda: index.dist_ahead("crosswalk", node, s, route_mask=route),
            ),
            ("route_dist_to_end", lambda: index.route_dist_to_end(route, node, s)),
            ("next_connector", lambda: index.next_connector(node)),
            ("curvature_ahead", lambda: index.curvature_ahead(fix.sample)),
        ]:
            print(f"| {label} | {p50_ms(fn, args.repeat):.3f} | – | – | – |")


if __name__ == "__main__":
    main()
