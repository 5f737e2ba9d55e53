"""Designs of one loop side by side, on the same footing: certificate margins and step indices.

Used by ``tuner design`` (a designed controller beside the loop's published ones); the benchmark
harness builds on the same rows.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from tuner.certificate import verify
from tuner.designs import Design
from tuner.scoring.evaluate import Evaluation, evaluate
from tuner.spec.problem import Loop

#: Step indices summarised per design (worst over the corners and the random plants).
INDICES = ("ise", "iae", "itae", "overshoot", "settling_time", "peak_effort")


def gains_of(design: Design) -> dict[str, float]:
    """Named gains: the designer's record, else PID gains read off a PID-shaped controller."""
    if "gains" in design.info:
        return dict(design.info["gains"])
    gains = {}
    num, den = design.controller.num, design.controller.den
    if den == (1.0, 0.0) and len(num) == 3:  # kd s^2 + kp s + ki over s
        gains.update(kd=num[0], kp=num[1], ki=num[2])
    if design.prefilter is not None and len(design.prefilter.den) == 2:
        gains["alpha"] = design.prefilter.den[1]
    return gains


def row(
    loop: Loop, name: str, design: Design, *, random: int | None = None, seed: int | None = None
) -> dict[str, Any]:
    """One design of ``loop``: gains, HF gain, certificate verdict and margins, step indices.

    The certificate is recomputed here (never read from the record), with the default settings.
    ``random`` and ``seed`` set the random plants of the step scoring (default: the loop's).
    """
    certificate = verify(loop, design)
    evaluation = evaluate(loop, design, random=random, seed=seed)
    c = design.controller
    result: dict[str, Any] = {
        "loop": loop.name,
        "design": name,
        "status": design.status,
        "gains": gains_of(design),
        # |C(jw)| ~ hf_gain * w^(-relative_degree) as w -> inf (for a PID: kd, degree -1).
        "hf_gain": c.high_frequency_gain,
        "relative_degree": len(c.den) - len(c.num),
        "certified": certificate.passed,
        "stable": certificate.stability.passed,
        "margins_db": {s.name: s.margin_db for s in certificate.specs if s.passed is not None},
    }
    norm = next((s for s in certificate.specs if s.name == "hinf_norm"), None)
    if norm is not None:
        result["hinf_norm"] = norm.value
    result["worst"] = worst(evaluation)
    scores = evaluation.to_dict()
    result["corners"] = scores["corners"]
    result["random"] = scores["random"]
    return result


def worst(evaluation: Evaluation) -> dict[str, float]:
    """Each index of :data:`INDICES` at its worst over the corners and the random plants (inf
    where a plant's loop is unstable or the index is unbounded)."""
    scored = np.vstack([_columns(evaluation.corners), _columns(evaluation.random)])
    return {
        k: float(np.max(scored[:, j])) if np.all(np.isfinite(scored[:, j])) else math.inf
        for j, k in enumerate(INDICES)
    }


def _columns(scores) -> np.ndarray:
    return np.column_stack([getattr(scores.indices, k) for k in INDICES])


def rows(loop: Loop, designs: Mapping[str, Design]) -> list[dict[str, Any]]:
    """:func:`row` for each named design, in order."""
    return [row(loop, name, design) for name, design in designs.items()]
