"""The LMI route: γ-optimal synthesis by the projected LMIs of Gahinet & Apkarian (1994).

For the generalized plant ``x' = A x + B1 w + B2 u, z = C1 x + D11 w + D12 u, y = C2 x + D21 w``
(D22 = 0) a controller of the plant's order with ``||T_zw||_inf < γ`` exists if and only if
symmetric R, S satisfy

    N_R^T [A R + R A^T, R C1^T, B1; C1 R, -γ I, D11; B1^T, D11^T, -γ I] N_R < 0,
    N_S^T [A^T S + S A, S B1, C1^T; B1^T S, -γ I, D11^T; C1, D11, -γ I] N_S < 0,
    [R I; I S] >= 0,

with N_R (N_S) a basis of the null space of ``[B2^T D12^T]`` (``[C2 D21]``), padded with an
identity on the last block (Gahinet & Apkarian, Int. J. Robust Nonlinear Control 4, 1994;
Iwasaki & Skelton, Automatica 30, 1994). Everything is linear in (R, S, γ). No rank assumption
on D12 is needed (singular problems are solved as they stand), nor any on the imaginary axis: a
plant integrator (stabilisable and detectable) is handled as it is.

**States the controller can rebuild exactly.** Where D21 has full column rank, w is known from
y once x is, and an estimator fed ``ŵ = D21^+ (y - C2 x̂)`` has an error that w does not drive
(:class:`_Filter`). Every stable mode of that error, and every state measured without noise, then
has S unbounded at the optimum: an SDP that reaches for it is ill conditioned (γ* 3 % high on
Skogestad & Postlethwaite's Example 2.11 in scaled coordinates, and a different 3 % under
another BLAS kernel). SDP 1 poses the S side in that limit, on the remaining modes only, and its
optimum is then accurate (within 1e-6 of SB10AD's on the seed paper's joints).

The steps:

1. **Least γ** (SDP 1, :mod:`tuner.designers.hinf.sdp`) with R and S bounded
   (``settings.HINF_LMI_BOUNDS``: the first with which the solver does not break down), then once
   more in the coordinates its solution balances; the better optimum γ* is kept.
2. **γ_r** is the first point of the γ grid (:class:`~tuner.designers.hinf.scaling.GammaGrid`)
   at or above ``γ* (1 + margin)``: a rule whose outcome does not move with the last digits of
   γ*, so neither does anything built at γ_r.
3. **Reconstruction in closed form**: the central controller at γ_r
   (:func:`tuner.designers.hinf.riccati.central_controller`, on the plant as it stands where it
   is regular, else minimally regularised). The Riccati equations at a γ clear of the optimum
   are well conditioned, and the controller is a function of the data with no solver's
   tolerance in it: the same under any BLAS kernel to 1e-9 on the case set, where an SDP's
   reconstruction moved by 1e-4 to 1e-3.
4. **Otherwise by LMIs** (where no posing of the Riccati equations admits γ_r): centring (SDP 2)
   at γ_r, R, S with the largest common slack of the projected LMIs, then those of least
   ``trace(R + S)`` keeping a fraction of it; reconstruction in the coordinates where
   ``R = S = diag(sigma)``: the closed-loop Lyapunov matrix is ``X_cl = [S N; N^T Z]`` with
   ``N N^T = S - R^-1`` per state; states whose coupling is tight (``sigma ~ 1``, a clear gap
   below the others: ``settings.HINF_ORDER_GAP``) need no controller state; SDP 3 solves the
   bounded-real lemma for ``[AK BK; CK DK]`` with X_cl fixed (after the congruence that makes it
   the identity) for the controller of least norm strictly inside its boundary.
5. Each controller is judged by the caller's independent check (the closed loop's poles and its
   H∞ norm on the unscaled plant); a controller that fails it is followed by the next variant,
   then by a larger margin (``settings.HINF_MARGINS``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from tuner import settings
from tuner.designers.base import Stopwatch
from tuner.designers.hinf import riccati, sdp
from tuner.designers.hinf.scaling import GammaGrid, Outcome, balance_pair
from tuner.lti.statespace import GeneralizedPlant, StateSpace


def symmetric_basis(n: int) -> np.ndarray:
    """``E`` with ``vec(V) = E v`` for symmetric V and v its lower-triangle entries."""
    rows, cols = np.tril_indices(n)
    E = np.zeros((n * n, rows.size))
    E[rows + n * cols, np.arange(rows.size)] = 1.0
    E[cols + n * rows, np.arange(rows.size)] = 1.0
    return E


def _unvec(v: np.ndarray, n: int) -> np.ndarray:
    return (symmetric_basis(n) @ v).reshape(n, n, order="F")


def _null(M: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the null space of M (columns)."""
    if M.shape[0] == 0:
        return np.eye(M.shape[1])
    _, s, vh = np.linalg.svd(M)
    rank = int(np.sum(s > settings.HINF_RANK_RTOL * max(1.0, s[0])))
    return vh[rank:].T


def _at_most(order: int, size: int, columns: slice, bound: float) -> sdp.Constraint:
    """``V <= bound I`` for the symmetric variable V in ``x[columns]``, as ``bound I - V >= 0``."""
    lmi = sdp.Affine(order, size)
    lmi.add_product(-0.5 * np.eye(order), np.eye(order), columns, symmetric_basis(order))
    lmi.add_constant(0.5 * bound * np.eye(order))
    return lmi, 1


def _unit(size: int, index: int) -> np.ndarray:
    e = np.zeros(size)
    e[index] = 1.0
    return e


@dataclass(frozen=True)
class _Filter:
    """How the S side is posed.

    In general S is an n x n variable of the projected S-LMI. Where D21 has full column rank,
    ``w = D21^+ (y - C2 x)`` on the measurement's range, and an estimator driven by
    ``ŵ = D21^+ (y - C2 x̂)`` has the error dynamics ``e' = (Ã - L C̃2) e`` with ``Ã = A + B1 W``,
    ``W = -D21^+ C2``, ``C̃2 = (I - D21 D21^+) C2`` (the states measured without noise): w does
    not drive the error. When the kernel V of C̃2 is Ã-invariant (every plant of
    :func:`tuner.freq.statespace.mixed_sensitivity`), S is unbounded at the optimum on the
    measured states and on the stable modes of Ã on V, and in that limit only the other modes
    keep a finite S: with U an orthonormal basis of their invariant subspace (``Ã U = U T11``),
    the S-LMI becomes

        [T11^T S_u + S_u T11 - γ W_u^T W_u, C_u^T; C_u, -γ I] < 0,

    with ``W_u = W U`` and ``C_u = (C1 + D11 W) U``,

    and the coupling ``[R U; U^T S_u] >= 0`` (R >= U S_u^-1 U^T): the Schur complement of S's
    other block, taken to infinity, exactly. With no such modes the S side is vacuous.
    """

    #: Order of the S variable (n in general, the modes left when reduced).
    order: int
    #: n x order: the coupling is ``[R embed; embed^T S] >= 0``.
    embed: np.ndarray
    reduced: bool
    #: Reduced: T11, W_u, C_u; full: the projection T.
    data: dict[str, np.ndarray]

    @classmethod
    def of(cls, b: dict[str, np.ndarray]) -> _Filter:
        reduced = cls.reduction(b)
        return reduced if reduced is not None else cls.full(b)

    @classmethod
    def full(cls, b: dict[str, np.ndarray]) -> _Filter:
        n, nz = b["A"].shape[0], b["C1"].shape[0]
        N = _null(np.hstack([b["C2"], b["D21"]]))
        return cls(n, np.eye(n), False, {"T": sla.block_diag(N, np.eye(nz))})

    @classmethod
    def reduction(cls, b: dict[str, np.ndarray]) -> _Filter | None:
        """The reduced S side, or None where it does not apply."""
        A, B1, C1, C2, D11, D21 = (b[k] for k in ("A", "B1", "C1", "C2", "D11", "D21"))
        n = A.shape[0]
        ny, nw = D21.shape
        if nw > ny or n == 0:
            return None
        singular = np.linalg.svd(D21, compute_uv=False)
        if singular.min() <= settings.HINF_RANK_RTOL * max(1.0, singular.max()):
            return None
        pinv = np.linalg.pinv(D21)
        W = -pinv @ C2
        At = A + B1 @ W
        V = _null((np.eye(ny) - D21 @ pinv) @ C2)
        scale = max(1.0, float(np.abs(At).max()))
        if np.abs(At @ V - V @ (V.T @ At @ V)).max(initial=0.0) > settings.HINF_RANK_RTOL * scale:
            return None
        band = settings.HINF_AXIS_BAND

        def unstable(re: float, im: float) -> bool:  # or on the axis up to the band
            return not re < -band * max(1.0, math.hypot(re, im))

        try:
            T, Q, k = sla.schur(V.T @ At @ V, output="real", sort=unstable)
        except np.linalg.LinAlgError:  # a mode at the stability criterion's edge
            return None
        U = V @ Q[:, :k]
        data = {"T11": T[:k, :k], "W_u": W @ U, "C_u": (C1 + D11 @ W) @ U}
        return cls(k, U, True, data)


@dataclass(frozen=True)
class _Projected:
    """The data of the two projected LMIs and the coupling, for one generalized plant."""

    n: int
    blocks: dict[str, np.ndarray]
    plant: GeneralizedPlant
    filter: _Filter

    @classmethod
    def of(cls, plant: GeneralizedPlant) -> _Projected:
        blocks = plant.blocks()
        return cls(plant.system.order, blocks, plant, _Filter.of(blocks))

    @property
    def k(self) -> int:
        """Free entries of R."""
        return self.n * (self.n + 1) // 2

    @property
    def ks(self) -> int:
        """Free entries of the S variable."""
        return self.filter.order * (self.filter.order + 1) // 2

    @property
    def size(self) -> int:
        """Entries of ``x = [vec R; vec S; γ or slack]``."""
        return self.k + self.ks + 1

    def _r_lmi(self, size: int) -> tuple[sdp.Affine, np.ndarray]:
        """The R-LMI's linear part in R, and its γ coefficient (rows (x, z, w))."""
        b, n = self.blocks, self.n
        nw, nz = b["B1"].shape[1], b["C1"].shape[0]
        N = _null(np.hstack([b["B2"].T, b["D12"].T]))
        T = sla.block_diag(N, np.eye(nw))
        # [A R + R A^T, R C1^T, B1; C1 R, -γ I, D11; B1^T, D11^T, -γ I].
        U = np.vstack([b["A"], b["C1"], np.zeros((nw, n))])
        V = np.vstack([np.eye(n), np.zeros((nz + nw, n))])
        lmi = sdp.Affine(T.shape[1], size)
        lmi.add_product(T.T @ U, T.T @ V, slice(0, self.k), symmetric_basis(n))
        H = np.zeros((n + nz + nw,) * 2)
        H[n + nz :, :n] = b["B1"].T
        H[n + nz :, n : n + nz] = b["D11"].T
        lmi.add_constant(T.T @ H @ T)
        scale = np.zeros((n + nz + nw,) * 2)
        scale[n:, n:] = -0.5 * np.eye(nz + nw)
        return lmi, T.T @ scale @ T

    def _s_lmi(self, size: int) -> tuple[sdp.Affine, np.ndarray] | None:
        """The S-LMI's linear part in S and its γ coefficient (None when it is vacuous)."""
        b, n, f = self.blocks, self.n, self.filter
        columns = slice(self.k, self.k + self.ks)
        nz = b["C1"].shape[0]
        if f.reduced:
            k = f.order
            if k == 0:
                return None
            T11, W, C = f.data["T11"], f.data["W_u"], f.data["C_u"]
            lmi = sdp.Affine(k + nz, size)
            # [T11^T S + S T11 - γ W^T W, C^T; C, -γ I].
            left = np.vstack([T11.T, np.zeros((nz, k))])
            right = np.vstack([np.eye(k), np.zeros((nz, k))])
            lmi.add_product(left, right, columns, symmetric_basis(k))
            H = np.zeros((k + nz,) * 2)
            H[k:, :k] = C
            lmi.add_constant(H)
            scale = sla.block_diag(-0.5 * W.T @ W, -0.5 * np.eye(nz))
            return lmi, scale
        T, nw = f.data["T"], b["B1"].shape[1]
        # [A^T S + S A, S B1, C1^T; B1^T S, -γ I, D11^T; C1, D11, -γ I], rows (x, w, z).
        U = np.vstack([b["A"].T, b["B1"].T, np.zeros((nz, n))])
        V = np.vstack([np.eye(n), np.zeros((nw + nz, n))])
        lmi = sdp.Affine(T.shape[1], size)
        lmi.add_product(T.T @ U, T.T @ V, columns, symmetric_basis(n))
        H = np.zeros((n + nw + nz,) * 2)
        H[n + nw :, :n] = b["C1"]
        H[n + nw :, n : n + nw] = b["D11"]
        lmi.add_constant(T.T @ H @ T)
        scale = np.zeros((n + nw + nz,) * 2)
        scale[n:, n:] = -0.5 * np.eye(nw + nz)
        return lmi, T.T @ scale @ T

    def constraints(self, gamma: float | None, slack: bool) -> list[sdp.Constraint]:
        """The R-LMI and S-LMI (``<= 0``, or ``<= -x[-1] I`` with ``slack``) and the coupling
        (``>= 0``) as affine maps of ``x = [vec R; vec S; γ or slack]`` (γ fixed when given,
        else ``x[-1]``)."""
        size = self.size
        found: list[sdp.Constraint] = []
        for part in (self._r_lmi(size), self._s_lmi(size)):
            if part is None:
                continue
            lmi, scale = part
            if gamma is None:
                lmi.add_scalar(scale, size - 1)
            else:
                lmi.add_constant(gamma * scale)
            if slack:  # G + G^T <= -t I  <=>  (G + t I/2) + (...)^T <= 0
                lmi.add_scalar(0.5 * np.eye(lmi.m), size - 1)
            found.append((lmi, -1))
        n, ns, E = self.n, self.filter.order, self.filter.embed
        coupled = sdp.Affine(n + ns, size)
        top = np.vstack([np.eye(n), np.zeros((ns, n))])
        bottom = np.vstack([np.zeros((n, ns)), np.eye(ns)])
        coupled.add_product(0.5 * top, top, slice(0, self.k), symmetric_basis(n))
        if ns:
            coupled.add_product(
                0.5 * bottom, bottom, slice(self.k, self.k + self.ks), symmetric_basis(ns)
            )
            off = np.zeros((n + ns, n + ns))
            off[n:, :n] = E.T
            coupled.add_constant(off)
        found.append((coupled, 1))
        return found

    def bounded(self, bound: float) -> list[sdp.Constraint]:
        """``R <= bound I`` and ``S <= bound I``."""
        return [
            _at_most(order, self.size, columns, bound)
            for order, columns in (
                (self.n, slice(0, self.k)),
                (self.filter.order, slice(self.k, self.k + self.ks)),
            )
            if order
        ]

    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """R and the S variable of a solution vector."""
        S = _unvec(x[self.k : self.k + self.ks], self.filter.order)
        return _unvec(x[: self.k], self.n), S


# --- SDP 1: the least γ ------------------------------------------------------------------------


@dataclass(frozen=True)
class _Least:
    status: str
    gamma: float
    data: _Projected
    R: np.ndarray | None = None
    S: np.ndarray | None = None


def _least_gamma_once(data: _Projected, watch: Stopwatch) -> _Least:
    """SDP 1 within the first bound of ``settings.HINF_LMI_BOUNDS`` the solver does not break
    down on (a bound far above the solution, which only keeps the SDP bounded, can still spoil
    the interior point's scaling)."""
    size = data.size
    for bound in settings.HINF_LMI_BOUNDS:
        constraints = data.constraints(None, slack=False) + data.bounded(bound)
        result = sdp.solve(size, constraints, _unit(size, -1), watch=watch)
        if result.status != "error":
            break
    if result.x is None:
        return _Least(result.status, math.nan, data)
    R, S = data.split(result.x)
    return _Least(result.status, float(result.x[-1]), data, R, S)


def _least_gamma(
    plant: GeneralizedPlant, attempts: list[dict[str, Any]], watch: Stopwatch
) -> _Least:
    """SDP 1, then once more in the coordinates its solution balances (R = S diagonal, or R = I
    when S is reduced): the first coordinates (LQG-balanced) depend on a regularisation where w
    or z does not reach a mode. The better of the two is kept; the second pass is always made,
    so which coordinates the rest works in does not depend on how the first solve went."""
    first = _least_gamma_once(_Projected.of(plant), watch)
    attempts.append({"sdp": "least gamma", "status": first.status, "gamma": first.gamma})
    if first.R is None or not _positive(first.R):
        return first
    S = first.S if not first.data.filter.reduced else np.linalg.inv(first.R)
    if not _positive(S):
        return first
    second = _least_gamma_once(_Projected.of(plant.transformed(balance_pair(first.R, S))), watch)
    attempts.append(
        {"sdp": "least gamma, rebalanced", "status": second.status, "gamma": second.gamma}
    )
    if second.R is None or not second.gamma < first.gamma:
        return first
    return second


def _positive(M: np.ndarray) -> bool:
    return M.size == 0 or bool(np.all(np.linalg.eigvalsh(0.5 * (M + M.T)) > 0))


# --- SDP 2: centring ---------------------------------------------------------------------------


def _centre(
    data: _Projected, gamma: float, bound: float, least: float | None, watch: Stopwatch
) -> tuple[str, float, np.ndarray | None, np.ndarray | None]:
    """SDP 2 at fixed γ: with ``least`` None, R and S with the largest common slack t of the two
    projected LMIs (``<= -t I``); with ``least`` given, the least ``trace(R + S)`` among those with
    slack at least ``least``. Returns the status, the slack, R and S (the S variable)."""
    size = data.size
    constraints = data.constraints(gamma, slack=True) + data.bounded(bound)
    if least is None:
        cost = -_unit(size, -1)
    else:
        cost = np.zeros(size)
        for order, offset in ((data.n, 0), (data.filter.order, data.k)):
            rows, cols = np.tril_indices(order)
            cost[offset + np.flatnonzero(rows == cols)] = 1.0
        floor = sdp.Affine(1, size)  # t - least >= 0, a 1 x 1 LMI
        floor.add_scalar(np.full((1, 1), 0.5), size - 1)
        floor.add_constant(np.full((1, 1), -0.5 * least))
        constraints.append((floor, 1))
    result = sdp.solve(size, constraints, cost, watch=watch)
    if result.x is None:
        return result.status, math.nan, None, None
    R, S = data.split(result.x)
    return result.status, float(result.x[-1]), R, S


@dataclass(frozen=True)
class _Centred:
    """R = S = diag(sigma) in the coordinates of ``plant`` (None when the SDP failed)."""

    plant: GeneralizedPlant | None
    sigma: np.ndarray | None
    note: dict[str, Any]


def _centred(data: _Projected, gamma: float, bound: float, watch: Stopwatch) -> Iterator[_Centred]:
    """Strictly feasible R, S at γ (a full S side), one candidate at a time (each tried before the
    next is computed): the point of largest common slack t, then the least ``trace(R + S)``
    keeping ``settings.HINF_SLACK_FRACTION t`` of it. Each comes in the coordinates where its
    R = S is diagonal."""
    with watch.stage("sdp_centre"):
        status, slack, R, S = _centre(data, gamma, bound, None, watch)
    note: dict[str, Any] = {"centre": status, "slack": slack}
    yield _balanced(data.plant, R, S, note, slack > 0)
    if not slack > 0:
        return
    with watch.stage("sdp_centre"):
        status, _, R, S = _centre(data, gamma, bound, settings.HINF_SLACK_FRACTION * slack, watch)
    yield _balanced(data.plant, R, S, {"centre": f"least trace: {status}"}, True)


def _balanced(
    plant: GeneralizedPlant, R: np.ndarray | None, S: np.ndarray | None, note: dict[str, Any],
    usable: bool,
) -> _Centred:  # fmt: skip
    """The balanced candidate of a centring solution (an empty one when it is not usable)."""
    if R is None or S is None or not usable or not (_positive(R) and _positive(S)):
        return _Centred(None, None, note)
    T = balance_pair(R, S)
    Ti = np.linalg.inv(T)
    sigma = np.sqrt(np.abs(np.diag(Ti @ R @ Ti.T) * np.diag(T.T @ S @ T)))
    return _Centred(plant.transformed(T), sigma, note)


# --- SDP 3: reconstruction ----------------------------------------------------------------------


def tight_states(sigma: np.ndarray) -> np.ndarray:
    """Which balanced states have a tight coupling (``R S = I`` there): those whose excess
    ``sigma^2 - 1`` lies below the widest gap of the sorted excesses on a log scale, when that
    gap is at least ``settings.HINF_ORDER_GAP`` and the excess below it is under
    ``settings.HINF_ORDER_TIGHT`` (relative to the largest). A rule on a gap, not a threshold:
    the tight states sit at the solver's tolerance, and a threshold there would keep or drop
    them by the last digits of the solve."""
    excess = np.maximum(sigma**2 - 1.0, np.finfo(float).tiny)
    relative = excess / excess.max()
    order = np.argsort(relative)
    logs = np.log10(relative[order])
    if logs.size < 2:
        return np.zeros(sigma.size, dtype=bool)
    gaps = np.diff(logs)
    widest = int(np.argmax(gaps))
    tight = np.zeros(sigma.size, dtype=bool)
    if gaps[widest] >= math.log10(settings.HINF_ORDER_GAP) and (
        relative[order[widest]] <= settings.HINF_ORDER_TIGHT
    ):
        tight[order[: widest + 1]] = True
    return tight


def _closed_lyapunov(sigma: np.ndarray) -> np.ndarray:
    """X_cl for balanced ``R = S = diag(sigma)``: ``[S N; N^T Z]`` with inverse ``[R *; * *]``.

    Per state ``[s n; n z]`` with ``n^2/z = s - 1/r = sigma - 1/sigma``; ``z = sigma`` and ``n =
    sqrt(sigma^2 - 1)`` make each 2x2 block as well conditioned as the coupling allows. Tight
    states (:func:`tight_states`) need no controller state: the controller's order is the number
    of the others.
    """
    keep = np.flatnonzero(~tight_states(sigma))
    excess = np.maximum(sigma**2 - 1.0, 0.0)
    n, k = sigma.size, keep.size
    N = np.zeros((n, k))
    N[keep, np.arange(k)] = np.sqrt(excess[keep])
    return np.block([[np.diag(sigma), N], [N.T, np.diag(sigma[keep])]])


def _controller_lmi(
    plant: GeneralizedPlant, X: np.ndarray, gamma: float, strict: float, watch: Stopwatch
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
    lmi = sdp.Affine(m, size + 1)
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
    result = sdp.solve(size + 1, [(lmi, -1)], _unit(size + 1, -1), slice(0, size), watch)
    if result.x is None:
        return result.status, None
    omega = result.x[:size].reshape(k + nu, k + ny, order="F")
    return result.status, StateSpace(omega[:k, :k], omega[:k, k:], omega[k:, :k], omega[k:, k:])


# --- reconstruction candidates -------------------------------------------------------------


def _central_candidates(
    posings: list[riccati.Posed], gamma: float, watch: Stopwatch
) -> Iterator[tuple[StateSpace | None, dict[str, Any]]]:
    """The central controller at γ of the first posing of the plant that admits it
    (:func:`tuner.designers.hinf.riccati.central_controller`): closed-form, well conditioned
    at a γ clear of the optimum, and a function of the data with no solver in between."""
    if not posings:
        return
    reasons = []
    for posed in posings:
        with watch.stage("reconstruction"):
            controller = riccati.central_controller(posed, gamma)
        if not isinstance(controller, str):
            yield controller, {"reconstruction": f"central ({posed.regularisation})"}
            return
        reasons.append(f"{posed.regularisation}: {controller}")
    yield None, {"reconstruction": "central: " + "; ".join(reasons)}


def _lyapunov_candidates(
    data: _Projected, gamma: float, gamma_lower: float, bound: float, watch: Stopwatch
) -> Iterator[tuple[StateSpace | None, dict[str, Any]]]:
    """Controllers reconstructed at γ from centred R, S (a full S side)."""
    for candidate in _centred(data, gamma, bound, watch):
        if candidate.plant is None:
            yield None, candidate.note
            continue
        X = _closed_lyapunov(candidate.sigma)
        for fraction in settings.HINF_STRICT_FRACTIONS:
            with watch.stage("reconstruction"):
                strict = fraction * (gamma - gamma_lower)
                status, controller = _controller_lmi(candidate.plant, X, gamma, strict, watch)
            yield controller, {**candidate.note, "controller": status}


# --- the route ---------------------------------------------------------------------------------


def solve(
    plant: GeneralizedPlant,
    central_plant: GeneralizedPlant | None,
    grid: GammaGrid,
    check: Callable[[StateSpace], float],
    watch: Stopwatch,
    margins: tuple[float, ...] = settings.HINF_MARGINS,
    floor: float = 0.0,
) -> Outcome:
    """Least γ, then controllers at γ_r above it until ``check`` accepts one.

    ``plant`` is the scaled generalized plant (D22 = 0) in LQG-balanced coordinates, where the
    SDPs are posed; ``central_plant`` the same plant in the coordinates the Riccati route uses,
    where the central controller is built (its regularisation, sized by the blocks, depends on
    the coordinates); None leaves only the reconstruction by LMIs. ``check`` returns the
    achieved norm of a controller on the true plant (inf if the loop is unstable); a controller
    is accepted when that is at most ``γ_r + settings.HINF_ACCEPT_FRACTION (γ_r - γ*)``.
    ``floor`` is added to ``γ* (1 + margin)`` (an optimum of 0 leaves a relative margin no
    room).
    """
    attempts: list[dict[str, Any]] = []
    with watch.stage("sdp_gamma"):
        least = _least_gamma(plant, attempts, watch)
    if least.R is None:
        return Outcome(
            None, math.inf, math.nan, math.nan,
            f"the γ-minimisation SDP returned {least.status}", attempts,
        )  # fmt: skip
    gamma_lower = least.gamma
    # The centring and the Lyapunov reconstruction need S whole, its unbounded block bounded
    # again: in the given (LQG-balanced) coordinates, where R and S are of one scale.
    data = _Projected(plant.system.order, plant.blocks(), plant, _Filter.full(plant.blocks()))
    bound = settings.HINF_LMI_BOUNDS[0]
    with watch.stage("reconstruction"):
        posings = riccati.posings(central_plant) if central_plant is not None else []
    tried = set()
    for margin in margins:
        gamma_r = grid.above(max(gamma_lower, 0.0) * (1.0 + margin) + floor)
        if gamma_r in tried:
            continue
        tried.add(gamma_r)
        candidates = itertools.chain(
            _central_candidates(posings, gamma_r, watch),
            _lyapunov_candidates(data, gamma_r, gamma_lower, bound, watch),
        )
        for controller, note in candidates:
            attempt: dict[str, Any] = {"margin": margin, "gamma_target": gamma_r, **note}
            attempts.append(attempt)
            if controller is None:
                continue
            with watch.stage("check"):
                achieved = check(controller)
            attempt.update(gamma=achieved, order=controller.order)
            if achieved <= gamma_r + settings.HINF_ACCEPT_FRACTION * (gamma_r - gamma_lower):
                return Outcome(controller, achieved, gamma_lower, gamma_r, None, attempts)
    return Outcome(
        None, math.inf, gamma_lower, math.nan,
        "no reconstructed controller passed the closed-loop check", attempts,
    )  # fmt: skip
