"""Tests of tuner.freq.statespace: realisations, generalized plants, H∞ norms, reduction.

References: python-control's ``augw`` (the mixed-sensitivity generalized plant it builds for
``mixsyn``, run here); the resonance peak of ``1/(s^2 + 2 zeta s + 1)``,
``1/(2 zeta sqrt(1 - zeta^2))`` (any control text, e.g. Ogata, *Modern Control Engineering*,
eq. 7-20); the Hankel singular value 1/2 of ``1/(s + 1)`` (both Gramians are 1/2) and the
balanced-truncation error bound ``||G - G_r||_inf <= 2 (sum of the discarded Hankel singular
values)`` (Glover 1984, Int. J. Control 39); the diagonal Padé approximant's coefficients
(Baker & Graves-Morris, *Padé Approximants*, 1996; as in ``tuner.spec.poly.pade`` and
python-control's ``pade``), and an all-pass system's Hankel singular values, all 1 (Glover
1984, section 6).
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

from tuner.errors import SpecError
from tuner.lti import poly
from tuner.lti.statespace import (
    GeneralizedPlant,
    StateSpace,
    balanced_reductions,
    hankel_singular_values,
    hinf_norm,
    measured_controller,
    mixed_sensitivity,
    pade_realisation,
    realise,
    stable_split,
    system_balancing,
)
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


@pytest.mark.parametrize("zeta", [0.05, 0.2, 0.5])
def test_hinf_norm_is_the_resonance_peak(zeta):
    system = realise(TF((1.0,), (1.0, 2 * zeta, 1.0)))
    value, frequency = hinf_norm(system)
    assert value == pytest.approx(1 / (2 * zeta * np.sqrt(1 - zeta**2)), rel=1e-6)
    assert frequency == pytest.approx(np.sqrt(1 - 2 * zeta**2), rel=1e-3)


def test_hinf_norm_of_an_unstable_system_is_infinite():
    assert hinf_norm(realise(TF((1.0,), (1.0, -1.0))))[0] == np.inf


def test_hankel_singular_value_and_truncation_bound():
    assert hankel_singular_values(realise(TF((1.0,), (1.0, 1.0)))) == pytest.approx([0.5])
    rng = np.random.default_rng(3)
    poles = -np.logspace(-2, 2, 6)
    system = StateSpace(np.diag(poles), rng.standard_normal((6, 1)), rng.standard_normal((1, 6)),
                        np.zeros((1, 1)))  # fmt: skip
    sigma = hankel_singular_values(system)
    for name, reduced in balanced_reductions(system, 3).items():
        assert reduced.order == 3 and reduced.is_stable()
        error = StateSpace(
            np.block([[system.A, np.zeros((6, 3))], [np.zeros((3, 6)), reduced.A]]),
            np.vstack([system.B, reduced.B]),
            np.hstack([system.C, -reduced.C]),
            system.D - reduced.D,
        )
        assert hinf_norm(error)[0] <= 2 * sigma[3:].sum() * (1 + 1e-6), name


def test_stable_split_keeps_the_unstable_part_whole():
    system = realise(TF((1.0, 3.0), tuple(np.poly([1.0, -2.0, -5.0]))))
    stable, unstable = stable_split(system)
    assert stable.order == 2 and unstable.order == 1
    assert unstable.poles == pytest.approx([1.0])
    np.testing.assert_allclose(
        stable.response(W) + unstable.response(W), system.response(W), rtol=1e-9
    )
    with pytest.raises(SpecError, match="keep every pole that is not stable"):
        balanced_reductions(system, 0)


def test_hinf_norm_of_a_numerically_zero_loop_is_zero_not_an_error():
    # python-control's hinfsyn test plant closed with K = -1/(s + 3) (SB10AD's controller,
    # robust_test.py): z is cancelled exactly, so D^T D - γ^2 I would be 0 at γ = 0.
    p = control.ss(-1, [[1, 1]], [[1], [1]], [[0, 1], [1, 0]])
    plant = GeneralizedPlant.from_matrices(p.A, p.B, p.C, p.D, nw=1, nu=1, nz=1, ny=1)
    loop = plant.closed_loop(StateSpace([[-3.0]], [[1.0]], [[-1.0]], [[0.0]]))
    value, _ = hinf_norm(loop)
    assert 0.0 <= value <= 1e-12
    zero = StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1)))
    assert hinf_norm(zero)[0] == 0.0


@pytest.mark.parametrize("delay", [0.01, 0.5, 2.0])
@pytest.mark.parametrize("order", [1, 2, 3, 5, 8, 10, 12])
def test_pade_realisation_is_the_approximant_balanced(delay, order):
    system = pade_realisation(delay, order)
    w = np.logspace(-2, np.log10(3 * order / delay), 60)
    num, den = poly.pade([delay], order)
    expected = poly.polyval(num, 1j * w)[0] / poly.polyval(den, 1j * w)[0]
    np.testing.assert_allclose(system.response(w)[:, 0, 0], expected, rtol=0, atol=1e-10)
    assert system.order == order and system.is_stable()
    # Balanced: every Hankel singular value of an all-pass system is 1; no entry underflows
    # (a companion form of the coefficients at 10 ms and order 8 spans 1e-16).
    np.testing.assert_allclose(hankel_singular_values(system), 1.0, rtol=1e-8)
    magnitudes = np.abs(system.A[system.A != 0])
    assert magnitudes.min() * delay > 1e-3 and magnitudes.max() * delay < 1e3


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


def test_system_balancing_is_exact_and_evens_the_realisation():
    # The controllable canonical form of Example 2.11's plant with a W_T pole at 2000 rad/s
    # spans 1 to 1.6e7 (tuner.designers.hinf.scaling).
    gp = mixed_sensitivity(PLANT, WS, TF((0.1,), (1.0,)), TF((1.0, 10.0), (0.01, 20.0)))
    T = system_balancing(gp.system)
    d = np.diag(T)
    assert np.all(np.log2(d) == np.round(np.log2(d)))  # powers of 2: no rounding
    balanced = gp.transformed(T)
    expected = gp.system.response(W)
    np.testing.assert_allclose(
        balanced.system.response(W), expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max()
    )

    def spread(M):
        nonzero = np.abs(M[M != 0])
        return nonzero.max() / nonzero.min()

    assert spread(balanced.system.A) < spread(gp.system.A) / 1e3
