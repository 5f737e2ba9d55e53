"""QFT designer: automatic loop shaping of a fixed-structure controller and prefilter.

The QFT bounds of a loop at a design frequency are the set of nominal loops ``L0(jw)`` for which
every template point meets every spec there. This designer imposes exactly that set, in its direct
form: for every template point ``P_i(jw)`` of every design frequency, each spec is one smooth
inequality in the controller's coefficients (``log|L_i|^2 - log|1 + L_i|^2 <= 2 log M`` and so on),
so no bound curve is interpolated and no side of a closed bound has to be chosen. Routh–Hurwitz
conditions on the nominal and corner plants keep the loop stable. casadi builds the NLP (one small
point function mapped over all template points) and minimises the objective (least
high-frequency gain by default, the QFT optimum for a fixed structure).

Solving: a seeded cloud of candidate points is evaluated on the NLP's constraints at once, and the
most promising start local solves by casadi's SQP with qpOASES (a few variables, hundreds of
inequalities, few of them active: an active-set method is about ten times faster than IPOPT
here); where no SQP start ends feasible, IPOPT takes over, slower but surer from a bad start.

The optimiser is never trusted: each candidate goes to :func:`tuner.verify.verify`; the
frequencies and plants where it fails join the design set and the NLP is solved again, until the
certificate passes or the rounds run out. The prefilter of least bandwidth that keeps ``|F T|``
inside the tracking band is then found with the controller fixed (in closed form for a first-order
prefilter), and certified again.

Every bound is tightened by a design margin (``QFT_MARGIN_DB``), so that a solution on the grid
of design frequencies has room for the peaks between them. The QFT optimum lies on the bounds
themselves, though, so once a design is certified the designer solves the exact problem (no
margin) from it, with exchange rounds of its own, and keeps that design if the certificate passes
it. Until then candidates are judged by a lighter certificate (fewer plants, a coarser grid); only
the design returned is judged by the full one, and if it fails there, the exchange goes on.
"""

from __future__ import annotations

import ctypes
import dataclasses
import io
import itertools
import math
import os
import sys
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager, redirect_stdout
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from scipy.stats import qmc

from tuner import settings
from tuner.certificate import Certificate, verify
from tuner.designers.base import Status, Stopwatch, diagnosis, split_info
from tuner.designs import Design
from tuner.errors import SpecError
from tuner.lti.grid import crossovers
from tuner.lti.loops import rational_plant
from tuner.lti.response import freqresp
from tuner.lti.tf import TF
from tuner.spec.plant import Samples
from tuner.spec.problem import Loop
from tuner.spec.specs import PREFILTER_STRUCTURES, ControllerStructure, Objective, magnitude

_LN10 = math.log(10.0)
#: The C library, for fflush (see _c_stdout_silenced).
_LIBC = ctypes.CDLL(None)


# --- structures: coefficients as functions of the (positive) variables ------------------------


@dataclass(frozen=True)
class _Structure:
    """A parametrised transfer function: variable names, coefficient lists, bounds.

    ``coefficients(v)`` returns numerator and denominator coefficient lists (descending powers of
    s) of casadi expressions in the variable vector ``v``. Every variable is positive and is
    optimised as its logarithm, except those named in ``zero_allowed``: these are optimised
    directly on ``[0, upper]``, so that a gain whose best value is zero (the integral gain of a
    PID on an integrating plant, often) can reach it instead of stopping at a floor whose
    low-frequency side effects then shape the whole design.
    """

    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    build: Any  # v -> (num list, den list)
    hf_gain: Any = None  # v -> expression, for controllers
    zero_allowed: frozenset[str] = frozenset()

    def coefficients(self, v: ca.SX) -> tuple[list, list]:
        return self.build(v)

    @property
    def linear(self) -> np.ndarray:
        """Which variables are optimised directly (the others as logarithms)."""
        return np.array([name in self.zero_allowed for name in self.names], dtype=bool)

    def values(self, x):
        """Variable values from optimisation variables (numeric or symbolic)."""
        if isinstance(x, np.ndarray):
            return np.where(self.linear, x, np.exp(np.where(self.linear, 0.0, x)))
        return ca.vertcat(*[x[j] if flag else ca.exp(x[j]) for j, flag in enumerate(self.linear)])

    def variables(self, values: np.ndarray) -> np.ndarray:
        """Optimisation variables of numeric values (the inverse of :meth:`values`)."""
        values = np.asarray(values, dtype=float)
        return np.where(self.linear, values, np.log(np.where(self.linear, 1.0, values)))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Box of the optimisation variables; a zero-allowed variable starts at 0."""
        lower = np.where(self.linear, 0.0, np.log(self.lower))
        return lower, self.variables(self.upper)


def _poly_product(factors: Sequence[Sequence]) -> list:
    """Coefficients of a product of polynomials given as coefficient lists."""
    result: list = [1.0]
    for factor in factors:
        out = [0.0] * (len(result) + len(factor) - 1)
        for i, a in enumerate(result):
            for j, b in enumerate(factor):
                out[i + j] = out[i + j] + a * b
        result = out
    return result


def controller_structure(structure: ControllerStructure) -> _Structure:
    """The parametrisation of a controller structure."""
    low, high = settings.QFT_VALUE_RANGE
    if structure.kind == "gain":
        return _Structure(("k",), (low,), (high,), lambda v: ([v[0]], [1.0]), lambda v: v[0])
    if structure.kind == "pid":
        return _Structure(
            ("kp", "ki", "kd"),
            (low,) * 3,
            (high,) * 3,
            lambda v: ([v[2], v[0], v[1]], [1.0, 0.0]),
            lambda v: v[2],
            frozenset({"ki"}),
        )
    if structure.kind == "pid-filter":
        fixed = structure.filter

        def pid_filter(v: ca.SX) -> tuple[list, list]:
            kp, ki, kd = v[0], v[1], v[2]
            n = fixed if fixed is not None else v[3]
            return [kp + kd * n, kp * n + ki, ki * n], [1.0, n, 0.0]

        names = ("kp", "ki", "kd") + (() if fixed is not None else ("N",))
        return _Structure(
            names,
            (low,) * len(names),
            (high,) * len(names),
            pid_filter,
            lambda v: v[0] + v[2] * (fixed if fixed is not None else v[3]),
            frozenset({"ki"}),
        )
    zeros, poles = structure.zeros, structure.poles
    names = ("k", *(f"z{i + 1}" for i in range(zeros)), *(f"p{i + 1}" for i in range(poles)))

    def lead_lag(v: ca.SX) -> tuple[list, list]:
        num = _poly_product([[v[0]]] + [[1.0 / v[1 + i], 1.0] for i in range(zeros)])
        den_factors = [[1.0 / v[1 + zeros + j], 1.0] for j in range(poles)]
        if structure.integrator:
            den_factors.append([1.0, 0.0])
        return num, _poly_product(den_factors)

    def lead_lag_hf(v: ca.SX) -> ca.SX:
        gain = v[0]
        for j in range(poles):
            gain = gain * v[1 + zeros + j]
        for i in range(zeros):
            gain = gain / v[1 + i]
        return gain

    return _Structure(names, (low,) * len(names), (high,) * len(names), lead_lag, lead_lag_hf)


def prefilter_structure(kind: str) -> _Structure | None:
    """The parametrisation of a prefilter structure (unit DC gain); None for ``none``."""
    if kind not in PREFILTER_STRUCTURES:
        raise SpecError(
            "unknown prefilter structure", expected=f"one of {list(PREFILTER_STRUCTURES)}", got=kind
        )
    low, high = settings.QFT_VALUE_RANGE
    if kind == "none":
        return None
    if kind == "first-order":
        return _Structure(("alpha",), (low,), (high,), lambda v: ([v[0]], [1.0, v[0]]))
    zeta_low, zeta_high = settings.QFT_DAMPING_RANGE
    return _Structure(
        ("wn", "zeta"),
        (low, zeta_low),
        (high, zeta_high),
        lambda v: ([v[0] ** 2], [1.0, 2 * v[1] * v[0], v[0] ** 2]),
    )


def _numeric(structure: _Structure, values: np.ndarray) -> TF:
    """The transfer function of a structure at numeric variable values.

    A root at s = 0 common to numerator and denominator (a PID whose integral gain is zero) is
    cancelled: it is no pole of the controller.
    """
    v = ca.SX.sym("v", len(structure.names))
    num, den = structure.coefficients(v)
    f = ca.Function("coefficients", [v], [ca.vertcat(*num), ca.vertcat(*den)])
    n, d = (np.array(c).ravel().tolist() for c in f(values))
    while len(n) > 1 and len(d) > 1 and n[-1] == 0.0 and d[-1] == 0.0:
        n, d = n[:-1], d[:-1]
    return TF(tuple(n), tuple(d))


# --- complex arithmetic on (re, im) pairs of casadi expressions --------------------------------


def _at_jw(coefficients: Sequence, w) -> tuple:
    """Value of a polynomial at s = jw as (re, im), for a numeric or a symbolic w (a casadi
    column of frequencies gives columns of values).

    ``(jw)^p = w^p j^p`` with ``j^p`` cycling through 1, j, -1, -j: exact, no complex powers.
    """
    n = len(coefficients) - 1
    re, im = 0.0, 0.0
    for k, c in enumerate(coefficients):
        p = n - k
        term = c * w**p
        re, im = [(re + term, im), (re, im + term), (re - term, im), (re, im - term)][p % 4]
    return re, im


def _ratio(num: tuple, den: tuple) -> tuple:
    """(a + jb)/(c + jd) as (re, im)."""
    (a, b), (c, d) = num, den
    scale = c * c + d * d
    return (a * c + b * d) / scale, (b * c - a * d) / scale


def _log_abs2(re, im):
    return ca.log(re * re + im * im)


# --- the design set ------------------------------------------------------------------------


@dataclass
class _DesignSet:
    """Design frequencies, template samples per frequency, and plants held stable by Routh."""

    frequencies: list[float]
    samples: Samples
    stable_samples: Samples
    w_range: tuple[float, float]

    def add_frequency(self, w: float) -> bool:
        """Add ``w`` (clipped to the design range) unless one within 0.5 % is there already."""
        w = min(max(w, self.w_range[0]), self.w_range[1])
        if any(abs(math.log(w / f)) < 5e-3 for f in self.frequencies):
            return False
        self.frequencies = sorted([*self.frequencies, w])
        return True

    def add_sample(self, parameters: Mapping[str, float], plant) -> bool:
        """Add a plant sample to the templates (and the Routh set) unless present."""
        point = plant.points([parameters])
        if np.any(np.all(np.isclose(self.samples.values, point.values[0]), axis=1)):
            return False
        self.samples = self.samples.concat(point)
        self.stable_samples = self.stable_samples.concat(point)
        return True


def design_frequencies(loop: Loop) -> tuple[float, ...]:
    """Automatic design frequencies: log-spaced around the highest finite spec band edge."""
    finite = _band_edges(loop)
    reference = _reference_frequency(loop)
    low = reference / 10**settings.QFT_DECADES_BELOW
    high = reference * 10**settings.QFT_DECADES_ABOVE
    decades = settings.QFT_DECADES_BELOW + settings.QFT_DECADES_ABOVE
    points = round(decades * settings.QFT_POINTS_PER_DECADE) + 1
    grid = np.logspace(math.log10(low), math.log10(high), points)
    # Sparse tails on both sides: where a high-gain (or sluggish) candidate would have its
    # crossover, or its low-frequency bump, outside the main grid.
    tail = settings.QFT_TAIL_DECADES
    tail_points = round(tail * settings.QFT_TAIL_POINTS_PER_DECADE)
    below = np.logspace(math.log10(low) - tail, math.log10(low), tail_points + 1)[:-1]
    above = np.logspace(math.log10(high), math.log10(high) + tail, tail_points + 1)[1:]
    grid = np.concatenate([below, grid, above])
    # Band edges join the grid exactly, replacing a grid point within 1 % of them.
    edges_in = [e for e in finite if low <= e <= high]
    kept = [g for g in grid if all(abs(math.log(g / e)) > 0.01 for e in edges_in)]
    return tuple(sorted({*kept, *edges_in}))


def _band_edges(loop: Loop) -> list[float]:
    """The finite, positive band edges of the loop's QFT specs."""
    edges = [m.band.high for m in loop.qft.magnitudes] + [m.band.low for m in loop.qft.magnitudes]
    if loop.qft.tracking is not None:
        edges += [loop.qft.tracking.band.high, loop.qft.tracking.band.low]
    return [e for e in edges if math.isfinite(e) and e > 0]


def _reference_frequency(loop: Loop) -> float:
    """The highest finite band edge, else the nominal plant's unit-gain frequency."""
    edges = _band_edges(loop)
    return max(edges) if edges else _nominal_crossover_guess(loop)


def _nominal_crossover_guess(loop: Loop) -> float:
    """Where |P0(jw)| = 1, or 1 rad/s: a reference frequency for a loop without band edges."""
    w = np.logspace(-4, 5, 901)
    wc = crossovers(freqresp(loop.plant.evaluate(loop.plant.nominal_sample()), w), w)[0]
    return float(wc) if math.isfinite(wc) else 1.0


# --- the NLP ---------------------------------------------------------------------------------


@dataclass
class _Problem:
    """One NLP over the controller (and prefilter) variables for the current design set.

    The constraint bounds come in two sets, by design margin (dB): the design margin
    ``QFT_MARGIN_DB`` and 0 (the exact bounds); one built problem serves both.
    """

    nlp: dict
    bounds: dict[float, tuple[np.ndarray, np.ndarray]]  # margin (dB) -> (lbg, ubg)
    lbx: np.ndarray
    ubx: np.ndarray
    n_controller: int
    derivatives: dict  # the SQP's jac_fg and hess_lag (see _derivatives)
    _ipopt: Any = None
    _constraints: Any = None  # constraints and objective as one expanded function of x
    _screens: dict = field(default_factory=dict)  # point count -> it, mapped over that many

    def padded(self, points: np.ndarray) -> np.ndarray:
        """Points (a vector, or one per row) completed with the crossover variable, if the NLP
        has one and they lack it: the middle of its range."""
        missing = self.lbx.size - points.shape[-1]
        if missing == 0:
            return points
        middle = 0.5 * (self.lbx[-1] + self.ubx[-1])
        return np.concatenate([points, np.full((*points.shape[:-1], missing), middle)], axis=-1)

    def screen(self, points: np.ndarray) -> np.ndarray:
        """Every constraint and, last, the objective at many points at once, shape
        ``(constraints + 1, points)``: the NLP's own functions, expanded and mapped."""
        count = len(points)
        if count not in self._screens:
            if self._constraints is None:
                outputs = ca.vertcat(self.nlp["g"], self.nlp["f"])
                self._constraints = ca.Function("g", [self.nlp["x"]], [outputs]).expand()
            self._screens[count] = self._constraints.map(count)
        return np.array(self._screens[count](self.padded(points).T))

    def solver(self, method: str):
        """``sqp`` or ``ipopt`` on this NLP. The SQP is built afresh for every solve (about a
        millisecond, its derivatives being given): qpOASES starts each QP from the working set
        of the last, so a reused SQP ends where the solves before it led, not where its own start
        does. IPOPT keeps no such state and is built once."""
        if method == "sqp":
            with _c_stdout_silenced():
                options = {**settings.QFT_SQP, **self.derivatives}
                return ca.nlpsol("qft_sqp", "sqpmethod", self.nlp, options)
        if self._ipopt is None:
            self._ipopt = ca.nlpsol("qft_ipopt", "ipopt", self.nlp, settings.QFT_IPOPT)
        return self._ipopt


@contextmanager
def _c_stdout_silenced() -> Iterator[None]:
    """Discard what native code writes to standard output meanwhile.

    qpOASES prints its copyright notice each time it sets up a solver, and with ``--json``
    standard output must hold only the JSON document. casadi routes native output through
    Python's ``sys.stdout``, and C stdio writes to file descriptor 1: both are redirected, and
    C's buffer is flushed before the descriptor is restored, so nothing arrives later.
    """
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
        with redirect_stdout(io.StringIO()):
            yield
    finally:
        _LIBC.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)


#: Rows of the per-point quantities of :func:`_point_function`.
_LOG_T, _NEG_LOG_1L, _LOG_CS, _LOG_FT = range(4)


def _point_function(controller: _Structure, prefilter: _Structure | None, n: int) -> ca.Function:
    """``log|.|^2`` quantities of one template point at one frequency.

    Inputs: the optimisation variables and ``(Re P, Im P, w)``. Outputs, by row: ``log|T|^2``,
    ``-log|1 + L|^2`` (= ``log|S|^2``), ``log|C S|^2`` and ``log|F T|^2``. ``log|1 + L|^2`` and
    ``log|T|^2 = -log|1 + 1/L|^2`` go through log1p: exact to rounding both where |L| is small
    and where it is large (an integrating loop near DC, where T -> 1 and the tracking constraints
    live in the last digits of a plain ``log|L|^2 - log|1 + L|^2``).
    """
    x = ca.SX.sym("x", n)
    data = ca.SX.sym("d", 3)
    p_re, p_im, w = data[0], data[1], data[2]
    nc = len(controller.names)
    c_num, c_den = controller.coefficients(controller.values(x[:nc]))
    c_re, c_im = _ratio(_at_jw(c_num, w), _at_jw(c_den, w))
    l_re, l_im = p_re * c_re - p_im * c_im, p_re * c_im + p_im * c_re
    abs2 = l_re * l_re + l_im * l_im
    log_1l = ca.log1p(2 * l_re + abs2)
    log_t = -ca.log1p((2 * l_re + 1) / abs2)
    log_f = 0.0  # no prefilter: F = 1
    if prefilter is not None:
        f_num, f_den = prefilter.coefficients(prefilter.values(x[nc : nc + len(prefilter.names)]))
        log_f = _log_abs2(*_ratio(_at_jw(f_num, w), _at_jw(f_den, w)))
    outputs = ca.vertcat(log_t, -log_1l, _log_abs2(c_re, c_im) - log_1l, log_f + log_t)
    return ca.Function("point", [x, data], [outputs])


def _spec_rows(loop: Loop, w: np.ndarray, p_values: np.ndarray, margin_db: float):
    """Which point quantities every spec bounds, and the bounds: indices into the column-major
    ``(4, points)`` output of the mapped point function, lower and upper bounds.

    Point ``i * W + k`` is template plant ``i`` at design frequency ``k``. Every bound is
    tightened by ``margin_db``.
    """
    margin = 2 * margin_db / 20 * _LN10
    plants = p_values.shape[0]
    point = np.arange(plants * w.size)
    index, lower, upper = [], [], []

    def add(row: int, band, lo, hi) -> None:
        """``lo <= quantity <= hi`` at the points whose frequency is in ``band``."""
        inside = np.tile(band.mask(w), plants)
        index.append(4 * point[inside] + row)
        lower.append(np.broadcast_to(lo, point.shape)[inside])
        upper.append(np.broadcast_to(hi, point.shape)[inside])

    for spec in loop.qft.magnitudes:
        limit = np.tile(2 * np.log(spec.limit(w)) - margin, plants)
        if spec.kind == "stability":
            add(_LOG_T, spec.band, -np.inf, limit)
        elif spec.kind == "sensitivity":
            add(_NEG_LOG_1L, spec.band, -np.inf, limit)
        elif spec.kind == "input_disturbance":  # |P S|: the plant's part is a constant
            add(_NEG_LOG_1L, spec.band, -np.inf, limit - np.log(np.abs(p_values.ravel()) ** 2))
        else:  # control_effort
            add(_LOG_CS, spec.band, -np.inf, limit)
    tracking = loop.qft.tracking
    if tracking is not None:
        lo, hi = _tracking_limits(tracking, w, margin_db)
        add(_LOG_FT, tracking.band, np.tile(lo, plants), np.tile(hi, plants))
    return (np.concatenate(index), np.concatenate(lower), np.concatenate(upper))


def _tracking_limits(tracking, w: np.ndarray, margin_db: float) -> tuple[np.ndarray, np.ndarray]:
    """``log|T_L|^2`` and ``log|T_U|^2`` at ``w``, tightened by ``margin_db``.

    The upper margin shrinks towards low frequencies: an integrating loop has ``|F T| -> 1`` as
    w -> 0, and so does a typical ``T_U``, so no fixed margin could be kept there; half of the
    room ``T_U`` leaves above 0 dB is used instead, where that is less; likewise the lower margin
    for a ``T_L`` that approaches 0 dB. Neither takes more than half the band, so the tightened
    band is never empty (IPOPT rejects ``lbg > ubg``).
    """
    lower_db = 20 * np.log10(magnitude(tracking.lower, w))
    upper_db = 20 * np.log10(magnitude(tracking.upper, w))
    half_band = np.maximum(0.0, 0.5 * (upper_db - lower_db))
    upper_margin = np.minimum.reduce([np.full_like(w, margin_db), np.maximum(0.0, 0.5 * upper_db),
                                      half_band])  # fmt: skip
    lower_margin = np.minimum.reduce([np.full_like(w, margin_db), np.maximum(0.0, -0.5 * lower_db),
                                      half_band])  # fmt: skip
    to_log2 = _LN10 / 10  # dB -> log|.|^2
    return (lower_db + lower_margin) * to_log2, (upper_db - upper_margin) * to_log2


def _routh_pivots(coefficients: Sequence) -> list:
    """First column of the Routh array (all positive iff every root is in the open LHP)."""
    n = len(coefficients) - 1
    upper = list(coefficients[0::2])
    lower = list(coefficients[1::2])
    width = n // 2 + 1
    upper += [0.0] * (width - len(upper))
    lower += [0.0] * (width - len(lower))
    pivots = [upper[0], lower[0]]
    for _ in range(n - 1):
        nxt = [upper[k + 1] - upper[0] / lower[0] * lower[k + 1] for k in range(width - 1)] + [0.0]
        upper, lower = lower, nxt
        pivots.append(lower[0])
    return pivots[: n + 1]


def _build(
    loop: Loop,
    design_set: _DesignSet,
    controller: _Structure,
    prefilter: _Structure | None,
    objective: Objective,
    limits: Mapping[str, tuple[float, float]],
) -> _Problem:
    """The NLP of a design set: every spec at every template point, Routh–Hurwitz, objective.

    The spec constraints are one small point function mapped over all (plant, frequency)
    points, so building and differentiating the NLP costs the same for any design set size.
    """
    nc = len(controller.names)
    nf = len(prefilter.names) if prefilter else 0
    crossover = any(name == "crossover" and w > 0 for name, w in objective.weights)
    n = nc + nf + (1 if crossover else 0)

    w = np.array(design_set.frequencies)
    p_values = freqresp(loop.plant.evaluate(design_set.samples), w)
    rows = {m: _spec_rows(loop, w, p_values, m) for m in (settings.QFT_MARGIN_DB, 0.0)}
    index = rows[0.0][0]
    flat = p_values.ravel()
    data = ca.DM(np.vstack([flat.real, flat.imag, np.tile(w, p_values.shape[0])]))
    x = ca.MX.sym("x", n)
    point = _point_function(controller, prefilter, n)
    spec_g = ca.vec(point.map(flat.size)(x, data))[index.tolist()]

    others, lbo, ubo = _other_constraints(loop, design_set, controller, objective, n)
    other_g, objective_value = others(x)
    g = ca.vertcat(spec_g, other_g)
    lbx_c, ubx_c = controller.bounds()
    lbx_f, ubx_f = prefilter.bounds() if prefilter else (np.zeros(0), np.zeros(0))
    lbx, ubx = np.concatenate([lbx_c, lbx_f]), np.concatenate([ubx_c, ubx_f])
    for j, name in enumerate(controller.names):
        if name in limits:
            lo, hi = _limit_variables(controller, j, limits[name])
            lbx[j], ubx[j] = max(lbx[j], lo), min(ubx[j], hi)
    if crossover:
        lbx = np.append(lbx, math.log(design_set.w_range[0]))
        ubx = np.append(ubx, math.log(design_set.w_range[1]))
    bounds = {
        m: (np.concatenate([lbg, lbo]), np.concatenate([ubg, ubo]))
        for m, (_, lbg, ubg) in rows.items()
    }
    return _Problem(
        {"x": x, "f": objective_value, "g": g},
        bounds,
        lbx,
        ubx,
        nc,
        _derivatives(point, others, index, data, n),
    )


def _derivatives(point: ca.Function, others: ca.Function, index: np.ndarray, data: ca.DM,
                 n: int) -> dict[str, ca.Function]:  # fmt: skip
    """The SQP's constraint Jacobian and Lagrangian Hessian (casadi's ``jac_fg`` and
    ``hess_lag``), assembled from the derivatives of one point: the point function's Jacobian
    and multiplier-weighted Hessian, mapped over all points (the Hessian summed by the map).

    casadi derives the same from the mapped graph, but those functions cost about three times
    as much to evaluate, and a solve is mostly their evaluations.
    """
    x, d, weights = ca.SX.sym("x", n), ca.SX.sym("d", 3), ca.SX.sym("m", 4)
    q = point(x, d)
    point_jacobian = ca.Function("point_jac", [x, d], [q, ca.densify(ca.jacobian(q, x)).T])
    point_hessian = ca.Function(
        "point_hess", [x, d, weights], [ca.densify(ca.hessian(ca.dot(weights, q), x)[0])]
    )
    c, f = others(x)
    lam_c, lam_f = ca.SX.sym("lam_c", c.numel()), ca.SX.sym("lam_f")
    others_jacobian = ca.Function(
        "others_jac", [x], [f, ca.gradient(f, x), c, ca.densify(ca.jacobian(c, x))]
    )
    others_hessian = ca.Function(
        "others_hess", [x, lam_f, lam_c],
        [ca.densify(ca.hessian(lam_f * f + ca.dot(lam_c, c), x)[0])],
    )  # fmt: skip

    points, rows = data.shape[1], index.tolist()
    X, p = ca.MX.sym("x", n), ca.MX.sym("p", 0)
    LF, LG = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", index.size + c.numel())
    values, jacobian_t = point_jacobian.map("points_jac", "serial", points, [0], [])(X, data)
    f_value, f_gradient, c_value, c_jacobian = others_jacobian(X)
    jac_fg = ca.Function(
        "nlp_jac_fg", [X, p],
        [f_value, f_gradient, ca.vertcat(ca.vec(values)[rows], c_value),
         ca.vertcat(jacobian_t.T[rows, :], c_jacobian)],
        ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"],
    )  # fmt: skip
    # The multipliers of the spec rows, scattered back to (quantity, point).
    scatter = ca.DM(ca.Sparsity.triplet(4 * points, index.size, rows, list(range(index.size))), 1.0)
    point_weights = ca.reshape(ca.mtimes(scatter, LG[: index.size]), 4, points)
    summed = point_hessian.map("points_hess", "serial", points, [0], [0])
    hessian = summed(X, data, point_weights) + others_hessian(X, LF, LG[index.size :])
    hess_lag = ca.Function(
        "nlp_hess_l", [X, p, LF, LG], [hessian], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]
    )
    return {"jac_fg": jac_fg, "hess_lag": hess_lag}


def _limit_variables(structure: _Structure, j: int, limit: tuple[float, float]) -> tuple:
    """A gain limit ``(low, high)`` on variable ``j`` in optimisation variables."""
    if structure.linear[j]:
        return limit
    return math.log(limit[0]), math.log(limit[1])


def _other_constraints(loop, design_set, controller: _Structure, objective: Objective, n: int):
    """Routh–Hurwitz pivots on the plants held stable (each >= 0) and the crossover condition if
    the objective has one; and the objective: one function of x with these two outputs."""
    x = ca.SX.sym("x", n)
    nc = len(controller.names)
    v_c = controller.values(x[:nc])
    c_num, c_den = controller.coefficients(v_c)
    constraints, lower, upper = [], [], []
    num, den = rational_plant(loop.plant.evaluate(design_set.stable_samples))
    rows = max(num.shape[0], den.shape[0])
    num = np.broadcast_to(num, (rows, num.shape[1]))
    den = np.broadcast_to(den, (rows, den.shape[1]))
    for i in range(rows):
        char = _poly_add(
            _poly_product([den[i].tolist(), c_den]), _poly_product([num[i].tolist(), c_num])
        )
        pivots = _routh_pivots(char)[1:]
        constraints += [pivot / char[0] for pivot in pivots]
        lower += [0.0] * len(pivots)
        upper += [np.inf] * len(pivots)
    terms = []
    for name, weight in objective.weights:
        if weight == 0:
            continue
        if name == "hf-gain":
            terms.append(weight * ca.log(controller.hf_gain(v_c)))
        else:
            log_wc = x[-1]
            terms.append(weight * log_wc)
            nominal = _nominal_coefficients(loop)
            constraints.append(_crossover_residual(nominal, c_num, c_den, ca.exp(log_wc)))
            lower.append(0.0)
            upper.append(0.0)
    function = ca.Function("others", [x], [ca.vertcat(*constraints), sum(terms)])
    return function, np.array(lower), np.array(upper)


def _poly_add(a: Sequence, b: Sequence) -> list:
    width = max(len(a), len(b))
    a = [0.0] * (width - len(a)) + list(a)
    b = [0.0] * (width - len(b)) + list(b)
    return [p + q for p, q in zip(a, b, strict=True)]


def _nominal_coefficients(loop: Loop) -> tuple[np.ndarray, np.ndarray, float]:
    """Nominal plant coefficients (Padé-free: |exp(-jw tau)| = 1 does not change |L0|)."""
    value = loop.plant.evaluate(loop.plant.nominal_sample())
    return value.num[0], value.den[0], float(np.atleast_1d(value.delay)[0])


def _crossover_residual(nominal, c_num, c_den, wc) -> ca.SX:
    """``log|L0(j wc)|^2``: zero at the gain crossover (wc symbolic)."""
    p_num, p_den, _ = nominal
    parts = [
        _at_jw(coefficients, wc) for coefficients in (p_num.tolist(), p_den.tolist(), c_num, c_den)
    ]
    logs = [ca.log(re * re + im * im) for re, im in parts]
    return logs[0] - logs[1] + logs[2] - logs[3]


# --- the designer ----------------------------------------------------------------------------


@dataclass
class _Candidate:
    x: np.ndarray
    objective: float
    feasible: bool
    violation: float
    controller: TF
    prefilter: TF | None
    n_controller: int
    certificate: Certificate | None = None


def design(designer, loop: Loop, options) -> Design:
    """The QFT design of ``loop`` with ``options`` (a :class:`QFTOptions`)."""
    template = None if options.template is None else loop.plant.points(list(options.template))
    record = _design(
        loop, controller=options.controller, prefilter=options.prefilter,
        objective=options.objective, frequencies=options.frequencies, limits=options.limits,
        template=template, starts=options.starts, seed=options.seed, rounds=options.rounds,
        descend=options.descend,
    )  # fmt: skip
    return dataclasses.replace(record, options=options.to_dict())


def _design(
    loop: Loop,
    *,
    controller: ControllerStructure | None = None,
    prefilter: str | None = None,
    objective: Objective | None = None,
    frequencies: Sequence[float] | None = None,
    limits: Mapping[str, tuple[float, float]] | None = None,
    template: Samples | None = None,
    starts: int = settings.QFT_STARTS,
    seed: int = settings.QFT_SEED,
    rounds: int = settings.QFT_EXCHANGE_ROUNDS,
    descend: bool = True,
) -> Design:
    """Shape a fixed-structure controller (and prefilter) for ``loop`` the QFT way, certified.

    Parameters
    ----------
    loop
        The loop: plant family and ``[qft]`` specs. Its ``[qft]`` options give the defaults.
    controller
        Controller structure (default: the loop's, else ``pid``).
    prefilter
        ``none``, ``first-order`` or ``second-order``. Default: the loop's; else, with a tracking
        spec, the simplest that certifies (first order, then second order), and none without.
        A second-order design that does not certify is tried again from the first-order design
        (its pole taken over by the second-order prefilter: ``_second_order_start``).
    objective
        What to minimise (default ``hf-gain``).
    frequencies
        Design frequencies (default: the loop's, else chosen from the specs).
    limits
        Optional ``name -> (low, high)`` limits on named controller gains.
    template
        Plant samples of the templates (default: nominal, corners and box edges).
    starts, seed
        Seeded multi-start.
    rounds
        At most this many solve-certify-exchange rounds.
    descend
        Whether to descend past the first certified design (see the module docstring).

    Returns
    -------
    Design
        ``status`` is ``certified`` (the independent certificate passed) or ``infeasible`` (with
        ``info["diagnosis"]``: which spec, where, by how much, for the best design found).
    """
    options = loop.qft.options
    structure = controller or options.controller or ControllerStructure("pid")
    objective = objective or options.objective or Objective()
    limits = dict(limits or {})
    kind = prefilter or options.prefilter
    _check_options(loop, structure, kind, limits, starts, rounds)
    model = controller_structure(structure)
    if kind is None:
        kinds = ["first-order", "second-order"] if loop.qft.tracking is not None else ["none"]
    else:
        kinds = [kind]
    attempts: list[dict[str, Any]] = []
    first_order: Design | None = None

    def attempt(kind: str, warm: Sequence[np.ndarray] = (), seeded: bool = False) -> Design:
        result = _design_with(
            loop, model, structure, kind, objective, frequencies, limits, template, starts, seed,
            rounds, descend, warm,
        )  # fmt: skip
        entry = {"prefilter": kind, "status": result.status}
        if seeded:
            entry["seeded_from"] = "first-order"
        attempts.append({**entry, "seconds": result.timings["total"]})
        return result

    for candidate_kind in kinds:
        result = attempt(candidate_kind)
        if candidate_kind == "first-order":
            first_order = result
        if candidate_kind == "second-order" and result.status != Status.CERTIFIED:
            # The extra prefilter variables can leave every start infeasible: continue from the
            # first-order design instead, whose pole the second-order prefilter can take over.
            first_order = first_order or attempt("first-order")
            start = _second_order_start(first_order, model)
            result = attempt("second-order", [start], seeded=True)
        if result.status == Status.CERTIFIED:
            break
    if len(attempts) > 1:
        # The record's timings cover its own run; the attempts before it count in the total.
        timings = {**result.timings, "total": sum(a["seconds"] for a in attempts)}
        details = {**result.details, "attempts": attempts}
        result = dataclasses.replace(result, timings=timings, details=details)
    return result


def _second_order_start(first_order: Design, model: _Structure) -> np.ndarray:
    """Variables of the controller of a first-order-prefilter design with a second-order
    prefilter that continues it: ``wn^2/(s^2 + 2 zeta wn s + wn^2)`` with zeta at its upper
    bound and ``wn = alpha (zeta + sqrt(zeta^2 - 1))`` has the first-order pole ``alpha`` as its
    slow pole, and its other pole (zeta + sqrt(zeta^2 - 1))^2 times faster (about 100 at
    zeta = 5), so the loop's tracking hardly changes."""
    gains = first_order.details["gains"]
    controller = model.variables([gains[name] for name in model.names])
    zeta = settings.QFT_DAMPING_RANGE[1]
    wn = gains["alpha"] * (zeta + math.sqrt(zeta**2 - 1))
    return np.concatenate([controller, prefilter_structure("second-order").variables([wn, zeta])])


def _check_options(loop, structure, kind, limits, starts, rounds) -> None:
    if kind is not None and kind not in PREFILTER_STRUCTURES:
        raise SpecError(
            "unknown prefilter structure", expected=f"one of {list(PREFILTER_STRUCTURES)}", got=kind
        )
    if kind not in (None, "none") and loop.qft.tracking is None:
        raise SpecError(
            f"a prefilter needs a tracking spec, and loop {loop.name!r} has none", got=kind
        )
    names = controller_structure(structure).names
    for name, (low, high) in limits.items():
        if name not in names:
            raise SpecError("unknown gain in limits", expected=f"one of {list(names)}", got=name)
        if not 0 < low < high:
            raise SpecError(f"`0 < low < high` must hold for {name}", got=(low, high))
    for name, value in (("starts", starts), ("rounds", rounds)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise SpecError(f"`{name} >= 1` must hold", expected="an integer", got=value)
    if not loop.qft.magnitudes and loop.qft.tracking is None:
        raise SpecError(f"loop {loop.name!r} has no [qft] specs to design for")


def _design_with(
    loop, model, structure, kind, objective, frequencies, limits, template, starts, seed, rounds,
    descend, warm: Sequence[np.ndarray] = (),
) -> Design:  # fmt: skip
    watch = Stopwatch()
    prefilter_model = prefilter_structure(kind)
    design_set = _initial_set(loop, frequencies, template)
    guess = _initial_guess(loop, model, prefilter_model, structure)
    linear = np.concatenate(
        [model.linear, prefilter_model.linear if prefilter_model else np.zeros(0, dtype=bool)]
    )
    cloud = _initial_points(guess, linear, settings.QFT_CLOUD, seed)
    search = _Search(loop, design_set, model, prefilter_model, objective, limits, cloud, starts,
                     watch, provisional=descend)  # fmt: skip
    margin = settings.QFT_MARGIN_DB
    best = search.rounds(rounds, list(warm), margin, screen=True)
    if descend and best.certificate.passed:
        # The QFT optimum lies on the exact bounds: solve without the margin from the design
        # found, unless that sits at the objective's floor already (e.g. Kd at its lower bound).
        ordered = [best]
        if best.objective > search.objective_floor() + settings.QFT_FLOOR_TOL:
            exact = search.rounds(settings.QFT_EXACT_ROUNDS, [best.x], 0.0, screen=False)
            if exact.certificate.passed and exact.objective < best.objective:
                ordered.insert(0, exact)
        best = search.confirmed(ordered, rounds, margin)
    return _record(loop, structure, kind, objective, best, design_set, search.history, watch)


@dataclass
class _Search:
    """Solve-certify-exchange rounds on one growing design set."""

    loop: Loop
    design_set: _DesignSet
    model: _Structure
    prefilter_model: _Structure | None
    objective: Objective
    limits: Mapping[str, tuple[float, float]]
    cloud: np.ndarray  # seeded candidate points, one per row, screened for starts
    starts: int  # local solves from the screened cloud
    watch: Stopwatch
    #: Judge candidates by the lighter certificate only (the caller confirms the one it keeps).
    provisional: bool = False
    history: list[dict[str, Any]] = field(default_factory=list)
    _built: tuple[tuple, _Problem] | None = None
    _floor: float | None = None

    def problem(self) -> _Problem:
        """The NLP of the current design set (rebuilt only when the set has grown)."""
        key = (len(self.design_set.frequencies), len(self.design_set.samples))
        if self._built is None or self._built[0] != key:
            with self.watch.stage("build"):
                problem = _build(self.loop, self.design_set, self.model, self.prefilter_model,
                                 self.objective, self.limits)  # fmt: skip
            self._built = (key, problem)
        return self._built[1]

    def objective_floor(self) -> float:
        """The least objective over the variable box alone (no spec, no stability): its least
        value over the box's vertices. Every objective here (a high-frequency gain: products and
        sums of the variables' values; a crossover frequency) is monotone in each variable, so
        that is the least over the whole box. No start can end below it."""
        if self._floor is None:
            problem = self.problem()
            box = zip(problem.lbx, problem.ubx, strict=True)
            vertices = np.array(list(itertools.product(*box)))
            self._floor = float(np.min(problem.screen(vertices)[-1]))
        return self._floor

    def screened(self, problem: _Problem, margin: float) -> list[np.ndarray]:
        """The cloud's most promising points on this NLP: the least objective plus a penalty on
        the worst constraint violation, evaluated on the whole cloud at once."""
        with self.watch.stage("screen"):
            values = problem.screen(self.cloud)
            g, objective = values[:-1], values[-1]
            lbg, ubg = problem.bounds[margin]
            excess = np.maximum(lbg[:, None] - g, g - ubg[:, None])
            violation = np.maximum(0.0, np.nanmax(excess, axis=0, initial=0.0))
            score = objective + settings.QFT_SCREEN_PENALTY * violation
            order = np.argsort(np.where(np.isfinite(score), score, np.inf), kind="stable")
        return [self.cloud[k] for k in order[: self.starts]]

    def rounds(
        self, rounds: int, warm: list[np.ndarray], margin: float, screen: bool
    ) -> _Candidate:
        """Up to ``rounds`` rounds on the bounds tightened by ``margin`` (dB), from ``warm`` and,
        if ``screen``, the screened cloud; the best candidate (certified if any). Without
        ``screen`` a round whose starts all end infeasible ends the rounds (no fallback)."""
        best: _Candidate | None = None
        watch, design_set = self.watch, self.design_set
        initial = [*warm, *(self.screened(self.problem(), margin) if screen else [])]
        includes_screened = screen  # this round's starts include the cloud screened on its NLP
        for _ in range(rounds):
            problem = self.problem()
            with watch.stage("solve"):
                candidates = self._solve_all(problem, initial, margin, includes_screened, screen)
            # Feasible solutions by objective; else the least violation (for the diagnosis).
            candidates.sort(
                key=lambda c: (not c.feasible, c.objective if c.feasible else c.violation)
            )
            chosen = candidates[0]
            if self.prefilter_model is not None and chosen.feasible:
                with watch.stage("prefilter"):
                    chosen = _least_bandwidth_prefilter(
                        self.loop, design_set, chosen, self.prefilter_model, margin
                    )
            with watch.stage("certificate"):
                chosen.certificate = _certify(self.loop, chosen, full=not self.provisional)
            self._log(chosen, margin, "light" if self.provisional else "full")
            if best is None or _better(chosen, best):
                best = chosen
            if chosen.certificate.passed or not chosen.feasible:
                # Certified; or the NLP has no feasible point, which more constraints cannot cure.
                break
            if not _exchange(chosen.certificate, design_set, self.loop):
                break
            # Warm start from this round's solutions (the design set only grew), and again from
            # the given warm starts: where those are certified designs (the exact solve's), they
            # stay feasible on every design set the certificate's violations make.
            initial = [c.x for c in candidates if c.feasible][: settings.QFT_WARM_STARTS]
            initial += warm
            includes_screened = False
        return best

    def confirmed(self, ordered: list[_Candidate], rounds: int, margin: float) -> _Candidate:
        """The first of ``ordered`` (best first) that the full certificate passes. If it passes
        none, the exchange goes on from the last, now on the full certificate's violations."""
        for candidate in ordered:
            if candidate.certificate.passed and self.provisional:
                with self.watch.stage("certificate"):
                    design = Design(candidate.controller, candidate.prefilter)
                    candidate.certificate = verify(self.loop, design)
                self._log(candidate, None, "full")
            if candidate.certificate.passed:
                return candidate
        last = ordered[-1]
        if not _exchange(last.certificate, self.design_set, self.loop):
            return last
        self.provisional = False
        return self.rounds(rounds, [last.x], margin, screen=True)

    def _log(self, candidate: _Candidate, margin: float | None, certificate: str) -> None:
        self.history.append(
            {
                "round": len(self.history) + 1,
                "margin_db": margin,
                "frequencies": len(self.design_set.frequencies),
                "samples": len(self.design_set.samples),
                "objective": candidate.objective,
                "nlp_feasible": candidate.feasible,
                "certificate": certificate,
                "certified": candidate.certificate.passed,
            }
        )

    def _solve_all(
        self, problem: _Problem, initial, margin: float, includes_screened: bool, fallback: bool
    ) -> list[_Candidate]:
        """SQP from every start; where none is feasible (and ``fallback``), SQP from the cloud
        screened on this NLP (failed warm starts do not make it infeasible; skipped if
        ``initial`` holds those points already), then IPOPT: slower, but surer from a bad start,
        and where the NLP is infeasible it ends at a least-infeasible point, which the
        certificate (looser than the NLP's margins) may still pass."""
        candidates = self._solve_from(problem, "sqp", initial, margin)
        if fallback and not any(c.feasible for c in candidates):
            screened = initial if includes_screened else self.screened(problem, margin)
            if not includes_screened:
                candidates += self._solve_from(problem, "sqp", screened, margin)
            if not any(c.feasible for c in candidates):
                starts = screened[: settings.QFT_IPOPT_STARTS]
                candidates += self._solve_from(problem, "ipopt", starts, margin)
        return candidates

    def _solve_from(self, problem, method: str, starts, margin: float) -> list[_Candidate]:
        """A solve from each start, in order, until one ends feasible at the objective's floor:
        no start can do better."""
        candidates = []
        floor = self.objective_floor() + settings.QFT_FLOOR_TOL
        for x0 in starts:
            candidate = _solve(problem, x0, margin, self.model, self.prefilter_model, method)
            candidates.append(candidate)
            if candidate.feasible and candidate.objective <= floor:
                break
        return candidates


def _better(a: _Candidate, b: _Candidate) -> bool:
    """Certified beats uncertified; then the least objective (among certified) or the smallest
    violation (among uncertified)."""
    if a.certificate.passed != b.certificate.passed:
        return a.certificate.passed
    if a.certificate.passed:
        return a.objective < b.objective
    return _worst_margin(a.certificate) > _worst_margin(b.certificate)


def _worst_margin(certificate: Certificate) -> float:
    margins = [s.margin_db for s in certificate.specs if s.passed is not None]
    worst = min(margins, default=math.inf)
    return worst if certificate.stability.passed else -math.inf


def _initial_set(
    loop: Loop, frequencies: Sequence[float] | None, template: Samples | None
) -> _DesignSet:
    chosen = tuple(frequencies or loop.qft.options.frequencies or design_frequencies(loop))
    if any(not (math.isfinite(w) and w > 0) for w in chosen):
        raise SpecError("design frequencies must be positive and finite", got=chosen)
    reference = _reference_frequency(loop)
    low, high = settings.QFT_EXCHANGE_RANGE
    w_range = (min(reference * low, min(chosen)), max(reference * high, max(chosen)))
    plant = loop.plant
    if template is None:
        template = plant.corners().concat(plant.edges(settings.QFT_TEMPLATE_EDGE_POINTS))
    samples = plant.nominal_sample().concat(template).unique()
    stable = plant.nominal_sample().concat(plant.corners()).unique()
    return _DesignSet(sorted(chosen), samples, stable, w_range)


def _initial_guess(loop, model, prefilter_model, structure) -> np.ndarray:
    """Optimisation variables of a simple loop-shaping controller (and prefilter)."""
    guess = _guess(loop, model, structure)
    if prefilter_model is not None:
        guess = np.concatenate([guess, _prefilter_guess(loop, prefilter_model)])
    return guess


def _initial_points(guess: np.ndarray, linear: np.ndarray, count: int, seed: int) -> np.ndarray:
    """``count`` seeded candidate points, one per row: the loop-shaping guess, then a scrambled
    Sobol sequence over a box of ``QFT_START_DECADES`` around each of its values (log-uniform).
    A zero-allowed variable (``linear``) is exactly zero in a share ``QFT_START_ZERO_SHARE`` of
    the points."""
    if count <= 1:
        return guess[None, :]
    # Sobol points come in powers of two (their balance); the first count - 1 are used.
    draw = 1 << (count - 2).bit_length()
    u = qmc.Sobol(guess.size, scramble=True, seed=seed).random(draw)[: count - 1]
    decades, zero_share = settings.QFT_START_DECADES, settings.QFT_START_ZERO_SHARE
    logs = guess + decades * (2 * u - 1) * _LN10
    stretched = decades * (2 * (u - zero_share) / (1 - zero_share) - 1) * _LN10
    values = np.where(u < zero_share, 0.0, guess * np.exp(stretched))
    return np.vstack([guess, np.where(linear, values, logs)])


def _guess(loop: Loop, model: _Structure, structure: ControllerStructure) -> np.ndarray:
    """Variables of a simple loop-shaping controller with crossover near the band's top."""
    wc = design_frequencies(loop)
    wc = float(np.sqrt(wc[-1] * wc[0])) * 10 ** (settings.QFT_DECADES_BELOW / 2 - 0.5)
    p_mag = float(np.abs(freqresp(loop.plant.evaluate(loop.plant.nominal_sample()), [wc]))[0, 0])
    gain = 1.0 / max(p_mag, 1e-12)
    if structure.kind == "gain":
        values = [gain]
    elif structure.kind in ("pid", "pid-filter"):
        values = [gain, gain * wc / 10, gain / wc]
        if "N" in model.names:
            values.append(10 * wc)
    else:
        values = [gain]
        values += [wc / 3 / (i + 1) for i in range(structure.zeros)]
        values += [wc * 3 * (j + 1) for j in range(structure.poles)]
    return model.variables(np.clip(values, *settings.QFT_VALUE_RANGE))


def _prefilter_guess(loop: Loop, model: _Structure) -> np.ndarray:
    top = loop.qft.tracking.band.high if math.isfinite(loop.qft.tracking.band.high) else 1.0
    values = [top / 5] if len(model.names) == 1 else [top / 5, 1.0]
    return model.variables(values)


def _solve(problem: _Problem, x0: np.ndarray, margin: float, model, prefilter_model, method):
    """One solve from ``x0`` by ``method`` (``sqp`` or ``ipopt``) on the bounds tightened by
    ``margin`` (dB); zero-allowed variables that end at zero are set to zero."""
    x0 = np.clip(problem.padded(x0), problem.lbx, problem.ubx)
    lbg, ubg = problem.bounds[margin]
    solver = problem.solver(method)
    with _c_stdout_silenced():  # qpOASES prints a notice whenever it sets up a QP
        solution = solver(x0=x0, lbx=problem.lbx, ubx=problem.ubx, lbg=lbg, ubg=ubg)
    # The SQP's last step may overshoot a bound by a hair; the box is part of the structure.
    x = np.clip(np.array(solution["x"]).ravel(), problem.lbx, problem.ubx)
    g = np.array(solution["g"]).ravel()
    violation = float(np.max(np.concatenate([lbg - g, g - ubg, [0.0]])))
    feasible = _succeeded(solver) or violation < settings.QFT_FEASIBILITY_TOL
    nc = problem.n_controller
    nf = len(prefilter_model.names) if prefilter_model is not None else 0
    # An interior point stops just above an active bound: a zero-allowed gain there is zero.
    linear = np.concatenate([model.linear, np.zeros(x.size - nc, dtype=bool)])
    x[linear & (x < settings.QFT_ZERO_GAIN)] = 0.0
    controller = _numeric(model, model.values(x[:nc]))
    prefilter = None
    if prefilter_model is not None:
        prefilter = _numeric(prefilter_model, prefilter_model.values(x[nc : nc + nf]))
    return _Candidate(x, float(solution["f"]), feasible, violation, controller, prefilter, nc)


def _succeeded(solver) -> bool:
    """Whether the last solve succeeded. casadi's SQP cannot report the stats of a solve that
    stopped on a failed evaluation (its status is null): that is a failure."""
    try:
        return bool(solver.stats()["success"])
    except RuntimeError:
        return False


def _least_bandwidth_prefilter(loop, design_set, chosen: _Candidate, model, margin: float):
    """With the controller fixed, the slowest prefilter keeping every template in the band
    (tightened by ``margin`` dB)."""
    tracking = loop.qft.tracking
    w = np.array(design_set.frequencies)
    w = w[tracking.band.mask(w)]
    loop_values = freqresp(loop.plant.evaluate(design_set.samples), w) * freqresp(
        chosen.controller, w
    )
    log_t = np.log(np.abs(loop_values / (1 + loop_values)) ** 2)
    lo, hi = _tracking_limits(tracking, w, margin)
    if model.names == ("alpha",):
        alpha = _first_order_pole(w, log_t, lo, hi, model)
        values = None if alpha is None else np.array([alpha])
    else:
        values = _prefilter_nlp(w, log_t, lo, hi, model, chosen)
    if values is None:
        return chosen  # keep the joint solution's prefilter: it satisfied the same constraints
    return _Candidate(
        chosen.x,
        chosen.objective,
        chosen.feasible,
        chosen.violation,
        chosen.controller,
        _numeric(model, values),
        chosen.n_controller,
    )


def _first_order_pole(w, log_t, lo, hi, model) -> float | None:
    """The least pole ``alpha`` of ``alpha/(s + alpha)`` with ``lo <= log|F T|^2 <= hi`` at every
    template point (``log_t``: plants x frequencies), in closed form, or None if there is none.

    ``log|F|^2 = -log(1 + w^2/alpha^2)`` grows with alpha, so every lower limit is a least alpha
    and every upper limit a greatest one.
    """
    need_up = lo[None, :] - log_t  # log|F|^2 >= need_up; |F| < 1, so need_up must be < 0
    room = hi[None, :] - log_t  # log|F|^2 <= room; binding only where room < 0
    if np.any(need_up >= 0.0):
        return None
    w2 = np.broadcast_to(w**2, log_t.shape)
    least = np.sqrt(np.max(w2 / np.expm1(-need_up), initial=0.0))
    binding = room < 0.0
    most = np.sqrt(np.min(w2[binding] / np.expm1(-room[binding]), initial=np.inf))
    low, high = model.lower[0], model.upper[0]
    alpha = max(least, low)
    return float(alpha) if alpha <= min(most, high) else None


def _prefilter_nlp(w, log_t, lo, hi, model, chosen: _Candidate) -> np.ndarray | None:
    """The least-bandwidth prefilter of a structure without a closed form, by IPOPT."""
    x = ca.SX.sym("x", len(model.names))
    num, den = model.coefficients(model.values(x))
    plants = log_t.shape[0]
    grid = ca.DM(w)
    log_f = _log_abs2(*_ratio(_at_jw(num, grid), _at_jw(den, grid)))
    # Point i * W + k: plant i at frequency k.
    g = ca.repmat(log_f, plants, 1) + ca.DM(log_t.ravel())
    solver = ca.nlpsol("prefilter", "ipopt", {"x": x, "f": x[0], "g": g}, settings.QFT_IPOPT)
    x0 = chosen.x[chosen.n_controller : chosen.n_controller + len(model.names)]
    lbx, ubx = model.bounds()
    solution = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=np.tile(lo, plants), ubg=np.tile(hi, plants))
    return model.values(np.array(solution["x"]).ravel()) if _succeeded(solver) else None


def _exchange(certificate: Certificate, design_set: _DesignSet, loop: Loop) -> bool:
    """Add where the certificate failed to the design set; False if nothing new was added."""
    added = False
    stability = certificate.stability
    if not stability.passed:
        added |= design_set.add_sample(stability.parameters, loop.plant)
    for spec in certificate.specs:
        if spec.passed is not False:
            continue
        for point in spec.violations:
            # The violation and its neighbours: a peak that is pinned at one frequency would
            # otherwise just move to the next gap between design frequencies.
            for factor in settings.QFT_EXCHANGE_CLUSTER:
                added |= design_set.add_frequency(point["frequency"] * factor)
            added |= design_set.add_sample(point["parameters"], loop.plant)
    return added


def _certify(loop: Loop, candidate: _Candidate, full: bool) -> Certificate:
    """The lighter certificate of a candidate (fewer random plants, a coarser grid:
    QFT_SCREEN_CERTIFICATE), and if it passes and ``full``, the full one. Both are
    :func:`tuner.verify.verify`, and a violation the lighter one finds is a real one, so the
    exchange can use it; a design is only ever returned as certified by the full certificate."""
    design = Design(candidate.controller, candidate.prefilter)
    light = verify(loop, design, **settings.QFT_SCREEN_CERTIFICATE)
    return verify(loop, design) if light.passed and full else light


def _record(loop, structure, kind, objective, best, design_set, history, watch) -> Design:
    certificate = best.certificate
    if not certificate.passed:  # it may be the lighter certificate's refusal: say it in full
        certificate = verify(loop, Design(best.controller, best.prefilter))
    status = Status.CERTIFIED if certificate.passed else Status.INFEASIBLE
    hf = best.controller.high_frequency_gain
    info: dict[str, Any] = {
        "structure": structure.describe(),
        "prefilter_structure": kind,
        "objective": objective.describe(),
        "gains": _gains(structure, best),
        "hf_gain": hf,
        "design_frequencies": list(design_set.frequencies),
        "template_samples": len(design_set.samples),
        "iterations": len(history),
        "history": history,
        "certificate": certificate.to_dict(),
        "timings": watch.totals(),
    }
    if status is Status.INFEASIBLE:
        info["diagnosis"] = diagnosis(certificate)
    return Design(
        best.controller,
        best.prefilter,
        method="qft",
        loop=loop.name,
        status=status,
        **split_info(info),
    )


def _gains(structure: ControllerStructure, candidate: _Candidate) -> dict[str, float]:
    model = controller_structure(structure)
    values = model.values(candidate.x[: len(model.names)])
    gains = {name: float(v) for name, v in zip(model.names, values, strict=True)}
    if structure.kind == "pid-filter" and structure.filter is not None:
        gains["N"] = structure.filter
    if candidate.prefilter is not None:
        p = candidate.prefilter
        if len(p.den) == 2:
            gains["alpha"] = p.den[1]
        else:
            gains["wn"] = math.sqrt(p.den[2])
            gains["zeta"] = p.den[1] / (2 * gains["wn"])
    return gains
