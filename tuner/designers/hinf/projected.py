"""The data of the LMI route: the projected LMIs of Gahinet & Apkarian (1994) for one plant.

:class:`Projected` holds, for a generalized plant ``x' = A x + B1 w + B2 u, z = C1 x + D11 w +
D12 u, y = C2 x + D21 w`` (D22 = 0), the R-LMI, the S-LMI and the coupling ``[R I; I S] >= 0``
(see :mod:`tuner.designers.hinf.lmi`) as affine maps of one variable vector ``x = [vec R; vec S;
γ or slack]`` (:class:`~tuner.designers.hinf.sdp.Affine`); :class:`Filter` says how the S side
is posed: in general, or in the limit where the controller rebuilds some states exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from tuner.designers.hinf import sdp
from tuner.designers.hinf.generalized import GeneralizedPlant
from tuner.designers.hinf.options import SynthesisOptions


def symmetric_basis(n: int) -> np.ndarray:
    """``E`` with ``vec(V) = E v`` for symmetric V and v its lower-triangle entries."""
    rows, cols = np.tril_indices(n)
    E = np.zeros((n * n, rows.size))
    E[rows + n * cols, np.arange(rows.size)] = 1.0
    E[cols + n * rows, np.arange(rows.size)] = 1.0
    return E


def unvec(v: np.ndarray, n: int) -> np.ndarray:
    """The symmetric n x n matrix of its lower-triangle entries ``v`` (:func:`symmetric_basis`)."""
    return (symmetric_basis(n) @ v).reshape(n, n, order="F")


def null_space(M: np.ndarray, rtol: float) -> np.ndarray:
    """An orthonormal basis of the null space of M (columns): the right singular vectors of the
    singular values at most ``rtol max(1, σ_max)``."""
    if M.shape[0] == 0:
        return np.eye(M.shape[1])
    _, s, vh = np.linalg.svd(M)
    rank = int(np.sum(s > rtol * max(1.0, s[0])))
    return vh[rank:].T


def at_most(order: int, size: int, columns: slice, bound: float) -> sdp.Constraint:
    """``V <= bound I`` for the symmetric variable V in ``x[columns]``, as ``bound I - V >= 0``."""
    lmi = sdp.Affine(order, size)
    lmi.add_product(-0.5 * np.eye(order), np.eye(order), columns, symmetric_basis(order))
    lmi.add_constant(0.5 * bound * np.eye(order))
    return lmi, 1


def unit(size: int, index: int) -> np.ndarray:
    """The unit vector of ``size`` entries along ``index``."""
    e = np.zeros(size)
    e[index] = 1.0
    return e


@dataclass(frozen=True)
class Filter:
    """How the S side is posed.

    In general S is an n x n variable of the projected S-LMI. Where D21 has full column rank,
    ``w = D21^+ (y - C2 x)`` on the measurement's range, and an estimator driven by
    ``ŵ = D21^+ (y - C2 x̂)`` has the error dynamics ``e' = (Ã - L C̃2) e`` with ``Ã = A + B1 W``,
    ``W = -D21^+ C2``, ``C̃2 = (I - D21 D21^+) C2`` (the states measured without noise): w does
    not drive the error. When the kernel V of C̃2 is Ã-invariant (every plant of
    :func:`tuner.designers.hinf.generalized.mixed_sensitivity`), S is unbounded at the optimum
    on the measured states and on the stable modes of Ã on V, and in that limit only the other
    modes keep a finite S: with U an orthonormal basis of their invariant subspace
    (``Ã U = U T11``), the S-LMI becomes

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
    def of(cls, b: dict[str, np.ndarray], options: SynthesisOptions) -> Filter:
        """The S side of the plant's blocks ``b``: reduced where it applies, else full."""
        reduced = cls.reduction(b, options)
        return reduced if reduced is not None else cls.full(b, options.rank_rtol)

    @classmethod
    def full(cls, b: dict[str, np.ndarray], rtol: float) -> Filter:
        """The S side in general (``rtol``: the null spaces' rank tolerance)."""
        n, nz = b["A"].shape[0], b["C1"].shape[0]
        N = null_space(np.hstack([b["C2"], b["D21"]]), rtol)
        return cls(n, np.eye(n), False, {"T": sla.block_diag(N, np.eye(nz))})

    @classmethod
    def reduction(cls, b: dict[str, np.ndarray], options: SynthesisOptions) -> Filter | None:
        """The reduced S side, or None where it does not apply (D21 of deficient rank by
        ``options.rank_rtol``, or the kernel not invariant; stable modes are those left of
        ``options.axis_band``)."""
        A, B1, C1, C2, D11, D21 = (b[k] for k in ("A", "B1", "C1", "C2", "D11", "D21"))
        n = A.shape[0]
        ny, nw = D21.shape
        if nw > ny or n == 0:
            return None
        singular = np.linalg.svd(D21, compute_uv=False)
        rtol = options.rank_rtol
        if singular.min() <= rtol * max(1.0, singular.max()):
            return None
        pinv = np.linalg.pinv(D21)
        W = -pinv @ C2
        At = A + B1 @ W
        V = null_space((np.eye(ny) - D21 @ pinv) @ C2, rtol)
        scale = max(1.0, float(np.abs(At).max()))
        if np.abs(At @ V - V @ (V.T @ At @ V)).max(initial=0.0) > rtol * scale:
            return None
        band = options.axis_band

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
class Projected:
    """The data of the two projected LMIs and the coupling, for one generalized plant
    (``rtol``: the rank tolerance of the null spaces that project them)."""

    n: int
    blocks: dict[str, np.ndarray]
    plant: GeneralizedPlant
    filter: Filter
    rtol: float

    @classmethod
    def of(cls, plant: GeneralizedPlant, options: SynthesisOptions) -> Projected:
        """The data of ``plant``, its S side as :meth:`Filter.of` poses it."""
        blocks = plant.blocks()
        return cls(plant.system.order, blocks, plant, Filter.of(blocks, options), options.rank_rtol)

    @classmethod
    def full(cls, plant: GeneralizedPlant, options: SynthesisOptions) -> Projected:
        """The data of ``plant`` with the S side in general (:meth:`Filter.full`)."""
        blocks = plant.blocks()
        rtol = options.rank_rtol
        return cls(plant.system.order, blocks, plant, Filter.full(blocks, rtol), rtol)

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
        N = null_space(np.hstack([b["B2"].T, b["D12"].T]), self.rtol)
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
            at_most(order, self.size, columns, bound)
            for order, columns in (
                (self.n, slice(0, self.k)),
                (self.filter.order, slice(self.k, self.k + self.ks)),
            )
            if order
        ]

    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """R and the S variable of a solution vector."""
        S = unvec(x[self.k : self.k + self.ks], self.filter.order)
        return unvec(x[: self.k], self.n), S


def positive_definite(M: np.ndarray) -> bool:
    """Whether the symmetric part of ``M`` is positive definite (true of an empty matrix)."""
    return M.size == 0 or bool(np.all(np.linalg.eigvalsh(0.5 * (M + M.T)) > 0))
