"""Segment grids: per grid cell, the segments that can be nearest to its points
(`_SegmentGrid`, `_candidates`), and on them the signed distance to a region's edge
(`_RegionGrid`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import shapely
from scipy.spatial import cKDTree

from etl.nuplan.maps import Region
from features.geometry.constants import (
    _FAR,
    _INSIDE,
    _OUTSIDE,
    _PAGE,
    _PAGE_BITS,
    _REFINE,
    _REGION_REFINE,
    _TIER_BITS,
    _TIER_SIZES,
)
from features.geometry.kernels import _region_distance
from features.geometry.kit import (
    _densify,
    _inverse_square_length,
    _ring_segments,
    _run_starts,
    _seg_box_dist,
    _seg_dist,
)


class _SegmentGrid:
    """For each cell of a uniform grid (local frame), the segments that can be the nearest
    one of their group for some point of the cell within `radius` (`_candidates`).

    Lists are padded rows of int32 segment ids (padding: ``len(a)``) in tiers of lengths
    `_TIER_SIZES` (and the longest list). A cell's code is ``row << _TIER_BITS | tier``, or
    `_OUTSIDE` / `_INSIDE` for cells without candidates. Codes live in pages of 16 × 16
    cells, so an empty stretch of the map costs one int per page. With ``side_of`` (inside
    test of local points), region grids also get `sides`: per tier row +1 / -1 where the cell
    is inside / outside, 0 where the boundary crosses it.
    """

    def __init__(self, a: np.ndarray, b: np.ndarray, group: np.ndarray,
                 radius: float | np.ndarray, cell: float, extent: np.ndarray,
                 upper_bound: Callable[[np.ndarray], np.ndarray] | None = None,
                 side_of: Callable[[np.ndarray], np.ndarray] | None = None,
                 refine: int = _REFINE) -> None:
        self.cell = float(cell)
        self.nx, self.ny = (int(v) for v in np.ceil(extent / cell))
        self.px, self.py = -(-self.nx // _PAGE), -(-self.ny // _PAGE)
        self.pad = len(a)
        cell_id, seg, dmin = _candidates(a, b, group, radius, cell, self.nx, self.ny,
                                         upper_bound, refine)
        first = _run_starts(cell_id)
        cells, count = cell_id[first], np.diff(np.r_[first, len(cell_id)])
        sizes = [k for k in _TIER_SIZES if k < count.max(initial=0)]
        sizes.append(int(count.max(initial=1)))
        tier = np.searchsorted(sizes, count)
        row = np.zeros(len(cells), dtype=np.int64)
        self.tables = []
        for t, size in enumerate(sizes):
            members = np.flatnonzero(tier == t)
            row[members] = np.arange(len(members))
            self.tables.append(np.full((len(members), size), self.pad, dtype=np.int32))
        entry_cell = np.repeat(np.arange(len(cells)), count)
        rank = np.arange(len(cell_id)) - np.repeat(first, count)
        for t, table in enumerate(self.tables):
            sel = tier[entry_cell] == t
            table[row[entry_cell[sel]], rank[sel]] = seg[sel]
        # paged codes
        cx, cy = cells % self.nx, cells // self.nx
        page_of = (cy >> _PAGE_BITS) * self.px + (cx >> _PAGE_BITS)
        used = np.unique(page_of)
        self.page_table = np.full(self.px * self.py, _OUTSIDE, dtype=np.int32)
        self.page_table[used] = np.arange(len(used), dtype=np.int32)
        codes = np.full((max(len(used), 1), _PAGE * _PAGE), _OUTSIDE, dtype=np.int32)
        local = ((cy & (_PAGE - 1)) << _PAGE_BITS) | (cx & (_PAGE - 1))
        codes[self.page_table[page_of], local] = (row << _TIER_BITS) | tier
        if side_of is not None:
            crossed = np.zeros(len(cells), dtype=bool)
            crossed[entry_cell[dmin <= 1e-12]] = True
            self._fill_sides(side_of, codes, used, cells, crossed, tier, row)
        self.codes = codes.ravel()

    def _fill_sides(self, side_of: Callable[[np.ndarray], np.ndarray], codes: np.ndarray,
                    used: np.ndarray, cells: np.ndarray, crossed: np.ndarray, tier: np.ndarray,
                    row: np.ndarray) -> None:
        c = self.cell
        empty = np.flatnonzero(self.page_table < 0)  # pages without candidates: all one side
        centre = np.column_stack([(empty % self.px + 0.5) * _PAGE * c,
                                  (empty // self.px + 0.5) * _PAGE * c])
        self.page_table[empty[side_of(centre)]] = _INSIDE
        page, local = np.nonzero(codes[:len(used)] < 0)  # cells without candidates
        gx = (used[page] % self.px) * _PAGE + (local & (_PAGE - 1))
        gy = (used[page] // self.px) * _PAGE + (local >> _PAGE_BITS)
        inside = side_of(np.column_stack([(gx + 0.5) * c, (gy + 0.5) * c]))
        codes[page[inside], local[inside]] = _INSIDE
        centre = np.column_stack([(cells % self.nx + 0.5) * c, (cells // self.nx + 0.5) * c])
        side = np.where(side_of(centre), 1, -1).astype(np.int8)
        side[crossed] = 0
        self.sides = [np.zeros(len(table), dtype=np.int8) for table in self.tables]
        for t, sides in enumerate(self.sides):
            sides[row[tier == t]] = side[tier == t]

    def packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tier tables for compiled kernels: (base [tiers], width [tiers], ids), the rows
        of tier t in one flat int64 array from base[t], width[t] apart."""
        if not hasattr(self, "_packed"):
            width = np.array([t.shape[1] for t in self.tables], dtype=np.int64)
            rows = np.array([len(t) for t in self.tables], dtype=np.int64)
            base = np.r_[0, np.cumsum(rows * width)[:-1]].astype(np.int64)
            ids = np.concatenate([t.ravel() for t in self.tables]).astype(np.int64)
            self._packed = (base, width, ids)
        return self._packed

    def kernel_args(self) -> tuple:
        """The arguments of `_cell_code` after the point and of the tier lookup after it:
        (1 / cell, nx, ny, pages in x, page table, codes, base, width, ids)."""
        return (1.0 / self.cell, self.nx, self.ny, self.px, self.page_table, self.codes,
                *self.packed())


def _candidates(a: np.ndarray, b: np.ndarray, group: np.ndarray, radius: float | np.ndarray,
                cell: float, nx: int, ny: int,
                upper_bound: Callable[[np.ndarray], np.ndarray] | None, refine: int = _REFINE,
                chunk: int = 1 << 20) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cell id, segment, distance from the cell to the segment) of every listed entry,
    sorted by cell, group, segment.

    A segment k is listed for a cell when it may be the nearest segment of its group to some
    point p of the cell, at distance ≤ radius[k]. Three filters keep every such segment. In
    them, c is the cell centre, h half its diagonal and d_k the distance to segment k.

    1. d_k(c) - h ≤ radius, and d_k(c) - h ≤ upper_bound(c) + h, where upper_bound bounds
       the distance to the nearest segment.
    2. d_k(c) - h ≤ min_j d_j(c) + h, over the segments j of the group.
    3. At some sample q of a `refine` × `refine` lattice over the cell, with spacing g and
       r = g / √2: d_k(q) ≤ min_j d_j(q) + 2r, and d_k(q) ≤ radius + r. This holds because
       distances are 1-Lipschitz and every p lies within r of a sample.
    """
    n = len(a)
    if n == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, np.zeros(0)
    d = b - a
    inv = _inverse_square_length(d)
    radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,))
    lo = np.maximum(np.floor((np.minimum(a, b) - radius[:, None]) / cell).astype(np.int64), 0)
    hi = np.minimum(np.floor((np.maximum(a, b) + radius[:, None]) / cell).astype(np.int64),
                    [nx - 1, ny - 1])
    width = np.maximum(hi[:, 0] - lo[:, 0] + 1, 0)
    count = width * np.maximum(hi[:, 1] - lo[:, 1] + 1, 0)
    half_diag = cell * np.sqrt(0.5)
    parts = []
    ends = np.cumsum(count)
    first = 0
    while first < n:  # 1. each segment with the cells of its box grown by its radius
        last = int(np.searchsorted(ends, ends[first] - count[first] + chunk, side="right"))
        segs = np.arange(first, max(last, first + 1))
        first = segs[-1] + 1
        seg = np.repeat(segs, count[segs])
        k = np.arange(len(seg)) - np.repeat(np.cumsum(count[segs]) - count[segs], count[segs])
        cx, cy = lo[seg, 0] + k % width[seg], lo[seg, 1] + k // width[seg]
        centre_d = _seg_dist((cx + 0.5) * cell, (cy + 0.5) * cell, a[seg], d[seg], inv[seg])
        limit = radius[seg]
        if upper_bound is not None:
            cid, back = np.unique(cy * nx + cx, return_inverse=True)
            centres = np.column_stack([(cid % nx + 0.5) * cell, (cid // nx + 0.5) * cell])
            limit = np.minimum(limit, (upper_bound(centres) + half_diag)[back])
        keep = centre_d - half_diag <= limit
        parts.append((cy[keep] * nx + cx[keep], seg[keep], centre_d[keep]))
    cell_id, seg, centre_d = (np.concatenate(c) for c in zip(*parts, strict=True))
    order = np.lexsort((seg, group[seg], cell_id))
    cell_id, seg, centre_d = cell_id[order], seg[order], centre_d[order]
    start = _run_starts(cell_id, group[seg])  # 2. per (cell, group)
    bound = np.repeat(np.minimum.reduceat(centre_d, start), np.diff(np.r_[start, len(seg)]))
    keep = centre_d - half_diag <= bound + half_diag
    cell_id, seg = cell_id[keep], seg[keep]
    # 3. on the lattice, for (cell, group) runs of several segments, in chunks of whole runs;
    #    float32 offsets from the segments' starts, with slack for their rounding
    offsets = np.linspace(0.0, cell, refine)
    qx, qy = (o.ravel().astype(np.float32) for o in np.meshgrid(offsets, offsets))
    start = _run_starts(cell_id, group[seg])
    size = np.diff(np.r_[start, len(seg)])
    keep = np.repeat(size == 1, size)
    runs_at, run_size = start[size > 1], size[size > 1]
    ends = np.cumsum(run_size)
    i = 0
    while i < len(run_size):  # runs [i, j): at most chunk / samples pairs, at least one run
        j = max(int(np.searchsorted(ends, ends[i] - run_size[i] + chunk // len(qx),
                                    side="right")), i + 1)
        rows = np.repeat(runs_at[i:j] - (ends[i:j] - run_size[i:j]), run_size[i:j]) + np.arange(
            ends[i] - run_size[i], ends[j - 1])
        c, k = cell_id[rows], seg[rows]
        base_x, base_y = (c % nx) * cell - a[k, 0], (c // nx) * cell - a[k, 1]
        rounding = 1e-6 * (np.abs(base_x).max() + np.abs(base_y).max() + cell) + 1e-6
        slack = 2 * (cell / (refine - 1)) * np.sqrt(0.5) + rounding
        dx, dy = d[k, 0].astype(np.float32)[:, None], d[k, 1].astype(np.float32)[:, None]
        wx = base_x.astype(np.float32)[:, None] + qx
        wy = base_y.astype(np.float32)[:, None] + qy
        t = np.clip((wx * dx + wy * dy) * inv[k, None].astype(np.float32), 0.0, 1.0)
        wx -= t * dx
        wy -= t * dy
        d2 = wx * wx + wy * wy  # [pairs, samples]
        runs = np.r_[0, np.cumsum(run_size[i:j])[:-1]]
        limit = (np.sqrt(np.minimum.reduceat(d2, runs, axis=0)) + slack) ** 2
        limit = np.minimum(np.repeat(limit, run_size[i:j], axis=0),
                           ((radius[k] + slack) ** 2)[:, None])
        keep[rows] = (d2 <= limit).any(axis=1)
        i = j
    cell_id, seg = cell_id[keep], seg[keep]
    dmin = _seg_box_dist(a[seg], d[seg], inv[seg], (cell_id % nx) * cell, (cell_id // nx) * cell,
                         cell)
    return cell_id, seg, dmin


class _RegionGrid:
    """Exact signed distance to a `Region`'s edge within a cap, on a `_SegmentGrid`.

    The cell is 1 m for caps up to 10 m and 2 m above, which trades list length against
    build time.
    """

    def __init__(self, region: Region, cap: float, origin: np.ndarray, extent: np.ndarray
                 ) -> None:
        self.cap = float(cap)
        cell = 1.0 if cap <= 10.0 else 2.0
        polygon = shapely.orient_polygons(  # inside on the left of every ring
            shapely.simplify(region.polygon, 1e-7, preserve_topology=True), exterior_cw=False)
        a, b, normal_a, normal_b = _ring_segments(polygon, origin)
        upper = None
        if len(a):  # the nearest of samples along the edge bounds the distance to it
            tree = cKDTree(_densify(a, b, cell))

            def upper(centres: np.ndarray) -> np.ndarray:
                return tree.query(centres)[0]

        def side_of(p: np.ndarray) -> np.ndarray:
            if len(p) == 0 or shapely.is_empty(region.polygon):
                return np.zeros(len(p), dtype=bool)
            return shapely.contains_xy(region.polygon, p[:, 0] + origin[0], p[:, 1] + origin[1])

        self.grid = _SegmentGrid(a, b, np.zeros(len(a), dtype=np.int64), cap, cell, extent,
                                 upper_bound=upper, side_of=side_of, refine=_REGION_REFINE)
        d = b - a
        self.cols = [np.r_[a[:, 0], _FAR], np.r_[a[:, 1], _FAR], np.r_[d[:, 0], 0.0],
                     np.r_[d[:, 1], 0.0], np.r_[_inverse_square_length(d), 0.0]]
        self.normals = [np.r_[v, 0.0] for v in (*normal_a.T, *normal_b.T)]

    def signed_distance(self, p: np.ndarray, cap: float) -> np.ndarray:
        """Signed distances [P] of local points p [P, 2], clipped to ±cap: one compiled pass
        over the points (`_region_distance`), per point its cell's candidate segments."""
        g = self.grid
        if not hasattr(self, "_sides"):  # the sides of the tier rows, as the ids are packed
            self._side_base = np.r_[0, np.cumsum([len(t) for t in g.tables])[:-1]].astype(
                np.int64)
            self._sides = np.concatenate(g.sides).astype(np.int64)
        out = np.empty(len(p))
        _region_distance(np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]),
                         *g.kernel_args(), self._side_base, self._sides, *self.cols,
                         *self.normals, float(cap), out)
        return out
