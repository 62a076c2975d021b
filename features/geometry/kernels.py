"""The compiled (numba) kernels of the map index: a grid cell's code, the signed distance of
`_RegionGrid`, and the corridor pick and tie break of `MapIndex.locate`."""

from __future__ import annotations

import numpy as np
from numba import njit

from common import fpmath as fmath
from etl.nuplan.maps import HEADING_STEP_M
from features.geometry.constants import (
    _INSIDE,
    _LUT_STEP_M,
    _OUTSIDE,
    _PAGE,
    _PAGE_BITS,
    _TIER_BITS,
    HEADING_WEIGHT_M_PER_RAD,
)


@njit(cache=True, nogil=True, inline="always")
def _cell_code(x, y, inv_cell, nx, ny, pages_x, page_table, codes):
    """The grid code of the cell of one local point: `_OUTSIDE` off the grid, the page's
    code for a page without candidates, else the cell's (row << _TIER_BITS | tier, or
    `_OUTSIDE` / `_INSIDE`). Truncation is floor on the map and its margin, which have
    non-negative local coordinates."""
    ix = int(x * inv_cell)
    iy = int(y * inv_cell)
    if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
        return _OUTSIDE
    page = page_table[(iy >> _PAGE_BITS) * pages_x + (ix >> _PAGE_BITS)]
    if page < 0:
        return page
    return codes[(page << 2 * _PAGE_BITS) | ((iy & (_PAGE - 1)) << _PAGE_BITS) | (ix & (_PAGE - 1))]


@njit(cache=True, nogil=True)
def _region_distance(px, py, inv_cell, nx, ny, pages_x, page_table, codes, base, width, ids,
                     side_base, sides, ax, ay, dx, dy, inv, nax, nay, nbx, nby, cap, out):
    """`_RegionGrid.signed_distance` per point: the cell code (`_cell_code`), the nearest of
    the cell's candidate segments (`_point_segment_1`), the side from the cell (or, in a cell
    the edge crosses, from that segment), clipped to ±cap. Cells without candidates give
    +cap inside and -cap outside."""
    tier_mask = (1 << _TIER_BITS) - 1
    for i in range(len(px)):
        code = _cell_code(px[i], py[i], inv_cell, nx, ny, pages_x, page_table, codes)
        if code < 0:
            out[i] = cap if code == _INSIDE else -cap
            continue
        tier, row = code & tier_mask, code >> _TIER_BITS
        start = base[tier] + row * width[tier]
        best, best_k, best_t = np.inf, -1, 0.0
        for j in range(start, start + width[tier]):
            k = ids[j]
            d2, t = _point_segment_1(px[i], py[i], ax[k], ay[k], dx[k], dy[k], inv[k])
            if d2 < best:
                best, best_k, best_t = d2, k, t
        side = float(sides[side_base[tier] + row])
        if side == 0.0:  # the edge crosses the cell: the side of the oriented nearest segment,
            # or at a vertex that of the sum of its edges' inward normals
            k, t = best_k, best_t
            wx, wy = px[i] - ax[k], py[i] - ay[k]
            if t <= 0.0:
                value = wx * nax[k] + wy * nay[k]
            elif t >= 1.0:
                value = (wx - dx[k]) * nbx[k] + (wy - dy[k]) * nby[k]
            else:
                value = dx[k] * wy - dy[k] * wx
            side = 1.0 if value > 0 else -1.0
        out[i] = min(max(side * np.sqrt(best), -cap), cap)


@njit(cache=True, nogil=True)
def _lane_pick(px, py, inv_cell, nx, ny, pages_x, page_table, codes, base, width, ids, ax, ay,
               dx, dy, inv, half2, seg_node, seg, t_out, tie_point, tie_seg, tie_d2, tie_t):
    """`MapIndex._pick` per point: of the cell's candidate segments, the nearest one whose
    corridor holds the point (d² ≤ half², by `_point_segment_1`; the first on ties),
    else -1 with the first candidate's t. Where corridors of other nodes hold the point too,
    every holding candidate is written to the tie arrays (as long as they have room); returns
    how many there are."""
    tier_mask = (1 << _TIER_BITS) - 1
    n_ties = 0
    for i in range(len(px)):
        seg[i], t_out[i] = -1, 0.0
        code = _cell_code(px[i], py[i], inv_cell, nx, ny, pages_x, page_table, codes)
        if code < 0:
            continue
        tier, row = code & tier_mask, code >> _TIER_BITS
        start = base[tier] + row * width[tier]
        stop = start + width[tier]
        best, best_k, best_t, first_t = np.inf, -1, 0.0, 0.0
        for j in range(start, stop):
            k = ids[j]
            d2, t = _point_segment_1(px[i], py[i], ax[k], ay[k], dx[k], dy[k], inv[k])
            if j == start:
                first_t = t
            if d2 <= half2[k] and d2 < best:
                best, best_k, best_t = d2, k, t
        if best_k < 0:
            t_out[i] = first_t
            continue
        seg[i], t_out[i] = best_k, best_t
        several = False
        for j in range(start, stop):
            k = ids[j]
            if seg_node[k] != seg_node[best_k]:
                d2, t = _point_segment_1(px[i], py[i], ax[k], ay[k], dx[k], dy[k], inv[k])
                if d2 <= half2[k]:
                    several = True
                    break
        if not several:
            continue
        for j in range(start, stop):
            k = ids[j]
            d2, t = _point_segment_1(px[i], py[i], ax[k], ay[k], dx[k], dy[k], inv[k])
            if d2 <= half2[k]:
                if n_ties < len(tie_point):
                    tie_point[n_ties], tie_seg[n_ties] = i, k
                    tie_d2[n_ties], tie_t[n_ties] = d2, t
                n_ties += 1
    return n_ties


@njit(cache=True, nogil=True)
def _tie_kernel(has_heading, heading, point, seg, d2, t, seg_node, seg_end, seg_vertex,
                seg_length, length_m, lut, lut_start, last_segment, v_s, v_inv_span, v_x, v_dx,
                v_y, v_dy, out_point, out_seg, out_t):
    """`MapIndex._break_tie` over the entries (point, seg, d², t) [M], grouped by point then
    node: per point the winning node's nearest segment (-1: none) and t, into ``out_*``;
    returns the number of points. Per (point, node) run the entry of least d² (the first of
    equals), its cost sqrt(d²) (∞ beyond a flat end) + HEADING_WEIGHT_M_PER_RAD × |heading
    error|; per point the first run of least cost. The same operations as the numpy version
    (`_vertex_at`, `_point_local`, `_heading_local`, `_wrap`), so the same floats."""
    n = len(point)
    i = 0
    count = 0
    inv_lut = 1.0 / _LUT_STEP_M
    while i < n:
        pt = point[i]
        j = i
        while j < n and point[j] == pt:
            j += 1
        best, win_k, win_t = np.inf, -1, 0.0
        r = i
        first = True
        while r < j:  # one run per node
            node = seg_node[seg[r]]
            near, q = r, r + 1
            while q < j and seg_node[seg[q]] == node:
                if d2[q] < d2[near]:
                    near = q
                q += 1
            k, tk = seg[near], t[near]
            end = seg_end[k]
            if ((end & 1) > 0 and tk <= 0.0) or ((end & 2) > 0 and tk >= 1.0):
                cost = np.inf
            else:
                cost = np.sqrt(d2[near])
            if has_heading:
                s = v_s[seg_vertex[k]] + tk * seg_length[k]
                before = max(s - HEADING_STEP_M, 0.0)
                after = min(s + HEADING_STEP_M, length_m[node])
                xb, yb = _baseline_point(node, before, lut, lut_start, last_segment, v_s,
                                         v_inv_span, v_x, v_dx, v_y, v_dy, inv_lut)
                xa, ya = _baseline_point(node, after, lut, lut_start, last_segment, v_s,
                                         v_inv_span, v_x, v_dx, v_y, v_dy, inv_lut)
                error = (heading[pt] - fmath.atan2(ya - yb, xa - xb) + np.pi) % (2 * np.pi) - np.pi
                cost += HEADING_WEIGHT_M_PER_RAD * abs(error)
            if first or cost < best:
                best, win_k, win_t, first = cost, k, tk, False
            r = q
        out_point[count] = pt
        out_seg[count] = win_k if np.isfinite(best) else -1
        out_t[count] = win_t
        count += 1
        i = j
    return count


@njit(cache=True, nogil=True, inline="always")
def _baseline_point(node, s, lut, lut_start, last_segment, v_s, v_inv_span, v_x, v_dx, v_y,
                    v_dy, inv_lut):
    """`MapIndex._point_local` of one node and s (`_vertex_at`'s lookup and steps)."""
    k = min(np.int64(s * inv_lut), lut_start[node + 1] - lut_start[node] - 1)
    i = lut[lut_start[node] + k]
    last = last_segment[node]
    top = len(v_s) - 1
    while i < last and v_s[min(i + 1, top)] <= s:
        i += 1
    frac = (s - v_s[i]) * v_inv_span[i]
    return v_x[i] + frac * v_dx[i], v_y[i] + frac * v_dy[i]


@njit(cache=True, nogil=True, inline="always")
def _point_segment_1(px, py, ax, ay, dx, dy, inv):
    """(d², t) of one point (px, py) and one segment a + t·d: the squared distance and
    t ∈ [0, 1] of the segment's nearest point (inv = 1 / |d|², 0 for a point)."""
    wx = px - ax
    wy = py - ay
    t = wx * dx
    t += wy * dy
    t *= inv
    t = min(max(t, 0.0), 1.0)
    wx -= t * dx
    wy -= t * dy
    return wx * wx + wy * wy, t
