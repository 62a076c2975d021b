"""Benchmark: `signals_for` on 15 candidate plans vs a straightforward shapely loop, and the
ETL's throughput in windows/s per core. One command, one table, ratios from the same run:

    .venv/bin/python benchmarks/bench_signals.py [--logs DIR --maps DIR] [--repeats 50] [--quick]

The candidates are PDM-like: 5 speed fractions × 3 lateral offsets around the logged ego path
of real windows from the synthetic logs. The shapely baseline loops over candidates and steps
and computes only the geometric core (footprint vs drivable area / intersections / crosswalks /
carparks, lane association, box distances and overlap with every agent): it is a lower bound
of what a loop computing all channels would cost, so the ratio is conservative.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import shapely

from common.config import FloraConfig, load_config
from etl.nuplan.db import read_log
from etl.nuplan.maps import load_map
from features.etl import run as etl_run
from features.scenes import ego_plan, log_scene
from features.signals import Plans, footprint_corners, signals_for

REPO = Path(__file__).resolve().parents[1]


def candidates(expert: Plans, dt: float) -> Plans:
    """15 plans: speed fractions {0.2 … 1.0} of the expert's × lateral offsets {−1, 0, +1} m."""
    xs, ys, hs, vs, accs = [], [], [], [], []
    t = expert.x.shape[1]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(expert.x[0]), np.diff(expert.y[0])))])
    for frac in (0.2, 0.4, 0.6, 0.8, 1.0):
        v = np.full(t, max(expert.speed[0].mean(), 1.0) * frac / 0.6)
        s_new = np.minimum(np.cumsum(v) * dt, s[-1] + 1e-6)
        x = np.interp(s_new, s + np.arange(t) * 1e-9, expert.x[0])
        y = np.interp(s_new, s + np.arange(t) * 1e-9, expert.y[0])
        h = np.interp(s_new, s + np.arange(t) * 1e-9, np.unwrap(expert.heading[0]))
        for off in (-1.0, 0.0, 1.0):
            xs.append(x - off * np.sin(h))
            ys.append(y + off * np.cos(h))
            hs.append(h)
            vs.append(v)
            accs.append(np.zeros(t))
    return Plans(*(np.stack(a) for a in (xs, ys, hs, vs, accs)))


def shapely_loop(scene, plans: Plans, m) -> np.ndarray:
    """The straightforward way: per candidate, per step, shapely objects and queries."""
    da = m.drivable_area
    regions = [m.region(r) for r in ("intersections", "crosswalks", "carpark_areas")]
    a = scene.agents
    corners = footprint_corners(plans)
    out = np.zeros((plans.x.shape[0], plans.x.shape[1], 4 + len(regions)))
    for n in range(plans.x.shape[0]):
        for t in range(plans.x.shape[1]):
            foot = shapely.Polygon(corners[n, t])
            inside = da.polygon.covers(foot)
            out[n, t, 0] = (1 if inside else -1) * foot.exterior.distance(da.boundary)
            for k, reg in enumerate(regions):
                out[n, t, 1 + k] = foot.distance(reg.polygon)
            node = m.lanes_at(
                np.array([[plans.x[n, t], plans.y[n, t]]]), np.array([plans.heading[n, t]])
            )
            out[n, t, 4] = node[0]
            best, hit = np.inf, 0.0
            for j in np.flatnonzero(a.valid[t]):
                c, s = np.cos(a.heading[t, j]), np.sin(a.heading[t, j])
                hl, hw = a.length[j] / 2, a.width[j] / 2
                box = shapely.Polygon(
                    [
                        (a.x[t, j] + c * lo - s * la, a.y[t, j] + s * lo + c * la)
                        for lo, la in ((hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw))
                    ]
                )
                d = foot.distance(box)
                best = min(best, d)
                hit = max(hit, float(foot.intersects(box)))
            out[n, t, 5], out[n, t, 6] = best, hit
    return out


def time_it(fn, repeats: int) -> np.ndarray:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return np.array(times) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--logs", type=Path, default=REPO / "data/synth/logs")
    ap.add_argument("--maps", type=Path, default=REPO / "data/synth/maps")
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--windows", type=int, default=6, help="scenes to score")
    ap.add_argument(
        "--quick", action="store_true", help="the signals_for row only (no shapely loop, no ETL)"
    )
    args = ap.parse_args()
    cfg = load_config(REPO / "params.yaml")
    dbs = sorted(args.logs.glob("*.db"))
    if not dbs:
        raise SystemExit(f"{args.logs}: no logs; run `flora synth` (or `dvc repro synth`) first")
    dt = 1.0 / cfg.etl.hz
    steps = cfg.etl.window_steps
    rows = []
    fast_all, slow_all, sizes = [], [], []
    for k in range(args.windows):
        log = read_log(dbs[k % len(dbs)])
        m = load_map(args.maps, log.map_name)
        first = 200 + 300 * (k // len(dbs))
        scene = log_scene(log, m, first, steps, log.scenes["roadblock_ids"][0].to_list(), dt)
        plans = candidates(ego_plan(log, first, steps), dt)
        signals_for(scene, plans)  # warm the map index (built once per map)
        fast_all.append(time_it(lambda s=scene, p=plans: signals_for(s, p), args.repeats))
        if not args.quick:
            slow_all.append(time_it(lambda s=scene, p=plans, mm=m: shapely_loop(s, p, mm), 1))
        sizes.append(scene.agents.num_agents)
    fast = np.concatenate(fast_all)
    rows.append(
        (
            "signals_for, 15 plans × 80 steps (all 62 channels)",
            np.median(fast),
            np.percentile(fast, 99),
            "1.0×",
        )
    )
    if not args.quick:
        rows += slower_rows(cfg, args, dbs, fast, np.concatenate(slow_all))
    print(
        f"\nscenes: {args.windows} windows with {min(sizes)}–{max(sizes)} agents; "
        f"{args.repeats} repeats each\n"
    )
    print(f"| {'case':72s} | {'p50 ms':>9s} | {'p99 ms':>9s} | {'ratio / rate':>28s} |")
    print(f"|{'-' * 74}|{'-' * 11}|{'-' * 11}|{'-' * 30}|")
    for name, p50, p99, ratio in rows:
        p99s = "" if np.isnan(p99) else f"{p99:9.2f}"
        print(f"| {name:72s} | {p50:9.2f} | {p99s:>9s} | {ratio:>28s} |")
    print("\ntargets: signals_for p50 ≤ 5 ms and ≥ 10× the shapely loop; ETL ≥ 500 windows/s/core")


def slower_rows(
    cfg: FloraConfig, args: argparse.Namespace, dbs: list[Path], fast: np.ndarray, slow: np.ndarray
) -> list[tuple[str, float, float, str]]:
    """The shapely loop's row and the ETL's (one worker, and one scene per window)."""
    dt = 1.0 / cfg.etl.hz
    steps = cfg.etl.window_steps
    rows = []
    rows.append(
        (
            "shapely loop, same plans (geometric core only)",
            np.median(slow),
            np.percentile(slow, 99),
            f"{np.median(slow) / np.median(fast):.0f}× slower",
        )
    )
    # ETL throughput on one core: windows/s
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        sub = Path(tmp) / "logs"
        sub.mkdir()
        for db in dbs[:4]:
            (sub / db.name).symlink_to(db)
        t0 = time.perf_counter()
        manifest = etl_run(
            cfg,
            logs_dir=sub,
            maps_dir=args.maps,
            out_dir=Path(tmp) / "pred",
            workers=1,
            progress=False,
        )
        wall = time.perf_counter() - t0
        windows = sum(sum(v.values()) for v in manifest["counts"].values())
        # the same windows scored one scene per window (no sharing of a log's computation)
        log = read_log(dbs[0])
        m = load_map(args.maps, log.map_name)
        ids = log.scenes["roadblock_ids"][0].to_list()
        starts = range(0, 600, cfg.etl.stride)
        t1 = time.perf_counter()
        for f in starts:
            signals_for(log_scene(log, m, f, steps, ids, dt), ego_plan(log, f, steps))
        per_window = (time.perf_counter() - t1) / len(starts)
    etl_rate = windows / wall
    rows.append(
        (
            f"ETL, 1 worker: {windows} windows of 4 logs (read, scenes, signals, Parquet)",
            wall * 1e3,
            float("nan"),
            f"{etl_rate:.0f} windows/s",
        )
    )
    rows.append(
        (
            "baseline: one scene + signals_for per window (no per-log sharing)",
            per_window * 1e3,
            float("nan"),
            f"{1 / per_window:.0f} windows/s ({etl_rate * per_window:.1f}× less)",
        )
    )
    return rows


if __name__ == "__main__":
    main()
