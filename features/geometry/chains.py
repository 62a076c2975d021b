"""Successor chains: one successor per node (the straightest, or a route's), and the
along-lane tables that depend on that choice."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from features.catalogue import DIST_CAP_M
from features.geometry.kit import _first_per_node, _grouped_cummax
from features.geometry.results import LaneEvents


class _Samples(Protocol):
    """What `_Chain.curvature_ahead` reads of a `MapIndex` (this module sits below it)."""

    sample_curvature: np.ndarray
    sample_node: np.ndarray
    sample_s: np.ndarray
    node_sample_start: np.ndarray
    length_m: np.ndarray
    _sample_step: np.ndarray


class _Chain:
    """One successor per node, and the along-lane tables that depend on that choice."""

    def __init__(self, nxt: np.ndarray, route: np.ndarray | None, length: np.ndarray) -> None:
        self.next = nxt  # int64[N], -1 none
        self.route = route  # bool[N] or None
        self.length = length
        self.saturated = DIST_CAP_M + float(length.max(initial=0.0)) + 1.0  # "beyond any cap"
        self._heads: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._curvature: dict[float, np.ndarray] = {}
        self._to_end: np.ndarray | None = None

    def _propagate(self, value: np.ndarray, fixed: np.ndarray, carried: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray | None]:
        """Fixed point of value[n] = min(length[n] + value[next[n]], saturated) where not
        fixed; `carried` is copied from next[n] alongside. One hop per sweep."""
        hop = (self.next >= 0) & ~fixed
        nxt = np.maximum(self.next, 0)
        for _ in range(len(self.next) + 1):
            new = np.where(hop, np.minimum(self.length + value[nxt], self.saturated), value)
            new_carried = None if carried is None else np.where(hop, carried[nxt], carried)
            if np.array_equal(new, value) and (
                    carried is None or np.array_equal(new_carried, carried)):
                break
            value, carried = new, new_carried
        return value, carried

    def heads(self, what: str, events: LaneEvents) -> tuple[np.ndarray, np.ndarray]:
        """Per node: metres from its start to the first event downstream, and that event."""
        if what not in self._heads:
            first = _first_per_node(events.node, events.s0, len(self.next))
            has = first >= 0
            dist = np.where(has, events.s0[np.maximum(first, 0)], self.saturated)
            dist, event = self._propagate(dist, has, first)
            self._heads[what] = (dist, np.where(dist >= self.saturated, -1, event))
        return self._heads[what]

    def to_end(self) -> np.ndarray:
        """Per route node: metres from its start to the route's end (saturated)."""
        if self._to_end is None:
            ends = (self.next < 0) | ~self.route[np.maximum(self.next, 0)]
            start = np.where(ends, self.length, self.saturated)
            self._to_end, _ = self._propagate(start, ends | ~self.route)
        return self._to_end

    def curvature_ahead(self, index: _Samples, horizon: float) -> np.ndarray:
        """Per sample: max |curvature| over [s, s + horizon] along the chain."""
        if horizon in self._curvature:
            return self._curvature[horizon]
        kappa = np.abs(index.sample_curvature)
        node, s, start = index.sample_node, index.sample_s, index.node_sample_start
        count, length, step = len(kappa), index.length_m, index._sample_step
        # on the sample's own node
        own = kappa.copy()
        reach = int(np.minimum(np.diff(start), np.ceil(horizon / step) + 2).max(initial=0))
        for k in range(1, reach):
            j = np.minimum(np.arange(count) + k, count - 1)
            within = (node[j] == node) & (s[j] <= s + horizon + 1e-9)
            own = np.maximum(own, np.where(within, kappa[j], 0.0))
        # from each node's start, for horizons h = 0, 1, … ceil(horizon) metres: [N, H + 1]
        steps = int(np.ceil(horizon))
        h = np.arange(steps + 1, dtype=np.float64)
        prefix = _grouped_cummax(kappa, start)  # max so far along each node
        has = np.diff(start) > 0
        pos = start[:-1, None] + np.floor(np.minimum(h, length[:, None]) / step[:, None])
        pos = np.minimum(pos.astype(np.int64), np.maximum(start[1:] - 1, 0)[:, None])
        from_start = np.where(has[:, None], prefix[np.minimum(pos, max(count - 1, 0))], 0.0)
        nxt = np.maximum(self.next, 0)
        rest = h - length[:, None]  # horizon left after the node
        go = (self.next[:, None] >= 0) & (rest > 0)
        col = np.clip(np.ceil(rest), 0, steps).astype(np.int64)
        table = from_start
        for _ in range(len(self.next) + 1):
            new = np.maximum(from_start, np.where(go, table[nxt[:, None], col], 0.0))
            if np.array_equal(new, table):
                break
            table = new
        rest = horizon - (length[node] - s)
        col = np.clip(np.ceil(rest), 0, steps).astype(np.int64)
        beyond = np.where((rest > 0) & (self.next[node] >= 0), table[nxt[node], col], 0.0)
        self._curvature[horizon] = np.maximum(own, beyond)
        return self._curvature[horizon]
