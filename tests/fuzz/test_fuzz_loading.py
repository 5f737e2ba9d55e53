"""Fuzzed problem, design, plan and space files through the loaders (issue 21, item 5).

The property of every loader: a file either loads or raises :class:`tuner.errors.SpecError`
(bad input, located), never another exception, and loading never executes anything written in
it (no payload of :data:`strategies.PAYLOADS` leaves its marker). The strategies are in
``tests/fuzz/strategies.py``; ``benchmarks/fuzz.py`` runs them at a larger size.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given
from hypothesis import settings as hsettings

from tests.fuzz import strategies
from tuner import api
from tuner.errors import SpecError
from tuner.runs import plans
from tuner.runs.sweep import space as sweep_space

#: The suite's budget: bounded examples, each load well under a second (a load that takes longer
#: than the deadline fails the test, as unbounded work from a small file would).
LOADING = hsettings(
    max_examples=150,
    deadline=2000,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """The working folder of the loads: where a payload would leave its marker file, and where
    the plans and spaces find the tiny problem."""
    found = tmp_path_factory.mktemp("fuzz")
    (found / strategies.TINY_FILE).write_text(strategies.TINY_PROBLEM, encoding="utf-8")
    return found


def refused_or_loaded(load, folder: Path):
    """``load()`` run in ``folder``: its result, or None for a SpecError; no marker left."""
    os.environ.pop(strategies.MARKER_ENV, None)
    try:
        with contextlib.chdir(folder):
            return load()
    except SpecError:
        return None
    finally:
        assert strategies.MARKER_ENV not in os.environ, "a payload was executed"
        assert not (folder / strategies.MARKER_FILE).exists(), "a payload was executed"


def _written(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


@LOADING
@given(text=strategies.problem_texts())
def test_problem_files_load_or_are_refused(folder, text):
    path = _written(folder, "problem.toml", text)
    problem = refused_or_loaded(lambda: api.load(path), folder)
    if problem is not None:
        assert problem.loops and problem.source == str(path)


@LOADING
@given(table=strategies.problem_tables())
def test_problem_tables_load_or_are_refused(folder, table):
    refused_or_loaded(lambda: api.load(table), folder)


@LOADING
@given(text=strategies.design_texts())
def test_design_files_load_or_are_refused(folder, text):
    path = _written(folder, "design.json", text)
    design = refused_or_loaded(lambda: api.as_design(path), folder)
    if design is not None:
        assert design.controller.den and any(c != 0 for c in design.controller.den)


@LOADING
@given(record=strategies.design_records())
def test_design_records_load_or_are_refused(folder, record):
    refused_or_loaded(lambda: api.as_design(record), folder)


@hsettings(LOADING, max_examples=60)
@given(table=strategies.plan_tables())
def test_plans_load_or_are_refused(folder, table):
    path = _written(folder, "plan.toml", strategies.dumps_toml(table))
    plan = refused_or_loaded(lambda: plans.load(path), folder)
    if plan is not None:
        assert all(task.loop == "main" for task in plan.tasks)


@hsettings(LOADING, max_examples=60)
@given(table=strategies.space_tables())
def test_spaces_load_or_are_refused(folder, table):
    path = _written(folder, "space.toml", strategies.dumps_toml(table))
    found = refused_or_loaded(lambda: sweep_space.load(path), folder)
    if found is not None:
        assert found.loop == "main" and found.params


@pytest.mark.parametrize(
    ("strategy", "name", "load"),
    [
        (strategies.problem_texts(), "p.toml", api.load),
        (strategies.design_texts(), "d.json", api.as_design),
        (strategies.plan_tables().map(strategies.dumps_toml), "plan.toml", plans.load),
        (strategies.space_tables().map(strategies.dumps_toml), "space.toml", sweep_space.load),
    ],
    ids=["problems", "designs", "plans", "spaces"],
)
def test_the_strategies_reach_both_outcomes(folder, strategy, name, load):
    # A fuzz suite that only ever refuses (or only accepts) tests one branch: a seeded corpus of
    # each strategy holds files that load (its valid-shaped bases) and files refused.
    outcomes = [
        refused_or_loaded(lambda t=text: load(_written(folder, name, t)), folder) is not None
        for text in strategies.corpus(strategy, 30, seed_value=21)
    ]
    assert any(outcomes) and not all(outcomes)
