"""What both kinds of proof share: the plant's box, the frequency charts, and the closed loop
over a batch of boxes (rigorously) or at points (in floating point)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tuner.certificate.closed import Closed
from tuner.certificate.proof.charts import HIGH, LOW, Loop
from tuner.certificate.proof.enclose import enclose
from tuner.certificate.proof.intervals import Interval
from tuner.certificate.proof.search import Region
from tuner.designs import Design
from tuner.lti import poly
from tuner.lti.grid import crossover_range
from tuner.lti.response import freqresp
from tuner.lti.tf import TF, Rational
from tuner.spec.plant import Samples, UncertainPlant


@dataclass(frozen=True)
class Setting:
    """A plant family and a design, with the frequency W where the two charts meet."""

    plant: UncertainPlant
    design: Design
    meet: float

    @classmethod
    def of(cls, plant: UncertainPlant, design: Design) -> Setting:
        """W: the geometric mean of the nominal loop's lowest and highest gain crossovers."""
        low, high = crossover_range(plant.evaluate(plant.nominal_sample()), design.controller)
        return cls(plant, design, math.sqrt(low * high))

    def region(self, low: float = 0.0, high: float = math.inf) -> Region:
        """The boxes of the band ``[low, high]`` times the parameter box, one per chart."""
        box_lo = np.array([p.low for p in self.plant.uncertain])
        box_hi = np.array([p.high for p in self.plant.uncertain])
        rows = []
        if low <= self.meet:
            rows.append((min(low, self.meet), min(high, self.meet), LOW))
        if high > self.meet:
            rows.append((1.0 / high, 1.0 / max(low, self.meet), HIGH))
        return Region(
            np.array([[a, *box_lo] for a, _, _ in rows]),
            np.array([[b, *box_hi] for _, b, _ in rows]),
            np.array([chart for _, _, chart in rows]),
        )

    def over(
        self, lo: np.ndarray, hi: np.ndarray, chart: np.ndarray, each: Callable[[Loop], np.ndarray],
        *, delay_from_zero: bool = False, extra: dict[str, TF] | None = None,
    ) -> np.ndarray:  # fmt: skip
        """``each(loop)`` of every chart's boxes, in the boxes' order (``delay_from_zero``: the
        dead time's enclosure widened down to 0; ``extra``: fixed transfer functions, a spec's
        bound or weights, as factors of the loop)."""
        out = np.empty(lo.shape[0])
        with np.errstate(all="ignore"):  # overflow to infinity is outward (.intervals)
            for which in (LOW, HIGH):
                rows = chart == which
                if np.any(rows):
                    out[rows] = self._each_chart(lo[rows], hi[rows], int(which), each,
                                                 delay_from_zero, extra)  # fmt: skip
        return out

    def _each_chart(
        self, lo: np.ndarray, hi: np.ndarray, chart: int, each: Callable[[Loop], np.ndarray],
        delay_from_zero: bool, extra: dict[str, TF] | None,
    ) -> np.ndarray:  # fmt: skip
        """``each(loop)`` of one chart's boxes."""
        enclosed = enclose(self.plant, lo[:, 1:], hi[:, 1:])
        if delay_from_zero and enclosed.delay is not None:
            zero = np.zeros_like(enclosed.delay.hi)
            enclosed = type(enclosed)(enclosed.num, enclosed.den, Interval(zero, enclosed.delay.hi))
        parts = (self.design.controller, self.design.prefilter)
        return each(Loop.of(enclosed, parts, Interval(lo[:, 0], hi[:, 0]), chart, extra))

    def samples(self, points: np.ndarray) -> Samples:
        """The parameter points of ``(M, D)`` points (chart variable first)."""
        values = np.empty((points.shape[0], len(self.plant.parameters)))
        column = 1
        for j, parameter in enumerate(self.plant.parameters):
            if parameter.fixed:
                values[:, j] = parameter.low
            else:
                values[:, j] = points[:, column]
                column += 1
        return Samples(self.plant.names, values)


def frequencies(points: np.ndarray, chart: np.ndarray) -> np.ndarray:
    """ω of points: the chart variable, or its reciprocal in the high chart."""
    x = points[:, 0]
    with np.errstate(divide="ignore"):
        return np.where(chart == LOW, x, 1.0 / x)


def pointwise(plant: Rational, design: Design, w: np.ndarray) -> Closed:
    """The loops of plant row i at frequency ``w[i]`` (arrays of shape ``(1, M)``)."""
    full = plant.broadcast_to(w.size)
    jw = (1j * w)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        P = (poly.polyval(full.num, jw) / poly.polyval(full.den, jw))[:, 0]
    P = P * np.exp(-1j * full.delay * w)
    C = freqresp(design.controller, w)
    F = freqresp(design.prefilter, w) if design.prefilter is not None else np.ones((1, w.size))
    return Closed(w, P[None, :], C, F)
