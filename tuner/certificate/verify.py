"""The independent certificate: is a design robustly stable and within every spec of its loop?

This module is the judge of every designer, so it shares nothing with any design formulation: no
templates, no bounds, no optimiser. It evaluates the closed loops directly on a dense log grid
(spanning decades around the family's crossovers) and on fresh plant samples (nominal, corners,
edges and a seeded random draw distinct from every design seed), then refines the worst points
between grid frequencies by golden-section search. Stability is decided by closed-loop poles of
every sample (dead times by a Padé approximant), never by margins.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from tuner import settings
from tuner.designs import Design
from tuner.errors import SpecError
from tuner.files import json_safe
from tuner.lti import poly
from tuner.lti.grid import crossovers, dense_grid, log_grid
from tuner.lti.loops import characteristic, rational_plant
from tuner.lti.response import LoopResponse
from tuner.lti.tf import Rational
from tuner.spec.expr import Expression
from tuner.spec.plant import Samples
from tuner.spec.problem import Loop
from tuner.spec.specs import MAGNITUDE_KINDS, Band

#: Chunk of plant samples evaluated at once on the dense grid. Bounds memory, and keeps each
#: (chunk x frequencies) complex array near 2 MB, in cache: faster than larger chunks.
_SAMPLE_CHUNK = 32
#: Coarse grid used only to locate the crossovers that place the dense grid.
_COARSE = (1e-5, 1e6, 551)


@dataclass(frozen=True)
class SpecResult:
    """The worst case of one spec over the dense grid and samples.

    ``margin_db`` is ``20 log10(limit/value)`` for an upper bound and ``20 log10(value/limit)``
    for a lower bound: positive means met. ``passed`` is None for a quantity only reported.
    ``violations`` lists every local worst point that misses the spec (worst first, at most
    ``settings.VERIFY_REPORT_VIOLATIONS``), each with ``frequency``, ``margin_db``, ``parameters``.
    """

    name: str
    description: str
    passed: bool | None
    margin_db: float
    frequency: float | None
    parameters: dict[str, float] | None
    value: float | None
    limit: float | None
    violations: tuple[dict[str, Any], ...] = ()


@dataclass(frozen=True)
class StabilityResult:
    """Closed-loop stability over the samples (decided by Routh–Hurwitz on the characteristic
    polynomial of every sample), with the rightmost pole's real part and where it occurs."""

    passed: bool
    worst_real_part: float
    parameters: dict[str, float]
    unstable_samples: int
    ill_posed_samples: int
    prefilter_stable: bool


@dataclass(frozen=True)
class Certificate:
    """The verdict on a design: ``passed`` only if stable and every deciding spec is met."""

    passed: bool
    stability: StabilityResult
    specs: tuple[SpecResult, ...]
    grid: dict[str, float]
    samples: dict[str, Any] = field(default_factory=dict)

    def spec(self, name: str) -> SpecResult:
        """The result of the spec called ``name``."""
        return next(s for s in self.specs if s.name == name)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON data (infinities become None)."""
        return json_safe(asdict(self))


class _Closed:
    """The closed loops of a batch of plants on frequencies ``w``, each computed at most once.

    Every check reads its magnitudes from here, so one evaluation of a batch serves all of them:
    ``|T|`` is shared by the stability spec and the H∞ norm, ``|F T|`` by both tracking bounds.
    ``S`` and ``T`` follow :class:`LoopResponse`'s arithmetic, with ``L`` and ``1 + L`` formed
    once instead of in each property.
    """

    def __init__(self, w: np.ndarray, P: np.ndarray, C: np.ndarray, F: np.ndarray) -> None:
        self.w, self.P, self.C, self.F = w, P, C, F
        self._magnitudes: dict[str, np.ndarray] = {}

    @classmethod
    def of(cls, plant: Rational, design: Design, w: np.ndarray) -> _Closed:
        """The loops of a plant batch under ``design``."""
        response = LoopResponse.of(plant, design.controller, design.prefilter, w)
        return cls(w, response.P, response.C, response.F)

    def at(self, columns: slice) -> _Closed:
        """The same loops at a slice of the frequencies (the open loop is not re-evaluated)."""
        return _Closed(self.w[columns], self.P[:, columns], self.C[:, columns], self.F[:, columns])

    @cached_property
    def L(self) -> np.ndarray:
        return self.P * self.C

    @cached_property
    def _one_plus_L(self) -> np.ndarray:
        return 1.0 + self.L

    @cached_property
    def S(self) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return 1.0 / self._one_plus_L

    @cached_property
    def T(self) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.L / self._one_plus_L

    def magnitude(self, function: str) -> np.ndarray:
        """``|function(jw)|``, shape ``(N, W)``, for a name of :data:`_FUNCTIONS`."""
        if function not in self._magnitudes:
            self._magnitudes[function] = np.abs(_FUNCTIONS[function](self))
        return self._magnitudes[function]


#: The closed-loop functions the checks bound, by name (L = P C, S = 1/(1 + L), T = L/(1 + L)).
_FUNCTIONS: dict[str, Callable[[_Closed], np.ndarray]] = {
    "T": lambda c: c.T,
    "S": lambda c: c.S,
    "P S": lambda c: c.P * c.S,
    "C S": lambda c: c.C * c.S,
    "F T": lambda c: c.F * c.T,
}


@dataclass(frozen=True)
class _Check:
    """One inequality ``value <= limit`` (or ``>=`` when ``lower``) over a band."""

    name: str
    description: str
    band: Band
    #: The bounded magnitude of a batch, shape ``(N, W)``.
    value: Callable[[_Closed], np.ndarray]
    #: The allowed magnitude at each frequency, shape ``(W,)``.
    limit: Callable[[np.ndarray], np.ndarray]
    lower: bool = False
    decides: bool = True
    #: Why the value is unbounded as w -> inf (an improper weighted function), if it is.
    unbounded: str | None = None

    def margin(self, value: np.ndarray, limit: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Margin in dB of ``value`` (``(..., W)``); +inf outside the band, -inf where undefined."""
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = value / limit if self.lower else limit / value
            margin = 20.0 * np.log10(np.abs(ratio))
        margin = np.where(np.isnan(margin), -np.inf, margin)
        return np.where(self.band.mask(w), margin, np.inf)

    def worst(self, value: np.ndarray) -> np.ndarray:
        """The worst of ``value`` over its first axis: the largest under an upper bound, the
        smallest over a lower one. NaN propagates, as an undefined sample is the worst.

        At each frequency the margin is a monotone function of the value (a correctly rounded
        division by the limit, then ``log10``), so the margin of the worst value is the least
        margin over the samples, for one logarithm per frequency instead of one per sample.
        """
        return value.min(axis=0) if self.lower else value.max(axis=0)

    def envelope(self, closed: _Closed) -> np.ndarray:
        """The least margin over the batch at each frequency, shape ``(W,)``."""
        return self.margin(self.worst(self.value(closed)), self.limit(closed.w), closed.w)


def verify(
    loop: Loop,
    design: Design,
    *,
    random_samples: int = settings.VERIFY_RANDOM_SAMPLES,
    seed: int = settings.VERIFY_SEED,
    points: int = settings.VERIFY_FREQ_POINTS,
) -> Certificate:
    """Certify ``design`` against every spec of ``loop``.

    Parameters
    ----------
    loop
        The loop: plant family and specs.
    design
        Controller and optional prefilter.
    random_samples, seed
        The random part of the plant sample set (on top of nominal, corners and edges).
    points
        Points of the dense frequency grid.

    Returns
    -------
    Certificate
        Stability over all samples, and per spec the worst margin (dB) with its frequency and
        parameters. ``passed`` is true only if every sample is stable and every spec is met.
    """
    samples = loop.plant.dense(random_samples, seed)
    plant = loop.plant.evaluate(samples)
    stability = _stability(plant, design, samples)
    w = _grid(plant, design, loop, points)
    checks = _checks(loop, design, plant)
    bounded = [check for check in checks if not check.unbounded]
    envelopes = _envelopes(bounded, plant, design, w)
    minima = dict(
        zip([c.name for c in bounded], _refine(bounded, envelopes, plant, design, w), strict=True)
    )
    specs = tuple(
        _unbounded(check)
        if check.unbounded
        else _worst(check, minima[check.name], plant, design, samples)
        for check in checks
    )
    passed = stability.passed and all(s.passed for s in specs if s.passed is not None)
    grid_info = {"points": int(w.size), "low": float(w[0]), "high": float(w[-1])}
    sample_info = {
        "count": len(samples),
        "random": random_samples,
        "seed": seed,
        "kinds": "nominal, corners, edges, random",
    }
    return Certificate(passed, stability, specs, grid_info, sample_info)


# --- stability ---------------------------------------------------------------------------------


def _stability(plant: Rational, design: Design, samples: Samples) -> StabilityResult:
    num, den = rational_plant(plant)
    closed = characteristic(num, den, design.controller)
    ill_posed = ~closed.well_posed
    characteristic_polynomial = closed.polynomial
    stable = np.zeros(len(samples), dtype=bool)
    real = np.full(len(samples), np.inf)
    good = ~ill_posed
    if np.any(good):
        stable[good] = poly.hurwitz(characteristic_polynomial[good])
        real[good] = poly.roots(characteristic_polynomial[good]).real.max(axis=1, initial=-np.inf)
    prefilter_stable = True
    if design.prefilter is not None:
        prefilter_stable = bool(poly.hurwitz([design.prefilter.den])[0])
    # Name the rightmost pole of an unstable sample if there is one, else the rightmost overall.
    worst = int(np.lexsort((real, ~stable))[-1])
    return StabilityResult(
        passed=bool(np.all(stable) and prefilter_stable),
        worst_real_part=float(real[worst]),
        parameters=samples.point(worst),
        unstable_samples=int(np.count_nonzero(~stable)),
        ill_posed_samples=int(np.count_nonzero(ill_posed)),
        prefilter_stable=prefilter_stable,
    )


# --- grid --------------------------------------------------------------------------------------


def _grid(plant: Rational, design: Design, loop: Loop, points: int) -> np.ndarray:
    coarse = log_grid(*_COARSE)
    loop_gain = LoopResponse.of(plant, design.controller, None, coarse).L
    wc = crossovers(loop_gain, coarse)
    wc = wc[np.isfinite(wc)]
    low, high = (wc.min(), wc.max()) if wc.size else (1.0, 1.0)
    edges = []
    for spec in loop.qft.magnitudes:
        edges += [spec.band.low, spec.band.high]
    if loop.qft.tracking is not None:
        edges += [loop.qft.tracking.band.low, loop.qft.tracking.band.high]
    w = dense_grid(low, high, points=points, include=tuple(edges))
    # Bands that start at 0 reach below the grid: one far-low point stands in for the w -> 0
    # limit, which rational closed loops approach monotonically.
    return np.concatenate([[w[0] * settings.VERIFY_DC_FACTOR], w])


# --- specs -------------------------------------------------------------------------------------


def _checks(loop: Loop, design: Design, plant: Rational) -> list[_Check]:
    checks = []
    closed_loop = {
        "stability": "T",
        "sensitivity": "S",
        "input_disturbance": "P S",
        "control_effort": "C S",
    }
    for spec in loop.qft.magnitudes:
        checks.append(
            _Check(
                spec.kind,
                f"{MAGNITUDE_KINDS[spec.kind]} <= |{spec.bound.text}|",
                spec.band,
                lambda c, f=closed_loop[spec.kind]: c.magnitude(f),
                _fixed(spec.bound),
            )
        )
    tracking = loop.qft.tracking
    if tracking is not None:
        checks.append(
            _Check(
                "tracking_upper",
                f"|F L/(1+L)| <= |{tracking.upper.text}|",
                tracking.band,
                lambda c: c.magnitude("F T"),
                _fixed(tracking.upper),
            )
        )
        checks.append(
            _Check(
                "tracking_lower",
                f"|F L/(1+L)| >= |{tracking.lower.text}|",
                tracking.band,
                lambda c: c.magnitude("F T"),
                _fixed(tracking.lower),
                lower=True,
            )
        )
    weights = loop.hinf
    if any((weights.WS, weights.WU, weights.WT)):
        bound = weights.max_norm
        weighted = _weighted(weights)
        checks.append(
            _Check(
                "hinf_norm",
                "||[W_S S; W_U C S; W_T T]||_inf" + (f" <= {bound}" if bound else " (reported)"),
                Band(),
                lambda c: _mixed_sensitivity(c, weighted),
                lambda w: np.full(w.size, bound or 1.0),
                decides=bound is not None,
                unbounded=_improper_terms(weights, design, plant),
            )
        )
    return checks


def _weighted(weights) -> tuple[tuple[Callable[[np.ndarray], np.ndarray], str], ...]:
    """The (weight magnitude, closed-loop function) pairs of the mixed-sensitivity stack."""
    return tuple(
        (_fixed(weight), function)
        for weight, function in ((weights.WS, "S"), (weights.WU, "C S"), (weights.WT, "T"))
        if weight is not None
    )


def _fixed(expression: Expression) -> Callable[[np.ndarray], np.ndarray]:
    """``w -> |G(jw)|`` of a parameter-free expression, parsed once rather than per call.

    The same arithmetic as :func:`tuner.spec.specs.magnitude` (which parses on every call).
    """
    value = expression.evaluate()

    def of(w: np.ndarray) -> np.ndarray:
        jw = 1j * w
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.abs(poly.polyval(value.num, jw)[0] / poly.polyval(value.den, jw)[0])

    return of


def _excess(num: np.ndarray, den: np.ndarray) -> int:
    """Numerator degree minus denominator degree of (trimmed) coefficient arrays."""
    return poly.degree(num) - poly.degree(den)


def _improper_terms(weights, design: Design, plant: Rational) -> str | None:
    """Name the weighted closed-loop functions that grow without bound as w -> inf.

    With ``e(L)`` the excess degree of the loop (numerator minus denominator, <= 0 when well
    posed), S tends to a constant, T behaves as ``s^min(e(L), 0)`` and ``C S`` as C itself.
    """
    c = design.controller
    controller = _excess(np.array([c.num]), np.array([c.den]))
    loop_excess = _excess(plant.num, plant.den) + controller
    terms = {
        "W_S S": (weights.WS, 0),
        "W_U C S": (weights.WU, controller),
        "W_T T": (weights.WT, min(loop_excess, 0)),
    }
    growing = []
    for name, (weight, function_excess) in terms.items():
        if weight is not None:
            value = weight.evaluate()
            if _excess(value.num, value.den) + function_excess > 0:
                growing.append(name)
    return f"{', '.join(growing)} improper: the norm is infinite" if growing else None


def _mixed_sensitivity(
    closed: _Closed, weighted: tuple[tuple[Callable[[np.ndarray], np.ndarray], str], ...]
) -> np.ndarray:
    """``sqrt(sum |W|^2 |function|^2)`` over the (weight, closed-loop function) pairs."""
    total = 0.0
    for weight, function in weighted:
        total = total + (weight(closed.w) * closed.magnitude(function)) ** 2
    return np.sqrt(total)


def _envelopes(
    checks: list[_Check], plant: Rational, design: Design, w: np.ndarray
) -> list[np.ndarray]:
    """Per check, the least margin over all samples at each grid frequency.

    Samples are taken in chunks (bounding memory), each evaluated once for all checks; a chunk
    leaves only its worst value per check and frequency, and margins are taken of the overall
    worst (see :meth:`_Check.worst`).
    """
    rows = plant.rows
    worst: list[list[np.ndarray]] = [[] for _ in checks]
    for start in range(0, rows, _SAMPLE_CHUNK):
        closed = _Closed.of(_take(plant, slice(start, start + _SAMPLE_CHUNK), rows), design, w)
        for check, chunks in zip(checks, worst, strict=True):
            chunks.append(check.worst(check.value(closed)))
    return [
        check.margin(check.worst(np.array(chunks)), check.limit(w), w)
        for check, chunks in zip(checks, worst, strict=True)
    ]


def _take(plant: Rational, index: slice, rows: int) -> Rational:
    def part(a: np.ndarray) -> np.ndarray:
        return np.broadcast_to(a, (rows, *a.shape[1:]))[index]

    return Rational(part(plant.num), part(plant.den), part(np.atleast_1d(plant.delay)))


def _candidates(envelope: np.ndarray) -> np.ndarray:
    """Grid indices of the envelope's lowest local minima (the ends count when finite)."""
    if not np.any(np.isfinite(envelope)):
        return np.zeros(0, dtype=int)  # nothing to refine: the grid minimum stands
    interior = (
        np.flatnonzero((envelope[1:-1] <= envelope[:-2]) & (envelope[1:-1] <= envelope[2:])) + 1
    )
    ends = [i for i in (0, envelope.size - 1) if np.isfinite(envelope[i])]
    candidates = np.concatenate([interior, ends]).astype(int)
    return candidates[np.argsort(envelope[candidates])][: settings.VERIFY_REFINE_PEAKS]


def _refine(
    checks: list[_Check],
    envelopes: list[np.ndarray],
    plant: Rational,
    design: Design,
    w: np.ndarray,
) -> list[tuple[float, float]]:
    """Per check, the (frequency, margin) of its envelope's minimum, refined between grid points
    by golden-section search around its lowest local minima.

    The brackets of all checks are searched side by side (each check's as one slice of the
    probes), so each step evaluates the plants once for all checks; every probe still takes the
    minimum over all samples.
    """
    candidates = [_candidates(envelope) for envelope in envelopes]
    spans = [
        slice(start, stop)
        for start, stop in itertools.pairwise(np.cumsum([0] + [c.size for c in candidates]))
    ]
    found = np.concatenate([np.zeros(0, dtype=int), *candidates])
    if found.size == 0:
        return [_grid_minimum(envelope, w) for envelope in envelopes]

    def envelope_at(log_w: np.ndarray) -> np.ndarray:
        closed = _Closed.of(plant, design, np.exp(log_w))
        return np.concatenate(
            [check.envelope(closed.at(span)) for check, span in zip(checks, spans, strict=True)]
        )

    lo = np.log(w[np.maximum(found - 1, 0)])
    hi = np.log(w[np.minimum(found + 1, w.size - 1)])
    x1, x2, f1, f2 = _golden_section(envelope_at, lo, hi)
    minima = []
    for envelope, c, span in zip(envelopes, candidates, spans, strict=True):
        if c.size == 0:
            minima.append([_grid_minimum(envelope, w)])
            continue
        # Per candidate, the least of its grid point and its two final golden-section probes.
        logs = np.stack([np.log(w[c]), x1[span], x2[span]])
        values = np.stack([envelope[c], f1[span], f2[span]])
        pick = np.argmin(values, axis=0)
        columns = np.arange(c.size)
        found_minima = zip(np.exp(logs[pick, columns]), values[pick, columns], strict=True)
        minima.append(sorted(((float(f), float(m)) for f, m in found_minima), key=lambda p: p[1]))
    return minima


def _grid_minimum(envelope: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    index = int(np.argmin(envelope))
    return float(w[index]), float(envelope[index])


def _golden_section(
    f: Callable[[np.ndarray], np.ndarray], lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Minimise ``f`` on every bracket ``[lo, hi]`` at once (``f`` is vectorised over them).

    Returns the final inner points ``x1, x2`` of each bracket and ``f`` there.
    """
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo.copy(), hi.copy()
    x1, x2 = b - ratio * (b - a), a + ratio * (b - a)
    f1, f2 = f(x1), f(x2)
    for _ in range(settings.VERIFY_REFINE_ITERATIONS):
        left = f1 <= f2
        b = np.where(left, x2, b)
        a = np.where(left, a, x1)
        probe = np.where(left, b - ratio * (b - a), a + ratio * (b - a))
        f_probe = f(probe)
        x1, x2, f1, f2 = (
            np.where(left, probe, x2),
            np.where(left, x1, probe),
            np.where(left, f_probe, f2),
            np.where(left, f1, f_probe),
        )
    return x1, x2, f1, f2


def _unbounded(check: _Check) -> SpecResult:
    """The result of a check whose value is infinite: failed if it decides, else reported."""
    return SpecResult(
        check.name,
        f"{check.description}: {check.unbounded}",
        False if check.decides else None,
        -math.inf if check.decides else math.nan,
        math.inf,
        None,
        math.inf,
        None,
    )


def _violations(
    check: _Check, minima: list[tuple[float, float]], plant: Rational, design: Design,
    samples: Samples,
) -> tuple[dict[str, Any], ...]:  # fmt: skip
    """Every refined local minimum that misses the spec (worst first), with its worst sample:
    where a designer should look, not only at the single worst point."""
    failing = [(f, m) for f, m in minima if m < -settings.SPEC_TOL_DB and math.isfinite(f)]
    if not check.decides or not failing:
        return ()
    failing = failing[: settings.VERIFY_REPORT_VIOLATIONS]
    at = np.array([f for f, _ in failing])
    margins = check.margin(check.value(_Closed.of(plant, design, at)), check.limit(at), at)
    worst = np.argmin(margins, axis=0)
    return tuple(
        {
            "frequency": float(f),
            "margin_db": float(margins[worst[k], k]),
            "parameters": samples.point(int(worst[k])),
        }
        for k, f in enumerate(at)
    )


def _worst(
    check: _Check,
    minima: list[tuple[float, float]],
    plant: Rational,
    design: Design,
    samples: Samples,
) -> SpecResult:
    """The result of a check whose envelope is least, ``margin``, at ``frequency``: there, the
    worst sample, its value and its margin; and the other points where it fails."""
    frequency, margin = minima[0]
    if not math.isfinite(margin) and margin > 0:
        return SpecResult(
            check.name,
            check.description,
            True if check.decides else None,
            math.inf,
            None,
            None,
            None,
            None,
        )
    at = np.array([frequency])
    values = check.value(_Closed.of(plant, design, at))
    limit = check.limit(at)
    margins = check.margin(values, limit, at)[:, 0]
    worst = int(np.argmin(margins))
    value = float(values[worst, 0])
    if not check.decides:
        # Reported only: the value itself (the norm) is the result, there is no limit.
        return SpecResult(
            check.name,
            check.description,
            None,
            math.nan,
            float(frequency),
            samples.point(worst),
            value,
            None,
        )
    return SpecResult(
        check.name,
        check.description,
        bool(margins[worst] >= -settings.SPEC_TOL_DB),
        float(margins[worst]),
        float(frequency),
        samples.point(worst),
        value,
        float(limit[0]),
        _violations(check, minima, plant, design, samples),
    )


# --- per-plant norms -----------------------------------------------------------------------------


@dataclass(frozen=True)
class PlantNorms:
    """The stacked mixed-sensitivity norm of each sampled closed loop.

    ``norms[i]`` is the sup over the grid of sample i (not refined between grid points; +inf
    where the closed loop is unstable or ill posed), reached at ``frequencies[i]``.
    """

    samples: Samples
    norms: np.ndarray
    frequencies: np.ndarray
    grid: dict[str, float]

    def worst(self) -> int:
        """Index of the worst sample."""
        return int(np.argmax(self.norms))


def require_hinf_weights(loop: Loop) -> None:
    """SpecError unless the loop sets at least one H∞ weight (what the H∞ tools need)."""
    weights = loop.hinf
    if not any((weights.WS, weights.WU, weights.WT)):
        raise SpecError(
            f"loop {loop.name!r} has no H∞ weights", key=f"loops.{loop.name}.hinf",
            expected="at least one of WS, WU, WT",
        )  # fmt: skip


def mixed_sensitivity_norms(
    loop: Loop,
    design: Design,
    samples: Samples | None = None,
    *,
    points: int = settings.VERIFY_FREQ_POINTS,
) -> PlantNorms:
    """The H∞ norm ``||[W_S S; W_U C S; W_T T]||`` per plant, on the certificate's grid.

    A lighter call than :func:`verify` for search loops: the same grid (placed by the
    crossovers of these samples' loops, ``points`` long), the same stability test (poles of
    every sample), no refinement. ``samples`` defaults to the certificate's dense set.

    Raises
    ------
    SpecError
        If the loop has no H∞ weights.
    """
    require_hinf_weights(loop)
    weights = loop.hinf
    if samples is None:
        samples = loop.plant.dense(settings.VERIFY_RANDOM_SAMPLES, settings.VERIFY_SEED)
    plant = loop.plant.evaluate(samples)
    rows = len(samples)
    num, den = rational_plant(plant)
    closed = characteristic(num, den, design.controller)
    stable = closed.well_posed & poly.hurwitz(closed.polynomial)
    w = _grid(plant, design, loop, points)
    weighted = _weighted(weights)
    norms, frequencies = np.full(rows, np.inf), np.full(rows, np.nan)
    if not _improper_terms(weights, design, plant):
        for start in range(0, rows, _SAMPLE_CHUNK):
            part = slice(start, start + _SAMPLE_CHUNK)
            value = _mixed_sensitivity(_Closed.of(_take(plant, part, rows), design, w), weighted)
            value = np.where(np.isnan(value), np.inf, value)
            peak = np.argmax(value, axis=1)
            norms[part] = value[np.arange(value.shape[0]), peak]
            frequencies[part] = w[peak]
    norms = np.where(stable, norms, np.inf)
    grid_info = {"points": int(w.size), "low": float(w[0]), "high": float(w[-1])}
    return PlantNorms(samples, norms, frequencies, grid_info)


__all__ = [
    "Certificate",
    "PlantNorms",
    "SpecResult",
    "StabilityResult",
    "mixed_sensitivity_norms",
    "verify",
]
