"""Classical loop margins of a batch of plants under one controller: gain and phase margins and
the peaks of |S| and |T|.

The definitions follow python-control's ``stability_margins``: the gain margin is ``1/|L|`` at a
phase crossover (``L(jw)`` on the negative real axis), the one closest to 1 in log when there are
several; the phase margin is ``angle(L) mod 360 - 180`` at a gain crossover (``|L| = 1``), the one
least in magnitude. Crossovers are located on a log grid spanning decades around the loops'
crossovers and refined by bisection between grid points; the peaks of |S| and |T| are the grid
maxima refined by a parabola in log w. Numbers are reported, never used to decide stability (the
certificate decides it by closed-loop poles).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tuner import settings
from tuner.lti import poly
from tuner.lti.grid import crossover_grid
from tuner.lti.response import freqresp
from tuner.lti.tf import TF, Rational


@dataclass(frozen=True)
class Margins:
    """Margins of N loops ``L = P C``, arrays of shape ``(N,)``.

    Attributes
    ----------
    gain_margin_db, gain_margin_frequency
        ``20 log10(1/|L(jw_pc)|)`` at the phase crossover closest to ``|L| = 1`` (negative: a
        lower gain margin, the loop goes unstable if its gain *falls* that much), and ``w_pc``;
        ``inf`` and NaN where ``L`` never crosses the negative real axis on the grid.
    phase_margin_deg, phase_margin_frequency
        ``angle(L(jw_gc)) mod 360 - 180`` at the gain crossover least in magnitude, and ``w_gc``;
        ``inf`` and NaN where ``|L|`` never crosses 1 on the grid.
    peak_sensitivity, peak_sensitivity_frequency
        ``max |1/(1 + L)|`` and where it occurs.
    peak_complementary, peak_complementary_frequency
        ``max |L/(1 + L)|`` and where it occurs.
    """

    gain_margin_db: np.ndarray
    gain_margin_frequency: np.ndarray
    phase_margin_deg: np.ndarray
    phase_margin_frequency: np.ndarray
    peak_sensitivity: np.ndarray
    peak_sensitivity_frequency: np.ndarray
    peak_complementary: np.ndarray
    peak_complementary_frequency: np.ndarray


def margin_grid(
    plant: Rational,
    controller: TF,
    *,
    points: int = settings.MARGIN_FREQ_POINTS,
    decades: float = settings.MARGIN_DECADES_AROUND_CROSSOVER,
) -> np.ndarray:
    """The crossover grid of the loops (:func:`tuner.lti.grid.crossover_grid`), ``decades``
    around their crossovers, with one far-low point (``settings.MARGIN_DC_FACTOR`` times the
    lowest) for the w -> 0 limit."""
    return crossover_grid(
        plant, controller, decades=decades, points=points, dc_factor=settings.MARGIN_DC_FACTOR
    )


def margins(plant: Rational, controller: TF, w: np.ndarray | None = None) -> Margins:
    """Gain and phase margins and |S|, |T| peaks of every loop ``plant[i] * controller``.

    Parameters
    ----------
    plant
        A plant batch (dead times enter exactly, as ``exp(-j w tau)``).
    controller
        The controller.
    w
        Increasing frequencies (rad/s) to search; default :func:`margin_grid`.

    Returns
    -------
    Margins
        One entry per plant row.
    """
    w = margin_grid(plant, controller) if w is None else np.asarray(w, dtype=float)
    rows = plant.rows

    def at(row: np.ndarray, frequency: np.ndarray) -> np.ndarray:
        return _loop_at(plant, controller, row, frequency)

    loop = np.broadcast_to(freqresp(plant, w) * freqresp(controller, w), (rows, w.size))
    with np.errstate(divide="ignore", invalid="ignore"):
        gm_db, gm_w = _gain_margins(plant, controller, loop, w)
        pm, pm_w = _phase_margins(plant, controller, np.abs(loop), w)
        # 1 + L once for both peaks. |S| and |T| stay |1/(1 + L)| and |L/(1 + L)| to the bit:
        # where plants tie (|T| = 1 at w -> 0 with an integrator), which one is the worst is
        # decided in the last bits, and |L|/|1 + L| would name another plant.
        return_difference = 1.0 + loop
        sensitivity = np.abs(1.0 / return_difference)
        complementary = np.abs(loop / return_difference)
    ms, ms_w = _peak(sensitivity, w, lambda r, x: np.abs(1.0 / (1.0 + at(r, x))))
    mt, mt_w = _peak(complementary, w, lambda r, x: np.abs(at(r, x) / (1.0 + at(r, x))))
    return Margins(gm_db, gm_w, pm, pm_w, ms, ms_w, mt, mt_w)


def _loop_at(plant: Rational, controller: TF, rows: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``L(jw)`` of plant row ``rows[k]`` at its own frequency ``w[k]``, shape ``(K,)``."""
    full = plant.broadcast_to(plant.rows)
    jw = (1j * w)[:, None]
    p = poly.polyval(full.num[rows], jw)[:, 0] / poly.polyval(full.den[rows], jw)[:, 0]
    p = p * np.exp(-1j * full.delay[rows] * w)
    c = poly.polyval([controller.num], jw.T)[0] / poly.polyval([controller.den], jw.T)[0]
    return p * c


def _bisect(f, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Roots of ``f`` (vectorised) on brackets ``[lo, hi]`` of log w whose ends differ in sign."""
    f_lo = np.sign(f(lo))
    for _ in range(settings.MARGIN_BISECTIONS):
        mid = 0.5 * (lo + hi)
        same = np.sign(f(mid)) == f_lo
        lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
    return np.exp(0.5 * (lo + hi))


def _brackets(value: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows and log-w brackets of every sign change of ``value`` between grid points."""
    sign = np.signbit(value)
    row, col = np.nonzero(sign[:, :-1] != sign[:, 1:])
    return row, np.log(w[col]), np.log(w[col + 1])


def _gain_margins(
    plant: Rational, controller: TF, loop: np.ndarray, w: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    row, lo, hi = _brackets(loop.imag, w)
    at = _bisect(lambda x: _loop_at(plant, controller, row, np.exp(x)).imag, lo, hi)
    value = _loop_at(plant, controller, row, at)
    # A sign change of Im L with Re L > 0 crosses the positive real axis: not a phase crossover.
    keep = value.real < 0
    margin = -20.0 * np.log10(np.abs(value[keep]))
    return _least_magnitude(row[keep], margin, at[keep], loop.shape[0])


def _phase_margins(
    plant: Rational, controller: TF, magnitude: np.ndarray, w: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    # |L| - 1 changes sign where log|L| does (one subtraction, not a logarithm per grid point).
    row, lo, hi = _brackets(magnitude - 1.0, w)
    at = _bisect(lambda x: np.log(np.abs(_loop_at(plant, controller, row, np.exp(x)))), lo, hi)
    angle = np.degrees(np.angle(_loop_at(plant, controller, row, at)))
    return _least_magnitude(row, np.remainder(angle, 360.0) - 180.0, at, magnitude.shape[0])


def _least_magnitude(
    row: np.ndarray, value: np.ndarray, at: np.ndarray, rows: int
) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the value least in magnitude and its frequency (inf and NaN for rows without)."""
    best = np.full(rows, np.inf)
    where = np.full(rows, np.nan)
    order = np.lexsort((np.abs(value), row))  # by row, then |value|: the first of a row wins
    row, value, at = row[order], value[order], at[order]
    first = np.ones(row.size, dtype=bool)
    first[1:] = row[1:] != row[:-1]
    best[row[first]] = value[first]
    where[row[first]] = at[first]
    return best, where


def _peak(magnitude: np.ndarray, w: np.ndarray, exact) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the maximum of ``magnitude`` over ``w``, refined at the vertex of the parabola
    through the grid maximum and its neighbours in (log w, magnitude), where ``exact(rows, w)``
    evaluates the magnitude anew (the refined peak is a true value, never an interpolated one)."""
    index = np.argmax(np.where(np.isnan(magnitude), np.inf, magnitude), axis=1)
    rows = np.arange(magnitude.shape[0])
    peak, at = magnitude[rows, index], w[index]
    inner = (index > 0) & (index < w.size - 1) & np.isfinite(peak)
    r, k = rows[inner], index[inner]
    x0, x1, x2 = np.log(w[k - 1]), np.log(w[k]), np.log(w[k + 1])
    y0, y1, y2 = magnitude[r, k - 1], magnitude[r, k], magnitude[r, k + 1]
    # Vertex of the parabola through the three points (the middle one is the largest).
    d0, d2 = (y1 - y0) / (x1 - x0), (y2 - y1) / (x2 - x1)
    curvature = (d2 - d0) / (x2 - x0)
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = 0.5 * (x0 + x1) - d0 / (2.0 * curvature)
    vertex = np.clip(np.where(curvature < 0, vertex, x1), x0, x2)
    with np.errstate(divide="ignore", invalid="ignore"):
        refined = exact(r, np.exp(vertex))
    better = refined > y1
    peak[r] = np.where(better, refined, y1)
    at[r] = np.where(better, np.exp(vertex), w[k])
    return peak, at


__all__ = ["Margins", "margin_grid", "margins"]
