"""The data the figures draw: frozen dataclasses of numpy arrays, labels and limits.

:mod:`tuner.harness.figures` computes them (templates, bounds, frequency and step responses,
record values); the drawing functions of :mod:`tuner.report.figures` only draw them. This module
imports numpy alone, so either side may import it.

Magnitudes are linear (the figures draw them in dB) unless a field says dB; phases are degrees;
NaN is not drawn.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from tuner.report.figures.data_loops import BodeData, NyquistData

# --- shared pieces ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Series:
    """One curve over a shared axis (time or frequency): its values and its legend label."""

    values: np.ndarray
    label: str


@dataclass(frozen=True)
class Points:
    """Points of a scatter or a line: ``(P,)`` x and y."""

    x: np.ndarray
    y: np.ndarray


# --- Nichols charts (loop-shaping) ------------------------------------------------------------


@dataclass(frozen=True)
class TemplatesData:
    """Plant templates on the Nichols chart (the seed paper's Fig. 4).

    Attributes
    ----------
    frequencies
        ``(K,)`` the design frequencies (rad/s), one colour each.
    phase, magnitude
        ``(N, K)`` phase (deg) and magnitude (dB) of every plant sample; row 0 is the nominal.
    title
        The figure's title.
    named
        The frequencies named in the legend (a bounded selection of ``frequencies``).
    """

    frequencies: np.ndarray
    phase: np.ndarray
    magnitude: np.ndarray
    title: str
    named: tuple[float, ...] = ()


@dataclass(frozen=True)
class BoundCurve:
    """The composite bound at one design frequency: the forbidden open interval
    ``(lower, upper)`` of the nominal loop's magnitude (dB) at each ``(F,)`` phase (deg), NaN
    where nothing is forbidden, infinite where the interval is open-ended."""

    frequency: float
    phase: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True)
class NominalMark:
    """A design frequency marked on the nominal loop, at its phase (deg) and magnitude (dB);
    ``labelled``: its frequency is written beside it (labels chosen so that none overlap)."""

    frequency: float
    phase: float
    magnitude: float
    labelled: bool = True


@dataclass(frozen=True)
class NominalLoop:
    """The nominal loop ``P0 C`` on the Nichols chart: ``(W,)`` phase (deg, unwrapped) and
    magnitude (dB), with the design frequencies marked on it."""

    phase: np.ndarray
    magnitude: np.ndarray
    marks: tuple[NominalMark, ...]


@dataclass(frozen=True)
class BoundsData:
    """The bounds of every design frequency on the Nichols chart (Figs. 5-7).

    Attributes
    ----------
    frequencies
        ``(K,)`` every design frequency, increasing (one colour each, as in the templates).
    bounds
        The composite bound of each frequency that has bounds, by increasing frequency.
    shifts
        The multiples of 360 deg by which the [-360, 0] bounds repeat (``(0.0,)`` for one copy).
    nominal
        The nominal loop drawn over the bounds, or None.
    title
        The figure's title.
    named
        The frequencies named in the legend (a bounded selection of ``frequencies``).
    window
        ``((low, high) deg, (low, high) dB)``: the axes' limits, or None to fit the bounds.
    """

    frequencies: np.ndarray
    bounds: tuple[BoundCurve, ...]
    shifts: tuple[float, ...]
    nominal: NominalLoop | None
    title: str
    named: tuple[float, ...] = ()
    window: tuple[tuple[float, float], tuple[float, float]] | None = None


# --- validation over the family ---------------------------------------------------------------


@dataclass(frozen=True)
class Limit:
    """A limit drawn against the closed loops: ``(W,)`` magnitude (NaN outside its band), its
    label and line style; ``frames``: the magnitude axis is fitted to it."""

    magnitude: np.ndarray
    label: str
    linestyle: str = "--"
    frames: bool = True


@dataclass(frozen=True)
class Worst:
    """The sample and frequency of a least margin: where to mark it (rad/s, linear magnitude),
    its legend label and matplotlib marker."""

    frequency: float
    magnitude: float
    label: str
    marker: str = "kx"


@dataclass(frozen=True)
class MagnitudePanel:
    """One panel of closed-loop magnitudes over the plant samples.

    Attributes
    ----------
    label
        The closed-loop function, e.g. ``|1/(1+L)|``.
    magnitude
        ``(N, W)`` its magnitude at every sample; row 0 is the nominal (drawn bold).
    limits
        The limits drawn against it (a panel with limits has a legend).
    worst
        The least margins to mark.
    band
        ``(low, high)`` rad/s where the spec applies (greyed outside), or None.
    title
        The panel's title, or None.
    """

    label: str
    magnitude: np.ndarray
    limits: tuple[Limit, ...] = ()
    worst: tuple[Worst, ...] = ()
    band: tuple[float, float] | None = None
    title: str | None = None


@dataclass(frozen=True)
class ValidationData:
    """Closed-loop magnitudes of sampled plants against every spec (Figs. 10-11): ``(W,)``
    frequencies (rad/s), one panel per spec, the figure's title."""

    frequencies: np.ndarray
    panels: tuple[MagnitudePanel, ...]
    title: str


# --- step responses ---------------------------------------------------------------------------


@dataclass(frozen=True)
class StepsData:
    """Unit-step responses of one design (Figs. 8-9).

    Attributes
    ----------
    time
        ``(T,)`` time points (s).
    outputs
        The output of each plant drawn (one colour each).
    reference
        The (prefiltered) reference, dashed black.
    models
        The tracking models' steps (``T_U``, ``T_L``), grey.
    title
        The figure's title.
    """

    time: np.ndarray
    outputs: tuple[Series, ...]
    reference: Series
    models: tuple[Series, ...]
    title: str


@dataclass(frozen=True)
class DesignSteps:
    """One design's unit-step outputs at every corner: ``(C, T)`` outputs (NaN rows where the
    loop is unstable) and ``(C,)`` which corners are stable."""

    label: str
    outputs: np.ndarray
    stable: np.ndarray


@dataclass(frozen=True)
class MethodStepsData:
    """Unit-step responses of every design of a benchmark at every corner, one panel per corner.

    Attributes
    ----------
    time
        ``(T,)`` time points (s).
    corners
        The title of each corner's panel.
    designs
        Each design's outputs, one colour each, in order.
    models
        The tracking models' steps, grey, in every panel.
    title
        The figure's title.
    """

    time: np.ndarray
    corners: tuple[str, ...]
    designs: tuple[DesignSteps, ...]
    models: tuple[Series, ...]
    title: str


# --- mixed sensitivity ------------------------------------------------------------------------


@dataclass(frozen=True)
class SigmaPanel:
    """One weighted closed-loop function: its name (``|S|``), ``(N, W)`` magnitude (row 0 the
    synthesis or nominal plant, the others the box corners) and its bound (the inverse
    weight)."""

    label: str
    magnitude: np.ndarray
    bound: Series


@dataclass(frozen=True)
class SigmaData:
    """Closed loops against the inverse weights: ``(W,)`` frequencies (rad/s), one panel per
    weight, the figure's title, and what row 0 of the magnitudes is (``synthesis plant``)."""

    frequencies: np.ndarray
    panels: tuple[SigmaPanel, ...]
    title: str
    plant: str


# --- benchmark summary ------------------------------------------------------------------------


@dataclass(frozen=True)
class SummaryPanel:
    """One quantity of the benchmark: its title and ``(D, L)`` values per design and loop (NaN
    leaves a gap)."""

    title: str
    values: np.ndarray


@dataclass(frozen=True)
class SummaryData:
    """Grouped bars of the benchmark's key quantities: the loops along the axis, one bar per
    design, one panel per quantity; ``verdicts``: ``(D, L)`` what each design's certificate says
    (:data:`VERDICTS`; empty where there is no record), drawn as the bar's fill."""

    loops: tuple[str, ...]
    designs: tuple[str, ...]
    panels: tuple[SummaryPanel, ...]
    title: str
    verdicts: np.ndarray | None = None


#: The certificate verdicts of :class:`SummaryData`, by code: certified against every spec of the
#: loop, in the designer's scope only, not certified.
VERDICTS = {
    "all": "certified, every spec",
    "scope": "certified in its designer's scope only",
    "no": "not certified",
}


# --- sweeps -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class HistoryPanel:
    """One objective per trial: the certified and uncertified trials' values (trial number,
    value) and the best certified value so far (a step curve; empty without trials)."""

    name: str
    certified: Points
    uncertified: Points
    best: Points


@dataclass(frozen=True)
class HistoryData:
    """The optimisation history: one panel per objective, the figure's title."""

    panels: tuple[HistoryPanel, ...]
    title: str


@dataclass(frozen=True)
class ParetoData:
    """Two objectives against each other.

    Attributes
    ----------
    names
        The x and y objectives.
    certified, uncertified
        The trials off the front.
    front
        The certified Pareto front, in drawing order, and ``numbers``: their trial numbers.
    title
        The figure's title.
    """

    names: tuple[str, str]
    certified: Points
    uncertified: Points
    front: Points
    numbers: tuple[int, ...]
    title: str


# --- robot validation -------------------------------------------------------------------------


@dataclass(frozen=True)
class LinearRun:
    """The linear-model run beside a nonlinear one: ``(T,)`` time, ``(J, T)`` move and error."""

    time: np.ndarray
    move: np.ndarray
    error: np.ndarray


@dataclass(frozen=True)
class RobotCaseData:
    """One nonlinear validation case of a robot.

    Attributes
    ----------
    time
        ``(T,)`` time points (s).
    joints
        The label of each joint (one colour each).
    move, reference, error, voltage
        ``(J, T)`` the move ``q - q(0)``, the prefiltered reference ``F r - q(0)``, the error
        ``F r - q`` and the applied voltage.
    linear
        The linear-model run, or None.
    title, voltage_title
        The titles of the first and the voltage panels.
    """

    time: np.ndarray
    joints: tuple[str, ...]
    move: np.ndarray
    reference: np.ndarray
    error: np.ndarray
    voltage: np.ndarray
    linear: LinearRun | None
    title: str
    voltage_title: str


# --- figure sets ------------------------------------------------------------------------------


@dataclass(frozen=True)
class LoopShapingData:
    """The figures of a loop-shaping (QFT) design."""

    templates: TemplatesData
    bounds: BoundsData
    nominal_loop: BoundsData
    validation: ValidationData
    steps: StepsData
    bode: BodeData
    nyquist: NyquistData


@dataclass(frozen=True)
class MixedSensitivityData:
    """The figures of a mixed-sensitivity (H∞) design."""

    sigma: SigmaData
    steps: StepsData
    bode: BodeData
    nyquist: NyquistData


@dataclass(frozen=True)
class BenchData:
    """The figures of a benchmark: each loop's method steps (by loop name) and the summary;
    each loop's Bode and Nyquist of every design (by loop name)."""

    steps: Mapping[str, MethodStepsData]
    summary: SummaryData
    bode: Mapping[str, BodeData]
    nyquist: Mapping[str, NyquistData]


@dataclass(frozen=True)
class SweepData:
    """The figures of a sweep: the history, and the Pareto front (two objectives or more)."""

    history: HistoryData
    pareto: ParetoData | None
