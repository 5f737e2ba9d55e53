"""Vectorised frequency responses over (plant samples x frequencies)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from tuner.lti import poly
from tuner.lti.tf import TF, Rational


def freqresp(system: Rational | TF, w: ArrayLike) -> np.ndarray:
    """``G(jw)`` for every row of a batch, shape ``(N, W)`` (N = 1 for a fixed TF)."""
    rational = system.rational() if isinstance(system, TF) else system
    w = np.asarray(w, dtype=float)
    jw = 1j * w
    with np.errstate(divide="ignore", invalid="ignore"):
        value = poly.polyval(rational.num, jw) / poly.polyval(rational.den, jw)
    delay = np.atleast_1d(rational.delay)
    if np.any(delay != 0.0):
        value = value * np.exp(-1j * delay[:, None] * w[None, :])
    return value


@dataclass(frozen=True)
class LoopResponse:
    """Frequency responses of one loop for a batch of plants: ``L = P C`` and its closed loops.

    Arrays are ``(N, W)`` (plants x frequencies); ``C`` and ``F`` broadcast as ``(1, W)``.
    """

    P: np.ndarray
    C: np.ndarray
    F: np.ndarray

    @classmethod
    def of(
        cls, plant: Rational, controller: TF, prefilter: TF | None, w: ArrayLike
    ) -> LoopResponse:
        """Responses of plant batch, controller and prefilter (1 when absent) on ``w``."""
        w = np.asarray(w, dtype=float)
        F = freqresp(prefilter, w) if prefilter is not None else np.ones((1, w.size), complex)
        return cls(freqresp(plant, w), freqresp(controller, w), F)

    @property
    def L(self) -> np.ndarray:
        """Open loop ``P C``."""
        return self.P * self.C

    @property
    def S(self) -> np.ndarray:
        """Sensitivity ``1/(1 + L)``."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return 1.0 / (1.0 + self.L)

    @property
    def T(self) -> np.ndarray:
        """Complementary sensitivity ``L/(1 + L)``."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.L / (1.0 + self.L)
