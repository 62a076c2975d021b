"""Run one worker function over many jobs (logs, scenarios): in a local spawn-based process
pool, or as Ray tasks on a local or existing cluster (docs/architecture.md §7).

Both backends run the same module-level worker on the same jobs, so they give the same
results; only the order in which jobs complete differs, and every caller sorts what it keeps.
Ray is an optional extra (``pip install '.[ray]'``), imported only when asked for.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

BACKENDS = ("process", "ray")
# Ray's shared-memory object store: our results are small dicts, so keep it small on a laptop
RAY_OBJECT_STORE_BYTES = 256 * 1024**2


class ExecutorError(RuntimeError):
    """The requested backend cannot run here (unknown, or Ray not installed)."""


def iter_jobs(
    worker: Callable[[Any], Any], jobs: Sequence[Any], workers: int, desc: str, progress: bool,
    unit: str = "log", backend: str = "process", ray_address: str | None = None,
) -> Iterator[tuple[int, Any]]:
    """``(index, worker(jobs[index]))`` for every job as it completes, with a progress bar
    (done, rate, ETA).

    ``process``: one job at a time in this process when ``workers`` ≤ 1, else a spawn-based
    pool (a fork after polars ran in the parent can deadlock), so ``worker`` must be a
    module-level function. ``ray``: a Ray task per job, ``workers`` of them in flight, on the
    cluster at ``ray_address`` or a local ``ray.init()`` (shut down again at the end)."""
    from tqdm import tqdm

    if backend not in BACKENDS:
        raise ExecutorError(f"executor backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    bar = tqdm(total=len(jobs), desc=desc, unit=unit, disable=not progress, smoothing=0.1)
    try:
        if backend == "ray":
            done = _ray_jobs(worker, jobs, workers, ray_address)
        elif min(workers, len(jobs)) <= 1:
            done = ((i, worker(job)) for i, job in enumerate(jobs))
        else:
            done = _pool_jobs(worker, jobs, min(workers, len(jobs)))
        for item in done:
            bar.update(1)
            yield item
    finally:
        bar.close()


def map_jobs(
    worker: Callable[[Any], Any], jobs: Sequence[Any], workers: int, desc: str, progress: bool,
    unit: str = "log", backend: str = "process", ray_address: str | None = None,
) -> list:
    """The results of `iter_jobs`, in completion order."""
    return [r for _, r in iter_jobs(worker, jobs, workers, desc, progress, unit, backend,
                                    ray_address)]


def _pool_jobs(worker, jobs, n_workers: int) -> Iterator[tuple[int, Any]]:
    with ProcessPoolExecutor(n_workers, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(worker, job): i for i, job in enumerate(jobs)}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()


def _ray_jobs(worker, jobs, workers: int, address: str | None) -> Iterator[tuple[int, Any]]:
    try:
        import ray
    except ImportError as exc:
        raise ExecutorError("executor backend 'ray' needs Ray: pip install '.[ray]'") from exc
    started = not ray.is_initialized()
    if started:
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address:
            kwargs["address"] = address
        else:  # a local cluster sized like the process pool
            kwargs.update(num_cpus=max(1, workers), object_store_memory=RAY_OBJECT_STORE_BYTES)
        ray.init(**kwargs)
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(worker)
        todo = list(enumerate(jobs))[::-1]
        pending: dict[Any, int] = {}
        while todo or pending:
            while todo and len(pending) < max(1, workers):
                i, job = todo.pop()
                pending[task.remote(job)] = i
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                yield pending.pop(ref), ray.get(ref)
    finally:
        if started:
            ray.shutdown()
