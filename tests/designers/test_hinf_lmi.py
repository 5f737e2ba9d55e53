"""Tests of the LMI route (tuner.designers.hinf.lmi, projected, reconstruction): the least γ of
the projected LMIs, and the reconstruction by LMIs.

References: the optima of problems/hinf/cases.toml with their sources there (Skogestad &
Postlethwaite's Example 2.11; the seed paper's joint 1, SB10AD with its plant integrator moved
to -1e-4); the LMI optimum is a lower bound on every controller's norm, up to the SDP's
tolerance.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tuner.designers.base import Stopwatch
from tuner.designers.hinf import lmi
from tuner.designers.hinf.generalized import mixed_sensitivity
from tuner.designers.hinf.options import SynthesisOptions
from tuner.designers.hinf.projected import Projected
from tuner.designers.hinf.reconstruction import tight_states
from tuner.designers.hinf.scaling import GammaGrid, Scaling, lqg_balancing
from tuner.lti.statespace import hinf_norm
from tuner.lti.tf import TF
from tuner.spec.problem import load

SP_PLANT = TF((200.0,), tuple(np.polymul([10.0, 1.0], np.polymul([0.05, 1.0], [0.05, 1.0]))))
SP_WS = TF((1 / 1.5, 10.0), (1.0, 1e-3))
ONE = TF((1.0,), (1.0,))
JOINT = TF((0.825,), (0.05, 1.0, 0.0))
JOINT_WS = TF((0.5, 15.1), (1.0, 15.1e-4))
JOINT_WT = TF(tuple(1.3 * np.polymul([1 / 20, 1], np.polymul([1 / 50, 1], [1 / 80, 1]))),
              (1 / 120**2, 2 / 120, 1.0))  # fmt: skip


OPTIMA = load(Path(__file__).resolve().parents[2] / "problems" / "hinf" / "cases.toml")
OPTIONS = SynthesisOptions()


def _optimum(name: str) -> float:
    return OPTIMA.loop(name).hinf.optimum.value


def _balanced(plant, frequency):
    scaling = Scaling.of(plant, OPTIONS, frequency)
    scaled = scaling.plant(plant)
    return scaling, scaled, scaled.transformed(lqg_balancing(scaled, OPTIONS.lmi.regularisation))


@pytest.mark.parametrize(
    ("plant", "case", "order"),
    [
        (mixed_sensitivity(SP_PLANT, SP_WS, ONE), "sp_2_11", 0),
        (mixed_sensitivity(JOINT, JOINT_WS, ONE, JOINT_WT), "joint1", 1),
    ],
    ids=["sp_2_11", "joint1"],
)
def test_least_gamma_is_the_optimum_from_below(plant, case, order):
    optimum = _optimum(case)
    _, _, balanced = _balanced(plant, 13.0)
    least = lmi.least_gamma(balanced, [], Stopwatch(), OPTIONS)
    # The S side is posed in its limit: on the modes the controller cannot rebuild exactly (none
    # on a stable plant with stable weights, the integrator on joint 1).
    assert least.data.filter.reduced and least.data.filter.order == order
    # The cited optima carry 6 digits (SB10AD's own γ-iteration stops within about 1e-5).
    assert optimum * (1 - 1e-4) <= least.gamma <= optimum * (1 + 2e-5)


def test_measured_states_leave_the_s_side():
    # An integral weight's state in y: measured exactly, so S's block there is unbounded and the
    # reduced S side keeps only the plant's integrator.
    plant = mixed_sensitivity(
        TF((1.5,), (0.1, 1.0, 0.0)), TF((0.5, 2.0), (1.0, 0.0)), TF((0.1,), (1.0,)),
        measured=("WS",),
    )  # fmt: skip
    _, _, balanced = _balanced(plant, 4.0)
    data = Projected.of(balanced, OPTIONS)
    assert data.filter.reduced and data.filter.order == 1


@pytest.mark.parametrize(
    ("sigma", "tight"),
    [
        ([1.0 + 1e-9, 3.0, 10.0], [True, False, False]),  # a clear gap: drop the tight state
        ([1.0 + 1e-9, 1.0 + 2e-9, 5.0], [True, True, False]),
        ([1.5, 3.0, 10.0], [False, False, False]),  # no gap: keep every state
        ([1.0 + 1e-2, 1.2, 10.0], [False, False, False]),  # a gap, but not tight
        ([7.0], [False]),
    ],
)
def test_tight_states_are_found_by_a_gap_not_a_threshold(sigma, tight):
    assert tight_states(np.array(sigma), OPTIONS.lmi).tolist() == tight


@pytest.mark.parametrize(
    ("plant", "frequency", "case"),
    [
        (mixed_sensitivity(SP_PLANT, SP_WS, ONE), 13.0, "sp_2_11"),
        (mixed_sensitivity(JOINT, JOINT_WS, ONE, JOINT_WT), 20.0, "joint1"),
    ],
    ids=["sp_2_11", "joint1"],
)
def test_the_reconstruction_by_lmis_alone_certifies_near_the_optimum(plant, frequency, case):
    # The fallback when no posing of the Riccati equations admits γ_r.
    scaling, _, balanced = _balanced(plant, frequency)

    def check(controller):
        return hinf_norm(plant.closed_loop(scaling.controller(controller)))[0]

    outcome = lmi.solve(balanced, None, GammaGrid.of(OPTIONS), check, Stopwatch(), OPTIONS)
    assert outcome.controller is not None, outcome.reason
    loop = plant.closed_loop(scaling.controller(outcome.controller))
    assert loop.is_stable()
    assert hinf_norm(loop)[0] == pytest.approx(outcome.gamma, rel=1e-9)
    assert outcome.gamma <= _optimum(case) * 1.01
