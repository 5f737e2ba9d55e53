"""Where a batch's tasks and a sweep's workers run: this process, spawned processes, or Dask.

Worker processes are spawned (a fresh interpreter each: casadi and BLAS threads do not survive
``fork`` well). A Dask cluster is named by a scheduler address (``tcp://host:port``) or
:data:`LOCAL` for a :class:`dask.distributed.LocalCluster` of single-threaded worker processes;
dask is imported only when one is asked for (``pip install 'tuner[batch]'``).
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from tuner.errors import SpecError

#: ``scheduler`` value that starts a Dask LocalCluster.
LOCAL = "local"


def check_workers(workers: int) -> None:
    """Reject a worker count below one.

    Raises
    ------
    SpecError
        If ``workers < 1``.
    """
    if workers < 1:
        raise SpecError("--workers must be >= 1", got=workers)


def describe(workers: int, scheduler: str | None) -> str:
    """The executor in words (the manifest's and the README's)."""
    if scheduler is None:
        return "this process" if workers == 1 else f"process pool, {workers} worker(s)"
    if scheduler == LOCAL:
        return f"dask LocalCluster, {workers} worker(s)"
    return f"dask scheduler {scheduler}"


def unordered(
    function: Callable[[Any], Any],
    items: Sequence[Any],
    *,
    workers: int = 1,
    scheduler: str | None = None,
) -> Iterator[Any]:
    """``function`` of every item, results in the order they finish: in this process (one
    worker, no scheduler), in a pool of spawned processes, or on a Dask cluster. Pending work is
    cancelled if the caller stops early (an error, Ctrl-C).

    ``function`` and the items must pickle (a module-level function, plain data) unless they
    run in this process.
    """
    if not items:
        return
    if scheduler is None and workers == 1:
        yield from map(function, items)
    elif scheduler is None:
        yield from on_pool(function, items, workers)
    else:
        yield from on_dask(function, items, workers, scheduler)


def on_pool(function: Callable[[Any], Any], items: Sequence[Any], workers: int) -> Iterator[Any]:
    """``function`` of every item in a pool of ``workers`` spawned processes, results in the
    order they finish."""
    context = multiprocessing.get_context("spawn")
    pool = concurrent.futures.ProcessPoolExecutor(min(workers, len(items)), mp_context=context)
    try:
        futures = [pool.submit(function, item) for item in items]
        for future in concurrent.futures.as_completed(futures):
            yield future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def on_dask(
    function: Callable[[Any], Any], items: Sequence[Any], workers: int, scheduler: str
) -> Iterator[Any]:
    """``function`` of every item on a Dask cluster, results in the order they finish.

    ``scheduler`` is a scheduler address, or :data:`LOCAL` for a LocalCluster of ``workers``
    single-threaded worker processes (closed at the end). Pending work is cancelled if the
    caller stops early. dask is imported here only.

    Raises
    ------
    SpecError
        If dask.distributed is not installed.
    """
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as exc:
        raise SpecError(
            f"--scheduler needs dask.distributed ({exc})",
            expected="pip install 'tuner[batch]'",
        ) from None
    cluster = None
    if scheduler == LOCAL:
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        )
    try:
        with Client(cluster if cluster is not None else scheduler) as client:
            futures = [client.submit(function, item, pure=False) for item in items]
            try:
                for future in as_completed(futures):
                    yield future.result()
            finally:
                client.cancel(futures)
    finally:
        if cluster is not None:
            cluster.close()


def on_processes(target: Callable[[Any], None], items: Sequence[Any], name: str) -> None:
    """``target(item)`` in one spawned process per item (named ``NAME-INDEX``), until all end.

    Long-lived workers (a sweep's) run this way rather than in a pool: Ctrl-C reaches every
    process (one process group), each ``target`` winds down by itself (a sweep worker marks its
    running trial interrupted), and this waits for them before it raises, so that nothing is
    left running.
    """
    context = multiprocessing.get_context("spawn")
    processes = [
        context.Process(target=target, args=(item,), name=f"{name}-{index}")
        for index, item in enumerate(items)
    ]
    for process in processes:
        process.start()
    try:
        for process in processes:
            process.join()
    except KeyboardInterrupt:
        for process in processes:
            process.join()
        raise
