"""Tests of tuner.designers.hinf.sdp: LMIs passed to Clarabel in its own layout.

References: the largest eigenvalue of a symmetric matrix is the least t with ``t I - M >= 0``
(numpy's ``eigvalsh`` gives it), and the least t with ``||x|| <= t`` for a fixed x is ``||x||``.
"""

from __future__ import annotations

import numpy as np
import pytest

from tuner.designers.hinf import sdp


def _largest_eigenvalue_problem(M: np.ndarray) -> tuple[list[sdp.Constraint], np.ndarray]:
    """min t s.t. t I - M >= 0, over x = [t] (the LMI written one-sided: G = (t I - M)/2)."""
    m = M.shape[0]
    lmi = sdp.Affine(m, 1)
    lmi.add_scalar(0.5 * np.eye(m), 0)
    lmi.add_constant(-0.5 * M)
    return [(lmi, 1)], np.array([1.0])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_least_t_above_a_matrix_is_its_largest_eigenvalue(seed):
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((5, 5))
    M = M + M.T
    constraints, cost = _largest_eigenvalue_problem(M)
    result = sdp.solve(1, constraints, cost)
    assert result.status == "solved"
    assert result.x[0] == pytest.approx(np.linalg.eigvalsh(M).max(), rel=1e-7, abs=1e-8)


def test_the_sign_of_an_lmi_and_the_layout_of_off_diagonal_entries():
    # max t s.t. M - t I >= 0 written as (t I - M) <= 0: the least eigenvalue, which an error in
    # the sqrt(2) scaling or the triangle's order would move (M has large off-diagonal entries).
    M = np.array([[2.0, 3.0, 0.5], [3.0, 7.0, -2.0], [0.5, -2.0, 4.0]])
    lmi = sdp.Affine(3, 1)
    lmi.add_scalar(0.5 * np.eye(3), 0)
    lmi.add_constant(-0.5 * M)
    result = sdp.solve(1, [(lmi, -1)], np.array([-1.0]))
    assert result.x[0] == pytest.approx(np.linalg.eigvalsh(M).min(), rel=1e-7)


def test_norm_bound_and_a_one_sided_product():
    # min t s.t. ||x[:2]|| <= t with x[:2] fixed by the LMI diag(x0 - 3, x1 - 4) = 0 (as two
    # inequalities): t = 5.
    fix = []
    for sign in (1, -1):
        lmi = sdp.Affine(2, 3)
        lmi.add_product(0.5 * np.eye(2), np.eye(2), slice(0, 2), np.array([[1.0, 0.0],
                        [0.0, 0.0], [0.0, 0.0], [0.0, 1.0]]))  # fmt: skip
        lmi.add_constant(-0.5 * np.diag([3.0, 4.0]))
        fix.append((lmi, sign))
    result = sdp.solve(3, fix, np.array([0.0, 0.0, 1.0]), slice(0, 2))
    assert result.status in sdp.USABLE
    assert result.x[2] == pytest.approx(5.0, rel=1e-6)


def test_infeasible_and_non_finite_problems_are_statuses():
    # t I <= -I and t I >= I at once.
    low, high = sdp.Affine(2, 1), sdp.Affine(2, 1)
    for lmi in (low, high):
        lmi.add_scalar(0.5 * np.eye(2), 0)
    low.add_constant(0.5 * np.eye(2))
    high.add_constant(-0.5 * np.eye(2))
    result = sdp.solve(1, [(low, -1), (high, 1)], np.array([0.0]))
    assert result.status == "infeasible" and result.x is None
    constraints, _ = _largest_eigenvalue_problem(np.full((2, 2), np.nan))
    assert sdp.solve(1, constraints, np.array([1.0])).status == "error"


def test_clarabel_settings_reach_the_solver():
    # One iteration cannot solve the eigenvalue problem: the solver stops at its limit.
    M = np.diag([1.0, 2.0, 3.0])
    constraints, cost = _largest_eigenvalue_problem(M)
    result = sdp.solve(1, constraints, cost, clarabel_settings={"max_iter": 1})
    assert result.status in ("stalled", "error") and result.iterations <= 1
    assert sdp.solve(1, constraints, cost).status == "solved"
