"""What the command line's texts say a verdict means: the scope and the specs it judged, every
spec of the loop, the mixed-sensitivity norm in words, margins within the certificate's
tolerance shown as met. Certificates are built here (no verification runs), so every expected
word follows from the data given."""

from __future__ import annotations

import math

import pytest

from tuner import settings
from tuner.certificate import Certificate, Scope, SpecResult, StabilityResult, shown_margin
from tuner.designs import Design, Status
from tuner.lti.tf import TF
from tuner.report import texts
from tuner.spec.problem import from_dict

STABLE = StabilityResult(True, -0.2, {"K": 1.0}, 0, 0, True)
GRID = {"points": 4000, "low": 1e-3, "high": 1e3}
SAMPLES = {"count": 10, "random": 5, "seed": 1}


def _spec(name: str, margin: float, passed: bool | None = None) -> SpecResult:
    met = margin >= -settings.SPEC_TOL_DB if passed is None else passed
    return SpecResult(name, name, met, margin, 1.0, {"K": 1.0}, 1.0, 1.0)


def _norm(value: float, decides: bool = False) -> SpecResult:
    return SpecResult("hinf_norm", "norm", value <= 2 if decides else None, math.nan, 1.0,
                      {"K": 2.0}, value, 2.0 if decides else None)  # fmt: skip


def _certificate(specs, scope=Scope.ALL, stability=STABLE) -> Certificate:
    passed = stability.passed and all(s.passed is not False for s in specs)
    return Certificate(passed, stability, tuple(specs), GRID, SAMPLES, scope)


def _loop(max_norm: float | None = None):
    hinf = {"WS": "(0.5*s + 1)/(s + 1e-3)", "WU": "0.1"}
    if max_norm is not None:
        hinf["max_norm"] = max_norm
    data = {"plant": "K/(s*(s + 1))", "parameters": {"K": [1, 2]}, "qft": {"stability": 1.5},
            "hinf": hinf}  # fmt: skip
    return from_dict({"name": "t", "loops": {"main": data}}).loop("main")


def test_a_certificate_says_what_it_judged_and_what_it_misses():
    hinf = _certificate([_norm(4.8)], Scope.HINF)
    assert hinf.judged() == "closed-loop stability; no max_norm set"
    assert hinf.verdict() == "certified in the hinf scope (closed-loop stability; no max_norm set)"
    bounded = _certificate([_norm(1.5, decides=True)], Scope.HINF)
    assert bounded.judged() == "closed-loop stability, hinf_norm"
    every = _certificate([_spec("stability", -2.0), _spec("tracking_upper", -0.5), _norm(4.8)])
    assert every.where() == "against every spec (scope all)"
    assert every.misses() == "not met (stability -2 dB, tracking_upper -0.5 dB)"
    unstable = StabilityResult(False, 0.1, {"K": 2.0}, 3, 0, True)
    assert (
        _certificate([], stability=unstable)
        .misses()
        .startswith("not met (closed loop unstable on 3 plant(s)")
    )
    assert _certificate([_spec("stability", 1.0)]).misses() == "met"


@pytest.mark.parametrize(
    ("margin", "shown"),
    [(-0.9e-6, 0.0), (0.9e-6, 0.0), (-1.1e-6, -1.1e-6), (3.0, 3.0), (math.inf, math.inf)],
)
def test_margins_within_the_tolerance_are_shown_as_met(margin, shown):
    assert settings.SPEC_TOL_DB == 1e-6  # the cases above straddle it
    assert shown_margin(margin) == shown


def test_verify_text_shows_a_margin_on_the_bound_as_0_and_states_the_tolerance():
    loop = _loop()
    certificate = _certificate([_spec("stability", -6.678e-09), _norm(4.8)])
    text = texts.certificate_text(loop, Design(TF((1.0,), (1.0,))), certificate)
    assert "judged against every spec (scope all): closed-loop stability, stability" in text
    assert f"within the certificate's tolerance of ±{settings.SPEC_TOL_DB:g} dB shown as 0" in text
    row = next(line for line in text.splitlines() if line.strip().startswith("stability"))
    assert row.split()[:3] == ["stability", "ok", "0"]


def _record(details: dict, scope: Scope = Scope.HINF) -> Design:
    own = _certificate([_norm(details.get("gamma_worst", 9.9))], scope)
    return Design(TF((1.0,), (1.0,)), method="hinf", status=Status.CERTIFIED,
                  certificate=own.to_dict(), details=details)  # fmt: skip


def test_gamma_above_one_is_said_in_words():
    loop = _loop()
    every = _certificate([_spec("stability", -2.013), _norm(9.94)])
    details = {"gamma": 4.78, "plant": {"parameters": {"K": 1.5}}}
    assert texts.gamma_text(loop, details, every) == (
        "γ = 4.78 > 1: the weighted mixed-sensitivity specs W_S, W_U are not met (at the design "
        "plant K=1.5); worst over the box 9.94"
    )
    headline, gamma = texts.judgement_lines(loop, _record(details), every)
    assert headline == (
        "  certified in the hinf scope (closed-loop stability; no max_norm set) — all loop "
        "specs: not met (stability -2.013 dB)"
    )
    assert gamma.strip().startswith("γ = 4.78 > 1")


def test_gamma_at_most_one_nominally_but_not_over_the_box():
    loop = _loop(max_norm=2.0)
    every = _certificate([_norm(1.5, decides=True)])
    text = texts.gamma_text(loop, {"gamma_nominal": 0.9}, every)
    assert text == (
        "γ = 0.9 ≤ 1: the weighted mixed-sensitivity specs W_S, W_U are met (at the nominal "
        "plant); worst over the box 1.5 (> 1: not met on some plants); the certificate judges "
        "γ ≤ max_norm = 2"
    )
    # A design without a γ of its own (a QFT or a given design): the worst over the box.
    assert texts.gamma_text(loop, {}, every).startswith("γ = 1.5 > 1: ")
    assert texts.gamma_text(_loop(), {}, _certificate([_spec("stability", 1.0)])) is None
