"""The Parquet predicate tensors (docs/architecture.md §3 ⚑): their schema and their reader.

Layout::

    <out>/scenario_type=<type>/part-<log>.parquet   one file per (type, log), hive partitioned
    <out>/manifest.json                              schema, catalogues, counts, skipped logs
    <out>/_logs/<log>.json                           per-log completion marker (resume)

Columns: window_id, log_name, scenario_token, scenario_tag, location, map_name,
start_timestamp_us, start_frame, split, and ``signals``: ``fixed_shape_tensor(float32, [T, S])``
(``scenario_type`` comes from the partition path). The negatives (`flora negatives`) add a
``perturbation`` column. `features.etl` and `features.negatives` write them; train, export,
critic and evaluate read them through this module, which imports no log reader or geometry.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa

from features.catalogue import SIGNAL_NAMES

SCHEMA_VERSION = 1
MARKERS = "_logs"


def parquet_schema(window_steps: int) -> pa.Schema:
    tensor = pa.fixed_shape_tensor(pa.float32(), [window_steps, len(SIGNAL_NAMES)])
    return pa.schema(
        [
            ("window_id", pa.string()),
            ("log_name", pa.string()),
            ("scenario_token", pa.string()),
            ("scenario_tag", pa.string()),
            ("location", pa.string()),
            ("map_name", pa.string()),
            ("start_timestamp_us", pa.int64()),
            ("start_frame", pa.int64()),
            ("split", pa.string()),
            ("signals", tensor),
        ]
    )


def negatives_schema(window_steps: int) -> pa.Schema:
    """`parquet_schema` plus the perturbation kind of each negative."""
    return parquet_schema(window_steps).append(pa.field("perturbation", pa.string()))


def read_windows(
    out_dir: Path, scenario_type: str, split: str | None = None
) -> tuple[np.ndarray, pl.DataFrame]:
    """Signals [W, T, S] (float32) and the metadata of one type's windows (optionally one split)."""
    import pyarrow.dataset as ds

    dataset = ds.dataset(Path(out_dir) / f"scenario_type={scenario_type}", format="parquet")
    table = dataset.to_table(filter=(ds.field("split") == split) if split else None)
    table = table.sort_by("window_id")
    col = table.column("signals").combine_chunks()
    signals = (
        col.to_numpy_ndarray() if len(col) else np.zeros((0,) + tuple(col.type.shape), np.float32)
    )
    meta = pl.from_arrow(table.drop(["signals"]))
    return signals, meta
