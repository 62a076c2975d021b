"""Windows of the ETL's parquet tensors read by type, a seeded draw of them, and the human
quantities of Table I in them (the real-data report and `evaluation.table1` share these)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from common.sampling import seeded_draw
from features.catalogue import SIGNAL_INDEX, SIGNALS

CAP = {s.name: s.cap for s in SIGNALS}
STOPPED_MPS = 1.0  # a window "stops" where its slowest speed is below the top of Stop's θ range


def human_values(signals: np.ndarray) -> dict[str, np.ndarray]:
    """Per θ, the values of its quantity in windows [W, T, S] (float64, 1-D): every step's
    positive forward / braking / left / right acceleration, time headway where a lead exists
    (below its cap), speed over the limit where the lane's limit is known, TTC where finite
    (below its cap); and per window that stops (slowest |speed| < STOPPED_MPS) that slowest
    |speed| (tracked cars' speeds go negative where their heading flips).

    An unknown limit reads as exactly the speed_limit channel's cap (30 m/s, features/signals/
    road.py), a value no posted limit has, so a step's limit is known where it is not the cap."""
    def ch(name: str) -> np.ndarray:
        return signals[..., SIGNAL_INDEX[name]].astype(np.float64)

    lon, lat = ch("accel_lon"), ch("accel_lat")
    headway, ttc = ch("time_headway"), ch("ttc")
    known = signals[..., SIGNAL_INDEX["speed_limit"]] != np.float32(CAP["speed_limit"])
    slowest = np.abs(ch("speed")).min(axis=-1) if signals.size else np.zeros(0)
    return {"Comfortable.forward": lon[lon > 0], "Comfortable.backward": -lon[lon < 0],
            "Comfortable.left": lat[lat > 0], "Comfortable.right": -lat[lat < 0],
            "FollowDistance.headway": headway[headway < CAP["time_headway"]],
            "SpeedLimit.tolerance": ch("speed_over_limit")[known],
            "SafeTTC.ttc": ttc[ttc < CAP["ttc"]],
            "Stop.speed": slowest[slowest < STOPPED_MPS]}


def dataset_of(root: Path, typ: str):
    """The pyarrow dataset of one type's windows under ``root``, or None where it has none."""
    import pyarrow.dataset as ds

    folder = Path(root) / f"scenario_type={typ}"
    return ds.dataset(folder, format="parquet") if folder.is_dir() else None


def load(root: Path, typ: str, split: str | None, cap: int, seed: int,
         ids: set[str] | None = None):
    """(signals [W, T, S], metadata, available) of at most ``cap`` of one type's windows (of
    ``split``; with ``ids``, only those whose window_id is in it), a seeded draw in the order
    of `features.tensors.read_windows` (window_id, then perturbation); None where none.

    The metadata is read first and the signals only of the rows drawn: a type's windows with
    their negatives are gigabytes, a draw of them is not."""
    import polars as pl
    import pyarrow as pa

    dataset = dataset_of(root, typ)
    if dataset is None:
        return None
    names = [n for n in dataset.schema.names if n != "signals"]
    meta = pl.from_arrow(dataset.to_table(columns=names)).with_row_index("_row")
    if split is not None:
        meta = meta.filter(pl.col("split") == split)
    if ids is not None:
        meta = meta.filter(pl.col("window_id").is_in(sorted(ids)))
    if meta.is_empty():
        return None
    meta = meta.sort([c for c in ("window_id", "perturbation") if c in names])
    available = len(meta)
    meta = meta[seeded_draw(available, cap, seed)]
    col = dataset.take(pa.array(meta["_row"].to_numpy()), columns=["signals"])["signals"]
    return col.combine_chunks().to_numpy_ndarray(), meta.drop("_row"), available
