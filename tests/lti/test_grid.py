"""Tests of tuner.freq.grid: log grids, gain crossovers and the dense verification grid.

Reference values are hand-derived or computed here with python-control and a bisection on |L|.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from scipy.optimize import brentq

from tuner import settings
from tuner.lti.grid import crossovers, dense_grid, log_grid


def _bisect_crossover(system: ct.TransferFunction, low: float, high: float) -> float:
    """The frequency in [low, high] where |system(jw)| = 1, by bisection on log|L| over log w."""
    root = brentq(
        lambda x: np.log(np.abs(system(1j * np.exp(x)))), np.log(low), np.log(high), xtol=1e-14
    )
    return float(np.exp(root))


@pytest.mark.parametrize(
    ("low", "high", "points"),
    [(1e-3, 1e3, 2), (0.3, 20.0, 50), (0.0123, 95817.6, 551), (2.5, 3.3, 4000)],
)
def test_log_grid_endpoints_count_and_spacing(low, high, points):
    w = log_grid(low, high, points)
    # Both ends are the given numbers exactly (a band edge at `low` must stay inside the band).
    assert w[0] == low
    assert w[-1] == high
    assert w.shape == (points,)
    steps = np.diff(np.log(w))
    assert np.all(steps > 0)
    np.testing.assert_allclose(steps, math.log(high / low) / (points - 1), rtol=1e-9)


@pytest.mark.parametrize(
    ("low", "high", "points"),
    [
        (0.0, 1.0, 10),
        (-1.0, 1.0, 10),
        (2.0, 1.0, 10),
        (1.0, 1.0, 10),
        (1.0, 10.0, 1),
        (1.0, 10.0, 0),
        (math.nan, 10.0, 10),
        (1.0, math.inf, 10),
    ],
)
def test_log_grid_rejects_bad_arguments(low, high, points):
    with pytest.raises(ValueError, match="low < high"):
        log_grid(low, high, points)


def test_crossovers_match_bisection_on_random_loops():
    # L = K/(s (T s + 1)) has |L| strictly decreasing in w, so one crossover, found by bisection.
    rng = np.random.default_rng(11)
    w = log_grid(1e-3, 1e4, 2000)
    systems = [
        ct.tf([10 ** rng.uniform(-1, 2)], [10 ** rng.uniform(-2, 0), 1, 0]) for _ in range(25)
    ]
    loop_gain = np.array([system(1j * w) for system in systems])
    expected = [_bisect_crossover(system, 1e-3, 1e4) for system in systems]
    # Log-linear interpolation between points 0.0035 decades apart: measured error about 2e-6.
    np.testing.assert_allclose(crossovers(loop_gain, w), expected, rtol=1e-5)


def test_crossovers_take_the_highest_falling_crossing():
    # |L| of 2/s (s/5 + 1)^2/(s/50 + 1)^2 falls through 1 near w = 2, rises again past w = 5 and
    # falls for the last time near w = 200 (high-frequency asymptote 200/w).
    system = ct.tf([2 / 25, 4 / 5, 2], [1 / 2500, 2 / 50, 1, 0])
    w = log_grid(1e-2, 1e4, 3000)
    values = np.abs(system(1j * w))
    falls = np.flatnonzero((values[:-1] >= 1) & (values[1:] < 1))
    assert falls.size == 2  # the premise: two falling crossings on this grid
    expected = _bisect_crossover(system, 50.0, 1e4)
    wc = crossovers(system(1j * w)[None, :], w)
    assert wc.shape == (1,)
    assert wc[0] == pytest.approx(expected, rel=1e-5)


def test_crossovers_are_nan_for_rows_that_never_fall_through_one():
    w = log_grid(1e-2, 1e2, 200)
    rows = np.array(
        [
            np.full(w.size, 0.5),  # always below 1
            np.full(w.size, 3.0 + 0j),  # always above 1
            1j * w,  # L = s: rises through 1 but never falls
            1.0 / (1j * w),  # L = 1/s: falls through 1 at w = 1
        ]
    )
    wc = crossovers(rows, w)
    assert np.all(np.isnan(wc[:3]))
    assert wc[3] == pytest.approx(1.0, rel=1e-9)  # |1/(jw)| is exactly log-linear in w


def test_dense_grid_spans_decades_around_the_crossovers():
    w = dense_grid(0.5, 20.0)
    # Defaults: settings.VERIFY_DECADES_AROUND_CROSSOVER (3) decades each side, VERIFY_FREQ_POINTS.
    decades = settings.VERIFY_DECADES_AROUND_CROSSOVER
    assert w[0] == pytest.approx(0.5 / 10**decades, rel=1e-12)
    assert w[-1] == pytest.approx(20.0 * 10**decades, rel=1e-12)
    assert w.size == settings.VERIFY_FREQ_POINTS >= 2000
    # The contract: at least four decades around the crossover band, i.e. two on each side.
    assert math.log10(0.5 / w[0]) >= 2 and math.log10(w[-1] / 20.0) >= 2
    assert np.all(np.diff(w) > 0)


def test_dense_grid_options():
    w = dense_grid(1.0, 1.0, decades=2.0, points=101)
    np.testing.assert_allclose(w, np.logspace(-2, 2, 101), rtol=1e-12)


def test_dense_grid_inserts_band_edges_exactly_and_widens_to_them():
    edges = (0.0, 3.0, 20.0, 0.1234567, math.inf, 7e-6, 5e6)
    w = dense_grid(0.5, 20.0, points=500, include=edges)
    for edge in (3.0, 20.0, 0.1234567, 7e-6, 5e6):
        assert edge in w  # exact membership, not approximate
    # Zero and infinity are not frequencies of a log grid; the grid widens a decade past the edges.
    assert np.all(np.isfinite(w)) and w[0] > 0
    assert w[0] == pytest.approx(7e-7, rel=1e-12)
    assert w[-1] == pytest.approx(5e7, rel=1e-12)
    assert np.all(np.diff(w) > 0)
    assert w.size == 500 + 5  # no edge falls on a point of the 500-point log grid
