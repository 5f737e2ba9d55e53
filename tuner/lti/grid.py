"""Frequency grids: log-spaced, and the dense grid that spans a family's crossovers."""

from __future__ import annotations

import numpy as np

from tuner import settings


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
