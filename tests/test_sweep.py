"""Tests of tuner.sweep: optuna studies over a design space, with nothing lost.

The problem is a tiny one built here (an integrator with a lag, one uncertain gain, a |T| bound),
so that a QFT design and its scoring take about a second. The space is categorical over the
|T| bound: 1.5 and 1.6 are met by a PID; 0.9 cannot be met by any loop whose |T| reaches 1 at
DC (an integrating loop: T(0) = 1, Horowitz, "Quantitative Feedback Design Theory", 1993), so
its trials are complete but infeasible.

PostgreSQL: a throwaway server (initdb into a temporary folder, pg_ctl on a free loopback port,
socket in the same folder) is started by the fixture from the distribution's server binaries and
stopped at teardown. initdb refuses to run as root: as root the fixture runs the server as the
``postgres`` (else ``nobody``) user, the folder chowned to it. Skipped, with the reason, only
where no server binaries are found.
"""

from __future__ import annotations

import contextlib
import glob
import os
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")

from tuner import cli  # noqa: E402
from tuner.certificate import verify  # noqa: E402
from tuner.designs import load_design  # noqa: E402
from tuner.harness import bench  # noqa: E402
from tuner.runs import sweep  # noqa: E402

PROBLEM = """
name = "tiny"
[loops.main]
plant = "K/(s*(s + 1))"
parameters = { K = [1, 2] }
qft = { stability = 1.5, controller = "pid" }
evaluate = { horizon = 20, samples = 5 }
"""

SPACE = """
name = "{name}"
problem = "tiny.toml"
loop = "main"
method = "{method}"
samples = 5
trials = {trials}
[fixed]
"options.descend" = false
"options.starts" = 1
[objectives]
itae = "minimize"
hf_gain = "minimize"
[sampler]
seed = 3
[space."qft.stability"]
choices = [1.5, 1.6, 0.9]
"""

#: Longest a subprocess sweep may take in these tests (s): a hung one fails, not blocks.
SUBPROCESS_TIMEOUT = 120


def _space(folder: Path, name: str, trials: int, method: str = "qft") -> Path:
    (folder / "tiny.toml").write_text(PROBLEM)
    path = folder / f"{name}.toml"
    path.write_text(SPACE.format(name=name, trials=trials, method=method))
    return path


def _complete(study) -> dict[int, tuple]:
    done = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    return {t.number: (tuple(t.values), tuple(sorted(t.params.items()))) for t in done}


def _completed(database: Path) -> int:
    """Completed trials in a study file, read with sqlite3 alone: opening it as an optuna storage
    would create optuna's tables, racing the sweep that is creating them."""
    try:
        with contextlib.closing(sqlite3.connect(f"file:{database}?mode=ro", uri=True)) as db:
            return db.execute("SELECT COUNT(*) FROM trials WHERE state = 'COMPLETE'").fetchone()[0]
    except sqlite3.Error:  # no file, or no table yet
        return 0


class _Crashing(bench.Method):
    """QFT, except that it raises for the 1.6 bound: a designer that crashes mid-sweep."""

    def design(self, problem, loop, options):
        if loop.qft.by_kind("stability").bound.text == "1.6":
            raise RuntimeError("solver exploded")
        return super().design(problem, loop, options)


def test_failing_and_infeasible_trials_are_recorded_and_the_sweep_goes_on(tmp_path, monkeypatch):
    monkeypatch.setitem(bench.METHODS, "crashy", _Crashing("crashy", "tuner.designers.qft"))
    space = sweep.load(_space(tmp_path, "crash", trials=3, method="crashy"))
    storage = sweep.default_storage(tmp_path)
    study = sweep.open_study(space, storage)
    for bound in (1.6, 0.9, 1.5):  # the crash first: the sweep must go on after it
        study.enqueue_trial({"qft.stability": bound})
    sweep.run(space, storage)
    trials = {t.params["qft.stability"]: t for t in sweep.load_study("crash", storage).trials}
    assert len(trials) == 3
    crashed, impossible, met = trials[1.6], trials[0.9], trials[1.5]
    assert crashed.state.name == "FAIL"
    assert "RuntimeError: solver exploded" in crashed.user_attrs[sweep.FAILURE]
    # The impossible bound: a real design and real scores, infeasible through the constraint.
    assert impossible.state.name == "COMPLETE"
    assert impossible.user_attrs[sweep.RESULT]["certified"] is False
    assert impossible.constraints["certificate"] > 0
    assert met.state.name == "COMPLETE" and met.constraints["certificate"] == 0
    # Only the certified trial counts as best; its record is a design the certificate passes.
    assert [t.number for t in sweep.best(sweep.load_study("crash", storage))] == [met.number]
    written = sweep.report(study, tmp_path / "out", command="test", storage=storage)
    names = {p.name for p in written}
    assert {"trials.csv", "history.png", "pareto.png", "README.md"} <= names
    design = load_design(tmp_path / "out" / "best" / f"trial-{met.number:04d}.json")
    problem = sweep.variant_problem(space.task({"qft.stability": 1.5}))
    assert verify(problem.loop("main"), design).passed
    csv_text = (tmp_path / "out" / "trials.csv").read_text()
    assert "solver exploded" in csv_text and csv_text.count("\n") == 4
    readme = (tmp_path / "out" / "README.md").read_text()
    assert "3 trial(s): 2 complete, 1 fail; 1 certified." in readme


def test_sweep_show_prints_the_state_and_names_a_missing_study(tmp_path, capsys):
    space = sweep.load(_space(tmp_path, "shown", trials=1))
    storage = sweep.default_storage(tmp_path)
    sweep.open_study(space, storage)  # an empty study: show works before any trial
    assert cli.main(["sweep", "show", "shown", "--out", str(tmp_path)]) == cli.EXIT_OK
    assert "0 trial(s): none yet; 0 certified." in capsys.readouterr().out
    assert cli.main(["sweep", "show", "other", "--storage", storage]) == cli.EXIT_BAD_INPUT
    assert "no study 'other' in the storage" in capsys.readouterr().err


def _tuner(*argv: str) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "tuner.cli", *argv]
    return subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def test_sigkill_mid_sweep_then_resume_keeps_every_completed_trial(tmp_path):
    # Enough trials that the sweep is still running when two have completed (each takes a
    # fraction of a second).
    trials = 12
    path = _space(tmp_path, "killed", trials=trials)
    out = tmp_path / "out"
    storage = sweep.default_storage(out)
    process = _tuner("sweep", str(path), "--out", str(out))
    deadline = time.monotonic() + SUBPROCESS_TIMEOUT
    while _completed(out / sweep.DATABASE) < 2 and time.monotonic() < deadline:
        if process.poll() is not None:
            error = process.communicate()[1].decode()
            pytest.fail(f"the sweep ended before it was killed: {error}")
        time.sleep(0.05)
    process.send_signal(signal.SIGKILL)
    process.wait()
    # What was complete when it was killed (a killed process completes nothing more).
    before = _complete(sweep.load_study("killed", storage))
    assert len(before) >= 2
    # Resume: the same command; the killed process's running trial is failed as lost.
    space = sweep.load(path)
    sweep.run(space, storage)
    study = sweep.load_study("killed", storage)
    after = _complete(study)
    assert all(after[number] == kept for number, kept in before.items())
    states = [t.state.name for t in study.trials]
    assert states.count("COMPLETE") == trials, states
    lost = [t for t in study.trials if t.state.name == "FAIL"]
    assert all(t.user_attrs[sweep.FAILURE].startswith("lost") for t in lost)
    # Killed in the moment between its creation and its worker's first act, a trial stays
    # running (until the heartbeat's grace period fails it) and does not count.
    unannounced = [t for t in study.trials if t.state.name == "RUNNING"]
    assert all(sweep.WORKER not in t.user_attrs for t in unannounced) and len(unannounced) <= 1
    assert len({t.number for t in study.trials}) == len(study.trials)
    # No draw replayed: the resumed sampler is seeded afresh (the space has three points, so
    # values repeat; the trials' numbers and records do not).
    assert len(study.trials) == trials + len(lost) + len(unannounced)


def test_two_processes_share_one_sqlite_study(tmp_path):
    space = sweep.load(_space(tmp_path, "shared", trials=3))
    storage = sweep.default_storage(tmp_path)
    sweep.run(space, storage, workers=2)
    study = sweep.load_study("shared", storage)
    workers = {t.user_attrs[sweep.WORKER]["pid"] for t in study.trials}
    assert len(workers) == 2
    # Three trials, or one more where both workers asked for the last one at the same moment.
    assert sum(t.state.name == "COMPLETE" for t in study.trials) in (3, 4)


def test_bad_space_is_a_located_error(tmp_path):
    path = _space(tmp_path, "bad", trials=1)
    path.write_text(path.read_text().replace('itae = "minimize"', 'itea = "minimize"'))
    with pytest.raises(sweep.SpecError, match=r"bad\.toml: objectives\.itea: unknown objective"):
        sweep.load(path)


def test_resuming_from_another_space_is_refused_but_comments_do_not_matter(tmp_path):
    path = _space(tmp_path, "same", trials=1)
    storage = sweep.default_storage(tmp_path)
    sweep.open_study(sweep.load(path), storage)
    path.write_text("# a comment changes nothing\n" + path.read_text())
    sweep.open_study(sweep.load(path), storage)
    path.write_text(path.read_text().replace("[1.5, 1.6, 0.9]", "[1.5, 1.6]"))
    with pytest.raises(sweep.SpecError, match="made from a different space file"):
        sweep.open_study(sweep.load(path), storage)


# --- PostgreSQL ----------------------------------------------------------------------------------


def _server_binaries() -> Path | None:
    for candidate in [
        shutil.which("pg_ctl"),
        *sorted(glob.glob("/usr/lib/postgresql/*/bin/pg_ctl")),
    ]:
        if candidate and (Path(candidate).parent / "initdb").exists():
            return Path(candidate).resolve().parent
    return None


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture
def postgres():
    """A PostgreSQL server on a loopback port for this test: its SQLAlchemy URL."""
    pytest.importorskip("psycopg2")
    binaries = _server_binaries()
    if binaries is None:
        pytest.skip("no PostgreSQL server binaries (initdb, pg_ctl) found on this machine")
    folder = Path(tempfile.mkdtemp(prefix="tuner-pg-"))
    as_user: list[str] = []
    if os.geteuid() == 0:  # initdb refuses root: run the server as an unprivileged user
        user = "postgres" if _user_exists("postgres") else "nobody"
        shutil.chown(folder, user)
        as_user = ["runuser", "-u", user, "--"]
    data, port = folder / "data", _free_port()

    def run(*argv: str) -> None:
        subprocess.run([*as_user, *argv], check=True, capture_output=True, timeout=60)

    run(str(binaries / "initdb"), "-D", str(data), "-U", "tuner", "--auth=trust", "-E", "UTF8")
    options = f"-k {folder} -p {port} -c listen_addresses=127.0.0.1"
    log = folder / "server.log"
    run(str(binaries / "pg_ctl"), "-D", str(data), "-o", options, "-l", str(log), "-w", "start")
    try:
        import psycopg2

        connection = psycopg2.connect(host="127.0.0.1", port=port, user="tuner", dbname="postgres")
        connection.autocommit = True
        connection.cursor().execute("CREATE DATABASE sweeps")
        connection.close()
        yield f"postgresql+psycopg2://tuner@127.0.0.1:{port}/sweeps"
    finally:
        run(str(binaries / "pg_ctl"), "-D", str(data), "-m", "immediate", "-w", "stop")
        shutil.rmtree(folder, ignore_errors=True)


def _user_exists(name: str) -> bool:
    import pwd

    try:
        pwd.getpwnam(name)
    except KeyError:
        return False
    return True


def test_two_workers_share_one_study_on_a_real_postgresql_server(tmp_path, postgres):
    space = sweep.load(_space(tmp_path, "pg", trials=3))
    sweep.run(space, postgres, workers=2)
    study = sweep.load_study("pg", postgres)
    assert len({t.user_attrs[sweep.WORKER]["pid"] for t in study.trials}) == 2
    # Three trials, or one more where both workers asked for the last one at the same moment.
    assert sum(t.state.name == "COMPLETE" for t in study.trials) in (3, 4)
    assert "sweeps" in sweep.redact(postgres) and study.user_attrs["space"] == space.identity
