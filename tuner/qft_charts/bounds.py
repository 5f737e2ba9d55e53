"""QFT bounds: where the nominal loop ``L0(jw) = P0(jw) C(jw)`` may not go, per design frequency.

At a design frequency, write the nominal loop as ``L0 = m e^{j phi}`` and the loop of template
point i as ``L_i = L0 g_i`` with ``g_i = P_i/P0``. A bound gives, on a phase grid, the magnitudes m
that violate a spec for at least one template point, as one interval ``(lower, upper)`` in dB per
phase:

- ``lower = -inf``: every small magnitude is forbidden (the loop must lie *above* ``upper``);
- ``upper = +inf``: every large magnitude is forbidden (the loop must lie *below* ``lower``);
- both infinite: every magnitude is forbidden at that phase; both NaN: none is.

Magnitude specs, ``|X_i| <= W`` for every template point, are quadratic inequalities
``a m^2 + b m + c >= 0`` in m per (point, phase), with ``z = g_i e^{j phi}``:

=================  ====================  =====================  ==============
spec               X_i                   a                      c
=================  ====================  =====================  ==============
stability          L_i/(1+L_i)           (W^2 - 1) |g|^2        W^2
sensitivity        1/(1+L_i)             W^2 |g|^2              W^2 - 1
input_disturbance  P_i/(1+L_i)           W^2 |g|^2              W^2 - |P_i|^2
control_effort     C/(1+L_i), C = L0/P0  W^2 |g|^2 - 1/|P0|^2   W^2
=================  ====================  =====================  ==============

and ``b = 2 W^2 Re z`` in every case (squaring ``|numerator| <= W |1 + L_i|`` with
``|1 + L_i|^2 = 1 + 2 m Re z + m^2 |g|^2``, ``|L_i| = m |g|`` and ``|C| = m/|P0|``). They are solved
in closed form for all points, phases and frequencies at once (:func:`forbidden_interval`).

Tracking (the classical two-sided QFT feedback-stage spec; the prefilter is designed afterwards):
the spread ``max_i 20 log|T_i| - min_i 20 log|T_i|`` of ``T_i = L_i/(1+L_i)`` may not exceed
``delta(w) = 20 log(|T_U(jw)| / |T_L(jw)|)``. It has no closed form: the magnitudes are scanned on a
grid (``settings.BOUND_SCAN_*``) and the intervals between scan points refined by a certified
branch and bound (:func:`tuner.qft_charts.tracking.tracking_bound`).

Conservatism: each bound is the *hull* of the forbidden magnitudes at its phase. Where the pieces
(of different template points, of a two-piece quadratic set, or of the tracking spread) do not
overlap, the gap between them is reported forbidden too. A bound never allows a magnitude that
violates a spec at a template point (tracking: up to rounding and beyond the scan range, see
:func:`tracking_bound`); it says nothing about plants between the template points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from tuner import settings
from tuner.errors import SpecError
from tuner.qft_charts.templates import Templates
from tuner.qft_charts.tracking import tracking_bounds
from tuner.spec.problem import Loop
from tuner.spec.specs import MAGNITUDE_KINDS

#: Bound kinds besides the magnitude spec kinds.
TRACKING = "tracking"
COMPOSITE = "composite"


@dataclass(frozen=True, eq=False)
class Bound:
    """The forbidden magnitudes of the nominal loop at one design frequency.

    Attributes
    ----------
    kind
        A spec kind of :data:`tuner.spec.specs.MAGNITUDE_KINDS`, ``"tracking"`` or
        ``"composite"`` (several specs, see :func:`intersect`).
    w
        The design frequency, rad/s.
    phase
        ``(F,)`` increasing phases of the nominal loop, degrees (by default [-360, 0]).
    lower, upper
        ``(F,)`` the forbidden open interval of ``20 log10 |L0|`` at each phase, dB (see the
        module docstring for infinite and NaN ends).
    """

    kind: str
    w: float
    phase: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        arrays = [
            np.array(getattr(self, name), dtype=float) for name in ("phase", "lower", "upper")
        ]
        if arrays[0].ndim != 1 or any(a.shape != arrays[0].shape for a in arrays):
            raise SpecError(
                "phase, lower and upper must be 1-D arrays of one length",
                got=[a.shape for a in arrays],
            )
        if arrays[0].size == 0 or np.any(np.diff(arrays[0]) <= 0):
            raise SpecError("the phase grid must be non-empty and increasing")
        for name, array in zip(("phase", "lower", "upper"), arrays, strict=True):
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        object.__setattr__(self, "w", float(self.w))

    @property
    def forbidden(self) -> np.ndarray:
        """``(F,)`` whether some magnitude is forbidden at each phase."""
        return ~np.isnan(self.lower)

    def allows(self, magnitude_db: ArrayLike, phase_deg: ArrayLike) -> np.ndarray:
        """Whether the nominal loop may pass through these points (arrays broadcast together).

        The phase is wrapped modulo 360 into ``[phase[0], phase[0] + 360)``. Between two grid
        phases a point must be allowed at both (conservative); exactly at a grid phase, at that
        phase. Beyond the last grid phase (a grid shorter than 360 degrees) the last grid phase
        decides. A magnitude on the edge of the forbidden interval is allowed.
        """
        mag, phase = np.broadcast_arrays(
            np.asarray(magnitude_db, dtype=float), np.asarray(phase_deg, dtype=float)
        )
        start, size = self.phase[0], self.phase.size
        wrapped = start + np.mod(phase - start, 360.0)
        above = np.searchsorted(self.phase, wrapped, side="left")
        below = np.clip(above - 1, 0, size - 1)
        above = np.clip(above, 0, size - 1)
        below = np.where(self.phase[above] == wrapped, above, below)
        return ~(self._forbids(below, mag) | self._forbids(above, mag))

    def _forbids(self, index: np.ndarray, mag: np.ndarray) -> np.ndarray:
        return (mag > self.lower[index]) & (mag < self.upper[index])


def phase_grid(step: float = settings.BOUND_PHASE_STEP_DEG) -> np.ndarray:
    """Phases from -360 to 0 degrees, both included, at most ``step`` apart."""
    if not (math.isfinite(step) and 0.0 < step <= 360.0):
        raise SpecError("the phase step must be in (0, 360] degrees", got=step)
    count = math.ceil(360.0 / step - 1e-9)
    return np.linspace(-360.0, 0.0, count + 1)


def bounds(
    loop: Loop, templates: Templates, *, phases: ArrayLike | None = None
) -> dict[float, list[Bound]]:
    """The bound of every QFT spec of ``loop`` active at each design frequency of ``templates``.

    Parameters
    ----------
    loop
        The loop whose ``qft`` specs are bounded (each within its band).
    templates
        Templates of the loop's plant (:func:`tuner.freq.templates.templates`).
    phases
        The phase grid, degrees (default :func:`phase_grid`).

    Returns
    -------
    dict
        Design frequency -> its bounds, magnitude specs in the loop's order then tracking; a
        frequency where no spec applies maps to an empty list.
    """
    if templates.samples.names != loop.plant.names:
        raise SpecError(
            f"templates over {templates.samples.names} do not belong to loop {loop.name!r}",
            expected=f"templates over {loop.plant.names}",
        )
    phase = phase_grid() if phases is None else phase_argument(phases)
    w = templates.w
    result: dict[float, list[Bound]] = {float(x): [] for x in w}
    for spec in loop.qft.magnitudes:
        active = np.flatnonzero(spec.band.mask(w))
        if active.size:
            lower, upper = magnitude_bound(
                spec.kind, spec.limit(w[active]), _take(templates, active), phase
            )
            for j, k in enumerate(active):
                result[float(w[k])].append(Bound(spec.kind, w[k], phase, lower[:, j], upper[:, j]))
    if loop.qft.tracking is not None:
        for k, lower, upper in tracking_bounds(loop.qft.tracking, templates, phase):
            result[float(w[k])].append(Bound(TRACKING, w[k], phase, lower, upper))
    return result


def phase_argument(phases: ArrayLike) -> np.ndarray:
    phase = np.array(phases, dtype=float)
    if phase.ndim != 1 or phase.size == 0 or not np.all(np.isfinite(phase)):
        raise SpecError("the phase grid must be a non-empty 1-D array of finite degrees")
    if np.any(np.diff(phase) <= 0):
        raise SpecError("the phase grid must be increasing")
    return phase


def intersect(bounds: list[Bound]) -> Bound:
    """The composite bound at one frequency: a magnitude is forbidden if any bound forbids it.

    Each phase keeps one interval, the hull of the given ones (conservative where they do not
    overlap). All bounds must share their frequency and phase grid.
    """
    if not bounds:
        raise SpecError("no bounds to intersect", expected="a non-empty list of bounds")
    first = bounds[0]
    for other in bounds[1:]:
        if other.w != first.w or not np.array_equal(other.phase, first.phase):
            raise SpecError(
                "bounds at different frequencies or on different phase grids cannot be combined",
                got={"w": [first.w, other.w]},
            )
    lower = np.fmin.reduce([b.lower for b in bounds], axis=0)
    upper = np.fmax.reduce([b.upper for b in bounds], axis=0)
    return Bound(COMPOSITE, first.w, first.phase, lower, upper)


# --- magnitude specs: closed form ------------------------------------------------------------


def magnitude_bound(
    kind: str, limit: ArrayLike, templates: Templates, phase: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Forbidden intervals (dB) of one magnitude spec at every design frequency of ``templates``.

    Parameters
    ----------
    kind
        One of :data:`tuner.spec.specs.MAGNITUDE_KINDS`.
    limit
        ``(K,)`` the allowed magnitude ``|W(jw)|`` at each frequency; a non-finite limit
        constrains nothing.
    templates
        Templates at the K frequencies.
    phase
        ``(F,)`` phases of the nominal loop, degrees.

    Returns
    -------
    tuple of numpy.ndarray
        ``lower, upper`` of shape ``(F, K)``.
    """
    if kind not in MAGNITUDE_KINDS:
        raise SpecError(f"unknown spec kind {kind!r}", expected=f"one of {list(MAGNITUDE_KINDS)}")
    a, b, c = _coefficients(kind, np.asarray(limit, dtype=float), templates, phase)
    low, high = forbidden_interval(a, b, c)
    # Hull over the template points (axis 0); fmin/fmax skip the points that forbid nothing.
    low, high = np.fmin.reduce(low, axis=0), np.fmax.reduce(high, axis=0)
    vacuous = ~np.isfinite(np.asarray(limit, dtype=float))
    low[:, vacuous] = high[:, vacuous] = np.nan
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(low), 20.0 * np.log10(high)


def _coefficients(
    kind: str, limit: np.ndarray, templates: Templates, phase: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``a, b, c`` of the quadratic inequality, shapes broadcasting to ``(N, F, K)``."""
    g = templates.values / templates.nominal[None, :]
    rotation = np.exp(1j * np.radians(phase))
    re_z = (g[:, None, :] * rotation[None, :, None]).real
    g2 = (np.abs(g) ** 2)[:, None, :]
    w2 = np.where(np.isfinite(limit), limit, 0.0)[None, None, :] ** 2
    b = 2.0 * w2 * re_z
    if kind == "stability":
        return (w2 - 1.0) * g2, b, w2
    if kind == "sensitivity":
        return w2 * g2, b, w2 - 1.0
    if kind == "input_disturbance":
        return w2 * g2, b, w2 - (np.abs(templates.values) ** 2)[:, None, :]
    # control_effort: |C| = m / |P0|.
    p0_2 = (np.abs(templates.nominal) ** 2)[None, None, :]
    return w2 * g2 - 1.0 / p0_2, b, w2


def forbidden_interval(a: ArrayLike, b: ArrayLike, c: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Hull of ``{m > 0 : a m^2 + b m + c < 0}`` elementwise: ``(low, high)``, NaN where empty.

    ``low = 0`` means every small m is forbidden, ``high = inf`` every large one. The one case
    with two pieces, ``(0, r1)`` and ``(r2, inf)`` (a < 0 and two positive roots), returns their
    hull ``(0, inf)``. Roots come from the cancellation-free form ``q = -(b + sign(b) sqrt(D))/2``,
    ``r = q/a, c/q``, which stays accurate as a -> 0.
    """
    a, b, c = (np.asarray(x, dtype=float) for x in np.broadcast_arrays(a, b, c))
    # Scaling by the largest coefficient leaves the roots alone and keeps b^2 - 4ac from
    # underflowing or overflowing.
    scale = np.fmax(np.fmax(np.abs(a), np.abs(b)), np.abs(c))
    scale = np.where(scale > 0.0, scale, 1.0)
    a, b, c = a / scale, b / scale, c / scale
    low = np.full(a.shape, np.nan)
    high = np.full(a.shape, np.nan)
    disc = b * b - 4.0 * a * c
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        q = -0.5 * (b + np.copysign(np.sqrt(np.maximum(disc, 0.0)), b))
        r1, r2 = q / a, c / q
        small, large = np.fmin(r1, r2), np.fmax(r1, r2)
        linear_root = -c / b
    two_roots = disc > 0.0

    def put(mask: np.ndarray, lo: np.ndarray | float, hi: np.ndarray | float) -> None:
        low[mask] = np.broadcast_to(lo, a.shape)[mask]
        high[mask] = np.broadcast_to(hi, a.shape)[mask]

    # a > 0: forbidden strictly between the roots.
    put((a > 0) & two_roots & (large > 0), np.maximum(small, 0.0), large)
    # a < 0: forbidden outside the roots; all of m > 0 unless exactly one root is positive.
    negative = a < 0
    one_positive = two_roots & (small <= 0) & (large > 0)
    put(negative & ~one_positive, 0.0, np.inf)
    put(negative & one_positive, large, np.inf)
    # a == 0: b m + c < 0.
    zero = a == 0
    put(zero & (b > 0) & (linear_root > 0), 0.0, linear_root)
    put(zero & (b < 0), np.maximum(linear_root, 0.0), np.inf)
    put(zero & (b == 0) & (c < 0), 0.0, np.inf)
    return low, high


def _take(templates: Templates, index: np.ndarray) -> Templates:
    """The templates at a subset of their frequencies."""
    phase = None if templates.nominal_phase is None else templates.nominal_phase[index]
    return Templates(
        templates.w[index],
        templates.samples,
        templates.values[:, index],
        templates.nominal[index],
        phase,
    )


# --- tracking: scan and certified refinement --------------------------------------------------
