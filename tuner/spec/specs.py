"""Specification kinds of a loop: QFT frequency-domain specs, H∞ weights, evaluation settings."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from tuner import settings
from tuner.spec import poly
from tuner.spec.expr import Expression

#: QFT magnitude spec kinds and the closed-loop function each bounds (L = P C).
MAGNITUDE_KINDS: dict[str, str] = {
    "stability": "|L/(1+L)|",
    "sensitivity": "|1/(1+L)|",
    "input_disturbance": "|P/(1+L)|",
    "control_effort": "|C/(1+L)|",
}


def magnitude(expression: Expression, w: ArrayLike) -> np.ndarray:
    """``|G(jw)|`` of a parameter-free expression, shape ``(W,)``."""
    value = expression.evaluate()
    jw = 1j * np.asarray(w, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(poly.polyval(value.num, jw)[0] / poly.polyval(value.den, jw)[0])


@dataclass(frozen=True)
class Band:
    """A frequency band ``[low, high]`` in rad/s (``high`` may be infinite)."""

    low: float = 0.0
    high: float = math.inf

    def mask(self, w: np.ndarray) -> np.ndarray:
        """Boolean mask of the frequencies inside the band."""
        return (w >= self.low) & (w <= self.high)


@dataclass(frozen=True)
class MagnitudeSpec:
    """``|closed-loop function(jw)| <= |bound(jw)|`` for w in ``band``.

    Attributes
    ----------
    kind
        One of :data:`MAGNITUDE_KINDS`.
    bound
        The bound as a parameter-free expression (a constant for ``stability``).
    band
        Where the spec applies.
    """

    kind: str
    bound: Expression
    band: Band = Band()

    def limit(self, w: ArrayLike) -> np.ndarray:
        """The allowed magnitude at each frequency."""
        return magnitude(self.bound, w)


@dataclass(frozen=True)
class TrackingSpec:
    """Two-sided tracking ``|T_L(jw)| <= |F(jw) T(jw)| <= |T_U(jw)|`` for w in ``band``."""

    lower: Expression
    upper: Expression
    band: Band = Band()


@dataclass(frozen=True)
class QFTSpecs:
    """The QFT specs of a loop; every kind optional."""

    magnitudes: tuple[MagnitudeSpec, ...] = ()
    tracking: TrackingSpec | None = None

    def by_kind(self, kind: str) -> MagnitudeSpec | None:
        """The magnitude spec of ``kind``, if the loop sets one."""
        return next((m for m in self.magnitudes if m.kind == kind), None)


@dataclass(frozen=True)
class HinfWeights:
    """Mixed-sensitivity weights (any subset) and an optional bound on the stacked norm.

    The norm is ``sup_w || [W_S S; W_U K S; W_T T](jw) ||_2`` (a column, so the 2-norm is its
    largest singular value).
    """

    WS: Expression | None = None
    WU: Expression | None = None
    WT: Expression | None = None
    max_norm: float | None = None


@dataclass(frozen=True)
class EvaluateSettings:
    """How a loop's step responses are scored."""

    horizon: float = settings.DEFAULT_HORIZON
    samples: int = settings.EVALUATE_RANDOM_SAMPLES
    seed: int = settings.EVALUATE_SEED
    settling_band: float = settings.SETTLING_BAND
