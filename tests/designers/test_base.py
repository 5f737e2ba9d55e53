"""The designer contract's shared parts: the diagnosis of a failing certificate keeps its data
and prints as sentences, with a near miss said in the headline.

Known answer (hand derivation): on P = K/s with C = k, S = s/(s + K k), so |S(jw)| =
w/sqrt(w^2 + (K k)^2) grows with w and falls with K. Against |S| <= b up to w0 the worst plant is
the smallest K at w0, and k = sqrt((w0/(b r))^2 - 1)/K_low with r = 10^(m/20) misses by m dB.
"""

from __future__ import annotations

import math

import pytest

from tuner.certificate import verify
from tuner.designers import designer
from tuner.designers.base import Designer, Stopwatch, diagnosis
from tuner.designs import Design, Status
from tuner.lti.tf import TF
from tuner.spec.problem import from_dict

BOUND, W0, K_LOW = 0.5, 1.0, 1.0
LOOP = from_dict(
    {
        "name": "integrator",
        "loops": {
            "main": {
                "plant": "K/s",
                "parameters": {"K": [K_LOW, 2.0]},
                "qft": {"sensitivity": {"bound": BOUND, "up_to": W0}},
            }
        },
    }
).loops["main"]
QFT = designer("qft")


def missing_by(miss_db: float) -> TF:
    """The gain that misses |S| <= BOUND up to W0 by ``miss_db`` (module docstring)."""
    r = 10 ** (miss_db / 20)
    return TF((math.sqrt((W0 / (BOUND * r)) ** 2 - 1) / K_LOW,), (1.0,))


@pytest.mark.parametrize("miss_db", [0.0003, 3.0])
def test_diagnosis_keeps_spec_frequency_margin_and_worst_plant(miss_db):
    (entry,) = diagnosis(verify(LOOP, Design(missing_by(miss_db))))
    assert entry["spec"] == "sensitivity"
    assert entry["margin_db"] == pytest.approx(-miss_db, abs=1e-6)
    assert entry["frequency"] == pytest.approx(W0, rel=1e-6)
    assert entry["parameters"] == {"K": pytest.approx(K_LOW)}


def test_a_near_miss_prints_as_a_sentence_and_in_the_headline():
    record = QFT.record(LOOP, missing_by(0.0003), QFT.options(), watch=Stopwatch())
    assert record.status is Status.INFEASIBLE
    headline, _, line = Designer.lines(QFT, LOOP, record)
    assert "INFEASIBLE (qft scope), a near miss (by 0.0003 dB)" in headline
    assert line.startswith(
        "  diagnosis: the sensitivity bound (|S|) missed by 0.0003 dB at 1 rad/s (worst plant "
        "K=1): a near miss"
    )
    # The record stays machine-readable: the dict fields, as before.
    assert set(record.to_dict()["diagnosis"][0]) == {"spec", "margin_db", "frequency", "parameters"}


def test_a_clear_miss_is_no_near_miss():
    record = QFT.record(LOOP, missing_by(3.0), QFT.options(), watch=Stopwatch())
    headline, _, line = Designer.lines(QFT, LOOP, record)
    assert headline.startswith("main: qft: INFEASIBLE (qft scope), ")
    assert "near miss" not in headline
    assert "missed by 3 dB" in line and "near miss" not in line


def test_an_unstable_loop_and_a_refusal_print_as_sentences():
    unstable = QFT.record(LOOP, TF((-1.0,), (1.0,)), QFT.options(), watch=Stopwatch())
    text = "\n".join(Designer.lines(QFT, LOOP, unstable))
    assert "diagnosis: the closed loop is unstable on" in text and "{" not in text
    refused = QFT.refusal(LOOP, QFT.options(), Status.INFEASIBLE, "no start converged")
    (line,) = Designer.lines(QFT, LOOP, refused)[2:]
    assert line == (
        "  diagnosis: synthesis found no controller: no start converged; relax the specs, or try "
        "another controller structure or method"
    )
