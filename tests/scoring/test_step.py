"""Tests of tuner.evaluate: exact step responses and their indices, against closed forms,
fine-grid brute force and python-control."""

from __future__ import annotations

import math
import warnings

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tuner.errors import SpecError
from tuner.scoring import StepIndices, step_indices, step_responses


def _row(*coefficients: float) -> np.ndarray:
    return np.array([coefficients], dtype=float)


def _sum_of_exponentials(poles: list[float], residues: list[float]) -> tuple[np.ndarray, ...]:
    """den, num with step response e(t) = sum_i r_i exp(p_i t), i.e. E(s)/s = sum r_i/(s - p_i)."""
    den = np.real(np.poly(poles))
    num = sum(r * np.poly(np.delete(poles, i)) for i, r in enumerate(residues))
    return den[None], np.append(num, 0.0)[None]  # times s


def _indices(den: np.ndarray, num: np.ndarray, horizon: float, **kwargs: object) -> StepIndices:
    """Indices with the same transfer function as error, output and effort."""
    return step_indices(den, num, num, num, horizon, **kwargs)


# --- Closed forms --------------------------------------------------------------------------------


@pytest.mark.parametrize("a", [1e-3, 1.0, 1e3])
@pytest.mark.parametrize("points", [2, 17, 1000, 2001])
def test_first_order_error_integrals(a: float, points: int) -> None:
    # E(s) = s/(s + a): a unit step gives e(t) = exp(-a t). Hand-derived integrals over [0, h]:
    # ISE = (1 - e^{-2ah})/(2a), IAE = (1 - e^{-ah})/a, ITAE = (1 - e^{-ah}(1 + ah))/a^2.
    # points - 1 = 1, 16, 999, 2000 covers single, power-of-two and odd step counts.
    h = 2.5 / a
    r = _indices(_row(1, a), _row(1, 0), h, points=points)
    q = math.exp(-a * h)
    np.testing.assert_allclose(r.ise, (1 - q * q) / (2 * a), rtol=1e-9)
    np.testing.assert_allclose(r.iae, (1 - q) / a, rtol=1e-9)
    np.testing.assert_allclose(r.itae, (1 - q * (1 + a * h)) / a**2, rtol=1e-9)


@pytest.mark.parametrize(
    ("poles", "residues", "horizon"),
    [
        ([-1e-3, -1.0, -1e3], [1.0, 2.0, 3.0], 5000.0),
        ([-1e-3, -1e3], [1.0, 1.0], 3000.0),
        ([-1e-3, -1e-2, -1e-1, -1.0, -10.0, -100.0, -1e3], [1.0] * 7, 5000.0),
        ([-1e3, -2e3, -3e3], [1.0, 0.5, 0.25], 0.01),
        ([-1e-3, -2e-3], [1.0, 0.5], 4000.0),
    ],
)
def test_stiff_sums_of_exponentials(
    poles: list[float], residues: list[float], horizon: float
) -> None:
    # e(t) = sum r_i exp(p_i t) with r_i > 0 never changes sign. Hand-derived:
    # ISE = sum_ij r_i r_j (e^{(p_i+p_j)h} - 1)/(p_i+p_j), IAE = sum r_i (e^{p_i h} - 1)/p_i,
    # ITAE = sum r_i (e^{p_i h}(p_i h - 1) + 1)/p_i^2. Poles span 1e-3..1e3 rad/s (scaling test).
    den, num = _sum_of_exponentials(poles, residues)
    r = _indices(den, num, horizon)
    p, res = np.array(poles), np.array(residues)
    pp = p[:, None] + p[None, :]
    ise = np.sum(np.outer(res, res) * np.expm1(pp * horizon) / pp)
    iae = np.sum(res * np.expm1(p * horizon) / p)
    itae = np.sum(res * (np.exp(p * horizon) * (p * horizon - 1) + 1) / p**2)
    np.testing.assert_allclose(r.ise, ise, rtol=1e-8)
    np.testing.assert_allclose(r.iae, iae, rtol=1e-8)
    np.testing.assert_allclose(r.itae, itae, rtol=1e-8)
    t = np.linspace(0, horizon, 9)
    exact = res @ np.exp(p[:, None] * t)
    np.testing.assert_allclose(step_responses(den, [num], t)[0, 0], exact, rtol=1e-8)


def _underdamped(zeta: float, omega: float) -> tuple[complex, complex]:
    """e(t) = 1 - y(t) for y = w^2/(s^2 + 2 zeta w s + w^2), written as Re(c exp(lam t)).

    Hand-derived: e = exp(-zeta w t) (cos wd t + zeta/sqrt(1-zeta^2) sin wd t), wd the damped
    frequency, so lam = -zeta w + i wd and c = 1 - i zeta/sqrt(1-zeta^2).
    """
    root = math.sqrt(1 - zeta**2)
    return complex(1, -zeta / root), complex(-zeta * omega, omega * root)


def _underdamped_abs_integrals(zeta: float, omega: float, h: float) -> tuple[float, float]:
    """IAE and ITAE of the underdamped error on [0, h] by exact antiderivatives between zeros.

    e = |c| exp(Re(lam) t) cos(Im(lam) t + arg c) vanishes at Im(lam) t + arg c = pi/2 + j pi;
    antiderivatives Re(c e^{lam t}/lam) of e and Re(c e^{lam t}(lam t - 1)/lam^2) of t e.
    """
    c, lam = _underdamped(zeta, omega)
    zeros = (np.pi / 2 + np.pi * np.arange(100) - np.angle(c)) / lam.imag
    edges = np.concatenate([[0.0], zeros[zeros < h], [h]])
    first = (c * np.exp(lam * edges) / lam).real
    moment = (c * np.exp(lam * edges) * (lam * edges - 1) / lam**2).real
    return float(np.abs(np.diff(first)).sum()), float(np.abs(np.diff(moment)).sum())


@pytest.mark.parametrize(("zeta", "omega", "horizon"), [(0.2, 1.0, 25.0), (0.5, 30.0, 1.0)])
def test_second_order_underdamped(zeta: float, omega: float, horizon: float) -> None:
    den = _row(1, 2 * zeta * omega, omega**2)
    num_output = _row(omega**2)
    num_error = den - np.pad(num_output, ((0, 0), (2, 0)))  # E = 1 - Y
    r = step_indices(den, num_error, num_output, num_output, horizon)

    iae, itae = _underdamped_abs_integrals(zeta, omega, horizon)
    np.testing.assert_allclose(r.iae, iae, rtol=1e-6)
    np.testing.assert_allclose(r.itae, itae, rtol=1e-6)
    # Textbook percent overshoot of the standard second-order system (e.g. Ogata, Modern Control
    # Engineering, ch. 5, second-order systems: M_p = exp(-pi zeta / sqrt(1 - zeta^2))).
    overshoot = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    np.testing.assert_allclose(r.overshoot, overshoot, rtol=1e-4)
    np.testing.assert_allclose(r.peak_effort, 1 + overshoot / 100, rtol=1e-6)
    np.testing.assert_allclose(r.final_value, 1.0)

    # Brute force on a 1e6-point grid of the closed-form response: last time outside 2 %.
    c, lam = _underdamped(zeta, omega)
    t = np.linspace(0, horizon, 1_000_000)
    outside = np.abs((c * np.exp(lam * t)).real) > 0.02
    brute = t[np.nonzero(outside)[0][-1]]
    assert abs(r.settling_time[0] - brute) <= horizon / 2000


@pytest.mark.parametrize("band", [0.02, 0.05])
def test_first_order_settling_time(band: float) -> None:
    # y = 1 - exp(-a t) leaves the band for good at t = ln(1/band)/a (hand-derived). Linear
    # interpolation of exp(-a t) - band misplaces its zero by at most dt^2/8 * |f''|/|f'|
    # = a dt^2/8 (chord error of a convex function, hand-derived).
    a, h, points = 3.0, 4.0, 2001
    r = step_indices(_row(1, a), _row(1, 0), _row(a), _row(a), h, settling_band=band)
    dt = h / (points - 1)
    assert abs(r.settling_time[0] - math.log(1 / band) / a) <= a * dt**2 / 8
    assert r.overshoot[0] == 0.0


def test_settling_edge_cases() -> None:
    # Y = 1 (static): always inside the band -> 0. Y = 1/(s + 0.01) over 1 s: far from its final
    # value 100 at the horizon -> inf. Negative DC gain: overshoot measured downwards.
    den = np.array([[1.0, 1.0], [1.0, 0.01], [1.0, 1.0]])
    num_output = np.array([[1.0, 1.0], [0.0, 1.0], [0.0, -1.0]])
    r = step_indices(den, num_output, num_output, num_output, 1.0)
    assert r.settling_time[0] == 0.0
    assert r.settling_time[1] == np.inf
    np.testing.assert_allclose(r.final_value, [1.0, 100.0, -1.0])
    assert r.overshoot[2] == 0.0


def test_negative_final_value_overshoot_is_measured_downwards() -> None:
    # Y = -w^2/(s^2 + 2 zeta w s + w^2) mirrors the standard response: the same percent
    # overshoot, below y_final = -1 (textbook formula as in test_second_order_underdamped).
    zeta, omega = 0.3, 2.0
    den, num_output = _row(1, 2 * zeta * omega, omega**2), _row(-(omega**2))
    r = step_indices(den, den, num_output, num_output, 20.0)
    overshoot = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    np.testing.assert_allclose(r.overshoot, overshoot, rtol=1e-4)
    np.testing.assert_allclose(r.final_value, -1.0)


# --- Agreement with python-control ---------------------------------------------------------------


def _random_stable(rng: np.random.Generator, order: int) -> np.ndarray:
    """Monic denominator with real poles and complex pairs of magnitude 1e-2..1e2 rad/s."""
    poles: list[complex] = []
    while len(poles) < order:
        radius = 10 ** rng.uniform(-2, 2)
        if order - len(poles) >= 2 and rng.random() < 0.5:
            angle = rng.uniform(0.1, 1.4)  # from the negative real axis
            poles += [radius * -np.exp(1j * angle), radius * -np.exp(-1j * angle)]
        else:
            poles.append(-radius)
    return np.real(np.poly(poles))


def _spread_stable(rng: np.random.Generator, order: int) -> np.ndarray:
    """Monic denominator whose pole magnitudes spread over 1e-2..1e2 rad/s (log-spaced, jittered);
    neighbours merge at random into a complex pair at their geometric mean magnitude."""
    radii = 10 ** (np.linspace(-2, 2, order) if order > 1 else rng.uniform(-2, 2, 1))
    radii = radii * rng.uniform(0.8, 1.25, order)
    poles: list[complex] = []
    i = 0
    while i < order:
        if i + 1 < order and rng.random() < 0.5:
            radius, angle = math.sqrt(radii[i] * radii[i + 1]), rng.uniform(0.1, 1.4)
            poles += [radius * -np.exp(1j * angle), radius * -np.exp(-1j * angle)]
            i += 2
        else:
            poles.append(-radii[i])
            i += 1
    return np.real(np.poly(poles))


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5, 6])
def test_responses_match_python_control(order: int) -> None:
    rng = np.random.default_rng(1000 + order)
    den = _spread_stable(rng, order)
    nums = [rng.standard_normal(order + 1), rng.standard_normal(order)]
    # A horizon of a few slowest time constants, where the responses still move.
    slowest = np.abs(np.roots(den)).min()
    t = np.linspace(0, 5 / slowest, 400)
    ours = step_responses(den[None], [num[None] for num in nums], t)[0]
    for j, num in enumerate(nums):
        # Reference: python-control 0.10 step_response (exact discretisation, scipy expm).
        reference = np.asarray(control.step_response(control.tf(num, den), T=t).outputs)
        scale = np.abs(reference).max()
        np.testing.assert_allclose(ours[j], reference, rtol=1e-8, atol=1e-8 * scale)


def test_responses_at_zero_and_irregular_times() -> None:
    # Biproper (2s + 1)/(s + 1): y(0+) = 2 (the direct term), y(t) = 1 + exp(-t) (hand-derived).
    t = np.array([0.0, 0.0, 0.1, 0.15, 2.0, 7.5])
    y = step_responses(_row(1, 1), [_row(2, 1)], t)[0, 0]
    np.testing.assert_allclose(y, 1 + np.exp(-t), rtol=1e-13)


def test_pole_at_origin_response() -> None:
    # 1/(s (s + 1)): a zero constant term; the frequency scale must come from the other
    # coefficients. Step response t - 1 + exp(-t) (hand-derived partial fractions).
    t = np.linspace(0, 4, 9)
    y = step_responses(_row(1, 1, 0), [_row(1)], t)[0, 0]
    np.testing.assert_allclose(y, t - 1 + np.exp(-t), rtol=1e-12, atol=1e-15)


# --- Effort --------------------------------------------------------------------------------------


def test_improper_effort_is_infinite() -> None:
    den = np.array([[1.0, 2.0, 1.0], [1.0, 2.0, 1.0]])
    num = np.array([[1.0], [1.0]])
    # Row 0: (s^3 + 1)/(s + 1)^2 is improper. Row 1: zero leading extra, 1/(s + 1)^2 is proper.
    num_effort = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]])
    r = step_indices(den, num, num, num_effort, 10.0)
    assert r.peak_effort[0] == np.inf
    assert np.isfinite(r.peak_effort[1])
    np.testing.assert_allclose(r.peak_effort[1], 1 - 11 * math.exp(-10), rtol=1e-12)
    assert np.isfinite(r.ise).all()


def test_biproper_effort_includes_initial_jump() -> None:
    # U = (5s + 1)/(s + 1): u(t) = 1 + 4 exp(-t), largest at u(0+) = D = 5 (hand-derived).
    r = step_indices(_row(1, 1), _row(1, 0), _row(1), _row(5, 1), 3.0)
    assert r.peak_effort[0] == pytest.approx(5.0, rel=1e-14)


# --- Batching ------------------------------------------------------------------------------------


def _random_batch(seed: int, rows: int, order: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    den = np.array([_random_stable(rng, order) for _ in range(rows)])
    den *= rng.uniform(0.5, 2.0, (rows, 1))  # non-monic rows
    num_output = den[:, -1:] * rng.uniform(0.5, 1.5, (rows, 1))
    num_error = den - np.pad(num_output, ((0, 0), (order, 0)))
    num_effort = rng.standard_normal((rows, order + 2))
    num_effort[rng.random(rows) < 0.7, 0] = 0.0  # most rows proper, the others improper
    return den, num_error, num_output, num_effort


def _assert_same(a: StepIndices, b: StepIndices, rtol: float) -> None:
    for name in StepIndices.__dataclass_fields__:
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=rtol, err_msg=name)


def test_batched_equals_row_by_row() -> None:
    den, ne, ny, nu = _random_batch(5, 9, 4)
    batched = step_indices(den, ne, ny, nu, 50.0, points=301)
    for i in range(len(den)):
        row = step_indices(
            den[i : i + 1], ne[i : i + 1], ny[i : i + 1], nu[i : i + 1], 50.0, points=301
        )
        _assert_same(row, StepIndices(**{k: v[i : i + 1] for k, v in vars(batched).items()}), 1e-12)


@pytest.mark.parametrize("chunk", [1, 4, 7, 100])
def test_chunk_size_does_not_change_results(chunk: int) -> None:
    args = _random_batch(6, 11, 5)
    reference = step_indices(*args, 30.0, points=257)
    _assert_same(step_indices(*args, 30.0, points=257, chunk=chunk), reference, 1e-12)


def test_indices_match_fine_grid_brute_force() -> None:
    # Reference: the same indices by brute force on a 10x finer grid of exact samples
    # (step_responses, itself checked against python-control above), trapezoidal integrals.
    den, ne, ny, nu = _random_batch(7, 5, 5)
    nu[:, 0] = 0.0  # all efforts proper
    horizon, points = 40.0, 2001
    r = step_indices(den, ne, ny, nu, horizon, points=points)
    t = np.linspace(0, horizon, 10 * (points - 1) + 1)
    e, y, u = np.moveaxis(step_responses(den, [ne, ny, nu[:, 1:]], t), 1, 0)
    np.testing.assert_allclose(r.ise, np.trapezoid(e**2, t), rtol=1e-6)
    np.testing.assert_allclose(r.iae, np.trapezoid(np.abs(e), t), rtol=1e-6)
    np.testing.assert_allclose(r.itae, np.trapezoid(t * np.abs(e), t), rtol=1e-6)
    np.testing.assert_allclose(r.peak_effort, np.abs(u).max(axis=1), rtol=1e-6)
    final = r.final_value[:, None]
    overshoot = 100 * np.maximum(0, (y - final).max(axis=1)) / np.abs(r.final_value)
    np.testing.assert_allclose(r.overshoot, overshoot, rtol=1e-5, atol=1e-9)
    outside = np.abs(y - final) > 0.02 * np.abs(final)
    last = np.array([t[np.nonzero(row)[0][-1]] if row[-1] == 0 else np.inf for row in outside])
    np.testing.assert_allclose(r.settling_time, last, atol=horizon / (points - 1))


# --- Properties ----------------------------------------------------------------------------------


@st.composite
def _stable_loops(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, float]:
    magnitude = st.floats(-1.0, 1.0).map(lambda x: 10.0**x)
    real = draw(st.lists(magnitude, max_size=3))
    pairs = draw(st.lists(st.tuples(magnitude, st.floats(0.05, 1.5)), max_size=2))
    poles = [-r for r in real]
    for radius, angle in pairs:
        poles += [-radius * np.exp(1j * angle), -radius * np.exp(-1j * angle)]
    if not poles:
        poles = [-draw(magnitude)]
    coefficient = st.floats(-5.0, 5.0, allow_subnormal=False)
    num = draw(st.lists(coefficient, min_size=1, max_size=len(poles) + 1))
    horizon = draw(st.floats(0.5, 30.0))
    return np.real(np.poly(poles))[None], np.array([num]), horizon


@settings(max_examples=60, deadline=None)
@given(_stable_loops())
def test_error_integrals_are_consistent(loop: tuple[np.ndarray, np.ndarray, float]) -> None:
    den, num, horizon = loop
    r = _indices(den, num, horizon, points=257)
    for value in (r.ise, r.iae, r.itae):
        assert np.isfinite(value).all() and (value >= 0).all()
    # Cauchy-Schwarz: (int |e|)^2 <= h int e^2.
    assert r.iae[0] ** 2 <= horizon * r.ise[0] * (1 + 1e-9) + 1e-300


# --- Robustness and argument checks --------------------------------------------------------------


def test_unstable_loop_does_not_raise_or_warn() -> None:
    # Rows: poles +-1; a stable double pole; an unstable complex pair that overflows by t = 2000.
    den = np.array([[1.0, 0.0, -1.0], [1.0, 2.0, 1.0], [1.0, -3.0, 1e3]])
    num = np.array([[0.0, 1.0]] * 3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = step_indices(den, num, num, num, 2000.0)
        step_responses(den, [num], np.linspace(0, 2000, 5))
    assert np.isfinite(r.ise[1])
    assert r.settling_time[0] == np.inf
    assert r.settling_time[2] == np.inf


def test_empty_batch() -> None:
    r = step_indices(np.empty((0, 3)), np.empty((0, 1)), np.empty((0, 1)), np.empty((0, 1)), 1.0)
    assert r.ise.shape == (0,)


_GOOD = {
    "den": _row(1, 1),
    "num_error": _row(1, 0),
    "num_output": _row(1),
    "num_effort": _row(1),
    "horizon": 1.0,
}


@pytest.mark.parametrize(
    "change",
    [
        {"den": np.array([1.0, 1.0])},  # 1-D
        {"den": _row(1.0)},  # degree 0
        {"den": _row(0.0, 1.0)},  # zero leading coefficient
        {"den": _row(1.0, np.nan)},
        {"den": np.array([[1.0 + 1j, 1.0]])},
        {"den": np.array([["a", "b"]])},
        {"num_error": np.array([[1.0], [1.0]])},  # rows differ from den
        {"num_output": _row(1, 0, 1)},  # improper output
        {"num_error": _row(np.inf)},
        {"horizon": 0.0},
        {"horizon": -1.0},
        {"horizon": np.inf},
        {"horizon": "soon"},
        {"points": 1},
        {"points": 2.5},
        {"points": True},
        {"chunk": 0},
        {"settling_band": 0.0},
    ],
)
def test_bad_arguments_raise_spec_error(change: dict[str, object]) -> None:
    with pytest.raises(SpecError):
        step_indices(**{**_GOOD, **change})  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "t",
    [
        np.array([1.0, 0.5]),
        np.array([-1.0, 0.0]),
        np.zeros((2, 2)),
        np.array([0.0, np.nan]),
        np.array([1j]),
    ],
)
def test_bad_times_raise_spec_error(t: np.ndarray) -> None:
    with pytest.raises(SpecError, match="t must"):
        step_responses(_row(1, 1), [_row(1)], t)


def test_error_message_names_expected_and_got() -> None:
    with pytest.raises(SpecError, match=r"points.*expected an integer >= 2, got 1"):
        step_indices(**{**_GOOD, "points": 1})  # type: ignore[arg-type]


# --- loop level: a design over samples of a plant family -------------------------------------


def _loop(plant, parameters, horizon=10.0, samples=20):
    from tuner.spec.problem import from_dict

    data = {
        "name": "t",
        "loops": {
            "l": {
                "plant": plant,
                "parameters": parameters,
                "evaluate": {"horizon": horizon, "samples": samples},
            }
        },
    }
    return from_dict(data).loop("l")


def _design(num, den, prefilter=None):
    from tuner.designs import Design
    from tuner.lti.tf import TF

    return Design(TF(tuple(num), tuple(den)), TF(*prefilter) if prefilter else None)


def test_first_order_loop_ise_is_one_over_2a():
    # Hand-derived: P = a/s, C = 1 gives S = s/(s + a), so the step error is e = exp(-a t) and
    # ISE = (1 - exp(-2 a h))/(2 a) -> 1/(2a); IAE = (1 - exp(-a h))/a; ITAE as in the engine test.
    from tuner.scoring import score

    loop = _loop("a/s", {"a": [0.5, 4.0]}, horizon=8.0)
    samples = loop.plant.corners()
    result = score(loop, _design([1.0], [1.0]), samples)
    a = samples.values[:, 0]
    h = 8.0
    np.testing.assert_allclose(result.indices.ise, (1 - np.exp(-2 * a * h)) / (2 * a), rtol=1e-9)
    np.testing.assert_allclose(result.indices.iae, (1 - np.exp(-a * h)) / a, rtol=1e-9)
    assert np.all(result.stable)


def test_closed_loop_polynomials_match_python_control():
    # python-control's feedback() of the same plant, controller and prefilter, at a few points.
    from tuner.scoring import closed_loop

    loop = _loop("K/(s*(T*s + 1))", {"K": [0.825, 0.975], "T": [0.05, 0.4]})
    design = _design([5.0, 43.5, 8.5], [1.0, 0.0], ((3.815,), (1.0, 3.815)))
    samples = loop.plant.corners()
    tf = closed_loop(loop.plant.evaluate(samples), design)
    den, num_e, num_y, num_u = tf.den, tf.error, tf.output, tf.effort
    s = control.tf("s")
    controller = 43.5 + 8.5 / s + 5 * s
    prefilter = 3.815 / (s + 3.815)
    z = np.array([0.3j, 2.0 + 1.0j, 17j])
    for i, (K, T) in enumerate(samples.values):
        plant = K / (s * (T * s + 1))
        sens = control.feedback(1, plant * controller)
        for num, reference in (
            (num_e, prefilter * sens),
            (num_y, prefilter * control.feedback(plant * controller, 1)),
            (num_u, prefilter * controller * sens),
        ):
            ours = np.polyval(num[i], z) / np.polyval(den[i], z)
            np.testing.assert_allclose(ours, reference(z), rtol=1e-10)


def test_unstable_samples_score_nan():
    # Textbook Routh example: K/(s(s+1)(s+2)) with unit feedback is stable iff K < 6.
    from tuner.scoring import score

    loop = _loop("K/(s*(s + 1)*(s + 2))", {"K": [1.0, 7.0]})
    result = score(loop, _design([1.0], [1.0]), loop.plant.corners())
    assert result.stable.tolist() == [True, False]
    assert np.isfinite(result.indices.ise[0]) and np.isnan(result.indices.ise[1])


@pytest.mark.slow
def test_dead_time_plant_scores_like_python_control_pade():
    # Reference: python-control with control.pade(tau, 8), the same Padé order tuner uses.
    from tuner import settings
    from tuner.scoring import score

    loop = _loop("exp(-tau*s)/(s + 1)", {"tau": [0.05, 0.2]}, horizon=15.0)
    samples = loop.plant.corners()
    result = score(loop, _design([0.8, 0.8], [1.0, 0.0]), samples)  # PI: 0.8 (s + 1)/s
    t = np.linspace(0.0, 15.0, 150_001)
    s = control.tf("s")
    for i, (tau,) in enumerate(samples.values):
        pade = control.tf(*control.pade(tau, settings.PADE_ORDER))
        plant = pade / (s + 1)
        e = control.step_response(control.feedback(1, plant * 0.8 * (s + 1) / s), t).outputs
        assert result.indices.iae[i] == pytest.approx(np.trapezoid(np.abs(e), t), rel=1e-5)


def test_evaluate_reports_corners_and_random_summary():
    import json

    from tuner.scoring import evaluate

    loop = _loop("K/(s*(T*s + 1))", {"K": [0.825, 0.975], "T": [0.05, 0.4]}, samples=25)
    designed = _design([5.0, 43.5, 8.5], [1.0, 0.0], ((3.8,), (1.0, 3.8)))
    with_prefilter = evaluate(loop, designed, error="prefiltered")
    record = with_prefilter.to_dict()
    assert with_prefilter.error_signal == "F r - y"
    assert record["error"] == "prefiltered"
    assert len(record["corners"]) == 4 and record["random"]["count"] == 25
    worst, mean = record["random"]["worst"], record["random"]["mean"]
    assert all(worst[k] >= mean[k] for k in ("ise", "iae", "itae"))
    json.dumps(record, allow_nan=False)
    # Without a prefilter the ideal-derivative PID's effort is improper: an impulse at t = 0.
    without = evaluate(loop, _design([5.0, 43.5, 8.5], [1.0, 0.0]), random=3, seed=1)
    assert without.error_signal == "r - y"
    assert np.all(np.isinf(without.corners.indices.peak_effort))


@pytest.mark.slow
def test_reference_error_is_r_minus_y_whatever_the_prefilter():
    # Reference: python-control 0.10 step response of y = F T r, e = 1 - y, trapezoid rule.
    from tuner.scoring import evaluate

    loop = _loop("K/(s*(T*s + 1))", {"K": [0.825, 0.975], "T": [0.05, 0.4]}, samples=2)
    design = _design([5.0, 43.5, 8.5], [1.0, 0.0], ((3.815,), (1.0, 3.815)))
    result = evaluate(loop, design, error="reference")
    assert result.error_signal == "r - y"
    t = np.linspace(0.0, 10.0, 200_001)
    s = control.tf("s")
    controller = 43.5 + 8.5 / s + 5 * s
    for i, (K, T) in enumerate(loop.plant.corners().values):
        closed = 3.815 / (s + 3.815) * control.feedback(K / (s * (T * s + 1)) * controller, 1)
        e = 1.0 - control.step_response(closed, t).outputs
        indices = result.corners.indices
        assert indices.iae[i] == pytest.approx(np.trapezoid(np.abs(e), t), rel=1e-5)
        assert indices.ise[i] == pytest.approx(np.trapezoid(e**2, t), rel=1e-5)
    # The output and the effort do not depend on which error is scored.
    default = evaluate(loop, design)
    for name in ("overshoot", "peak_effort"):
        ours, theirs = (getattr(r.corners.indices, name) for r in (result, default))
        np.testing.assert_array_equal(ours, theirs)
    with pytest.raises(SpecError, match="unknown error signal"):
        evaluate(loop, design, error="tracking")


def test_the_error_convention_is_the_loops_unless_asked_and_named_in_the_scores():
    from tuner.scoring import evaluate

    loop = _loop("K/(s*(T*s + 1))", {"K": [0.825, 0.975], "T": [0.05, 0.4]}, samples=5)
    prefiltered = _design([5.0, 43.5, 8.5], [1.0, 0.0], ((3.8,), (1.0, 3.8)))
    default = evaluate(loop, prefiltered)  # [evaluate] error defaults to reference: r - y
    assert (default.error, default.error_signal) == ("reference", "r - y")
    paper = evaluate(loop, prefiltered, error="prefiltered")
    assert (paper.error, paper.error_signal) == ("prefiltered", "F r - y")
    # The slow prefilter is part of the error r - y, not of F r - y: r - y is the larger.
    assert np.all(default.corners.indices.iae > paper.corners.indices.iae)
    from tuner.spec.problem import from_dict

    data = {"plant": "K/(s*(T*s + 1))", "parameters": {"K": [0.825, 0.975], "T": 0.2},
            "evaluate": {"samples": 3, "error": "prefiltered"}}  # fmt: skip
    asked = from_dict({"name": "t", "loops": {"l": data}}).loop("l")
    assert evaluate(asked, prefiltered).error_signal == "F r - y"
    assert evaluate(asked, prefiltered, error="reference").error == "reference"
    with pytest.raises(SpecError, match="unknown error signal"):
        evaluate(loop, prefiltered, error="auto")
