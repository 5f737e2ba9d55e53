"""QFT designer: automatic loop shaping of a fixed-structure controller and prefilter.

The QFT bounds of a loop at a design frequency are the set of nominal loops ``L0(jw)`` for which
every template point meets every spec there. This designer imposes exactly that set, in its direct
form: for every template point ``P_i(jw)`` of every design frequency, each spec is one smooth
inequality in the controller's coefficients (``log|L_i|^2 - log|1 + L_i|^2 <= 2 log M`` and so on),
so no bound curve is interpolated and no side of a closed bound has to be chosen. Routh–Hurwitz
conditions on the nominal and corner plants keep the loop stable. casadi builds the NLP and IPOPT
solves it from seeded starting points, minimising the objective (least high-frequency gain by
default, the QFT optimum for a fixed structure).

The optimiser is never trusted: each candidate goes to :func:`tuner.verify.verify`; the
frequencies and plants where it fails join the design set and the NLP is solved again, until the
certificate passes or the rounds run out. Then the prefilter of least bandwidth that keeps
``|F T|`` inside the tracking band is solved for with the controller fixed, and certified again.

A local optimum of the NLP is not the least objective, so the designer then descends: it asks the
NLP (with an objective cap) for a design better by a factor, and keeps it only if the certificate
passes it; the step shrinks whenever the certificate refuses.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from tuner import settings
from tuner.designers.base import Status, Stopwatch, diagnosis
from tuner.errors import SpecError
from tuner.freq.grid import crossovers
from tuner.freq.loops import rational_plant
from tuner.freq.response import freqresp
from tuner.spec.design import TF, Design
from tuner.spec.plant import Samples
from tuner.spec.problem import Loop
from tuner.spec.specs import (
    PREFILTER_STRUCTURES,
    ControllerStructure,
    Objective,
    magnitude,
)
from tuner.verify import Certificate, verify

_LN10 = math.log(10.0)


# --- structures: coefficients as functions of the (positive) variables ------------------------


@dataclass(frozen=True)
class _Structure:
    """A parametrised transfer function: variable names, coefficient lists, bounds.

    ``coefficients(v)`` returns numerator and denominator coefficient lists (descending powers of
    s) of casadi expressions in the variable vector ``v``; every variable is positive and is
    optimised as its logarithm.
    """

    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    build: Any  # v -> (num list, den list)
    hf_gain: Any = None  # v -> expression, for controllers

    def coefficients(self, v: ca.SX) -> tuple[list, list]:
        return self.build(v)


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
    """The transfer function of a structure at numeric variable values."""
    v = ca.SX.sym("v", len(structure.names))
    num, den = structure.coefficients(v)
    f = ca.Function("coefficients", [v], [ca.vertcat(*num), ca.vertcat(*den)])
    n, d = f(values)
    return TF(tuple(np.array(n).ravel().tolist()), tuple(np.array(d).ravel().tolist()))


# --- complex arithmetic on (re, im) pairs of casadi expressions --------------------------------


def _at_jw(coefficients: Sequence, w) -> tuple:
    """Value of a polynomial at s = jw as (re, im), for a numeric or a symbolic w.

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
    """One NLP over controller (and prefilter) log-variables for the current design set."""

    solver: Any
    lbg: np.ndarray
    ubg: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    n_controller: int


def _spec_constraints(loop: Loop, w: float, p_values: np.ndarray, c: tuple, f: tuple | None):
    """Constraint expressions, lower and upper bounds of every spec at one design frequency.

    Each is a vector over the template points: ``log|.|^2`` quantities, tightened by the margin.
    """
    margin = 2 * settings.QFT_MARGIN_DB / 20 * _LN10
    pr, pi = p_values.real, p_values.imag
    lr, li = pr * c[0] - pi * c[1], pr * c[1] + pi * c[0]
    # log|1 + L|^2 and log|T|^2 = -log|1 + 1/L|^2 through log1p: exact to rounding both where
    # |L| is small and where it is large (an integrating loop near DC, where T -> 1 and the
    # tracking constraints live in the last digits of a plain log|L|^2 - log|1 + L|^2).
    abs2 = lr * lr + li * li
    log_1l = ca.log1p(2 * lr + abs2)
    log_t = -ca.log1p((2 * lr + 1) / abs2)
    expressions, lower, upper = [], [], []

    def add(expr, lo, hi) -> None:
        expressions.append(expr)
        n = expr.shape[0]
        lower.append(np.full(n, lo))
        upper.append(np.full(n, hi))

    for spec in loop.qft.magnitudes:
        if not spec.band.low <= w <= spec.band.high:
            continue
        limit = 2 * math.log(float(spec.limit(np.array([w]))[0])) - margin
        if spec.kind == "stability":
            add(log_t, -np.inf, limit)
        elif spec.kind == "sensitivity":
            add(-log_1l, -np.inf, limit)
        elif spec.kind == "input_disturbance":
            add(ca.DM(np.log(np.abs(p_values) ** 2)) - log_1l, -np.inf, limit)
        else:  # control_effort
            add(_log_abs2(*c) - log_1l, -np.inf, limit)
    tracking = loop.qft.tracking
    if tracking is not None and tracking.band.low <= w <= tracking.band.high:
        lo, hi = _tracking_limits(tracking, w)
        add(log_t if f is None else _log_abs2(*f) + log_t, lo, hi)  # no prefilter: F = 1
    return expressions, lower, upper


def _tracking_limits(tracking, w: float) -> tuple[float, float]:
    """``log|T_L|^2`` and ``log|T_U|^2`` at ``w``, tightened by the design margin.

    The upper margin shrinks towards low frequencies: an integrating loop has ``|F T| -> 1`` as
    w -> 0, and so does a typical ``T_U``, so no fixed margin could be kept there; half of the
    room ``T_U`` leaves above 0 dB is used instead, where that is less; likewise the lower margin
    for a ``T_L`` that approaches 0 dB. Neither takes more than half the band, so the tightened
    band is never empty (IPOPT rejects ``lbg > ubg``).
    """
    margin_db = settings.QFT_MARGIN_DB
    lower_db = 20 * math.log10(float(magnitude(tracking.lower, [w])[0]))
    upper_db = 20 * math.log10(float(magnitude(tracking.upper, [w])[0]))
    half_band = max(0.0, 0.5 * (upper_db - lower_db))
    upper_margin = min(margin_db, max(0.0, 0.5 * upper_db), half_band)
    lower_margin = min(margin_db, max(0.0, -0.5 * lower_db), half_band)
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
    cap: float | None = None,
) -> _Problem:
    nc = len(controller.names)
    nf = len(prefilter.names) if prefilter else 0
    crossover = any(name == "crossover" and w > 0 for name, w in objective.weights)
    x = ca.SX.sym("x", nc + nf + (1 if crossover else 0))
    v_c = ca.exp(x[:nc])
    v_f = ca.exp(x[nc : nc + nf]) if prefilter else None
    c_num, c_den = controller.coefficients(v_c)
    f_coeffs = prefilter.coefficients(v_f) if prefilter else None

    constraints, lbg, ubg = [], [], []
    plant = loop.plant
    values = freqresp(plant.evaluate(design_set.samples), np.array(design_set.frequencies))
    for k, w in enumerate(design_set.frequencies):
        c = _ratio(_at_jw(c_num, w), _at_jw(c_den, w))
        f = _ratio(_at_jw(f_coeffs[0], w), _at_jw(f_coeffs[1], w)) if f_coeffs else None
        exprs, lo, hi = _spec_constraints(loop, w, values[:, k], c, f)
        constraints += exprs
        lbg += lo
        ubg += hi

    # Routh–Hurwitz on the plants held stable: each first-column entry >= 0.
    num, den = rational_plant(plant.evaluate(design_set.stable_samples))
    rows = max(num.shape[0], den.shape[0])
    num = np.broadcast_to(num, (rows, num.shape[1]))
    den = np.broadcast_to(den, (rows, den.shape[1]))
    for i in range(rows):
        char = _poly_add(
            _poly_product([den[i].tolist(), c_den]), _poly_product([num[i].tolist(), c_num])
        )
        lead = char[0]
        for pivot in _routh_pivots(char)[1:]:
            constraints.append(pivot / lead)
            lbg.append(np.zeros(1))
            ubg.append(np.full(1, np.inf))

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
            lbg.append(np.zeros(1))
            ubg.append(np.zeros(1))
    if cap is not None:
        # The descent: only designs better than the certified one so far.
        constraints.append(sum(terms))
        lbg.append(np.full(1, -np.inf))
        ubg.append(np.full(1, cap))
    g = ca.vertcat(*constraints)
    # A capped (descent) NLP is often infeasible: give up on it sooner.
    options = settings.QFT_IPOPT if cap is None else settings.QFT_IPOPT_DESCENT
    solver = ca.nlpsol("qft", "ipopt", {"x": x, "f": sum(terms), "g": g}, options)

    lbx = [math.log(b) for b in controller.lower] + (
        [math.log(b) for b in prefilter.lower] if prefilter else []
    )
    ubx = [math.log(b) for b in controller.upper] + (
        [math.log(b) for b in prefilter.upper] if prefilter else []
    )
    for j, name in enumerate(controller.names):
        if name in limits:
            lo, hi = limits[name]
            lbx[j], ubx[j] = max(lbx[j], math.log(lo)), min(ubx[j], math.log(hi))
    if crossover:
        w_low, w_high = design_set.w_range
        lbx.append(math.log(w_low))
        ubx.append(math.log(w_high))
    return _Problem(
        solver,
        np.concatenate(lbg),
        np.concatenate(ubg),
        np.array(lbx),
        np.array(ubx),
        nc,
    )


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


def design(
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
    attempts = []
    for candidate_kind in kinds:
        result = _design_with(
            loop, model, structure, candidate_kind, objective, frequencies, limits, template,
            starts, seed, rounds, descend,
        )  # fmt: skip
        attempts.append(
            {
                "prefilter": candidate_kind,
                "status": result.status,
                "seconds": result.info["timings"]["total"],
            }
        )
        if result.status == Status.CERTIFIED:
            break
    if len(attempts) > 1:
        # The record's timings cover its own run; the attempts before it count in the total.
        timings = {**result.info["timings"], "total": sum(a["seconds"] for a in attempts)}
        info = {**result.info, "attempts": attempts, "timings": timings}
        result = Design(result.controller, result.prefilter, result.method, result.loop,
                        result.status, info)  # fmt: skip
    return result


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
    descend,
) -> Design:  # fmt: skip
    watch = Stopwatch()
    prefilter_model = prefilter_structure(kind)
    design_set = _initial_set(loop, frequencies, template)
    rng = np.random.default_rng(seed)
    guess = _initial_guess(loop, model, prefilter_model, structure)
    seeded = _initial_points(guess, starts, rng)
    search = _Search(loop, design_set, model, prefilter_model, objective, limits, seeded, watch)
    best = search.rounds(rounds, seeded, cap=None)
    # Descent: a local optimum of the NLP is not the least objective; ask for a design better by
    # a factor, from the best one and the seeded starts, and keep it if the certificate agrees.
    # The first step is a long one: where the optimum is degenerate (a PID whose best Kd is 0)
    # it lands near the floor at once; elsewhere it fails cheaply and the steps shrink.
    steps = [-math.log(settings.QFT_DESCENT_FIRST), -math.log(settings.QFT_DESCENT_FACTOR)]
    step = steps.pop(0)
    for _ in range(settings.QFT_DESCENT_STEPS if descend and best.certificate.passed else 0):
        if step < math.log(1 + settings.QFT_DESCENT_RESOLUTION):
            break
        starts_here = [best.x, *seeded[: settings.QFT_DESCENT_STARTS - 1]]
        found = search.rounds(settings.QFT_DESCENT_ROUNDS, starts_here, best.objective - step)
        if found.certificate.passed and found.objective < best.objective:
            best = found
        else:
            step = steps.pop(0) if steps else step / 2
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
    seeded: list[np.ndarray]
    watch: Stopwatch
    history: list[dict[str, Any]] = field(default_factory=list)

    def rounds(self, rounds: int, initial: list[np.ndarray], cap: float | None) -> _Candidate:
        """Up to ``rounds`` rounds from ``initial``; the best candidate (certified if any)."""
        best: _Candidate | None = None
        watch, design_set = self.watch, self.design_set
        for _ in range(rounds):
            with watch.stage("build"):
                problem = _build(self.loop, design_set, self.model, self.prefilter_model,
                                 self.objective, self.limits, cap)  # fmt: skip
            with watch.stage("solve"):
                candidates = [self._solve(problem, x0) for x0 in initial]
                if initial is not self.seeded and not any(c.feasible for c in candidates):
                    # Failed warm starts do not make the NLP infeasible: try the seeded starts.
                    candidates += [self._solve(problem, x0) for x0 in self.seeded]
            # Feasible solutions by objective; else the least violation (for the diagnosis).
            candidates.sort(
                key=lambda c: (not c.feasible, c.objective if c.feasible else c.violation)
            )
            chosen = candidates[0]
            if self.prefilter_model is not None and chosen.feasible:
                with watch.stage("prefilter"):
                    chosen = _least_bandwidth_prefilter(
                        self.loop, design_set, chosen, self.prefilter_model
                    )
            with watch.stage("certificate"):
                chosen.certificate = verify(self.loop, Design(chosen.controller, chosen.prefilter))
            self.history.append(
                {
                    "round": len(self.history) + 1,
                    "objective_cap": cap,
                    "frequencies": len(design_set.frequencies),
                    "samples": len(design_set.samples),
                    "objective": chosen.objective,
                    "nlp_feasible": chosen.feasible,
                    "certified": chosen.certificate.passed,
                }
            )
            if best is None or _better(chosen, best):
                best = chosen
            if chosen.certificate.passed or not chosen.feasible:
                # Certified; or the NLP has no feasible point, which more constraints cannot cure.
                break
            if not _exchange(chosen.certificate, design_set, self.loop):
                break
            # Warm start from this round's solutions: the design set only grew.
            initial = [c.x for c in candidates if c.feasible][: max(2, len(self.seeded) // 2)]
            initial = initial or self.seeded
        return best

    def _solve(self, problem: _Problem, x0: np.ndarray) -> _Candidate:
        return _solve(problem, x0, self.model, self.prefilter_model)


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
    """Log-variables of a simple loop-shaping controller (and prefilter)."""
    guess = _guess(loop, model, structure)
    if prefilter_model is not None:
        guess = np.concatenate([guess, _prefilter_guess(loop, prefilter_model)])
    return guess


def _initial_points(guess: np.ndarray, starts: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Seeded starts: the loop-shaping guess, then log-normal perturbations of it."""
    spread = settings.QFT_START_SPREAD
    return [guess] + [guess + rng.normal(0.0, spread, guess.size) for _ in range(starts - 1)]


def _guess(loop: Loop, model: _Structure, structure: ControllerStructure) -> np.ndarray:
    """Log-variables of a simple loop-shaping controller with crossover near the band's top."""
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
    return np.log(np.clip(values, *settings.QFT_VALUE_RANGE))


def _prefilter_guess(loop: Loop, model: _Structure) -> np.ndarray:
    top = loop.qft.tracking.band.high if math.isfinite(loop.qft.tracking.band.high) else 1.0
    values = [top / 5] if len(model.names) == 1 else [top / 5, 1.0]
    return np.log(values)


def _solve(problem: _Problem, x0: np.ndarray, model, prefilter_model) -> _Candidate:
    x0 = np.clip(x0, problem.lbx, problem.ubx)
    if x0.size < problem.lbx.size:  # the crossover variable
        x0 = np.concatenate([x0, [0.5 * (problem.lbx[-1] + problem.ubx[-1])]])
    solution = problem.solver(x0=x0, lbx=problem.lbx, ubx=problem.ubx, lbg=problem.lbg,
                              ubg=problem.ubg)  # fmt: skip
    x = np.array(solution["x"]).ravel()
    g = np.array(solution["g"]).ravel()
    violation = float(np.max(np.concatenate([problem.lbg - g, g - problem.ubg, [0.0]])))
    feasible = bool(problem.solver.stats()["success"]) or violation < 1e-6
    nc = problem.n_controller
    controller = _numeric(model, np.exp(x[:nc]))
    prefilter = None
    if prefilter_model is not None:
        prefilter = _numeric(prefilter_model, np.exp(x[nc : nc + len(prefilter_model.names)]))
    return _Candidate(x, float(solution["f"]), feasible, violation, controller, prefilter, nc)


def _least_bandwidth_prefilter(loop, design_set, chosen: _Candidate, model) -> _Candidate:
    """With the controller fixed, the slowest prefilter keeping every template in the band."""
    x = ca.SX.sym("x", len(model.names))
    num, den = model.coefficients(ca.exp(x))
    plant_values = freqresp(
        loop.plant.evaluate(design_set.samples), np.array(design_set.frequencies)
    )
    c_values = freqresp(chosen.controller, np.array(design_set.frequencies))[0]
    constraints, lbg, ubg = [], [], []
    tracking = loop.qft.tracking
    for k, w in enumerate(design_set.frequencies):
        if not tracking.band.low <= w <= tracking.band.high:
            continue
        loop_values = plant_values[:, k] * c_values[k]
        log_t = np.log(np.abs(loop_values / (1 + loop_values)) ** 2)
        f = _ratio(_at_jw(num, w), _at_jw(den, w))
        constraints.append(_log_abs2(*f) + ca.DM(log_t))
        lo, hi = _tracking_limits(tracking, w)
        lbg.append(np.full(log_t.size, lo))
        ubg.append(np.full(log_t.size, hi))
    solver = ca.nlpsol(
        "prefilter", "ipopt", {"x": x, "f": x[0], "g": ca.vertcat(*constraints)}, settings.QFT_IPOPT
    )
    x0 = chosen.x[chosen.n_controller : chosen.n_controller + len(model.names)]
    lbx = np.log(model.lower)
    ubx = np.log(model.upper)
    solution = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))
    if not solver.stats()["success"]:
        return chosen  # keep the joint solution's prefilter: it satisfied the same constraints
    values = np.exp(np.array(solution["x"]).ravel())
    return _Candidate(
        chosen.x,
        chosen.objective,
        chosen.feasible,
        chosen.violation,
        chosen.controller,
        _numeric(model, values),
        chosen.n_controller,
    )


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


def _record(loop, structure, kind, objective, best, design_set, history, watch) -> Design:
    certificate = best.certificate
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
        best.controller, best.prefilter, method="qft", loop=loop.name, status=str(status), info=info
    )


def _gains(structure: ControllerStructure, candidate: _Candidate) -> dict[str, float]:
    model = controller_structure(structure)
    values = np.exp(candidate.x[: len(model.names)])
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
