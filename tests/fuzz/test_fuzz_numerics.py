"""Fuzzed files that load, through the numerics: the certificate and the step scores of a design on
a loaded loop are a verdict or a SpecError, within a time bound, never a traceback from inside
(issue 21, item 5).

Budgets are small (a few random plants, a short frequency grid), so that each verify takes a
fraction of a second: a deadline overrun is unbounded work, not a slow machine.
"""

from __future__ import annotations

import math
import tomllib

import pytest
from hypothesis import HealthCheck, given
from hypothesis import settings as hsettings

from tests.fuzz import strategies
from tuner import api
from tuner.designs import Design
from tuner.errors import SpecError
from tuner.lti.tf import TF

#: A cheap certificate: the nominal, corner and edge plants, two random ones, 200 frequencies.
CHEAP = {"random_samples": 2, "points": 200}
VERIFYING = hsettings(
    max_examples=30,
    deadline=5000,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@pytest.fixture(scope="module")
def tiny():
    return api.load(tomllib.loads(strategies.TINY_PROBLEM)).loop("main")


def verdict_or_refusal(loop, design) -> None:
    """The cheap certificate of ``design`` on ``loop`` is a verdict and its step scores are
    numbers (SpecError is bad input)."""
    try:
        certificate = api.verify(loop, design, **CHEAP)
        scores = api.evaluate(loop, design, random=CHEAP["random_samples"])
    except SpecError:
        return
    assert len(scores.corners.indices.iae) == len(scores.corners.samples)
    assert isinstance(certificate.passed, bool)
    assert certificate.passed == (
        certificate.stability.passed and all(s.passed is not False for s in certificate.specs)
    )
    for spec in certificate.specs:
        assert not (spec.passed and math.isnan(spec.margin_db))


@VERIFYING
@given(record=strategies.design_records())
def test_fuzzed_designs_on_the_tiny_loop_give_a_verdict(tiny, record):
    try:
        design = api.as_design(record)
    except SpecError:
        return
    verdict_or_refusal(tiny, design)


@pytest.mark.slow
@hsettings(VERIFYING, max_examples=60, deadline=10_000)
@given(table=strategies.problem_tables())
def test_fuzzed_problems_verify_their_reference_designs(table):
    try:
        problem = api.load(table)
    except SpecError:
        return
    for loop in problem.loops.values():
        designs = [r.design(loop.name) for r in loop.references.values()]
        for design in designs or [Design(TF((1.0,), (1.0,)))]:
            verdict_or_refusal(loop, design)
