"""Tests of tuner.freq.margins: gain/phase margins and |S|, |T| peaks of a plant batch.

Reference values: python-control 0.10 ``stability_margins`` (polynomial method) and a dense
evaluation of |T| with python-control; hand derivations for a loop with a dead time; and the
independent certificate (tuner.verify) for |T| over the manipulator's joint 1 family.
"""

from __future__ import annotations

import math
from pathlib import Path

import control as ct
import numpy as np
import pytest

from tuner.certificate import verify
from tuner.lti.margins import margins
from tuner.lti.tf import TF
from tuner.spec import problem
from tuner.spec.expr import parse

MANIPULATOR = Path(__file__).resolve().parents[2] / "problems" / "manipulator.toml"
GAINS = np.array([1.0, 2.0, 4.0])
UNIT = TF((1.0,), (1.0,))


@pytest.fixture(scope="module")
def third_order():
    """L = K / (s (s + 1) (s + 2)) for K = 1, 2, 4."""
    plant = parse("K/(s*(s+1)*(s+2))", ["K"]).evaluate({"K": GAINS})
    return margins(plant, UNIT)


def test_gain_margin_is_the_routh_value(third_order):
    # Im L(jw) = 0 at w = sqrt(2), where L = -K/6: GM = 6/K (Routh: s^3 + 3 s^2 + 2 s + K
    # is stable for K < 6).
    assert np.allclose(third_order.gain_margin_frequency, math.sqrt(2.0), rtol=1e-12)
    assert np.allclose(third_order.gain_margin_db, 20 * np.log10(6.0 / GAINS), rtol=1e-10)


@pytest.mark.parametrize("index", range(3))
def test_margins_agree_with_python_control(third_order, index):
    loop = ct.tf([GAINS[index]], [1.0, 3.0, 2.0, 0.0])
    gm, pm, sm, _, wgc, wms = ct.stability_margins(loop)
    assert third_order.gain_margin_db[index] == pytest.approx(20 * math.log10(gm), rel=1e-9)
    assert third_order.phase_margin_deg[index] == pytest.approx(pm, rel=1e-9)
    assert third_order.phase_margin_frequency[index] == pytest.approx(wgc, rel=1e-9)
    # |S| peak = 1 / (python-control's stability margin), refined from a 4000-point grid.
    assert third_order.peak_sensitivity[index] == pytest.approx(1.0 / sm, rel=1e-6)
    assert third_order.peak_sensitivity_frequency[index] == pytest.approx(wms, rel=1e-3)
    w = np.logspace(-1, 1, 400_001)
    response = loop(1j * w)
    t_peak = np.abs(response / (1 + response)).max()
    assert third_order.peak_complementary[index] == pytest.approx(t_peak, rel=1e-6)


def test_dead_time_loop_by_hand():
    # L = k e^{-s} / s: the phase -90 deg - w rad reaches -180 deg at w = pi/2, where |L| = k/w,
    # so GM = pi/(2k); |L| = 1 at w = k, so PM = 90 deg - k rad.
    k = np.array([0.2, 0.5, 1.0])
    plant = parse("k*exp(-s)/s", ["k"]).evaluate({"k": k})
    found = margins(plant, UNIT)
    assert np.allclose(found.gain_margin_frequency, math.pi / 2, rtol=1e-10)
    assert np.allclose(found.gain_margin_db, 20 * np.log10(math.pi / (2 * k)), rtol=1e-10)
    assert np.allclose(found.phase_margin_frequency, k, rtol=1e-10)
    assert np.allclose(found.phase_margin_deg, 90.0 - np.degrees(k), rtol=1e-10)


def test_no_phase_crossover_gives_an_infinite_gain_margin():
    # L = 2/(s + 1): the phase stays in (-90, 0] deg, |L| = 1 at w = sqrt(3), PM = 180 - 60 deg.
    plant = parse("2/(s + 1)").evaluate()
    found = margins(plant, UNIT)
    assert found.gain_margin_db[0] == math.inf
    assert math.isnan(found.gain_margin_frequency[0])
    assert found.phase_margin_frequency[0] == pytest.approx(math.sqrt(3.0), rel=1e-10)
    assert found.phase_margin_deg[0] == pytest.approx(120.0, rel=1e-10)


def test_peak_of_t_matches_the_certificate():
    # Two independent searches for max |T| over the same plants: the certificate's dense grid
    # with golden-section refinement, and the margins' grid with parabolic refinement.
    joint1 = problem.load(MANIPULATOR).loop("joint1")
    design = joint1.reference("paper_qft").design("joint1")
    certificate = verify(joint1, design)
    samples = joint1.plant.dense(certificate.samples["random"], certificate.samples["seed"])
    found = margins(joint1.plant.evaluate(samples), design.controller)
    assert found.peak_complementary.max() == pytest.approx(
        certificate.spec("stability").value, rel=1e-6
    )
