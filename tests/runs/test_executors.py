"""Tests of tuner.runs.executors: this process, spawned processes and a Dask LocalCluster give
every result (in the order they finish), and say what they are; worker processes die with their
parent, even when it is killed with SIGKILL (``tuner sweep`` and ``tuner batch`` with two
workers, killed from outside), and a pool that loses a worker says so."""

from __future__ import annotations

import contextlib
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tuner import settings
from tuner.errors import ExecutorLost, SpecError
from tuner.runs import executors

#: The repository, whose ``tuner`` a subprocess must import (not an installed one).
ROOT = Path(__file__).resolve().parents[2]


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


@pytest.mark.processes
def test_a_pool_whose_worker_dies_is_an_executor_lost_not_a_traceback():
    with pytest.raises(ExecutorLost, match="worker process of the pool ended abruptly"):
        list(executors.unordered(os._exit, [3, 3], workers=2))


# --- workers die with their parent -----------------------------------------------------------

#: Longest a test waits for a process to start or to end (s): a hung one fails, not blocks.
WAIT = 60
#: How long workers may outlive a killed parent (s): the kernel's signal is immediate; a worker
#: still starting (importing the command line) ends when its start reaches the watch.
OUTLIVE = 10
linux_only = pytest.mark.skipif(
    not Path("/proc/self/stat").exists(), reason="reads processes from /proc (Linux)"
)


def _stat(pid: int) -> tuple[str, int] | None:
    """The state and parent of process ``pid`` (from /proc), or None when it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    state, parent = text[text.rindex(")") + 2 :].split()[:2]
    return state, int(parent)


def _descendants(pid: int) -> set[int]:
    """Every live process below ``pid``."""
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (found := _stat(int(entry.name))) and found[0] not in "ZX":
            parents[int(entry.name)] = found[1]
    below, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - below
        below |= frontier
    return below


def _running(pid: int) -> bool:
    found = _stat(pid)
    return found is not None and found[0] not in "ZX"  # a zombie has ended


def _workers(pids: set[int]) -> set[int]:
    """The multiprocessing workers among ``pids`` (not its resource tracker)."""
    found = set()
    for pid in pids:
        with contextlib.suppress(OSError):
            if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes():
                found.add(pid)
    return found


def _wait(condition, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def _cli(*argv: str) -> subprocess.Popen:
    """``tuner ARGV`` in a process of its own, importing this repository's tuner."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, "-m", "tuner.cli", *argv], cwd=ROOT, env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip


@linux_only
@pytest.mark.slow
@pytest.mark.processes
@pytest.mark.parametrize("command", ["sweep", "batch"])
def test_kill_9_of_a_two_worker_run_leaves_no_process_behind(
    command, make_space, plan_file, tmp_path
):
    # Enough trials that the sweep still runs when it is killed (each takes about a second).
    given = make_space("orphans", trials=50) if command == "sweep" else plan_file
    parent = _cli(command, str(given), "--workers", "2", "--out", str(tmp_path / "out"))
    try:
        started = _wait(lambda: len(_workers(_descendants(parent.pid))) == 2, WAIT)
        assert started, f"no two workers: {parent.poll()} {parent.stderr.read().decode()}"
        left = _descendants(parent.pid)  # the workers, and multiprocessing's resource tracker
    finally:
        parent.kill()
        parent.wait()
    _wait(lambda: not any(_running(pid) for pid in left), OUTLIVE)
    survivors = {pid: Path(f"/proc/{pid}/cmdline").read_bytes() for pid in left if _running(pid)}
    for pid in survivors:  # a failing test leaves nothing running either
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    assert not survivors


@linux_only
@pytest.mark.processes
def test_the_portable_watch_ends_a_process_whose_parent_is_killed():
    # A parent that starts a child watching it (without the kernel's signal), then waits.
    child = (
        "import os, time; from tuner.runs import executors; executors.watch_parent(os.getppid())"
    )
    parent_code = (
        "import subprocess, sys, time; "
        f"child = subprocess.Popen([sys.executable, '-c', {child!r}]); "
        "print(child.pid, flush=True); time.sleep(600)"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    parent = subprocess.Popen(
        [sys.executable, "-c", parent_code], cwd=ROOT, env=env, stdout=subprocess.PIPE
    )
    try:
        watcher = int(parent.stdout.readline())
        time.sleep(2 * settings.WORKER_PARENT_POLL)
        assert _running(watcher)  # it watches while its parent lives
    finally:
        parent.kill()
        parent.wait()
    assert _wait(lambda: not _running(watcher), 2 * settings.WORKER_PARENT_POLL + OUTLIVE)
