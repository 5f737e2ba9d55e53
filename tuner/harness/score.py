"""One design scored on the same footing as every other: certificates, step indices, margins.

The certificate is recomputed here (never read from the design's record): in the design's own
scope (its designer's; ``all`` for a reference or a given design) and against every spec of the
loop; the step indices at the corners and over seeded random plants; the classical loop margins
over the certificate's plants. The result is a record of :mod:`tuner.harness.records`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from tuner import settings
from tuner.certificate import Certificate, Scope, verify
from tuner.designers import DESIGNERS
from tuner.designs import Design
from tuner.lti.margins import margins
from tuner.report.flags import flags_of
from tuner.scoring import PAPER_ERROR, Evaluation, evaluate
from tuner.scoring import score as score_samples
from tuner.spec.problem import Loop

#: Step indices summarised per design (worst over the corners and the random plants).
INDICES = ("ise", "iae", "itae", "overshoot", "settling_time", "peak_effort")


def scope_of(design: Design) -> Scope:
    """The specs a design answers to: its designer's scope; every spec for any other design."""
    designer = DESIGNERS.get(design.method)
    return designer.scope if designer is not None else Scope.ALL


def score(
    loop: Loop, design: Design, *, samples: int | None = None, seed: int | None = None
) -> dict[str, Any]:
    """What one design is and how it scores, as plain data (the body of a benchmark record:
    every key of :data:`tuner.harness.records.FIELDS` but problem, loop, design and timings).

    ``samples`` and ``seed`` set the random plants of the step scoring (default: the loop's).
    """
    scope = scope_of(design)
    everything = verify(loop, design)
    own = everything if scope is Scope.ALL else verify(loop, design, scope=scope)
    # ``worst``, ``corners``, ``random``: the paper's convention (F r - y with a prefilter: its
    # Tables II/III, the paper layout); ``tracking``: the loop's (``[evaluate] error``, r - y
    # unless it says otherwise), which the summary and versus tables and their verdicts read.
    scores = evaluate(loop, design, random=samples, seed=seed, error=PAPER_ERROR)
    tracking = evaluate(loop, design, random=samples, seed=seed)
    body = {
        **_identity(design, scope),
        "certified": own.passed,
        "stable": own.stability.passed,
        "margins_db": own.margins_db(),
        "all_specs": {"certified": everything.passed, "margins_db": everything.margins_db()},
        **_norm(own, everything),
        "worst": worst(scores),
        "corners": scores.to_dict()["corners"],
        "random": scores.to_dict()["random"],
        "error_signal": scores.error_signal,
        "tracking": {"worst": worst(tracking), **tracking.to_dict()},
        "loop_margins": loop_margins(loop, design),
    }
    body["flags"] = flags_of(loop, design.controller, body["worst"].get("peak_effort"))
    return body


def _identity(design: Design, scope: Scope) -> dict[str, Any]:
    """What the design is: method, status, scope, coefficients, details, gains."""
    c = design.controller
    identity: dict[str, Any] = {
        "method": design.method,
        "status": str(design.status),
        "scope": str(scope),
        "controller": c.to_dict(),
        "prefilter": design.prefilter.to_dict() if design.prefilter else None,
        "design_info": design_info(design),
    }
    if design.diagnosis:
        identity["diagnosis"] = [dict(item) for item in design.diagnosis]
    return {
        **identity,
        "gains": gains_of(design),
        # |C(jw)| ~ hf_gain * w^(-relative_degree) as w -> inf (for a PID: kd, degree -1).
        "hf_gain": c.high_frequency_gain,
        "relative_degree": len(c.den) - len(c.num),
    }


def _norm(own: Certificate, everything: Certificate) -> dict[str, float]:
    """The mixed-sensitivity norm, when the loop has weights (from the design's certificate if
    it judged it, else from the certificate of every spec)."""
    for certificate in (everything, own):
        found = next((s for s in certificate.specs if s.name == "hinf_norm"), None)
        if found is not None:
            return {"hinf_norm": found.value}
    return {}


def design_info(design: Design) -> dict[str, Any]:
    """The designer's scalar details about a design (a record's ``design_info``)."""
    return {
        k: v
        for k, v in design.details.items()
        if isinstance(v, (str, int, float, bool)) and k != "hf_gain"
    }


def gains_of(design: Design) -> dict[str, float]:
    """Named gains: the designer's, else PID gains read off a PID-shaped controller."""
    if design.details.get("gains"):
        return dict(design.details["gains"])
    gains = {}
    num, den = design.controller.num, design.controller.den
    if den == (1.0, 0.0) and len(num) == 3:  # kd s^2 + kp s + ki over s
        gains.update(kd=num[0], kp=num[1], ki=num[2])
    if design.prefilter is not None and len(design.prefilter.den) == 2:
        gains["alpha"] = design.prefilter.den[1]
    return gains


def worst(evaluation: Evaluation) -> dict[str, float]:
    """Each index of :data:`INDICES` at its worst over the corners and the random plants (inf
    where a plant's loop is unstable or the index is unbounded)."""
    scored = np.vstack([_columns(evaluation.corners), _columns(evaluation.random)])
    return {
        k: float(np.max(scored[:, j])) if np.all(np.isfinite(scored[:, j])) else math.inf
        for j, k in enumerate(INDICES)
    }


def _columns(scores: Any) -> np.ndarray:
    return np.column_stack([getattr(scores.indices, k) for k in INDICES])


#: Loop margins: (key, margins attribute, its frequency attribute, pick the least or the most,
#: by magnitude). The margins closest to instability are the least in magnitude (a negative gain
#: margin is a lower one); the peaks, the largest.
_MARGINS = (
    ("gain_margin_db", "gain_margin_db", "gain_margin_frequency", np.argmin, True),
    ("phase_margin_deg", "phase_margin_deg", "phase_margin_frequency", np.argmin, True),
    ("peak_sensitivity", "peak_sensitivity", "peak_sensitivity_frequency", np.argmax, False),
    ("peak_complementary", "peak_complementary", "peak_complementary_frequency", np.argmax, False),
)


def loop_margins(loop: Loop, design: Design) -> dict[str, dict[str, Any]]:
    """Worst classical margins over the certificate's plant samples (nominal, corners, edges and
    ``settings.VERIFY_RANDOM_SAMPLES`` seeded random plants)."""
    samples = loop.plant.dense(settings.VERIFY_RANDOM_SAMPLES, settings.VERIFY_SEED)
    found = margins(loop.plant.evaluate(samples), design.controller)
    result = {}
    for name, attribute, frequency, pick, by_magnitude in _MARGINS:
        values = getattr(found, attribute)
        i = int(pick(np.abs(values) if by_magnitude else values))
        result[name] = {
            "value": float(values[i]),
            "frequency": float(getattr(found, frequency)[i]),
            "parameters": samples.point(i),
        }
    return result


def compare(loop: Loop, designs: Mapping[str, Design]) -> list[dict[str, Any]]:
    """:func:`score` of each named design of ``loop``, with its loop and label first."""
    return [{"loop": loop.name, "design": name, **score(loop, d)} for name, d in designs.items()]


def design_flags(loop: Loop, design: Design) -> list[str]:
    """The flags of a design, its peak effort measured at the corners of the box and the
    nominal plant (the exact step scorer, unit step)."""
    corners = score_samples(loop, design, loop.plant.corners().concat(loop.plant.nominal_sample()))
    efforts = corners.indices.peak_effort[corners.stable]
    peak = float(np.max(efforts)) if efforts.size else math.nan
    return flags_of(loop, design.controller, peak)
