"""Frequency grids: log-spaced, and the one crossover-refined grid that spans a family's loops.

Every dense grid of tuner (the certificate's, the loop margins', the figures', a designer's design
frequencies) is :func:`crossover_grid`: the loops' gain crossovers located on the one coarse grid
``settings.COARSE_GRID``, then a log grid spanning decades below the lowest and above the highest.
"""

from __future__ import annotations

import numpy as np

from tuner import settings
from tuner.lti.response import freqresp
from tuner.lti.tf import TF, Rational


def log_grid(low: float, high: float, points: int) -> np.ndarray:
    """``points`` log-spaced frequencies from ``low`` to ``high`` (rad/s), both included."""
    if not (0 < low < high < np.inf) or points < 2:
        raise ValueError(
            f"`0 < low < high < inf` and `points >= 2` must hold, but got {low}, {high}, {points}"
        )
    w = np.logspace(np.log10(low), np.log10(high), points)
    w[0], w[-1] = low, high  # 10**log10(x) may miss x by an ulp
    return w


def crossovers(loop_gain: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Gain-crossover frequency of each row of ``|L(jw)|`` sampled on ``w``.

    The highest frequency where ``|L|`` falls through 1 (log-interpolated); rows that never cross
    give NaN. Shape ``(N,)``.
    """
    mag = np.log(np.abs(loop_gain))
    above = mag[:, :-1] >= 0.0
    falls = above & (mag[:, 1:] < 0.0)
    result = np.full(mag.shape[0], np.nan)
    rows = np.flatnonzero(falls.any(axis=1))
    if rows.size == 0:
        return result
    last = falls.shape[1] - 1 - np.argmax(falls[rows, ::-1], axis=1)
    m0, m1 = mag[rows, last], mag[rows, last + 1]
    lw0, lw1 = np.log(w[last]), np.log(w[last + 1])
    result[rows] = np.exp(lw0 + (lw1 - lw0) * m0 / (m0 - m1))
    return result


def dense_grid(
    crossover_low: float,
    crossover_high: float,
    *,
    decades: float = settings.VERIFY_DECADES_AROUND_CROSSOVER,
    points: int = settings.VERIFY_FREQ_POINTS,
    include: tuple[float, ...] = (),
) -> np.ndarray:
    """The verification grid: log-spaced from ``decades`` below the lowest crossover to ``decades``
    above the highest, widened to contain every finite positive frequency in ``include`` (spec band
    edges), and with those frequencies inserted exactly."""
    low = crossover_low / 10**decades
    high = crossover_high * 10**decades
    extra = np.array([f for f in include if np.isfinite(f) and f > 0.0], dtype=float)
    if extra.size:
        low, high = min(low, extra.min() / 10), max(high, extra.max() * 10)
    return np.unique(np.concatenate([log_grid(low, high, points), extra]))


def crossover_range(plant: Rational, controller: TF | None = None) -> tuple[float, float]:
    """The lowest and highest gain crossover of the loops ``plant[i] * controller`` (the plants
    alone when ``controller`` is None), located on ``settings.COARSE_GRID``; ``(1, 1)`` rad/s
    when no loop crosses 1 there."""
    coarse = log_grid(*settings.COARSE_GRID)
    gain = freqresp(plant, coarse)
    if controller is not None:
        gain = gain * freqresp(controller, coarse)
    with np.errstate(divide="ignore"):  # |L| = 0 somewhere (a zero on the axis) is no crossover
        found = crossovers(np.broadcast_to(gain, (plant.rows, coarse.size)), coarse)
    found = found[np.isfinite(found)]
    return (float(found.min()), float(found.max())) if found.size else (1.0, 1.0)


def crossover_grid(
    plant: Rational,
    controller: TF | None,
    *,
    decades: float,
    points: int,
    include: tuple[float, ...] = (),
    dc_factor: float | None = None,
) -> np.ndarray:
    """The dense grid of the loops ``plant[i] * controller``: :func:`dense_grid` around their
    :func:`crossover_range`, with ``include`` (band edges) inserted, and, with ``dc_factor``,
    one far-low point ``dc_factor`` times the lowest standing in for the w -> 0 limit."""
    low, high = crossover_range(plant, controller)
    w = dense_grid(low, high, decades=decades, points=points, include=include)
    return w if dc_factor is None else np.concatenate([[w[0] * dc_factor], w])
