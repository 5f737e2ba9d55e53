"""``tuner batch`` and ``tuner sweep`` from the command line: what they write and print, bad
plans refused before anything runs (with exit code 2), and a lost executor (exit code 3).

The problem is the tiny one of the runs' tests (an integrator with a lag, one uncertain gain,
``|T| <= 1.5``); the plans run its hand-made reference design and one quick QFT design.
"""

from __future__ import annotations

import json

import pytest

from tests import tiny
from tuner.cli import EXIT_BAD_INPUT, EXIT_OK, main
from tuner.cli.runs import EXIT_INTERNAL
from tuner.errors import ExecutorLost
from tuner.harness.records import read_records
from tuner.runs import batch
from tuner.runs.sweep import trials

PROBLEM = tiny.PROBLEM
PLAN = """
name = "tiny-batch"
problems = ["tiny.toml"]
methods = ["reference"]
samples = 5
[grid]
"qft.stability" = [1.5, 1.6]
"""

SPACE = (
    'name = "tiny-sweep"\nproblem = "tiny.toml"\nloop = "main"\nmethod = "qft"\n'
    'samples = 5\ntrials = 2\n[fixed]\n"options.descend" = false\n"options.starts" = 1\n'
    '[objectives]\nitae = "minimize"\n[sampler]\nseed = 3\n'
    '[space."qft.stability"]\nchoices = [1.5, 1.6]\n'
)


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "tiny.toml").write_text(PROBLEM)
    return tmp_path


def test_batch_writes_records_and_prints_the_summary(capsys, folder):
    (folder / "plan.toml").write_text(PLAN)
    out = folder / "out"
    assert main(["batch", str(folder / "plan.toml"), "--out", str(out)]) == EXIT_OK
    printed = capsys.readouterr()
    records = read_records(out / "records.jsonl")
    assert [r["design"] for r in records] == [
        "lead [qft.stability=1.5]", "lead [qft.stability=1.6]",
    ]  # fmt: skip
    assert all(r["certified"] for r in records)
    assert printed.out.startswith("**Every design scored alike")
    assert "wrote" in printed.err and len(list((out / "tasks").glob("*.json"))) == 2
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["command"].startswith("tuner batch")


def test_a_plan_with_an_unknown_option_is_refused_before_anything_runs(capsys, folder):
    plan = PLAN.replace('methods = ["reference"]', 'methods = ["qft"]') + (
        '[grid.qft]\n"options.startz" = [1, 2]\n'
    )
    (folder / "plan.toml").write_text(plan)
    out = folder / "out"
    assert main(["batch", str(folder / "plan.toml"), "--out", str(out)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "plan.toml: grid.qft.options.startz: unknown option 'startz'" in err
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.database
def test_sweep_runs_reports_and_shows_a_study(capsys, folder):
    space = folder / "space.toml"
    space.write_text(SPACE)
    out = folder / "sweep"
    assert main(["sweep", str(space), "--out", str(out)]) == EXIT_OK
    printed = capsys.readouterr()
    assert "# Sweep: tiny-sweep" in printed.out and "2 trial(s)" in printed.out
    written = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert {"trials.csv", "README.md", "figures/history.png", "study.db"} <= written
    assert any(name.startswith("best/trial-") for name in written)
    assert main(["sweep", "show", "tiny-sweep", "--out", str(out)]) == EXIT_OK
    assert "# Sweep: tiny-sweep" in capsys.readouterr().out
    assert main(["sweep", "show", "other", "--out", str(out)]) == EXIT_BAD_INPUT
    assert "no study 'other'" in capsys.readouterr().err


def test_sweep_show_without_a_storage_says_how_to_make_one_and_creates_none(capsys, tmp_path):
    pytest.importorskip("optuna")
    out = tmp_path / "never-swept"
    assert main(["sweep", "show", "tiny-sweep", "--out", str(out)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "no sweep storage" in err and "does not exist" in err and "tuner sweep" in err
    assert not out.exists()


def _lose_the_executor(*args, **kwargs):
    raise ExecutorLost("lost the connection to the Dask scheduler tcp://127.0.0.1:1")


def test_a_lost_executor_ends_batch_and_sweep_with_one_line_and_exit_3(capsys, folder, monkeypatch):
    pytest.importorskip("optuna")
    # What the executors raise for a lost scheduler (tests/runs/test_batch.py kills a real one).
    monkeypatch.setattr(batch, "run", _lose_the_executor)
    monkeypatch.setattr(trials, "run", _lose_the_executor)
    (folder / "plan.toml").write_text(PLAN)
    (folder / "space.toml").write_text(SPACE)
    out = folder / "out"
    lost = "tuner: error: lost the connection to the Dask scheduler tcp://127.0.0.1:1; "
    for argv, kept in [
        (["batch", "plan.toml"], f"the finished tasks are in {out / 'tasks'}: rerun with --resume"),
        (["sweep", "space.toml"], "every finished trial is in the study: rerun"),
    ]:
        argv[1] = str(folder / argv[1])
        code = main([*argv, "--out", str(out), "--scheduler", "tcp://127.0.0.1:1"])
        assert code == EXIT_INTERNAL
        (line,) = capsys.readouterr().err.splitlines()
        assert line == f"{lost}{kept} to pick up"
