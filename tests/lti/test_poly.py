"""Batched polynomial arithmetic against numpy and python-control; the Routh–Hurwitz test."""

from __future__ import annotations

import control
import numpy as np
import pytest
from hypothesis import given
from hypothesis import settings as hsettings
from hypothesis import strategies as st

from tuner import settings
from tuner.lti import poly

RNG_SEED = 20240611


def random_batch(rng, rows, degree):
    return rng.normal(size=(rows, degree + 1))


@pytest.fixture
def rng():
    return np.random.default_rng(RNG_SEED)


def test_as_batch_and_pad_to():
    assert poly.as_batch(2.0).shape == (1, 1)
    assert poly.as_batch([1, 2, 3]).shape == (1, 3)
    assert poly.as_batch([[1, 2], [3, 4]]).shape == (2, 2)
    np.testing.assert_array_equal(poly.pad_to([[1, 2]], 4), [[0, 0, 1, 2]])
    np.testing.assert_array_equal(poly.pad_to([[1, 2, 3]], 2), [[1, 2, 3]])


@pytest.mark.parametrize(("da", "db"), [(0, 0), (0, 3), (2, 5), (4, 1), (3, 3)])
def test_add_and_mul_match_numpy(rng, da, db):
    a, b = random_batch(rng, 7, da), random_batch(rng, 7, db)
    total, product = poly.add(a, b), poly.mul(a, b)
    assert total.shape == (7, max(da, db) + 1) and product.shape == (7, da + db + 1)
    for i in range(7):
        np.testing.assert_allclose(total[i], np.polyadd(a[i], b[i]), rtol=1e-14)
        np.testing.assert_allclose(product[i], np.polymul(a[i], b[i]), rtol=1e-12, atol=1e-14)


def test_single_rows_broadcast_against_batches(rng):
    a, b = random_batch(rng, 1, 2), random_batch(rng, 5, 3)
    for result, reference in ((poly.add(a, b), np.polyadd), (poly.mul(a, b), np.polymul)):
        assert result.shape[0] == 5
        for i in range(5):
            np.testing.assert_allclose(result[i], reference(a[0], b[i]), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(poly.mul(b, a), poly.mul(a, b), rtol=1e-14)


def test_a_batch_of_no_rows_times_one_row_has_no_rows():
    # A plant evaluated at no samples (`[evaluate] samples = 0`) times a fixed factor: issue 21's
    # fuzz run found a ValueError here.
    empty, one = np.zeros((0, 2)), np.array([[1.0, 2.0, 3.0]])
    assert poly.mul(empty, one).shape == poly.mul(one, empty).shape == (0, 4)
    assert poly.add(empty, one).shape == (0, 3)


@pytest.mark.parametrize("n", [0, 1, 2, 3, 5, 8])
def test_power_matches_repeated_numpy_products(rng, n):
    a = random_batch(rng, 4, 2)
    result = poly.power(a, n)
    # a^0 = 1 is a single row, which broadcasts against any batch.
    assert result.shape == ((4 if n else 1), 2 * n + 1)
    result = np.broadcast_to(result, (4, 2 * n + 1))
    for i in range(4):
        want = np.array([1.0])
        for _ in range(n):
            want = np.polymul(want, a[i])
        np.testing.assert_allclose(result[i], want, rtol=1e-10, atol=1e-12)


def test_trim():
    # Leading columns zero in every row go; one nonzero row keeps its column.
    np.testing.assert_array_equal(poly.trim([[0, 0, 1, 2], [0, 0, 3, 4]]), [[1, 2], [3, 4]])
    np.testing.assert_array_equal(poly.trim([[0, 1, 2], [1, 0, 0]]), [[0, 1, 2], [1, 0, 0]])
    # By default only exact zeros go (trim's docstring); a relative rtol is opt-in.
    tiny = settings.COEFF_ZERO_RTOL / 10
    np.testing.assert_array_equal(poly.trim([[tiny, 1, 2]]), [[tiny, 1, 2]])
    rtol = settings.COEFF_ZERO_RTOL
    np.testing.assert_array_equal(poly.trim([[tiny, 1, 2]], rtol), [[1, 2]])
    np.testing.assert_array_equal(poly.trim([[10 * tiny, 0, 1e-9]], rtol), [[10 * tiny, 0, 1e-9]])
    # At least one column stays, even for the zero polynomial.
    np.testing.assert_array_equal(poly.trim([[0, 0, 0]]), [[0]])
    assert poly.degree([[0, 0, 3, 1]]) == 1


def test_polyval_matches_numpy(rng):
    a = random_batch(rng, 6, 4)
    x = rng.normal(size=9) + 1j * rng.normal(size=9)
    shared = poly.polyval(a, x)
    assert shared.shape == (6, 9)
    per_row_x = rng.normal(size=(6, 9)) + 1j * rng.normal(size=(6, 9))
    per_row = poly.polyval(a, per_row_x)
    for i in range(6):
        np.testing.assert_allclose(shared[i], np.polyval(a[i], x), rtol=1e-12)
        np.testing.assert_allclose(per_row[i], np.polyval(a[i], per_row_x[i]), rtol=1e-12)
    np.testing.assert_allclose(poly.polyval([[3.0]], x), np.full((1, 9), 3.0))


@pytest.mark.parametrize("degree", [1, 2, 3, 6])
def test_roots_match_numpy(rng, degree):
    a = random_batch(rng, 5, degree)
    result = poly.roots(a)
    assert result.shape == (5, degree)
    for i in range(5):
        np.testing.assert_allclose(
            np.sort_complex(result[i]), np.sort_complex(np.roots(a[i])), rtol=1e-8, atol=1e-10
        )


def test_roots_of_constants():
    assert poly.roots([[2.0], [3.0]]).shape == (2, 0)


def test_roots_beyond_floating_point_are_nan_and_the_other_rows_exact():
    # Issue 21's audit: the design {"num": [1e308], "den": [1e-308, 1]} on the manipulator gave a
    # closed loop whose monic coefficients overflow, and numpy's LinAlgError ("Array must not
    # contain infs or NaNs"). Such a row has NaN roots; the rows beside it are unaffected.
    batch = np.array([[1e-310, 1.0, 1e308], [1.0, 3.0, 2.0]])
    found = poly.roots(batch)
    assert np.all(np.isnan(found[0]))
    np.testing.assert_allclose(np.sort_complex(found[1]), [-2.0, -1.0])
    assert not poly.hurwitz(batch[:1])[0]  # undecidable in floating point: not certified stable


@pytest.mark.parametrize("order", [1, 2, 3, 5, settings.PADE_ORDER])
@pytest.mark.parametrize("tau", [1e-3, 0.05, 0.3, 1.0, 7.5])
def test_pade_matches_python_control(tau, order):
    num, den = poly.pade(tau, order)
    assert num.shape == den.shape == (1, order + 1)
    want_num, want_den = control.pade(tau, order)
    np.testing.assert_allclose(num[0] / den[0, 0], np.asarray(want_num) / want_den[0], rtol=1e-10)
    np.testing.assert_allclose(den[0] / den[0, 0], np.asarray(want_den) / want_den[0], rtol=1e-10)


def test_pade_batch_and_zero_delay():
    num, den = poly.pade([0.0, 0.2, 1.0])
    assert num.shape == den.shape == (3, settings.PADE_ORDER + 1)
    # exp(0) = 1: the zero delay gives 1/1, padded with leading zeros.
    np.testing.assert_array_equal(num[0], np.r_[np.zeros(settings.PADE_ORDER), 1.0])
    np.testing.assert_array_equal(den[0], np.r_[np.zeros(settings.PADE_ORDER), 1.0])
    # A diagonal Padé approximant is all-pass: num(s) = den(-s).
    signs = (-1.0) ** np.arange(settings.PADE_ORDER, -1, -1)
    np.testing.assert_allclose(num, den * signs)


# --- hurwitz -----------------------------------------------------------------------------------


def from_roots(roots, lead=1.0):
    coeffs = lead * np.poly(roots)
    return np.real(coeffs)


def test_hurwitz_simple_cases():
    cases = [
        ([1, 3, 2], True),  # (s+1)(s+2)
        ([-1, -3, -2], True),  # the same with a negative leading coefficient
        ([1, -3, 2], False),  # (s-1)(s-2)
        ([1, 0, 1], False),  # s^2 + 1: roots ±j, on the axis
        ([1, 1, 1, 1], False),  # (s+1)(s^2+1): all coefficients positive, roots ±j
        ([1, 1, 0], False),  # s(s+1): a root at 0
        ([1, 0], False),  # s
        ([2.0], True),  # a constant: no roots at all
        ([1, 1, 2, 8], False),  # positive coefficients, yet roots 0.5 ± 1.94j (Routh row 2: -6)
    ]
    got = [bool(poly.hurwitz([c])[0]) for c, _ in cases]
    assert got == [want for _, want in cases]


def test_hurwitz_batch():
    batch = np.array([[1, 3, 2], [1, 0, 1], [1, -1, 2]], dtype=float)
    np.testing.assert_array_equal(poly.hurwitz(batch), [True, False, False])


def test_hurwitz_near_zero_root_is_decided_by_the_coefficients():
    # (s + 1e-10)(s + 1e3)^2 is stable; (s - 1e-10)(s + 1e3)^2 is not: the sign of the constant
    # coefficient (the product of the roots, up to sign) tells them apart exactly.
    stable = from_roots([-1e-10, -1e3, -1e3])
    unstable = from_roots([1e-10, -1e3, -1e3])
    np.testing.assert_array_equal(poly.hurwitz([stable, unstable]), [True, False])
    # Eigenvalues cannot certify this: a backward-stable eigensolver returns the exact eigenvalues
    # of C + E with ||E|| ~ eps ||C|| (Golub & Van Loan, Matrix Computations, sec. 7.5.6), so a
    # simple eigenvalue is only guaranteed to within about eps ||C|| (Bauer–Fike), here above
    # 1e-10, the size of the root whose sign decides.
    companion = np.diag(np.ones(2), -1)
    companion[0] = -stable[1:]
    assert np.finfo(float).eps * np.linalg.norm(companion, 2) > 1e-10


def test_hurwitz_root_at_zero_and_on_the_axis():
    assert not poly.hurwitz(from_roots([0.0, -1.0, -2.0]))[0]
    assert not poly.hurwitz(from_roots([1j, -1j]))[0]
    assert not poly.hurwitz(from_roots([2j, -2j, -1.0, -3.0]))[0]


@pytest.mark.parametrize("tau", [1e-4, 1e-3, 1e-2, 0.1, 1.0, 10.0, 1e3])
def test_hurwitz_pade_denominators(tau):
    # Diagonal Padé approximants of exp(-tau s) have all poles in the open left half plane
    # (np.roots agrees: the largest real part is about -5.68/tau for order 8).
    _, den = poly.pade(tau)
    assert np.roots(den[0]).real.max() < 0
    assert poly.hurwitz(den)[0]


@pytest.mark.parametrize("w", [1e-6, 1e-3, 1.0, 1e3, 1e6, 1e9])
def test_hurwitz_does_not_depend_on_the_frequency_scale(w):
    # Substituting s -> s/w moves every root by the factor w and keeps the half plane.
    for roots in ([-w] * 3, [-w] * 5, [-w, -0.1 * w + 1j * w, -0.1 * w - 1j * w, -2 * w]):
        assert poly.hurwitz(from_roots(roots))[0]
    assert not poly.hurwitz(from_roots([0.1 * w, -w, -w]))[0]


@hsettings(max_examples=200, deadline=None)
@given(st.floats(0.01, 100.0), st.floats(0.01, 100.0))
def test_hurwitz_rejects_imaginary_axis_pairs(a, b):
    # (s + a)(s^2 + b): roots -a and ±j sqrt(b); the Routh pivot a*b - b*a cancels to rounding.
    assert not poly.hurwitz(np.polymul([1.0, a], [1.0, 0.0, b]))[0]


def _root_sets():
    magnitude = st.floats(-3.0, 3.0).map(lambda e: 10.0**e)
    # Angle from the negative real axis, kept away from the imaginary axis (|angle| < 88 deg).
    angle = st.floats(0.0, 1.535)
    side = st.sampled_from([-1.0, -1.0, -1.0, 1.0])
    real = st.tuples(magnitude, side).map(lambda t: [t[1] * t[0]])
    pair = st.tuples(magnitude, angle, side).map(
        lambda t: [
            complex(t[2] * t[0] * np.cos(t[1]), sgn * t[0] * np.sin(t[1])) for sgn in (1, -1)
        ]
    )
    return st.lists(st.one_of(real, pair), min_size=1, max_size=5).map(
        lambda groups: [r for group in groups for r in group]
    )


@hsettings(max_examples=300, deadline=None)
@given(_root_sets(), st.floats(-3.0, 3.0), st.booleans())
def test_hurwitz_agrees_with_root_real_parts(roots, log_lead, negative):
    # Roots well away from the imaginary axis (relative to their size), so eigenvalues decide
    # reliably; hurwitz must agree with max Re(root) < 0.
    lead = (-1.0 if negative else 1.0) * 10.0**log_lead
    coeffs = from_roots(roots, lead)
    assert bool(poly.hurwitz(coeffs)[0]) == bool(np.max(np.real(roots)) < 0)
