"""H∞ designer: γ-optimal full-order synthesis by LMIs (cvxpy + Clarabel), then reduction.

Formulation (Gahinet & Apkarian 1994, "A linear matrix inequality approach to H∞ control", Int. J.
Robust Nonlinear Control 4; Iwasaki & Skelton 1994, Automatica 30): for the generalized plant
``x' = A x + B1 w + B2 u, z = C1 x + D11 w + D12 u, y = C2 x + D21 w`` a controller of the plant's
order with ``||T_zw||_inf < γ`` exists if and only if symmetric R, S satisfy

    N_R^T [A R + R A^T, R C1^T, B1; C1 R, -γ I, D11; B1^T, D11^T, -γ I] N_R < 0,
    N_S^T [A^T S + S A, S B1, C1^T; B1^T S, -γ I, D11^T; C1, D11, -γ I] N_S < 0,
    [R I; I S] >= 0,

with N_R (N_S) a basis of the null space of ``[B2^T D12^T]`` (``[C2 D21]``), padded with an
identity on the last block. Everything is linear in (R, S, γ), so γ is minimised directly. No
rank assumption on D12 or D21 is needed (singular problems are solved too), nor any on the
imaginary axis: a plant integrator (stabilisable and detectable) is handled as it stands.

Numerics, in order (each fix below was needed by a case in the tests):

1. Every mode with ``Re >= 0`` must be stabilisable from u and detectable from y (PBH
   eigenvector tests, on a diagonally balanced copy): one that is not makes the problem
   infeasible, with the mode named in the record.
2. Coordinates: the plant is brought into LQG-balanced coordinates (the two H2 Riccati solutions
   equal and diagonal, Jonckheere & Silverman 1983), so that R and S are of one scale. Where w
   or z does not reach a mode these depend on a regularisation, and the solver can stall far
   from the optimum (9.0 instead of 4.78 on the seed paper's joint 1): SDP 1 (least γ) is
   repeated in the coordinates its solution balances (R = S diagonal), keeping the best pass.
3. Centring: at ``γ_r = γ* (1 + margin)`` SDP 2 finds R, S with the largest common slack of the
   projected LMIs (a point on their boundary would reconstruct a loop on the stability
   boundary), then, if the reconstruction from it fails, those of least ``trace(R + S)`` that
   keep a fraction of that slack (smaller R, S: a better-conditioned Lyapunov matrix).
4. Reconstruction, in the coordinates where ``R = S = diag(sigma)``: the closed-loop Lyapunov
   matrix is ``X_cl = [S N; N^T Z]`` with ``N N^T = S - R^-1`` per state; states with
   ``sigma = 1`` (the coupling tight) need no controller state, so the controller's order is the
   number of the others (often below the plant's: a state whose coupling is tight at the
   optimum would otherwise become a controller pole racing to infinity). SDP 3 solves the
   bounded-real lemma for ``[AK BK; CK DK]`` with X_cl fixed, after the congruence that makes
   X_cl the identity (exactly equivalent, better scaled), for the controller of least norm.
5. The reconstructed loop is checked independently (:mod:`tuner.freq.statespace`: its poles,
   and its H∞ norm by the Hamiltonian test). If it is unstable or its norm exceeds γ_r (up to a
   fraction of the margin), the next variant is tried: a reconstruction just inside the lemma's
   boundary, the other centring, then a larger margin (``settings.HINF_MARGINS``).

The returned γ is that independently computed norm, never a solver's number (which is kept as
``gamma_bound``). A D22 != 0 is removed before synthesis and put back into the controller.

For a loop (:func:`design`), the generalized plant is built from its weights and one plant of its
family (:func:`tuner.freq.statespace.mixed_sensitivity`; W_T may be improper when W_T P is
proper). A weight's pole on the imaginary axis (an integral weight ``1/s``) would be an
undetectable mode: it is moved to ``-settings.HINF_AXIS_SHIFT`` (times the pole's scale) and the
achieved norm is then reported on the true weights. The certificate of an H∞ design is
:func:`tuner.verify.verify` on the loop with its H∞ specs only (stability on every sampled plant,
and ``max_norm`` if the loop sets one): an H∞ design answers to its weights, not to the loop's
QFT specs, which it was not asked to meet; those are judged separately (``qft_certificate``) and
reported, never deciding the status.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from tuner import settings
from tuner.designers.base import Status, Stopwatch, diagnosis
from tuner.errors import SpecError
from tuner.freq.loops import rational_plant
from tuner.freq.statespace import (
    GeneralizedPlant,
    StateSpace,
    balanced_reductions,
    diagonal_balancing,
    hinf_norm,
    mixed_sensitivity,
)
from tuner.spec.design import TF, Design
from tuner.spec.expr import Expression
from tuner.spec.plant import Parameter, UncertainPlant
from tuner.spec.problem import Loop
from tuner.spec.specs import QFTSpecs
from tuner.verify import require_hinf_weights, verify


@dataclass(frozen=True)
class Synthesis:
    """The outcome of :func:`synthesize`.

    Attributes
    ----------
    status
        ``certified`` when the reconstructed closed loop is stable with norm at most
        ``gamma_bound`` (up to ``settings.HINF_ACCEPT_FRACTION`` of its margin),
        ``infeasible`` when no stabilising controller exists (``reason`` says why), ``failed``
        when the solver broke down.
    controller
        The controller ``u = K y`` (None unless certified).
    gamma
        The closed loop's H∞ norm, computed independently of the solver.
    gamma_optimal, gamma_bound
        The solver's optimum γ* and the γ the controller was reconstructed at.
    """

    status: Status
    controller: StateSpace | None = None
    gamma: float = math.inf
    gamma_optimal: float = math.nan
    gamma_bound: float = math.nan
    reason: str | None = None
    attempts: list[dict[str, Any]] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)


# --- the LMIs as affine maps of one variable vector --------------------------------------------


class _Affine:
    """A matrix ``G(x) = mat(F x + f)`` (column-major, ``m x m``) of a variable vector x; the LMI
    it stands for is ``G + G^T`` (so one-sided products need no symmetrising)."""

    def __init__(self, m: int, size: int) -> None:
        self.m, self.size = m, size
        self.F = np.zeros((m * m, size))
        self.f = np.zeros(m * m)

    def add_product(self, left: np.ndarray, right: np.ndarray, columns: slice, basis) -> None:
        """``G += left V right^T`` for the matrix variable ``vec(V) = basis x[columns]``."""
        self.F[:, columns] += np.kron(right, left) @ basis

    def add_scalar(self, M: np.ndarray, column: int) -> None:
        """``G += x[column] M``."""
        self.F[:, column] += M.reshape(-1, order="F")

    def add_constant(self, M: np.ndarray) -> None:
        """``G += M``."""
        self.f += M.reshape(-1, order="F")


def _symmetric_basis(n: int) -> np.ndarray:
    """``E`` with ``vec(V) = E v`` for symmetric V and v its lower-triangle entries."""
    rows, cols = np.tril_indices(n)
    E = np.zeros((n * n, rows.size))
    E[rows + n * cols, np.arange(rows.size)] = 1.0
    E[cols + n * rows, np.arange(rows.size)] = 1.0
    return E


def _unvec(v: np.ndarray, n: int) -> np.ndarray:
    return (_symmetric_basis(n) @ v).reshape(n, n, order="F")


def _null(M: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the null space of M (columns)."""
    if M.shape[0] == 0:
        return np.eye(M.shape[1])
    _, s, vh = np.linalg.svd(M)
    rank = int(np.sum(s > settings.HINF_RANK_RTOL * max(1.0, s[0])))
    return vh[rank:].T


@dataclass(frozen=True)
class _Projected:
    """The data of the two projected LMIs and the coupling, for one generalized plant."""

    n: int
    blocks: dict[str, np.ndarray]
    plant: GeneralizedPlant

    @classmethod
    def of(cls, plant: GeneralizedPlant) -> _Projected:
        return cls(plant.system.order, plant.blocks(), plant)

    def constraints(
        self, size: int, gamma: float | None, slack: int | None
    ) -> tuple[list[_Affine], _Affine]:
        """The R-LMI and S-LMI (``<= 0``, or ``<= -x[slack] I`` when ``slack`` is given) and the
        coupling (``>= 0``) as affine maps of ``x = [vec R; vec S; γ or slack]``; γ fixed when
        given, else ``x[-1]``."""
        b, n = self.blocks, self.n
        nw, nz = b["B1"].shape[1], b["C1"].shape[0]
        k = n * (n + 1) // 2
        E = _symmetric_basis(n)
        last = size - 1
        lmis = []
        for side in ("R", "S"):
            if side == "R":
                N = _null(np.hstack([b["B2"].T, b["D12"].T]))
                T = sla.block_diag(N, np.eye(nw))
                # Rows (x, z, w): [A R + R A^T, R C1^T, B1; C1 R, -γ I, D11; B1^T, D11^T, -γ I].
                U = np.vstack([b["A"], b["C1"], np.zeros((nw, n))])
                coupling = [b["B1"], b["D11"]]
                columns, sizes = slice(0, k), (nz, nw)
            else:
                N = _null(np.hstack([b["C2"], b["D21"]]))
                T = sla.block_diag(N, np.eye(nz))
                # Rows (x, w, z): [A^T S + S A, S B1, C1^T; B1^T S, -γ I, D11^T; C1, D11, -γ I].
                U = np.vstack([b["A"].T, b["B1"].T, np.zeros((nz, n))])
                coupling = [b["C1"].T, b["D11"].T]
                columns, sizes = slice(k, 2 * k), (nw, nz)
            V = np.vstack([np.eye(n), np.zeros((sum(sizes), n))])
            m = T.shape[1]
            lmi = _Affine(m, size)
            # G = U V_var V^T (so G + G^T holds A R + R A^T and the R C1^T, C1 R blocks).
            lmi.add_product(T.T @ U, T.T @ V, columns, E)
            H = np.zeros((n + sum(sizes), n + sum(sizes)))
            H[n + sizes[0] :, :n] = coupling[0].T
            H[n + sizes[0] :, n : n + sizes[0]] = coupling[1].T
            H = T.T @ H @ T
            scale = np.zeros((n + sum(sizes),) * 2)
            scale[n:, n:] = -0.5 * np.eye(sum(sizes))
            scale = T.T @ scale @ T
            lmi.add_constant(H + (gamma * scale if gamma is not None else 0.0))
            if gamma is None:
                lmi.add_scalar(scale, last)
            if slack is not None:  # G + G^T <= -t I  <=>  (G + t I/2) + (...)^T <= 0
                lmi.add_scalar(0.5 * np.eye(m), slack)
            lmis.append(lmi)
        coupled = _Affine(2 * n, size)
        top, bottom = (
            np.vstack([np.eye(n), np.zeros((n, n))]),
            np.vstack([np.zeros((n, n)), np.eye(n)]),
        )
        coupled.add_product(0.5 * top, top, slice(0, k), E)
        coupled.add_product(0.5 * bottom, bottom, slice(k, 2 * k), E)
        off = np.zeros((2 * n, 2 * n))
        off[n:, :n] = np.eye(n)
        coupled.add_constant(off)
        return lmis, coupled


#: An LMI of :func:`_sdp`: the affine map and its sign (-1: ``G + G^T <= 0``, +1: ``>= 0``).
_Constraint = tuple[_Affine, int]


def _sdp(
    size: int, constraints: list[_Constraint], cost: np.ndarray, norm_bound: bool = False
) -> tuple[str, np.ndarray | None]:
    """Minimise ``cost @ x`` over ``x`` (``size`` entries) subject to the LMIs (and, with
    ``norm_bound``, ``||x[:-1]||_2 <= x[-1]``): the solver's status and x (None if unsolved).

    The data enter as constants: a parametrised (DPP) problem compiled once per shape and
    re-solved would skip most of cvxpy's time, but its canonical form left the solver stalling
    on the seed paper's joints where this one does not.
    """
    x = cp.Variable(size)
    found = []
    for lmi, sign in constraints:
        G = cp.reshape(lmi.F @ x + lmi.f, (lmi.m, lmi.m), order="F")
        found.append(G + G.T << 0 if sign < 0 else G + G.T >> 0)
    if norm_bound:
        found.append(cp.norm(x[:-1], 2) <= x[-1])
    problem = cp.Problem(cp.Minimize(cost @ x), found)
    status = _solve(problem)
    if status not in _SOLVED or x.value is None:
        return status, None
    return status, np.array(x.value)


def _solve(problem: cp.Problem) -> str:
    """Solve with Clarabel (``settings.HINF_CLARABEL``); the solver's status, or ``error``.

    cvxpy's warning on an inaccurate solution is silenced: the status is recorded, and every
    controller is judged by the independent check whatever the solver said.
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.CLARABEL, **settings.HINF_CLARABEL)
    except (cp.error.SolverError, ValueError):  # a breakdown, or non-finite data
        return "error"
    return str(problem.status)


#: cvxpy statuses that carry a usable point.
_SOLVED = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


def _minimise_gamma(data: _Projected, bound: float) -> tuple[str, float, np.ndarray, np.ndarray]:
    """SDP 1: least γ with R, S below ``bound`` (keeps the problem bounded). Returns the
    status, γ*, R and S."""
    n = data.n
    k = n * (n + 1) // 2
    lmis, coupled = data.constraints(2 * k + 1, None, None)
    constraints = [(lmi, -1) for lmi in lmis] + [(coupled, 1), *_bounded(n, 2 * k + 1, bound)]
    status, x = _sdp(2 * k + 1, constraints, _unit(2 * k + 1, -1))
    if x is None:
        return status, math.nan, np.zeros((n, n)), np.zeros((n, n))
    return status, float(x[-1]), _unvec(x[:k], n), _unvec(x[k : 2 * k], n)


def _minimise_gamma_within(data: _Projected) -> tuple[str, float, np.ndarray, np.ndarray, float]:
    """SDP 1 within the first bound of ``settings.HINF_BOUNDS`` with which the solver does not
    break down: a bound far above the solution (it only keeps the SDP bounded) can still spoil
    the interior point's scaling. A tighter bound that binds shows as a larger γ*, and every
    controller is judged by the independent check anyway. Returns SDP 1's results and the
    bound."""
    for bound in settings.HINF_BOUNDS:
        status, gamma, R, S = _minimise_gamma(data, bound)
        if status != "error":
            break
    return status, gamma, R, S, bound


def _centre(
    data: _Projected, gamma: float, bound: float, least: float | None
) -> tuple[str, float, np.ndarray, np.ndarray]:
    """SDP 2 at fixed γ: with ``least`` None, R and S with the largest common slack t of the two
    projected LMIs (``<= -t I``); with ``least`` given, the least ``trace(R + S)`` among those with
    slack at least ``least`` (R and S as small as the slack allows: the controller's coupling
    ``R S`` then stays near its bound and the closed-loop Lyapunov matrix well conditioned).
    Returns the status, the slack, R and S."""
    n = data.n
    k = n * (n + 1) // 2
    size = 2 * k + 1
    lmis, coupled = data.constraints(size, gamma, size - 1)
    constraints = [(lmi, -1) for lmi in lmis] + [(coupled, 1), *_bounded(n, size, bound)]
    if least is None:
        cost = -_unit(size, -1)
    else:
        diagonal = np.flatnonzero(np.tril_indices(n)[0] == np.tril_indices(n)[1])
        cost = np.zeros(size)
        cost[diagonal], cost[k + diagonal] = 1.0, 1.0
        floor = _Affine(1, size)  # t - least >= 0, a 1 x 1 LMI
        floor.add_scalar(np.full((1, 1), 0.5), size - 1)
        floor.add_constant(np.full((1, 1), -0.5 * least))
        constraints.append((floor, 1))
    status, x = _sdp(size, constraints, cost)
    if x is None:
        return status, math.nan, np.zeros((n, n)), np.zeros((n, n))
    return status, float(x[-1]), _unvec(x[:k], n), _unvec(x[k : 2 * k], n)


def _unit(size: int, index: int) -> np.ndarray:
    e = np.zeros(size)
    e[index] = 1.0
    return e


def _bounded(n: int, size: int, bound: float) -> list[_Constraint]:
    """``R <= bound I`` and ``S <= bound I``, as ``bound I - V >= 0``."""
    k = n * (n + 1) // 2
    E = _symmetric_basis(n)
    found = []
    for columns in (slice(0, k), slice(k, 2 * k)):
        lmi = _Affine(n, size)
        lmi.add_product(-0.5 * np.eye(n), np.eye(n), columns, E)
        lmi.add_constant(0.5 * bound * np.eye(n))
        found.append((lmi, 1))
    return found


def _closed_lyapunov(sigma: np.ndarray) -> np.ndarray:
    """X_cl for balanced ``R = S = diag(sigma)``: ``[S N; N^T Z]`` with inverse ``[R *; * *]``.

    Per state ``[s n; n z]`` with ``n^2/z = s - 1/r = sigma - 1/sigma``; ``z = sigma`` and ``n =
    sqrt(sigma^2 - 1)`` make each 2x2 block as well conditioned as the coupling allows. States
    with ``sigma^2 - 1 <= settings.HINF_ORDER_RTOL`` (the coupling tight, ``R S = I`` there) need
    no controller state: the controller's order is the number of the others.
    """
    excess = sigma**2 - 1.0
    keep = np.flatnonzero(excess > settings.HINF_ORDER_RTOL * max(1.0, float(excess.max())))
    n, k = sigma.size, keep.size
    N = np.zeros((n, k))
    N[keep, np.arange(k)] = np.sqrt(excess[keep])
    return np.block([[np.diag(sigma), N], [N.T, np.diag(sigma[keep])]])


def _controller_lmi(
    plant: GeneralizedPlant, X: np.ndarray, gamma: float, strict: float
) -> tuple[str, StateSpace | None]:
    """SDP 3: the controller of least Frobenius norm satisfying the bounded-real lemma with the
    closed-loop Lyapunov matrix X fixed, at γ (affine in ``Omega = [AK BK; CK DK]``; the
    controller's order is X's size less the plant's)."""
    b = plant.blocks()
    n, nw, nu, nz, ny = plant.system.order, plant.nw, plant.nu, plant.nz, plant.ny
    k = X.shape[0] - n
    zeros = np.zeros
    A0 = sla.block_diag(b["A"], zeros((k, k)))
    Bb = np.block([[zeros((n, k)), b["B2"]], [np.eye(k), zeros((k, nu))]])
    Cb = np.block([[zeros((k, n)), np.eye(k)], [b["C2"], zeros((ny, k))]])
    B0 = np.vstack([b["B1"], zeros((k, nw))])
    C0 = np.hstack([b["C1"], zeros((nz, k))])
    D12b = np.hstack([zeros((nz, k)), b["D12"]])
    D21b = np.vstack([zeros((k, nw)), b["D21"]])
    # Congruence with diag(X^-1/2, I, I): the closed loop in coordinates where its Lyapunov
    # matrix is I (exactly equivalent, and the SDP's data no longer spans X's condition number).
    w, V = np.linalg.eigh(X)
    if not (np.all(np.isfinite(w)) and w[0] > 0):
        return "singular Lyapunov matrix", None
    root, inverse_root = (V * np.sqrt(w)) @ V.T, (V / np.sqrt(w)) @ V.T
    A0, Bb, B0 = root @ A0 @ inverse_root, root @ Bb, root @ B0
    Cb, C0 = Cb @ inverse_root, C0 @ inverse_root
    m = n + k + nw + nz
    size = (k + nu) * (k + ny)
    lmi = _Affine(m, size + 1)
    # Rows (x_cl, w, z); G + G^T is the bounded-real-lemma matrix of the closed loop.
    left = np.vstack([Bb, zeros((nw, k + nu)), D12b])
    right = np.vstack([Cb.T, D21b.T, zeros((nz, k + ny))])
    lmi.add_product(left, right, slice(0, size), np.eye(size))
    G0 = zeros((m, m))
    c = n + k
    G0[:c, :c] = A0
    G0[c : c + nw, :c] = B0.T
    G0[c + nw :, :c] = C0
    G0[c + nw :, c : c + nw] = b["D11"]
    G0[c:, c:] -= 0.5 * gamma * np.eye(nw + nz)
    # Strictly inside (by ``strict``): a controller on the lemma's boundary would be as likely to
    # miss γ as to meet it, by the solver's tolerance.
    lmi.add_constant(G0 + 0.5 * strict * np.eye(m))
    status, x = _sdp(size + 1, [(lmi, -1)], _unit(size + 1, -1), norm_bound=True)
    if x is None:
        return status, None
    omega = x[:size].reshape(k + nu, k + ny, order="F")
    return status, StateSpace(omega[:k, :k], omega[:k, k:], omega[k:, :k], omega[k:, k:])


# --- coordinates ----------------------------------------------------------------------------


def _lqg_balancing(plant: GeneralizedPlant) -> np.ndarray:
    """``x = T x_new`` making the H2 control and filter Riccati solutions equal and diagonal
    (regularised when D12 or D21 is rank deficient); the identity where they do not exist."""
    b = plant.blocks()
    n = plant.system.order
    reg = settings.HINF_RICCATI_REGULARISATION
    try:
        Rc = b["D12"].T @ b["D12"]
        Rc = Rc + reg * max(1.0, np.abs(Rc).max()) * np.eye(Rc.shape[0])
        Xc = sla.solve_continuous_are(
            b["A"], b["B2"], b["C1"].T @ b["C1"] + reg * np.eye(n), Rc, s=b["C1"].T @ b["D12"]
        )
        Rf = b["D21"] @ b["D21"].T
        Rf = Rf + reg * max(1.0, np.abs(Rf).max()) * np.eye(Rf.shape[0])
        Yf = sla.solve_continuous_are(
            b["A"].T, b["C2"].T, b["B1"] @ b["B1"].T + reg * np.eye(n), Rf, s=b["B1"] @ b["D21"].T
        )
        return _balance_pair(Yf, Xc)
    except (np.linalg.LinAlgError, ValueError):
        return np.eye(n)


def _balance_pair(R: np.ndarray, S: np.ndarray) -> np.ndarray:
    """``x = T x_new`` with ``T^-1 R T^-T = T^T S T`` diagonal (R, S positive definite)."""
    L = np.linalg.cholesky(0.5 * (R + R.T))
    w, U = np.linalg.eigh(L.T @ S @ L)
    if not np.all(w > 0):
        raise np.linalg.LinAlgError("not positive definite")
    return L @ U * w**-0.25


# --- synthesis ------------------------------------------------------------------------------


def unstabilisable_modes(plant: GeneralizedPlant) -> list[str]:
    """The modes with ``Re >= 0`` that u cannot move or y cannot see (PBH eigenvector tests:
    a left eigenvector orthogonal to B2, a right one in the null space of C2): each makes every
    controller fail. Empty when there is none."""
    if plant.system.order == 0:
        return []
    b = plant.transformed(diagonal_balancing(plant.system)).blocks()
    A = b["A"]
    found = []
    for name, M, side, signal in (
        ("stabilisable", A.T, b["B2"].T, "u"),
        ("detectable", A, b["C2"], "y"),
    ):
        eigenvalues, V = np.linalg.eig(M)
        for p, v in zip(eigenvalues, V.T, strict=True):
            if p.real < -settings.STABILITY_RTOL * max(1.0, abs(p)):
                continue
            reach = np.linalg.norm(side @ v) / max(np.linalg.norm(side), np.finfo(float).tiny)
            if reach <= settings.HINF_RANK_RTOL:
                found.append(f"the mode at s = {p:.6g} is not {name} from {signal}")
    return sorted(set(found))


def synthesize(
    plant: GeneralizedPlant,
    *,
    margins: tuple[float, ...] = settings.HINF_MARGINS,
    watch: Stopwatch | None = None,
) -> Synthesis:
    """γ-optimal full-order H∞ controller of a generalized plant (see the module docstring).

    Parameters
    ----------
    plant
        The generalized plant (sizes nw, nu, nz, ny).
    margins
        Relative margins above the optimum γ* at which the controller is reconstructed, tried in
        order until the independent check accepts one.
    watch
        A stopwatch to time the stages in (a new one when None).

    Returns
    -------
    Synthesis
        Status, controller, the achieved norm (independent) and the solver's γ*, γ_r.
    """
    watch = watch or Stopwatch()
    attempts: list[dict[str, Any]] = []
    with watch.stage("checks"):
        blocked = unstabilisable_modes(plant)
    if blocked:
        return Synthesis(Status.INFEASIBLE, reason="; ".join(blocked), timings=watch.totals())
    b = plant.blocks()
    d22 = b["D22"]
    # Synthesise for D22 = 0 (y0 = y - D22 u), and close that loop around the result.
    zero_d22 = _with_d22(plant, np.zeros_like(d22))
    with watch.stage("scaling"):
        scaled = zero_d22.transformed(_lqg_balancing(zero_d22))
    with watch.stage("sdp_gamma"):
        status, gamma_opt, data, size = _least_gamma(scaled, attempts)
    if status not in _SOLVED:
        infeasible = status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE)
        return Synthesis(
            Status.INFEASIBLE if infeasible else Status.FAILED,
            reason=f"the γ-minimisation SDP returned {status}",
            attempts=attempts,
            timings=watch.totals(),
        )
    floor = settings.HINF_GAMMA_FLOOR * max(1.0, _scale(plant))
    bound = settings.HINF_CENTRE_BOUND * size
    for margin in margins:
        gamma_r = gamma_opt * (1.0 + margin) + floor
        for candidate in _centred(data, gamma_r, bound, watch):
            attempt: dict[str, Any] = {"margin": margin, "gamma_bound": gamma_r, **candidate.note}
            attempts.append(attempt)
            if candidate.plant is None:
                continue
            X = _closed_lyapunov(candidate.sigma)
            for fraction in settings.HINF_STRICT_FRACTIONS:
                with watch.stage("reconstruction"):
                    strict = fraction * (gamma_r - gamma_opt)
                    status, controller = _controller_lmi(candidate.plant, X, gamma_r, strict)
                attempt.setdefault("controller", []).append(status)
                if controller is None:
                    continue
                controller = _restore_d22(controller, d22)
                with watch.stage("check"):
                    achieved, frequency = hinf_norm(plant.closed_loop(controller))
                attempt.update(gamma=achieved, frequency=frequency, order=controller.order)
                if achieved <= gamma_r + settings.HINF_ACCEPT_FRACTION * (gamma_r - gamma_opt):
                    return Synthesis(
                        Status.CERTIFIED, controller, achieved, gamma_opt, gamma_r, None,
                        attempts, watch.totals(),
                    )  # fmt: skip
    return Synthesis(
        Status.FAILED,
        gamma_optimal=gamma_opt,
        reason="no reconstructed controller passed the closed-loop check",
        attempts=attempts,
        timings=watch.totals(),
    )


@dataclass(frozen=True)
class _Centred:
    """R = S = diag(sigma) in the coordinates of ``plant`` (None when the SDP failed)."""

    plant: GeneralizedPlant | None
    sigma: np.ndarray | None
    note: dict[str, Any]


def _centred(data: _Projected, gamma: float, bound: float, watch: Stopwatch):
    """Strictly feasible R, S at γ, one candidate at a time (each tried before the next is
    computed): the point of largest common slack t of the projected LMIs (R, S below ``bound``);
    then the least ``trace(R + S)`` keeping
    ``settings.HINF_SLACK_FRACTION t`` of that slack (smaller R, S: a better-conditioned
    closed-loop Lyapunov matrix, where the first point's gives a reconstruction SDP the solver
    cannot finish). Each candidate comes in the coordinates where its R = S is diagonal."""
    with watch.stage("sdp_centre"):
        status, slack, R, S = _centre(data, gamma, bound, None)
    if status not in _SOLVED or not slack > 0 or not (_positive(R) and _positive(S)):
        yield _Centred(None, None, {"centre": status})
        return
    yield _balanced(data.plant, R, S, {"centre": status, "slack": slack})
    with watch.stage("sdp_centre"):
        status, _, R, S = _centre(data, gamma, bound, settings.HINF_SLACK_FRACTION * slack)
    note = {"centre": f"least trace: {status}"}
    if status not in _SOLVED or not (_positive(R) and _positive(S)):
        yield _Centred(None, None, note)
        return
    yield _balanced(data.plant, R, S, note)


def _balanced(plant: GeneralizedPlant, R: np.ndarray, S: np.ndarray, note: dict) -> _Centred:
    T = _balance_pair(R, S)
    Ti = np.linalg.inv(T)
    sigma = np.sqrt(np.abs(np.diag(Ti @ R @ Ti.T) * np.diag(T.T @ S @ T)))
    return _Centred(plant.transformed(T), sigma, note)


def _least_gamma(
    plant: GeneralizedPlant, attempts: list[dict[str, Any]]
) -> tuple[str, float, _Projected, float]:
    """SDP 1, repeated in the coordinates its last solution balances (R = S diagonal), up to
    ``settings.HINF_GAMMA_PASSES`` times, while the solver calls its solution inaccurate and γ*
    improves by at least ``settings.HINF_GAMMA_PASS_RTOL``: the first coordinates (LQG-balanced)
    depend on a regularisation where w or z does not reach a mode, and the solver can stall far
    from the optimum there (9.0 instead of 4.78 on the seed paper's joint 1). The best pass is
    kept, with the size of its R and S (the centring SDPs are bounded by a multiple of it)."""
    best: tuple[str, float, _Projected, float] | None = None
    data = _Projected.of(plant)
    for _ in range(settings.HINF_GAMMA_PASSES):
        status, gamma, R, S, bound = _minimise_gamma_within(data)
        attempts.append({"sdp": "least gamma", "status": status, "gamma": gamma, "bound": bound})
        if status not in _SOLVED:
            break
        improved = best is None or gamma < best[1] * (1.0 - settings.HINF_GAMMA_PASS_RTOL)
        if best is None or gamma < best[1]:
            best = (status, gamma, data, float(max(np.abs(R).max(), np.abs(S).max())))
        # A pass the solver calls accurate is final; an inaccurate one may have stalled.
        if status == cp.OPTIMAL or not improved or not (_positive(R) and _positive(S)):
            break
        data = _Projected.of(data.plant.transformed(_balance_pair(R, S)))
    return best if best is not None else (status, math.nan, data, math.nan)


def _positive(M: np.ndarray) -> bool:
    return bool(np.all(np.linalg.eigvalsh(0.5 * (M + M.T)) > 0))


def _scale(plant: GeneralizedPlant) -> float:
    """A size of the plant's feedthrough (the absolute floor of γ margins is relative to it)."""
    return float(np.abs(plant.blocks()["D11"]).max(initial=0.0))


def _with_d22(plant: GeneralizedPlant, d22: np.ndarray) -> GeneralizedPlant:
    A, B, C, D = plant.system.matrices()
    D = D.copy()
    D[plant.nz :, plant.nw :] = d22
    return GeneralizedPlant(StateSpace(A, B, C, D), plant.nw, plant.nu, plant.nz, plant.ny)


def _restore_d22(controller: StateSpace, d22: np.ndarray) -> StateSpace:
    """K = (I + K0 D22)^-1 K0: the controller of ``y0 = y - D22 u`` rewritten for y."""
    if not np.any(d22):
        return controller
    AK, BK, CK, DK = controller.matrices()
    Z = np.linalg.inv(np.eye(DK.shape[0]) + DK @ d22)
    return StateSpace(AK - BK @ d22 @ Z @ CK, BK - BK @ d22 @ Z @ DK, Z @ CK, Z @ DK)


# --- the designer of a loop -------------------------------------------------------------------


def design(
    loop: Loop,
    *,
    plant: str | Mapping[str, float] = "nominal",
    order: int | None = None,
    margins: tuple[float, ...] = settings.HINF_MARGINS,
) -> Design:
    """Mixed-sensitivity H∞ design of ``loop`` from its ``[hinf]`` weights.

    Parameters
    ----------
    loop
        The loop; it needs at least one of W_S, W_U, W_T.
    plant
        The plant of the family to synthesise for: ``"nominal"`` or parameter values (missing
        names take their nominal values; the point must lie in the box).
    order
        Reduce the controller to this many states (balanced truncation or residualisation,
        whichever gives the lower achieved norm with a stable loop); None keeps the full order.
    margins
        See :func:`synthesize`.

    Returns
    -------
    Design
        ``method = "hinf"``; ``status`` certified when the reconstructed loop passed its check
        and the certificate of the loop's H∞ specs passed (closed-loop stability on every
        sampled plant and ``max_norm`` if set), infeasible with ``info["diagnosis"]`` when not,
        failed when the solver broke down. ``info`` holds ``gamma`` (the achieved norm on the
        synthesis plant with the true weights, computed by :func:`tuner.verify.verify`),
        ``gamma_bound`` and ``gamma_optimal`` (the solver's), ``order``, ``worst_case_norm``
        over the certificate's plant samples, ``plant``, ``weights``, ``certificate``,
        ``qft_certificate`` (reported only) and ``timings``.
    """
    watch = Stopwatch()
    with watch.stage("formulation"):
        point = _plant_point(loop, plant)
        plant_tf = _plant_tf(loop, point)
        weights, shifts = _weights(loop)
        generalized = _located(lambda: mixed_sensitivity(plant_tf, **weights), loop)
    result = synthesize(generalized, margins=margins, watch=watch)
    info: dict[str, Any] = {
        "plant": {"parameters": point, "transfer_function": plant_tf.to_dict()},
        "weights": {k: v.to_dict() for k, v in weights.items() if v is not None},
        "weight_shifts": shifts,
        "gamma_optimal": result.gamma_optimal,
        "gamma_bound": result.gamma_bound,
        "synthesis": {
            "attempts": result.attempts,
            "generalized_plant_order": generalized.system.order,
        },
    }
    if result.status is not Status.CERTIFIED:
        info["diagnosis"] = [{"spec": "synthesis", "reason": result.reason}]
        info["timings"] = watch.totals()
        return Design(
            _NO_CONTROLLER, method="hinf", loop=loop.name, status=str(result.status), info=info
        )
    controller = result.controller
    info["full_order"] = controller.order
    info["gamma_full_order"] = result.gamma
    if order is not None and order < controller.order:
        with watch.stage("reduction"):
            controller, reduction = _reduce(generalized, controller, order)
        info["reduction"] = reduction
        if controller is None:
            info["diagnosis"] = [{"spec": "reduction", "reason": reduction["reason"]}]
            info["timings"] = watch.totals()
            return Design(
                _NO_CONTROLLER,
                method="hinf",
                loop=loop.name,
                status=str(Status.INFEASIBLE),
                info=info,
            )
    tf = controller.tf()
    record = Design(tf, method="hinf", loop=loop.name)
    with watch.stage("certificate"):
        hinf_loop = dataclasses.replace(loop, qft=QFTSpecs())
        certificate = verify(hinf_loop, record)
        at_plant = verify(_fixed_plant(hinf_loop, point), record, random_samples=0)
        qft = verify(loop, record) if loop.qft.magnitudes or loop.qft.tracking else None
    norm = certificate.spec("hinf_norm")
    info.update(
        gamma=at_plant.spec("hinf_norm").value,
        gamma_statespace=hinf_norm(generalized.closed_loop(controller))[0],
        order=controller.order,
        worst_case_norm={
            "value": norm.value,
            "frequency": norm.frequency,
            "parameters": norm.parameters,
        },
        certificate=certificate.to_dict(),
    )
    if qft is not None:
        info["qft_certificate"] = {
            "passed": qft.passed,
            "margins_db": {s.name: s.margin_db for s in qft.specs if s.passed is not None},
        }
    status = Status.CERTIFIED if certificate.passed else Status.INFEASIBLE
    if status is Status.INFEASIBLE:
        info["diagnosis"] = diagnosis(certificate)
    info["timings"] = watch.totals()
    return Design(tf, method="hinf", loop=loop.name, status=str(status), info=info)


#: The controller of a record without one (synthesis found none): zero, so the record stays a
#: valid design file; ``status`` and ``diagnosis`` say why.
_NO_CONTROLLER = TF((0.0,), (1.0,))


def _plant_point(loop: Loop, plant: str | Mapping[str, float]) -> dict[str, float]:
    """The parameter values of the synthesis plant (validated against the box)."""
    family = loop.plant
    if plant == "nominal":
        return dict(family.nominal)
    if isinstance(plant, str) or not isinstance(plant, Mapping):
        raise SpecError("plant", expected="'nominal' or parameter values", got=plant)
    samples = family.points([plant])
    if not family.contains(samples)[0]:
        box = {p.name: [p.low, p.high] for p in family.parameters}
        raise SpecError(
            f"the synthesis plant lies outside loop {loop.name!r}'s box",
            expected=f"values in {box}",
            got=dict(plant),
        )
    return samples.point(0)


def _plant_tf(loop: Loop, point: dict[str, float]) -> TF:
    """The plant at ``point`` (a dead time by its Padé approximant)."""
    value = loop.plant.evaluate(loop.plant.points([point]))
    num, den = rational_plant(value)
    return TF(tuple(num[0].tolist()), tuple(den[0].tolist()))


def _weights(loop: Loop) -> tuple[dict[str, TF | None], list[dict[str, Any]]]:
    """W_S, W_U, W_T as transfer functions, poles on the imaginary axis shifted into the left
    half plane (each shift listed)."""
    require_hinf_weights(loop)
    hinf = loop.hinf
    weights, shifts = {}, []
    for name in ("WS", "WU", "WT"):
        expression: Expression | None = getattr(hinf, name)
        if expression is None:
            weights[name] = None
            continue
        tf = TF.from_expression(expression)
        poles = np.roots(tf.den) if len(tf.den) > 1 else np.zeros(0)
        scale = np.maximum(1.0, np.abs(poles))
        axis = np.abs(poles.real) <= settings.HINF_WEIGHT_AXIS_RTOL * scale
        if np.any(axis):
            moved = np.where(axis, -settings.HINF_AXIS_SHIFT * scale + 1j * poles.imag, poles)
            den = np.real(np.poly(moved)) * tf.den[0]
            shifts += [
                {"weight": name, "pole": [p.real, p.imag], "moved_to": [q.real, q.imag]}
                for p, q in zip(poles[axis], moved[axis], strict=True)
            ]
            tf = TF(tf.num, tuple(den.tolist()))
        weights[name] = tf
    return weights, shifts


def _located(build, loop: Loop) -> GeneralizedPlant:
    """Build the generalized plant; a weight's error names its key in the problem file."""
    try:
        return build()
    except SpecError as exc:
        key = f"loops.{loop.name}.hinf.{exc.key}" if exc.key else f"loops.{loop.name}"
        raise SpecError(exc.detail, key=key, expected=exc.expected, got=exc.got) from None


def _fixed_plant(loop: Loop, point: dict[str, float]) -> Loop:
    """The loop with its plant family shrunk to the one plant at ``point``."""
    family = loop.plant
    fixed = tuple(Parameter(p.name, point[p.name], point[p.name]) for p in family.parameters)
    nominal = tuple((p.name, point[p.name]) for p in family.parameters)
    return dataclasses.replace(loop, plant=UncertainPlant(family.expression, fixed, nominal))


def _reduce(
    plant: GeneralizedPlant, controller: StateSpace, order: int
) -> tuple[StateSpace | None, dict[str, Any]]:
    """The reduction of ``controller`` to ``order`` states with the least achieved norm among
    those whose loop with ``plant`` is stable (None with a reason if there is none)."""
    try:
        candidates = balanced_reductions(controller, order)
    except SpecError as exc:
        return None, {"order": order, "reason": exc.detail}
    scored = {}
    for name, candidate in candidates.items():
        scored[name] = hinf_norm(plant.closed_loop(candidate))[0]
    finite = {k: v for k, v in scored.items() if math.isfinite(v)}
    report: dict[str, Any] = {"order": order, "full_order": controller.order, "norms": scored}
    if not finite:
        report["reason"] = f"every reduction to order {order} destabilises the loop"
        return None, report
    best = min(finite, key=finite.get)
    report["method"] = best
    return candidates[best], report
