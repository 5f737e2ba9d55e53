"""Tests of tuner.designers.hinf.riccati: the γ-iteration and the central controller.

References: scipy's ``solve_continuous_are`` (the stabilising solution of a regular Riccati
equation); the optima of problems/hinf/cases.toml, each with its source there (Skogestad &
Postlethwaite Example 2.11, the MATLAB mixsyn page's non-minimum-phase plant, an open-loop
unstable plant, the seed paper's joint 1; slycot's SB10AD, whose own result moves with the BLAS
kernel, is not run here); and Zhou, Doyle & Glover (1996), Theorem 17.1: the central controller
at any γ above the optimum stabilises the loop with a norm below γ.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from tuner.designers.base import Stopwatch
from tuner.designers.hinf import riccati
from tuner.designers.hinf.options import SynthesisOptions
from tuner.designers.hinf.plant import synthesis_plant
from tuner.designers.hinf.scaling import GammaGrid, Scaling
from tuner.lti.statespace import hinf_norm
from tuner.spec.problem import load

OPTIMA = load(Path(__file__).resolve().parents[2] / "problems" / "hinf" / "cases.toml")
CASES = ("sp_2_11", "matlab_mixsyn", "unstable")
OPTIONS = SynthesisOptions()


def _problem(name: str):
    """The case's generalized plant, scaled as synthesis scales it, and its cited optimum."""
    loop = OPTIMA.loop(name)
    built = synthesis_plant(loop, dict(loop.plant.nominal))
    scaling = Scaling.of(built.generalized, OPTIONS, built.bandwidth)
    return built.generalized, scaling, scaling.plant(built.generalized), loop.hinf.optimum.value


def test_stabilising_solution_matches_scipy_on_a_regular_equation():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((4, 4))
    B = rng.standard_normal((4, 2))
    Q = np.eye(4)
    R = np.diag([1.0, 2.0])
    S = 0.1 * rng.standard_normal((4, 2))
    X, F = riccati.stabilising(A, B, Q, R, S, OPTIONS.riccati)
    np.testing.assert_allclose(X, sla.solve_continuous_are(A, B, Q, R, s=S), rtol=1e-9)
    assert np.all(np.linalg.eigvals(A + B @ F).real < 0)


@pytest.mark.parametrize("name", CASES)
def test_least_feasible_grid_point_is_one_step_above_the_optimum(name):
    _, _, scaled, optimum = _problem(name)
    (posed,) = [p for p in riccati.posings(scaled, OPTIONS) if p.regularisation == "none"]
    grid = GammaGrid.of(OPTIONS)
    found = riccati.least_feasible(posed.normalised, grid, 1.0, [], OPTIONS.riccati)
    # SB10AD stops its own γ-iteration within about 1e-5 of the optimum; the grid's step is
    # 10^(1/4000) = 1 + 5.8e-4.
    assert optimum * (1 - 2e-5) <= grid.value(found) <= optimum * (1 + 6e-4)
    below = riccati.central_controller(posed, grid.value(found - 1), OPTIONS.riccati)
    assert isinstance(below, str)


@pytest.mark.parametrize("name", CASES)
@pytest.mark.parametrize("margin", [1e-3, 0.05, 1.0])
def test_the_central_controller_meets_its_gamma(name, margin):
    plant, scaling, scaled, optimum = _problem(name)
    gamma = optimum * (1 + margin) * 1.001
    controller = riccati.central_controller(
        riccati.posings(scaled, OPTIONS)[0], gamma, OPTIONS.riccati
    )
    loop = plant.closed_loop(scaling.controller(controller))
    assert loop.is_stable()
    assert hinf_norm(loop)[0] < gamma


def test_an_integrator_that_w_does_not_reach_is_regularised_where_it_is():
    # The seed paper's joint 1: P21 has a zero at s = 0 (w does not reach the plant's
    # integrator), so the plant as it stands is not posed; each targeted regularisation adds
    # one disturbance (on that mode) and nothing on u, y or the penalties (D12, D21 are of full
    # rank; z sees every mode).
    plant, scaling, scaled, optimum = _problem("joint1")
    posings = riccati.posings(scaled, OPTIONS)
    assert [p.regularisation for p in posings] == [
        "targeted (0.001)",
        "targeted (1e-05)",
        "everywhere",
    ]
    targeted = riccati.regularised(scaled, OPTIONS, everywhere=False)
    assert (targeted.nw, targeted.nz) == (plant.nw + 1, plant.nz)

    def check(controller):
        return hinf_norm(plant.closed_loop(scaling.controller(controller)))[0]

    outcome = riccati.solve(scaled, GammaGrid.of(OPTIONS), check, Stopwatch(), 4.0, OPTIONS)
    # SB10AD with the integrator moved to -1e-4 (the case file): 4.77702.
    assert optimum <= outcome.gamma <= optimum * 1.005
