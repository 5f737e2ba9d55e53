"""Tests of tuner.batch: plans, the process pool against a Dask LocalCluster, resuming.

The problem is a tiny one built here (an integrator with a lag, one uncertain gain, a |T| bound)
so that a QFT design and its scoring take about a second; its reference design is hand-made.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from tuner import cli
from tuner.errors import SpecError
from tuner.harness import bench
from tuner.report import tables
from tuner.runs import batch

PROBLEM = """
name = "tiny"
[loops.main]
plant = "K/(s*(s + 1))"
parameters = { K = [1, 2] }
qft = { stability = 1.5, controller = "pid" }
evaluate = { horizon = 20, samples = 5 }
[loops.main.reference.lead]
controller = "0.5*(s + 0.2)/(s + 2)"
"""

PLAN = """
name = "tiny-batch"
problems = ["problems/*.toml"]
methods = ["qft", "reference"]
samples = 5
[grid]
"qft.stability" = [1.5, 1.6]
[grid.qft]
"options.starts" = 1
"options.descend" = false
"""


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("plan")
    (folder / "problems").mkdir()
    (folder / "problems" / "tiny.toml").write_text(PROBLEM)
    (folder / "plan.toml").write_text(PLAN)
    return folder / "plan.toml"


@pytest.fixture(scope="module")
def pooled(plan_file):
    out = plan_file.parent / "pool"
    return batch.run(batch.load(plan_file), out, workers=2), out


def test_plan_expands_every_combination(plan_file):
    plan = batch.load(plan_file)
    labels = [(t.method, t.variant.label()) for t in plan.tasks]
    # Method by method, two stability levels each (qft with its options, the reference without).
    assert labels == [
        ("qft", "qft.stability=1.5, starts=1, descend=false"),
        ("qft", "qft.stability=1.6, starts=1, descend=false"),
        ("reference", "qft.stability=1.5"),
        ("reference", "qft.stability=1.6"),
    ]
    problem = batch.variant_problem(plan.tasks[1])
    assert problem.loop("main").qft.by_kind("stability").bound.text == "1.6"
    assert len({t.id for t in plan.tasks}) == 4


def test_local_cluster_gives_the_same_records_as_the_process_pool(plan_file, pooled):
    outcome, _ = pooled
    dask = pytest.importorskip("dask.distributed")
    assert dask.LocalCluster  # the scheduler below is a LocalCluster of two worker processes
    on_dask = batch.run(
        batch.load(plan_file), plan_file.parent / "dask", workers=2, scheduler=batch.LOCAL
    )
    assert on_dask.executor == "dask LocalCluster, 2 worker(s)"
    assert len(outcome.records) == 4 and outcome.ran == 4
    assert [bench.comparable(r) for r in on_dask.records] == [
        bench.comparable(r) for r in outcome.records
    ]
    # Every grid value took effect: the designs and their certificates differ with the bound.
    certified = {r["design"]: r["certified"] for r in outcome.records}
    assert certified["qft [qft.stability=1.5, starts=1, descend=false]"] is True
    margins = [r["margins_db"]["stability"] for r in outcome.records if r["method"] == "reference"]
    assert margins[0] != margins[1]


def test_resume_skips_the_done_tasks_and_refuses_without_it(plan_file, pooled):
    outcome, out = pooled
    plan = batch.load(plan_file)
    copy = plan_file.parent / "resumed"
    shutil.copytree(out, copy)
    (copy / batch.TASKS / f"{plan.tasks[1].id}.json").unlink()  # as if killed before it ended
    with pytest.raises(SpecError, match=r"3 task record\(s\) of an earlier run.*--resume"):
        batch.run(plan, copy)
    again = batch.run(plan, copy, resume=True)
    assert (again.ran, again.skipped) == (1, 3)
    assert [bench.comparable(r) for r in again.records] == [
        bench.comparable(r) for r in outcome.records
    ]


def test_cli_writes_the_harness_tables(plan_file, pooled, capsys):
    _, out = pooled
    argv = ["batch", str(plan_file), "--out", str(out), "--resume"]
    assert cli.main(argv) == cli.EXIT_OK  # every task done: nothing runs, the tables are made
    printed = capsys.readouterr().out
    assert "qft [qft.stability=1.6, starts=1, descend=false]" in printed
    stored = tables.read_records(out / bench.RECORDS)
    assert len(stored) == 4
    assert (out / "summary.csv").read_text() == tables.render(stored, "csv", "summary")
    manifest = json.loads((out / bench.MANIFEST).read_text())
    assert [t["id"] for t in manifest["tasks"]] == [t.id for t in batch.load(plan_file).tasks]
    assert "tuner batch" in (out / bench.README).read_text()


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("samples = 5", "sampels = 5"), r"plan\.toml: sampels: unknown key"),
        (("problems/*.toml", "nowhere/*.toml"), r"problems: no problem file matches"),
        (("[1.5, 1.6]", "[1.5, -1]"), r"qft\.stability"),
        (('"qft", "reference"', '"lqr"'), r"unknown method"),
        (
            ('"qft", "reference"', '"reference"'),
            r"grid\.qft: a grid sub-table for a method not run",
        ),
    ],
)
def test_bad_plan_is_a_located_error(plan_file, tmp_path, edit, message):
    shutil.copytree(plan_file.parent / "problems", tmp_path / "problems")
    path = tmp_path / "plan.toml"
    path.write_text(plan_file.read_text().replace(*edit))
    with pytest.raises(SpecError, match=message):
        batch.load(path)
