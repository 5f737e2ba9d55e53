"""A benchmark run keeps each finished (loop, method) step, and a resumed run takes the steps
finished with the same problem, loop spec, options and seeds instead of running them again."""

from __future__ import annotations

import dataclasses

import pytest

from tuner.designers import DESIGNERS
from tuner.designers.base import Designer
from tuner.harness import run as harness
from tuner.harness.finished import Finished
from tuner.harness.records import records_text
from tuner.spec import problem as problem_mod

TINY = {
    "name": "tiny",
    "loops": {
        "main": {
            "plant": "K/(s*(s + 1))",
            "parameters": {"K": [1, 2]},
            "qft": {"stability": 1.5, "controller": "pid"},
            "evaluate": {"horizon": 20, "samples": 5},
            "reference": {"lead": {"controller": "0.5*(s + 0.2)/(s + 2)"}},
        }
    },
}
QUICK = {"qft": {"starts": 1, "descend": False}}


class _Refusing(Designer):
    """Stands in for QFT: a resumed run that designs anything fails the test."""

    name, Options = "qft", DESIGNERS["qft"].Options

    def design(self, loop, options):
        raise AssertionError("a finished design was run again")


def _timeless(records):
    return records_text([{k: v for k, v in r.items() if k != "timings"} for r in records])


@pytest.fixture
def problem():
    return problem_mod.from_dict(TINY)


def test_a_resumed_run_takes_the_finished_steps_and_gives_identical_records(
    problem, tmp_path, monkeypatch
):
    folder = tmp_path / ".partial"
    first = harness.run(problem, ["qft", "reference"], options=QUICK,
                        finished=Finished.open(folder, resume=False))  # fmt: skip
    assert len(Finished(folder)) == 2  # one file per (loop, method) step
    monkeypatch.setitem(DESIGNERS, "qft", _Refusing())
    lines: list[str] = []
    again = harness.run(problem, ["qft", "reference"], options=QUICK, log=lines.append,
                        finished=Finished.open(folder, resume=True))  # fmt: skip
    assert records_text(again.records) == records_text(first.records)  # timings too: not re-run
    assert set(again.designs["main"]) == {"qft", "lead"}
    assert again.designs["main"]["qft"].controller == first.designs["main"]["qft"].controller
    assert sum("finished before, not run again" in line for line in lines) == 2


def test_other_options_specs_or_seeds_run_afresh(problem, tmp_path, monkeypatch):
    folder = tmp_path / ".partial"
    harness.run(problem, ["qft"], options=QUICK, finished=Finished.open(folder, resume=False))
    monkeypatch.setitem(DESIGNERS, "qft", _Refusing())
    other = {"qft": {"starts": 2, "descend": False}}
    tighter = dataclasses.replace(
        problem, loops={"main": problem_mod.from_dict(
            {**TINY, "loops": {"main": {**TINY["loops"]["main"], "qft": {"stability": 1.4}}}}
        ).loop("main")},
    )  # fmt: skip
    for changed, options, seed in ((problem, other, None), (tighter, QUICK, None),
                                   (problem, QUICK, 99)):  # fmt: skip
        (record,) = harness.run(changed, ["qft"], options=options, seed=seed,
                                finished=Finished.open(folder, resume=True)).records  # fmt: skip
        assert record["status"] == "failed" and "run again" in record["diagnosis"]


def test_without_resume_a_run_starts_afresh(problem, tmp_path):
    folder = tmp_path / ".partial"
    first = harness.run(problem, ["reference"], finished=Finished.open(folder, resume=False))
    again = harness.run(problem, ["reference"], finished=Finished.open(folder, resume=False))
    assert _timeless(again.records) == _timeless(first.records)
    assert again.records[0]["timings"] != first.records[0]["timings"]  # scored again
