"""The synthetic generator: determinism, nuPlan-schema round trip, map consistency, and an
expert that drives like one (no collisions, on the road, comfortable)."""

from __future__ import annotations

import hashlib
from collections import Counter
from pathlib import Path

import numpy as np
import shapely

from common.config import load_config
from etl.nuplan.db import read_log
from etl.nuplan.maps import load_map
from etl.synth.actors import EGO_FRONT, EGO_REAR, EGO_WIDTH
from etl.synth.stage import build_log_tables, run
from etl.synth.tags import NUPLAN_SCENARIO_TAGS
from etl.synth.towns import LOCATIONS, build_network

REPO = Path(__file__).resolve().parents[2]
MAPS = ["us-nv-las-vegas-strip", "us-pa-pittsburgh-hazelwood"]


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_same_seed_gives_identical_bytes(synth_dir: Path, tmp_path: Path) -> None:
    run(tmp_path, logs=2, seed=3, duration_s=45.0, locations=MAPS, workers=1, progress=False)
    for db in sorted((tmp_path / "logs").glob("*.db")):
        assert _sha(db) == _sha(synth_dir / "logs" / db.name), db.name
    for gpkg in sorted((tmp_path / "maps").rglob("map.gpkg")):
        assert _sha(gpkg) == _sha(synth_dir / "maps" / gpkg.relative_to(tmp_path / "maps"))


def test_other_seed_differs() -> None:
    _, a, _ = build_log_tables(MAPS[0], 0, 1, 0, 12.0)
    _, b, _ = build_log_tables(MAPS[0], 0, 2, 0, 12.0)
    assert not np.allclose(np.asarray(a["ego_pose"]["x"]), np.asarray(b["ego_pose"]["x"]))


def test_logs_read_back_as_nuplan(synth_dir: Path) -> None:
    dbs = sorted((synth_dir / "logs").glob("*.db"))
    assert len(dbs) == 4
    for db in dbs:
        log = read_log(db)
        assert log.map_name in MAPS and log.location == LOCATIONS[log.map_name].log_location
        assert abs(log.frame_rate_hz - 20.0) < 0.05 and log.can_build_windows()
        assert len(log.frames["lidar_pc_token"][0]) == 16  # 8-byte tokens as hex
        # speed from positions ≈ stored speed (body vx rotated to the global frame)
        e = log.ego
        t = e["timestamp_us"].to_numpy() / 1e6
        v_pos = np.hypot(np.diff(e["x"].to_numpy()), np.diff(e["y"].to_numpy())) / np.diff(t)
        v = np.hypot(e["vx"].to_numpy(), e["vy"].to_numpy())
        err = np.abs(v_pos - (v[1:] + v[:-1]) / 2)
        assert np.median(err) < 0.01 and np.percentile(err, 99) < 0.3 and err.max() < 1.5, db.name
        assert set(log.tags["type"].to_list()) <= set(NUPLAN_SCENARIO_TAGS)
        assert set(log.agents["category"].unique().to_list()) <= {
            "vehicle",
            "bicycle",
            "pedestrian",
            "traffic_cone",
            "barrier",
            "czone_sign",
            "generic_object",
        }
        roadblocks = {int(r) for ids in log.scenes["roadblock_ids"].to_list() for r in ids}
        m = load_map(synth_dir / "maps", log.map_name)
        known = set(m.lane_groups_polygons.fids.tolist()) | set(
            m.lane_group_connectors.fids.tolist()
        )
        assert roadblocks and roadblocks <= known


def _footprints(log) -> np.ndarray:
    e = log.ego
    x, y, h = (e[c].to_numpy() for c in ("x", "y", "heading"))
    c, s = np.cos(h), np.sin(h)
    return np.stack(
        [
            np.stack([x + c * lo - s * la, y + s * lo + c * la], -1)
            for lo, la in (
                (EGO_FRONT, EGO_WIDTH / 2),
                (EGO_FRONT, -EGO_WIDTH / 2),
                (-EGO_REAR, -EGO_WIDTH / 2),
                (-EGO_REAR, EGO_WIDTH / 2),
            )
        ],
        1,
    )


def test_expert_stays_on_the_road_and_never_collides(synth_dir: Path) -> None:
    for db in sorted((synth_dir / "logs").glob("*.db")):
        log = read_log(db)
        m = load_map(synth_dir / "maps", log.map_name)
        corners = _footprints(log)
        margin = m.drivable_signed_distance(corners.reshape(-1, 2)).reshape(-1, 4).min(1)
        assert margin.min() > -0.05, (db.name, margin.min())
        ag = log.agents
        fi = ag["frame_index"].to_numpy()
        ax, ay, ah = (ag[c].to_numpy() for c in ("x", "y", "heading"))
        half_l, half_w = ag["length"].to_numpy() / 2, ag["width"].to_numpy() / 2
        ca, sa = np.cos(ah), np.sin(ah)
        boxes = shapely.polygons(
            np.stack(
                [
                    np.stack(
                        [
                            ax + ca * lo * half_l - sa * la * half_w,
                            ay + sa * lo * half_l + ca * la * half_w,
                        ],
                        -1,
                    )
                    for lo, la in ((1, 1), (1, -1), (-1, -1), (-1, 1))
                ],
                1,
            )
        )
        d = shapely.distance(shapely.polygons(corners)[fi], boxes)
        assert d.min() > 0.0, (db.name, ag[int(np.argmin(d))])
        a_lon = log.ego["a_lon"].to_numpy()
        assert a_lon.min() > -4.0 and a_lon.max() < 2.0  # comfortable expert
        assert np.percentile(np.abs(log.ego["a_lat"].to_numpy()), 99) < 3.0


def test_generated_map_lane_graph_is_consistent(synth_dir: Path) -> None:
    net = build_network(MAPS[1], 3)
    m = load_map(synth_dir / "maps", MAPS[1])
    lanes = [ln for ln in net.lanes.values() if not ln.is_connector]
    conns = [ln for ln in net.lanes.values() if ln.is_connector]
    assert len(m.lanes_polygons.fids) == len(lanes) and len(m.lane_connectors.fids) == len(conns)
    for ln in lanes:  # every lane leads somewhere: no dead ends in the town
        assert sorted(m.successors(ln.fid)) == sorted(ln.successors) and ln.successors
    for c in conns:
        assert m.successors(c.fid) == [c.entry_lane_fid]
        assert m.predecessors(c.fid) == [c.exit_lane_fid]
    turns = Counter(c.turn for c in conns)
    assert turns["LEFT"] and turns["RIGHT"] and turns["STRAIGHT"]
    assert any(i.signalised for i in net.intersections.values())
    assert any(not i.signalised for i in net.intersections.values())
    limits = [ln.speed_limit_mps for ln in lanes]
    assert 8.0 <= min(limits) and max(limits) <= 20.5
    for layer in ("crosswalks", "walkways", "carpark_areas", "stop_polygons", "intersections"):
        assert len(m.layer(layer).fids) > 0, layer


def test_tags_cover_every_scenario_type(synth_dir: Path) -> None:
    cfg = load_config(REPO / "params.yaml")
    seen: Counter[str] = Counter()
    for db in sorted((synth_dir / "logs").glob("*.db")):
        for tag in read_log(db, agents=False).tags["type"].to_list():
            seen[cfg.scenarios.type_of(tag)] += 1
    assert None not in seen
    assert set(seen) == set(cfg.scenarios.types), seen
