"""`flora synth`: synthetic nuPlan-format logs and maps, the pipeline's embedded default data.

For each location (``synth.locations``) one town is built (`etl.synth.towns`) and written as a
nuPlan GeoPackage map (`etl.synth.layers`, `etl.nuplan.map_writer`; geometry stored in WGS84
like the released maps, with the UTM zone as ``projectedCoordSystem``). Then N logs are
simulated (`etl.synth.traffic`), tagged (`etl.synth.tags`) and written as nuPlan log databases
(`etl.nuplan.db_writer`): 8-byte tokens, µs timestamps, 20 Hz lidar_pc frames, ego at the rear
axle with body-frame velocity/acceleration, agents as lidar_box ⋈ track ⋈ category, traffic
lights per frame, 20 s scenes with roadblock ids, scenario tags with real nuPlan names.

Deterministic for a seed: log ``i`` is simulated from ``(seed, i)`` alone, so logs can be made
in any order by any number of worker processes and come out byte-identical.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common import fpnumpy as fnp
from common.atomic import write_json
from etl.nuplan import schema
from etl.nuplan.db_writer import write_log
from etl.nuplan.map_writer import write_map
from etl.synth.actors import DT
from etl.synth.layers import to_layers
from etl.synth.tags import detect_tags
from etl.synth.towns import LOCATIONS, build_network
from etl.synth.traffic import simulate

logger = logging.getLogger(__name__)

SCENE_S = 20.0  # nuPlan scenes are ~20 s
# Geometry is stored in the town's projected CRS, not in WGS84 as released nuPlan maps are:
# PROJ's transform runs libm's trigonometry, whose last bits differ on CPUs without FMA, and
# the bytes must not (docs/architecture.md §8). The reader takes both (tests/etl cover WGS84).
STORAGE_CRS = None
VEHICLE_NAMES = ("veh-12", "veh-26", "veh-35", "veh-38", "veh-47")
_CATEGORY_DESCRIPTIONS = {
    "vehicle": "Includes all four or more wheeled vehicles, as well as trailers.",
    "bicycle": "Includes bicycles, motorcycles and tricycles.",
    "pedestrian": "All types of pedestrians.",
    "traffic_cone": "Cones that are temporarily placed to control the flow of traffic.",
    "barrier": "Solid barriers that can be either temporary or permanent.",
    "czone_sign": "Temporary signs that indicate construction zones.",
    "generic_object": "Animals, debris, pushable/pullable objects, permanent poles.",
}


@dataclass(frozen=True)
class LogSummary:
    name: str
    map_name: str
    frames: int
    duration_s: float
    tags: dict[str, int]
    tracks: dict[str, int]
    ego_mean_speed_mps: float


def log_name(seed: int, index: int) -> str:
    """A nuPlan-like log name: ``<date>.<time>_<vehicle>_<start>_<end>``."""
    rng = np.random.default_rng([seed, index, 7])
    month, day = int(rng.integers(5, 11)), int(rng.integers(1, 29))
    hh, mm, ss = int(rng.integers(8, 20)), int(rng.integers(0, 60)), int(rng.integers(0, 60))
    veh = VEHICLE_NAMES[int(rng.integers(len(VEHICLE_NAMES)))]
    a = int(rng.integers(0, 3000))
    b = a + 300 + index % 97
    return f"2021.{month:02d}.{day:02d}.{hh:02d}.{mm:02d}.{ss:02d}_{veh}_{a:05d}_{b:05d}"


def _tokens(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` distinct random 8-byte tokens (as uint8 [n, 8])."""
    raw = rng.integers(0, np.iinfo(np.int64).max, size=n, dtype=np.int64)
    while len(np.unique(raw)) < n:  # practically never
        raw = rng.integers(0, np.iinfo(np.int64).max, size=n, dtype=np.int64)
    return raw.astype(">i8").view(np.uint8).reshape(n, 8)


def _rows(tokens: np.ndarray, idx: np.ndarray) -> list[bytes | None]:
    return [bytes(tokens[i]) if i >= 0 else None for i in idx]


def build_log_tables(
    map_name: str, map_seed: int, seed: int, index: int, duration_s: float
) -> tuple[str, dict[str, dict], LogSummary]:
    """Simulate log ``index`` on the town of ``map_name``; return its nuPlan tables."""
    style = LOCATIONS[map_name]
    net = build_network(map_name, map_seed)
    rng = np.random.default_rng([seed, index])
    sim = simulate(net, rng, duration_s)
    tags = detect_tags(net, sim)
    name = log_name(seed, index)
    frames = sim.frames
    n = len(frames)
    tok = np.random.default_rng([seed, index, 1])

    # ---- clock: 20 Hz lidar frames, µs (poses are exact at these instants)
    start_us = 1_620_000_000_000_000 + int(rng.integers(0, 10**13))
    ts = start_us + np.arange(n, dtype=np.int64) * schema.FRAME_PERIOD_US

    # ---- ego: rear axle, body-frame velocity / acceleration
    ego = np.array([f.ego for f in frames])  # x, y, heading, v, a
    heading = np.unwrap(ego[:, 2])
    yaw_rate = np.gradient(heading) / DT
    yaw_rate = fnp.convolve(yaw_rate, np.ones(5) / 5, mode="same")
    a_lat = ego[:, 3] * yaw_rate
    log_tok, lidar_tok = _tokens(tok, 1), _tokens(tok, 1)
    pose_tok, pc_tok = _tokens(tok, n), _tokens(tok, n)
    n_scenes = max(1, math.ceil(n * DT / SCENE_S))
    scene_tok = _tokens(tok, n_scenes)
    scene_of = np.minimum((np.arange(n) * DT // SCENE_S).astype(int), n_scenes - 1)
    z = {"us-nv-las-vegas-strip": 610.0, "us-pa-pittsburgh-hazelwood": 240.0}.get(map_name, 10.0)
    tables: dict[str, dict] = {
        "log": {
            "token": [bytes(log_tok[0])],
            "vehicle_name": [name.split("_")[1]],
            "date": [name[:10]],
            "timestamp": [int(ts[0])],
            "logfile": [name],
            "location": [style.log_location],
            "map_version": [map_name],
        },
        "lidar": {
            "token": [bytes(lidar_tok[0])],
            "log_token": [bytes(log_tok[0])],
            "channel": ["MergedPointCloud"],
            "model": ["flora-synth"],
        },
        "ego_pose": {
            "token": pose_tok,
            "timestamp": ts,
            "x": ego[:, 0],
            "y": ego[:, 1],
            "z": np.full(n, z),
            "qw": fnp.cos(heading / 2),
            "qx": np.zeros(n),
            "qy": np.zeros(n),
            "qz": fnp.sin(heading / 2),
            "vx": ego[:, 3],
            "vy": np.zeros(n),
            "vz": np.zeros(n),
            "acceleration_x": ego[:, 4],
            "acceleration_y": a_lat,
            "acceleration_z": np.zeros(n),
            "angular_rate_x": np.zeros(n),
            "angular_rate_y": np.zeros(n),
            "angular_rate_z": yaw_rate,
            "epsg": np.full(n, style.epsg),
            "log_token": [bytes(log_tok[0])] * n,
        },
        "lidar_pc": {
            "token": pc_tok,
            "next_token": _rows(pc_tok, np.r_[np.arange(1, n), -1]),
            "prev_token": _rows(pc_tok, np.r_[-1, np.arange(n - 1)]),
            "ego_pose_token": pose_tok,
            "lidar_token": [bytes(lidar_tok[0])] * n,
            "scene_token": scene_tok[scene_of],
            "filename": [f"{name}/MergedPointCloud/{bytes(t).hex()}.pcd" for t in pc_tok],
            "timestamp": ts,
        },
    }

    # ---- scenes: 20 s each, roadblocks the ego drives through (and the next one)
    groups = np.array([net.lanes[f.ego_lane].lane_group_fid for f in frames])
    scene_rows = {
        "token": scene_tok,
        "log_token": [bytes(log_tok[0])] * n_scenes,
        "name": [f"scene-{i:04d}" for i in range(n_scenes)],
        "goal_ego_pose_token": [],
        "roadblock_ids": [],
    }
    for k in range(n_scenes):
        idx = np.flatnonzero(scene_of == k)
        after = groups[idx[-1] + 1 :]
        seq = list(dict.fromkeys(groups[idx].tolist() + after[:1].tolist()))
        nxt = [g for g in dict.fromkeys(after.tolist()) if g not in seq][:1]
        scene_rows["roadblock_ids"].append(" ".join(str(g) for g in seq + nxt))
        scene_rows["goal_ego_pose_token"].append(bytes(pose_tok[idx[-1]]))
    tables["scene"] = scene_rows

    # ---- agents: tracks, boxes linked along each track
    cats = list(schema.CATEGORIES)
    cat_tok = _tokens(tok, len(cats))
    tables["category"] = {
        "token": cat_tok,
        "name": cats,
        "description": [_CATEGORY_DESCRIPTIONS[c] for c in cats],
    }
    rows = [(i, *ag) for i, f in enumerate(frames) for ag in f.agents]
    uid = np.array([r[1] for r in rows], dtype=np.int64)
    order = np.lexsort((np.array([r[0] for r in rows]), uid))  # by track, then frame
    rows = [rows[i] for i in order]
    uid = uid[order]
    fi = np.array([r[0] for r in rows], dtype=np.int64)
    uids, first = np.unique(uid, return_index=True)
    track_tok = _tokens(tok, len(uids))
    track_of = np.searchsorted(uids, uid)
    box_tok = _tokens(tok, len(rows))
    same_next = np.r_[(uid[1:] == uid[:-1]) & (fi[1:] == fi[:-1] + 1), False]
    same_prev = np.r_[False, same_next[:-1]]
    ar = np.arange(len(rows))
    info = {r[1]: r for r in (rows[i] for i in first)}
    tables["track"] = {
        "token": track_tok,
        "category_token": [bytes(cat_tok[cats.index(info[u][2])]) for u in uids],
        "width": [info[u][9] for u in uids],
        "length": [info[u][8] for u in uids],
        "height": [info[u][10] for u in uids],
    }
    col = np.array([r[3:11] for r in rows], dtype=float).reshape(-1, 8)  # x y h vx vy l w h
    tables["lidar_box"] = {
        "token": box_tok,
        "lidar_pc_token": pc_tok[fi],
        "track_token": track_tok[track_of],
        "next_token": _rows(box_tok, np.where(same_next, ar + 1, -1)),
        "prev_token": _rows(box_tok, np.where(same_prev, ar - 1, -1)),
        "x": col[:, 0],
        "y": col[:, 1],
        "z": np.full(len(rows), z + 0.8),
        "width": col[:, 6],
        "length": col[:, 5],
        "height": col[:, 7],
        "vx": col[:, 3],
        "vy": col[:, 4],
        "vz": np.zeros(len(rows)),
        "yaw": col[:, 2],
        "confidence": np.round(rng.uniform(0.6, 1.0, len(rows)), 3),
    }

    # ---- traffic lights and scenario tags
    tl = [(i, c, s) for i, f in enumerate(frames) for c, s in f.lights]
    tables["traffic_light_status"] = {
        "token": _tokens(tok, len(tl)),
        "lidar_pc_token": pc_tok[[i for i, _, _ in tl]],
        "lane_connector_id": [c for _, c, _ in tl],
        "status": [s for _, _, s in tl],
    }
    uid_track = dict(zip(uids.tolist(), range(len(uids)), strict=True))
    tables["scenario_tag"] = {
        "token": _tokens(tok, len(tags)),
        "lidar_pc_token": pc_tok[[t for t, _, _ in tags]],
        "type": [name_ for _, name_, _ in tags],
        "agent_track_token": [
            bytes(track_tok[uid_track[a]]) if a in uid_track else None for _, _, a in tags
        ],
    }
    summary = LogSummary(
        name,
        map_name,
        n,
        n * DT,
        dict(Counter(t for _, t, _ in tags)),
        dict(Counter(info[u][2] for u in uids)),
        float(ego[:, 3].mean()),
    )
    return name, tables, summary


def _make_log(args: tuple) -> LogSummary:
    """Worker: simulate and write one log (spawn-safe top-level function)."""
    out_dir, map_name, map_seed, seed, index, duration_s = args
    name, tables, summary = build_log_tables(map_name, map_seed, seed, index, duration_s)
    write_log(Path(out_dir) / f"{name}.db", tables)
    return summary


def write_maps(maps_dir: Path, locations: list[str], seed: int) -> list[Path]:
    """Write the GeoPackage map of each location (and the maps-root version JSON)."""
    paths = []
    for map_name in locations:
        style = LOCATIONS[map_name]
        net = build_network(map_name, seed)
        paths.append(
            write_map(
                maps_dir,
                map_name,
                style.map_version,
                to_layers(net),
                crs=f"EPSG:{style.epsg}",
                storage_crs=STORAGE_CRS,
            )
        )
    return paths


def run(
    out_dir: Path,
    *,
    logs: int,
    seed: int,
    duration_s: float,
    locations: list[str],
    first_log: int = 0,
    workers: int = 1,
    progress: bool = True,
    backend: str = "process",
    ray_address: str | None = None,
) -> list[LogSummary]:
    """Write ``out_dir/maps/…`` and ``out_dir/logs/*.db``; returns one summary per log.

    The logs are numbers ``first_log … first_log + logs − 1`` of the seed's towns: another
    range gives other logs in the same towns (held-out logs). Logs already in ``out_dir/logs``
    that this run would not write are removed, so the directory always holds exactly this
    configuration's logs.
    """
    from common.pool import map_jobs

    unknown = [m for m in locations if m not in LOCATIONS]
    if unknown:
        raise ValueError(
            f"synth.locations: unknown location(s) {unknown}; expected any of {sorted(LOCATIONS)}"
        )
    out_dir = Path(out_dir)
    log_dir, maps_dir = out_dir / "logs", out_dir / "maps"
    log_dir.mkdir(parents=True, exist_ok=True)
    write_maps(maps_dir, locations, seed)
    indices = range(first_log, first_log + logs)
    jobs = [(str(log_dir), locations[i % len(locations)], seed, seed, i, duration_s)
            for i in indices]
    wanted = {f"{log_name(seed, i)}.db" for i in indices}
    for stale in log_dir.glob("*.db"):
        if stale.name not in wanted:
            stale.unlink()
    summaries: list[LogSummary] = map_jobs(_make_log, jobs, workers, "synth logs", progress,
                                           backend=backend, ray_address=ray_address)
    summaries.sort(key=lambda s: s.name)
    manifest = {
        "generator": "flora synth",
        "seed": seed,
        "logs": logs,
        "first_log": first_log,
        "duration_s": duration_s,
        "locations": locations,
        "tags": dict(sorted(sum((Counter(s.tags) for s in summaries), Counter()).items())),
        "per_log": [s.__dict__ for s in summaries],
    }
    write_json(out_dir / "synth_manifest.json", manifest)
    return summaries


