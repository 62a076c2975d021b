"""What `MapIndex` queries answer: lane fixes, the next event ahead, and lane-event
intervals."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LaneFix:
    """Where points are in the lane graph (`MapIndex.locate`); arrays [P]."""

    node: np.ndarray  # int64 lane-graph node; -1 when no baseline is within LOCATE_RADIUS_M
    s: np.ndarray  # float64 m, arc length of the nearest baseline point (NaN without node)
    lateral: np.ndarray  # float64 m, offset from the baseline, + left
    heading_error: np.ndarray  # float64 rad, heading - lane heading in [-π, π) (NaN: none given)
    lane_heading: np.ndarray  # float64 rad, baseline direction at s
    sample: np.ndarray  # int64, the node's baseline sample nearest s (MapIndex.sample_*), -1


@dataclass(frozen=True)
class Ahead:
    """The next event along the lanes (`MapIndex.ahead`); arrays [P]."""

    dist_m: np.ndarray  # float64: to the event's start, 0 inside it, cap if none within cap,
    #                     NaN without node
    event: np.ndarray  # int64 row of `MapIndex.events(what)`, -1 when none within cap
    node: np.ndarray  # int64 node the event lies on, -1 when none


@dataclass(frozen=True)
class LaneEvents:
    """Intervals of baselines where something happens, sorted by (node, s1, s0); arrays [E]."""

    node: np.ndarray  # int64
    s0: np.ndarray  # float64 m, where the baseline enters it
    s1: np.ndarray  # float64 m, where it leaves
    fid: np.ndarray  # int64 feature fid (stop_polygons / crosswalks; -1 for intersections)
    kind: np.ndarray  # int64 STOP_KINDS value of stop lines, 0 otherwise

    def __len__(self) -> int:
        return len(self.node)


def _sorted_events(node: np.ndarray, s0: np.ndarray, s1: np.ndarray, fid: np.ndarray,
                   kind: np.ndarray) -> LaneEvents:
    order = np.lexsort((s0, s1, node))
    return LaneEvents(node[order].astype(np.int64), s0[order].astype(np.float64),
                      s1[order].astype(np.float64), fid[order].astype(np.int64),
                      kind[order].astype(np.int64))
