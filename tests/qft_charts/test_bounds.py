"""Tests of tuner.freq.bounds: QFT bounds on the nominal loop.

References:

- brute force: every spec evaluated directly with complex arithmetic for every template point
  (``C = L0/P0``, ``L_i = P_i C`` and the closed-loop function itself, never the quadratic
  coefficients) on a fine magnitude x phase grid;
- the M-circle (Ogata, *Modern Control Engineering*, 5th ed., sec. 7-6; D'Azzo & Houpis):
  ``|L/(1+L)| = M`` is the circle of centre ``-M^2/(M^2-1)`` and radius ``M/(M^2-1)`` in the
  L-plane, and for M = 1 the vertical line ``Re L = -1/2``;
- the sensitivity circle: ``|1/(1+L)| = W`` is the circle of centre -1 and radius 1/W.

Where a circle of centre c (real) and radius r meets the ray ``L = m e^{j phi}``,
``m^2 - 2 m c cos(phi) + c^2 - r^2 = 0``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tuner.errors import SpecError
from tuner.lti.response import freqresp
from tuner.qft_charts.bounds import (
    Bound,
    bounds,
    forbidden_interval,
    intersect,
    phase_grid,
)
from tuner.qft_charts.templates import templates
from tuner.qft_charts.tracking import tracking_bound
from tuner.spec import problem
from tuner.spec.specs import magnitude

MANIPULATOR = Path(__file__).resolve().parents[2] / "problems" / "manipulator.toml"
#: Brute-force grid: magnitudes of the nominal loop (dB) and a coarser phase grid (degrees).
MAGS = np.arange(-40.0, 50.0 + 1e-9, 0.1)
STEP = 0.1
PHASES = np.arange(-360.0, 0.0 + 1e-9, 2.5)
#: Small templates keep the brute force fast; the bounds are checked on the same templates.
SMALL = {"grid_points": 4, "edge_points": 6}


def _loop(plant: str, parameters: dict, qft: dict, nominal: dict | None = None):
    table = {"plant": plant, "parameters": parameters, "qft": qft}
    if nominal:
        table["nominal"] = nominal
    return problem.from_dict({"name": "t", "loops": {"a": table}}).loop("a")


@pytest.fixture(scope="module")
def joint1():
    return problem.load(MANIPULATOR).loop("joint1")


def _closed_loop(kind: str, t, k: int, mags: np.ndarray, phase: np.ndarray):
    """``|X_i|`` on the (magnitude x phase) grid, ``(M, F)``, for each template point i in turn
    (one point at a time keeps the arrays small)."""
    l0 = 10.0 ** (mags[:, None] / 20.0) * np.exp(1j * np.radians(phase))[None, :]
    c = l0 / t.nominal[k]
    for p in t.values[:, k]:
        loop = p * c
        numerator = {"stability": loop, "sensitivity": 1.0, "input_disturbance": p}
        yield np.abs(numerator.get(kind, c) / (1 + loop))


def _brute_magnitude(kind, limit, t, k, mags=MAGS, phase=PHASES):
    """Forbidden grid points (some template point violates ``|X_i| <= limit``), ``(M, F)``."""
    forbidden = np.zeros((mags.size, phase.size), dtype=bool)
    for value in _closed_loop(kind, t, k, mags, phase):
        forbidden |= value > limit
    return forbidden


def _brute_tracking(delta, t, k, mags=MAGS, phase=PHASES):
    """``(forbidden, excess)``: the spread of 20 log |T_i| over the template against delta,
    ``(M, F)``."""
    high = np.full((mags.size, phase.size), -np.inf)
    low = np.full((mags.size, phase.size), np.inf)
    for value in _closed_loop("stability", t, k, mags, phase):
        level = 20 * np.log10(value)
        high, low = np.maximum(high, level), np.minimum(low, level)
    excess = high - low - delta
    return excess > 0, excess


def _check_against_brute_force(bound: Bound, forbidden: np.ndarray, *, tol: float = 2e-4):
    """The bound is safe (never allows a brute-force-forbidden point) and tight: at every phase
    its edges lie within one grid step outside the brute-force hull of the forbidden points (so
    it forbids exactly that hull: allowed gaps inside it are the documented conservatism).

    ``tol`` covers rounding and, for tracking, the refinement's resolution (1e-4 dB).
    """
    inside = (MAGS[:, None] > bound.lower[None, :] - tol) & (
        MAGS[:, None] < bound.upper[None, :] + tol
    )
    assert not np.any(forbidden & ~inside), "the bound allows a forbidden point"
    rows = forbidden.any(axis=0)
    # Phases where the grid finds nothing: any forbidden piece must fit between grid points.
    width = bound.upper[~rows] - bound.lower[~rows]
    assert np.all(np.isnan(width) | (width <= STEP + tol)), "the bound forbids too much"
    masked = np.where(forbidden, MAGS[:, None], np.nan)
    low, high = np.nanmin(masked[:, rows], axis=0), np.nanmax(masked[:, rows], axis=0)
    lo, hi = bound.lower[rows], bound.upper[rows]
    at_bottom, at_top = low == MAGS[0], high == MAGS[-1]
    assert np.all(lo[at_bottom] <= MAGS[0]) and np.all(hi[at_top] >= MAGS[-1])
    # The true edge lies within one step outside the outermost forbidden grid point.
    assert np.all(
        (lo[~at_bottom] >= low[~at_bottom] - STEP - tol) & (lo[~at_bottom] <= low[~at_bottom] + tol)
    )
    assert np.all(
        (hi[~at_top] <= high[~at_top] + STEP + tol) & (hi[~at_top] >= high[~at_top] - tol)
    )


# --- textbook circles on a single-point template ---------------------------------------------


def _fixed_loop(qft: dict):
    return _loop("1/(s*(s + 1))", {}, qft)


def _ray_circle(centre: float, radius: float, phase: np.ndarray):
    """Magnitudes (dB) where the ray at ``phase`` meets the circle, NaN where it misses."""
    b = centre * np.cos(np.radians(phase))
    disc = b**2 - centre**2 + radius**2
    with np.errstate(invalid="ignore", divide="ignore"):
        near, far = b - np.sqrt(disc), b + np.sqrt(disc)
        return 20 * np.log10(near), 20 * np.log10(far)


def test_single_point_stability_bound_is_the_m_circle():
    M = 1.3
    loop = _fixed_loop({"stability": M})
    t = templates(loop.plant, [1.0])
    assert len(t.samples) == 1
    (bound,) = bounds(loop, t)[1.0]
    assert bound.kind == "stability" and bound.w == 1.0
    centre, radius = -(M**2) / (M**2 - 1), M / (M**2 - 1)
    i = np.flatnonzero(bound.phase == -180.0)[0]
    # On the negative real axis the circle spans |centre| - radius to |centre| + radius.
    assert bound.lower[i] == pytest.approx(20 * math.log10(abs(centre) - radius), abs=1e-12)
    assert bound.upper[i] == pytest.approx(20 * math.log10(abs(centre) + radius), abs=1e-12)
    assert bound.lower[i] == pytest.approx(20 * math.log10(M / (M + 1)), abs=1e-12)
    near, far = _ray_circle(centre, radius, bound.phase)
    hit = np.isfinite(near) & (near > -np.inf)
    np.testing.assert_allclose(bound.lower[hit], near[hit], atol=1e-9)
    np.testing.assert_allclose(bound.upper[hit], far[hit], atol=1e-9)
    assert np.all(np.isnan(bound.lower[~hit]) & np.isnan(bound.upper[~hit]))
    # The circle lies left of Re L = -1/2: it subtends phases within acos(...) of -180.
    half_width = math.degrees(math.asin(radius / abs(centre)))
    assert np.array_equal(hit, np.abs(bound.phase + 180.0) < half_width)


def test_m_equal_to_one_is_the_line_re_l_minus_half():
    loop = _fixed_loop({"stability": 1.0})
    (bound,) = bounds(loop, templates(loop.plant, [2.0]))[2.0]
    cos = np.cos(np.radians(bound.phase))
    left = cos < -1e-12
    np.testing.assert_allclose(bound.lower[left], 20 * np.log10(-0.5 / cos[left]), atol=1e-9)
    assert np.all(np.isposinf(bound.upper[left]))
    assert np.all(np.isnan(bound.lower[cos > 1e-12]))


@pytest.mark.parametrize("W", [2.0, 0.5])
def test_single_point_sensitivity_bound_is_the_circle_around_minus_one(W):
    loop = _fixed_loop({"sensitivity": W})
    (bound,) = bounds(loop, templates(loop.plant, [1.0]))[1.0]
    near, far = _ray_circle(-1.0, 1.0 / W, bound.phase)
    if W > 1:  # the circle excludes the origin: a closed forbidden region around -180
        hit = np.isfinite(near)
        np.testing.assert_allclose(bound.lower[hit], near[hit], atol=1e-9)
        np.testing.assert_allclose(bound.upper[hit], far[hit], atol=1e-9)
        assert np.all(np.isnan(bound.upper[~hit]))
    else:  # it contains the origin: every phase has a "must be above" bound
        assert np.all(np.isneginf(bound.lower))
        np.testing.assert_allclose(bound.upper, far, atol=1e-9)


# --- brute force on the manipulator and hand-made families ---------------------------------


@pytest.mark.parametrize("w", [0.5, 3.0, 10.0, 40.0])
def test_joint1_stability_bound_matches_brute_force(joint1, w):
    t = templates(joint1.plant, [w], **SMALL)
    bound = bounds(joint1, t, phases=PHASES)[w][0]
    assert bound.kind == "stability"
    _check_against_brute_force(bound, _brute_magnitude("stability", 1.3, t, 0))


JOINT1_ALL_KINDS = {
    "stability": 1.2,
    "sensitivity": "2*s/(s + 1)",  # < 1 below 0.58 rad/s (must be above), > 1 above
    "input_disturbance": "0.05",  # |P| > 0.05 at low frequency (must be above), < at high
    "control_effort": {"bound": "2", "from": 0.1},  # a < 0 at high frequency (must be below)
}


@pytest.mark.parametrize("w", [0.3, 3.0, 30.0])
def test_every_magnitude_kind_matches_brute_force_on_joint1(joint1, w):
    loop = _loop(
        joint1.plant.expression.text,
        {"K": [0.825, 0.975], "T": [0.05, 0.4]},
        JOINT1_ALL_KINDS,
        {"K": 0.825, "T": 0.05},
    )
    t = templates(loop.plant, [w], **SMALL)
    found = bounds(loop, t, phases=PHASES)[w]
    assert [b.kind for b in found] == list(JOINT1_ALL_KINDS)
    for bound, spec in zip(found, loop.qft.magnitudes, strict=True):
        limit = spec.limit([w])[0]
        _check_against_brute_force(bound, _brute_magnitude(bound.kind, limit, t, 0))
    kinds = {b.kind: b for b in found}
    if w == 0.3:
        assert np.all(np.isneginf(kinds["sensitivity"].lower))
        assert np.all(np.isneginf(kinds["input_disturbance"].lower))
    if w == 30.0:
        assert np.all(np.isposinf(kinds["control_effort"].upper))


@pytest.mark.parametrize("w", [0.2, 1.5, 6.0])
def test_a_dead_time_family_matches_brute_force(w):
    loop = _loop(
        "k*exp(-d*s)/(s + a)",
        {"k": [1.0, 3.0], "d": [0.05, 0.2], "a": [0.5, 2.0]},
        {
            "stability": 1.4,
            "sensitivity": "1.8",
            "input_disturbance": "(s + 1)/(s + 10)",
            "control_effort": "5",
        },
    )
    t = templates(loop.plant, [w], grid_points=2, edge_points=3)
    for bound, spec in zip(bounds(loop, t, phases=PHASES)[w], loop.qft.magnitudes, strict=True):
        limit = spec.limit([w])[0]
        _check_against_brute_force(bound, _brute_magnitude(bound.kind, limit, t, 0))


def _delta(loop, w: float) -> float:
    tracking = loop.qft.tracking
    return 20 * math.log10(magnitude(tracking.upper, [w])[0] / magnitude(tracking.lower, [w])[0])


@pytest.mark.parametrize("w", [0.5, 2.0, 6.0, 15.0])
def test_joint1_tracking_bound_matches_brute_force_spread(joint1, w):
    t = templates(joint1.plant, [w], **SMALL)
    found = {b.kind: b for b in bounds(joint1, t, phases=PHASES)[w]}
    forbidden, _ = _brute_tracking(_delta(joint1, w), t, 0)
    _check_against_brute_force(found["tracking"], forbidden)


def test_tracking_bound_of_a_hand_made_family_matches_brute_force():
    loop = _loop(
        "k/(s^2 + 2*z*s + 1)",
        {"k": [1.0, 2.5], "z": [0.2, 0.8]},
        {"tracking": {"lower": "0.7/(s/2 + 1)^2", "upper": "1.1/(s/5 + 1)", "up_to": 10}},
    )
    for w in (0.3, 1.0, 4.0):
        t = templates(loop.plant, [w], **SMALL)
        (bound,) = bounds(loop, t, phases=PHASES)[w]
        forbidden, _ = _brute_tracking(_delta(loop, w), t, 0)
        _check_against_brute_force(bound, forbidden)


def test_tracking_must_be_above_when_the_template_is_taller_than_delta():
    # |g| spans 20 dB at every frequency; delta = 6 dB: every small magnitude is forbidden.
    g = np.array([1.0, 10.0, 3.0 * np.exp(0.3j)])
    lower, upper = tracking_bound(g, 6.0, PHASES)
    assert np.all(np.isneginf(lower)) and np.all(np.isfinite(upper))
    # The upper edge lies on the allowed side of spread = delta, within the resolution (brute
    # force along the edge; the spread's slope there is below 10 dB/dB).
    m = 10 ** (upper / 20) * np.exp(1j * np.radians(PHASES))
    level = 20 * np.log10(np.abs(g[:, None] * m / (1 + g[:, None] * m)))
    spread = level.max(axis=0) - level.min(axis=0)
    assert np.all((spread <= 6.0) & (spread >= 6.0 - 1e-3))


def test_tracking_with_a_negative_delta_forbids_everything():
    lower, upper = tracking_bound(np.array([1.0, 1.1]), -1.0, PHASES)
    assert np.all(np.isneginf(lower)) and np.all(np.isposinf(upper))


def test_single_point_tracking_forbids_only_the_critical_point():
    # One plant has no spread; only L0 = -1 (0 dB at -180 deg), where T is singular, is refused.
    lower, upper = tracking_bound(np.array([1.0]), 0.5, PHASES)
    critical = PHASES == -180.0
    assert np.all(np.isnan(lower[~critical])) and np.all(np.isnan(upper[~critical]))
    assert -1e-2 < lower[critical][0] < 0.0 < upper[critical][0] < 1e-2


# --- bands, composites, allows --------------------------------------------------------------


def test_bounds_respect_every_band(joint1):
    loop = _loop(
        joint1.plant.expression.text,
        {"K": [0.825, 0.975], "T": [0.05, 0.4]},
        {
            "stability": 1.3,
            "sensitivity": {"bound": "3", "from": 1, "up_to": 5},
            "tracking": {
                "lower": "200/((s+4)*(s+5)*(s+20))",
                "upper": "3.2*(s+20)/(s^2+8*s+64)",
                "up_to": 20,
            },
        },
    )
    w = [0.5, 1.0, 5.0, 20.0, 30.0]
    found = bounds(loop, templates(loop.plant, w, grid_points=2, edge_points=2))
    kinds = {k: [b.kind for b in v] for k, v in found.items()}
    assert kinds == {
        0.5: ["stability", "tracking"],
        1.0: ["stability", "sensitivity", "tracking"],
        5.0: ["stability", "sensitivity", "tracking"],
        20.0: ["stability", "tracking"],
        30.0: ["stability"],
    }
    assert all(np.array_equal(b.phase, phase_grid()) for v in found.values() for b in v)


def test_default_phase_grid_covers_minus_360_to_0_in_one_degree_steps():
    phase = phase_grid()
    assert phase[0] == -360.0 and phase[-1] == 0.0
    assert np.max(np.diff(phase)) <= 1.0 + 1e-12
    assert phase_grid(0.3).size == 1201
    with pytest.raises(SpecError):
        phase_grid(0.0)


def test_intersect_is_the_hull_of_the_forbidden_intervals():
    phase = np.array([-270.0, -180.0, -90.0])
    a = Bound("stability", 1.0, phase, [np.nan, -3.0, 1.0], [np.nan, 4.0, 2.0])
    b = Bound("tracking", 1.0, phase, [-np.inf, 0.0, np.nan], [-10.0, 6.0, np.nan])
    c = intersect([a, b])
    assert c.kind == "composite" and c.w == 1.0
    np.testing.assert_array_equal(c.lower, [-np.inf, -3.0, 1.0])
    np.testing.assert_array_equal(c.upper, [-10.0, 6.0, 2.0])
    mags = np.linspace(-20, 20, 81)[:, None]
    assert not np.any(c.allows(mags, phase) & ~(a.allows(mags, phase) & b.allows(mags, phase)))
    with pytest.raises(SpecError, match="no bounds"):
        intersect([])
    with pytest.raises(SpecError, match="different frequencies"):
        intersect([a, Bound("stability", 2.0, phase, a.lower, a.upper)])


def test_joint1_composite_is_exactly_the_union_where_the_pieces_overlap(joint1):
    t = templates(joint1.plant, [2.0], **SMALL)
    found = bounds(joint1, t, phases=PHASES)[2.0]
    composite = intersect(found)
    mags = MAGS[:, None]
    each = np.all([b.allows(mags, PHASES) for b in found], axis=0)
    assert np.array_equal(composite.allows(mags, PHASES), each)


def test_allows_wraps_the_phase_and_is_conservative_between_grid_phases():
    phase = np.array([-360.0, -270.0, -180.0, -90.0, 0.0])
    bound = Bound(
        "x", 1.0, phase, [np.nan, np.nan, -3.0, np.nan, np.nan], [np.nan] * 2 + [3.0] + [np.nan] * 2
    )
    assert not bound.allows(0.0, -180.0)
    assert bound.allows(-3.0, -180.0) and bound.allows(3.0, -180.0)  # the edges are allowed
    for shift in (-720.0, -360.0, 360.0, 1080.0):
        assert not bound.allows(0.0, -180.0 + shift)
    assert not bound.allows(0.0, -200.0)  # between -270 (allowed) and -180 (forbidden)
    assert bound.allows(0.0, -90.0) and bound.allows(0.0, 0.0) and bound.allows(0.0, 45.0)
    grid = bound.allows(np.array([[0.0], [10.0]]), np.array([-180.0, -135.0, -100.0]))
    # -100 lies between -180 (forbidden at 0 dB) and -90: conservative, refused.
    np.testing.assert_array_equal(grid, [[False, False, False], [True, True, True]])


def test_bound_rejects_inconsistent_arrays():
    with pytest.raises(SpecError, match="one length"):
        Bound("x", 1.0, [0.0, 1.0], [0.0], [1.0, 2.0])
    with pytest.raises(SpecError, match="increasing"):
        Bound("x", 1.0, [1.0, 0.0], [0.0, 0.0], [1.0, 1.0])


def test_templates_of_another_plant_are_rejected(joint1):
    other = _loop("k/(s + 1)", {"k": [1.0, 2.0]}, {"stability": 1.3})
    with pytest.raises(SpecError, match="do not belong"):
        bounds(joint1, templates(other.plant, [1.0]))


# --- the quadratic inequality ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("abc", "expected"),
    [
        ((1.0, -3.0, 2.0), (1.0, 2.0)),  # a > 0, roots 1 and 2
        ((1.0, 3.0, 2.0), (np.nan, np.nan)),  # a > 0, both roots negative
        ((1.0, 1.0, -2.0), (0.0, 1.0)),  # a > 0, roots -2 and 1: must be above 1
        ((1.0, 0.0, 1.0), (np.nan, np.nan)),  # no real root
        ((-1.0, 1.0, 2.0), (2.0, np.inf)),  # a < 0, roots -1 and 2: must be below 2
        ((-1.0, 0.0, -1.0), (0.0, np.inf)),  # a < 0, no real root: all forbidden
        ((-1.0, 3.0, -2.0), (0.0, np.inf)),  # a < 0, roots 1 and 2: hull of two pieces
        ((0.0, -2.0, 1.0), (0.5, np.inf)),  # linear, falls through 0 at 1/2
        ((0.0, 2.0, -1.0), (0.0, 0.5)),  # linear, rises through 0 at 1/2
        ((0.0, 2.0, 1.0), (np.nan, np.nan)),
        ((0.0, 0.0, -1.0), (0.0, np.inf)),
        ((0.0, 0.0, 1.0), (np.nan, np.nan)),
    ],
)
def test_forbidden_interval_cases(abc, expected):
    low, high = forbidden_interval(*abc)
    np.testing.assert_allclose([low, high], expected, rtol=1e-14)


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-10, 10, allow_subnormal=False),
    st.floats(-10, 10, allow_subnormal=False),
    st.floats(-10, 10, allow_subnormal=False),
)
def test_forbidden_interval_contains_every_sampled_violation(a, b, c):
    # Hypothesis draws tiny coefficients too (1e-170): the scaling keeps b^2 - 4ac alive.
    m = np.concatenate([np.logspace(-6, 6, 2001), [1.0]])
    violated = a * m**2 + b * m + c < 0
    low, high = forbidden_interval(a, b, c)
    if not violated.any():
        return
    scale = 1e-9 * np.maximum(1.0, m)
    assert np.all((m[violated] >= low - scale[violated]) & (m[violated] <= high + scale[violated]))


def test_forbidden_interval_survives_tiny_coefficients():
    # Found by hypothesis: unscaled, b^2 - 4ac underflows to 0 and the interval is lost.
    a, c = 8.749558681491413e-172, -1.7840571340054452e-155
    low, high = forbidden_interval(a, 0.0, c)
    assert low == 0.0 and high == pytest.approx(math.sqrt(-c / a), rel=1e-12)


def test_the_paper_design_passes_every_bound_of_joint1(joint1):
    # Its certificate (README): |T| <= 1.3 met with 0.83 dB to spare over the whole box.
    w = np.logspace(-1, 2, 12)
    t = templates(joint1.plant, w)
    controller = joint1.reference("paper_qft").controller
    l0 = t.nominal * freqresp(controller, w)[0]
    for k, found in enumerate(bounds(joint1, t).values()):
        for bound in found:
            assert bound.allows(20 * np.log10(abs(l0[k])), np.degrees(np.angle(l0[k]))), bound.kind


def test_random_pid_loops_are_refused_exactly_when_a_template_point_violates(joint1):
    # Stability bound of joint 1 against direct evaluation of |T_i| for 300 seeded PID gains.
    w = np.array([0.5, 2.0, 6.0, 20.0])
    t = templates(joint1.plant, w, **SMALL)
    found = bounds(joint1, t)
    rng = np.random.default_rng(3)
    gains = np.exp(rng.uniform(np.log([1.0, 0.1, 0.05]), np.log([200.0, 50.0, 20.0]), (300, 3)))
    jw = 1j * w
    c = gains[:, :1] + gains[:, 1:2] / jw + gains[:, 2:] * jw  # (300, K)
    loops = t.values[None, :, :] * c[:, None, :]
    violated = np.any(np.abs(loops / (1 + loops)) > 1.3, axis=1)  # (300, K)
    l0 = t.nominal[None, :] * c
    allowed = np.column_stack(
        [
            found[float(x)][0].allows(
                20 * np.log10(np.abs(l0[:, k])), np.degrees(np.angle(l0[:, k]))
            )
            for k, x in enumerate(w)
        ]
    )
    assert not np.any(violated & allowed)  # safe: never allows a violating loop
    assert np.mean(violated == ~allowed) > 0.98  # and tight: hull gaps and phase cells are rare
    assert violated.any() and (~violated).any()
