"""Tests of tuner.runs.batch: a plan's tasks run in a process pool and on a Dask LocalCluster,
resumed, and written as the benchmark harness's records, tables, manifest and README.

On a real Dask scheduler with two workers (each a process of its own, started by the tests),
``tuner batch`` gives the process pool's records (timings aside) when a worker is killed mid-run,
and after a killed client resumes; a killed scheduler ends it with one line and exit code 3, and
``--resume`` on a fresh scheduler picks up."""

from __future__ import annotations

import importlib
import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tuner.errors import SpecError
from tuner.harness import layouts, output
from tuner.harness.records import comparable, read_records
from tuner.runs import batch, executors, plans

#: The repository, whose ``tuner`` a subprocess must import (not an installed one).
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def pooled(plan_file):
    """The tiny plan run in a pool of two worker processes: its outcome and output folder."""
    out = plan_file.parent / "pool"
    return batch.run(plans.load(plan_file), out, workers=2), out


@pytest.mark.slow
@pytest.mark.processes
def test_local_cluster_gives_the_same_records_as_the_process_pool(plan_file, pooled):
    outcome, _ = pooled
    pytest.importorskip("dask.distributed")
    on_dask = batch.run(
        plans.load(plan_file), plan_file.parent / "dask", workers=2, scheduler=executors.LOCAL
    )
    assert on_dask.executor == "dask LocalCluster, 2 worker(s)"
    assert outcome.executor == "process pool, 2 worker(s)"
    assert len(outcome.records) == 4 and outcome.ran == 4
    assert [comparable(r) for r in on_dask.records] == [comparable(r) for r in outcome.records]
    # Every grid value took effect: the designs and their certificates differ with the bound.
    certified = {r["design"]: r["certified"] for r in outcome.records}
    assert certified["qft [qft.stability=1.5, starts=1, descend=false]"] is True
    margins = [r["margins_db"]["stability"] for r in outcome.records if r["method"] == "reference"]
    assert margins[0] != margins[1]
    assert {r["task"] for r in outcome.records} == {t.id for t in plans.load(plan_file).tasks}


@pytest.mark.slow
@pytest.mark.processes
def test_resume_skips_the_done_tasks_and_refuses_without_it(plan_file, pooled):
    outcome, out = pooled
    plan = plans.load(plan_file)
    copy = plan_file.parent / "resumed"
    shutil.copytree(out, copy)
    (copy / batch.TASKS / f"{plan.tasks[1].id}.json").unlink()  # as if killed before it ended
    with pytest.raises(SpecError, match=r"3 task record\(s\) of an earlier run.*--resume"):
        batch.run(plan, copy)
    lines: list[str] = []
    again = batch.run(plan, copy, resume=True, log=lines.append)
    assert (again.ran, again.skipped, again.executor) == (1, 3, "this process")
    assert [comparable(r) for r in again.records] == [comparable(r) for r in outcome.records]
    assert lines == [
        "4 task(s): 3 done before, 1 to run",
        "[1/1] tiny.toml main: qft [qft.stability=1.6, starts=1, descend=false]: certified",
    ]


@pytest.mark.slow
@pytest.mark.processes
def test_write_gives_the_harness_tables_a_manifest_and_a_readme(plan_file, pooled):
    outcome, out = pooled
    plan = plans.load(plan_file)
    written = batch.write(plan, outcome, out, command="tuner batch plan.toml")
    names = {p.relative_to(out).as_posix() for p in written}
    tables = {f"{layout}.{suffix}" for layout in layouts.LAYOUTS for suffix in ("md", "tex", "csv")}
    assert names == {output.RECORDS, output.MANIFEST, output.README, *tables}
    stored = read_records(out / output.RECORDS)
    assert len(stored) == 4
    assert (out / "summary.csv").read_text() == layouts.render(stored, "csv", "summary")
    manifest = json.loads((out / output.MANIFEST).read_text())
    assert [t["id"] for t in manifest["tasks"]] == [t.id for t in plan.tasks]
    assert manifest["executor"] == outcome.executor and manifest["command"].startswith("tuner")
    # Every designer task's full options: the plan's, and the defaults of the rest.
    qft = [t.id for t in plan.tasks if t.method == "qft"]
    assert set(manifest["options"]) == set(qft)
    assert manifest["options"][qft[0]]["starts"] == 1
    assert manifest["options"][qft[0]]["exchange"]["margin_db"] == 0.02
    readme = (out / output.README).read_text()
    assert "tuner batch plan.toml" in readme and "4 task(s) (4 run now, 0 done before)" in readme
    assert not (out / "figures").exists()  # the batch draws nothing


def test_a_design_that_cannot_run_is_a_record_not_an_error(make_plan):
    # A loop the hinf designer cannot design (it has no weights): skipped, with the reason.
    plan = plans.load(make_plan('problems = ["problems/tiny.toml"]\nmethods = ["hinf"]\n'))
    (task,) = plan.tasks
    result = batch.run_task(task)
    (record,) = result["records"]
    assert (record["status"], record["task"], result["id"]) == ("skipped", task.id, task.id)
    assert batch.verdict(record) == "skipped"
    assert batch.task_line(result) == "tiny.toml main: hinf: skipped"


@pytest.mark.processes
def test_importing_the_run_layers_imports_neither_optuna_nor_dask():
    modules = ["tuner.runs.batch", "tuner.runs.plans", "tuner.runs.executors",
               "tuner.runs.sweep.space", "tuner.runs.sweep.study", "tuner.runs.sweep.trials",
               "tuner.runs.sweep.report"]  # fmt: skip
    code = (
        f"import sys; import {', '.join(modules)}; "
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'optuna', 'dask', 'distributed'}))"
    )
    found = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert found.stdout.strip() == "[]"


def test_fewer_than_one_worker_is_refused(plan_file, tmp_path):
    with pytest.raises(SpecError, match="--workers must be >= 1"):
        batch.run(plans.load(plan_file), tmp_path, workers=0)


# --- a real Dask scheduler and workers, each a process of its own ----------------------------

#: Longest a test waits for a scheduler, workers or a batch (s): a hung one fails, not blocks.
WAIT = 120


class _Cluster:
    """A Dask scheduler and single-threaded workers (no nanny: a killed worker stays dead), each
    a process importing this repository's tuner; every one is killed at the end of the test."""

    def __init__(self) -> None:
        self.env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
        self.processes: list[subprocess.Popen] = []

    def start(self, workers: int) -> tuple[str, subprocess.Popen, list[subprocess.Popen]]:
        """A scheduler on a free loopback port and ``workers`` workers, once all are up: the
        address and the processes."""
        from dask.distributed import Client

        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            address = f"tcp://127.0.0.1:{probe.getsockname()[1]}"
        port = address.rsplit(":", 1)[1]
        scheduler = self._start("dask_scheduler", "--host", "127.0.0.1", "--port", port)
        worker = ("dask_worker", address, "--nthreads", "1", "--no-nanny")
        started = [self._start(*worker) for _ in range(workers)]
        with Client(address, timeout=WAIT) as client:
            client.wait_for_workers(workers, timeout=WAIT)
            client.run(importlib.import_module, batch.__name__)  # the first task's imports
        return address, scheduler, started

    def _start(self, program: str, *argv: str) -> subprocess.Popen:
        """``distributed.cli.PROGRAM ARGV --no-dashboard`` in a process of its own."""
        command = [sys.executable, "-m", f"distributed.cli.{program}", *argv, "--no-dashboard"]
        process = subprocess.Popen(
            command, cwd=ROOT, env=self.env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        self.processes.append(process)
        return process

    def batch(self, plan: Path, out: Path, *argv: str) -> subprocess.Popen:
        """``tuner batch PLAN --out OUT ARGV`` in a process of its own."""
        command = [sys.executable, "-m", "tuner.cli", "batch", str(plan), "--out", str(out), *argv]
        process = subprocess.Popen(
            command, cwd=ROOT, env=self.env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        self.processes.append(process)
        return process

    def close(self) -> None:
        for process in self.processes:
            process.kill()
            process.wait()


@pytest.fixture
def cluster():
    pytest.importorskip("dask.distributed")
    made = _Cluster()
    yield made
    made.close()


def _after_the_first_task(process: subprocess.Popen, out: Path) -> int:
    """Wait until the batch running in ``process`` has written a task's records; how many."""
    deadline = time.monotonic() + WAIT
    while not (written := len(list((out / batch.TASKS).glob("*.json")))):
        assert process.poll() is None, f"the batch ended first: {process.communicate()[1]}"
        assert time.monotonic() < deadline, "no task finished in time"
        time.sleep(0.02)
    return written


def _finished(process: subprocess.Popen) -> tuple[int, str]:
    """The exit code and standard error of the batch in ``process``, once it ends."""
    _, error = process.communicate(timeout=WAIT)
    return process.returncode, error


def _same_records(out: Path, pooled: batch.Outcome) -> bool:
    """Whether the records the batch wrote into ``out`` are the process pool's, timings aside."""
    mine = [comparable(r) for r in read_records(out / output.RECORDS)]
    return mine == [comparable(r) for r in pooled.records]


@pytest.mark.slow
@pytest.mark.processes
def test_a_worker_killed_mid_batch_then_a_killed_client_change_no_record(
    plan_file, pooled, cluster, tmp_path
):
    outcome, _ = pooled
    address, _, workers = cluster.start(3)
    out = tmp_path / "worker-killed"
    client = cluster.batch(plan_file, out, "--scheduler", address)
    assert _after_the_first_task(client, out) < len(outcome.records)
    workers[0].kill()  # its task runs again on another worker
    code, error = _finished(client)
    assert code == 0, error
    assert _same_records(out, outcome)
    # The client killed mid-run, then the batch resumed (on the two workers left).
    out = tmp_path / "client-killed"
    client = cluster.batch(plan_file, out, "--scheduler", address)
    _after_the_first_task(client, out)
    client.kill()
    client.wait()
    kept = len(list((out / batch.TASKS).glob("*.json")))
    assert kept < len(outcome.records)
    code, error = _finished(cluster.batch(plan_file, out, "--scheduler", address, "--resume"))
    assert code == 0, error
    assert f"{kept} done before" in error
    assert _same_records(out, outcome)


@pytest.mark.slow
@pytest.mark.processes
def test_a_lost_scheduler_ends_the_batch_with_one_line_and_resume_picks_up(
    plan_file, pooled, cluster, tmp_path
):
    outcome, _ = pooled
    address, scheduler, _ = cluster.start(2)
    out = tmp_path / "out"
    client = cluster.batch(plan_file, out, "--scheduler", address)
    _after_the_first_task(client, out)
    scheduler.kill()
    code, error = _finished(client)
    assert code == 3, error
    assert "Traceback" not in error
    (message,) = [line for line in error.splitlines() if not line.startswith("tuner: batch:")]
    assert message.startswith(f"tuner: error: lost the connection to the Dask scheduler {address}")
    assert message.endswith("rerun with --resume to pick up") and str(out / batch.TASKS) in message
    kept = len(list((out / batch.TASKS).glob("*.json")))
    assert 0 < kept < len(outcome.records)
    # A fresh scheduler: the kept tasks are skipped, the rest run, the records are the pool's.
    address, _, _ = cluster.start(2)
    code, error = _finished(cluster.batch(plan_file, out, "--scheduler", address, "--resume"))
    assert code == 0, error
    assert f"{kept} done before" in error
    assert _same_records(out, outcome)
