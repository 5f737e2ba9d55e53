"""Balanced reduction, numpy/scipy only: the stable part of a system, its Gramians and Hankel
singular values, and its balanced truncation and residualisation (Glover 1984, Int. J. Control
39; the square-root method of Laub et al. 1987).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from tuner import settings
from tuner.errors import SpecError
from tuner.lti.statespace import StateSpace


def stable_split(system: StateSpace) -> tuple[StateSpace, StateSpace]:
    """``G = G_s + G_u``: the part with poles ``Re p < -STABILITY_RTOL max(1, |p|)`` and the rest
    (D goes with the stable part), by an ordered real Schur form and a Sylvester equation."""
    A, B, C, D = system.matrices()
    limit = settings.STABILITY_RTOL

    def stable(re, im):
        return re < -limit * np.maximum(1.0, np.hypot(re, im))

    T, Z, k = sla.schur(A, output="real", sort=lambda re, im: stable(re, im))
    A11, A12, A22 = T[:k, :k], T[:k, k:], T[k:, k:]
    # [I X; 0 I] decouples the blocks when A11 X - X A22 = -A12.
    X = (
        sla.solve_sylvester(A11, -A22, -A12)
        if 0 < k < A.shape[0]
        else np.zeros((k, A.shape[0] - k))
    )
    Bz, Cz = Z.T @ B, C @ Z
    B1 = Bz[:k] - X @ Bz[k:]
    C2 = Cz[:, k:] + Cz[:, :k] @ X
    stable_part = StateSpace(A11, B1, Cz[:, :k], D)
    unstable_part = StateSpace(A22, Bz[k:], C2, np.zeros_like(D))
    return stable_part, unstable_part


def hankel_singular_values(system: StateSpace) -> np.ndarray:
    """Hankel singular values of a stable system, largest first."""
    P, Q = gramians(system)
    return np.sqrt(np.clip(np.sort(np.linalg.eigvals(P @ Q).real)[::-1], 0.0, None))


def gramians(system: StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """The controllability and observability Gramians ``(P, Q)`` of a stable system
    (``A P + P A^T = -B B^T``, ``A^T Q + Q A = -C^T C``), symmetrised."""
    A, B, C, _ = system.matrices()
    P = sla.solve_continuous_lyapunov(A, -B @ B.T)
    Q = sla.solve_continuous_lyapunov(A.T, -C.T @ C)
    return 0.5 * (P + P.T), 0.5 * (Q + Q.T)


def balanced_reductions(system: StateSpace, order: int) -> dict[str, StateSpace]:
    """Reductions of ``system`` to ``order`` states: balanced truncation (exact at infinite
    frequency) and balanced residualisation (exact at DC), of the stable part; the unstable part
    is kept whole.

    Raises
    ------
    SpecError
        If ``order`` is negative or below the number of poles that are not stable.
    """
    stable_part, unstable_part = stable_split(system)
    keep = order - unstable_part.order
    if isinstance(order, bool) or not isinstance(order, int) or keep < 0:
        raise SpecError(
            "the reduced order must keep every pole that is not stable",
            expected=f"an integer >= {unstable_part.order}",
            got=order,
        )
    if keep >= stable_part.order:
        return {"full": system}
    T, Ti = _balancing(stable_part)
    A, B, C = Ti @ stable_part.A @ T, Ti @ stable_part.B, stable_part.C @ T
    D, r = stable_part.D, keep
    results = {"truncation": StateSpace(A[:r, :r], B[:r], C[:, :r], D)}
    A12, A21, A22 = A[:r, r:], A[r:, :r], A[r:, r:]
    if np.linalg.cond(A22) < 1 / settings.COEFF_ZERO_RTOL:
        # Residualisation: the discarded states at their steady state, x_2 = -A22^-1 (A21 x + B2 u).
        to_a, to_b = np.linalg.solve(A22, A21), np.linalg.solve(A22, B[r:])
        results["residualisation"] = StateSpace(
            A[:r, :r] - A12 @ to_a, B[:r] - A12 @ to_b, C[:, :r] - C[:, r:] @ to_a,
            D - C[:, r:] @ to_b,
        )  # fmt: skip
    return {name: _join(part, unstable_part) for name, part in results.items()}


def _balancing(system: StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """The square-root balancing transformation ``x = T x_b``, ``T^-1 = Ti`` (Laub et al. 1987).

    The Gramians are solved in a real modal form (block-diagonal A, each mode's input and output
    gains equalised): there the Lyapunov equations decouple into one small equation per pair of
    modes, which stays accurate when the poles span many decades (a controller with a weight's
    pole at -1e-3 beside one at -1e3), where the Schur-based solve in the original coordinates
    returns indefinite Gramians. Their factors come from symmetric eigendecompositions (they may
    be only semidefinite).
    """
    M, Mi = _modal(system)
    modal = StateSpace(Mi @ system.A @ M, Mi @ system.B, system.C @ M, system.D)
    P, Q = gramians(modal)
    Lp, Lq = _factor(P), _factor(Q)
    U, sigma, Vt = np.linalg.svd(Lq.T @ Lp)
    sigma = np.maximum(sigma, sigma[0] * np.finfo(float).eps)
    scale = 1.0 / np.sqrt(sigma)
    return M @ (Lp @ Vt.T * scale), (scale[:, None] * U.T) @ Lq.T @ Mi


def _modal(system: StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """``x = M x_m`` to a real block-diagonal form (1x1 real, 2x2 complex-pair blocks), each
    mode scaled so its rows of B and columns of C have equal norms; the identity if the
    eigenvectors are too ill-conditioned to be trusted."""
    n = system.order
    # A diagonal similarity first (exact: powers of 2) so that the eigenvectors of a badly scaled
    # realisation are not lost to rounding.
    _, (scaling, _) = sla.matrix_balance(system.A, permute=False, separate=True)
    eigenvalues, V = np.linalg.eig(system.A * (1 / scaling)[:, None] * scaling)
    V = scaling[:, None] * V
    columns, done = [], np.zeros(n, dtype=bool)
    for k in np.argsort(np.abs(eigenvalues)):
        if done[k]:
            continue
        done[k] = True
        if abs(eigenvalues[k].imag) > 0:
            mate = np.argmin(
                np.abs(eigenvalues - eigenvalues[k].conj()) + np.where(done, np.inf, 0.0)
            )
            done[mate] = True
            columns += [V[:, k].real, V[:, k].imag]
        else:
            columns.append(V[:, k].real)
    M = np.column_stack(columns) if columns else np.eye(n)
    if np.linalg.cond(M) > 1 / settings.COEFF_ZERO_RTOL:
        return np.eye(n), np.eye(n)
    Mi = np.linalg.inv(M)
    b = np.linalg.norm(Mi @ system.B, axis=1)
    c = np.linalg.norm(system.C @ M, axis=0)
    gain = np.where((b > 0) & (c > 0), np.sqrt(b / np.where(c > 0, c, 1.0)), 1.0)
    return M * gain, Mi / gain[:, None]


def _factor(M: np.ndarray) -> np.ndarray:
    """``L`` with ``M = L L^T`` for a symmetric positive semidefinite ``M``."""
    w, V = np.linalg.eigh(M)
    return V * np.sqrt(np.clip(w, 0.0, None))


def _join(a: StateSpace, b: StateSpace) -> StateSpace:
    """The parallel sum ``a + b`` (same inputs and outputs)."""
    return StateSpace(
        sla.block_diag(a.A, b.A), np.vstack([a.B, b.B]), np.hstack([a.C, b.C]), a.D + b.D
    )
