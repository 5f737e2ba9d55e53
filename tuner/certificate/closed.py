"""The closed loops of a batch of plants: on a frequency grid, each function computed once; and
their poles."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from tuner.designs import Design
from tuner.lti import poly
from tuner.lti.loops import characteristic, rational_plant
from tuner.lti.response import LoopResponse
from tuner.lti.tf import Rational

#: Chunk of plant samples evaluated at once on the dense grid. Bounds memory, and keeps each
#: (chunk x frequencies) complex array near 2 MB, in cache: faster than larger chunks.
SAMPLE_CHUNK = 32


class Closed:
    """The closed loops of a batch of plants on frequencies ``w``, each computed at most once.

    Every check reads its magnitudes from here, so one evaluation of a batch serves all of them:
    ``|T|`` is shared by the stability spec and the H∞ norm, ``|F T|`` by both tracking bounds.
    ``S`` and ``T`` follow :class:`LoopResponse`'s arithmetic, with ``L`` and ``1 + L`` formed
    once instead of in each property.
    """

    def __init__(self, w: np.ndarray, P: np.ndarray, C: np.ndarray, F: np.ndarray) -> None:
        self.w, self.P, self.C, self.F = w, P, C, F
        self._magnitudes: dict[str, np.ndarray] = {}

    @classmethod
    def of(cls, plant: Rational, design: Design, w: np.ndarray) -> Closed:
        """The loops of a plant batch under ``design``."""
        response = LoopResponse.of(plant, design.controller, design.prefilter, w)
        return cls(w, response.P, response.C, response.F)

    def at(self, columns: slice) -> Closed:
        """The same loops at a slice of the frequencies (the open loop is not re-evaluated)."""
        return Closed(self.w[columns], self.P[:, columns], self.C[:, columns], self.F[:, columns])

    @cached_property
    def L(self) -> np.ndarray:
        return self.P * self.C

    @cached_property
    def _one_plus_L(self) -> np.ndarray:
        return 1.0 + self.L

    @cached_property
    def S(self) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return 1.0 / self._one_plus_L

    @cached_property
    def T(self) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.L / self._one_plus_L

    def magnitude(self, function: str) -> np.ndarray:
        """``|function(jw)|``, shape ``(N, W)``, for a name of :data:`_FUNCTIONS`."""
        if function not in self._magnitudes:
            self._magnitudes[function] = np.abs(_FUNCTIONS[function](self))
        return self._magnitudes[function]


#: The closed-loop functions the checks bound, by name (L = P C, S = 1/(1 + L), T = L/(1 + L)).
_FUNCTIONS: dict[str, Callable[[Closed], np.ndarray]] = {
    "T": lambda c: c.T,
    "S": lambda c: c.S,
    "P S": lambda c: c.P * c.S,
    "C S": lambda c: c.C * c.S,
    "F T": lambda c: c.F * c.T,
}


def take(plant: Rational, index: slice, rows: int) -> Rational:
    full = plant.broadcast_to(rows)
    return Rational(full.num[index], full.den[index], full.delay[index])


@dataclass(frozen=True)
class Poles:
    """Per plant of a batch: whether its loop is well posed, stable, and the real part of its
    rightmost closed-loop pole (inf where not well posed)."""

    well_posed: np.ndarray
    stable: np.ndarray
    rightmost: np.ndarray


def closed_loop_poles(plant: Rational, design: Design) -> Poles:
    """The closed-loop poles of a plant batch under ``design``'s controller (dead times by
    Padé), judged per plant."""
    rows = plant.rows
    num, den = rational_plant(plant.broadcast_to(rows))
    closed = characteristic(num, den, design.controller)
    polynomial = np.broadcast_to(closed.polynomial, (rows, closed.polynomial.shape[1]))
    good = np.broadcast_to(closed.well_posed, (rows,))
    stable = np.zeros(rows, dtype=bool)
    real = np.full(rows, np.inf)
    if np.any(good):
        stable[good] = poly.hurwitz(polynomial[good])
        real[good] = poly.roots(polynomial[good]).real.max(axis=1, initial=-np.inf)
    return Poles(good, stable, real)
