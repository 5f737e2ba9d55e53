"""The time-domain specs of a loop, judged on the certificate's plant samples.

Every sample's closed loop is scored by the exact step scorer (:mod:`tuner.scoring`): the
reference step's peak control effort, overshoot and settling time, and the steady-state error
under a constant input disturbance (the final-value theorem on ``d P S``). Each spec is an upper
limit; its margin is ``20 log10(limit / value)`` in dB, positive = met, like the frequency specs'
(a value below ``limit`` by more than ``settings.TIME_MARGIN_CAP_DB``, e.g. an overshoot of
exactly 0, reads as that cap). An unstable or ill-posed sample has no step response: its margin
is ``-inf``. These results have no frequency.
"""

from __future__ import annotations

import math

import numpy as np

from tuner import settings
from tuner.certificate.results import SpecResult
from tuner.designs import Design
from tuner.lti import poly
from tuner.lti.loops import characteristic, rational_plant
from tuner.lti.tf import Rational
from tuner.scoring import score
from tuner.spec.plant import Samples
from tuner.spec.problem import Loop
from tuner.spec.specs import TIME_SPECS, TimeSpecs


def time_results(
    loop: Loop, design: Design, plant: Rational, samples: Samples
) -> tuple[SpecResult, ...]:
    """One result per time spec the loop sets, in :data:`~tuner.spec.specs.TIME_SPECS` order."""
    specs = loop.time
    limits = specs.limits()
    if not limits:
        return ()
    values = time_values(loop, design, plant, samples)
    return tuple(
        _result(name, _describe(name, limit, specs), values[name], limit, samples)
        for name, limit in limits.items()
    )


def time_values(
    loop: Loop, design: Design, plant: Rational, samples: Samples
) -> dict[str, np.ndarray]:
    """Per sample (``plant`` is the family at ``samples``), the value of every time spec the
    loop sets (NaN where the loop is not stable): peak effort, overshoot (%) and settling time
    for the reference step, and ``|e(inf)|`` under the disturbance step."""
    specs = loop.time
    limits = specs.limits()
    found: dict[str, np.ndarray] = {}
    if limits.keys() & {"peak_effort", "overshoot", "settling_time"}:
        indices = score(loop, design, samples).indices  # NaN where a sample is not stable
        found.update({k: getattr(indices, k) for k in limits if k != "steady_state_error"})
        if "peak_effort" in found:
            found["peak_effort"] = found["peak_effort"] * specs.reference
    if "steady_state_error" in limits:
        found["steady_state_error"] = specs.disturbance * _disturbance_gain(plant, design)
    return found


def _disturbance_gain(plant: Rational, design: Design) -> np.ndarray:
    """``|P S|(0) = |n c_d / (d c_d + n c_n)|(0)`` per sample (the final value of the output
    under a unit input-disturbance step, by the final-value theorem; NaN where unstable)."""
    num, den = rational_plant(plant)
    closed = characteristic(num, den, design.controller)
    stable = closed.well_posed & poly.hurwitz(closed.polynomial)
    at_zero = poly.mul(num, [design.controller.den])[:, -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.abs(at_zero / closed.polynomial[:, -1])
    return np.where(stable, np.broadcast_to(gain, stable.shape), np.nan)


def margins_db(values: np.ndarray, limit: float) -> np.ndarray:
    """``20 log10(limit / value)``, capped at ``settings.TIME_MARGIN_CAP_DB``; ``-inf`` where
    the value is undefined (an unstable sample) or infinite (an improper effort)."""
    floor = limit * 10.0 ** (-settings.TIME_MARGIN_CAP_DB / 20.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        margin = 20.0 * np.log10(limit / np.maximum(values, floor))
    return np.where(np.isnan(margin), -np.inf, margin)


def _result(
    name: str, description: str, values: np.ndarray, limit: float, samples: Samples
) -> SpecResult:
    margin = margins_db(values, limit)
    order = np.argsort(margin, kind="stable")
    worst = int(order[0])
    failing = [int(i) for i in order if margin[i] < -settings.SPEC_TOL_DB]
    violations = tuple(
        {"frequency": None, "margin_db": float(margin[i]), "parameters": samples.point(i)}
        for i in failing[: settings.VERIFY_REPORT_VIOLATIONS]
    )
    value = float(values[worst])
    return SpecResult(
        name, description, bool(margin[worst] >= -settings.SPEC_TOL_DB), float(margin[worst]),
        None, samples.point(worst), value if math.isfinite(value) else math.inf, limit,
        violations,
    )  # fmt: skip


def _describe(name: str, limit: float, specs: TimeSpecs) -> str:
    step = (
        f"disturbance step {specs.disturbance:g}"
        if name == "steady_state_error"
        else f"reference step {specs.reference:g}"
    )
    return f"{TIME_SPECS[name]} <= {limit:g} ({step})"
