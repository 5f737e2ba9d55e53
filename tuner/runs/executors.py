"""Where a batch's tasks and a sweep's workers run: this process, spawned processes, or Dask.

Worker processes are spawned (a fresh interpreter each: casadi and BLAS threads do not survive
``fork`` well), and die with the process that started them, however it ends (``kill -9`` too:
:func:`die_with_parent`), so that nothing is left running. A Dask cluster is named by a scheduler
address (``tcp://host:port``) or :data:`LOCAL` for a :class:`dask.distributed.LocalCluster` of
single-threaded worker processes; dask is imported only when one is asked for (``pip install
'tuner[batch]'``). An executor lost mid-run (the scheduler gone, a pool's worker killed) raises
:class:`tuner.errors.ExecutorLost`; the results yielded before it stand.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import ctypes
import logging
import multiprocessing
import os
import pickle
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from tuner import settings
from tuner.errors import ExecutorLost, SpecError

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
    pool = concurrent.futures.ProcessPoolExecutor(
        min(workers, len(items)), mp_context=context, initializer=die_with_parent,
        initargs=(os.getpid(),),
    )  # fmt: skip
    try:
        futures = [pool.submit(function, item) for item in items]
        for future in concurrent.futures.as_completed(futures):
            yield future.result()
    except BrokenProcessPool:  # a worker ended abruptly: killed, or out of memory
        raise ExecutorLost(
            "a worker process of the pool ended abruptly (killed, or out of memory?)"
        ) from None
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def on_dask(
    function: Callable[[Any], Any], items: Sequence[Any], workers: int, scheduler: str
) -> Iterator[Any]:
    """``function`` of every item on a Dask cluster, results in the order they finish.

    ``scheduler`` is a scheduler address, or :data:`LOCAL` for a LocalCluster of ``workers``
    single-threaded worker processes (closed at the end). Pending work is cancelled if the
    caller stops early. A worker lost mid-run is Dask's to mend (its tasks run elsewhere).
    dask is imported here only.

    Raises
    ------
    SpecError
        If dask.distributed is not installed.
    ExecutorLost
        If the connection to the scheduler is lost mid-run.
    """
    try:
        from dask.distributed import Client, LocalCluster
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
        address = cluster.scheduler_address if cluster is not None else scheduler
        with quiet_distributed():
            client = Client(address)
            try:
                yield from dask_results(client, function, items, address)
            finally:
                client.close()
    finally:
        if cluster is not None:
            cluster.close()


#: The reason Dask gives the futures it cancels when its client loses the scheduler.
SCHEDULER_LOST = "scheduler-connection-lost"


def dask_results(
    client: Any, function: Callable[[Any], Any], items: Sequence[Any], address: str
) -> Iterator[Any]:
    """``function`` of every item submitted through the Dask ``client`` (of the scheduler at
    ``address``), results in the order they finish; whatever is pending is cancelled at the end
    (an error, the caller stopping).

    Raises
    ------
    ExecutorLost
        If the client loses its scheduler: Dask then cancels every pending future.
    """
    from dask.distributed import as_completed

    futures = [client.submit(function, item, pure=False) for item in items]
    finished = 0
    try:
        for future in as_completed(futures):
            result = future.result()
            finished += 1
            yield result
    except (concurrent.futures.CancelledError, OSError) as exc:
        # Only this function cancels (at its end), so a cancelled future means a lost scheduler;
        # so does a communication error (distributed's CommClosedError is an OSError), unless
        # the client still runs and the error is a task's own.
        lost_reason = getattr(exc, "reason", SCHEDULER_LOST) == SCHEDULER_LOST
        if client.status == "running" and not (lost_reason or _comm_error(exc)):
            raise
        raise ExecutorLost(
            f"lost the connection to the Dask scheduler {address} "
            f"after {finished} of {len(items)} task(s)"
        ) from None
    finally:
        if client.status == "running":
            with contextlib.suppress(OSError):  # the scheduler may be gone meanwhile
                client.cancel(futures)


def _comm_error(exc: BaseException) -> bool:
    """Whether ``exc`` is distributed's own communication error."""
    from distributed.comm.core import CommClosedError

    return isinstance(exc, CommClosedError)


@contextlib.contextmanager
def quiet_distributed() -> Iterator[None]:
    """While tuner's Dask client runs, distributed's loggers say nothing below CRITICAL: a lost
    scheduler makes them log every reconnection attempt and the closing client with tracebacks
    at error level, which would bury the one line tuner prints (:class:`ExecutorLost`); what a
    task did is in its records."""
    names = [n for n in list(logging.root.manager.loggerDict) if n.split(".")[0] == "distributed"]
    loggers = [logging.getLogger(name) for name in {"distributed", *names}]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels, strict=True):
            logger.setLevel(level)


def on_processes(target: Callable[[Any], None], items: Sequence[Any], name: str) -> None:
    """``target(item)`` in one spawned process per item (named ``NAME-INDEX``), until all end.

    Long-lived workers (a sweep's) run this way rather than in a pool: Ctrl-C reaches every
    process (one process group), each ``target`` winds down by itself (a sweep worker marks its
    running trial interrupted), and this waits for them before it raises, so that nothing is
    left running. Each process dies with this one (:func:`die_with_parent`).
    """
    context = multiprocessing.get_context("spawn")
    parent = os.getpid()
    processes = [
        context.Process(target=run_orphan_safe, args=(parent, pickle.dumps((target, item))))
        for item in items
    ]
    for index, process in enumerate(processes):
        process.name = f"{name}-{index}"
    for process in processes:
        process.start()
    try:
        for process in processes:
            process.join()
    except KeyboardInterrupt:
        for process in processes:
            process.join()
        raise


def run_orphan_safe(parent: int, work: bytes) -> None:
    """A spawned process's body: :func:`die_with_parent`, then ``target(item)`` of the pickled
    ``work``. Unpickled only then: its modules take seconds to import (a sweep's), during which
    a parent killed would not be noticed."""
    die_with_parent(parent)
    target, item = pickle.loads(work)
    target(item)


#: ``prctl`` option (linux/prctl.h) that has the kernel signal a process when its parent ends.
PR_SET_PDEATHSIG = 1
#: Exit status of a worker that ends because its parent did.
ORPHANED = 1


def die_with_parent(parent: int) -> None:
    """Make this worker process end as soon as process ``parent`` (the one that started it)
    does, however that ends: a ``kill -9`` gives it no chance to stop its workers.

    On Linux the kernel kills it (``prctl(PR_SET_PDEATHSIG, SIGKILL)``), even in the middle
    of a long solver call; elsewhere a daemon thread (:func:`watch_parent`) ends it within
    ``settings.WORKER_PARENT_POLL`` seconds. The kernel's signal follows the *thread* that
    started the process: the executors here start their processes from the calling thread,
    which waits for them. A parent already gone by the time this runs ends it at once.
    """
    if not kernel_death_signal():
        threading.Thread(
            target=watch_parent, args=(parent,), name="tuner-parent-watch", daemon=True
        ).start()
    if os.getppid() != parent:
        os._exit(ORPHANED)


def kernel_death_signal() -> bool:
    """Ask the (Linux) kernel to SIGKILL this process when its parent ends; whether it could."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):  # no libc to load, or no prctl in it
        return False


def watch_parent(parent: int) -> None:
    """Poll until this process's parent is no longer ``parent`` (it ended: the process was
    handed to another), then end this process: the portable watch of :func:`die_with_parent`."""
    while os.getppid() == parent:
        time.sleep(settings.WORKER_PARENT_POLL)
    os._exit(ORPHANED)
