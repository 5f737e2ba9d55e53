"""Robust stability by zero exclusion (Bhattacharyya, Chapellat & Keel, *Robust Control: The
Parametric Approach*, 1995, Thm. 1.14; Barmish, *New Tools for Robustness of Linear Systems*,
1994, ch. 7).

A family of polynomials continuous in its parameters over a connected box, of constant degree,
with one stable member, is stable exactly when 0 lies outside the value set ``p(jω, Q)`` for
every ω ≥ 0. The closed-loop characteristic polynomial is ``p = Dc Dp + Nc Np`` (times
``e^{-sτ}`` on the second term for a dead time). Zero exclusion is proven box by box over
(ω, q) by :mod:`.charts` (the high chart at u = 0 is the leading coefficient: the degree does
not drop), the nominal member's stability by its roots.

A dead time makes ``p`` a quasi-polynomial. If ``deg Nc Np < deg Dc Dp`` (retarded type, roots
cannot come in from infinity), the delay-free member is the stable member and the dead time's
enclosure runs from 0: zero exclusion then covers the path from τ = 0 to every τ of the box.
Otherwise (neutral type) the proof is undecided.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tuner.certificate.proof.boxes import Setting
from tuner.certificate.proof.charts import Loop
from tuner.certificate.proof.search import Outcome, ProofOptions, search
from tuner.lti import poly
from tuner.lti.loops import characteristic, rational_plant
from tuner.lti.tf import Rational
from tuner.spec.plant import Samples

#: The bound a box gets where zero is excluded: proven (any value >= -tolerance would do).
EXCLUDED = 1.0


@dataclass(frozen=True)
class Poles:
    """The rightmost closed-loop pole of each plant (float), and whether each loop is stable."""

    stable: np.ndarray
    rightmost: np.ndarray


def poles(plant: Rational, setting: Setting, rows: int) -> Poles:
    """Closed-loop stability of plant rows by the roots of the characteristic polynomial (dead
    times by Padé, as the sampled certificate); an ill-posed loop is unstable."""
    num, den = rational_plant(plant.broadcast_to(rows))
    closed = characteristic(num, den, setting.design.controller)
    stable = np.zeros(rows, dtype=bool)
    rightmost = np.full(rows, np.inf, dtype=complex)
    good = closed.well_posed
    if np.any(good):
        stable[good] = poly.hurwitz(closed.polynomial[good])
        roots = poly.roots(closed.polynomial[good])
        at = np.argmax(np.where(np.isnan(roots.real), -np.inf, roots.real), axis=1)
        rightmost[good] = roots[np.arange(roots.shape[0]), at]
    return Poles(stable, rightmost)


class ZeroExclusion:
    """The stability question of a branch and bound: 0 outside ``p(jω, box)``."""

    def __init__(self, setting: Setting) -> None:
        self.setting = setting

    def bound(self, lo: np.ndarray, hi: np.ndarray, chart: np.ndarray) -> np.ndarray:
        """``EXCLUDED`` where 0 is outside the value set, else a negative score: nearer -2 where
        the rectangle's centre is nearer 0 (split those first: refutations come fast)."""
        return self.setting.over(lo, hi, chart, _score, delay_from_zero=True)

    def spread(self, lo: np.ndarray, hi: np.ndarray, chart: np.ndarray) -> np.ndarray:
        """The value set's rectangle: its diagonal over its centre's distance to 0."""
        return self.setting.over(lo, hi, chart, _looseness, delay_from_zero=True)

    def confirm(self, points: np.ndarray, chart: np.ndarray) -> np.ndarray:
        """-1 where the plant at a point's parameters gives an unstable loop, else +inf."""
        samples = self.setting.samples(points)
        found = poles(self.setting.plant.evaluate(samples), self.setting, len(samples))
        return np.where(found.stable, np.inf, -1.0)


def _looseness(loop: Loop) -> np.ndarray:
    value = loop.factors["char"]
    centre = np.hypot(value.re.mid, value.im.mid)
    radius = np.hypot(value.re.hi - value.re.lo, value.im.hi - value.im.lo)
    with np.errstate(divide="ignore", invalid="ignore"):
        return radius / centre


def _score(loop: Loop) -> np.ndarray:
    value = loop.factors["char"]
    centre = np.hypot(value.re.mid, value.im.mid)
    radius = np.hypot(value.re.hi - value.re.lo, value.im.hi - value.im.lo)
    with np.errstate(divide="ignore", invalid="ignore"):
        nearness = 1.0 / (1.0 + np.nan_to_num(centre / radius, nan=0.0))
    return np.where(value.excludes_zero(), EXCLUDED, -1.0 - nearness)


def why_undecidable(setting: Setting) -> str | None:
    """Why zero exclusion cannot decide this loop, or None."""
    value = setting.plant.evaluate(setting.plant.nominal_sample())
    c = setting.design.controller
    num_degree = poly.degree(value.num) + len(c.num) - 1
    den_degree = poly.degree(value.den) + len(c.den) - 1
    if num_degree > den_degree:
        return "the loop P C is improper: the closed loop is not well posed"
    if np.any(np.atleast_1d(value.delay) > 0) and num_degree >= den_degree:
        return (
            "a dead time with deg(Nc Np) = deg(Dc Dp): a neutral quasi-polynomial, whose roots "
            "may come in from infinity"
        )
    return None


def prove_stability(setting: Setting, options: ProofOptions) -> tuple[Outcome, Poles, Samples]:
    """The branch and bound of zero exclusion, after the stable member: the nominal plant
    (without its dead time, whose enclosure then runs from 0). Returns the outcome and the poles
    at the member it names (the nominal one, or a counterexample)."""
    plant = setting.plant
    nominal = plant.nominal_sample()
    member = plant.evaluate(nominal)
    member = Rational(member.num, member.den, np.zeros_like(np.atleast_1d(member.delay)))
    found = poles(member, setting, 1)
    if not found.stable[0]:
        # The delay-free nominal loop is unstable: with a dead time this refutes nothing.
        with_delay = poles(plant.evaluate(nominal), setting, 1)
        status = "refuted" if not with_delay.stable[0] else "undecided"
        outcome = Outcome(status, -np.inf, -1.0, None, None, 1.0, 0, 0.0, None)
        return outcome, with_delay, nominal
    outcome = search(ZeroExclusion(setting), setting.region(), options)
    if outcome.point is None:
        return outcome, found, nominal
    at = setting.samples(outcome.point[None, :])
    return outcome, poles(plant.evaluate(at), setting, 1), at
