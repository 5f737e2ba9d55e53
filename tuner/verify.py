"""The independent certificate: is a design robustly stable and within every spec of its loop?

This module is the judge of every designer, so it shares nothing with any design formulation: no
templates, no bounds, no optimiser. It evaluates the closed loops directly on a dense log grid
(spanning decades around the family's crossovers) and on fresh plant samples (nominal, corners,
edges and a seeded random draw distinct from every design seed), then refines the worst points
between grid frequencies by golden-section search. Stability is decided by closed-loop poles of
every sample (dead times by a Padé approximant), never by margins.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from tuner import settings
from tuner.files import json_safe
from tuner.freq.grid import crossovers, dense_grid, log_grid
from tuner.freq.loops import characteristic, rational_plant
from tuner.freq.response import LoopResponse
from tuner.spec import poly
from tuner.spec.design import Design
from tuner.spec.expr import Rational
from tuner.spec.plant import Samples
from tuner.spec.problem import Loop
from tuner.spec.specs import MAGNITUDE_KINDS, Band, magnitude

#: Chunk of plant samples evaluated at once on the dense grid (bounds memory).
_SAMPLE_CHUNK = 128
#: Coarse grid used only to locate the crossovers that place the dense grid.
_COARSE = (1e-5, 1e6, 551)


@dataclass(frozen=True)
class SpecResult:
    """The worst case of one spec over the dense grid and samples.

    ``margin_db`` is ``20 log10(limit/value)`` for an upper bound and ``20 log10(value/limit)``
    for a lower bound: positive means met. ``passed`` is None for a quantity only reported.
    """

    name: str
    description: str
    passed: bool | None
    margin_db: float
    frequency: float | None
    parameters: dict[str, float] | None
    value: float | None
    limit: float | None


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


@dataclass(frozen=True)
class _Check:
    """One inequality ``value <= limit`` (or ``>=`` when ``lower``) over a band."""

    name: str
    description: str
    band: Band
    parts: Callable[[LoopResponse, np.ndarray], tuple[np.ndarray, np.ndarray]]
    lower: bool = False
    decides: bool = True
    #: Why the value is unbounded as w -> inf (an improper weighted function), if it is.
    unbounded: str | None = None

    def margin(self, response: LoopResponse, w: np.ndarray) -> np.ndarray:
        """Margin in dB, shape ``(N, W)``; +inf outside the band, -inf where undefined."""
        value, limit = self.parts(response, w)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = value / limit if self.lower else limit / value
            margin = 20.0 * np.log10(np.abs(ratio))
        margin = np.where(np.isnan(margin), -np.inf, margin)
        return np.where(self.band.mask(w)[None, :], margin, np.inf)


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
    specs = tuple(_worst(check, plant, design, samples, w) for check in checks)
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
        "stability": lambda r: r.T,
        "sensitivity": lambda r: r.S,
        "input_disturbance": lambda r: r.P * r.S,
        "control_effort": lambda r: r.C * r.S,
    }
    for spec in loop.qft.magnitudes:
        function = closed_loop[spec.kind]
        checks.append(
            _Check(
                spec.kind,
                f"{MAGNITUDE_KINDS[spec.kind]} <= |{spec.bound.text}|",
                spec.band,
                lambda r, w, f=function, s=spec: (np.abs(f(r)), s.limit(w)[None, :]),
            )
        )
    tracking = loop.qft.tracking
    if tracking is not None:
        checks.append(
            _Check(
                "tracking_upper",
                f"|F L/(1+L)| <= |{tracking.upper.text}|",
                tracking.band,
                lambda r, w: (np.abs(r.F * r.T), magnitude(tracking.upper, w)[None, :]),
            )
        )
        checks.append(
            _Check(
                "tracking_lower",
                f"|F L/(1+L)| >= |{tracking.lower.text}|",
                tracking.band,
                lambda r, w: (np.abs(r.F * r.T), magnitude(tracking.lower, w)[None, :]),
                lower=True,
            )
        )
    weights = loop.hinf
    if any((weights.WS, weights.WU, weights.WT)):
        bound = weights.max_norm
        checks.append(
            _Check(
                "hinf_norm",
                "||[W_S S; W_U C S; W_T T]||_inf" + (f" <= {bound}" if bound else " (reported)"),
                Band(),
                lambda r, w: (
                    _mixed_sensitivity(r, w, weights),
                    np.full((1, w.size), bound or 1.0),
                ),
                decides=bound is not None,
                unbounded=_improper_terms(weights, design, plant),
            )
        )
    return checks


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


def _mixed_sensitivity(response: LoopResponse, w: np.ndarray, weights) -> np.ndarray:
    total = np.zeros((*response.P.shape[0:1], w.size))
    for weight, function in (
        (weights.WS, response.S),
        (weights.WU, response.C * response.S),
        (weights.WT, response.T),
    ):
        if weight is not None:
            total = total + (magnitude(weight, w)[None, :] * np.abs(function)) ** 2
    return np.sqrt(total)


def _worst(
    check: _Check, plant: Rational, design: Design, samples: Samples, w: np.ndarray
) -> SpecResult:
    if check.unbounded:
        if not check.decides:
            return SpecResult(
                check.name,
                f"{check.description}: {check.unbounded}",
                None,
                math.nan,
                math.inf,
                None,
                math.inf,
                None,
            )
        return SpecResult(
            check.name,
            f"{check.description}: {check.unbounded}",
            False,
            -math.inf,
            math.inf,
            None,
            math.inf,
            None,
        )
    envelope = np.full(w.size, np.inf)
    for start in range(0, len(samples), _SAMPLE_CHUNK):
        part = _take(plant, slice(start, start + _SAMPLE_CHUNK), len(samples))
        margin = check.margin(LoopResponse.of(part, design.controller, design.prefilter, w), w)
        envelope = np.minimum(envelope, margin.min(axis=0))
    frequency, margin = _refine(check, plant, design, w, envelope)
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
    response = LoopResponse.of(plant, design.controller, design.prefilter, np.array([frequency]))
    margins = check.margin(response, np.array([frequency]))[:, 0]
    worst = int(np.argmin(margins))
    value, limit = (
        np.broadcast_to(a, (*margins.shape[:1], 1))[worst, 0]
        for a in check.parts(response, np.array([frequency]))
    )
    if not check.decides:
        # Reported only: the value itself (the norm) is the result, there is no limit.
        return SpecResult(
            check.name,
            check.description,
            None,
            math.nan,
            float(frequency),
            samples.point(worst),
            float(value),
            None,
        )
    return SpecResult(
        check.name,
        check.description,
        bool(margins[worst] >= -settings.SPEC_TOL_DB),
        float(margins[worst]),
        float(frequency),
        samples.point(worst),
        float(value),
        float(limit),
    )


def _take(plant: Rational, index: slice, rows: int) -> Rational:
    def part(a: np.ndarray) -> np.ndarray:
        return np.broadcast_to(a, (rows, *a.shape[1:]))[index]

    return Rational(part(plant.num), part(plant.den), part(np.atleast_1d(plant.delay)))


def _refine(
    check: _Check, plant: Rational, design: Design, w: np.ndarray, envelope: np.ndarray
) -> tuple[float, float]:
    """Golden-section search of the envelope's lowest local minima between grid points."""
    if not np.any(np.isfinite(envelope)):
        index = int(np.argmin(envelope))
        return float(w[index]), float(envelope[index])
    interior = (
        np.flatnonzero((envelope[1:-1] <= envelope[:-2]) & (envelope[1:-1] <= envelope[2:])) + 1
    )
    ends = [i for i in (0, w.size - 1) if np.isfinite(envelope[i])]
    candidates = np.concatenate([interior, ends]).astype(int)
    candidates = candidates[np.argsort(envelope[candidates])][: settings.VERIFY_REFINE_PEAKS]
    lo = np.log(w[np.maximum(candidates - 1, 0)])
    hi = np.log(w[np.minimum(candidates + 1, w.size - 1)])

    def envelope_at(log_w: np.ndarray) -> np.ndarray:
        freq = np.exp(log_w)
        response = LoopResponse.of(plant, design.controller, design.prefilter, freq)
        return check.margin(response, freq).min(axis=0)

    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo.copy(), hi.copy()
    x1, x2 = b - ratio * (b - a), a + ratio * (b - a)
    f1, f2 = envelope_at(x1), envelope_at(x2)
    for _ in range(settings.VERIFY_REFINE_ITERATIONS):
        left = f1 <= f2
        b = np.where(left, x2, b)
        a = np.where(left, a, x1)
        probe = np.where(left, b - ratio * (b - a), a + ratio * (b - a))
        f_probe = envelope_at(probe)
        x1, x2, f1, f2 = (
            np.where(left, probe, x2),
            np.where(left, x1, probe),
            np.where(left, f_probe, f2),
            np.where(left, f1, f_probe),
        )
    best_log = np.concatenate([np.log(w[candidates]), x1, x2])
    best_val = np.concatenate([envelope[candidates], f1, f2])
    index = int(np.argmin(best_val))
    return float(np.exp(best_log[index])), float(best_val[index])


__all__ = ["Certificate", "SpecResult", "StabilityResult", "verify"]
