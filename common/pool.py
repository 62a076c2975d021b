"""Run one worker function over many jobs (logs, scenarios) in a spawn-based process pool."""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any


def map_jobs(
    worker: Callable[[Any], Any], jobs: Sequence[Any], workers: int, desc: str, progress: bool,
    unit: str = "log",
) -> list:
    """``worker(job)`` for every job, in completion order, with a progress bar.

    With ``workers`` > 1 the jobs run in a spawn-based process pool (a fork after polars ran in
    the parent can deadlock), so ``worker`` must be a module-level function."""
    from tqdm import tqdm

    results = []
    bar = tqdm(total=len(jobs), desc=desc, unit=unit, disable=not progress)
    n_workers = min(workers, len(jobs))
    if n_workers <= 1:
        for job in jobs:
            results.append(worker(job))
            bar.update(1)
    else:
        with ProcessPoolExecutor(n_workers, mp_context=mp.get_context("spawn")) as pool:
            for fut in as_completed([pool.submit(worker, j) for j in jobs]):
                results.append(fut.result())
                bar.update(1)
    bar.close()
    return results
