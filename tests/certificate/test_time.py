"""The certificate's time-domain specs on loops whose step responses are known in closed form.

References: G. F. Franklin, J. D. Powell, A. Emami-Naeini, *Feedback Control of Dynamic Systems*
(8th ed., 2019), section 3.4: a first-order loop ``a/(s + a)`` reaches ``1 - e^{-a t}`` (no
overshoot; it enters a band of ``b`` of its final value at ``t = ln(1/b)/a``), and the standard
second-order loop ``wn^2/(s^2 + 2 zeta wn s + wn^2)`` overshoots by
``100 exp(-pi zeta / sqrt(1 - zeta^2))`` % (eq. 3.60); the final-value theorem (section 3.1.6)
gives the steady-state errors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tuner import settings
from tuner.certificate import Certificate, Scope, verify
from tuner.certificate.time import margins_db
from tuner.designs import Design
from tuner.lti.tf import TF
from tuner.spec.problem import from_dict

GAIN = 4.0  # C(s) = k on P = K/s, K in [1, 2]: T = kK/(s + kK), u = C S r, P S = K/(s + kK)


def first_order(**time: float):
    data = {"plant": "K/s", "parameters": {"K": [1, 2]}, "qft": {"stability": 1.3}, "time": time}
    return from_dict({"name": "first", "loops": {"main": data}}).loop("main")


def proportional(k: float = GAIN) -> Design:
    return Design(TF((k,), (1.0,)))


def test_first_order_loop_values_are_the_closed_form():
    loop = first_order(reference=2.0, peak_effort=9.0, overshoot=5.0, settling_time=3.0,
                       disturbance=0.5, steady_state_error=0.3)  # fmt: skip
    certificate = verify(loop, proportional())
    # Peak effort: u = k S r with S(inf) = 1 is largest at t = 0+, k r = 8 for every K.
    assert certificate.spec("peak_effort").value == pytest.approx(2.0 * GAIN, rel=1e-9)
    # 2 % settling: ln(50)/(k K), slowest at K = 1.
    settling = certificate.spec("settling_time")
    assert settling.value == pytest.approx(math.log(50) / GAIN, rel=1e-4)
    assert settling.parameters == {"K": 1.0}
    # No overshoot: margin capped, met.
    overshoot = certificate.spec("overshoot")
    assert overshoot.value == pytest.approx(0.0, abs=1e-9)
    assert overshoot.margin_db == settings.TIME_MARGIN_CAP_DB
    # e(inf) = d |P S|(0) = d/k for every K.
    assert certificate.spec("steady_state_error").value == pytest.approx(0.5 / GAIN, rel=1e-12)
    assert certificate.passed


def test_margins_are_decibels_of_limit_over_value_positive_when_met():
    loop = first_order(peak_effort=2.0, settling_time=2.0)
    certificate = verify(loop, proportional())
    effort = certificate.spec("peak_effort")
    assert effort.margin_db == pytest.approx(20 * math.log10(2.0 / GAIN), rel=1e-9)
    assert effort.passed is False and not certificate.passed
    assert certificate.spec("settling_time").passed is True
    assert effort.frequency is None and effort.violations
    assert all(v["frequency"] is None and v["margin_db"] < 0 for v in effort.violations)


def test_second_order_overshoot_is_the_textbook_value():
    zeta, wn = 0.4, 3.0  # P = 1/(s (s + 2 zeta wn)) and C = wn^2: the standard second-order loop
    data = {
        "plant": f"1/(s*(s + {2 * zeta * wn}))",
        "qft": {"stability": 2.0},
        "time": {"overshoot": 30.0, "peak_effort": 100.0},
    }
    loop = from_dict({"name": "second", "loops": {"main": data}}).loop("main")
    certificate = verify(loop, proportional(wn**2))
    expected = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert certificate.spec("overshoot").value == pytest.approx(expected, rel=1e-5)
    # u = wn^2 (r - y) is largest at t = 0+: wn^2.
    assert certificate.spec("peak_effort").value == pytest.approx(wn**2, rel=1e-9)


def test_an_integrating_plant_needs_integral_action_against_an_input_disturbance():
    loop = first_order(steady_state_error=1e-6)
    assert not verify(loop, proportional()).passed  # leaves d/k = 0.25
    pi = Design(TF((GAIN, 1.0), (1.0, 0.0)))  # k + 1/s: P S(0) = 0
    result = verify(loop, pi).spec("steady_state_error")
    assert result.passed and result.value == 0.0


def test_an_improper_controller_has_an_infinite_peak_effort():
    loop = first_order(peak_effort=1e6)
    pd = Design(TF((0.5, GAIN), (1.0,)))  # k + 0.5 s, no prefilter: u(0+) is an impulse
    result = verify(loop, pd).spec("peak_effort")
    assert result.value == math.inf and result.margin_db == -math.inf and not result.passed


@pytest.mark.parametrize("scope", list(Scope))
def test_time_specs_decide_in_every_scope(scope):
    loop = first_order(peak_effort=2.0)
    certificate = verify(loop, proportional(), scope=scope)
    assert "peak_effort" in certificate.margins_db() and not certificate.passed


def test_time_results_survive_the_json_form():
    certificate = verify(first_order(peak_effort=9.0, overshoot=5.0), proportional())
    again = Certificate.from_dict(certificate.to_dict())
    assert again.spec("peak_effort") == certificate.spec("peak_effort")
    assert again.spec("overshoot").margin_db == settings.TIME_MARGIN_CAP_DB


@given(
    st.lists(st.floats(min_value=0.0, max_value=1e12), min_size=1, max_size=20),
    st.floats(min_value=1e-6, max_value=1e6),
)
def test_a_time_margin_is_positive_exactly_when_the_limit_holds(values, limit):
    margins = margins_db(np.array(values), limit)
    for value, margin in zip(values, margins, strict=True):
        assert margin <= settings.TIME_MARGIN_CAP_DB
        assert (margin >= 0) == (value <= limit) or math.isclose(value, limit, rel_tol=1e-12)
        if value > limit * 10 ** (-settings.TIME_MARGIN_CAP_DB / 20):
            assert margin == pytest.approx(20 * math.log10(limit / value), abs=1e-9)


def test_an_undefined_or_infinite_value_has_no_margin():
    assert list(margins_db(np.array([math.nan, math.inf]), 1.0)) == [-math.inf, -math.inf]
