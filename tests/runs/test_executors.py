"""Tests of tuner.runs.executors: this process, spawned processes and a Dask LocalCluster give
every result (in the order they finish), and say what they are."""

from __future__ import annotations

import math
import time

import pytest

from tuner.errors import SpecError
from tuner.runs import executors


def test_one_worker_runs_in_this_process_in_order():
    assert list(executors.unordered(math.sqrt, [4.0, 9.0, 1.0])) == [2.0, 3.0, 1.0]
    assert list(executors.unordered(math.sqrt, [], workers=2)) == []


@pytest.mark.parametrize(
    ("workers", "scheduler", "text"),
    [
        (1, None, "this process"),
        (3, None, "process pool, 3 worker(s)"),
        (2, executors.LOCAL, "dask LocalCluster, 2 worker(s)"),
        (1, "tcp://10.0.0.1:8786", "dask scheduler tcp://10.0.0.1:8786"),
    ],
)
def test_executors_say_what_they_are(workers, scheduler, text):
    assert executors.describe(workers, scheduler) == text


def test_fewer_than_one_worker_is_refused():
    with pytest.raises(SpecError, match="--workers must be >= 1"):
        executors.check_workers(0)


@pytest.mark.processes
def test_a_process_pool_gives_every_result():
    found = executors.unordered(math.sqrt, [4.0, 9.0, 16.0], workers=2)
    assert sorted(found) == [2.0, 3.0, 4.0]


@pytest.mark.processes
def test_a_local_dask_cluster_gives_every_result():
    pytest.importorskip("dask.distributed")
    found = executors.unordered(math.sqrt, [4.0, 9.0], workers=2, scheduler=executors.LOCAL)
    assert sorted(found) == [2.0, 3.0]


@pytest.mark.processes
def test_processes_run_side_by_side_until_every_one_ends():
    started = time.perf_counter()
    executors.on_processes(time.sleep, [1.0, 1.0], "tuner-test")
    seconds = time.perf_counter() - started
    # Both slept at once: under the 2 s one after the other would take.
    assert 1.0 <= seconds < 1.9
