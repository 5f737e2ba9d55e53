"""QFT tracking bounds: the magnitudes where the spread of ``|T_i|`` over a template exceeds
the tracking band's width (see :mod:`tuner.qft_charts.bounds`, "Tracking", for the method).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from tuner import settings
from tuner.qft_charts.templates import Templates
from tuner.spec.specs import TrackingSpec, magnitude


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
    _refine(spread, grid, values, delta_db, low, high, resolution_db=resolution_db)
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
    *,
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
        keep = ~_certified(spread, rows, a, b, fa, fb, delta_db=delta_db)
        rows, a, b, fa, fb = rows[keep], a[keep], b[keep], fa[keep], fb[keep]


def _certified(
    spread: _Spread,
    rows: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    fa: np.ndarray,
    fb: np.ndarray,
    *,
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


def tracking_bounds(spec: TrackingSpec, templates: Templates, phase: np.ndarray):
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
