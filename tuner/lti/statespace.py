"""State-space realisations, numpy/scipy only: generalized plants, closed loops, H∞ norms,
balanced reduction.

The H∞ designer (:mod:`tuner.designers.hinf`) builds its generalized plant here and its
controller is judged here, by arithmetic that shares nothing with the LMIs: the closed loop is
formed from the controller's matrices and its norm is computed by the Hamiltonian test of
Bruinsma & Steinbuch (1990), "A fast algorithm to compute the H∞-norm of a transfer function
matrix", Systems & Control Letters 14(4).

Realisations of the mixed-sensitivity problem share the plant's states among every channel: the
plant and ``W_T P`` are realised together in one controllable canonical form over the common
denominator, so an improper ``W_T`` is accepted whenever ``W_T P`` is proper and no plant mode is
duplicated (a duplicate of a plant integrator would be an uncontrollable mode on the imaginary
axis, and no controller could stabilise it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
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


@dataclass(frozen=True, eq=False)
class GeneralizedPlant:
    """``x' = A x + B1 w + B2 u, z = C1 x + D11 w + D12 u, y = C2 x + D21 w + D22 u``.

    ``system`` holds the stacked matrices ``B = [B1 B2]``, ``C = [C1; C2]``, ``D = [D11 D12; D21
    D22]``; ``nw, nu`` split its inputs and ``nz, ny`` its outputs.
    """

    system: StateSpace
    nw: int
    nu: int
    nz: int
    ny: int

    def __post_init__(self) -> None:
        for name in ("nw", "nu", "nz", "ny"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise SpecError(
                    f"generalized plant size {name}", expected="an integer >= 1", got=value
                )
        inputs, outputs = self.system.D.shape[1], self.system.D.shape[0]
        if (self.nw + self.nu, self.nz + self.ny) != (inputs, outputs):
            raise SpecError(
                "the generalized plant's sizes do not add up",
                expected=f"nw + nu = {inputs} inputs and nz + ny = {outputs} outputs",
                got={"nw": self.nw, "nu": self.nu, "nz": self.nz, "ny": self.ny},
            )

    @classmethod
    def from_matrices(
        cls, A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, *, nw: int, nu: int, nz: int,
        ny: int,
    ) -> GeneralizedPlant:  # fmt: skip
        """A user's generalized plant; every shape is checked with a clear error."""
        A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, C, D))
        if A.size == 0 or A.shape[0] != A.shape[1]:
            raise SpecError("A must be a non-empty square matrix", got=A.shape)
        n = A.shape[0]
        expected = {"B": (n, nw + nu), "C": (nz + ny, n), "D": (nz + ny, nw + nu)}
        for name, value in zip("BCD", (B, C, D), strict=True):
            if value.shape != expected[name]:
                raise SpecError(
                    f"{name} has the wrong shape", expected=str(expected[name]), got=value.shape
                )
        return cls(StateSpace(A, B, C, D), nw, nu, nz, ny)

    def blocks(self) -> dict[str, np.ndarray]:
        """``A, B1, B2, C1, C2, D11, D12, D21, D22``."""
        A, B, C, D = self.system.matrices()
        w, z = self.nw, self.nz
        return {
            "A": A,
            "B1": B[:, :w],
            "B2": B[:, w:],
            "C1": C[:z],
            "C2": C[z:],
            "D11": D[:z, :w],
            "D12": D[:z, w:],
            "D21": D[z:, :w],
            "D22": D[z:, w:],
        }

    def transformed(self, T: np.ndarray) -> GeneralizedPlant:
        """The same plant in coordinates ``x = T x_new``."""
        return GeneralizedPlant(self.system.transformed(T), self.nw, self.nu, self.nz, self.ny)

    def closed_loop(self, controller: StateSpace) -> StateSpace:
        """The map ``w -> z`` with ``u = K y`` (lower linear fractional transformation).

        Raises
        ------
        SpecError
            If the controller's sizes do not fit, or ``I - D22 DK`` is singular (ill-posed loop).
        """
        b = self.blocks()
        AK, BK, CK, DK = controller.matrices()
        if DK.shape != (self.nu, self.ny):
            raise SpecError("controller size", expected=f"{self.nu}x{self.ny}", got=DK.shape)
        # u = CK xk + DK y and y = C2 x + D21 w + D22 u: solve for u and y once.
        Z = np.eye(self.ny) - b["D22"] @ DK
        if np.linalg.cond(Z) > 1 / settings.COEFF_ZERO_RTOL:
            raise SpecError("the loop is ill posed: I - D22 DK is singular")
        Zi = np.linalg.inv(Z)
        y_x, y_k, y_w = Zi @ b["C2"], Zi @ b["D22"] @ CK, Zi @ b["D21"]
        u_x, u_k, u_w = DK @ y_x, CK + DK @ y_k, DK @ y_w
        A = np.block([[b["A"] + b["B2"] @ u_x, b["B2"] @ u_k], [BK @ y_x, AK + BK @ y_k]])
        B = np.vstack([b["B1"] + b["B2"] @ u_w, BK @ y_w])
        C = np.hstack([b["C1"] + b["D12"] @ u_x, b["D12"] @ u_k])
        D = b["D11"] + b["D12"] @ u_w
        return StateSpace(A, B, C, D)


def mixed_sensitivity(
    plant: TF,
    WS: TF | None = None,
    WU: TF | None = None,
    WT: TF | None = None,
    *,
    input_dynamics: StateSpace | None = None,
    measured: tuple[str, ...] = (),
) -> GeneralizedPlant:
    """The generalized plant of ``[W_S S; W_U K S; W_T T]`` for ``u = K y``.

    Inputs ``(w, u)``, outputs ``(z_S, z_U, z_T, y)`` (each z present only with its weight):
    ``e = w - P u``, ``z_S = W_S e``, ``z_U = W_U u``, ``z_T = W_T P u``, ``y = e``. W_S and W_U
    must be proper; W_T may be improper as long as ``W_T P`` is proper.

    Parameters
    ----------
    plant, WS, WU, WT
        The plant's rational part and the weights.
    input_dynamics
        A SISO system in series at the plant's input (the plant is ``plant * input_dynamics``):
        a dead time's Padé approximant, realised on its own (:func:`pade_realisation`) rather
        than multiplied into the plant's coefficients.
    measured
        Weights (``"WS"``, ``"WU"``) whose states join the measurement, ``y = [e; x_W]``: the
        controller then holds the weight's dynamics, which is how a weight's pole on the
        imaginary axis (an integral weight) becomes stabilisable and detectable. The loop's
        controller from ``e`` to ``u`` is :func:`measured_controller`.

    Raises
    ------
    SpecError
        With ``key`` ``WS``, ``WU`` or ``WT`` naming the weight that cannot be realised.
    """
    if not any(w is not None for w in (WS, WU, WT)):
        raise SpecError("mixed sensitivity needs at least one weight of WS, WU, WT")
    if not plant.proper:
        raise SpecError("the plant is improper", got=plant.to_dict())
    for key, weight in (("WS", WS), ("WU", WU)):
        if weight is not None and not weight.proper:
            raise SpecError(
                "the weight is improper (only W_T may be, when W_T P is proper)",
                key=key,
                got=weight.to_dict(),
            )
    unknown = [name for name in measured if name not in ("WS", "WU")]
    absent = [name for name in measured if {"WS": WS, "WU": WU}.get(name, ...) is None]
    if unknown or absent:
        raise SpecError(
            "only the states of W_S and W_U given can be measured",
            key=(unknown or absent)[0],
            expected="WS or WU, present",
            got=list(measured),
        )
    # The plant and W_T P over their common denominator den_P den_T, sharing states.
    t_num, t_den = (WT.num, WT.den) if WT is not None else ((1.0,), (1.0,))
    common = poly.mul(plant.den, t_den)[0]
    nums = [poly.mul(plant.num, t_den)[0]]
    if WT is not None:
        zt_num = np.trim_zeros(poly.mul(plant.num, t_num)[0], "f")
        if zt_num.size > common.size:
            excess = len(plant.den) - len(plant.num)
            raise SpecError(
                "W_T P is improper: W_T may have more zeros than poles only up to the plant's "
                "relative degree",
                key="WT",
                expected=f"at most {excess} more zero(s) than poles",
                got=WT.to_dict(),
            )
        nums.append(zt_num)
    core = realise_columns(nums, common)
    lead = input_dynamics if input_dynamics is not None else _identity()
    ws = realise(WS) if WS is not None else _empty()
    wu = realise(WU) if WU is not None else _empty()
    nl, nc, ns, nu_ = lead.order, core.order, ws.order, wu.order
    zero = np.zeros
    # States (x_lead, x_core, x_S, x_U). The core's input is v = C_l x_lead + D_l u; its outputs
    # (y_P, z_T) are rows of out_x (x_lead, x_core) and out_u.
    out_x = np.hstack([core.D @ lead.C, core.C])
    out_u = core.D @ lead.D
    yP_x, yP_u = out_x[:1], out_u[:1]
    A = np.block(
        [
            [lead.A, zero((nl, nc + ns + nu_))],
            [core.B @ lead.C, core.A, zero((nc, ns + nu_))],
            [-ws.B @ yP_x, ws.A, zero((ns, nu_))],
            [zero((nu_, nl + nc + ns)), wu.A],
        ]
    )
    B = np.block(
        [
            [zero((nl, 1)), lead.B],
            [zero((nc, 1)), core.B @ lead.D],
            [ws.B, -ws.B @ yP_u],
            [zero((nu_, 1)), wu.B],
        ]
    )
    C_rows, D_rows = [], []
    if WS is not None:  # z_S = C_s x_S + D_s e
        C_rows.append(np.hstack([-ws.D @ yP_x, ws.C, zero((1, nu_))]))
        D_rows.append(np.hstack([ws.D, -ws.D @ yP_u]))
    if WU is not None:  # z_U = C_u x_U + D_u u
        C_rows.append(np.hstack([zero((1, nl + nc + ns)), wu.C]))
        D_rows.append(np.hstack([zero((1, 1)), wu.D]))
    if WT is not None:  # z_T = W_T P u, the core's second output
        C_rows.append(np.hstack([out_x[1:], zero((1, ns + nu_))]))
        D_rows.append(np.hstack([zero((1, 1)), out_u[1:]]))
    # y = e = w - y_P, below the performance outputs; then any measured weight states.
    y_C = [np.hstack([-yP_x, zero((1, ns + nu_))])]
    y_D = [np.hstack([np.ones((1, 1)), -yP_u])]
    offsets = {"WS": (nl + nc, ns), "WU": (nl + nc + ns, nu_)}
    for name in measured:
        start, count = offsets[name]
        rows = zero((count, nl + nc + ns + nu_))
        rows[:, start : start + count] = np.eye(count)
        y_C.append(rows)
        y_D.append(zero((count, 2)))
    C = np.vstack([*C_rows, *y_C])
    D = np.vstack([*D_rows, *y_D])
    ny = sum(rows.shape[0] for rows in y_C)
    return GeneralizedPlant(StateSpace(A, B, C, D), 1, 1, len(C_rows), ny)


def measured_controller(
    controller: StateSpace, WS: TF | None, WU: TF | None, measured: tuple[str, ...]
) -> StateSpace:
    """The loop's controller ``u = K e`` of a controller ``u = K_y [e; x_W...]`` designed on a
    :func:`mixed_sensitivity` plant with ``measured`` weight states: the weights' realisations
    join the controller (W_S driven by e, W_U by u)."""
    if not measured:
        return controller
    AK, BK, CK, DK = controller.matrices()
    ws = realise(WS) if "WS" in measured else _empty()
    wu = realise(WU) if "WU" in measured else _empty()
    nk, ns, nu_ = AK.shape[0], ws.order, wu.order
    columns = {"e": slice(0, 1)}
    offset = 1
    for name, count in (("WS", ns), ("WU", nu_)):
        if name in measured:
            columns[name] = slice(offset, offset + count)
            offset += count
    zero = np.zeros

    def part(M: np.ndarray, name: str, count: int) -> np.ndarray:
        return M[:, columns[name]] if name in columns else zero((M.shape[0], count))

    Bk_e, Bk_s, Bk_u = part(BK, "e", 1), part(BK, "WS", ns), part(BK, "WU", nu_)
    Dk_e, Dk_s, Dk_u = part(DK, "e", 1), part(DK, "WS", ns), part(DK, "WU", nu_)
    # u = CK xK + Dk_e e + Dk_s x_S + Dk_u x_U; x_S' = A_s x_S + B_s e; x_U' = A_u x_U + B_u u.
    A = np.block(
        [
            [AK, Bk_s, Bk_u],
            [zero((ns, nk)), ws.A, zero((ns, nu_))],
            [wu.B @ CK, wu.B @ Dk_s, wu.A + wu.B @ Dk_u],
        ]
    )
    B = np.vstack([Bk_e, ws.B, wu.B @ Dk_e])
    C = np.hstack([CK, Dk_s, Dk_u])
    return StateSpace(A, B, C, Dk_e)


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
        system = _series(system, section)
    sign = -1.0 if order % 2 else 1.0
    return StateSpace(system.A, system.B, sign * system.C, sign * system.D)


def _series(first: StateSpace, second: StateSpace) -> StateSpace:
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


def _identity() -> StateSpace:
    """The unit gain with no states (no input dynamics)."""
    return StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1)))


def _empty() -> StateSpace:
    """A system with no states, no effect (a weight that is absent)."""
    return StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1)))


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


# --- balanced reduction ----------------------------------------------------------------------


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
    P, Q = _gramians(system)
    return np.sqrt(np.clip(np.sort(np.linalg.eigvals(P @ Q).real)[::-1], 0.0, None))


def _gramians(system: StateSpace) -> tuple[np.ndarray, np.ndarray]:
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
    P, Q = _gramians(modal)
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
