"""The data of the Bode and Nyquist figures of a loop over its plant family (as
:mod:`tuner.report.figures.data`, of which it is the continuation: numpy alone, computed by
:mod:`tuner.harness.figures_loops`, drawn by :mod:`tuner.report.figures.loops`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tuner.report.figures.data import Limit


@dataclass(frozen=True)
class Envelope:
    """One design's curve over the plant family: ``(W,)`` the nominal plant's and the least and
    greatest over the family (linear magnitudes, or degrees on a phase panel)."""

    label: str
    nominal: np.ndarray
    low: np.ndarray
    high: np.ndarray


@dataclass(frozen=True)
class BodePanel:
    """One panel of a Bode figure: a quantity's envelope per design and the limits against it.

    Attributes
    ----------
    quantity
        What is drawn, e.g. ``|S| = |1/(1+L)|``.
    envelopes
        One per design, one colour each.
    limits
        The spec bounds (``Limit``, NaN outside their bands).
    phase
        The panel is a phase (deg, linear axis), not a magnitude (dB).
    window
        ``(low, high)`` of the vertical axis (deg or dB), or None to fit the curves.
    guides
        Horizontal guide lines: 0 dB, or the critical phases (deg).
    """

    quantity: str
    envelopes: tuple[Envelope, ...]
    limits: tuple[Limit, ...] = ()
    phase: bool = False
    window: tuple[float, float] | None = None
    guides: tuple[float, ...] = ()


@dataclass(frozen=True)
class BodeData:
    """Bode of ``L``, ``S`` and ``T`` over the plant family: ``(W,)`` frequencies (rad/s), the
    panels and the figure's title."""

    frequencies: np.ndarray
    panels: tuple[BodePanel, ...]
    title: str


@dataclass(frozen=True)
class NyquistCurves:
    """One design's loops ``L(jw)`` in the complex plane: ``(P, W)`` complex values of a few
    plants over increasing w (row 0 the nominal, drawn bold), NaN where not drawn."""

    label: str
    value: np.ndarray


@dataclass(frozen=True)
class Circle:
    """A circle the loop must stay outside (a spec's M-circle): centre (real), radius, label."""

    centre: float
    radius: float
    label: str


@dataclass(frozen=True)
class NyquistData:
    """The Nyquist chart: each design's loops, the spec circles, the window
    ``(x_low, x_high, y_low, y_high)`` around the critical point -1, the title and a note
    (how many encirclements stability needs)."""

    curves: tuple[NyquistCurves, ...]
    circles: tuple[Circle, ...]
    window: tuple[float, float, float, float]
    title: str
    note: str = ""
