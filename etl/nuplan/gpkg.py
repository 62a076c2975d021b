"""Reading GeoPackage layers with pyogrio (Arrow → polars and shapely 2): a layer's key columns
typed per `etl.nuplan.schema.MAP_LAYERS`, its geometry checked and reprojected into the map's
projected CRS (the ``meta`` row ``projectedCoordSystem``), with a `MapError` naming the layer
and column for anything missing or mistyped."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import polars as pl
import pyogrio
import pyproj
import shapely

from common.errors import MapError
from etl.nuplan.schema import MAP_LAYERS, PROJECTED_CRS_KEY

_POLARS_DTYPES = {"int64": pl.Int64, "float64": pl.Float64, "str": pl.Utf8}
_ALLOWED_GEOMETRY = {  # schema geometry → accepted shapely type ids
    "Polygon": {shapely.GeometryType.POLYGON, shapely.GeometryType.MULTIPOLYGON},
    "LineString": {shapely.GeometryType.LINESTRING, shapely.GeometryType.MULTILINESTRING},
}


def _projected_crs(gpkg: Path, meta: pl.DataFrame) -> str:
    rows = meta.filter(pl.col("key") == PROJECTED_CRS_KEY)["value"]
    if len(rows) == 0 or not rows[0]:
        raise MapError(gpkg, f"no row with key {PROJECTED_CRS_KEY!r} "
                       f"(keys: {meta['key'].to_list()})", layer="meta", column="key",
                       expected=f'a row key="{PROJECTED_CRS_KEY}", value="EPSG:<utm zone>"')
    try:
        pyproj.CRS.from_user_input(rows[0])
    except pyproj.exceptions.CRSError:
        raise MapError(gpkg, f"{PROJECTED_CRS_KEY} = {rows[0]!r} is not a CRS", layer="meta",
                       column="value", expected='a CRS such as "EPSG:32611"') from None
    return str(rows[0])


def _read_table(gpkg: Path, layer: str, crs: str | None = None) -> tuple[pl.DataFrame, np.ndarray]:
    """Key columns of a layer (typed per schema) and its geometry reprojected into ``crs``."""
    spec = MAP_LAYERS[layer]
    info = pyogrio.read_info(gpkg, layer=layer)
    fields = [str(f) for f in info["fields"]]
    fid_column = info.get("fid_column") or "fid"
    wanted = [c for c in spec.columns if c != "fid"]
    for column in spec.required_columns:
        if column != "fid" and column not in fields:
            raise MapError(gpkg, "key column missing", layer=layer, column=column,
                           expected=f"columns {', '.join(spec.required_columns)}")
    meta, arrow = pyogrio.read_arrow(gpkg, layer=layer, columns=[c for c in wanted if c in fields],
                                     return_fids=spec.geometry is not None or "fid" in spec.columns,
                                     read_geometry=spec.geometry is not None)
    geom_name = meta.get("geometry_name") or ""
    names = arrow.column_names
    columns = {}
    for column, dtype in spec.columns.items():
        source = column
        if column == "fid":  # the feature id comes back under the layer's fid column name
            source = next((c for c in (fid_column, "OGC_FID", "fid") if c in names), "")
        if source in names:
            series = pl.from_arrow(arrow.column(source))
            columns[column] = _typed(series, dtype, gpkg, layer, column)
        else:  # an optional column this map does not have
            columns[column] = pl.Series(column, [None] * arrow.num_rows,
                                        dtype=_POLARS_DTYPES[dtype])
    table = pl.DataFrame(columns) if columns else pl.DataFrame()
    if spec.geometry is None:
        return table, np.empty(0, dtype=object)

    geometry = shapely.from_wkb(arrow.column(geom_name).to_numpy(zero_copy_only=False)
                                if geom_name else np.full(arrow.num_rows, None))
    type_id = shapely.get_type_id(geometry)
    allowed = _ALLOWED_GEOMETRY[spec.geometry]
    bad = ~np.isin(type_id, [int(t) for t in allowed])
    if bad.any():
        found = sorted({shapely.GeometryType(t).name if t >= 0 else "no geometry"
                        for t in type_id[bad]})
        raise MapError(gpkg, f"{int(bad.sum())} of {len(geometry)} features have geometry {found}",
                       layer=layer, column=geom_name or None,
                       expected=" or ".join(sorted(t.name for t in allowed)))
    source_crs = meta.get("crs")
    if crs is not None and source_crs and not _same_crs(source_crs, crs):
        transformer = _transformer(source_crs, crs)
        geometry = shapely.transform(
            geometry, lambda c: np.column_stack(transformer.transform(c[:, 0], c[:, 1])))
    return table, geometry


def _typed(series: pl.Series, dtype: str, gpkg: Path, layer: str, column: str) -> pl.Series:
    """A column cast to its schema dtype; numeric text (as in some maps) is parsed, "" → null."""
    target = _POLARS_DTYPES[dtype]
    if series.dtype == target:
        return series.alias(column)
    if target != pl.Utf8 and series.dtype == pl.Utf8:
        series = series.str.strip_chars().replace("", None)
    try:
        if target == pl.Int64 and series.dtype in (pl.Float32, pl.Float64):
            series = series.fill_nan(None)
        return series.cast(target, strict=True).alias(column)
    except (pl.exceptions.InvalidOperationError, pl.exceptions.ComputeError):
        raise MapError(gpkg, f"values of type {series.dtype} cannot be read as {dtype}",
                       layer=layer, column=column, expected=dtype) from None


@lru_cache(maxsize=16)
def _transformer(source: str, target: str) -> pyproj.Transformer:
    return pyproj.Transformer.from_crs(source, target, always_xy=True)


@lru_cache(maxsize=16)
def _same_crs(a: str, b: str) -> bool:
    crs_a, crs_b = pyproj.CRS.from_user_input(a), pyproj.CRS.from_user_input(b)
    return crs_a.equals(crs_b, ignore_axis_order=True)
