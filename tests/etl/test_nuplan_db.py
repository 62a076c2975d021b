"""nuPlan log DB reader (etl.nuplan.db), writer (etl.nuplan.db_writer) and `flora logs info`."""

from __future__ import annotations

import json
import math
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from common.errors import BadLogError, SchemaError
from etl.nuplan import schema
from etl.nuplan.db import READ_COLUMNS, find_gaps, read_log, read_log_meta
from etl.nuplan.db_writer import LogWriteError, make_tokens, write_log
from etl.nuplan.log import summarize
from pipeline.cli import app

# The devkit fixture lives in ../shared (next to the repo), on purpose: it was written by
# nuplan-devkit's own minimal-DB generator, so reading it proves the reader follows the real schema.
FIXTURE = Path(__file__).parents[2].parent / "shared/fixtures/nuplan_devkit_minimal.db"

HZ, N_FRAMES, RADIUS_M, SPEED_MPS = 20.0, 200, 30.0, 8.0
X0, Y0 = 664_000.0, 3_997_000.0  # UTM-sized coordinates, as in real logs
T0_US = 1_622_548_800_000_000


@pytest.fixture(scope="module")
def devkit_db() -> Path:
    assert FIXTURE.is_file(), (
        f"devkit fixture missing: {FIXTURE} (expected ../shared/fixtures next to the repo; it is "
        "the only DB written by nuplan-devkit itself and proves the reader follows its schema)")
    return FIXTURE


def circle_tables(n: int = N_FRAMES, seed: int = 0) -> dict[str, dict[str, Any]]:
    """A hand-made log: ego drives counter-clockwise on a circle (R 30 m, 8 m/s) at 20 Hz,
    one vehicle and one pedestrian; lidar_pc rows stored in shuffled order."""
    t_s = np.arange(n) / HZ
    ts = T0_US + np.round(t_s * 1e6).astype(np.int64)
    omega = SPEED_MPS / RADIUS_M
    theta = omega * t_s
    heading = theta + np.pi / 2
    log_tok, lidar_tok = make_tokens(0, 1), make_tokens(7, 1)
    pose_tok, pc_tok, scene_tok = make_tokens(3, n), make_tokens(1, n), make_tokens(2, 2)
    track_tok, cat_tok = make_tokens(6, 2), make_tokens(9, len(schema.CATEGORIES))
    order = np.random.default_rng(seed).permutation(n)
    box_pc = [pc_tok[i] for i in range(n)] * 2
    return {
        "log": {"token": log_tok, "vehicle_name": ["veh-1"], "date": ["2021-06-01"],
                "timestamp": [T0_US], "logfile": ["2021.06.01.12.00.00_veh-1_00001"],
                "location": ["las_vegas"], "map_version": ["us-nv-las-vegas-strip"]},
        "ego_pose": {
            "token": pose_tok, "timestamp": ts + 100, "x": X0 + RADIUS_M * np.cos(theta),
            "y": Y0 + RADIUS_M * np.sin(theta), "z": np.zeros(n),
            "qw": np.cos(heading / 2), "qx": np.zeros(n), "qy": np.zeros(n),
            "qz": np.sin(heading / 2), "vx": np.full(n, SPEED_MPS), "vy": np.zeros(n),
            "vz": np.zeros(n), "acceleration_x": np.zeros(n),
            "acceleration_y": np.full(n, SPEED_MPS**2 / RADIUS_M), "acceleration_z": np.zeros(n),
            "angular_rate_x": np.zeros(n), "angular_rate_y": np.zeros(n),
            "angular_rate_z": np.full(n, omega), "epsg": np.full(n, 32611),
            "log_token": log_tok * n},
        "lidar": {"token": lidar_tok, "log_token": log_tok, "channel": ["MergedPointCloud"],
                  "model": ["model"]},
        "lidar_pc": {
            "token": [pc_tok[i] for i in order], "ego_pose_token": [pose_tok[i] for i in order],
            "lidar_token": lidar_tok * n,
            "scene_token": [scene_tok[int(i >= n // 2)] for i in order],
            "filename": [f"pc_{i}.pcd" for i in order], "timestamp": ts[order]},
        "category": {"token": cat_tok, "name": list(schema.CATEGORIES),
                     "description": [f"{c}." for c in schema.CATEGORIES]},
        "track": {"token": track_tok, "category_token": [cat_tok[0], cat_tok[2]],
                  "width": [2.0, 0.6], "length": [4.5, 0.6], "height": [1.6, 1.8]},
        "lidar_box": {
            "token": make_tokens(5, 2 * n), "lidar_pc_token": box_pc,
            "track_token": [track_tok[0]] * n + [track_tok[1]] * n,
            "x": np.concatenate([X0 + 50 + 10 * t_s, np.full(n, X0 - 5.0)]),
            "y": np.concatenate([np.full(n, Y0), np.full(n, Y0 + 3.0)]), "z": np.zeros(2 * n),
            "width": [2.0] * n + [0.6] * n, "length": [4.5] * n + [0.6] * n,
            "height": [1.6] * n + [1.8] * n, "vx": [10.0] * n + [0.0] * n,
            "vy": np.zeros(2 * n), "vz": np.zeros(2 * n), "yaw": np.zeros(2 * n),
            "confidence": np.ones(2 * n)},
        "scene": {"token": scene_tok, "log_token": log_tok * 2, "name": ["scene-a", "scene-b"],
                  "goal_ego_pose_token": [pose_tok[n // 2 - 1], pose_tok[n - 1]],
                  "roadblock_ids": ["101 102", "  103   104 105 "]},
        "scenario_tag": {"token": make_tokens(8, 3), "lidar_pc_token": [pc_tok[10], pc_tok[10],
                                                                         pc_tok[120]],
                         "type": ["following_lane_with_lead", "on_intersection",
                                  "starting_left_turn"],
                         "agent_track_token": [track_tok[0], None, None]},
        "traffic_light_status": {"token": make_tokens(4, n), "lidar_pc_token": pc_tok,
                                 "lane_connector_id": np.arange(n) % 3,
                                 "status": ["green", "red", "yellow", "unknown"] * (n // 4)},
    }


def write(tmp_path: Path, tables: dict[str, dict[str, Any]], name: str = "log.db") -> Path:
    return write_log(tmp_path / name, tables)


def execute(path: Path, *statements: str) -> None:
    """Doctor a written DB (to build the bad inputs a user might hand us)."""
    conn = sqlite3.connect(path)
    for stmt in statements:
        conn.execute(stmt)
    conn.commit()
    conn.close()


def assert_names(exc: BadLogError, path: Path, *words: str) -> None:
    msg = str(exc)
    assert str(path) in msg, msg
    for word in words:
        assert word in msg, f"{word!r} not in {msg!r}"


# ------------------------------------------------------------------------------------------
# The devkit's own DB
# ------------------------------------------------------------------------------------------


def test_devkit_fixture_is_read_and_windows_refused(devkit_db: Path) -> None:
    log = read_log(devkit_db)
    assert log.n_frames == 200 and log.frames["frame_index"].to_list() == list(range(200))
    assert all(len(t) == 8 for t in log.frames["lidar_pc_token"])  # 4-byte tokens → 8 hex chars
    assert log.frames["lidar_pc_token"].str.contains("^[0-9a-f]{8}$").all()
    assert log.ego.height == 200 and log.ego["heading"].is_finite().all()
    assert any("not unit" in i and "normalised" in i for i in log.issues)  # qw..qz = 3,4,5,6
    assert sorted(log.tags["type"].to_list()) == ["changing_lane", "following_lane_with_lead",
                                                  "following_lane_with_lead",
                                                  "starting_left_turn", "stationary_in_traffic"]
    assert log.tags["frame_index"].to_list() == [80, 100, 120, 120, 140]
    assert log.scenes.height == 10 and log.scenes["roadblock_ids"][0].to_list() == ["0", "1", "2"]
    assert log.scenes["n_frames"].to_list() == [20] * 10
    assert set(log.agents["category"]) == {"vehicle", "czone_sign"} and log.agents.height == 1000
    assert log.traffic_lights.height == 1000
    assert log.frame_rate_hz == pytest.approx(1.0) and log.gaps == []
    ready = log.window_readiness(80, 20.0)
    assert not ready.ok and not log.can_build_windows()
    assert "measured 1.0 Hz, expected 20 Hz" in ready.reason and "cannot be built" in ready.reason
    meta = read_log_meta(devkit_db)
    assert (meta.n_frames, meta.log_token, meta.map_name) == (200, "00000000", "map_version")


def test_read_columns_exist_in_shared_schema() -> None:
    for table, cols in READ_COLUMNS.items():
        assert set(cols) <= set(schema.columns(table)), table


# ------------------------------------------------------------------------------------------
# Writer → reader round trip (physical values)
# ------------------------------------------------------------------------------------------


def test_round_trip_circle(tmp_path: Path) -> None:
    path = write(tmp_path, circle_tables())
    log = read_log(path)
    assert log.issues == ()
    assert (log.location, log.map_name, log.vehicle_name) == ("las_vegas", "us-nv-las-vegas-strip",
                                                               "veh-1")
    assert log.frames["timestamp_us"].is_sorted() and log.n_frames == N_FRAMES
    assert all(len(t) == 16 for t in log.frames["lidar_pc_token"])  # 8-byte tokens
    assert log.frame_rate_hz == pytest.approx(HZ) and log.can_build_windows(80, HZ)
    assert log.window_readiness().n_window_starts == N_FRAMES - 80 + 1
    ego = log.ego
    t = (ego["timestamp_us"].to_numpy() - T0_US) / 1e6
    theta = SPEED_MPS / RADIUS_M * t
    np.testing.assert_allclose(ego["x"], X0 + RADIUS_M * np.cos(theta), atol=1e-6)
    dh = np.angle(np.exp(1j * (ego["heading"].to_numpy() - (theta + np.pi / 2))))
    np.testing.assert_allclose(dh, 0.0, atol=1e-9)
    # body (8, 0) m/s → global tangent of the circle; centripetal accel points at the centre
    np.testing.assert_allclose(ego["vx"], -SPEED_MPS * np.sin(theta), atol=1e-9)
    np.testing.assert_allclose(ego["vy"], SPEED_MPS * np.cos(theta), atol=1e-9)
    a_c = SPEED_MPS**2 / RADIUS_M
    np.testing.assert_allclose(ego["ax"], -a_c * np.cos(theta), atol=1e-9)
    np.testing.assert_allclose(ego["ay"], -a_c * np.sin(theta), atol=1e-9)
    np.testing.assert_allclose(ego["v_lon"], SPEED_MPS)
    # speed from positions (central differences) ≈ stored speed
    x, y = ego["x"].to_numpy(), ego["y"].to_numpy()
    fd_speed = np.hypot(np.gradient(x, t), np.gradient(y, t))[1:-1]
    np.testing.assert_allclose(fd_speed, np.hypot(ego["vx"], ego["vy"])[1:-1], rtol=1e-3)
    # agents joined with categories
    per_cat = summarize(log)["tracks_per_category"]
    assert per_cat == {"pedestrian": 1, "vehicle": 1} and log.agents.height == 2 * N_FRAMES
    car = log.agents.filter(category="vehicle")
    assert car["frame_index"].to_list() == list(range(N_FRAMES))
    np.testing.assert_allclose(car["x"].diff().drop_nulls(), 10.0 / HZ, atol=1e-6)
    # scenes, tags, lights
    assert log.scenes["roadblock_ids"].to_list() == [["101", "102"], ["103", "104", "105"]]
    assert log.scenes["first_frame"].to_list() == [0, N_FRAMES // 2]
    assert log.tags["frame_index"].to_list() == [10, 10, 120]
    assert log.tags["agent_track_token"].null_count() == 2
    assert log.traffic_lights["status"].to_list()[:4] == ["green", "red", "yellow", "unknown"]
    assert read_log(path, agents=False).agents.height == 0


def test_writer_is_deterministic_and_complete(tmp_path: Path) -> None:
    a, b = write(tmp_path, circle_tables(), "a.db"), write(tmp_path, circle_tables(), "b.db")
    assert a.read_bytes() == b.read_bytes()
    conn = sqlite3.connect(a)
    names = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    assert names == set(schema.LOG_TABLES)
    assert conn.execute("SELECT count(*) FROM image").fetchone() == (0,)
    conn.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.db", "b.db"]  # no temp files left


def test_writer_rejects_bad_tables_and_leaves_no_file(tmp_path: Path) -> None:
    with pytest.raises(LogWriteError, match=r"ego_pose.*column speed"):
        write(tmp_path, {"ego_pose": {"token": make_tokens(1, 2), "speed": [1.0, 2.0]}})
    with pytest.raises(LogWriteError, match=r"lidar_pc.*different lengths.*token=2.*timestamp=3"):
        write(tmp_path, {"lidar_pc": {"token": make_tokens(1, 2), "timestamp": [1, 2, 3]}})
    with pytest.raises(LogWriteError, match="NOT NULL"):  # lidar_pc.ego_pose_token left out
        write(tmp_path, {"lidar_pc": {"token": make_tokens(1, 2), "timestamp": [1, 2]}})
    assert list(tmp_path.iterdir()) == []


def test_writer_keeps_trailing_nul_bytes_of_numpy_tokens(tmp_path: Path) -> None:
    tokens = np.array([b"\x01\x00\x00\x00", b"\x02\x00\x00\x00"], dtype="S4")
    path = write(tmp_path, {"category": {"token": tokens, "name": ["vehicle", "bicycle"]}})
    conn = sqlite3.connect(path)
    assert [r[0] for r in conn.execute("SELECT hex(token) FROM category")] == ["01000000",
                                                                                 "02000000"]
    conn.close()


# ------------------------------------------------------------------------------------------
# Bad input: specific exceptions whose message names the file and the table/column
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("content", "words"), [
    (b"", ["empty file"]),
    (b"token,x\n1,2\n", ["not an SQLite database"]),
    (b"SQLite format 3\x00" + b"\x07" * 200, ["SQLite error", "not a database"]),  # corrupt
])
def test_not_sqlite(tmp_path: Path, content: bytes, words: list[str]) -> None:
    path = tmp_path / "log.db"
    path.write_bytes(content)
    with pytest.raises(BadLogError) as info:
        read_log(path)
    assert type(info.value) is BadLogError
    assert_names(info.value, path, *words)


def test_missing_table(tmp_path: Path) -> None:
    path = write(tmp_path, circle_tables())
    execute(path, "DROP TABLE track")
    with pytest.raises(SchemaError) as info:
        read_log(path)
    assert_names(info.value, path, "table track", "missing")
    assert read_log(path, agents=False).n_frames == N_FRAMES  # agents not asked for


def test_missing_column(tmp_path: Path) -> None:
    path = write(tmp_path, circle_tables())
    execute(path, "ALTER TABLE ego_pose DROP COLUMN qz")
    with pytest.raises(SchemaError) as info:
        read_log(path)
    assert_names(info.value, path, "table ego_pose", "column qz", "missing")


@pytest.mark.parametrize(("column", "value"), [("x", math.nan), ("qw", math.inf)])
def test_non_finite_pose(tmp_path: Path, column: str, value: float) -> None:
    tables = circle_tables()
    tables["ego_pose"][column][[5, 9]] = value  # NaN is stored by SQLite as NULL
    path = write(tmp_path, tables)
    with pytest.raises(BadLogError) as info:
        read_log(path)
    assert_names(info.value, path, "table ego_pose", f"column {column}", "2 non-finite",
                 "first at frame 5")


def test_wrong_column_type(tmp_path: Path) -> None:
    path = write(tmp_path, circle_tables())
    execute(path, "UPDATE ego_pose SET vy = 'fast' WHERE rowid = 3")
    with pytest.raises(SchemaError) as info:
        read_log(path)
    assert_names(info.value, path, "table ego_pose", "column vy", "str")


def test_zero_norm_quaternion(tmp_path: Path) -> None:
    tables = circle_tables()
    for q in ("qw", "qz"):
        tables["ego_pose"][q][3] = 0.0
    path = write(tmp_path, tables)
    with pytest.raises(BadLogError, match="zero-norm quaternion.*frame 3") as info:
        read_log(path)
    assert_names(info.value, path, "table ego_pose")


def test_timestamp_gap_is_reported_not_fatal(tmp_path: Path) -> None:
    tables = circle_tables()
    ts = tables["lidar_pc"]["timestamp"]
    tables["lidar_pc"]["timestamp"] = np.where(ts >= T0_US + 120 * 50_000, ts + 400_000, ts)
    log = read_log(write(tmp_path, tables))
    assert log.segments == [(0, 119), (120, N_FRAMES - 1)]
    assert log.gaps == [(119, pytest.approx(0.45))]
    assert log.frames["gap_after"].sum() == 1 and log.frames["gap_after"][119]
    assert any("1 timestamp gap" in i and "after frame 119" in i for i in log.issues)
    ready = log.window_readiness(80, HZ)
    assert ready.ok and ready.n_window_starts == (120 - 79) + (80 - 79)
    assert not log.can_build_windows(130, HZ)
    assert "longest gap-free run has 120 frames" in log.window_readiness(130, HZ).reason


def test_find_gaps() -> None:
    median, gap_after = find_gaps(np.array([0, 50, 100, 300, 350]))
    assert median == 50.0 and gap_after.tolist() == [False, False, True, False, False]


@pytest.mark.parametrize("table", ["lidar_pc", "ego_pose"])
def test_duplicate_tokens(tmp_path: Path, table: str) -> None:
    path = write(tmp_path, circle_tables())
    execute(path, f"CREATE TABLE t AS SELECT * FROM {table}", f"DROP TABLE {table}",
            f"ALTER TABLE t RENAME TO {table}",  # same columns, no PRIMARY KEY any more
            f"INSERT INTO {table} SELECT * FROM {table} LIMIT 1")
    with pytest.raises(BadLogError) as info:
        read_log(path)
    assert_names(info.value, path, f"table {table}", "column token", "duplicated")


@pytest.mark.parametrize("n_rows", [0, 2])
def test_log_row_count(tmp_path: Path, n_rows: int) -> None:
    tables = circle_tables()
    tables["log"] = {c: (v * 2 if c != "token" else make_tokens(0, 2))[:n_rows]
                     for c, v in tables["log"].items()}
    path = write(tmp_path, tables)
    with pytest.raises(BadLogError) as info:
        read_log(path)
    assert_names(info.value, path, "table log", f"{n_rows} rows", "exactly one row")


def test_frames_need_ego_poses_and_rows(tmp_path: Path) -> None:
    path = write(tmp_path, circle_tables())
    execute(path, "DELETE FROM ego_pose WHERE timestamp = (SELECT min(timestamp) FROM ego_pose)")
    with pytest.raises(BadLogError) as info:
        read_log(path)
    assert_names(info.value, path, "table lidar_pc", "column ego_pose_token", "first frame 0")
    execute(path, "DELETE FROM lidar_pc")
    with pytest.raises(BadLogError) as info:
        read_log(path)
    assert_names(info.value, path, "table lidar_pc", "no rows")


def test_odd_agent_rows_counted(tmp_path: Path) -> None:
    tables = circle_tables()
    tables["category"]["name"][2] = "alien"  # the pedestrian's category: unknown name, kept
    box = tables["lidar_box"]
    box["track_token"][:3] = make_tokens(99, 3)  # 3 boxes of a track that does not exist
    log = read_log(write(tmp_path, tables))
    assert log.agents.height == 2 * N_FRAMES - 3
    assert any("3 boxes point to missing tracks; dropped" in i for i in log.issues)
    assert any("1 tracks" in i and "alien" in i and "kept" in i for i in log.issues)
    assert summarize(log)["tracks_per_category"] == {"alien": 1, "vehicle": 1}


# ------------------------------------------------------------------------------------------
# flora logs info
# ------------------------------------------------------------------------------------------


def test_cli_logs_info(devkit_db: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    out = runner.invoke(app, ["logs", "info", str(devkit_db)])
    assert out.exit_code == 0, out.output
    for text in ("map_version", "200", "1.00 Hz", "cannot be built", "changing_lane: 1",
                 "vehicle: 3", "normalised"):
        assert text in out.stdout, text
    out = runner.invoke(app, ["logs", "info", str(devkit_db), "--json"])
    assert out.exit_code == 0, out.output
    info = json.loads(out.stdout)
    assert info["frames"] == 200 and info["frame_rate_hz"] == pytest.approx(1.0)
    assert info["tags"] == {"changing_lane": 1, "following_lane_with_lead": 2,
                            "starting_left_turn": 1, "stationary_in_traffic": 1}
    assert info["window_readiness"]["ok"] is False
    assert info["tracks_per_category"] == {"czone_sign": 2, "vehicle": 3}
    bad = tmp_path / "notes.db"
    bad.write_text("not a database\n")
    out = runner.invoke(app, ["logs", "info", str(bad)])
    assert out.exit_code == 1
    assert "not an SQLite database" in out.output and str(bad) in out.output
    assert "Traceback" not in out.output and len(out.output.strip().splitlines()) == 1
    assert isinstance(out.exception, SystemExit)  # typer.Exit(1), not a crash
