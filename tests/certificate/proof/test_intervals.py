"""The interval kernel encloses the exact results (property tests).

Exact values come from Python's ``fractions.Fraction`` (rational arithmetic on the floats'
exact values): an enclosure is rigorous when the exact result of the operation on any points of
the operand intervals lies inside it. cos/sin are checked at points inside each interval and at
its crests (the C library's values of the points, which the enclosure must hold too).
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tuner.certificate.proof.intervals import Complex, Interval, cos, sin

#: The kernel's callers evaluate under np.errstate(all="ignore") (0 * inf, overflow to infinity
#: are outward by design): the tests too.
pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
unit = st.floats(min_value=0.0, max_value=1.0)


def _interval(a: float, b: float) -> Interval:
    return Interval.of(min(a, b), max(a, b))


def _inside(value: Fraction, enclosure: Interval) -> bool:
    lo, hi = float(enclosure.lo), float(enclosure.hi)
    above = lo == -math.inf or Fraction(lo) <= value
    below = hi == math.inf or value <= Fraction(hi)
    return above and below


def _point(x: Interval, t: float) -> Fraction:
    lo, hi = Fraction(float(x.lo)), Fraction(float(x.hi))
    return lo + (hi - lo) * Fraction(t)


@settings(max_examples=300, deadline=None)
@given(finite, finite, finite, finite, unit, unit)
def test_sum_difference_and_product_enclose_the_exact_results(a, b, c, d, s, t):
    x, y = _interval(a, b), _interval(c, d)
    p, q = _point(x, s), _point(y, t)
    assert _inside(p + q, x + y)
    assert _inside(p - q, x - y)
    assert _inside(p * q, x * y)


@settings(max_examples=300, deadline=None)
@given(finite, finite, finite, finite, unit, unit)
def test_quotient_encloses_the_exact_result_or_is_the_line(a, b, c, d, s, t):
    x, y = _interval(a, b), _interval(c, d)
    quotient = x / y
    if y.contains_zero():
        # p/q for q != 0 in y is unbounded, but 0/q = 0: the line, or {0} for x = [0, 0].
        nonzero = not (x.lo == 0.0 and x.hi == 0.0)
        assert not nonzero or (quotient.lo == -np.inf and quotient.hi == np.inf)
        assert _inside(Fraction(0), quotient)
        return
    assert _inside(_point(x, s) / _point(y, t), quotient)


@settings(max_examples=200, deadline=None)
@given(finite, finite, unit, st.integers(min_value=-6, max_value=6))
def test_integer_powers_and_squares_enclose_the_exact_results(a, b, s, n):
    x = _interval(a / 1e3, b / 1e3)
    p = _point(x, s)
    assert _inside(p * p, x.square())
    assert float(x.square().lo) >= 0.0
    if n < 0 and (p == 0 or x.contains_zero()):
        return
    assert _inside(p**n, x**n)


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-50.0, max_value=50.0), st.floats(min_value=0.0, max_value=8.0), unit)
def test_cos_and_sin_enclose_every_point_and_every_crest(start, width, t):
    x = Interval.of(start, start + width)
    point = start + width * t
    c, s = cos(x), sin(x)
    assert c.lo <= math.cos(point) <= c.hi
    assert s.lo <= math.sin(point) <= s.hi
    # A crest (cos = 1 at 2πk) inside the interval must be in the enclosure.
    k = math.ceil(start / (2 * math.pi))
    if 2 * math.pi * k <= start + width:
        assert c.hi == 1.0


def test_the_complex_modulus_encloses_every_point_of_the_rectangle():
    rng = np.random.default_rng(4)
    re, im = np.sort(rng.normal(size=(2, 200)), axis=0), np.sort(rng.normal(size=(2, 200)), axis=0)
    z = Complex(Interval.of(re[0], re[1]), Interval.of(im[0], im[1]))
    modulus = z.modulus()
    for s, t in rng.random((20, 2)):
        point = np.hypot(re[0] + s * (re[1] - re[0]), im[0] + t * (im[1] - im[0]))
        assert np.all((modulus.lo <= point) & (point <= modulus.hi))
