"""Reader of nuPlan log databases (one SQLite ``.db`` per log, nuplan-devkit's schema).

``read_log(path)`` returns a :class:`NuPlanLog`: polars frames of the lidar frame clock, the ego
pose per frame (rear axle, global frame, heading from the quaternion, velocity and acceleration
both in the body frame and rotated to the global frame), the agents' boxes joined with their
track's category, traffic-light states, scenes and scenario tags, plus ``issues``: odd rows that
were normalised or skipped, in words. ``read_log_meta(path)`` reads only the ``log`` row and the
frame count. The log types and ``summarize`` (what ``flora logs info`` prints) are in
`etl.nuplan.log`.

How it reads (a real log is ~1 GB):

- the file is opened read-only (``file:...?mode=ro``); only the columns listed in
  :data:`READ_COLUMNS` are selected (checked first with ``PRAGMA table_info``), fetched in
  batches straight into polars columns; every join (box → frame, box → track → category,
  frame → ego pose) is done in polars, so missing SQLite indexes do not matter (the devkit's
  test DB has none);
- tokens (BLOBs of any length: 8 bytes in released logs, 4 in the devkit fixture) become
  lowercase hex strings;
- blobs that hold Python pickles (``lidar.translation/rotation``, ``camera.*``) are never read.

Validation raises :class:`~common.errors.BadLogError` / :class:`~common.errors.SchemaError` naming
the file, the table/column, what was found and what was expected. Timestamp gaps are not fatal:
they are listed in ``issues`` and in ``frames.gap_after`` / ``frames.segment``, and windows must
not be built across them (:meth:`NuPlanLog.window_readiness`). See docs/architecture.md §6
(the log format) and docs/method.md §1 (windows).
"""

from __future__ import annotations

import logging
import math
import sqlite3
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import polars as pl

from common import fpnumpy as fnp
from common.errors import BadLogError, SchemaError
from etl.nuplan import schema
from etl.nuplan.log import LogMeta, NuPlanLog

logger = logging.getLogger(__name__)

#: Columns the reader selects, per table (a subset of ``etl.nuplan.schema``; nothing else is
#: touched).
READ_COLUMNS: dict[str, tuple[str, ...]] = {
    "log": ("token", "vehicle_name", "date", "timestamp", "logfile", "location", "map_version"),
    "lidar_pc": ("token", "ego_pose_token", "scene_token", "timestamp"),
    "ego_pose": ("token", "timestamp", "x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy",
                 "acceleration_x", "acceleration_y", "angular_rate_z"),
    "lidar_box": ("lidar_pc_token", "track_token", "x", "y", "yaw", "vx", "vy", "width",
                  "length", "height"),
    "track": ("token", "category_token"),
    "category": ("token", "name"),
    "scene": ("token", "name", "goal_ego_pose_token", "roadblock_ids"),
    "scenario_tag": ("lidar_pc_token", "type", "agent_track_token"),
    "traffic_light_status": ("lidar_pc_token", "lane_connector_id", "status"),
}
_AGENT_TABLES = ("lidar_box", "track", "category")
_INT_COLUMNS = frozenset({"timestamp", "lane_connector_id"})
_TEXT_COLUMNS = frozenset({"vehicle_name", "date", "logfile", "location", "map_version", "name",
                           "roadblock_ids", "type", "status"})
_SQLITE_MAGIC = b"SQLite format 3\x00"
_BATCH_ROWS = 250_000
#: A frame delta larger than this many median periods is a gap (no window may span it).
GAP_FACTOR = 1.5
#: |‖q‖ − 1| above this is reported (and the quaternion normalised).
_QUAT_TOL = 1e-6


# ------------------------------------------------------------------------------------------
# Pure functions of arrays (unit-testable without a database)
# ------------------------------------------------------------------------------------------


def quaternion_yaw(qw: np.ndarray, qx: np.ndarray, qy: np.ndarray, qz: np.ndarray) -> np.ndarray:
    """Yaw (heading about +z, rad, in (-π, π]) of unit quaternions (w, x, y, z)."""
    return fnp.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def body_to_global(
    lon: np.ndarray, lat: np.ndarray, heading: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Rotate body-frame vectors (x forward, y left) by ``heading`` into the global frame."""
    c, s = fnp.cos(heading), fnp.sin(heading)
    return c * lon - s * lat, s * lon + c * lat


def find_gaps(timestamps_us: np.ndarray, factor: float = GAP_FACTOR) -> tuple[float, np.ndarray]:
    """Median frame period (µs) of sorted timestamps, and ``gap_after`` per frame.

    ``gap_after[i]`` is True when the step from frame i to i+1 exceeds ``factor`` × the median.

    The median is taken over positive deltas (repeated timestamps are reported elsewhere); it is
    NaN when there are fewer than two distinct timestamps.
    """
    deltas = np.diff(timestamps_us.astype(np.int64))
    positive = deltas[deltas > 0]
    median = float(np.median(positive)) if positive.size else math.nan
    gap_after = np.zeros(timestamps_us.shape[0], dtype=bool)
    if positive.size:
        gap_after[:-1] = deltas > factor * median
    return median, gap_after


# ------------------------------------------------------------------------------------------
# SQLite access (the only I/O)
# ------------------------------------------------------------------------------------------


def _is_token(column: str) -> bool:
    return column == "token" or column.endswith("_token")


def _dtype(column: str) -> pl.DataType:
    if _is_token(column):
        return pl.Binary()
    if column in _INT_COLUMNS:
        return pl.Int64()
    if column in _TEXT_COLUMNS:
        return pl.String()
    return pl.Float64()


@contextmanager
def _connect(path: Path) -> Iterator[sqlite3.Connection]:
    """Open ``path`` read-only after checking it is an SQLite file; SQLite errors → BadLogError."""
    expected = "a nuPlan log database (SQLite)"
    if not path.exists():
        raise BadLogError(path, "no such file", expected=expected)
    if not path.is_file():
        raise BadLogError(path, "not a regular file", expected=expected)
    with path.open("rb") as fh:
        head = fh.read(len(_SQLITE_MAGIC))
    if not head:
        raise BadLogError(path, "empty file (0 bytes)", expected=expected)
    if head != _SQLITE_MAGIC:
        raise BadLogError(path, f"not an SQLite database (file starts with {head!r})",
                          expected=f"{expected} starting with {_SQLITE_MAGIC!r}")
    try:
        conn = sqlite3.connect(path.absolute().as_uri() + "?mode=ro", uri=True)
    except sqlite3.Error as exc:
        raise BadLogError(path, f"cannot open: {exc}", expected=expected) from exc
    try:
        yield conn
    except sqlite3.DatabaseError as exc:
        raise BadLogError(path, f"SQLite error: {exc}", expected=expected) from exc
    finally:
        conn.close()


def _check_schema(conn: sqlite3.Connection, path: Path, tables: Sequence[str]) -> None:
    """Every table in ``tables`` exists and has the columns the reader selects."""
    existing = {row[0] for row in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    for table in tables:
        if table not in existing:
            raise SchemaError(
                path, f"table missing (found tables: {', '.join(sorted(existing))})", table=table,
                expected=f"nuPlan table {table}({', '.join(schema.columns(table))})")
        found = [row[1] for row in conn.execute(f"PRAGMA table_info({table})")]
        missing = [c for c in READ_COLUMNS[table] if c not in found]
        if missing:
            raise SchemaError(path, f"column(s) {', '.join(missing)} missing "
                              f"(found: {', '.join(found)})", table=table, column=missing[0],
                              expected=f"columns {', '.join(schema.columns(table))}")


def _raise_bad_column(path: Path, table: str, columns: Sequence[str],
                      rows: list[tuple[Any, ...]], exc: Exception) -> NoReturn:
    """Name the column whose values polars could not read (as ``_dtype`` says)."""
    for name, values in zip(columns, zip(*rows, strict=True), strict=True):
        try:
            pl.Series(name, values, dtype=_dtype(name), strict=True)
        except (TypeError, ValueError, pl.exceptions.PolarsError):
            kinds = sorted({type(v).__name__ for v in values if v is not None})
            raise SchemaError(path, f"values of type {'/'.join(kinds)} cannot be read as "
                              f"{_dtype(name)}", table=table, column=name,
                              expected="nuPlan's column types") from exc
    raise SchemaError(path, f"rows cannot be read: {exc}", table=table) from exc


def _read_table(conn: sqlite3.Connection, path: Path, table: str) -> pl.DataFrame:
    """``SELECT`` the reader's columns of ``table`` in batches into polars; tokens → hex."""
    columns = READ_COLUMNS[table]
    select = ", ".join(f"CAST({c} AS BLOB)" if _is_token(c) else c for c in columns)
    cursor = conn.execute(f"SELECT {select} FROM {table}")
    parts: list[pl.DataFrame] = []
    dtypes = {c: _dtype(c) for c in columns}
    while rows := cursor.fetchmany(_BATCH_ROWS):
        try:
            parts.append(pl.DataFrame(rows, schema=dtypes, orient="row", strict=True))
        except (TypeError, ValueError, pl.exceptions.PolarsError) as exc:
            _raise_bad_column(path, table, columns, rows, exc)
    if parts:
        df = pl.concat(parts, rechunk=True)
    else:
        df = pl.DataFrame(schema={c: _dtype(c) for c in columns})
    tokens = [c for c in columns if _is_token(c)]
    logger.debug("%s: read %d rows of %s", path.name, df.height, table)
    return df.with_columns(pl.col(c).bin.encode("hex") for c in tokens)


def _check_unique(path: Path, df: pl.DataFrame, table: str, column: str = "token") -> None:
    dup = df.filter(pl.col(column).is_duplicated())
    if dup.height:
        values = dup[column].unique(maintain_order=True)
        raise BadLogError(path, f"{dup.height} rows share {values.len()} duplicated {column} "
                          f"value(s), e.g. {values[0]!r}", table=table, column=column,
                          expected="unique tokens")


def _read_meta(conn: sqlite3.Connection, path: Path) -> tuple[LogMeta, pl.DataFrame]:
    """The single ``log`` row and the raw ``lidar_pc`` table."""
    _check_schema(conn, path, ("log", "lidar_pc"))
    log = _read_table(conn, path, "log")
    if log.height != 1:
        raise BadLogError(path, f"{log.height} rows", table="log", expected="exactly one row")
    row = log.row(0, named=True)
    lidar_pc = _read_table(conn, path, "lidar_pc")
    ts = lidar_pc["timestamp"]
    meta = LogMeta(
        path=path, log_token=row["token"] or "", logfile=row["logfile"] or "",
        vehicle_name=row["vehicle_name"] or "", location=row["location"] or "",
        map_name=row["map_version"] or "", date=row["date"] or "",
        log_timestamp_us=row["timestamp"], n_frames=lidar_pc.height,
        start_timestamp_us=int(ts.min()) if ts.len() else None,  # type: ignore[arg-type]
        end_timestamp_us=int(ts.max()) if ts.len() else None,  # type: ignore[arg-type]
    )
    return meta, lidar_pc


# ------------------------------------------------------------------------------------------
# Table → frame conversions (polars in, polars out)
# ------------------------------------------------------------------------------------------


def _frames(path: Path, lidar_pc: pl.DataFrame, issues: list[str]) -> tuple[pl.DataFrame, float]:
    if lidar_pc.height == 0:
        raise BadLogError(path, "no rows", table="lidar_pc", expected="one row per lidar frame")
    _check_unique(path, lidar_pc, "lidar_pc")
    n_null = lidar_pc["timestamp"].null_count()
    if n_null:
        raise BadLogError(path, f"{n_null} NULL timestamps", table="lidar_pc", column="timestamp",
                          expected="INTEGER microseconds")
    frames = (
        lidar_pc.rename({"token": "lidar_pc_token", "timestamp": "timestamp_us"})
        .sort("timestamp_us", "lidar_pc_token")
        .with_row_index("frame_index")
        .with_columns(pl.col("frame_index").cast(pl.Int64))
    )
    ts = frames["timestamp_us"].to_numpy()
    median, gap_after = find_gaps(ts)
    n_repeat = int((np.diff(ts) == 0).sum())
    if n_repeat:
        issues.append(f"lidar_pc: {n_repeat} frames repeat the previous frame's timestamp; kept")
    if gap_after.any():
        idx = np.flatnonzero(gap_after)
        widest = idx[np.argmax(ts[idx + 1] - ts[idx])]
        issues.append(
            f"lidar_pc: {idx.size} timestamp gap(s) > {GAP_FACTOR}x the median period "
            f"{median / 1e3:.1f} ms (widest {(ts[widest + 1] - ts[widest]) / 1e6:.3f} s after "
            f"frame {widest}); frames split into {idx.size + 1} gap-free segments, windows must "
            "not span a gap")
    frames = frames.with_columns(
        pl.Series("gap_after", gap_after),
        pl.Series("segment", np.concatenate([[0], np.cumsum(gap_after[:-1])]).astype(np.int64)),
    ).select("frame_index", "lidar_pc_token", "timestamp_us", "scene_token", "ego_pose_token",
             "gap_after", "segment")
    return frames, median


def _ego(
    path: Path, frames: pl.DataFrame, ego_pose: pl.DataFrame, issues: list[str]
) -> pl.DataFrame:
    _check_unique(path, ego_pose, "ego_pose")
    joined = (
        frames.select("frame_index", "timestamp_us", "ego_pose_token")
        .join(ego_pose.with_columns(pl.lit(True).alias("_found")),
              left_on="ego_pose_token", right_on="token", how="left")
        .sort("frame_index")
    )
    lost = joined.filter(pl.col("_found").is_null())
    if lost.height:
        raise BadLogError(path, f"{lost.height} frames point to missing ego poses, first frame "
                          f"{lost['frame_index'][0]} "
                          f"(ego_pose_token {lost['ego_pose_token'][0]!r})",
                          table="lidar_pc", column="ego_pose_token",
                          expected="a token of table ego_pose")
    for column in READ_COLUMNS["ego_pose"][2:]:
        bad = joined.filter(~pl.col(column).is_finite().fill_null(False))
        if bad.height:
            raise BadLogError(path, f"{bad.height} non-finite value(s) (NaN/inf/NULL) used by "
                              f"frames, first at frame {bad['frame_index'][0]} (ego_pose token "
                              f"{bad['ego_pose_token'][0]!r})", table="ego_pose", column=column,
                              expected="finite numbers")
    q = joined.select("qw", "qx", "qy", "qz").to_numpy()  # [F, 4]
    norm = np.linalg.norm(q, axis=1)
    if (norm < 1e-12).any():
        first = int(np.flatnonzero(norm < 1e-12)[0])
        raise BadLogError(path, f"{int((norm < 1e-12).sum())} zero-norm quaternion(s), first at "
                          f"frame {first}", table="ego_pose", column="qw",
                          expected="a rotation quaternion (qw, qx, qy, qz) of norm 1")
    off = np.abs(norm - 1.0) > _QUAT_TOL
    if off.any():
        issues.append(f"ego_pose: {int(off.sum())} of {norm.size} quaternions are not unit "
                      f"(norm {norm.min():.4g}..{norm.max():.4g}); normalised")
    q = q / norm[:, None]
    heading = quaternion_yaw(q[:, 0], q[:, 1], q[:, 2], q[:, 3])
    v_lon, v_lat = joined["vx"].to_numpy(), joined["vy"].to_numpy()
    a_lon, a_lat = joined["acceleration_x"].to_numpy(), joined["acceleration_y"].to_numpy()
    vx, vy = body_to_global(v_lon, v_lat, heading)
    ax, ay = body_to_global(a_lon, a_lat, heading)
    return pl.DataFrame({
        "frame_index": joined["frame_index"], "timestamp_us": joined["timestamp_us"],
        "pose_timestamp_us": joined["timestamp"], "x": joined["x"], "y": joined["y"],
        "z": joined["z"], "heading": heading, "vx": vx, "vy": vy, "ax": ax, "ay": ay,
        "v_lon": v_lon, "v_lat": v_lat, "a_lon": a_lon, "a_lat": a_lat,
        "yaw_rate": joined["angular_rate_z"],
    })


_AGENT_SCHEMA = {"frame_index": pl.Int64, "track_token": pl.String, "category": pl.String,
                 "x": pl.Float64, "y": pl.Float64, "heading": pl.Float64, "vx": pl.Float64,
                 "vy": pl.Float64, "width": pl.Float64, "length": pl.Float64,
                 "height": pl.Float64}


def _agents(path: Path, frames: pl.DataFrame, boxes: pl.DataFrame, tracks: pl.DataFrame,
            categories: pl.DataFrame, issues: list[str]) -> pl.DataFrame:
    _check_unique(path, tracks, "track")
    _check_unique(path, categories, "category")
    n_raw = boxes.height
    boxes = boxes.join(frames.select("lidar_pc_token", "frame_index"), on="lidar_pc_token",
                       how="inner")
    if boxes.height < n_raw:
        issues.append(f"lidar_box: {n_raw - boxes.height} boxes point to missing lidar_pc "
                      "frames; dropped")
    tracks = tracks.join(categories.rename({"token": "category_token", "name": "category"}),
                         on="category_token", how="left")
    no_cat = tracks.filter(pl.col("category").is_null()).height
    if no_cat:
        issues.append(f"track: {no_cat} tracks point to missing categories; kept with category "
                      "None")
    n = boxes.height
    boxes = boxes.join(tracks.select(pl.col("token").alias("track_token"), "category"),
                       on="track_token", how="inner")
    if boxes.height < n:
        issues.append(f"lidar_box: {n - boxes.height} boxes point to missing tracks; dropped")
    finite = pl.all_horizontal(pl.col(c).is_finite().fill_null(False)
                               for c in ("x", "y", "yaw", "vx", "vy", "width", "length", "height"))
    n = boxes.height
    boxes = boxes.filter(finite)
    if boxes.height < n:
        issues.append(f"lidar_box: {n - boxes.height} boxes have non-finite (NaN/inf/NULL) "
                      "pose, velocity or size; dropped")
    unknown = boxes.filter(pl.col("category").is_not_null()
                           & ~pl.col("category").is_in(list(schema.CATEGORIES)))
    if unknown.height:
        names = sorted(unknown["category"].unique().to_list())
        issues.append(f"category: {unknown['track_token'].n_unique()} tracks "
                      f"({unknown.height} boxes) have names outside nuPlan's set: "
                      f"{', '.join(names)}; kept")
    return (boxes.rename({"yaw": "heading"}).select(list(_AGENT_SCHEMA))
            .sort("frame_index", "track_token"))


def _traffic_lights(frames: pl.DataFrame, lights: pl.DataFrame, issues: list[str]) -> pl.DataFrame:
    n_raw = lights.height
    lights = lights.join(frames.select("lidar_pc_token", "frame_index"), on="lidar_pc_token",
                         how="inner")
    if lights.height < n_raw:
        issues.append(f"traffic_light_status: {n_raw - lights.height} rows point to missing "
                      "lidar_pc frames; dropped")
    odd = lights.filter(~pl.col("status").is_in(list(schema.TRAFFIC_LIGHT_STATUS)).fill_null(True))
    if odd.height:
        issues.append(f"traffic_light_status: {odd.height} rows have a status outside "
                      f"{'/'.join(schema.TRAFFIC_LIGHT_STATUS)}; kept")
    return lights.select("frame_index", "lane_connector_id", "status").sort(
        "frame_index", "lane_connector_id")


def _scenes(
    path: Path, frames: pl.DataFrame, scene: pl.DataFrame, issues: list[str]
) -> pl.DataFrame:
    _check_unique(path, scene, "scene")
    per_scene = frames.group_by("scene_token").agg(
        pl.len().alias("n_frames"), pl.col("frame_index").min().alias("first_frame"),
        pl.col("frame_index").max().alias("last_frame"))
    orphans = frames.filter(~pl.col("scene_token").is_in(scene["token"].implode())
                            | pl.col("scene_token").is_null()).height
    if orphans:
        issues.append(f"lidar_pc: {orphans} frames have a scene_token not in table scene; kept")
    return (
        scene.rename({"token": "scene_token"})
        .with_columns(pl.col("roadblock_ids").fill_null("").str.strip_chars()
                      .str.split(" ").list.eval(pl.element().filter(pl.element() != "")))
        .join(per_scene, on="scene_token", how="left")
        .with_columns(pl.col("n_frames").fill_null(0).cast(pl.Int64))
        .sort("first_frame", "name", nulls_last=True)
    )


def _tags(frames: pl.DataFrame, tags: pl.DataFrame, issues: list[str]) -> pl.DataFrame:
    n_raw = tags.height
    tags = tags.join(frames.select("lidar_pc_token", "frame_index"), on="lidar_pc_token",
                     how="inner")
    if tags.height < n_raw:
        issues.append(f"scenario_tag: {n_raw - tags.height} tags point to missing lidar_pc "
                      "frames; dropped")
    return tags.select("lidar_pc_token", "frame_index", "type", "agent_track_token").sort(
        "frame_index", "type")


# ------------------------------------------------------------------------------------------
# Entry points
# ------------------------------------------------------------------------------------------


def read_log_meta(path: Path | str) -> LogMeta:
    """Read only the ``log`` row and the lidar_pc frame count/time span of ``path``."""
    path = Path(path)
    with _connect(path) as conn:
        meta, _ = _read_meta(conn, path)
    return meta


def read_log(path: Path | str, *, agents: bool = True) -> NuPlanLog:
    """Read a nuPlan log database. ``agents=False`` skips lidar_box/track/category (empty frame).

    Raises BadLogError/SchemaError (see module docstring); odd but usable rows end up in
    ``NuPlanLog.issues``, each also logged as a warning.
    """
    path = Path(path)
    issues: list[str] = []
    tables = [t for t in READ_COLUMNS if agents or t not in _AGENT_TABLES]
    with _connect(path) as conn:
        _check_schema(conn, path, tables)
        meta, lidar_pc = _read_meta(conn, path)
        frames, median = _frames(path, lidar_pc, issues)
        ego = _ego(path, frames, _read_table(conn, path, "ego_pose"), issues)
        if agents:
            agent_df = _agents(path, frames, _read_table(conn, path, "lidar_box"),
                               _read_table(conn, path, "track"),
                               _read_table(conn, path, "category"), issues)
        else:
            agent_df = pl.DataFrame(schema=_AGENT_SCHEMA)
        lights = _traffic_lights(frames, _read_table(conn, path, "traffic_light_status"), issues)
        scenes = _scenes(path, frames, _read_table(conn, path, "scene"), issues)
        tags = _tags(frames, _read_table(conn, path, "scenario_tag"), issues)
    for issue in issues:
        logger.warning("%s: %s", path, issue)
    return NuPlanLog(meta=meta, frames=frames, ego=ego, agents=agent_df, traffic_lights=lights,
                     scenes=scenes, tags=tags, median_period_us=median, issues=tuple(issues))
