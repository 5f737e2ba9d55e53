"""Tests of a sweep's report against what a user reads: the files in its folder are the ones its
README names, each best record agrees with ``trials.csv``, a best design is also judged against
the problem file as written, optuna's tools see the objectives' names, and docs/sweeps.md's
Python snippet runs on a fresh clone.

Reference levels (``conftest``): a PID meets |T| <= 1.5 on the tiny problem; no integrating loop
meets |T| <= 0.9 (T(0) = 1: Horowitz, "Quantitative Feedback Design Theory", 1993), so its
worst margin against 0.9 is at most 20 log10(0.9) dB; a design with |T| <= 1.5 meets |T| <= 1.6
with a margin of at least 20 log10(1.6/1.5) dB.
"""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")

from tuner.errors import SpecError  # noqa: E402
from tuner.runs.sweep import report, space, study, trials  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
#: The space file and output folder the docs' snippet reads (``make sweeps``).
SWEEP_SPACE = ROOT / "problems" / "plans" / "manipulator-sweep.toml"
SWEEP_OUT = "results/sweep"
#: Lowest certificate margin (dB) a certified design may show (its tolerance: rounding).
MARGIN_TOLERANCE_DB = 1e-6


def _sweep(path: Path, storage: str, bounds: list[float]) -> optuna.Study:
    """A sweep of the space file ``path`` whose trials take ``bounds`` in order."""
    loaded = space.load(path)
    opened = study.open_study(loaded, storage)
    for bound in bounds:
        opened.enqueue_trial({"qft.stability": bound})
    trials.run(loaded, storage, trials=len(bounds))
    return study.load_study(loaded.name, storage)


def _csv_rows(out: Path) -> dict[int, dict[str, str]]:
    with (out / report.TRIALS).open(newline="") as handle:
        return {int(row["trial"]): row for row in csv.DictReader(handle)}


def _readme_records(out: Path) -> set[str]:
    return set(re.findall(r"\| (best/trial-\d{4}\.json) \|", (out / report.README).read_text()))


@pytest.mark.database
def test_best_records_are_this_runs_and_agree_with_trials_csv(make_space, tmp_path):
    # Two runs of different trials into one folder: the first's best record (trial 0) would
    # stay, and disagree with the second's trial 0 (infeasible), unless the report removes it.
    path, out = make_space("twice"), tmp_path / "out"
    stores = [f"sqlite:///{tmp_path / name}" for name in ("first.db", "second.db")]
    first = _sweep(path, stores[0], [1.5])
    report.report(first, out, command="tuner sweep twice.toml", storage=stores[0])
    assert {p.name for p in (out / "best").iterdir()} == {"trial-0000.json"}
    second = _sweep(path, stores[1], [0.9, 1.5])
    written = report.report(second, out, command="tuner sweep twice.toml", storage=stores[1])
    on_disk = {p.relative_to(out).as_posix() for p in (out / "best").iterdir()}
    best_written = {p.relative_to(out).as_posix() for p in written if p.parent.name == "best"}
    assert on_disk == best_written == _readme_records(out) == {"best/trial-0001.json"}
    table = _csv_rows(out)
    assert table[0]["certified"] == "false"
    for name in on_disk:
        record = json.loads((out / name).read_text())
        row = table[record["trial"]]
        assert row["certified"] == "true"
        for objective, value in record["objectives"].items():
            assert float(row[objective]) == pytest.approx(value, rel=1e-12)
        assert row["certified_as_written"] == str(record["as_written"]["certified"]).lower()
        assert float(row["margin_as_written_db"]) == pytest.approx(
            record["as_written"]["worst_margin_db"], rel=1e-12
        )
    readme = (out / report.README).read_text()
    names = re.search(r"Files: (.*)", readme).group(1)
    assert "`figures/history.png`, `figures/pareto.png`" in names  # two objectives


def _space_on(make_space, name: str, written_bound: float) -> Path:
    """The space ``name`` on a copy of the tiny problem whose |T| bound reads ``written_bound``."""
    path = make_space(name)
    problems = path.parent / "problems"
    tiny = (problems / "tiny.toml").read_text()
    assert "stability = 1.5" in tiny
    (problems / f"{name}.toml").write_text(
        tiny.replace("stability = 1.5", f"stability = {written_bound}")
    )
    path.write_text(path.read_text().replace("problems/tiny.toml", f"problems/{name}.toml"))
    return path


@pytest.mark.database
@pytest.mark.parametrize(
    ("written_bound", "passes"),
    [(1.6, True), (0.9, False)],
)
def test_a_best_design_is_judged_against_the_problem_as_written(
    make_space, tmp_path, written_bound, passes
):
    # The trial's own level is 1.5 (met); the file says 1.6 (met a fortiori) or 0.9 (never met).
    path = _space_on(make_space, "written", written_bound)
    out = tmp_path / "out"
    found = _sweep(path, study.default_storage(out), [1.5])
    (winner,) = study.best(found)
    report.report(
        found, out, command="tuner sweep written.toml", storage=study.default_storage(out)
    )
    (row,) = _csv_rows(out).values()
    assert row["certified"] == "true" and row["certified_as_written"] == str(passes).lower()
    margin = float(row["margin_as_written_db"])
    if passes:
        assert margin >= 20 * math.log10(1.6 / 1.5) - MARGIN_TOLERANCE_DB
    else:
        assert margin <= 20 * math.log10(0.9) + MARGIN_TOLERANCE_DB
    record = json.loads((out / f"best/trial-{winner.number:04d}.json").read_text())
    assert record["as_written"]["certified"] is passes
    assert record["as_written"]["problem"].endswith("problems/written.toml")
    readme = (out / report.README).read_text()
    passing = re.search(r"- pass the problem as written: (.*)", readme).group(1)
    own_only = re.search(r"- pass only their trial's own .*?: (.*)", readme).group(1)
    if passes:
        assert (passing, own_only) == ("trial 0", "none")
    else:
        assert passing == "none" and own_only.startswith("trial 0 (worst margin -")


@pytest.mark.database
def test_the_objectives_are_optunas_metric_names_also_on_resume(make_space, tmp_path):
    loaded = space.load(make_space("named"))
    storage = study.default_storage(tmp_path)
    assert study.open_study(loaded, storage).metric_names == ["itae", "hf_gain"]
    # A study made before tuner named them (plain optuna): a resume names them.
    other = f"sqlite:///{tmp_path / 'older.db'}"
    optuna.create_study(study_name="named", storage=other, directions=loaded.directions)
    assert optuna.load_study(study_name="named", storage=other).metric_names is None
    study.open_study(loaded, other)
    assert optuna.load_study(study_name="named", storage=other).metric_names == ["itae", "hf_gain"]


def test_reading_a_missing_sqlite_storage_is_an_error_and_creates_nothing(tmp_path):
    storage = study.default_storage(tmp_path / "results" / "sweep")
    with pytest.raises(
        SpecError, match=r"no sweep storage: .*study\.db does not exist.*tuner sweep"
    ):
        study.load_study("manipulator-joint1-qft", storage)
    assert list(tmp_path.iterdir()) == []


# --- docs/sweeps.md's Python snippet ------------------------------------------------------------


def _snippet() -> str:
    text = (ROOT / "docs" / "sweeps.md").read_text(encoding="utf-8")
    (code,) = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    return code


def _run_snippet(folder: Path, monkeypatch) -> None:
    monkeypatch.chdir(folder)
    exec(compile(_snippet(), "docs/sweeps.md", "exec"), {"__name__": "docs_sweeps"})  # our docs


def test_the_snippet_reads_the_study_make_sweeps_writes():
    code = _snippet()
    assert f'study_name="{space.load(SWEEP_SPACE).name}"' in code
    assert f'Path("{SWEEP_OUT}/{study.DATABASE}")' in code
    assert f"--out {SWEEP_OUT}" in (ROOT / "Makefile").read_text()


def test_the_snippet_on_a_fresh_clone_says_what_to_run_and_creates_nothing(tmp_path, monkeypatch):
    with pytest.raises(FileNotFoundError, match="run `make sweeps` first"):
        _run_snippet(tmp_path, monkeypatch)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.database
def test_the_snippet_reads_a_study_once_made(make_space, tmp_path, monkeypatch, capsys):
    name = space.load(SWEEP_SPACE).name  # the tiny space under the manipulator sweep's name
    path = make_space(name, trials=1)
    _sweep(path, study.default_storage(tmp_path / SWEEP_OUT), [1.5])
    _run_snippet(tmp_path, monkeypatch)
    assert capsys.readouterr().out == "1 ['itae', 'hf_gain'] [0]\n"
