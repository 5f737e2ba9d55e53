"""Tests of tuner.designers.hinf.generalized: generalized plants and the mixed-sensitivity one.

References: python-control's ``augw`` (the mixed-sensitivity generalized plant it builds for
``mixsyn``, run here); the plant's and the weights' frequency responses, evaluated directly.
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

from tuner.designers.hinf.generalized import (
    GeneralizedPlant,
    measured_controller,
    mixed_sensitivity,
)
from tuner.errors import SpecError
from tuner.lti.statespace import StateSpace, pade_realisation
from tuner.lti.tf import TF

PLANT = TF((200.0,), tuple(np.polymul([10.0, 1.0], np.polymul([0.05, 1.0], [0.05, 1.0]))))
WS = TF((1 / 1.5, 10.0), (1.0, 1e-3))
W = np.logspace(-3, 3, 13)


def _tf(system: TF, w: np.ndarray) -> np.ndarray:
    return np.polyval(system.num, 1j * w) / np.polyval(system.den, 1j * w)


def test_mixed_sensitivity_matches_python_control_augw():
    ours = mixed_sensitivity(PLANT, WS, TF((1.0,), (1.0,)))
    s = control.tf("s")
    g = 200 / ((10 * s + 1) * (0.05 * s + 1) ** 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        theirs = control.augw(g, (s / 1.5 + 10) / (s + 1e-3), control.tf(1, 1))
    expected = np.moveaxis(theirs(1j * W), -1, 0)
    got = ours.system.response(W)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())


def test_improper_wt_is_realised_with_the_plant():
    plant = TF((0.825,), (0.05, 1.0, 0.0))  # K/(s (T s + 1)), an integrator
    wt = TF(tuple(1.3 * np.polymul([1 / 20, 1], np.polymul([1 / 50, 1], [1 / 80, 1]))),
            (1 / 120**2, 2 / 120, 1.0))  # fmt: skip
    gp = mixed_sensitivity(plant, WS, None, wt)
    # One copy of the plant's states: plant (2) + W_T's poles (2) + W_S (1).
    assert gp.system.order == 5 and (gp.nz, gp.ny) == (2, 1)
    got = gp.system.response(W)
    np.testing.assert_allclose(got[:, 1, 1], _tf(wt, W) * _tf(plant, W), rtol=1e-9)
    np.testing.assert_allclose(got[:, 0, 1], -_tf(WS, W) * _tf(plant, W), rtol=1e-9)
    np.testing.assert_allclose(got[:, 2, 1], -_tf(plant, W), rtol=1e-9)


def test_improper_weights_are_refused():
    with pytest.raises(SpecError, match="W_T P is improper") as info:
        mixed_sensitivity(TF((1.0,), (1.0, 1.0)), WS, None, TF((1.0, 1.0, 1.0), (1.0,)))
    assert info.value.key == "WT"
    with pytest.raises(SpecError, match="only W_T may be") as info:
        mixed_sensitivity(PLANT, TF((1.0, 0.0), (1.0,)))
    assert info.value.key == "WS"


def test_input_dynamics_are_in_series_with_the_plant():
    lead = pade_realisation(0.1, 4)
    gp = mixed_sensitivity(PLANT, WS, TF((0.1,), (1.0,)), input_dynamics=lead)
    got = gp.system.response(W)
    delayed = _tf(PLANT, W) * lead.response(W)[:, 0, 0]
    np.testing.assert_allclose(got[:, 0, 1], -_tf(WS, W) * delayed, rtol=1e-9)
    np.testing.assert_allclose(got[:, 2, 1], -delayed, rtol=1e-9)


def test_measured_weight_states_and_the_loop_controller():
    # An integral weight: its state joins y, and the loop controller from e holds the weight.
    ws = TF((0.5, 2.0), (1.0, 0.0))
    gp = mixed_sensitivity(PLANT, ws, TF((0.1,), (1.0,)), measured=("WS",))
    assert gp.ny == 2
    rng = np.random.default_rng(5)
    controller = StateSpace(-np.diag([1.0, 3.0]), rng.standard_normal((2, 2)),
                            rng.standard_normal((1, 2)), rng.standard_normal((1, 2)))  # fmt: skip
    loop_controller = measured_controller(controller, ws, None, ("WS",))
    # The same closed loop w -> z: through the generalized plant with y = [e; x_S], and through
    # a plain one (no measured states) with the assembled controller, off the axis mode.
    plain = mixed_sensitivity(PLANT, ws, TF((0.1,), (1.0,)))
    w = np.logspace(-2, 2, 9)
    np.testing.assert_allclose(
        gp.closed_loop(controller).response(w),
        plain.closed_loop(loop_controller).response(w),
        rtol=1e-8,
    )
    with pytest.raises(SpecError, match="only the states of W_S and W_U"):
        mixed_sensitivity(PLANT, ws, None, measured=("WT",))


def test_wrongly_sized_generalized_plant_is_refused():
    A, B, C, D = -np.eye(2), np.ones((2, 2)), np.ones((2, 2)), np.zeros((2, 2))
    with pytest.raises(SpecError, match="A must be a non-empty square"):
        GeneralizedPlant.from_matrices(np.ones((2, 3)), B, C, D, nw=1, nu=1, nz=1, ny=1)
    with pytest.raises(SpecError, match="B has the wrong shape"):
        GeneralizedPlant.from_matrices(A, np.ones((2, 3)), C, D, nw=1, nu=1, nz=1, ny=1)
    with pytest.raises(SpecError, match="wrong shape"):
        GeneralizedPlant.from_matrices(A, B, C, D, nw=1, nu=1, nz=2, ny=1)
