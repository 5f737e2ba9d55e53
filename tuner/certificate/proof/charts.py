"""The closed loop at s = jω over boxes of (frequency, parameters), in two charts.

The frequency axis ω ≥ 0 is covered by two charts meeting at a frequency W: the *low* chart has
the variable x = ω in [0, W], the *high* chart x = u = 1/ω in [0, 1/W], u = 0 standing for
ω = ∞. A polynomial ``p(s) = a_0 s^n + ... + a_n`` is evaluated as ``p(jω)`` in the low chart and
as ``p(jω)/(jω)^n = sum a_k (-j u)^k`` in the high chart, which is bounded as ω -> ∞ and equals
the leading coefficient at u = 0: zero exclusion there is the degree argument. A sum of
polynomials of different degrees is aligned by powers of ``-j u``; a ratio of polynomials
carries the factor ``ω^(degree difference)`` in the high chart (:meth:`Loop.log10_magnitude`).

Dead time: ``e^{-jωτ}`` is enclosed by interval cosine and sine of ``ωτ`` (the whole unit square
where ω is unbounded); magnitudes use ``|e^{-jωτ}| = 1`` exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tuner.certificate.proof.enclose import Enclosed, Poly
from tuner.certificate.proof.intervals import Complex, Interval, cos, log10_positive, sin
from tuner.lti.tf import TF

LOW, HIGH = 0, 1


def _sign_power(m: int) -> float:
    """The real factor of ``j^m`` as it enters the real part (m even) or the imaginary part."""
    return -1.0 if (m // 2) % 2 else 1.0


def evaluate(coefficients: Poly, x: Interval, chart: int) -> Complex:
    """``p(jω)`` (low chart, x = ω) or ``p(jω)/(jω)^n`` (high chart, x = 1/ω) over intervals.

    Both are ``sum_m c_m (j y)^m``: in the low chart ``c_m = a_(n-m)`` and ``y = ω``, in the high
    chart ``c_m = a_m`` and ``y = -u``.
    """
    c = coefficients[::-1] if chart == LOW else coefficients
    y = x if chart == LOW else -x
    shape = np.shape(x.lo)
    re = Interval.point(np.zeros(shape))
    im = Interval.point(np.zeros(shape))
    power = Interval.point(np.ones(shape))
    for m, coefficient in enumerate(c):
        if m:
            power = y**m
        term = coefficient * power
        if _sign_power(m) < 0:
            term = -term
        if m % 2:
            im = im + term
        else:
            re = re + term
    return Complex(re, im)


def monomial(x: Interval, chart: int, m: int) -> Complex:
    """``(-j u)^m`` in the high chart (what aligns degrees); 1 in the low chart."""
    if chart == LOW or m == 0:
        return Complex.real(Interval.point(np.ones(np.shape(x.lo))))
    return _high_monomial(x, m)


def _high_monomial(x: Interval, m: int) -> Complex:
    """``(-j u)^m``: ``(-j)^m u^m``."""
    power = x**m
    zero = Interval.point(np.zeros(np.shape(x.lo)))
    phase = m % 4  # (-j)^0 = 1, (-j)^1 = -j, (-j)^2 = -1, (-j)^3 = j
    if phase == 0:
        return Complex(power, zero)
    if phase == 1:
        return Complex(zero, -power)
    if phase == 2:
        return Complex(-power, zero)
    return Complex(zero, power)


def omega(x: Interval, chart: int) -> Interval:
    """The frequencies of the chart's variable (``1/u`` in the high chart, ∞ at u = 0)."""
    return x if chart == LOW else x.reciprocal()


def delay_factor(tau: Interval, x: Interval, chart: int) -> Complex:
    """``e^{-jωτ} = cos(ωτ) - j sin(ωτ)`` over intervals."""
    phase = omega(x, chart) * tau
    if chart == HIGH:
        # ω is unbounded where u = 0; 1/u's enclosure is [.., inf] there: cos gives [-1, 1].
        phase = Interval(np.where(x.lo <= 0.0, -np.inf, phase.lo), phase.hi)
    return Complex(cos(phase), -sin(phase))


def _point(tf_coefficients: tuple[float, ...]) -> Poly:
    return [Interval.point(c) for c in tf_coefficients]


@dataclass(frozen=True)
class Loop:
    """The factors of the closed loop at one batch of boxes: plant ``Np/Dp`` (enclosed),
    controller ``Nc/Dc``, prefilter ``Nf/Df`` and the dead-time factor, each evaluated in its
    chart, with the degree of each polynomial."""

    factors: dict[str, Complex]
    degrees: dict[str, int]
    x: Interval
    chart: int

    @classmethod
    def of(
        cls, plant: Enclosed, design: tuple[TF, TF | None], x: Interval, chart: int,
        bound: TF | None = None,
    ) -> Loop:  # fmt: skip
        """The factors over boxes: ``design`` is the controller and the prefilter (or None);
        a spec's ``bound`` becomes the factors ``Nb`` and ``Db``."""
        controller, prefilter = design
        polys = {"Np": plant.num, "Dp": plant.den, "Nc": _point(controller.num),
                 "Dc": _point(controller.den)}  # fmt: skip
        for prefix, tf in (("f", prefilter), ("b", bound)):
            if tf is not None:
                polys.update({f"N{prefix}": _point(tf.num), f"D{prefix}": _point(tf.den)})
        factors = {name: evaluate(p, x, chart) for name, p in polys.items()}
        degrees = {name: len(p) - 1 for name, p in polys.items()}
        if plant.delay is not None:
            factors["e"] = delay_factor(plant.delay, x, chart)
        loop = cls(factors, degrees, x, chart)
        factors["open_den"], factors["open_num"] = loop._open_loop()
        factors["char"] = factors["open_den"] + factors["open_num"]
        degrees["char"] = max(degrees["Dc"] + degrees["Dp"], degrees["Nc"] + degrees["Np"])
        return loop

    def _open_loop(self) -> tuple[Complex, Complex]:
        """``Dc Dp`` and ``Nc Np e``, the lower-degree one aligned in the high chart (so that
        their ratio is L, or 1/L)."""
        f, d = self.factors, self.degrees
        open_den = f["Dc"] * f["Dp"]
        open_num = f["Nc"] * f["Np"]
        if "e" in f:
            open_num = open_num * f["e"]
        den_degree, num_degree = d["Dc"] + d["Dp"], d["Nc"] + d["Np"]
        top = max(den_degree, num_degree)
        open_den = open_den * monomial(self.x, self.chart, top - den_degree)
        open_num = open_num * monomial(self.x, self.chart, top - num_degree)
        return open_den, open_num

    def log10_return_difference(self) -> tuple[Interval, Interval]:
        """``log10 |1 + L|`` and ``log10 |1 + 1/L|`` over the boxes (the second the whole line
        in the high chart, where 1/L is unbounded): two enclosures, tight where |L| is small
        and where it is large."""
        open_den, open_num = self.factors["open_den"], self.factors["open_num"]
        one_plus_l = _log10_modulus((open_num / open_den).plus_one())
        if self.chart == HIGH:
            return one_plus_l, Interval.point(np.full(np.shape(self.x.lo), np.nan))
        return one_plus_l, _log10_modulus((open_den / open_num).plus_one())

    def log10_magnitude(self, numerator: tuple[str, ...], denominator: tuple[str, ...]) -> Interval:
        """``log10 |prod numerator / prod denominator|`` at s = jω (dead time: modulus 1)."""
        total = Interval.point(np.zeros(np.shape(self.x.lo)))
        for name in numerator:
            total = total + _log10_modulus(self.factors[name])
        for name in denominator:
            total = total - _log10_modulus(self.factors[name])
        if self.chart == HIGH:
            excess = sum(self.degrees[n] for n in numerator) - sum(
                self.degrees[n] for n in denominator
            )
            # ω^excess = u^(-excess): log10 ω = -log10 u.
            log_u = log10_positive(self.x.lo, self.x.hi)
            total = total - Interval.point(float(excess)) * log_u
        return total


def _log10_modulus(z: Complex) -> Interval:
    modulus = z.modulus()
    return log10_positive(modulus.lo, modulus.hi)
