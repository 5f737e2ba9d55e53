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
branch and bound (:func:`tracking_bound`).

Conservatism: each bound is the *hull* of the forbidden magnitudes at its phase. Where the pieces
(of different template points, of a two-piece quadratic set, or of the tracking spread) do not
overlap, the gap between them is reported forbidden too. A bound never allows a magnitude that
violates a spec at a template point (tracking: up to rounding and beyond the scan range, see
:func:`tracking_bound`); it says nothing about plants between the template points.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from tuner import settings
from tuner.errors import SpecError
from tuner.qft_charts.templates import Templates
from tuner.spec.problem import Loop
from tuner.spec.specs import MAGNITUDE_KINDS, TrackingSpec, magnitude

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
    phase = phase_grid() if phases is None else _phase_argument(phases)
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
        for k, lower, upper in _tracking_bounds(loop.qft.tracking, templates, phase):
            result[float(w[k])].append(Bound(TRACKING, w[k], phase, lower, upper))
    return result


def _phase_argument(phases: ArrayLike) -> np.ndarray:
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


def tracking_bound(
    g: np.ndarray,
    delta_db: float,
    phase: np.ndarray,
    *,
    scan_db: tuple[float, float, float] = (
        settings.BOUND_SCAN_MIN_DB,
        settings.BOUND_SCAN_MAX_DB,
        settings.BOUND_SCAN_STEP_DB,
    ),
    resolution_db: float = settings.BOUND_RESOLUTION_DB,
) -> tuple[np.ndarray, np.ndarray]:
    """Forbidden interval (dB) per phase of the tracking spread at one frequency.

    Parameters
    ----------
    g
        ``(N,)`` template points relative to the nominal, ``P_i/P0``.
    delta_db
        The allowed spread of ``20 log |T_i|`` over the template, dB.
    phase
        ``(F,)`` phases of the nominal loop, degrees.
    scan_db
        Lowest and highest nominal-loop magnitude that may be scanned, and the scan step, dB.
    resolution_db
        Width below which an undecided magnitude interval is taken as forbidden.

    Returns
    -------
    tuple of numpy.ndarray
        ``lower, upper`` of shape ``(F,)``: the hull of the forbidden magnitudes, each edge
        within ``resolution_db`` outside the true one.

    Notes
    -----
    1. The scan is confined to where the answer is not known in advance (:func:`_scan_range`):
       above ``R/min|g|`` nothing is forbidden, and below ``r/max|g|`` the spread is within a
       proven distance of the template height, which decides that whole range at once.
    2. Between scan points nothing is left to chance: the spread's slope in dB per dB of ``m``
       is ``Re S_i - Re S_j`` for some pair of points (``d ln|T|/d ln m = Re S``, S = 1/(1+L)),
       so it is bounded on an interval by ``2 min(max_i sup|S_i|, max_i sup|T_i|)``, computed
       from the distance of each point's segment of the ray ``L_i = m z_i`` to -1. An interval
       whose ends are allowed and whose Lipschitz tent stays at or below delta is certified
       allowed; every other interval outside the hull found so far is halved, and one narrower
       than ``resolution_db`` joins the hull. The result never allows a magnitude that violates
       the spec at a template point (up to rounding).
    3. Where the analytic range reaches past ``scan_db``, a point forbidden at the end of the scan
       counts as forbidden beyond it (unproven, the only heuristic).
    """
    g = np.asarray(g, dtype=complex)
    phase = np.asarray(phase, dtype=float)
    spread = _Spread(g, phase)
    grid = _scan_range(np.abs(g), delta_db, scan_db)
    values = _blocks(lambda x, rows: spread.at(x, rows), g.size, phase.size, grid)
    bad = ~(values <= delta_db)  # NaN (every |1 + L_i| zero at once) counts as forbidden
    low = np.where(bad.any(axis=1), grid[np.argmax(bad, axis=1)], np.nan)
    high = np.where(bad.any(axis=1), grid[grid.size - 1 - np.argmax(bad[:, ::-1], axis=1)], np.nan)
    _refine(spread, grid, values, delta_db, low, high, resolution_db)
    low[bad[:, 0]] = -np.inf
    high[bad[:, -1]] = np.inf
    return low, high


def _refine(
    spread: _Spread,
    grid: np.ndarray,
    values: np.ndarray,
    delta_db: float,
    low: np.ndarray,
    high: np.ndarray,
    resolution_db: float,
) -> None:
    """Widen the hull ``[low, high]`` per phase (in place) to every forbidden magnitude between
    scan points: branch and bound on the scan intervals outside the hull (see
    :func:`tracking_bound`, note 2)."""
    phases, size = values.shape
    # First pass on the scan's own intervals, as (phase x interval) blocks; then a worklist.
    slopes = _blocks(
        lambda x, rows: spread.slope(x[:, :-1], x[:, 1:], rows),
        spread.points,
        phases,
        grid,
        width=size - 1,
    )
    fa, fb = values[:, :-1], values[:, 1:]
    tent = 0.5 * (fa + fb + slopes * np.diff(grid)[None, :])
    certified = (fa <= delta_db) & (fb <= delta_db) & (tent <= delta_db)
    rows, j = np.nonzero(~certified)
    a, b = grid[j], grid[j + 1]
    fa, fb = values[rows, j], values[rows, j + 1]
    while True:
        open_ = ~((a >= low[rows]) & (b <= high[rows]))  # inside the hull: nothing to learn
        # An interval too narrow to split further, or any open one once the worklist outgrows
        # its budget (a spread tangent to delta over a long range), joins the hull: conservative.
        tiny = open_ & (b - a <= resolution_db)
        if np.count_nonzero(open_) > settings.BOUND_WORKLIST_MAX:
            tiny = open_
        np.fmin.at(low, rows[tiny], a[tiny])
        np.fmax.at(high, rows[tiny], b[tiny])
        keep = open_ & ~tiny
        rows, a, b, fa, fb = rows[keep], a[keep], b[keep], fa[keep], fb[keep]
        if rows.size == 0:
            return
        middle = 0.5 * (a + b)
        fm = spread.at(middle, rows)
        bad = ~(fm <= delta_db)
        np.fmin.at(low, rows[bad], middle[bad])
        np.fmax.at(high, rows[bad], middle[bad])
        rows = np.concatenate([rows, rows])
        a, b = np.concatenate([a, middle]), np.concatenate([middle, b])
        fa, fb = np.concatenate([fa, fm]), np.concatenate([fm, fb])
        keep = ~_certified(spread, rows, a, b, fa, fb, delta_db)
        rows, a, b, fa, fb = rows[keep], a[keep], b[keep], fa[keep], fb[keep]


def _certified(
    spread: _Spread,
    rows: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    fa: np.ndarray,
    fb: np.ndarray,
    delta_db: float,
) -> np.ndarray:
    """Whether the spread provably stays at or below delta on each interval ``[a, b]`` (dB)."""
    result = (fa <= delta_db) & (fb <= delta_db)
    (candidates,) = np.nonzero(result)
    step = max(1, settings.BOUND_SCAN_BLOCK // max(1, spread.points))
    for start in range(0, candidates.size, step):
        part = candidates[start : start + step]
        slope = spread.slope(a[part], b[part], rows[part])
        # The tent of two lines of slope +-slope from the ends peaks at (fa + fb + slope h)/2.
        result[part] = 0.5 * (fa[part] + fb[part] + slope * (b[part] - a[part])) <= delta_db
    return result


def _scan_range(
    gain: np.ndarray, delta_db: float, scan_db: tuple[float, float, float]
) -> np.ndarray:
    """The magnitudes (dB) to scan: only where the spread is not decided analytically.

    With ``x_i = m |g_i|`` the loop magnitude of point i and ``|1 + L_i|`` between ``|x_i - 1|``
    and ``x_i + 1``:

    - if every ``x_i >= R > 1``, each ``|T_i|`` lies in ``[R/(R+1), R/(R-1)]``, so the spread is
      at most ``20 log((R+1)/(R-1))``, which is ``<= delta`` for ``R >= (rho+1)/(rho-1)``,
      ``rho = 10^(delta/20)``: no magnitude above ``R/min|g|`` is forbidden;
    - if every ``x_i <= r < 1``, ``|T_i| = x_i/|1 + L_i|`` with ``|1 + L_i|`` in ``[1-r, 1+r]``, so
      the spread is within ``20 log((1+r)/(1-r))`` of the template height ``H = 20 log(max|g| /
      min|g|)``; choosing that below ``|H - delta|`` makes every magnitude below ``r/max|g|``
      forbidden (H > delta) or allowed (H < delta), like the scan's lowest point.
    """
    low_db, high_db, step_db = scan_db
    top, bottom = high_db, low_db
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        g_min, g_max = float(gain.min()), float(gain.max())
        if delta_db > 0.0 and g_min > 0.0:
            rho = 10.0 ** (delta_db / 20.0)
            big = 1.01 * (rho + 1.0) / (rho - 1.0)  # margin against rounding at the edge
            top = min(high_db, 20.0 * math.log10(big / g_min))
        height = 20.0 * math.log10(g_max / g_min) if g_min > 0.0 else math.inf
        sigma = 10.0 ** (abs(height - delta_db) / 20.0)
        small = 0.99 * (sigma - 1.0) / (sigma + 1.0)
        if math.isfinite(small) and small > 0.0:
            bottom = max(low_db, 20.0 * math.log10(small / g_max))
    if not bottom < top:  # a scan range that the analysis has closed: keep two points
        bottom, top = min(bottom, top), max(bottom, top) + step_db
    count = max(2, math.ceil((top - bottom) / step_db - 1e-9) + 1)
    return np.linspace(bottom, top, count)


def _tracking_bounds(spec: TrackingSpec, templates: Templates, phase: np.ndarray):
    """``(k, lower, upper)`` for every design frequency index k inside the tracking band."""
    w = templates.w
    active = np.flatnonzero(spec.band.mask(w))
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = 20.0 * np.log10(magnitude(spec.upper, w) / magnitude(spec.lower, w))
    g = templates.values / templates.nominal[None, :]
    for k in active:
        yield (k, *tracking_bound(g[:, k], float(delta[k]), phase))


class _Spread:
    """The dB spread of ``|T_i|`` over the template at nominal magnitudes x, and its slope bound.

    ``|T_i|^2 = m^2 |g_i|^2 / |1 + L_i|^2`` with ``|1 + L_i|^2 = 1 + m (2 Re z_i + m |g_i|^2)``,
    ``z_i = g_i e^{j phi}``; the common ``m^2`` drops out of ``max_i |T_i|^2 / min_i |T_i|^2``, so
    only ``|g_i|^2 / |1 + L_i|^2`` is formed (no logarithm per point).
    """

    def __init__(self, g: np.ndarray, phase: np.ndarray) -> None:
        self.points = g.size
        self.re_z = (g[:, None] * np.exp(1j * np.radians(phase))[None, :]).real  # (N, F)
        self.g2 = np.abs(g) ** 2

    def _distance2(self, m: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """``|1 + L_i|^2`` at magnitudes m (shape ``rows.shape + extra``), ``(N, ...)``."""
        extra = (None,) * (m.ndim - rows.ndim)
        out = self.g2[(slice(None), None, *extra)] * m[None]
        out += 2.0 * self.re_z[(slice(None), rows, *extra)]
        out *= m[None]
        out += 1.0
        return np.maximum(out, 0.0, out=out)  # rounding at L_i = -1

    def at(self, x_db: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Spread (dB) at magnitudes ``x_db``: ``(R,)`` for the R phase ``rows`` or ``(R, M)``."""
        x = np.asarray(x_db, dtype=float)
        level = self._distance2(10.0 ** (x / 20.0), rows)
        extra = (None,) * (x.ndim - rows.ndim)
        with np.errstate(divide="ignore", invalid="ignore"):
            np.divide(self.g2[(slice(None), None, *extra)], level, out=level)
            return 10.0 * np.log10(level.max(axis=0) / level.min(axis=0))

    def slope(self, a_db: np.ndarray, b_db: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Bound on ``|d spread / d x|`` over each interval ``[a, b]`` of nominal magnitudes (dB).

        ``2 min(max_i sup|S_i|, max_i sup|T_i|)``: with ``d_i`` the least ``|1 + L_i|`` on the
        interval (the ray's closest point to -1, clipped to it), ``sup|S_i| = 1/d_i`` and
        ``sup|T_i| <= m_b |g_i| / d_i``. Shapes as in :meth:`at`.
        """
        a, b = np.asarray(a_db, dtype=float), np.asarray(b_db, dtype=float)
        m_a, m_b = 10.0 ** (a / 20.0), 10.0 ** (b / 20.0)
        extra = (None,) * (a.ndim - rows.ndim)
        re = self.re_z[(slice(None), rows, *extra)]
        g2 = self.g2[(slice(None), None, *extra)]
        with np.errstate(divide="ignore", invalid="ignore"):
            closest = np.clip(-re / g2, m_a[None], m_b[None])
            d2 = closest * g2
            d2 += 2.0 * re
            d2 *= closest
            d2 += 1.0
            np.maximum(d2, 0.0, out=d2)
            s_max = 1.0 / np.sqrt(d2.min(axis=0))
            np.divide(g2, d2, out=d2)
            t_max = m_b * np.sqrt(d2.max(axis=0))
        return 2.0 * np.minimum(s_max, t_max)


def _blocks(
    function: Callable[[np.ndarray, np.ndarray], np.ndarray],
    points: int,
    phases: int,
    grid: np.ndarray,
    width: int | None = None,
) -> np.ndarray:
    """``(F, width)`` values of ``function(x, rows)`` on the magnitude grid (width M unless
    given), in phase blocks that bound memory to ``settings.BOUND_SCAN_BLOCK`` elements of
    ``(points, rows, M)``."""
    out = np.empty((phases, grid.size if width is None else width))
    block = max(1, settings.BOUND_SCAN_BLOCK // max(1, points * grid.size))
    for start in range(0, phases, block):
        rows = np.arange(start, min(phases, start + block))
        out[rows] = function(np.broadcast_to(grid, (rows.size, grid.size)), rows)
    return out
