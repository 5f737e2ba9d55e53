"""The H∞ designer of a loop: its weights and one plant of its family in, a Design record out.

:func:`design` builds the synthesis plant (:mod:`tuner.designers.hinf.plant`), synthesises
(:func:`tuner.designers.hinf.synthesis.synthesize`), with a dead time checks the Padé order
against the exact delay, reduces the controller if asked, and has the certificate judge it.

The record's ``gamma`` is the norm on the true synthesis plant and weights (exact delay, weight
poles where they are), computed by the certificate (:func:`tuner.certificate.verify`) on a dense
grid, not the synthesis' number (``gamma_statespace``, on the rational synthesis plant, by the
Hamiltonian test). The certificate of an H∞ design is the designer's (:meth:`Hinf.certify
<tuner.designers.base.Designer.certify>`: the loop's H∞ specs only, stability on every sampled
plant and ``max_norm`` if the loop sets one): an H∞ design answers to its weights, not to the
loop's QFT specs, which it was not asked to meet; those are judged separately
(``qft_certificate``) and reported, never deciding the status.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from tuner.certificate import Certificate, Scope, verify
from tuner.designers.base import Status, Stopwatch
from tuner.designers.hinf import Hinf
from tuner.designers.hinf.options import HinfOptions
from tuner.designers.hinf.plant import SynthesisPlant, plant_point, synthesis_plant
from tuner.designers.hinf.synthesis import Synthesis, synthesize
from tuner.designs import Design
from tuner.errors import SpecError
from tuner.lti.reduction import balanced_reductions
from tuner.lti.statespace import StateSpace
from tuner.lti.tf import TF
from tuner.spec.plant import Parameter, UncertainPlant
from tuner.spec.problem import Loop


def design(designer: Hinf, loop: Loop, options: HinfOptions) -> Design:
    """Mixed-sensitivity H∞ design of ``loop`` (which ``designer.check`` accepted) from its
    ``[hinf]`` weights, for the plant ``options.plant`` of its family (``docs/methods.md``).

    With ``options.order`` the controller is reduced to that many states (balanced truncation
    or residualisation, whichever gives the lower norm with a stable loop).

    Returns
    -------
    Design
        Certified when synthesis produced a controller and the certificate of the loop's H∞
        specs passed, infeasible with its diagnosis when not (or when no reduction keeps the
        loop stable), failed when both synthesis routes broke down; its details are those of
        :attr:`Hinf.details <tuner.designers.hinf.Hinf.details>`.
    """
    watch = Stopwatch()
    with watch.stage("formulation"):
        point = plant_point(loop, options.plant)
    built, result, pade_orders = _synthesised(loop, point, options, watch)
    details: dict[str, Any] = {
        "plant": {"parameters": point, **built.describe()},
        "weights": {k: v.to_dict() for k, v in built.weights.items() if v is not None},
        "gamma_optimal": result.gamma_optimal,
        "gamma_bound": result.gamma_bound,
        "route": result.route,
        "synthesis": {"routes": result.routes, "attempts": result.attempts},
    }
    if pade_orders:
        details["pade_orders"] = pade_orders
    if result.status is not Status.CERTIFIED:
        return designer.refusal(
            loop, options, result.status, result.reason, details=details, watch=watch
        )
    controller = built.loop_controller(result.controller)
    details["full_order"] = controller.order
    details["gamma_statespace"] = result.gamma
    if options.order is not None and options.order < controller.order:
        with watch.stage("reduction"):
            controller, reduction = _reduce(loop, point, controller, options.order)
        details["reduction"] = reduction
        if controller is None:
            return designer.refusal(
                loop, options, Status.INFEASIBLE, reduction["reason"], details=details,
                watch=watch, stage="reduction",
            )  # fmt: skip
    return _certified(designer, loop, point, controller, options, details=details, watch=watch)


def norm_at(loop: Loop, point: Mapping[str, float], controller: TF) -> float:
    """The mixed-sensitivity norm of ``controller`` on the one plant at ``point``, by the
    certificate (:func:`tuner.certificate.verify`: true weights, exact delay, a dense grid
    refined between points); inf when that loop is unstable."""
    record = Design(controller, method="hinf", loop=loop.name)
    certificate = verify(
        _fixed_plant(loop, dict(point)), record, random_samples=0, scope=Scope.HINF
    )
    if not certificate.stability.passed:
        return math.inf
    return certificate.spec("hinf_norm").value


def _synthesised(
    loop: Loop, point: dict[str, float], options: HinfOptions, watch: Stopwatch
) -> tuple[SynthesisPlant, Synthesis, list[dict[str, Any]]]:
    """Synthesis at ``point``; with a dead time, at Padé orders from the weights' choice up to
    ``options.pade.max_order`` (doubling) until the norm on the exact delay agrees with the one
    synthesis achieved on the approximant within ``options.pade.agreement``: the weights only
    guess where the loop will have gain, the designed loop shows it. Returns the synthesis
    plant, the result and, with a dead time, each order's two norms."""
    pade, checks = None, []
    while True:
        with watch.stage("formulation"):
            built = synthesis_plant(loop, point, options, pade=pade)
        result = synthesize(
            built.generalized, options=options.synthesis, frequency=built.bandwidth, watch=watch
        )
        if not built.delay or result.status is not Status.CERTIFIED:
            return built, result, checks
        with watch.stage("certificate"):
            exact = norm_at(loop, point, built.loop_controller(result.controller).tf())
        checks.append({"order": built.pade_order, "gamma": exact, "gamma_pade": result.gamma})
        agree = abs(exact / result.gamma - 1.0) <= options.pade.agreement
        if agree or built.pade_order >= options.pade.max_order:
            return built, result, checks
        pade = min(2 * built.pade_order, options.pade.max_order)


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


def _certified(
    designer: Hinf, loop: Loop, point: dict[str, float], controller: StateSpace,
    options: HinfOptions, *, details: dict[str, Any], watch: Stopwatch,
) -> Design:  # fmt: skip
    """The record of ``controller``: its norm on the synthesis plant, the designer's certificate
    over the loop's family, the QFT specs judged and reported."""
    tf = controller.tf()
    candidate = Design(tf, method=designer.name, loop=loop.name)
    with watch.stage("certificate"):
        certificate = designer.certify(loop, candidate)
        gamma = norm_at(loop, point, tf)
        qft = (
            verify(loop, candidate, scope=Scope.QFT)
            if loop.qft.magnitudes or loop.qft.tracking
            else None
        )
    details.update(gamma=gamma, order=controller.order, **_worst_case(certificate))
    if qft is not None:
        details["qft_certificate"] = {
            "passed": qft.passed,
            "margins_db": {s.name: s.margin_db for s in qft.specs if s.passed is not None},
        }
    return designer.record(loop, tf, options, certificate=certificate, details=details, watch=watch)


def _worst_case(certificate: Certificate) -> dict[str, Any]:
    """The certified worst norm over the certificate's plants, and where it is."""
    norm = certificate.spec("hinf_norm")
    return {
        "gamma_worst": norm.value,
        "worst_plant": {"parameters": norm.parameters, "frequency": norm.frequency},
    }


def _fixed_plant(loop: Loop, point: dict[str, float]) -> Loop:
    """The loop with its plant family shrunk to the one plant at ``point``."""
    family = loop.plant
    fixed = tuple(Parameter(p.name, point[p.name], point[p.name]) for p in family.parameters)
    nominal = tuple((p.name, point[p.name]) for p in family.parameters)
    return dataclasses.replace(loop, plant=UncertainPlant(family.expression, fixed, nominal))
