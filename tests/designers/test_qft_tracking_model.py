"""Tests of the QFT tracking model: a loop's step specs (settling time, overshoot) as a tracking
band where it sets none.

Reference values: the damping ratio of a second-order step overshooting by 10 % is 0.591
(Nise, Control Systems Engineering, 6th ed., eq. 4.39: zeta = -ln(OS/100)/sqrt(pi^2 +
ln^2(OS/100))); the step of 1/(tau s + 1)^2 is 1 - (1 + t/tau) exp(-t/tau) (a double pole's
inverse Laplace transform), which enters a 2 % band at t = 5.834 tau (solved here by the
independent scipy.signal step response, not the same formula).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import signal

from tuner.designers import designer
from tuner.designers.qft.options import TrackingModelOptions
from tuner.designers.qft.tracking_model import applies, damping, double_pole_settling, modelled
from tuner.designs import Status
from tuner.spec.problem import from_dict, load
from tuner.spec.specs import magnitude

ROOT = Path(__file__).resolve().parents[2]
OPTIONS = TrackingModelOptions()


def _loop(time: dict, qft: dict | None = None):
    table = {"plant": "k/(s*(s + 1))", "parameters": {"k": [1, 2]},
             "qft": qft or {"stability": 1.3}, "time": time,
             "evaluate": {"horizon": 30}}  # fmt: skip
    return from_dict({"name": "test", "loops": {"main": table}}).loop("main")


def test_ten_percent_overshoot_is_a_damping_of_0_591():
    assert damping(10.0) == pytest.approx(0.5912, abs=1e-4)
    assert damping(0.0) == 1.0


@given(st.floats(0.05, 0.99))
def test_the_damping_gives_back_its_overshoot(zeta):
    # a second-order step's overshoot is exp(-zeta pi / sqrt(1 - zeta^2))
    overshoot = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert damping(overshoot) == pytest.approx(zeta, rel=1e-9)


@pytest.mark.parametrize("band", [0.02, 0.05, 0.01])
def test_the_slowest_model_settles_at_the_settling_time(band):
    tau = 1.7
    t = np.linspace(0, 20 * tau, 200_001)
    _, y = signal.step(([1.0], [tau * tau, 2 * tau, 1.0]), T=t)
    outside = np.nonzero(np.abs(1 - y) > band)[0]
    settled = t[outside[-1] + 1]
    assert settled == pytest.approx(double_pole_settling(band) * tau, rel=1e-4)
    if band == 0.02:
        assert double_pole_settling(band) == pytest.approx(5.834, abs=1e-3)


def test_a_settling_time_without_a_band_becomes_one_whose_sides_are_ordered():
    loop = _loop({"settling_time": 10, "overshoot": 10})
    assert applies(loop)
    tracking = modelled(loop, loop, OPTIONS, {}).qft.tracking
    w = np.logspace(-3, math.log10(tracking.band.high), 200)
    assert np.all(magnitude(tracking.lower, w) <= magnitude(tracking.upper, w))
    assert tracking.band.high == pytest.approx(OPTIONS.speed_ratio * 5.834 / 10, rel=1e-3)


def test_a_tighter_settling_factor_asks_for_a_faster_band():
    loop = _loop({"settling_time": 10})
    loose = modelled(loop, loop, OPTIONS, {"settling_time": 1.0}).qft.tracking
    tight = modelled(loop, loop, OPTIONS, {"settling_time": 0.5}).qft.tracking
    assert tight.band.high == pytest.approx(2 * loose.band.high)
    assert magnitude(tight.lower, [1.0])[0] > magnitude(loose.lower, [1.0])[0]


def test_a_loop_with_its_own_band_or_no_settling_time_keeps_its_specs():
    band = {"lower": "1/(s + 1)^2", "upper": "1/(s/3 + 1)", "up_to": 1}
    own = _loop({"settling_time": 10}, {"stability": 1.3, "tracking": band})
    overshoot_only = _loop({"overshoot": 10})
    for loop in (own, overshoot_only):
        assert not applies(loop)
        assert modelled(loop, loop, OPTIONS, {}) is loop


@pytest.mark.slow
def test_the_ctms_pitch_loop_meets_its_step_specs():
    # problems/library/forms-ctms-pitch-zpk.toml: overshoot < 10 % and settling < 10 s over the
    # box, which both published designs miss (CTMS eq. 3 and 4; tuner verify); the QFT design
    # for the tracking model is certified with the step specs judged by the certificate.
    loop = load(ROOT / "problems" / "library" / "forms-ctms-pitch-zpk.toml").loop("main")
    record = designer("qft").run(loop)
    assert record.status is Status.CERTIFIED
    judged = {spec["name"]: spec["passed"] for spec in record.certificate["specs"]}
    assert judged["overshoot"] and judged["settling_time"]
    assert "tracking_model" in record.details
