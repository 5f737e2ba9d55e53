"""The design set and its growth from the certificate's violations, shared by the designers.

A designer that constrains its formulation on a finite set of plants and frequencies (the QFT
designer's templates and design frequencies, the robust H∞ designer's design plants and grid)
solves on that set, has the result judged by the independent certificate on its dense grid and
fresh plants, and adds where the certificate found it failing: the exchange. This module holds
what they share: the set (:class:`DesignSet`), where a certificate fails (:func:`violations`),
and the neighbours each failing frequency brings with it (:data:`CLUSTER`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from tuner.certificate import Certificate
from tuner.spec.plant import Samples, UncertainPlant

#: Each failing frequency joins the design set with these neighbours (factors on it): a peak
#: that is pinned at one frequency would otherwise just move to the next gap between design
#: frequencies.
CLUSTER = (0.9, 0.97, 1.0, 1.03, 1.1)


@dataclass
class DesignSet:
    """The plants and frequencies a formulation constrains.

    Attributes
    ----------
    samples
        The design plants.
    frequencies
        The design frequencies (rad/s), sorted.
    w_range
        Frequencies added later are clipped into this range.
    spacing
        A frequency nearer than this (in the distance of logarithms) to one present is not
        added; an exact repeat never is.
    """

    samples: Samples
    frequencies: np.ndarray
    w_range: tuple[float, float] = (0.0, math.inf)
    spacing: float = 0.0

    def __post_init__(self) -> None:
        self.frequencies = np.unique(np.asarray(self.frequencies, dtype=float))

    def add_frequencies(self, frequencies: Iterable[float]) -> bool:
        """Add each frequency (clipped to the range; non-finite and non-positive ones are
        skipped) unless one within ``spacing`` is present; whether any was added."""
        added = False
        low, high = self.w_range
        for w in frequencies:
            if not (math.isfinite(w) and w > 0):
                continue
            w = min(max(float(w), low), high)
            distance = np.abs(np.log(w / self.frequencies))
            if np.any((distance < self.spacing) | (distance == 0.0)):
                continue
            self.frequencies = np.sort(np.append(self.frequencies, w))
            added = True
        return added

    def add_samples(self, samples: Samples) -> bool:
        """Add each plant sample, in order, unless one (numerically) equal is present; whether
        any was added."""
        added = False
        for i in range(len(samples)):
            row = samples.values[i]
            if np.any(np.all(np.isclose(self.samples.values, row), axis=1)):
                continue
            self.samples = self.samples.concat(samples.take([i]))
            added = True
        return added

    def add_points(self, plant: UncertainPlant, points: Sequence[Mapping[str, float]]) -> bool:
        """:meth:`add_samples` of parameter points of ``plant``'s family."""
        return bool(points) and self.add_samples(plant.points(list(points)))


def violations(certificate: Certificate) -> tuple[list[float], list[dict[str, float]]]:
    """Where a certificate fails: the frequency of every reported violation of a failing spec,
    and the plants to add (the rightmost-pole plant of an unstable loop first, then each
    violation's worst plant), in the order the certificate reports them."""
    frequencies: list[float] = []
    points: list[dict[str, float]] = []
    if not certificate.stability.passed:
        points.append(certificate.stability.parameters)
    for spec in certificate.specs:
        if spec.passed is not False:
            continue
        for point in spec.violations:
            if point["frequency"] is not None:  # a time-domain spec's has none
                frequencies.append(point["frequency"])
            points.append(point["parameters"])
    return frequencies, points


def clustered(frequencies: Iterable[float], factors: Sequence[float] = CLUSTER) -> list[float]:
    """Each frequency and its neighbours, ``w * factor`` for every factor, in order."""
    return [w * factor for w in frequencies for factor in factors]
