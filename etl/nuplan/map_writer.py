"""Write a nuPlan-format GeoPackage map (used by `flora synth` and by tests).

`write_map` writes ``<maps_root>/<map_name>/<version>/map.gpkg`` with every layer of
`etl.nuplan.schema.MAP_LAYERS` and registers the version in ``<maps_root>/nuplan-maps-v1.0.json``,
the layout that `etl.nuplan.maps.load_map` and nuplan-devkit's GPKGMapsDB read. Both files are
replaced atomically (built beside the target, then ``os.replace``), and the same input gives
the same bytes: GDAL's timestamps are pinned with its ``OGR_CURRENT_DATE`` option.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyogrio
import pyproj
import shapely

from etl.nuplan.schema import MAP_LAYERS, MAPS_VERSION_FILE, PROJECTED_CRS_KEY

#: Value of GDAL's OGR_CURRENT_DATE while writing (gpkg_contents.last_change): fixed bytes.
FIXED_DATE = "2000-01-01T00:00:00.000Z"

_ARROW_TYPES = {"int64": pa.int64(), "float64": pa.float64(), "str": pa.string()}
_MULTI = {"Polygon": "MultiPolygon", "LineString": "MultiLineString"}
_ALLOWED = {
    "Polygon": {shapely.GeometryType.POLYGON, shapely.GeometryType.MULTIPOLYGON},
    "LineString": {shapely.GeometryType.LINESTRING, shapely.GeometryType.MULTILINESTRING},
}

LayerData = tuple[Sequence[Any], Mapping[str, Sequence[Any]]]  # (geometries, column → values)


def write_map(
    maps_root: Path | str,
    map_name: str,
    version: str,
    layers: Mapping[str, LayerData],
    crs: str = "EPSG:32611",
    storage_crs: str | None = None,
) -> Path:
    """Write one map and register it; returns the path of the map.gpkg.

    ``layers`` maps a layer name of MAP_LAYERS to (geometries in ``crs`` metres, attribute
    columns); ``meta`` takes ``([], {"key": [...], "value": [...]})``. Missing layers are
    written empty, missing optional columns as nulls, ``fid`` becomes the GeoPackage feature
    id, and the ``meta`` row projectedCoordSystem = ``crs`` is added when absent. With
    ``storage_crs`` (e.g. "EPSG:4326", as in released nuPlan maps) geometry is stored
    reprojected into it. Bad input (unknown layer, missing key column, wrong geometry type,
    duplicate fid) raises ValueError before anything is written.
    """
    unknown = sorted(set(layers) - set(MAP_LAYERS))
    if unknown:
        raise ValueError(f"unknown map layers {unknown}; expected some of {list(MAP_LAYERS)}")
    tables = {name: _layer_table(name, *layers.get(name, ([], {})), crs=crs,
                                 storage_crs=storage_crs) for name in MAP_LAYERS}

    root = Path(maps_root)
    target = root / map_name / version / "map.gpkg"
    target.parent.mkdir(parents=True, exist_ok=True)
    build_dir = Path(tempfile.mkdtemp(prefix=f".{version}.", dir=target.parent.parent))
    try:
        tmp = build_dir / "map.gpkg"
        with _gdal_option("OGR_CURRENT_DATE", FIXED_DATE):
            for i, (name, (table, geometry_type)) in enumerate(tables.items()):
                if geometry_type is None:
                    pyogrio.write_arrow(table, tmp, layer=name, driver="GPKG", append=i > 0)
                else:
                    pyogrio.write_arrow(table, tmp, layer=name, driver="GPKG", append=i > 0,
                                        geometry_name="geom", geometry_type=geometry_type,
                                        crs=storage_crs or crs)
        _fsync(tmp)
        os.replace(tmp, target)
    finally:
        shutil.rmtree(build_dir, ignore_errors=True)
    register_version(root, map_name, version)
    return target


def register_version(maps_root: Path | str, map_name: str, version: str) -> Path:
    """Set ``{map_name: {"version": version}}`` in the maps version file (read-modify-write
    under a lock, replaced atomically; other maps and other keys of the entry are kept)."""
    root = Path(maps_root)
    root.mkdir(parents=True, exist_ok=True)
    path = root / MAPS_VERSION_FILE
    with open(root / f".{MAPS_VERSION_FILE}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        versions = json.loads(path.read_text()) if path.exists() else {}
        versions[map_name] = {**versions.get(map_name, {}), "version": version}
        fd, tmp = tempfile.mkstemp(prefix=f".{MAPS_VERSION_FILE}.", dir=root)
        try:
            with os.fdopen(fd, "w") as f:
                json.dump(versions, f, indent=2, sort_keys=True)
                f.write("\n")
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    return path


def _layer_table(name: str, geometries: Sequence[Any], attrs: Mapping[str, Sequence[Any]], *,
                 crs: str, storage_crs: str | None) -> tuple[pa.Table, str | None]:
    """Arrow table of one layer (columns typed per schema, WKB ``geom``) and its geometry type."""
    spec = MAP_LAYERS[name]
    attrs = dict(attrs)
    if spec.geometry is None:  # the meta attribute table
        keys, values = list(attrs.get("key", [])), list(attrs.get("value", []))
        if PROJECTED_CRS_KEY not in keys:
            keys, values = [PROJECTED_CRS_KEY, *keys], [crs, *values]
        elif values[keys.index(PROJECTED_CRS_KEY)] != crs:
            raise ValueError(f"meta {PROJECTED_CRS_KEY}={values[keys.index(PROJECTED_CRS_KEY)]!r}"
                             f" differs from crs={crs!r}")
        attrs.update(key=keys, value=values)
    n = len(attrs["key"]) if spec.geometry is None else len(geometries)

    columns: dict[str, pa.Array] = {}
    extra = {c: "" for c in attrs if c not in spec.columns}  # written with inferred types
    for column, dtype in {**spec.columns, **extra}.items():
        if column in attrs:
            values = list(attrs[column])
            if len(values) != n:
                raise ValueError(f"layer {name}: column {column} has {len(values)} values for "
                                 f"{n} features")
            columns[column] = pa.array(_plain(values), type=_ARROW_TYPES.get(dtype))
        elif column in spec.optional or n == 0:
            columns[column] = pa.nulls(n, type=_ARROW_TYPES[dtype])
        else:
            raise ValueError(f"layer {name}: key column {column} missing "
                             f"(required: {', '.join(spec.required_columns)})")
    if "fid" in columns and len(set(columns["fid"].to_pylist())) != n:
        raise ValueError(f"layer {name}: fid values are not unique")
    if spec.geometry is None:
        return pa.table(columns), None

    geometry = np.asarray(list(geometries), dtype=object)
    type_id = shapely.get_type_id(geometry)
    bad = ~np.isin(type_id, [int(t) for t in _ALLOWED[spec.geometry]])
    if bad.any():
        raise ValueError(f"layer {name}: {int(bad.sum())} geometries are not "
                         f"{spec.geometry} (types {sorted(set(type_id[bad].tolist()))})")
    if storage_crs is not None and n:
        transformer = pyproj.Transformer.from_crs(crs, storage_crs, always_xy=True)
        geometry = shapely.transform(
            geometry, lambda c: np.column_stack(transformer.transform(c[:, 0], c[:, 1])))
    layer_type = spec.geometry
    if np.isin(type_id, [int(shapely.GeometryType.MULTIPOLYGON),
                         int(shapely.GeometryType.MULTILINESTRING)]).any():
        # A conformant GeoPackage layer has one geometry type: make every feature Multi*.
        layer_type = _MULTI[spec.geometry]
        parts, index = shapely.get_parts(geometry, return_index=True)
        make = shapely.multipolygons if spec.geometry == "Polygon" else shapely.multilinestrings
        geometry = make(parts, indices=index)
    columns["geom"] = pa.array(shapely.to_wkb(geometry) if n else [], type=pa.binary())
    return pa.table(columns), layer_type


def _plain(values: list[Any]) -> list[Any]:
    """numpy scalars → Python scalars (pyarrow converts those to the column type)."""
    return [v.item() if isinstance(v, np.generic) else v for v in values]


@contextmanager
def _gdal_option(key: str, value: str) -> Iterator[None]:
    old = pyogrio.get_gdal_config_option(key)
    pyogrio.set_gdal_config_options({key: value})
    try:
        yield
    finally:
        pyogrio.set_gdal_config_options({key: old})


def _fsync(path: Path) -> None:
    with open(path, "rb") as f:
        os.fsync(f.fileno())
