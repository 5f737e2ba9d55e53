"""Designers and the time-domain specs: the exchange on the certificate's verdict, the QFT
designer's effort bound and integral action, the H∞ designers' proxies.

Reference values: joint 1 of the seed paper (problems/manipulator.toml); its least-Kd QFT design
has a peak effort of about 2.3e4 for a unit step (README, "How the QFT designer works"), its
published design (Table I) 19.1 = kd alpha = 5 x 3.815 at t = 0+.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from tuner.certificate import verify
from tuner.designers import DESIGNERS
from tuner.designers.exchange import time_exchange
from tuner.designers.options import TimeOptions
from tuner.designs import Design, Status
from tuner.harness.score import design_flags
from tuner.lti.tf import TF
from tuner.spec.problem import from_dict, load
from tuner.spec.specs import TimeSpecs

MANIPULATOR = Path(__file__).resolve().parents[2] / "problems" / "manipulator.toml"


def first_order(**time: float):
    data = {"plant": "K/s", "parameters": {"K": [1, 2]}, "qft": {"stability": 1.3}, "time": time}
    return from_dict({"name": "first", "loops": {"main": data}}).loop("main")


def test_the_exchange_tightens_a_failing_spec_until_the_certificate_passes():
    loop = first_order(peak_effort=2.0)  # a gain k on K/s has the peak effort k (t = 0+)
    seen = []

    def solve(inner, factors):
        seen.append((inner.time.present, dict(factors)))
        k = 4.0 * factors["peak_effort"]
        return Design(TF((k,), (1.0,)), status=Status.CERTIFIED, timings={"total": 0.5})

    record = time_exchange(DESIGNERS["qft"], loop, TimeOptions(safety=0.9), solve, {"peak_effort"})
    assert record.status is Status.CERTIFIED
    assert [present for present, _ in seen] == [False, False]  # designed without time specs
    assert seen[1][1]["peak_effort"] == pytest.approx(2.0 / 4.0 * 0.9)
    assert record.certificate["passed"]
    assert record.timings["total"] >= record.timings["time_certificate"] > 0
    assert len(record.details["time_exchange"]) == 2


def test_the_exchange_stops_after_its_rounds_and_says_so():
    loop = first_order(peak_effort=2.0)

    def solve(inner, factors):  # a designer whose proxy bites too little: k = 4 sqrt(factor)
        k = 4.0 * math.sqrt(factors["peak_effort"])
        return Design(TF((k,), (1.0,)), status=Status.CERTIFIED, timings={"total": 0.1})

    record = time_exchange(DESIGNERS["qft"], loop, TimeOptions(rounds=3), solve, {"peak_effort"})
    assert record.status is Status.INFEASIBLE and len(record.details["time_exchange"]) == 3
    assert record.diagnosis[0]["spec"] == "peak_effort"
    margins = [r["margins_db"]["peak_effort"] for r in record.details["time_exchange"]]
    assert margins == sorted(margins) and margins[-1] < 0


def test_a_proxy_that_does_not_bind_ends_the_exchange():
    loop = first_order(peak_effort=2.0)

    def solve(inner, factors):  # a designer that ignores its proxy
        return Design(TF((4.0,), (1.0,)), status=Status.CERTIFIED, timings={"total": 0.1})

    record = time_exchange(DESIGNERS["qft"], loop, TimeOptions(rounds=4), solve, {"peak_effort"})
    assert record.status is Status.INFEASIBLE and len(record.details["time_exchange"]) == 2
    assert record.diagnosis[0]["margin_db"] == pytest.approx(20 * math.log10(0.5))


def test_a_loop_without_time_specs_is_one_plain_design():
    loop = dataclasses.replace(first_order(overshoot=5.0), time=TimeSpecs())
    record = time_exchange(
        DESIGNERS["qft"], loop, TimeOptions(),
        lambda inner, factors: Design(TF((1.0,), (1.0,)), status=Status.CERTIFIED), (),
    )  # fmt: skip
    assert "time_exchange" not in record.details


def test_a_failing_spec_without_a_proxy_ends_the_exchange():
    loop = first_order(settling_time=0.1)  # k = 4 on K/s settles in ln(50)/4 ~ 0.98 s
    calls = []

    def solve(inner, factors):
        calls.append(factors)
        return Design(TF((4.0,), (1.0,)), status=Status.CERTIFIED, timings={"total": 0.1})

    record = time_exchange(DESIGNERS["qft"], loop, TimeOptions(), solve, {"peak_effort"})
    assert len(calls) == 1 and record.status is Status.INFEASIBLE
    assert record.diagnosis[0]["spec"] == "settling_time"


@pytest.fixture(scope="module")
def joint1():
    return load(MANIPULATOR).loop("joint1")


@pytest.mark.slow
def test_qft_with_a_peak_effort_limit_is_certified_within_it(joint1):
    limited = dataclasses.replace(joint1, time=TimeSpecs(peak_effort=19.0))
    free = DESIGNERS["qft"].run(joint1)
    assert verify(limited, free).spec("peak_effort").value > 1e3  # the least-Kd PD: ~2.3e4
    record = DESIGNERS["qft"].run(limited)
    assert record.status is Status.CERTIFIED
    certificate = verify(limited, record)  # judged again, independently of the record
    assert certificate.passed and certificate.spec("peak_effort").value <= 19.0 * (1 + 1e-6)


@pytest.mark.slow
def test_qft_forces_integral_action_for_a_steady_state_error_spec(joint1):
    limited = dataclasses.replace(joint1, time=TimeSpecs(steady_state_error=1e-9))
    record = DESIGNERS["qft"].run(limited)
    assert record.status is Status.CERTIFIED
    assert record.details["gains"]["ki"] >= TimeOptions().integral_gain * (1 - 1e-9)
    assert record.controller.den[-1] == 0.0  # a pole at s = 0
    assert verify(limited, record).spec("steady_state_error").value == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("method", ["hinf", "hinf-robust"])
def test_hinf_designers_meet_a_peak_effort_limit_by_exchange(joint1, method):
    limited = dataclasses.replace(joint1, time=TimeSpecs(peak_effort=3.0))
    record = DESIGNERS[method].run(limited)
    assert record.status is Status.CERTIFIED
    assert verify(limited, record, scope="hinf").spec("peak_effort").value <= 3.0 * (1 + 1e-6)
    rounds = record.details["time_exchange"]
    assert rounds[0]["margins_db"]["peak_effort"] < 0 < rounds[-1]["margins_db"]["peak_effort"]


@pytest.mark.slow
@pytest.mark.parametrize("joint", ["joint1", "joint2", "joint3"])
def test_qft_designs_of_the_limited_manipulator_are_deployable(joint):
    loop = load(MANIPULATOR.with_name("manipulator-limited.toml")).loop(joint)
    record = DESIGNERS["qft"].run(loop)
    assert record.status is Status.CERTIFIED
    effort = verify(loop, record).spec("peak_effort")
    assert effort.passed and effort.value <= loop.time.peak_effort * (1 + 1e-6)
    assert "implausible effort" not in design_flags(loop, record)
