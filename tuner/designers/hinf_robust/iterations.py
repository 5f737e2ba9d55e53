"""Robust fixed-order H∞ designer: one PID or low-order controller for the whole plant family.

Formulation (Karimi & Kammer 2017, "A data-driven approach to robust control of multivariable
systems by convex optimization", Automatica 85; Hast, Åström, Bernhardsson & Boyd 2013, "PID
design by convex-concave optimization", ECC): the controller is ``K = X/Y`` with polynomials X, Y
affine in a coefficient vector z (Y monic, so z = 0 is no solution). For a plant ``P_i = N_i/D_i``
the closed loop's characteristic polynomial is ``phi_i = D_i Y + N_i X`` and

    |W_S S|^2 + |W_U K S|^2 + |W_T T|^2 <= γ^2   <=>   ||v_i(jw)|| <= γ |phi_i(jw)|,
    v_i = [W_S D_i Y; W_U D_i X; W_T N_i X]

(the stack the loop's weights set: an absent weight drops its row). The left side is convex in
z, the right side convex too (so the set is not). Around the current controller z_k, with
``phi_k = phi_i(z_k)``, ``|phi| >= Re(conj(phi_k) phi)/|phi_k|`` (Cauchy–Schwarz, equality at
z_k), so the second-order cone

    ||v_i(jw; z)|| / |phi_k(jw)| <= γ Re(phi_i(jw; z) / phi_k(jw))

is an inner approximation of the true condition: every z it admits meets the true condition at
γ, and z_k is admitted at γ_k = its own design-set norm. Over a design set of plants (corners,
edges and seeded samples of the box) and frequencies, γ is minimised by bisection (each trial a
SOCP in cvxpy, solved by Clarabel, for the admissible point nearest the current one), the
constraints are re-linearised at the minimiser, and so on: the design-set norm never increases
(the convex-concave procedure), and the iteration stops when it decreases by less than
``settings.HINF_ROBUST_RTOL``.

Stability. Let phi_k be Hurwitz. The constraint makes ``Re(phi/phi_k) > 0`` at every design
frequency (its left side is positive wherever the weighted functions are not all zero), and it
is imposed at w = 0 and w -> inf as well (``>= settings.HINF_ROBUST_EDGE_RATIO``; at infinity it
holds by construction when ``deg N_i X < deg D_i Y``, since Y is monic). If ``Re(phi/phi_k) > 0``
held for *every* w in [0, inf], the curve ``phi/phi_k(jw)`` would stay in the open right half
plane, its winding number about 0 would vanish, and by the argument principle phi (of the same
degree as phi_k) would have as many roots in the open right half plane as phi_k, i.e. none: the
new closed loop is stable. On a finite grid this is guaranteed only at the grid points, so each
new point is checked (Routh–Hurwitz on every design plant); where the check fails, Re(phi/phi_k)
must be <= 0 somewhere on the axis, the frequencies where it is least (on a fine grid spanning
every root's magnitude) join the design set, and the same SOCP is solved again. Plants outside the
design set are judged by the certificate (closed-loop poles of every dense sample).

Integrators. The seed paper's plants have a pole at s = 0, so phi_i(0) = N_i(0) X(0): a
controller with X(0) = 0 would put a closed-loop pole at the origin. The w = 0 condition
``phi_i(0)/phi_k(0) >= settings.HINF_ROBUST_EDGE_RATIO`` keeps X(0) of the sign it has at the
(stabilising) start, so no root crosses there; an integral weight's pole on the axis is no
trouble either, as the design grid's lowest point is positive (its neighbourhood is judged by the
certificate, which carries the limit w -> 0).

Exchange. The independent certificate (:func:`tuner.verify.verify`, H∞ specs only) judges the
result on its dense plant samples and frequency grid; the plants of largest norm there
(:func:`tuner.verify.mixed_sensitivity_norms`) and the frequencies where they peak join the design
set, until the certified worst-case norm is within ``settings.HINF_ROBUST_AGREEMENT`` of the
design-set norm. The reported ``gamma_worst`` is the certificate's number, never the solver's.

Initialisation needs a controller that stabilises every design plant: the full-order H∞ design
of the nominal plant reduced to the structure's order (:func:`tuner.designers.hinf.design`), the
QFT design, or a loop-shaping PID scanned over crossovers; ``init="auto"`` takes the stabilising
one of least design-set norm.
"""

from __future__ import annotations

import dataclasses
import math
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np

from tuner import designers, settings
from tuner.certificate import Certificate, Scope, mixed_sensitivity_norms, verify
from tuner.designers.base import Status, Stopwatch, diagnosis, split_info
from tuner.designs import Design
from tuner.errors import SpecError
from tuner.lti import poly
from tuner.lti.grid import crossovers, dense_grid, log_grid
from tuner.lti.loops import rational_plant
from tuner.lti.response import freqresp
from tuner.lti.tf import TF
from tuner.spec.plant import Samples
from tuner.spec.problem import Loop

#: Initial controllers, in the order ``init="auto"`` tries them.
INITS = ("hinf-reduced", "loop-shaping", "qft")

# --- structures ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Structure:
    """A controller ``K = X/Y`` affine in its free coefficients z.

    Attributes
    ----------
    order
        Degree of the monic denominator Y.
    proper
        Whether X may have Y's degree (else ``deg X < deg Y``: strictly proper).
    integrator
        Whether Y(0) = 0.
    filter
        A fixed derivative-filter pole N of a PID (Y = s (s + N)); None leaves it free.
    name
        ``pid`` or ``order-N``.
    """

    order: int
    proper: bool
    integrator: bool
    filter: float | None = None
    name: str = ""

    @classmethod
    def parse(
        cls,
        text: str,
        *,
        proper: bool = False,
        integrator: bool = False,
        filter: float | None = None,
    ) -> Structure:
        """``pid`` (``kp + ki/s + kd N s/(s + N)``, N free unless ``filter`` is given) or
        ``order-N`` (strictly proper unless ``proper``, an integrator if ``integrator``)."""
        if text == "pid":
            if filter is not None and not (math.isfinite(filter) and filter > 0):
                raise SpecError("`filter > 0` must hold", key="filter", got=filter)
            return cls(2, True, True, filter, "pid")
        found = re.fullmatch(r"order-([1-9][0-9]?)", text)
        if found is None:
            raise SpecError(
                "unknown structure", key="structure", expected="pid or order-N (N >= 1)", got=text
            )
        if filter is not None:
            raise SpecError("a fixed filter is a PID option", key="filter", got=filter)
        return cls(int(found.group(1)), proper, integrator, None, text)

    @property
    def free_den(self) -> list[int]:
        """Indices (descending powers, 0 = s^order) of Y's free coefficients."""
        fixed = {0}
        if self.integrator:
            fixed.add(self.order)
        if self.filter is not None:
            fixed.add(self.order - 1)
        return [j for j in range(self.order + 1) if j not in fixed]

    @property
    def num_width(self) -> int:
        """Coefficients of X."""
        return self.order + 1 if self.proper else self.order

    @property
    def size(self) -> int:
        """Length of z: X's coefficients, then Y's free ones."""
        return self.num_width + len(self.free_den)

    def maps(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(Ax, ax, Ay, ay)`` with X's coefficients ``Ax z + ax`` and Y's ``Ay z + ay``."""
        nx, ny = self.num_width, self.order + 1
        Ax = np.zeros((nx, self.size))
        Ax[:, :nx] = np.eye(nx)
        Ay = np.zeros((ny, self.size))
        for k, j in enumerate(self.free_den):
            Ay[j, nx + k] = 1.0
        ay = np.zeros(ny)
        ay[0] = 1.0
        if self.filter is not None:
            ay[self.order - 1] = self.filter
        return Ax, np.zeros(nx), Ay, ay

    def split(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """X's and Y's coefficients at z."""
        Ax, ax, Ay, ay = self.maps()
        return Ax @ z + ax, Ay @ z + ay

    def tf(self, z: np.ndarray) -> TF:
        """The controller at z."""
        X, Y = self.split(z)
        return TF(tuple(X.tolist()), tuple(Y.tolist()))

    def fit(self, controller: TF, a: float) -> np.ndarray:
        """The z of a controller brought into this structure (exactly where it fits).

        Too many zeros: ``a/(s + a)`` factors roll it off; too few poles: common ``(s + a)``
        factors pad it (the same controller); a PID's filter or an integrator the controller
        lacks replaces the corresponding coefficient (an approximation, judged by the caller).
        """
        num = np.array(controller.num) / controller.den[0]
        den = np.array(controller.den) / controller.den[0]
        excess = (num.size - 1) - (den.size - 1) + (0 if self.proper else 1)
        for _ in range(max(excess, 0)):
            num, den = num * a, np.convolve(den, [1.0, a])
        if den.size - 1 > self.order:
            raise SpecError(
                f"a controller of order {den.size - 1} does not fit {self.name}",
                expected=f"order <= {self.order}",
                got=controller.to_dict(),
            )
        while den.size - 1 < self.order:
            num, den = np.convolve(num, [1.0, a]), np.convolve(den, [1.0, a])
        if self.integrator:
            den[-1] = 0.0
        if self.filter is not None:
            den[-2] = self.filter
        num = poly.pad_to(num, self.num_width)[0][-self.num_width :]
        return np.concatenate([num, den[self.free_den]])

    def gains(self, z: np.ndarray) -> dict[str, float] | None:
        """A PID's named gains (``kp + ki/s + kd N s/(s + N)``); None for other structures."""
        if self.name != "pid":
            return None
        (x2, x1, x0), (_, n, _) = self.split(z)
        ki = x0 / n
        kp = (x1 - ki) / n
        return {"kp": float(kp), "ki": float(ki), "kd": float((x2 - kp) / n), "N": float(n)}


# --- the design set -----------------------------------------------------------------------------


@dataclass
class _DesignSet:
    """Plants (coefficient batches) and frequencies the SOCP constrains."""

    samples: Samples
    num: np.ndarray
    den: np.ndarray
    w: np.ndarray

    @classmethod
    def of(cls, loop: Loop, samples: Samples, w: np.ndarray) -> _DesignSet:
        num, den = rational_plant(loop.plant.evaluate(samples))
        rows = len(samples)
        return cls(
            samples,
            np.broadcast_to(num, (rows, num.shape[1])).copy(),
            np.broadcast_to(den, (rows, den.shape[1])).copy(),
            np.unique(w),
        )

    def add_plants(self, loop: Loop, samples: Samples) -> None:
        joined = self.samples.concat(samples).unique()
        grown = _DesignSet.of(loop, joined, self.w)
        self.samples, self.num, self.den = grown.samples, grown.num, grown.den

    def add_frequencies(self, w: Sequence[float] | np.ndarray) -> None:
        w = np.asarray(w, dtype=float)
        self.w = np.unique(np.concatenate([self.w, w[np.isfinite(w) & (w > 0)]]))


class _Weights:
    """The loop's weight responses at any frequencies (absent weights as None)."""

    def __init__(self, loop: Loop) -> None:
        hinf_weights = loop.hinf
        self.tf = {
            name: getattr(hinf_weights, name).tf()
            if getattr(hinf_weights, name) is not None
            else None
            for name in ("WS", "WU", "WT")
        }
        if not any(self.tf.values()):
            raise SpecError(
                f"loop {loop.name!r} has no H∞ weights", key=f"loops.{loop.name}.hinf",
                expected="at least one of WS, WU, WT",
            )  # fmt: skip

    def at(self, w: np.ndarray) -> dict[str, np.ndarray | None]:
        return {k: None if v is None else freqresp(v, w)[0] for k, v in self.tf.items()}


def _characteristic(structure: Structure, dset: _DesignSet, z: np.ndarray) -> np.ndarray:
    """``phi_i = D_i Y + N_i X`` of every design plant at z."""
    X, Y = structure.split(z)
    return poly.add(poly.mul(dset.den, [Y]), poly.mul(dset.num, [X]))


def _terms(weights: dict, D: np.ndarray, N: np.ndarray) -> list[tuple[np.ndarray, str]]:
    """The stack's rows as (factor, polynomial): W_S D Y, W_U D X, W_T N X (present weights)."""
    rows = []
    for name, factor, which in (("WS", D, "Y"), ("WU", D, "X"), ("WT", N, "X")):
        if weights[name] is not None:
            rows.append((weights[name][None, :] * factor, which))
    return rows


def _ratios(
    structure: Structure, dset: _DesignSet, weights: _Weights, z: np.ndarray, w: np.ndarray
) -> np.ndarray:
    """``||v|| / |phi|`` (the stacked norm) of every design plant at z on ``w``, shape (M, W)."""
    jw = 1j * w
    D, N = poly.polyval(dset.den, jw), poly.polyval(dset.num, jw)
    X, Y = (poly.polyval(c, jw) for c in structure.split(z))
    values = {"X": X, "Y": Y}
    total = sum(np.abs(f * values[which]) ** 2 for f, which in _terms(weights.at(w), D, N))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.sqrt(total / np.abs(D * Y + N * X) ** 2)


def _set_norm(structure: Structure, dset: _DesignSet, weights: _Weights, z: np.ndarray) -> float:
    """The design-set norm at z: max over plants and frequencies of ``||v|| / |phi|`` (inf when a
    design plant's closed loop is not stable)."""
    if not np.all(poly.hurwitz(_characteristic(structure, dset, z))):
        return math.inf
    return float(np.max(_ratios(structure, dset, weights, z, dset.w)))


def _peaks(
    structure: Structure, dset: _DesignSet, weights: _Weights, z: np.ndarray
) -> tuple[np.ndarray, float]:
    """The highest local maxima of the design plants' norms, each refined on a fine grid between
    its neighbouring design frequencies: their frequencies and the largest refined value."""
    w = dset.w
    r = _ratios(structure, dset, weights, z, w)
    plant, column = np.nonzero((r[:, 1:-1] >= r[:, :-2]) & (r[:, 1:-1] >= r[:, 2:]))
    column = column + 1
    top = np.argsort(-r[plant, column])[: settings.HINF_ROBUST_PEAKS]
    found, best = [], float(np.max(r))
    for i, j in zip(plant[top], column[top], strict=True):
        fine = log_grid(w[j - 1], w[j + 1], settings.HINF_ROBUST_PEAK_POINTS)
        values = _ratios(structure, dset, weights, z, fine)[i]
        k = int(np.argmax(values))
        found.append(fine[k])
        best = max(best, float(values[k]))
    return np.array(found), best


# --- one linearisation: the SOCP and its bisection ------------------------------------------------


@dataclass
class _Linearised:
    """The SOCP of the design set linearised at z_k, with γ a parameter."""

    problem: cp.Problem
    gamma: cp.Parameter
    u: cp.Variable
    scale: np.ndarray


def _linearise(
    structure: Structure, dset: _DesignSet, weights: _Weights, zk: np.ndarray, active: float
) -> _Linearised:
    """The cone constraints ``||v(z)||/|phi_k| <= γ Re(phi(z)/phi_k)`` at the design plants and
    frequencies whose norm at z_k is at least ``active`` times the largest, ``Re(phi/phi_k) >=
    settings.HINF_ROBUST_EDGE_RATIO`` at the others (they keep the stability argument; their
    norm, far below γ, is checked exactly after the solve) and at w = 0 and w -> inf, in the
    scaled variables ``u = z / scale``."""
    Ax, ax, Ay, ay = structure.maps()
    jw = 1j * dset.w
    D, N = poly.polyval(dset.den, jw), poly.polyval(dset.num, jw)  # (M, W)
    # X(jw) = bx z + cx, Y(jw) = by z + cy, rows of (W, size).
    vx, vy = poly.polyval(np.eye(Ax.shape[0]), jw).T, poly.polyval(np.eye(Ay.shape[0]), jw).T
    bx, cx, by, cy = vx @ Ax, vx @ ax, vy @ Ay, vy @ ay
    Xk, Yk = bx @ zk + cx, by @ zk + cy
    phik = D * Yk + N * Xk
    a = 1.0 / phik
    scale = np.abs(zk)
    scale = np.maximum(scale, settings.HINF_ROBUST_SCALE_FLOOR * max(scale.max(), 1.0))
    linear, constant = [], []
    parts = {"X": (bx, cx), "Y": (by, cy)}
    for factor, which in _terms(weights.at(dset.w), D, N):
        b, c = parts[which]
        f = factor * np.abs(a)
        coef = f[:, :, None] * b[None, :, :] * scale
        linear += [coef.real, coef.imag]
        constant += [(f * c).real, (f * c).imag]
    rows = D.size
    V = np.stack(linear, axis=2).reshape(rows, len(linear), structure.size)
    c = np.stack(constant, axis=2).reshape(rows, len(constant))
    ratio = a[:, :, None] * (D[:, :, None] * by[None] + N[:, :, None] * bx[None])
    Q = ratio.real.reshape(rows, structure.size) * scale
    q0 = (a * (D * cy + N * cx)).real.reshape(rows)
    norms = np.linalg.norm(V @ (zk / scale) + c, axis=1)
    keep = norms >= active * norms.max()
    rows = int(np.count_nonzero(keep))
    u = cp.Variable(structure.size)
    gamma = cp.Parameter(nonneg=True)
    stack = cp.hstack([cp.reshape(V[keep, k, :] @ u + c[keep, k], (rows, 1), order="F")
                       for k in range(V.shape[1])])  # fmt: skip
    constraints = [cp.SOC(gamma * (Q[keep] @ u + q0[keep]), stack, axis=1)]
    if not np.all(keep):
        constraints.append(Q[~keep] @ u + q0[~keep] >= settings.HINF_ROBUST_EDGE_RATIO)
    constraints += _edge_constraints(structure, dset, zk, u, scale)
    # Of the points the SOCP admits at a γ, the one nearest the current controller (in the
    # scaled variables): the step is then a function of the data, where a bare feasibility
    # problem's point (the analytic centre of the feasible set) moves with the solver's last
    # digits; directions along which the norm is flat (an integral gain that the plant's own
    # integrator makes nearly free) stay where they are, and the iterations reproduce across
    # BLAS kernels.
    nearest = cp.Minimize(cp.sum_squares(u - zk / scale))
    return _Linearised(cp.Problem(nearest, constraints), gamma, u, scale)


def _edge_constraints(
    structure: Structure, dset: _DesignSet, zk: np.ndarray, u: cp.Variable, scale: np.ndarray
) -> list[cp.Constraint]:
    """``phi(z)/phi_k >= ratio`` at s = 0 (constant coefficients) and s -> inf (leading ones),
    where the structure lets them move (Y monic fixes the leading one of a strictly proper loop)."""
    linear, constant = _characteristic_map(structure, dset)
    found = []
    for pick in (-1, 0):
        rows, const = linear[:, pick, :], constant[:, pick]
        if not np.any(rows):
            continue
        at_k = rows @ zk + const
        found.append(
            cp.multiply(1.0 / at_k, (rows * scale) @ u + const) >= settings.HINF_ROBUST_EDGE_RATIO
        )
    return found


def _characteristic_map(structure: Structure, dset: _DesignSet) -> tuple[np.ndarray, np.ndarray]:
    """``phi_i``'s coefficients as ``linear[i] @ z + constant[i]`` (descending powers)."""
    Ax, ax, Ay, ay = structure.maps()
    width = max(dset.den.shape[1] + Ay.shape[0], dset.num.shape[1] + Ax.shape[0]) - 1
    linear = np.zeros((len(dset.samples), width, structure.size))
    constant = np.zeros((len(dset.samples), width))
    for p, A, a in ((dset.den, Ay, ay), (dset.num, Ax, ax)):
        convolution = _convolution(p, A.shape[0], width)  # (M, width, n)
        linear += convolution @ A
        constant += convolution @ a
    return linear, constant


def _convolution(p: np.ndarray, n: int, width: int) -> np.ndarray:
    """``C[i]`` with ``C[i] @ q`` the coefficients of ``p[i] * q`` (q of length n), left-padded
    to ``width``."""
    out = np.zeros((p.shape[0], width, n))
    for j in range(n):
        # Column j is p times s^(n - 1 - j): p's coefficients end n - 1 - j places from the end.
        end = width - (n - 1 - j)
        out[:, end - p.shape[1] : end, j] = p
    return out


@dataclass
class _Counters:
    """What the iterations did, for the record."""

    iterations: int = 0
    solves: int = 0
    errors: int = 0
    repairs: int = 0
    history: list[float] = field(default_factory=list)


def _feasible(lin: _Linearised, gamma: float, counters: _Counters) -> np.ndarray | None:
    """z meeting the linearised cones at γ, or None (infeasible, or the solver broke down)."""
    lin.gamma.value = gamma
    counters.solves += 1
    try:
        with warnings.catch_warnings():
            # The status is read below; an inaccurate point is judged by the exact norm anyway.
            warnings.simplefilter("ignore", UserWarning)
            lin.problem.solve(solver=cp.CLARABEL, **settings.HINF_ROBUST_CLARABEL)
    except (cp.error.SolverError, ValueError):
        counters.errors += 1
        return None
    if lin.problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or lin.u.value is None:
        return None
    return lin.u.value * lin.scale


def _bisect(lin: _Linearised, gamma_k: float, step: float, counters: _Counters):
    """The least γ below γ_k at which the linearised SOCP is feasible, and its point; None when
    none lies below ``γ_k (1 - settings.HINF_ROBUST_BISECTION_RTOL)`` (converged).

    The first trial is ``γ_k (1 - step)`` (the last iteration's decrease predicts this one's),
    stepping on down (twice as far each time) while feasible; the bracket is then halved until it is
    ``settings.HINF_ROBUST_BISECTION_FRACTION`` of the step wide (at least the relative
    tolerance): the next linearisation gains more than an exact bisection would.
    """
    hi, best = gamma_k, None
    lo, down = gamma_k * (1.0 - step), step
    while (z := _feasible(lin, lo, counters)) is not None:
        best, hi = z, lo
        down = min(2.0 * down, settings.HINF_ROBUST_STEP_RANGE[1])
        lo = hi * (1.0 - down)
    width = max(settings.HINF_ROBUST_BISECTION_RTOL, settings.HINF_ROBUST_BISECTION_FRACTION * step)
    while hi - lo > width * hi:
        mid = 0.5 * (lo + hi)
        z = _feasible(lin, mid, counters)
        if z is None:
            lo = mid
        else:
            best, hi = z, mid
    if best is None and width > settings.HINF_ROBUST_BISECTION_RTOL:
        # Nothing below the coarse bracket: try the finest step before calling it converged.
        return _feasible(lin, gamma_k * (1.0 - settings.HINF_ROBUST_BISECTION_RTOL), counters)
    return best


def _unstable_frequencies(
    structure: Structure, dset: _DesignSet, z: np.ndarray, zk: np.ndarray
) -> np.ndarray:
    """Where ``Re(phi/phi_k)`` is least for each design plant that z destabilises (it is <= 0
    somewhere on the axis when phi has a root in the closed right half plane and phi_k none)."""
    phi, phik = _characteristic(structure, dset, z), _characteristic(structure, dset, zk)
    bad = ~poly.hurwitz(phi)
    found = []
    for i in np.flatnonzero(bad):
        sizes = np.abs(
            np.concatenate([poly.roots(phi[i : i + 1])[0], poly.roots(phik[i : i + 1])[0]])
        )
        sizes = sizes[sizes > 0]
        if sizes.size == 0:
            continue
        decades = 10.0**settings.HINF_ROBUST_ROOT_DECADES
        w = log_grid(
            sizes.min() / decades, sizes.max() * decades, settings.HINF_ROBUST_STABILITY_POINTS
        )
        ratio = (poly.polyval(phi[i : i + 1], 1j * w) / poly.polyval(phik[i : i + 1], 1j * w))[
            0
        ].real
        found.append(w[np.argmin(ratio)] * np.array(settings.HINF_ROBUST_CLUSTER))
    return np.concatenate(found) if found else np.zeros(0)


def _descend(
    structure: Structure,
    dset: _DesignSet,
    weights: _Weights,
    zk: np.ndarray,
    gamma_k: float,
    step: float,
    counters: _Counters,
) -> tuple[np.ndarray, float] | None:
    """One convex-concave step: the least-γ point of the SOCP linearised at z_k that keeps every
    design plant stable (frequencies added until it does), with its exact design-set norm; None
    when no point below γ_k is found."""
    active = settings.HINF_ROBUST_ACTIVE
    for _ in range(settings.HINF_ROBUST_STABILITY_REPAIRS + 2):
        z = _bisect(_linearise(structure, dset, weights, zk, active), gamma_k, step, counters)
        if z is None:
            return None
        gamma = _set_norm(structure, dset, weights, z)
        if math.isfinite(gamma):
            if gamma < gamma_k:
                return z, gamma
            if active == 0.0:
                # With every cone imposed, gamma is at most the bisection's γ (an inner
                # approximation): a larger one is the solver's inaccuracy, and no progress.
                return None
            active = 0.0  # a pruned row rose above γ: impose them all
            continue
        extra = _unstable_frequencies(structure, dset, z, zk)
        if extra.size == 0:
            return None
        counters.repairs += 1
        dset.add_frequencies(extra)
    return None


def _iterate(
    structure: Structure,
    dset: _DesignSet,
    weights: _Weights,
    z: np.ndarray,
    counters: _Counters,
) -> tuple[np.ndarray, float, str]:
    """Convex-concave iterations from a controller that stabilises every design plant, until γ
    decreases by less than ``settings.HINF_ROBUST_RTOL``. Returns z, its design-set γ and why the
    iterations stopped."""
    gamma = _set_norm(structure, dset, weights, z)
    step = settings.HINF_ROBUST_FIRST_STEP
    low, high = settings.HINF_ROBUST_STEP_RANGE
    for _ in range(settings.HINF_ROBUST_ITERATIONS):
        counters.iterations += 1
        found = _descend(structure, dset, weights, z, gamma, step, counters)
        decrease = 0.0
        if found is not None:
            decrease = 1.0 - found[1] / gamma
            z, gamma = found
            counters.history.append(gamma)
        elif not counters.history:
            return z, gamma, "no progress"
        if decrease < settings.HINF_ROBUST_RTOL:
            # Converged on the grid: a peak between design frequencies may stand higher.
            frequencies, peak = _peaks(structure, dset, weights, z)
            if peak <= gamma * (1.0 + settings.HINF_ROBUST_RTOL):
                return z, gamma, "converged"
            dset.add_frequencies(frequencies)
            decrease, gamma = peak / gamma - 1.0, _set_norm(structure, dset, weights, z)
        step = min(max(decrease, low), high)
    return z, gamma, "iteration limit"


# --- initial controllers ------------------------------------------------------------------------


def _nominal_crossover(loop: Loop, controller: TF) -> float:
    """The nominal loop's gain crossover (rad/s), 1 when it has none on the coarse grid."""
    w = log_grid(*settings.PLOT_COARSE_GRID)
    P = freqresp(loop.plant.evaluate(loop.plant.nominal_sample()), w)
    found = crossovers(P * freqresp(controller, w), w)[0]
    return float(found) if math.isfinite(found) else 1.0


def _loop_shaping(loop: Loop, structure: Structure, dset: _DesignSet, weights: _Weights) -> TF:
    """The PID ``k (s + wc/r)^2 / (s (s + r wc))`` (``k``: ``|L(j wc)| = 1`` on the nominal
    plant) of least design-set norm over a scan of crossovers wc, fitted to the structure."""
    r = settings.HINF_ROBUST_SHAPING_RATIO
    nominal = loop.plant.evaluate(loop.plant.nominal_sample())
    best, best_gamma = None, math.inf
    for wc in log_grid(*settings.HINF_ROBUST_SHAPING_GRID):
        shape = TF(tuple(np.poly([-wc / r, -wc / r])), (1.0, r * wc, 0.0))
        gain = 1.0 / abs(freqresp(nominal, [wc])[0, 0] * freqresp(shape, [wc])[0, 0])
        candidate = TF(tuple(gain * np.array(shape.num)), shape.den)
        gamma = _set_norm(structure, dset, weights, _fitted(loop, structure, candidate))
        if gamma < best_gamma:
            best, best_gamma = candidate, gamma
    if best is None:
        raise _NoInit("no loop-shaping PID of the scan stabilises every design plant")
    return best


class _NoInit(Exception):
    """An initial controller that cannot be had (the reason is its message)."""


def _fitted(loop: Loop, structure: Structure, controller: TF) -> np.ndarray:
    """z of ``controller`` fitted to the structure (roll-off and padding factors at a multiple of
    its nominal crossover)."""
    a = settings.HINF_ROBUST_ROLLOFF_RATIO * _nominal_crossover(loop, controller)
    return structure.fit(controller, a)


def _initial(loop: Loop, structure: Structure, name: str) -> TF:
    """The initial controller ``name`` of :data:`INITS` (before fitting)."""
    if name == "hinf-reduced":
        # A reduced H∞ controller is biproper: a strictly proper structure takes one state
        # fewer, and the roll-off factor of :meth:`Structure.fit` makes up the order.
        order = structure.order if structure.proper else structure.order - 1
        if order < 1:
            raise _NoInit(f"no reduced H∞ controller fits {structure.name}")
        # Built 10 % above the optimum (settings.HINF_ROBUST_INIT_MARGIN): near the optimum the
        # central controller has a state racing to infinity, and its reduction starts the
        # iterations in a poorer basin (a derivative filter at 1e6 rad/s, γ 9.80 instead of
        # 6.99 on the seed paper's joint 1).
        full = {"order": order, "synthesis": {"margins": [settings.HINF_ROBUST_INIT_MARGIN]}}
        record = designers.designer("hinf").run(loop, full)
        if record.status != str(Status.CERTIFIED):
            raise _NoInit(f"the full-order H∞ design ended {record.status}")
        return record.controller
    if name == "qft":
        try:
            record = designers.designer("qft").run(loop, {"controller": "pid"})
        except SpecError as exc:
            raise _NoInit(f"the QFT designer refused the loop: {exc}") from None
        return record.controller
    raise SpecError("unknown initial controller", key="init", expected=f"one of {INITS}", got=name)


def _start(
    loop: Loop,
    structure: Structure,
    dset: _DesignSet,
    weights: _Weights,
    init: str | TF,
) -> tuple[np.ndarray | None, list[dict[str, Any]]]:
    """The initial z: of ``init`` (a controller, or a name of :data:`INITS`, ``"auto"`` trying
    the first two) that stabilises every design plant with the least design-set norm; None when
    none does. Every candidate is listed with its norm or why it was refused."""
    if isinstance(init, TF):
        names: list[str | TF] = [init]
    elif init == "auto":
        names = list(INITS[:2])
    elif init in INITS:
        names = [init]
    else:
        raise SpecError(
            "unknown initial controller", key="init", expected=f"auto or one of {INITS}", got=init
        )
    tried, best, best_gamma = [], None, math.inf
    for name in names:
        label = "given" if isinstance(name, TF) else name
        try:
            if isinstance(name, TF):
                controller = name
            elif name == "loop-shaping":
                controller = _loop_shaping(loop, structure, dset, weights)
            else:
                controller = _initial(loop, structure, name)
            z = _fitted(loop, structure, controller)
        except (_NoInit, SpecError) as exc:
            tried.append({"init": label, "reason": str(exc)})
            continue
        gamma = _set_norm(structure, dset, weights, z)
        note = {"init": label, "controller": controller.to_dict(), "gamma_design_set": gamma}
        if not math.isfinite(gamma):
            note["reason"] = "does not stabilise every design plant"
        tried.append(note)
        if gamma < best_gamma:
            best, best_gamma = z, gamma
    return best, tried


def design_plants(loop: Loop) -> Samples:
    """The initial design plants: nominal, corners, edge points and seeded random draws."""
    family = loop.plant
    return (
        family.nominal_sample()
        .concat(
            family.corners(),
            family.edges(settings.HINF_ROBUST_EDGE_POINTS),
            family.random(settings.HINF_ROBUST_RANDOM, settings.HINF_ROBUST_SEED),
        )
        .unique()
    )


def _frequencies(loop: Loop, samples: Samples, controller: TF) -> np.ndarray:
    """Design frequencies: log-spaced over decades around the crossovers of the samples' loops
    with ``controller``."""
    coarse = log_grid(*settings.HINF_ROBUST_COARSE_GRID)
    L = freqresp(loop.plant.evaluate(samples), coarse) * freqresp(controller, coarse)
    wc = crossovers(L, coarse)
    wc = wc[np.isfinite(wc)]
    low, high = (wc.min(), wc.max()) if wc.size else (1.0, 1.0)
    return dense_grid(
        low, high, decades=settings.HINF_ROBUST_DECADES, points=settings.HINF_ROBUST_POINTS
    )


def _exchange(
    loop: Loop, record: Design, dset: _DesignSet, certificate: Certificate, gamma_set: float
) -> bool:
    """Add to the design set the certificate's worst plant and frequency, and the dense samples
    of largest norm above the design-set γ with their peak frequencies. Whether anything new
    was added."""
    before = (len(dset.samples), dset.w.size)
    norm = certificate.spec("hinf_norm")
    norms = mixed_sensitivity_norms(loop, record)
    order = np.argsort(-norms.norms)[: settings.HINF_ROBUST_ADD_PLANTS]
    order = order[norms.norms[order] > gamma_set]
    points = [norm.parameters] if norm.parameters else []
    points += [norms.samples.point(int(i)) for i in order]
    if points:
        dset.add_plants(loop, loop.plant.points(points))
    cluster = np.array(settings.HINF_ROBUST_CLUSTER)
    peaks = [f for f in (norm.frequency, *norms.frequencies[order]) if f and math.isfinite(f)]
    dset.add_frequencies(np.outer(peaks, cluster).ravel())
    return (len(dset.samples), dset.w.size) != before


# --- the designer of a loop -------------------------------------------------------------------


#: The controller of a record without one: zero, so the record stays a valid design file;
#: ``status`` and ``diagnosis`` say why.
_NO_CONTROLLER = TF((0.0,), (1.0,))


def design(designer, loop: Loop, options) -> Design:
    """The robust H∞ design of ``loop`` with ``options`` (a :class:`HinfRobustOptions`)."""
    c = options.controller
    if c.kind == "pid-filter":
        kwargs = {"structure": "pid", "filter": c.filter}
    else:
        kwargs = {"structure": f"order-{c.order}", "proper": c.proper, "integrator": c.integrator}
    record = _design(loop, init=options.init, structure_text=c.describe(), **kwargs)
    return dataclasses.replace(record, options=options.to_dict())


def _design(
    loop: Loop,
    *,
    structure_text: str = "",
    structure: str = "pid",
    proper: bool = False,
    integrator: bool = False,
    filter: float | None = None,
    init: str | TF = "auto",
) -> Design:
    """Robust fixed-order mixed-sensitivity H∞ design of ``loop`` over its whole plant box.

    Parameters
    ----------
    loop
        The loop; it needs at least one of W_S, W_U, W_T.
    structure
        ``pid`` (``kp + ki/s + kd N s/(s + N)``) or ``order-N`` (N poles, Y monic).
    proper, integrator
        ``order-N``: X of Y's degree (else strictly proper); Y(0) = 0.
    filter
        ``pid``: a fixed derivative-filter pole N (None: N is a decision variable).
    init
        The initial controller: ``auto`` (the better of ``hinf-reduced`` and ``loop-shaping``),
        one of :data:`INITS`, or a given controller. It must stabilise every design plant.

    Returns
    -------
    Design
        ``method = "hinf-robust"``; ``status`` certified when the certificate of the loop's H∞
        specs passes (closed-loop poles of every dense sample, and ``max_norm`` if set),
        infeasible (with ``info["diagnosis"]``) when not or when no initial controller
        stabilises the design set, failed when the solver broke down. ``info`` holds
        ``gamma_worst`` (the certified worst case over the dense samples), ``gamma_nominal``,
        ``gamma_design_set``, ``worst_plant``, ``gains`` (a PID's), ``iterations``, ``solves``,
        ``rounds`` (one per exchange round), ``init``, ``stop``, ``certificate``, ``timings``.
        ``stop`` says why the iterations ended: ``converged``, ``no progress`` (the initial
        controller could not be improved on the design set; it is returned and judged like any
        other), ``iteration limit``, or why the exchange stopped.
    """
    watch = Stopwatch()
    shape = Structure.parse(structure, proper=proper, integrator=integrator, filter=filter)
    weights = _Weights(loop)
    with watch.stage("initial"):
        samples = design_plants(loop)
        coarse = log_grid(*settings.HINF_ROBUST_COARSE_GRID)
        z, tried = _start(loop, shape, _DesignSet.of(loop, samples, coarse), weights, init)
    info: dict[str, Any] = {"structure": structure_text, "init": tried}
    if z is None:
        reason = "no stabilising initial controller: " + "; ".join(
            f"{t['init']}: {t.get('reason')}" for t in tried
        )
        return _failed(loop, Status.INFEASIBLE, reason, info, watch)
    start = z
    dset = _DesignSet.of(loop, samples, _frequencies(loop, samples, shape.tf(z)))
    counters = _Counters()
    rounds: list[dict[str, Any]] = []
    best: tuple[float, np.ndarray, Design, Certificate, float] | None = None
    stop = ""
    for _ in range(settings.HINF_ROBUST_ROUNDS):
        with watch.stage("iterations"):
            z, gamma_set, stop = _iterate(shape, dset, weights, z, counters)
        if counters.solves and counters.errors == counters.solves:
            return _failed(
                loop, Status.FAILED, "solver error: every SOCP solve broke down", info, watch
            )
        record = Design(shape.tf(z), method="hinf-robust", loop=loop.name)
        with watch.stage("certificate"):
            certificate = verify(loop, record, scope=Scope.HINF)
        norm = certificate.spec("hinf_norm").value
        rounds.append(
            {
                "plants": len(dset.samples), "frequencies": int(dset.w.size),
                "gamma_design_set": gamma_set, "gamma_certified": norm,
                "stable": certificate.stability.passed, "iterations": counters.iterations,
                "stop": stop,
            }
        )  # fmt: skip
        stable = certificate.stability.passed
        if stable and (best is None or norm < best[0]):
            best = (norm, z, record, certificate, gamma_set)
        if stable and norm <= gamma_set * (1.0 + settings.HINF_ROBUST_AGREEMENT):
            break
        with watch.stage("exchange"):
            added = _exchange(loop, record, dset, certificate, gamma_set)
        if not added:
            stop = "exchange: the certificate's worst points are in the design set already"
            break
        # Go on from the current controller if it stabilises the grown design set.
        if not math.isfinite(_set_norm(shape, dset, weights, z)):
            if not math.isfinite(_set_norm(shape, dset, weights, start)):
                stop = "exchange: no controller at hand stabilises the grown design set"
                break
            z = start
    else:
        stop = "exchange: round limit"
    if best is None:
        best = (norm, z, record, certificate, gamma_set)
    return _record(loop, shape, best, counters, rounds, stop, dset, info, watch)


def _failed(loop: Loop, status: Status, reason: str, info: dict, watch: Stopwatch) -> Design:
    info.update(diagnosis=[{"spec": "synthesis", "reason": reason}], timings=watch.totals())
    return Design(
        _NO_CONTROLLER, method="hinf-robust", loop=loop.name, status=status, **split_info(info)
    )


def _record(loop, shape, best, counters, rounds, stop, dset, info, watch) -> Design:
    """The record of the best certified-stable round (or the last, when none was stable)."""
    norm, z, record, certificate, gamma_set = best
    worst = certificate.spec("hinf_norm")
    nominal = mixed_sensitivity_norms(loop, record, loop.plant.nominal_sample())
    info.update(
        gamma_worst=norm,
        gamma_nominal=float(nominal.norms[0]),
        gamma_design_set=gamma_set,
        worst_plant={"parameters": worst.parameters, "frequency": worst.frequency},
        gains=shape.gains(z),
        coefficients=z.tolist(),
        iterations=counters.iterations,
        solves=counters.solves,
        solver_errors=counters.errors,
        stability_repairs=counters.repairs,
        history=counters.history,
        rounds=rounds,
        stop=stop,
        design_set={"plants": len(dset.samples), "frequencies": int(dset.w.size)},
        certificate=certificate.to_dict(),
    )
    status = Status.CERTIFIED if certificate.passed else Status.INFEASIBLE
    if status is Status.INFEASIBLE:
        info["diagnosis"] = diagnosis(certificate)
    info["timings"] = watch.totals()
    return Design(
        record.controller,
        method="hinf-robust",
        loop=loop.name,
        status=status,
        **split_info(info),
    )
