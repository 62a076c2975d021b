"""One nuPlan log in memory: the ``log`` row (`LogMeta`), the log's polars frames (`NuPlanLog`),
whether windows can be cut from it (`WindowReadiness`), and the summary ``flora logs info``
prints. `etl.nuplan.db` reads them from a log database."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from etl.nuplan import schema

#: Measured frame rate must be within this fraction of the expected one to build windows.
RATE_TOLERANCE = 0.1
#: Default window length (docs/method.md §1: 80 steps at 20 Hz).
WINDOW_STEPS = 80


@dataclass(frozen=True)
class LogMeta:
    """The ``log`` row of a database plus its frame count and time span (cheap to read)."""

    path: Path
    log_token: str
    logfile: str
    vehicle_name: str
    location: str  #: log.location, e.g. 'las_vegas'
    map_name: str  #: log.map_version, the map to load, e.g. 'us-nv-las-vegas-strip'
    date: str
    log_timestamp_us: int | None
    n_frames: int
    start_timestamp_us: int | None
    end_timestamp_us: int | None


@dataclass(frozen=True)
class WindowReadiness:
    """Whether windows of ``window_steps`` frames at ``expected_hz`` can be cut from a log."""

    ok: bool
    reason: str
    window_steps: int
    expected_hz: float
    measured_hz: float
    n_frames: int
    longest_segment_frames: int
    n_window_starts: int  #: frames that start a full gap-free window (stride 1)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (NaN → None)."""
        out = asdict(self)
        out["measured_hz"] = None if math.isnan(self.measured_hz) else self.measured_hz
        return out


@dataclass(frozen=True)
class NuPlanLog:
    """One nuPlan log, read into polars frames. All tokens are lowercase hex strings.

    frames:  frame_index (0..F-1, by timestamp), lidar_pc_token, timestamp_us, scene_token,
             ego_pose_token, gap_after (a timestamp gap follows this frame), segment (index of
             the gap-free run the frame belongs to).
    ego:     one row per frame: frame_index, timestamp_us (the frame's), pose_timestamp_us,
             x, y, z (rear axle, global, m), heading (rad), vx, vy, ax, ay (global, m/s, m/s²),
             v_lon, v_lat, a_lon, a_lat (body frame), yaw_rate (rad/s).
    agents:  frame_index, track_token, category (None when the track's category is missing),
             x, y (box centre, global), heading, vx, vy (global), width, length, height.
    traffic_lights: frame_index, lane_connector_id (int64), status.
    scenes:  scene_token, name, goal_ego_pose_token, roadblock_ids (list[str]), n_frames,
             first_frame, last_frame.
    tags:    lidar_pc_token, frame_index, type, agent_track_token.
    issues:  odd rows found and how they were handled, one sentence each.
    """

    meta: LogMeta
    frames: pl.DataFrame
    ego: pl.DataFrame
    agents: pl.DataFrame
    traffic_lights: pl.DataFrame
    scenes: pl.DataFrame
    tags: pl.DataFrame
    median_period_us: float
    issues: tuple[str, ...] = field(default=())

    # --- the log row -----------------------------------------------------------------------
    @property
    def path(self) -> Path:
        return self.meta.path

    @property
    def log_token(self) -> str:
        return self.meta.log_token

    @property
    def logfile(self) -> str:
        return self.meta.logfile

    @property
    def vehicle_name(self) -> str:
        return self.meta.vehicle_name

    @property
    def location(self) -> str:
        return self.meta.location

    @property
    def map_name(self) -> str:
        return self.meta.map_name

    @property
    def date(self) -> str:
        return self.meta.date

    # --- time ------------------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return self.frames.height

    @property
    def frame_rate_hz(self) -> float:
        """Measured frame rate: 1 / median lidar_pc period (NaN with < 2 distinct timestamps)."""
        return 1e6 / self.median_period_us if self.median_period_us > 0 else math.nan

    @property
    def duration_s(self) -> float:
        ts = self.frames["timestamp_us"]
        return float(ts[-1] - ts[0]) / 1e6

    @property
    def segments(self) -> list[tuple[int, int]]:
        """Gap-free runs of frames as (first_frame, last_frame), inclusive."""
        runs = self.frames.group_by("segment", maintain_order=True).agg(
            pl.col("frame_index").min().alias("first"), pl.col("frame_index").max().alias("last")
        )
        return list(zip(runs["first"].to_list(), runs["last"].to_list(), strict=True))

    @property
    def gaps(self) -> list[tuple[int, float]]:
        """Timestamp gaps as (frame_index before the gap, gap length in s)."""
        ts = self.frames["timestamp_us"].to_numpy()
        idx = np.flatnonzero(self.frames["gap_after"].to_numpy())
        return [(int(i), float(ts[i + 1] - ts[i]) / 1e6) for i in idx]

    def window_readiness(
        self, window_steps: int = WINDOW_STEPS, hz: float = schema.FRAME_HZ
    ) -> WindowReadiness:
        """Can windows of ``window_steps`` frames at ``hz`` be built? With the reason if not."""
        measured = self.frame_rate_hz
        seg_len = self.frames.group_by("segment").len()["len"].to_numpy().astype(np.int64)
        longest = int(seg_len.max()) if seg_len.size else 0
        starts = int(np.clip(seg_len - window_steps + 1, 0, None).sum())
        what = f"windows of {window_steps} steps at {hz:g} Hz"
        if math.isnan(measured) or abs(measured - hz) > RATE_TOLERANCE * hz:
            shown = "no frame rate (fewer than 2 distinct timestamps)" if math.isnan(measured) \
                else f"measured {measured:.1f} Hz"
            return WindowReadiness(False, f"{shown}, expected {hz:g} Hz: {what} cannot be built",
                                   window_steps, hz, measured, self.n_frames, longest, 0)
        if starts == 0:
            reason = (f"longest gap-free run has {longest} frames: {what} need {window_steps} "
                      "consecutive frames and cannot be built")
            return WindowReadiness(False, reason, window_steps, hz, measured, self.n_frames,
                                   longest, 0)
        reason = (f"measured {measured:.1f} Hz: {what} can be built "
                  f"({starts} start frames in {seg_len.size} gap-free run(s))")
        return WindowReadiness(True, reason, window_steps, hz, measured, self.n_frames, longest,
                               starts)

    def can_build_windows(
        self, window_steps: int = WINDOW_STEPS, hz: float = schema.FRAME_HZ
    ) -> bool:
        """Shorthand for ``window_readiness(window_steps, hz).ok``."""
        return self.window_readiness(window_steps, hz).ok


def summarize(
    log: NuPlanLog, window_steps: int = WINDOW_STEPS, hz: float = schema.FRAME_HZ
) -> dict[str, Any]:
    """JSON-friendly summary of a log (what ``flora logs info`` prints)."""
    rate = log.frame_rate_hz
    tags = log.tags.group_by("type").len().sort("type")
    cats = (log.agents.group_by("category").agg(pl.col("track_token").n_unique().alias("tracks"),
                                                pl.len().alias("boxes"))
            .sort("category", nulls_last=True))
    return {
        "file": str(log.path),
        "log_token": log.log_token,
        "logfile": log.logfile,
        "location": log.location,
        "map_name": log.map_name,
        "vehicle_name": log.vehicle_name,
        "date": log.date,
        "frames": log.n_frames,
        "start_timestamp_us": log.meta.start_timestamp_us,
        "duration_s": log.duration_s,
        "frame_rate_hz": None if math.isnan(rate) else rate,
        "gaps": [{"after_frame": i, "gap_s": s} for i, s in log.gaps],
        "segments": len(log.segments),
        "window_readiness": log.window_readiness(window_steps, hz).as_dict(),
        "scenes": log.scenes.height,
        "scene_names": log.scenes["name"].to_list(),
        "tags": dict(zip(tags["type"].to_list(), tags["len"].to_list(), strict=True)),
        "tracks_per_category": {
            str(c): t for c, t in zip(cats["category"].to_list(), cats["tracks"].to_list(),
                                      strict=True)},
        "boxes": log.agents.height,
        "traffic_light_rows": log.traffic_lights.height,
        "issues": list(log.issues),
    }
