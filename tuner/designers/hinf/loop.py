"""The H∞ designer of a loop: its weights and one plant of its family in, a Design record out.

The generalized plant is built from the loop's weights and the synthesis plant
(:func:`synthesis_plant`, :func:`tuner.freq.statespace.mixed_sensitivity`; W_T may be improper
when W_T P is proper). Two things make a loop's problem differ from a textbook one:

- **A weight's pole on the imaginary axis** (an integral weight ``1/s`` on S) would be a mode
  that no controller can stabilise or detect. The controller is made to hold it instead (the
  internal-model principle): the weight's states join the measurement, so the synthesised
  controller sees ``[e; x_W]``, and the loop's controller from e to u contains the weight's
  dynamics (:func:`tuner.freq.statespace.measured_controller`). The norm with the true weight is
  then finite and is what is reported; nothing is shifted.
- **A dead time** enters synthesis as its Padé approximant of the least order accurate over the
  weights' bandwidth (``settings.HINF_PADE_*``), realised on its own in balanced form
  (:func:`tuner.freq.statespace.pade_realisation`) instead of multiplied into the plant's
  coefficients (at order 8 and 10 ms they span 1e-16). The achieved norm is measured on the
  exact delay.

The record's ``gamma`` is the norm on the true synthesis plant and weights (exact delay, weight
poles where they are), computed by :func:`tuner.verify.verify` on a dense grid, not the
synthesis' number (``gamma_statespace``, on the rational synthesis plant, by the Hamiltonian
test). The certificate of an H∞ design is :func:`tuner.verify.verify` on the loop with its H∞
specs only (stability on every sampled plant, and ``max_norm`` if the loop sets one): an H∞
design answers to its weights, not to the loop's QFT specs, which it was not asked to meet;
those are judged separately (``qft_certificate``) and reported, never deciding the status.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from tuner import settings
from tuner.certificate import Certificate, Scope, verify
from tuner.designers.base import Status, Stopwatch, diagnosis, split_info
from tuner.designers.hinf.synthesis import Synthesis, synthesize
from tuner.designs import Design
from tuner.errors import SpecError
from tuner.lti import poly
from tuner.lti.grid import log_grid
from tuner.lti.statespace import (
    GeneralizedPlant,
    StateSpace,
    balanced_reductions,
    measured_controller,
    mixed_sensitivity,
    pade_realisation,
)
from tuner.lti.tf import TF
from tuner.spec.plant import Parameter, UncertainPlant
from tuner.spec.problem import Loop

#: The controller of a record without one (synthesis found none): zero, so the record stays a
#: valid design file; ``status`` and ``diagnosis`` say why.
_NO_CONTROLLER = TF((0.0,), (1.0,))


@dataclass(frozen=True)
class SynthesisPlant:
    """The generalized plant of a loop at one plant, and what went into it."""

    generalized: GeneralizedPlant
    #: The plant's rational part (without its dead time).
    rational: TF
    delay: float
    #: The Padé order the dead time was synthesised with (0 without one).
    pade_order: int
    weights: dict[str, TF | None]
    #: The weights whose states are measured (a pole on or near the imaginary axis).
    measured: tuple[str, ...]
    #: Where the weights put the loop's crossover (rad/s), or None.
    bandwidth: float | None

    def loop_controller(self, controller: StateSpace) -> StateSpace:
        """The loop's controller ``u = K e`` of a controller of :attr:`generalized`."""
        return measured_controller(
            controller, self.weights["WS"], self.weights["WU"], self.measured
        )

    def describe(self) -> dict[str, Any]:
        """The record's account of it."""
        return {
            "transfer_function": self.rational.to_dict(),
            "delay": self.delay,
            "pade_order": self.pade_order,
            "generalized_plant_order": self.generalized.system.order,
            "measured_weights": list(self.measured),
        }


def _slow_poles(tf: TF, bandwidth: float | None) -> bool:
    """Whether ``tf`` has a pole on the imaginary axis, or one slower than
    ``settings.HINF_WEIGHT_SLOW`` times the loop's bandwidth (an integral weight in all but
    name, ``1/(s + 2e-7)`` beside a crossover of 20 rad/s)."""
    poles = np.roots(tf.den) if len(tf.den) > 1 else np.zeros(0)
    scale = np.maximum(1.0, np.abs(poles))
    axis = np.abs(poles.real) <= settings.HINF_WEIGHT_AXIS_RTOL * scale
    slow = np.abs(poles) <= settings.HINF_WEIGHT_SLOW * bandwidth if bandwidth else axis
    return bool(np.any(axis | slow))


def loop_weights(loop: Loop) -> dict[str, TF | None]:
    """W_S, W_U, W_T of the loop as transfer functions (None where absent)."""
    loop.require_hinf()
    return {
        name: expression.tf() if expression is not None else None
        for name in ("WS", "WU", "WT")
        for expression in [getattr(loop.hinf, name)]
    }


def _measured(
    loop: Loop, weights: dict[str, TF | None], bandwidth: float | None
) -> tuple[str, ...]:
    """The weights whose states the controller is given (:func:`_slow_poles`). W_T may not have
    a pole on the axis: its states are the plant's, which the controller cannot see."""
    WT = weights["WT"]
    if WT is not None and _slow_poles(WT, None):
        raise SpecError(
            "W_T has a pole on the imaginary axis: the controller cannot hold it (W_T is "
            "realised with the plant's states); move the pole into the left half plane",
            key=f"loops.{loop.name}.hinf.WT",
            got=WT.to_dict(),
        )
    return tuple(
        n for n in ("WS", "WU") if weights[n] is not None and _slow_poles(weights[n], bandwidth)
    )


def _bandwidth(weights: dict[str, TF | None]) -> float | None:
    """Where the weights put the loop's crossover: the highest frequency at which |W_S| or |W_T|
    crosses 1 (None when neither does)."""
    w = log_grid(*settings.HINF_BANDWIDTH_GRID)
    found: list[float] = []
    for name in ("WS", "WT"):
        tf = weights[name]
        if tf is None:
            continue
        with np.errstate(divide="ignore"):
            level = np.log(np.abs(np.polyval(tf.num, 1j * w) / np.polyval(tf.den, 1j * w)))
        crossing = np.flatnonzero(np.sign(level[:-1]) != np.sign(level[1:]))
        found += [float(w[k + 1]) for k in crossing]
    return max(found, default=None)


def pade_order(delay: float, bandwidth: float) -> int:
    """The least Padé order whose error stays within ``settings.HINF_PADE_TOLERANCE`` up to
    ``settings.HINF_PADE_BANDWIDTH_FACTOR * bandwidth`` (at most ``HINF_PADE_MAX_ORDER``)."""
    w = np.logspace(-3, 0, 200) * settings.HINF_PADE_BANDWIDTH_FACTOR * bandwidth
    exact = np.exp(-1j * w * delay)
    for order in range(1, settings.HINF_PADE_MAX_ORDER + 1):
        num, den = poly.pade([delay], order)
        error = np.abs(poly.polyval(num, 1j * w)[0] / poly.polyval(den, 1j * w)[0] - exact)
        if error.max() <= settings.HINF_PADE_TOLERANCE:
            return order
    return settings.HINF_PADE_MAX_ORDER


def synthesis_plant(
    loop: Loop, point: Mapping[str, float], pade: int | None = None
) -> SynthesisPlant:
    """The generalized plant of ``loop`` at the plant ``point`` (parameter values); a dead time
    by its Padé approximant of order ``pade`` (None: :func:`pade_order` of the weights'
    bandwidth)."""
    value = loop.plant.evaluate(loop.plant.points([dict(point)]))
    rational = TF(tuple(value.num[0].tolist()), tuple(value.den[0].tolist()))
    delay = float(np.atleast_1d(value.delay)[0])
    weights = loop_weights(loop)
    bandwidth = _bandwidth(weights)
    measured = _measured(loop, weights, bandwidth)
    order, lead = 0, None
    if delay > 0:
        order = pade if pade is not None else pade_order(delay, bandwidth or 1.0 / delay)
        lead = pade_realisation(delay, order)
    try:
        generalized = mixed_sensitivity(rational, **weights, input_dynamics=lead, measured=measured)
    except SpecError as exc:
        key = f"loops.{loop.name}.hinf.{exc.key}" if exc.key else f"loops.{loop.name}"
        raise SpecError(exc.detail, key=key, expected=exc.expected, got=exc.got) from None
    return SynthesisPlant(generalized, rational, delay, order, weights, measured, bandwidth)


def _plant_point(loop: Loop, plant: str | Mapping[str, float]) -> dict[str, float]:
    """The parameter values of the synthesis plant (validated against the box)."""
    family = loop.plant
    if plant == "nominal":
        return dict(family.nominal)
    if isinstance(plant, str) or not isinstance(plant, Mapping):
        raise SpecError("plant", expected="'nominal' or parameter values", got=plant)
    samples = family.points([plant])
    if not family.contains(samples)[0]:
        box = {p.name: [p.low, p.high] for p in family.parameters}
        raise SpecError(
            f"the synthesis plant lies outside loop {loop.name!r}'s box",
            expected=f"values in {box}",
            got=dict(plant),
        )
    return samples.point(0)


def _fixed_plant(loop: Loop, point: dict[str, float]) -> Loop:
    """The loop with its plant family shrunk to the one plant at ``point``."""
    family = loop.plant
    fixed = tuple(Parameter(p.name, point[p.name], point[p.name]) for p in family.parameters)
    nominal = tuple((p.name, point[p.name]) for p in family.parameters)
    return dataclasses.replace(loop, plant=UncertainPlant(family.expression, fixed, nominal))


def norm_at(loop: Loop, point: Mapping[str, float], controller: TF) -> float:
    """The mixed-sensitivity norm of ``controller`` on the one plant at ``point``, by the
    certificate (:func:`tuner.verify.verify`: true weights, exact delay, a dense grid refined
    between points); inf when that loop is unstable."""
    record = Design(controller, method="hinf", loop=loop.name)
    certificate = verify(
        _fixed_plant(loop, dict(point)), record, random_samples=0, scope=Scope.HINF
    )
    if not certificate.stability.passed:
        return math.inf
    return certificate.spec("hinf_norm").value


def _reduce(
    loop: Loop, point: dict[str, float], controller: StateSpace, order: int
) -> tuple[StateSpace | None, dict[str, Any]]:
    """The reduction of ``controller`` to ``order`` states with the least norm on the synthesis
    plant (by the certificate) among those whose loop is stable (None with a reason if none)."""
    try:
        candidates = balanced_reductions(controller, order)
    except SpecError as exc:
        return None, {"order": order, "reason": exc.detail}
    scored = {name: norm_at(loop, point, c.tf()) for name, c in candidates.items()}
    finite = {k: v for k, v in scored.items() if math.isfinite(v)}
    report: dict[str, Any] = {"order": order, "full_order": controller.order, "norms": scored}
    if not finite:
        report["reason"] = f"every reduction to order {order} destabilises the loop"
        return None, report
    best = min(finite, key=finite.get)
    report["method"] = best
    return candidates[best], report


def _synthesised(
    loop: Loop, point: dict[str, float], margins: tuple[float, ...], watch: Stopwatch
) -> tuple[SynthesisPlant, Synthesis, list[dict[str, Any]]]:
    """Synthesis at ``point``; with a dead time, at Padé orders from the weights' choice up to
    ``settings.HINF_PADE_MAX_ORDER`` (doubling) until the norm on the exact delay agrees with
    the one synthesis achieved on the approximant within ``settings.HINF_PADE_AGREEMENT``: the
    weights only guess where the loop will have gain, the designed loop shows it. Returns the
    synthesis plant, the result and, with a dead time, each order's two norms."""
    pade, checks = None, []
    while True:
        with watch.stage("formulation"):
            built = synthesis_plant(loop, point, pade)
        result = synthesize(
            built.generalized, margins=margins, frequency=built.bandwidth, watch=watch
        )
        if not built.delay or result.status is not Status.CERTIFIED:
            return built, result, checks
        with watch.stage("certificate"):
            exact = norm_at(loop, point, built.loop_controller(result.controller).tf())
        checks.append({"order": built.pade_order, "gamma": exact, "gamma_pade": result.gamma})
        agree = abs(exact / result.gamma - 1.0) <= settings.HINF_PADE_AGREEMENT
        if agree or built.pade_order >= settings.HINF_PADE_MAX_ORDER:
            return built, result, checks
        pade = min(2 * built.pade_order, settings.HINF_PADE_MAX_ORDER)


def _failed(loop: Loop, status: Status, info: dict[str, Any], watch: Stopwatch) -> Design:
    info["timings"] = watch.totals()
    return Design(_NO_CONTROLLER, method="hinf", loop=loop.name, status=status, **split_info(info))


def design(designer, loop: Loop, options) -> Design:
    """The H∞ design of ``loop`` with ``options`` (a :class:`HinfOptions`)."""
    record = _design(
        loop, plant=options.plant, order=options.order, margins=options.synthesis.margins
    )
    return dataclasses.replace(record, options=options.to_dict())


def _design(
    loop: Loop,
    *,
    plant: str | Mapping[str, float] = "nominal",
    order: int | None = None,
    margins: tuple[float, ...] = settings.HINF_MARGINS,
) -> Design:
    """Mixed-sensitivity H∞ design of ``loop`` from its ``[hinf]`` weights.

    Parameters
    ----------
    loop
        The loop; it needs at least one of W_S, W_U, W_T.
    plant
        The plant of the family to synthesise for: ``"nominal"`` or parameter values (missing
        names take their nominal values; the point must lie in the box).
    order
        Reduce the controller to this many states (balanced truncation or residualisation,
        whichever gives the lower norm with a stable loop); None keeps the full order.
    margins
        See :func:`tuner.designers.hinf.synthesis.synthesize`.

    Returns
    -------
    Design
        ``method = "hinf"``; ``status`` certified when synthesis produced a controller and the
        certificate of the loop's H∞ specs passed (closed-loop stability on every sampled plant
        and ``max_norm`` if set), infeasible with ``info["diagnosis"]`` when not, failed when
        both synthesis routes broke down. ``info`` holds ``gamma`` (the norm on the synthesis
        plant with the true weights and delay, computed by :func:`tuner.verify.verify`),
        ``gamma_statespace`` (synthesis' own, on its rational plant), ``gamma_bound`` and
        ``gamma_optimal`` (the synthesis' target and the LMI optimum), ``route``, ``order``,
        ``worst_case_norm`` over the certificate's plant samples, ``plant``, ``weights``,
        ``certificate``, ``qft_certificate`` (reported only) and ``timings``.
    """
    watch = Stopwatch()
    with watch.stage("formulation"):
        point = _plant_point(loop, plant)
    built, result, delay_check = _synthesised(loop, point, margins, watch)
    info: dict[str, Any] = {
        "plant": {"parameters": point, **built.describe()},
        "weights": {k: v.to_dict() for k, v in built.weights.items() if v is not None},
        "gamma_optimal": result.gamma_optimal,
        "gamma_bound": result.gamma_bound,
        "route": result.route,
        "synthesis": {"routes": result.routes, "attempts": result.attempts},
    }
    if delay_check:
        info["pade_orders"] = delay_check
    if result.status is not Status.CERTIFIED:
        info["diagnosis"] = [{"spec": "synthesis", "reason": result.reason}]
        return _failed(loop, result.status, info, watch)
    controller = built.loop_controller(result.controller)
    info["full_order"] = controller.order
    info["gamma_statespace"] = result.gamma
    if order is not None and order < controller.order:
        with watch.stage("reduction"):
            controller, reduction = _reduce(loop, point, controller, order)
        info["reduction"] = reduction
        if controller is None:
            info["diagnosis"] = [{"spec": "reduction", "reason": reduction["reason"]}]
            return _failed(loop, Status.INFEASIBLE, info, watch)
    tf = controller.tf()
    record = Design(tf, method="hinf", loop=loop.name)
    with watch.stage("certificate"):
        certificate = verify(loop, record, scope=Scope.HINF)
        gamma = norm_at(loop, point, tf)
        qft = (
            verify(loop, record, scope=Scope.QFT)
            if loop.qft.magnitudes or loop.qft.tracking
            else None
        )
    info.update(
        gamma=gamma,
        order=controller.order,
        **_worst_case(certificate),
        certificate=certificate.to_dict(),
    )
    if qft is not None:
        info["qft_certificate"] = {
            "passed": qft.passed,
            "margins_db": {s.name: s.margin_db for s in qft.specs if s.passed is not None},
        }
    status = Status.CERTIFIED if certificate.passed else Status.INFEASIBLE
    if status is Status.INFEASIBLE:
        info["diagnosis"] = diagnosis(certificate)
    info["timings"] = watch.totals()
    return Design(tf, method="hinf", loop=loop.name, status=status, **split_info(info))


def _worst_case(certificate: Certificate) -> dict[str, Any]:
    norm = certificate.spec("hinf_norm")
    return {
        "gamma_worst": norm.value,
        "worst_plant": {"parameters": norm.parameters, "frequency": norm.frequency},
    }
