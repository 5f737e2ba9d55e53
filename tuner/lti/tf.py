"""Fixed transfer functions and batches of rational functions: the kernel's two LTI types.

:class:`TF` is one SISO transfer function (a controller, a prefilter, a weight) as coefficient
tuples; :class:`Rational` is a batch of rational functions with dead times (a plant family
evaluated at many parameter values). Coefficients are in descending powers of s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from tuner.errors import SpecError
from tuner.lti import poly


@dataclass(frozen=True)
class Rational:
    """A batch of rational functions ``num(s)/den(s) * exp(-delay*s)``.

    Attributes
    ----------
    num, den
        Coefficient batches of shape ``(N, d + 1)``, descending powers of s (N may be 1).
    delay
        Dead time per row, shape ``(N,)`` (zeros when there is none).
    """

    num: poly.FloatArray
    den: poly.FloatArray
    delay: poly.FloatArray

    @property
    def rows(self) -> int:
        """Number of rows after broadcasting."""
        return max(self.num.shape[0], self.den.shape[0], self.delay.shape[0])

    def broadcast_to(self, rows: int) -> Rational:
        """The same batch with ``rows`` rows (a batch of one row, say a plant free of
        parameters, is repeated: every sample shares it)."""

        def each(a: np.ndarray) -> np.ndarray:
            return np.broadcast_to(a, (rows, *a.shape[1:]))

        return Rational(each(self.num), each(self.den), each(np.atleast_1d(self.delay)))

    def trimmed(self) -> Rational:
        """The same functions with leading all-zero coefficient columns removed."""
        return Rational(poly.trim(self.num), poly.trim(self.den), self.delay)

    def __mul__(self, other: Rational) -> Rational:
        return Rational(
            poly.mul(self.num, other.num), poly.mul(self.den, other.den), self.delay + other.delay
        )

    def __truediv__(self, other: Rational) -> Rational:
        return Rational(
            poly.mul(self.num, other.den), poly.mul(self.den, other.num), self.delay - other.delay
        )

    def __add__(self, other: Rational) -> Rational:
        num = poly.add(poly.mul(self.num, other.den), poly.mul(other.num, self.den))
        return Rational(num, poly.mul(self.den, other.den), np.maximum(self.delay, other.delay))

    def __neg__(self) -> Rational:
        return Rational(-self.num, self.den, self.delay)

    def __pow__(self, n: int) -> Rational:
        if n >= 0:
            return Rational(poly.power(self.num, n), poly.power(self.den, n), self.delay * n)
        return Rational(poly.power(self.den, -n), poly.power(self.num, -n), self.delay * n)

    @staticmethod
    def constant(value: ArrayLike) -> Rational:
        """A batch of constants (shape ``(N,)`` or scalar)."""
        values = np.atleast_1d(np.asarray(value, dtype=float))
        return Rational(values[:, None], np.ones((1, 1)), np.zeros(1))


@dataclass(frozen=True)
class TF:
    """A fixed SISO transfer function ``num(s)/den(s)``, coefficients in descending powers."""

    num: tuple[float, ...]
    den: tuple[float, ...]

    def __post_init__(self) -> None:
        num = _strip_leading_zeros(self.num)
        den = _strip_leading_zeros(self.den)
        object.__setattr__(self, "num", num)
        object.__setattr__(self, "den", den)
        if not all(math.isfinite(c) for c in (*num, *den)):
            raise SpecError("coefficients must be finite", got={"num": num, "den": den})
        if all(c == 0.0 for c in den):
            raise SpecError("the denominator is zero", got={"num": num, "den": den})

    @property
    def proper(self) -> bool:
        """Whether the numerator degree does not exceed the denominator degree."""
        return len(self.num) <= len(self.den)

    @property
    def high_frequency_gain(self) -> float:
        """``lim |G(jw)| w^r`` as w -> inf, r the relative degree: the leading-coefficient ratio
        (for an ideal PID, Kd)."""
        return self.num[0] / self.den[0]

    def rational(self) -> Rational:
        """One-row coefficient batch, for use with plant batches."""
        return Rational(np.array([self.num]), np.array([self.den]), np.zeros(1))

    def to_dict(self) -> dict[str, list[float]]:
        """``{"num": [...], "den": [...]}``."""
        return {"num": list(self.num), "den": list(self.den)}

    @classmethod
    def from_dict(cls, data: object, *, source: str | None, key: str) -> TF:
        """Parse ``{"num": [...], "den": [...]}`` with located errors."""
        if not isinstance(data, Mapping):
            raise SpecError(
                "not a table", source=source, key=key, expected="{num: [...], den: [...]}", got=data
            )
        unknown = set(data) - {"num", "den"}
        if unknown:
            raise SpecError(
                f"unknown key(s) {sorted(unknown)}", source=source, key=key, expected="num and den"
            )
        coeffs = {}
        for part in ("num", "den"):
            values = data.get(part)
            ok = (
                isinstance(values, list)
                and values
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
            )
            if not ok:
                raise SpecError(
                    "missing or not a list of numbers",
                    source=source,
                    key=f"{key}.{part}",
                    expected="a non-empty list of numbers",
                    got=values,
                )
            coeffs[part] = tuple(values)
        try:
            return cls(coeffs["num"], coeffs["den"])
        except SpecError as exc:
            raise exc.located(source=source, key=key) from None


def _strip_leading_zeros(coeffs: tuple[float, ...]) -> tuple[float, ...]:
    try:
        values = tuple(float(c) for c in coeffs)
    except OverflowError:  # an int too large for a float
        raise SpecError("coefficients must be finite", got=coeffs) from None
    first = next((i for i, c in enumerate(values) if c != 0.0), len(values) - 1)
    return values[first:] if values else (0.0,)
