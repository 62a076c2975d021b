"""Vectorised array helpers of `etl.nuplan.maps`: fid references and lookups, lane neighbours,
adjacency lists, geometry arrays and angle wrapping."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import shapely

from common.errors import MapError

NO_FID = -1  # "no reference" in int64 fid arrays


def _as_xy(xy: np.ndarray) -> np.ndarray:
    """float64[N, 2] view of points given as [N, 2] (or one point [2])."""
    return np.asarray(xy, dtype=np.float64).reshape(-1, 2)


def _ids(table: pl.DataFrame, column: str) -> np.ndarray:
    """int64 fid references of a column, NO_FID for null."""
    return table[column].fill_null(NO_FID).to_numpy().astype(np.int64)


def _lookup(keys: np.ndarray, query: np.ndarray) -> np.ndarray:
    """int64[...] index of the first occurrence of each query value in ``keys``, -1 if absent."""
    query = np.asarray(query, dtype=np.int64)
    if len(keys) == 0:
        return np.full(query.shape, -1, dtype=np.int64)
    unique, first = np.unique(keys, return_index=True)
    pos = np.minimum(np.searchsorted(unique, query), len(unique) - 1)
    return np.where((unique[pos] == query) & (query != NO_FID), first[pos], -1).astype(np.int64)


def _take(geometry: np.ndarray, rows: np.ndarray, empty: shapely.Geometry) -> np.ndarray:
    """object[K] geometry[rows], ``empty`` where rows is -1."""
    out = np.full(len(rows), empty, dtype=object)
    out[rows >= 0] = geometry[rows[rows >= 0]]
    return out


def _merge_lines(lines: np.ndarray, gpkg: Path) -> np.ndarray:
    """Baselines as LineStrings: MultiLineStrings are merged; unmergeable ones are an error."""
    multi = shapely.get_type_id(lines) == shapely.GeometryType.MULTILINESTRING
    if multi.any():
        lines[multi] = shapely.line_merge(lines[multi])
        still = shapely.get_type_id(lines) != shapely.GeometryType.LINESTRING
        if still.any():
            raise MapError(gpkg, f"{int(still.sum())} baselines are disconnected MultiLineStrings",
                           layer="baseline_paths", expected="LineString")
    return lines


def _xy_of(points: np.ndarray) -> np.ndarray:
    """float64[K, 2] coordinates of points, NaN for empty ones."""
    out = np.full((len(points), 2), np.nan)
    coords, index = shapely.get_coordinates(points, return_index=True)
    out[index] = coords
    return out


def _csr(src: np.ndarray, dst: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Adjacency lists of a directed graph as (indptr int64[n+1], indices int64[E])."""
    order = np.argsort(src, kind="stable")
    indptr = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=n))]).astype(np.int64)
    return indptr, dst[order].astype(np.int64)


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-pi, pi)."""
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _neighbours(group: np.ndarray, index: pl.Series, step: int) -> np.ndarray:
    """int64[L] row of the lane with the same lane group and lane_index + step, -1 if none."""
    slots = (pl.DataFrame({"g": group, "i": index, "row": np.arange(len(group))})
             .unique(subset=["g", "i"], keep="first", maintain_order=True))
    wanted = pl.DataFrame({"g": group, "i": index + step})
    found = wanted.join(slots, on=["g", "i"], how="left", maintain_order="left")
    return found["row"].fill_null(-1).to_numpy().astype(np.int64)
