"""Tests of tuner.lti.statespace and tuner.lti.reduction: realisations, H∞ norms, Padé
realisations, exact balancing, balanced reduction.

References: the resonance peak of ``1/(s^2 + 2 zeta s + 1)``, ``1/(2 zeta sqrt(1 - zeta^2))`` (any
control text, e.g. Ogata, *Modern Control Engineering*, eq. 7-20); the Hankel singular value 1/2
of ``1/(s + 1)`` (both Gramians are 1/2) and the balanced-truncation error bound
``||G - G_r||_inf <= 2 (sum of the discarded Hankel singular values)`` (Glover 1984, Int. J.
Control 39); the diagonal Padé approximant's coefficients (Baker & Graves-Morris, *Padé
Approximants*, 1996; as in ``tuner.lti.poly.pade`` and python-control's ``pade``), and an
all-pass system's Hankel singular values, all 1 (Glover 1984, section 6); python-control's
``hinfsyn`` test plant (``robust_test.py``) closed with SB10AD's controller.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from tuner.designers.hinf.generalized import GeneralizedPlant, mixed_sensitivity
from tuner.errors import SpecError
from tuner.lti import poly
from tuner.lti.reduction import balanced_reductions, hankel_singular_values, stable_split
from tuner.lti.statespace import (
    StateSpace,
    hinf_norm,
    pade_realisation,
    realise,
    series,
    system_balancing,
)
from tuner.lti.tf import TF

PLANT = TF((200.0,), tuple(np.polymul([10.0, 1.0], np.polymul([0.05, 1.0], [0.05, 1.0]))))
WS = TF((1 / 1.5, 10.0), (1.0, 1e-3))
W = np.logspace(-3, 3, 13)


def _tf(system: TF, w: np.ndarray) -> np.ndarray:
    return np.polyval(system.num, 1j * w) / np.polyval(system.den, 1j * w)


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


def test_series_is_the_product_of_the_responses():
    first, second = realise(TF((1.0, 2.0), (1.0, 5.0))), realise(TF((3.0,), (1.0, 0.5, 4.0)))
    both = series(first, second)
    assert both.order == 3
    expected = _tf(TF((1.0, 2.0), (1.0, 5.0)), W) * _tf(TF((3.0,), (1.0, 0.5, 4.0)), W)
    np.testing.assert_allclose(both.response(W)[:, 0, 0], expected, rtol=1e-9)
