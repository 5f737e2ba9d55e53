"""Closed-loop algebra for batches of plants: rational plants, characteristic polynomials.

Shared by the certificate and the time-domain scoring, so both judge stability and well-posedness
the same way. A dead time enters through its Padé approximant (``settings.PADE_ORDER``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tuner import settings
from tuner.lti import poly
from tuner.lti.tf import TF, Rational


def rational_plant(plant: Rational) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator batches of a plant batch, dead times replaced by Padé."""
    num, den = plant.num, plant.den
    delay = np.atleast_1d(plant.delay)
    if np.any(delay > 0):
        rows = max(num.shape[0], den.shape[0], delay.shape[0])
        pade_num, pade_den = poly.pade(np.broadcast_to(delay, (rows,)))
        num, den = poly.mul(num, pade_num), poly.mul(den, pade_den)
    return num, den


@dataclass(frozen=True)
class Characteristic:
    """``d c_d + n c_n`` per plant, and whether the loop is well posed.

    A loop is well posed when ``L = P C`` is proper and ``1 + L(inf) != 0``; the polynomial then
    keeps the degree of the open-loop denominator ``d c_d`` (its width here), so no closed-loop
    pole escapes to infinity. Rows that are not well posed must not be judged stable.
    """

    polynomial: np.ndarray
    well_posed: np.ndarray


def characteristic(num: np.ndarray, den: np.ndarray, controller: TF) -> Characteristic:
    """The closed-loop characteristic polynomial of plant batch ``num/den`` with ``controller``."""
    loop_num = poly.mul(num, [controller.num])
    loop_den = poly.mul(den, [controller.den])
    rows = max(loop_num.shape[0], loop_den.shape[0])
    order = loop_den.shape[1]
    if loop_num.shape[1] > order:
        # L is improper: no well-posed loop, whatever the coefficients.
        return Characteristic(poly.add(loop_den, loop_num), np.zeros(rows, dtype=bool))
    padded = poly.pad_to(loop_num, order)
    polynomial = np.broadcast_to(loop_den + padded, (rows, order))
    # Judge 1 + L(inf) against the two terms that sum to the leading coefficient, not against the
    # largest coefficient: that would depend on the scaling of s (the Padé coefficients of a short
    # dead time span many decades, and would make every such loop look ill-posed).
    scale = np.abs(loop_den[:, 0]) + np.abs(padded[:, 0])
    well_posed = np.abs(polynomial[:, 0]) > settings.COEFF_ZERO_RTOL * scale
    return Characteristic(polynomial.copy(), np.broadcast_to(well_posed, (rows,)).copy())
