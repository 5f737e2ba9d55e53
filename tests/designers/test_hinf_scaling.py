"""Tests of tuner.designers.hinf.scaling: the scaled plant, the γ grid, balanced coordinates.

Properties rather than reference values: scaling changes neither the norm a controller reaches
nor the plant's transfer function once the controller is mapped back; every scaling factor is a
power of 2 (no rounding); a grid target moves only when its input crosses a grid point.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st

from tuner.designers.hinf.generalized import mixed_sensitivity
from tuner.designers.hinf.options import SynthesisOptions
from tuner.designers.hinf.scaling import GammaGrid, Scaling, balance_pair, lqg_balancing
from tuner.lti.statespace import StateSpace, hinf_norm
from tuner.lti.tf import TF

OPTIONS = SynthesisOptions()

#: Skogestad & Postlethwaite's Example 2.11 with a W_T pole at 2000 rad/s.
PLANT = mixed_sensitivity(
    TF((200.0,), tuple(np.polymul([10.0, 1.0], np.polymul([0.05, 1.0], [0.05, 1.0])))),
    TF((1 / 1.5, 10.0), (1.0, 1e-3)),
    TF((0.1,), (1.0,)),
    TF((1.0, 10.0), (0.01, 20.0)),
)


def _powers_of_2(x: np.ndarray) -> bool:
    x = np.atleast_1d(x)
    return bool(np.all(np.log2(x) == np.round(np.log2(x))))


@pytest.mark.parametrize("frequency", [None, 13.0, 0.02])
def test_a_controller_mapped_back_reaches_the_same_norm(frequency):
    scaling = Scaling.of(PLANT, OPTIONS, frequency)
    scaled = scaling.plant(PLANT)
    assert _powers_of_2(scaling.frequency) and _powers_of_2(np.diag(scaling.T))
    assert _powers_of_2(scaling.u_scale) and _powers_of_2(scaling.y_scale)
    rng = np.random.default_rng(2)
    for _ in range(3):  # stabilising or not, the norms agree
        controller = StateSpace(
            -np.diag(rng.uniform(0.5, 5.0, 2)), rng.standard_normal((2, 1)),
            rng.standard_normal((1, 2)), rng.standard_normal((1, 1)),
        )  # fmt: skip
        ours = hinf_norm(scaled.closed_loop(controller))[0]
        theirs = hinf_norm(PLANT.closed_loop(scaling.controller(controller)))[0]
        if math.isinf(ours):
            assert math.isinf(theirs)
        else:
            assert ours == pytest.approx(theirs, rel=1e-8)


def test_the_frequency_puts_the_expected_crossover_near_one():
    scaling = Scaling.of(PLANT, OPTIONS, 13.0)
    assert scaling.frequency == 16.0  # the power of 4 nearest 13
    scaled = scaling.plant(PLANT)
    # G'(s) = G(16 s): the scaled plant at 1 rad/s is the plant at 16 rad/s (up to the channel
    # scaling of u and y, which the columns and rows carry).
    inputs = np.concatenate([[1.0], scaling.u_scale])
    outputs = np.concatenate([np.ones(PLANT.nz), 1.0 / scaling.y_scale])
    expected = outputs[:, None] * PLANT.system.response([16.0])[0] * inputs[None, :]
    np.testing.assert_allclose(scaled.system.response([1.0])[0], expected, rtol=1e-9, atol=1e-12)


@given(st.floats(min_value=1e-8, max_value=1e8))
@settings(max_examples=200, deadline=None)
def test_grid_targets_are_above_and_close(gamma):
    grid = GammaGrid.of(OPTIONS)
    target = grid.above(gamma)
    step = 10.0 ** (1.0 / grid.points)
    assert gamma * (1 - 1e-12) <= target < gamma * step * (1 + 1e-12)
    # A perturbation of 1e-12 moves the target only when gamma sits within it of a grid point.
    near = abs(math.log10(gamma) * grid.points - round(math.log10(gamma) * grid.points)) < 1e-6
    if not near:
        assert grid.above(gamma * (1 + 1e-12)) == target == grid.above(gamma * (1 - 1e-12))


def test_balanced_pairs_and_lqg_coordinates():
    rng = np.random.default_rng(4)
    M = rng.standard_normal((4, 4))
    R, S = M @ M.T + np.eye(4), np.diag([1.0, 10.0, 100.0, 1e3])
    T = balance_pair(R, S)
    Ti = np.linalg.inv(T)
    left, right = Ti @ R @ Ti.T, T.T @ S @ T
    np.testing.assert_allclose(left, right, atol=1e-9 * np.abs(left).max())
    np.testing.assert_allclose(left, np.diag(np.diag(left)), atol=1e-9 * np.abs(left).max())
    # The H2 control and filter Riccati solutions of the LQG-balanced plant are equal and
    # diagonal (the filter's regularised: w reaches only W_S's state).
    scaled = Scaling.of(PLANT, OPTIONS, 13.0).plant(PLANT)
    b = scaled.transformed(lqg_balancing(scaled, OPTIONS.lmi.regularisation)).blocks()
    X = sla.solve_continuous_are(
        b["A"], b["B2"], b["C1"].T @ b["C1"] + 1e-8 * np.eye(5),
        b["D12"].T @ b["D12"] + 1e-8 * np.eye(1), s=b["C1"].T @ b["D12"],
    )  # fmt: skip
    assert np.abs(X - np.diag(np.diag(X))).max() <= 1e-6 * np.abs(X).max()
