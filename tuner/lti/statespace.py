"""State-space realisations, numpy/scipy only: systems, realisations, series connections,
exact balancing, the H∞ norm and Padé realisations.

The H∞ designer's controllers are judged here, by arithmetic that shares nothing with its LMIs or
Riccati equations: the closed loop is formed from the controller's matrices (its generalized
plant, :mod:`tuner.designers.hinf.generalized`) and its norm is computed by the Hamiltonian test
of Bruinsma & Steinbuch (1990), "A fast algorithm to compute the H∞-norm of a transfer function
matrix", Systems & Control Letters 14(4). Balanced reduction is in :mod:`tuner.lti.reduction`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from tuner import settings
from tuner.errors import SpecError
from tuner.lti import poly
from tuner.lti.tf import TF


@dataclass(frozen=True, eq=False)
class StateSpace:
    """``x' = A x + B u, y = C x + D u`` (real matrices, possibly with no states)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def __post_init__(self) -> None:
        A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in self.matrices())
        n = A.shape[0] if A.size else 0
        outputs, inputs = D.shape
        A = A.reshape(n, n)
        B = B.reshape(n, inputs)
        C = C.reshape(outputs, n)
        if not all(np.all(np.isfinite(m)) for m in (A, B, C, D)):
            raise SpecError("state-space matrices must be finite")
        for name, value in zip("ABCD", (A, B, C, D), strict=True):
            object.__setattr__(self, name, value)

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)``."""
        return self.A, self.B, self.C, self.D

    @property
    def order(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of A."""
        return np.linalg.eigvals(self.A) if self.order else np.zeros(0, dtype=complex)

    def is_stable(self) -> bool:
        """Whether every pole satisfies ``Re p < -STABILITY_RTOL max(1, |p|)``."""
        p = self.poles
        return bool(np.all(p.real < -settings.STABILITY_RTOL * np.maximum(1.0, np.abs(p))))

    def transformed(self, T: np.ndarray) -> StateSpace:
        """The same system in coordinates ``x = T x_new``."""
        Ti = np.linalg.inv(T)
        return StateSpace(Ti @ self.A @ T, Ti @ self.B, self.C @ T, self.D)

    def response(self, w: ArrayLike) -> np.ndarray:
        """``G(jw)`` at every frequency, shape ``(W, outputs, inputs)``."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        if self.order == 0:
            return np.broadcast_to(self.D, (w.size, *self.D.shape)).astype(complex)
        # One LU solve per frequency, stacked: an eigendecomposition would be cheaper but loses
        # digits when the poles span many decades (a fast controller pole beside a slow weight).
        pencil = 1j * w[:, None, None] * np.eye(self.order) - self.A
        B = np.broadcast_to(self.B, (w.size, *self.B.shape))
        return self.C @ np.linalg.solve(pencil, B) + self.D

    def tf(self) -> TF:
        """The transfer function of a SISO system (numerator and denominator coefficients)."""
        if self.D.shape != (1, 1):
            raise SpecError("not a SISO system", got=f"{self.D.shape[0]}x{self.D.shape[1]}")
        den = np.poly(self.A) if self.order else np.ones(1)
        # num(s) = det(sI - A + B C) - det(sI - A) + D det(sI - A), the SISO identity.
        num = (np.poly(self.A - self.B @ self.C) - den if self.order else np.zeros(1)) + self.D[
            0, 0
        ] * den
        return TF(tuple(np.real(num).tolist()), tuple(np.real(den).tolist()))


def realise(tf: TF) -> StateSpace:
    """A controllable canonical realisation of a proper SISO transfer function."""
    return realise_columns([tf.num], tf.den)


def realise_columns(nums: list[ArrayLike], den: ArrayLike) -> StateSpace:
    """One input, several outputs ``num_i(s)/den(s)`` sharing the states of ``1/den``.

    Controllable canonical form: the states are ``xi, xi', ..., xi^(n-1)`` with
    ``xi = u/den(s)``, so any numerator of degree at most n is a row of C plus a feedthrough.
    """
    den = np.trim_zeros(np.asarray(den, dtype=float), "f")
    n = den.size - 1
    monic = den / den[0]
    rows, feed = [], []
    for num in nums:
        num = np.trim_zeros(np.asarray(num, dtype=float), "f")
        if num.size > den.size:
            raise SpecError(
                "an improper transfer function has no state-space realisation",
                expected=f"numerator degree <= {n}",
                got=f"degree {num.size - 1}",
            )
        num = poly.pad_to(num / den[0], n + 1)[0]
        d = num[0]
        # Coefficients of num - d den, ascending powers (state xi^(k) has index k).
        rows.append((num[1:] - d * monic[1:])[::-1])
        feed.append(d)
    A = np.zeros((n, n))
    if n:
        A[:-1, 1:] = np.eye(n - 1)
        A[-1, :] = -monic[1:][::-1]
    B = np.zeros((n, 1))
    if n:
        B[-1, 0] = 1.0
    return StateSpace(A, B, np.array(rows).reshape(len(nums), n), np.array(feed)[:, None])


def pade_realisation(delay: float, order: int) -> StateSpace:
    """The diagonal Padé approximant of ``exp(-delay s)`` of ``order``, as a cascade of all-pass
    sections in balanced form.

    Its numerator is its denominator at -s, so with the denominator's roots ``p_i`` it is
    ``(-1)^order prod (s + p_i)/(s - p_i)``: first-order sections ``(s - a)/(s + a)`` (``A = -a,
    B = sqrt(2a), C = -sqrt(2a), D = 1``) and second-order ones, each balanced (both Gramians
    the identity: an all-pass system's Hankel singular values are all 1). The roots come from
    the polynomial in ``p = delay s`` divided by the geometric mean of its roots' sizes, whose
    coefficients are of one order; the coefficients in s span ``delay^order`` (1e-16 for 10 ms
    at order 8), and a companion form of them, or of the polynomial in p, loses the approximant
    at order 10 and above."""
    _, den = poly.pade([1.0], order)
    coefficients = den[0]
    # Scale p -> kappa q so that the coefficients c_k kappa^k are of one size.
    size = abs(coefficients[-1] / coefficients[0]) ** (1.0 / order)
    roots = np.roots(coefficients * size ** np.arange(order, -1, -1.0)) * size / delay
    sections, done = [], np.zeros(order, dtype=bool)
    for k in np.argsort(np.abs(roots)):
        if done[k]:
            continue
        done[k] = True
        root = roots[k]
        if abs(root.imag) <= 1e-12 * abs(root):
            a = -root.real
            r = math.sqrt(2.0 * a)
            sections.append(StateSpace([[-a]], [[r]], [[-r]], [[1.0]]))
            continue
        mate = int(np.argmin(np.abs(roots - root.conjugate()) + np.where(done, np.inf, 0.0)))
        done[mate] = True
        alpha, omega = -root.real, abs(root)
        # (s^2 - 2 alpha s + omega^2)/(s^2 + 2 alpha s + omega^2) = 1 - 4 alpha s/(s^2 + ...),
        # with both Gramians the identity.
        r = 2.0 * math.sqrt(alpha)
        sections.append(
            StateSpace([[-2.0 * alpha, -omega], [omega, 0.0]], [[r], [0.0]], [[-r, 0.0]], [[1.0]])
        )
    system = sections[0]
    for section in sections[1:]:
        system = series(system, section)
    sign = -1.0 if order % 2 else 1.0
    return StateSpace(system.A, system.B, sign * system.C, sign * system.D)


def series(first: StateSpace, second: StateSpace) -> StateSpace:
    """``second`` after ``first`` (SISO)."""
    A = np.block([[first.A, np.zeros((first.order, second.order))], [second.B @ first.C, second.A]])
    B = np.vstack([first.B, second.B @ first.D])
    C = np.hstack([second.D @ first.C, second.C])
    return StateSpace(A, B, C, second.D @ first.D)


def system_balancing(system: StateSpace) -> np.ndarray:
    """A diagonal ``x = T x_new`` (powers of 2, so exact) that evens each state's row of ``[A B]``
    with its column of ``[A; C]`` (off-diagonal parts of A), in the manner of LAPACK's balancing
    but with the inputs and outputs counted: the coefficients of a controllable canonical form
    span many decades, and every rank, Riccati and eigenvector test downstream would otherwise be
    judged against the largest; a state that only a large input reaches is not scaled up."""
    A, B, C, _ = system.matrices()
    n = system.order
    d = np.ones(n)
    off = ~np.eye(n, dtype=bool)
    for _ in range(settings.HINF_BALANCING_SWEEPS):
        scaled = np.where(off, A * d[None, :] / d[:, None], 0.0)
        rows = np.sqrt((scaled**2).sum(1) + ((B / d[:, None]) ** 2).sum(1))
        cols = np.sqrt((scaled**2).sum(0) + ((C * d[None, :]) ** 2).sum(0))
        usable = (rows > 0) & (cols > 0)
        ratio = np.sqrt(rows / np.where(usable, cols, 1.0))
        factor = np.where(usable, np.exp2(np.round(np.log2(np.where(usable, ratio, 1.0)))), 1.0)
        if np.all(factor == 1.0):
            break
        d = d * factor
    return np.diag(d)


# --- the H∞ norm ---------------------------------------------------------------------------


def hinf_norm(system: StateSpace, rtol: float = settings.HINF_NORM_RTOL) -> tuple[float, float]:
    """The H∞ norm of a stable system and a frequency where it is attained (Bruinsma–Steinbuch).

    A lower bound is raised to the largest singular value at the midpoints of the imaginary-axis
    eigenvalues of the Hamiltonian at ``(1 + 2 rtol)`` times it, until that Hamiltonian has none:
    then the norm lies in ``[bound, (1 + 2 rtol) bound]``. Returns ``(inf, nan)`` for an unstable
    system (its norm as a map on L2 is unbounded for the loop it belongs to).
    """
    if not system.is_stable():
        return math.inf, math.nan
    A, B, C, D = system.matrices()
    if system.order == 0:
        return _sigma_max(D), 0.0
    poles = system.poles
    candidates = np.concatenate([[0.0], np.abs(poles), np.abs(poles.imag)])
    best, at = _peak(system, candidates)
    if _sigma_max(D) > best:
        best, at = _sigma_max(D), math.inf
    # The Hamiltonian needs gamma > 0 with gamma^2 representable: a norm below the rounding
    # level of the system's own size is reported as the peak found, which bounds it there.
    floor = np.finfo(float).eps * _size(system)
    for _ in range(settings.HINF_NORM_ITERATIONS):
        gamma = (1.0 + 2.0 * rtol) * max(best, floor)
        omegas = _imaginary_eigenvalues(A, B, C, D, gamma)
        if omegas.size == 0:
            return best, at
        midpoints = 0.5 * (omegas[:-1] + omegas[1:]) if omegas.size > 1 else omegas
        value, where = _peak(system, midpoints)
        if value <= best:  # rounding: the Hamiltonian's axis eigenvalues are spurious
            return best, at
        best, at = value, where
    return best, at


def _size(system: StateSpace) -> float:
    """A scale of the system's gain: ``|D| + |C| |B| / max(1, |A|)`` (norms of the largest
    entries), positive unless the system is zero."""
    A, B, C, D = (float(np.abs(M).max(initial=0.0)) for M in system.matrices())
    return max(D + C * B / max(1.0, A), np.finfo(float).tiny)


def _sigma_max(M: np.ndarray) -> float:
    return float(np.linalg.svd(M, compute_uv=False)[0]) if M.size else 0.0


def _peak(system: StateSpace, w: np.ndarray) -> tuple[float, float]:
    values = np.linalg.svd(system.response(w), compute_uv=False)[:, 0]
    k = int(np.argmax(values))
    return float(values[k]), float(w[k])


def _imaginary_eigenvalues(A, B, C, D, gamma: float) -> np.ndarray:
    """Sorted non-negative w where the Hamiltonian of ``gamma`` has eigenvalues ``j w``."""
    R = D.T @ D - gamma**2 * np.eye(D.shape[1])
    S = D @ D.T - gamma**2 * np.eye(D.shape[0])
    Ri = np.linalg.inv(R)
    H = np.block(
        [
            [A - B @ Ri @ D.T @ C, -gamma * B @ Ri @ B.T],
            [gamma * C.T @ np.linalg.solve(S, C), -A.T + C.T @ D @ Ri @ B.T],
        ]
    )
    eigenvalues = np.linalg.eigvals(H)
    scale = max(1.0, float(np.abs(eigenvalues).max()))
    axis = eigenvalues[np.abs(eigenvalues.real) <= settings.HINF_AXIS_RTOL * scale]
    return np.unique(np.abs(axis.imag))
