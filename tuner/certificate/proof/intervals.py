"""Vectorised interval arithmetic with outward rounding: real intervals and complex rectangles.

Every operation computes its endpoints in ordinary floating point, then moves each endpoint one
step outward with ``np.nextafter``. IEEE 754 rounds ``+ - * /`` and ``sqrt`` correctly (the
computed value is within half an ulp of the exact one), so one step outward encloses the exact
result. ``cos``, ``sin`` and ``log10`` come from the C library, which is accurate to about one ulp
but not correctly rounded: their endpoints move ``settings.PROOF_LIBM_ULPS`` steps outward. An
undefined endpoint (NaN, say ``0 * inf``) becomes the whole line, never a narrower interval.

Arrays broadcast as numpy's do: an :class:`Interval` of shape ``(M,)`` holds M intervals (one per
box of a branch and bound). The hot operations set no ``np.errstate`` of their own (its cost per
call is that of the operation on a small batch): callers evaluate under ``np.errstate(all=
"ignore")``, since an overflow to infinity is outward and a 0 * inf is handled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from tuner import settings


def _down(x: np.ndarray, steps: int = 1) -> np.ndarray:
    for _ in range(steps):
        x = np.nextafter(x, -np.inf)
    return x


def _up(x: np.ndarray, steps: int = 1) -> np.ndarray:
    for _ in range(steps):
        x = np.nextafter(x, np.inf)
    return x


def _outward(lo: np.ndarray, hi: np.ndarray, steps: int = 1) -> Interval:
    """``[lo, hi]`` widened by ``steps`` ulps each side; NaN endpoints widen to infinity."""
    lo, hi = _down(lo, steps), _up(hi, steps)
    if np.isnan(lo).any() or np.isnan(hi).any():
        lo = np.where(np.isnan(lo), -np.inf, lo)
        hi = np.where(np.isnan(hi), np.inf, hi)
    return Interval(lo, hi)


@dataclass(frozen=True)
class Interval:
    """Real intervals ``[lo, hi]`` (arrays of one shape, ``lo <= hi``)."""

    lo: np.ndarray
    hi: np.ndarray

    @staticmethod
    def point(value: ArrayLike) -> Interval:
        """Degenerate intervals: the floats themselves (exact, no widening)."""
        value = np.asarray(value, dtype=float)
        return Interval(value, value)

    @staticmethod
    def of(lo: ArrayLike, hi: ArrayLike) -> Interval:
        """``[lo, hi]`` from given endpoints (exact floats)."""
        return Interval(np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))

    @property
    def mid(self) -> np.ndarray:
        return 0.5 * self.lo + 0.5 * self.hi

    def contains_zero(self) -> np.ndarray:
        """Whether 0 lies in each interval."""
        return (self.lo <= 0.0) & (self.hi >= 0.0)

    def __getitem__(self, index) -> Interval:
        return Interval(self.lo[index], self.hi[index])

    def __neg__(self) -> Interval:
        return Interval(-self.hi, -self.lo)

    def __add__(self, other: Interval) -> Interval:
        return _outward(self.lo + other.lo, self.hi + other.hi)

    def __sub__(self, other: Interval) -> Interval:
        return self + (-other)

    def __mul__(self, other: Interval) -> Interval:
        if other.lo is other.hi:  # a point (a controller's coefficient, a constant): 2 products
            return self.times_point(other.lo)
        if self.lo is self.hi:
            return other.times_point(self.lo)
        a, b = self.lo * other.lo, self.lo * other.hi
        c, d = self.hi * other.lo, self.hi * other.hi
        # fmin/fmax skip NaN (0 * inf): the others bound the product (0 lies between them).
        lo = np.fmin(np.fmin(a, b), np.fmin(c, d))
        hi = np.fmax(np.fmax(a, b), np.fmax(c, d))
        return _outward(lo, hi)

    def times_point(self, value: np.ndarray) -> Interval:
        """The intervals times exact floats (a point interval's value)."""
        a, b = self.lo * value, self.hi * value
        return _outward(np.fmin(a, b), np.fmax(a, b))

    def reciprocal(self) -> Interval:
        """``1/x``; the whole line where an interval contains 0."""
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            lo, hi = 1.0 / self.hi, 1.0 / self.lo
        whole = self.contains_zero()
        found = _outward(lo, hi)
        return Interval(np.where(whole, -np.inf, found.lo), np.where(whole, np.inf, found.hi))

    def __truediv__(self, other: Interval) -> Interval:
        return self * other.reciprocal()

    def square(self) -> Interval:
        """``x^2``, never negative (tighter than ``x * x`` where an interval contains 0)."""
        low, high = self.mignitude(), self.magnitude()
        with np.errstate(over="ignore"):
            found = _outward(low * low, high * high)
        return Interval(np.maximum(found.lo, 0.0), found.hi)

    def __pow__(self, n: int) -> Interval:
        """``x^n`` for an integer ``n`` (by squaring; a negative ``n`` takes the reciprocal)."""
        if n < 0:
            return (self**-n).reciprocal()
        result = Interval.point(np.ones(np.shape(self.lo)))
        base = self
        while n:
            if n & 1:
                result = result * base
            n >>= 1
            if n:
                base = base.square()
        return result

    def magnitude(self) -> np.ndarray:
        """``max |x|`` over each interval."""
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    def mignitude(self) -> np.ndarray:
        """``min |x|`` over each interval (0 where it contains 0)."""
        return np.where(self.contains_zero(), 0.0, np.minimum(np.abs(self.lo), np.abs(self.hi)))

    def meet(self, other: Interval) -> Interval:
        """The intersection of two enclosures of one quantity (a NaN endpoint counts as
        unbounded)."""
        lo = np.maximum(np.nan_to_num(self.lo, nan=-np.inf), np.nan_to_num(other.lo, nan=-np.inf))
        hi = np.minimum(np.nan_to_num(self.hi, nan=np.inf), np.nan_to_num(other.hi, nan=np.inf))
        return Interval(lo, hi)

    def hull(self, other: Interval) -> Interval:
        """The smallest intervals holding both."""
        return Interval(np.minimum(self.lo, other.lo), np.maximum(self.hi, other.hi))


def sqrt_nonnegative(lo: np.ndarray, hi: np.ndarray) -> Interval:
    """``sqrt`` of ``[lo, hi]`` with ``0 <= lo`` (correctly rounded, so one ulp outward)."""
    found = _outward(np.sqrt(lo), np.sqrt(hi))
    return Interval(np.maximum(found.lo, 0.0), found.hi)


def log10_positive(lo: np.ndarray, hi: np.ndarray) -> Interval:
    """``log10`` of ``[lo, hi]`` with ``0 <= lo`` (``log10(0) = -inf``)."""
    with np.errstate(divide="ignore"):
        return _outward(np.log10(lo), np.log10(hi), settings.PROOF_LIBM_ULPS)


def exp10(x: Interval) -> Interval:
    """``10^x`` over each interval (never negative)."""
    with np.errstate(over="ignore"):
        found = _outward(np.power(10.0, x.lo), np.power(10.0, x.hi), settings.PROOF_LIBM_ULPS)
    return Interval(np.maximum(found.lo, 0.0), found.hi)


def cos(x: Interval) -> Interval:
    """``cos`` over each interval: the endpoints' values, and ±1 where the interval reaches a
    multiple of 2π (or of π plus 2π): found on the interval widened by its endpoints' rounding."""
    with np.errstate(invalid="ignore"):
        ends = np.stack([np.cos(x.lo), np.cos(x.hi)])
        lo, hi = ends.min(axis=0), ends.max(axis=0)
        wide = ~(np.isfinite(x.lo) & np.isfinite(x.hi)) | (x.hi - x.lo >= 2.0 * math.pi)
        # A crest 2πk (or trough (2k+1)π) inside [lo, hi]: k from the endpoints, with a margin,
        # since 2π is not a float; counting one crest too many only widens the enclosure.
        slack = settings.PROOF_TRIG_SLACK * np.maximum(1.0, np.abs(x.hi))
        crest = np.floor((x.hi + slack) / (2.0 * math.pi)) * 2.0 * math.pi >= x.lo - slack
        trough = (
            np.floor((x.hi + slack - math.pi) / (2.0 * math.pi)) * 2.0 * math.pi + math.pi
            >= x.lo - slack
        )
    found = _outward(lo, hi, settings.PROOF_LIBM_ULPS)
    lo = np.where(wide | trough, -1.0, np.maximum(found.lo, -1.0))
    hi = np.where(wide | crest, 1.0, np.minimum(found.hi, 1.0))
    return Interval(lo, hi)


def sin(x: Interval) -> Interval:
    """``sin x = cos(x - π/2)``, the shift enclosed too (π/2 is not a float)."""
    half_pi = Interval.of(_down(np.array(math.pi / 2.0)), _up(np.array(math.pi / 2.0)))
    return cos(x - half_pi)


@dataclass(frozen=True)
class Complex:
    """Complex rectangles ``re + j im`` (each an :class:`Interval`)."""

    re: Interval
    im: Interval

    @staticmethod
    def real(x: Interval) -> Complex:
        return Complex(x, Interval.point(np.zeros(np.shape(x.lo))))

    def __add__(self, other: Complex) -> Complex:
        return Complex(self.re + other.re, self.im + other.im)

    def __mul__(self, other: Complex) -> Complex:
        return Complex(
            self.re * other.re - self.im * other.im, self.re * other.im + self.im * other.re
        )

    def __truediv__(self, other: Complex) -> Complex:
        """``z / w = z conj(w) / |w|^2`` (the whole plane where a rectangle ``w`` holds 0); by
        a real ``w`` (an exactly zero imaginary part), each part divided once."""
        if other.im.lo is other.im.hi and not np.any(other.im.lo):
            return Complex(self.re / other.re, self.im / other.re)
        size = other.re.square() + other.im.square()
        re = self.re * other.re + self.im * other.im
        im = self.im * other.re - self.re * other.im
        return Complex(re / size, im / size)

    def conjugate(self) -> Complex:
        return Complex(self.re, -self.im)

    def plus_one(self) -> Complex:
        """``1 + z``."""
        return Complex(self.re + Interval.point(1.0), self.im)

    def scale(self, x: Interval) -> Complex:
        """The rectangles times real intervals."""
        return Complex(self.re * x, self.im * x)

    def excludes_zero(self) -> np.ndarray:
        """Whether 0 lies outside each rectangle (never where an endpoint is NaN)."""
        re, im = self.re, self.im
        return (re.lo > 0.0) | (re.hi < 0.0) | (im.lo > 0.0) | (im.hi < 0.0)

    def modulus(self) -> Interval:
        """``|z|`` over each rectangle: from the nearest and farthest points."""
        near = self.re.mignitude() ** 2 + self.im.mignitude() ** 2
        far = self.re.magnitude() ** 2 + self.im.magnitude() ** 2
        with np.errstate(over="ignore"):
            # Squares and their sum carry three roundings: three ulps each way, then the root.
            return sqrt_nonnegative(np.maximum(_down(near, 3), 0.0), _up(far, 3))
