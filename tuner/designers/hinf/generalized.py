"""The H∞ designer's generalized plants: the stacked system, the mixed-sensitivity plant of a
loop's weights, and the loop's controller of one designed with measured weight states.

Realisations of the mixed-sensitivity problem share the plant's states among every channel: the
plant and ``W_T P`` are realised together in one controllable canonical form over the common
denominator, so an improper ``W_T`` is accepted whenever ``W_T P`` is proper and no plant mode is
duplicated (a duplicate of a plant integrator would be an uncontrollable mode on the imaginary
axis, and no controller could stabilise it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from tuner import settings
from tuner.errors import SpecError
from tuner.lti import poly
from tuner.lti.statespace import StateSpace, realise, realise_columns
from tuner.lti.tf import TF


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
        a dead time's Padé approximant, realised on its own
        (:func:`tuner.lti.statespace.pade_realisation`) rather than multiplied into the plant's
        coefficients.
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
    _check_weights(plant, WS, WU, WT, measured)
    core = _plant_core(plant, WT)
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
    y_C, y_D = _measurement(yP_x, yP_u, measured, (nl, nc, ns, nu_))
    C = np.vstack([*C_rows, *y_C])
    D = np.vstack([*D_rows, *y_D])
    ny = sum(rows.shape[0] for rows in y_C)
    return GeneralizedPlant(StateSpace(A, B, C, D), 1, 1, len(C_rows), ny)


def _measurement(
    yP_x: np.ndarray, yP_u: np.ndarray, measured: tuple[str, ...], orders: tuple[int, ...]
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The rows of y in C and D: ``y = e = w - y_P`` (below the performance outputs), then the
    ``measured`` weights' states; ``orders`` are those of (x_lead, x_core, x_S, x_U)."""
    nl, nc, ns, nu_ = orders
    zero = np.zeros
    y_C = [np.hstack([-yP_x, zero((1, ns + nu_))])]
    y_D = [np.hstack([np.ones((1, 1)), -yP_u])]
    offsets = {"WS": (nl + nc, ns), "WU": (nl + nc + ns, nu_)}
    for name in measured:
        start, count = offsets[name]
        rows = zero((count, nl + nc + ns + nu_))
        rows[:, start : start + count] = np.eye(count)
        y_C.append(rows)
        y_D.append(zero((count, 2)))
    return y_C, y_D


def _check_weights(
    plant: TF, WS: TF | None, WU: TF | None, WT: TF | None, measured: tuple[str, ...]
) -> None:
    """The errors of :func:`mixed_sensitivity` that its inputs show before any realisation."""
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


def _plant_core(plant: TF, WT: TF | None) -> StateSpace:
    """The plant and ``W_T P`` (when W_T is given) as one input and two outputs sharing the
    states of their common denominator.

    Raises
    ------
    SpecError
        With ``key`` ``WT`` when ``W_T P`` is improper.
    """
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
    return realise_columns(nums, common)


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


def _identity() -> StateSpace:
    """The unit gain with no states (no input dynamics)."""
    return StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1)))


def _empty() -> StateSpace:
    """A system with no states, no effect (a weight that is absent)."""
    return StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1)))
