"""The checks a certificate makes: one inequality per spec in scope, over its band."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tuner.certificate import lft
from tuner.certificate.closed import Closed
from tuner.certificate.results import Scope
from tuner.designs import Design
from tuner.lti import poly
from tuner.lti.tf import TF, Rational
from tuner.spec.problem import Loop
from tuner.spec.specs import MAGNITUDE_KINDS, Band, HinfWeights


@dataclass(frozen=True)
class Check:
    """One inequality ``value <= limit`` (or ``>=`` when ``lower``) over a band."""

    name: str
    description: str
    band: Band
    #: The bounded magnitude of a batch, shape ``(N, W)``.
    value: Callable[[Closed], np.ndarray]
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

    def envelope(self, closed: Closed) -> np.ndarray:
        """The least margin over the batch at each frequency, shape ``(W,)``."""
        return self.margin(self.worst(self.value(closed)), self.limit(closed.w), closed.w)


#: The closed-loop function each QFT magnitude spec bounds.
CLOSED_LOOP = {
    "stability": "T",
    "sensitivity": "S",
    "input_disturbance": "P S",
    "control_effort": "C S",
}


def checks_of(loop: Loop, design: Design, plant: Rational, scope: Scope) -> list[Check]:
    """The checks of the loop's specs in ``scope``, in the loop's order."""
    found = _qft_checks(loop) if scope.qft else []
    if scope.hinf and loop.hinf.present:
        found.append(_hinf_check(loop.hinf, design, plant))
    return found


def hinf_value(weights: HinfWeights) -> Callable[[Closed], np.ndarray]:
    """The H∞ check's bounded magnitude of a batch, ``(N, W)``: the mixed-sensitivity stack's
    2-norm, or ``sigma_max(Fl(P, -C))`` of a generalized plant (:mod:`.lft`)."""
    if weights.generalized is not None:
        return lambda c, g=weights.generalized: lft.closed_loop_gain(g, c.C, c.w)
    stack = weighted(weights)
    return lambda c: mixed_sensitivity(c, stack)


def _qft_checks(loop: Loop) -> list[Check]:
    """One check per QFT magnitude spec, and the two sides of the tracking band."""
    found = [
        Check(
            spec.kind,
            f"{MAGNITUDE_KINDS[spec.kind]} <= |{spec.bound.text}|",
            spec.band,
            lambda c, f=CLOSED_LOOP[spec.kind]: c.magnitude(f),
            fixed(spec.bound.tf()),
        )
        for spec in loop.qft.magnitudes
    ]
    tracking = loop.qft.tracking
    if tracking is not None:
        for name, side, bound, lower in (
            ("tracking_upper", "<=", tracking.upper, False),
            ("tracking_lower", ">=", tracking.lower, True),
        ):
            found.append(
                Check(
                    name, f"|F L/(1+L)| {side} |{bound.text}|", tracking.band,
                    lambda c: c.magnitude("F T"), fixed(bound.tf()), lower=lower,
                )
            )  # fmt: skip
    return found


def _hinf_check(weights: HinfWeights, design: Design, plant: Rational) -> Check:
    """The mixed-sensitivity norm: deciding when ``max_norm`` is set, else reported."""
    bound = weights.max_norm
    norm = "||Fl(P, -C)||_inf" if weights.generalized else "||[W_S S; W_U C S; W_T T]||_inf"
    return Check(
        "hinf_norm",
        norm + (f" <= {bound}" if bound else " (reported)"),
        Band(),
        hinf_value(weights),
        lambda w: np.full(w.size, bound or 1.0),
        decides=bound is not None,
        unbounded=improper_terms(weights, design, plant),
    )


#: The weighted closed-loop functions of the mixed-sensitivity stack.
STACK = {"WS": "S", "WU": "C S", "WT": "T"}


def weighted(weights: HinfWeights) -> tuple[tuple[Callable[[np.ndarray], np.ndarray], str], ...]:
    """The (weight magnitude, closed-loop function) pairs of the mixed-sensitivity stack."""
    return tuple(
        (fixed(tf), STACK[name])
        for name, tf in weights.transfer_functions().items()
        if tf is not None
    )


def fixed(tf: TF) -> Callable[[np.ndarray], np.ndarray]:
    """``w -> |G(jw)|`` of a fixed transfer function."""
    num, den = np.array([tf.num]), np.array([tf.den])

    def of(w: np.ndarray) -> np.ndarray:
        jw = 1j * w
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.abs(poly.polyval(num, jw)[0] / poly.polyval(den, jw)[0])

    return of


def _excess(num: np.ndarray, den: np.ndarray) -> int:
    """Numerator degree minus denominator degree of (trimmed) coefficient arrays."""
    return poly.degree(num) - poly.degree(den)


def improper_terms(weights: HinfWeights, design: Design, plant: Rational) -> str | None:
    """Name the weighted closed-loop functions that grow without bound as w -> inf (with a
    generalized plant: whether the controller is improper).

    With ``e(L)`` the excess degree of the loop (numerator minus denominator, <= 0 when well
    posed), S tends to a constant, T behaves as ``s^min(e(L), 0)`` and ``C S`` as C itself.
    """
    c = design.controller
    if weights.generalized is not None:
        return "the controller is improper: Fl(P, -C) is unbounded" if lft.improper(c) else None
    controller = _excess(np.array([c.num]), np.array([c.den]))
    function_excess = {
        "WS": 0,
        "WU": controller,
        "WT": min(_excess(plant.num, plant.den) + controller, 0),
    }
    growing = [
        f"W_{name[1]} {STACK[name]}"
        for name, tf in weights.transfer_functions().items()
        if tf is not None
        and _excess(np.array([tf.num]), np.array([tf.den])) + function_excess[name] > 0
    ]
    return f"{', '.join(growing)} improper: the norm is infinite" if growing else None


def mixed_sensitivity(
    closed: Closed, stack: tuple[tuple[Callable[[np.ndarray], np.ndarray], str], ...]
) -> np.ndarray:
    """``sqrt(sum |W|^2 |function|^2)`` over the (weight magnitude, closed-loop function) pairs."""
    total = 0.0
    for weight, function in stack:
        total = total + (weight(closed.w) * closed.magnitude(function)) ** 2
    return np.sqrt(total)
