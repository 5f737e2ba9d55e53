"""Tests of tuner.runs.sweep: optuna studies over a design space, with nothing lost.

The space (``conftest.SPACE``) is categorical over the tiny problem's |T| bound: 1.5 and 1.6 are
met by a PID; 0.9 by no design, so its trials are complete but infeasible.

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
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")

from tuner.certificate import verify  # noqa: E402
from tuner.designers import DESIGNERS  # noqa: E402
from tuner.designers.qft import QFT  # noqa: E402
from tuner.designs import load_design  # noqa: E402
from tuner.errors import SpecError  # noqa: E402
from tuner.runs.plans import variant_problem  # noqa: E402
from tuner.runs.sweep import report, space, study, trials  # noqa: E402

#: Longest a subprocess sweep may take in these tests (s): a hung one fails, not blocks.
SUBPROCESS_TIMEOUT = 120
#: The repository, whose ``tuner`` a subprocess must import (not an installed one).
ROOT = Path(__file__).resolve().parents[2]
#: The space's one dimension (an edit that adds another puts it before this one).
STABILITY = '[space."qft.stability"]'


def _complete(found) -> dict[int, tuple]:
    done = found.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    return {t.number: (tuple(t.values), tuple(sorted(t.params.items()))) for t in done}


def _completed(database: Path) -> int:
    """Completed trials in a study file, read with sqlite3 alone: opening it as an optuna storage
    would create optuna's tables, racing the sweep that is creating them."""
    try:
        with contextlib.closing(sqlite3.connect(f"file:{database}?mode=ro", uri=True)) as db:
            return db.execute("SELECT COUNT(*) FROM trials WHERE state = 'COMPLETE'").fetchone()[0]
    except sqlite3.Error:  # no file, or no table yet
        return 0


class _Crashing(QFT):
    """QFT, except that it raises for the 1.6 bound: a designer that crashes mid-sweep."""

    name = "crashy"

    def design(self, loop, options):
        if loop.qft.by_kind("stability").bound.text == "1.6":
            raise RuntimeError("solver exploded")
        return super().design(loop, options)


# --- the space file --------------------------------------------------------------------------


def test_a_space_loads_with_its_options_typed(make_space):
    loaded = space.load(make_space("plain"))
    assert (loaded.method, loaded.loop, loaded.trials, loaded.sampler_seed) == ("qft", "main", 3, 3)
    assert loaded.objectives == (("itae", "minimize"), ("hf_gain", "minimize"))
    (param,) = loaded.params
    assert (param.key, param.kind, param.choices) == (
        "qft.stability",
        "categorical",
        (1.5, 1.6, 0.9),
    )
    task = loaded.task({"qft.stability": 1.6})
    assert task.variant.overrides == (("qft.stability", 1.6),)
    assert task.variant.option_data() == {"descend": False, "starts": 1}


def test_a_nested_option_dimension_reaches_its_group(make_space):
    path = make_space("nested")
    path.write_text(
        path.read_text() + '[space."options.exchange.margin_db"]\nfloat = [0.01, 0.1]\n'
    )
    loaded = space.load(path)
    data = loaded.task({"qft.stability": 1.5, "options.exchange.margin_db": 0.05}).variant
    assert data.option_data() == {"descend": False, "starts": 1, "exchange": {"margin_db": 0.05}}


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (('itae = "minimize"', 'itea = "minimize"'),
         r"bad\.toml: objectives\.itea: unknown objective"),
        (('hf_gain = "minimize"', 'hf_gain = "least"'),
         r"bad\.toml: objectives\.hf_gain: unknown value; expected one of \['minimize'"),
        (('"options.starts" = 1', '"options.startz" = 1'),
         r"bad\.toml: fixed\.options\.startz: unknown option 'startz' \(method 'qft'\)"),
        (("choices = [1.5, 1.6, 0.9]", "choices = [1.5, -1]"), r"qft\.stability: wrong value"),
        (("choices = [1.5, 1.6, 0.9]", "float = [1.6, 1.5]"),
         r"bad\.toml: space\.qft\.stability\.float: wrong range"),
        (("choices = [1.5, 1.6, 0.9]", "float = [0.0, 1.5]\nlog = true"),
         r"space\.qft\.stability\.log: wrong log scale"),
        ((STABILITY, '[space."options.starts"]\nfloat = [1, 4]\n' + STABILITY),
         r"bad\.toml: space\.options\.starts: wrong type \(method 'qft'\); expected an integer"),
        ((STABILITY, '[space."options.seed"]\nchoices = [1, "x"]\n' + STABILITY),
         r"bad\.toml: space\.options\.seed: wrong type"),
        (('method = "qft"', 'method = "reference"'), r"bad\.toml: method: unknown method"),
        (("seed = 3", 'seed = 3\nkind = "grid"'), r"bad\.toml: sampler\.kind: unknown value"),
        (("trials = 1", "trails = 1"),
         r"bad\.toml: trails: unknown key 'trails'; did you mean 'trials'"),
        (('loop = "main"', 'loop = "mian"'), r"bad\.toml: loop: no loop 'mian'"),
    ],
)  # fmt: skip
def test_bad_space_is_a_located_error(make_space, edit, message):
    path = make_space("bad", trials=1)
    assert edit[0] in path.read_text()
    path.write_text(path.read_text().replace(*edit))
    with pytest.raises(SpecError, match=message):
        space.load(path)


# --- studies ---------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.database
def test_failing_and_infeasible_trials_are_recorded_and_the_sweep_goes_on(
    make_space, tmp_path, monkeypatch
):
    monkeypatch.setitem(DESIGNERS, "crashy", _Crashing())
    loaded = space.load(make_space("crash", trials=3, method="crashy"))
    storage = study.default_storage(tmp_path)
    opened = study.open_study(loaded, storage)
    for bound in (1.6, 0.9, 1.5):  # the crash first: the sweep must go on after it
        opened.enqueue_trial({"qft.stability": bound})
    trials.run(loaded, storage)
    found = study.load_study("crash", storage)
    by_bound = {t.params["qft.stability"]: t for t in found.trials}
    assert len(by_bound) == 3
    crashed, impossible, met = by_bound[1.6], by_bound[0.9], by_bound[1.5]
    assert crashed.state.name == "FAIL"
    assert "RuntimeError: solver exploded" in crashed.user_attrs[study.FAILURE]
    # The impossible bound: a real design and real scores, infeasible through the constraint.
    assert impossible.state.name == "COMPLETE"
    assert impossible.user_attrs[study.RESULT]["certified"] is False
    assert impossible.constraints["certificate"] > 0
    assert met.state.name == "COMPLETE" and met.constraints["certificate"] == 0
    assert set(met.user_attrs[study.RESULT]["scores"]) >= {"itae", "hf_gain", "worst_margin_db"}
    # Only the certified trial counts as best; its record is a design the certificate passes.
    assert [t.number for t in study.best(found)] == [met.number]
    assert trials.taken(found) == 3
    _check_report(found, loaded, tmp_path / "out", storage, met.number)


def _check_report(found, loaded, out, storage, best):
    written = report.report(found, out, command="tuner sweep crash.toml", storage=storage)
    names = {p.relative_to(out).as_posix() for p in written}
    assert names == {report.TRIALS, report.README, f"best/trial-{best:04d}.json"}
    design = load_design(out / "best" / f"trial-{best:04d}.json")
    problem = variant_problem(loaded.task({"qft.stability": 1.5}))
    assert verify(problem.loop("main"), design).passed
    csv_text = (out / report.TRIALS).read_text()
    assert "solver exploded" in csv_text and csv_text.count("\n") == 4
    assert csv_text.splitlines()[0].startswith(
        "trial,state,certified,violation_db,certified_as_written,margin_as_written_db,itae,hf_gain"
    )
    readme = (out / report.README).read_text()
    assert "3 trial(s): 2 complete, 1 fail; 1 certified." in readme
    assert "| trial | record | certified |" in readme and "solver exploded" in readme
    # The figures are the caller's, drawn from this data.
    data = report.figure_data(found)
    assert (data.objectives, data.directions) == (["itae", "hf_gain"], ["minimize", "minimize"])
    assert data.front == {best} and data.pareto and len(data.rows) == 3
    assert not (out / "figures").exists()
    # A report replaces best/ as a whole: a design of an earlier report does not stay.
    (out / "best" / "trial-9999.json").write_text("{}")
    (out / "study.db").write_text("the storage shares the folder: left alone")
    report.report(found, out, command="tuner sweep crash.toml", storage=storage)
    assert sorted(p.name for p in (out / "best").iterdir()) == [f"trial-{best:04d}.json"]
    assert (out / "study.db").read_text() == "the storage shares the folder: left alone"
    assert sorted(p.name for p in out.iterdir()) == ["README.md", "best", "study.db", "trials.csv"]


@pytest.mark.database
def test_the_summary_of_an_empty_study_and_a_missing_one(make_space, tmp_path):
    loaded = space.load(make_space("shown", trials=1))
    storage = study.default_storage(tmp_path)
    study.open_study(loaded, storage)  # an empty study: the summary works before any trial
    text = report.summary(study.load_study("shown", storage), storage)
    assert "0 trial(s): none yet; 0 certified." in text and "No certified design yet." in text
    with pytest.raises(SpecError, match="no study 'other' in the storage"):
        study.load_study("other", storage)


@pytest.mark.database
def test_resuming_from_another_space_is_refused_but_comments_do_not_matter(make_space, tmp_path):
    path = make_space("same", trials=1)
    storage = study.default_storage(tmp_path)
    study.open_study(space.load(path), storage)
    path.write_text("# a comment changes nothing\n" + path.read_text())
    study.open_study(space.load(path), storage)
    path.write_text(path.read_text().replace("[1.5, 1.6, 0.9]", "[1.5, 1.6]"))
    with pytest.raises(SpecError, match="made from a different space file"):
        study.open_study(space.load(path), storage)


def test_bad_trial_counts_are_refused():
    with pytest.raises(SpecError, match="--trials must be >= 1"):
        trials.check_trials(0, None)
    with pytest.raises(SpecError, match="--timeout must be > 0"):
        trials.check_trials(None, 0.0)


def _sweep_process(path: Path, out: Path, workers: int = 1) -> subprocess.Popen:
    """A sweep of the space file ``path`` into ``out`` by ``workers`` worker processes, in a
    process of its own."""
    code = (
        "import sys; from tuner.runs.sweep import space, study, trials; "
        "trials.run(space.load(sys.argv[1]), study.default_storage(sys.argv[2]), "
        "workers=int(sys.argv[3]))"
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-c", code, str(path), str(out), str(workers)]
    return subprocess.Popen(
        command, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )


@pytest.mark.slow
@pytest.mark.database
@pytest.mark.processes
def test_two_processes_share_one_sqlite_study(make_space, tmp_path):
    loaded = space.load(make_space("shared", trials=3))
    storage = study.default_storage(tmp_path)
    trials.run(loaded, storage, workers=2)
    found = study.load_study("shared", storage)
    workers = {t.user_attrs[study.WORKER]["pid"] for t in found.trials}
    assert len(workers) == 2
    # Three trials, or one more where both workers asked for the last one at the same moment.
    assert sum(t.state.name == "COMPLETE" for t in found.trials) in (3, 4)


#: kill -9s of a two-worker sweep in the test below (the audit made 10; each costs a start).
KILLS = 3


@pytest.mark.slow
@pytest.mark.database
@pytest.mark.processes
def test_repeated_kills_then_two_concurrent_runs_lose_and_duplicate_no_trial(make_space, tmp_path):
    # Each run is killed once a trial more has completed (each takes about a second); then
    # two runs at once resume the study. Enough trials that the last runs have work to share.
    count = 10
    path = make_space("hammered", trials=count)
    storage = study.default_storage(tmp_path)
    database = tmp_path / study.DATABASE
    kept: dict[int, tuple] = {}
    for _ in range(KILLS):
        run = _sweep_process(path, tmp_path, workers=2)
        deadline = time.monotonic() + SUBPROCESS_TIMEOUT
        while _completed(database) <= len(kept) and time.monotonic() < deadline:
            assert run.poll() is None, f"it ended before it was killed: {run.communicate()[1]}"
            time.sleep(0.05)
        run.kill()
        run.wait()
        time.sleep(0.5)  # its workers die with it (tests/runs/test_executors.py)
        # What was complete when it was killed: kept by every later run.
        now = _complete(study.load_study("hammered", storage))
        assert len(now) > len(kept) and all(now[n] == trial for n, trial in kept.items())
        kept = now
    assert len(kept) < count
    # Two runs at once finish the study: each reaps the killed runs' trials, none is lost.
    runs = [_sweep_process(path, tmp_path, workers=2) for _ in range(2)]
    for run in runs:
        _, error = run.communicate(timeout=SUBPROCESS_TIMEOUT)
        assert run.returncode == 0, error.decode()
    found = study.load_study("hammered", storage)
    after = _complete(found)
    assert all(after[n] == trial for n, trial in kept.items())
    # The target, or a few more where workers asked for the last trials at the same moment.
    assert count <= len(after) < count + 4
    assert len({t.number for t in found.trials}) == len(found.trials)
    # Every trial cut short was reaped as lost; but one killed before its worker's first act
    # (announcing itself) stays running, uncounted, until the heartbeat's grace period fails it:
    # at most one per killed worker.
    cut = [t for t in found.trials if t.state.name in ("FAIL", "RUNNING")]
    unannounced = [t for t in cut if study.WORKER not in t.user_attrs]
    assert all(t.user_attrs[study.FAILURE].startswith("lost") for t in cut if t not in unannounced)
    assert len(unannounced) <= 2 * KILLS
    assert trials.taken(found) == len(after)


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


@pytest.mark.slow
@pytest.mark.database
@pytest.mark.processes
def test_two_workers_share_one_study_on_a_real_postgresql_server(make_space, postgres):
    loaded = space.load(make_space("pg", trials=3))
    trials.run(loaded, postgres, workers=2)
    found = study.load_study("pg", postgres)
    assert len({t.user_attrs[study.WORKER]["pid"] for t in found.trials}) == 2
    # Three trials, or one more where both workers asked for the last one at the same moment.
    assert sum(t.state.name == "COMPLETE" for t in found.trials) in (3, 4)
    assert "sweeps" in study.redact(postgres) and found.user_attrs[study.SPACE] == loaded.identity
