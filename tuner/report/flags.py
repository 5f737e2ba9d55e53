"""Warnings a reader should see beside a design's numbers: an improper controller, an effort
no actuator delivers.

A design may be certified and still be undeployable: an ideal PID (improper) passes a reference
step's derivative to the actuator, and a least-gain QFT design without a prefilter to slow the
step can ask for 2e4 units where the paper's design asks for 19. The flags say so in tables and
printouts. An effort is *implausible* above (by more than the certificate's tolerance,
``settings.SPEC_TOL_DB``) ``settings.EFFORT_LIMIT_FACTOR`` times the loop's own
``[time] peak_effort`` (scaled to a unit step) where it states one, else above
``settings.EFFORT_PLAUSIBLE_PER_UNIT_STEP`` for a unit reference step.
"""

from __future__ import annotations

import math

from tuner import settings
from tuner.lti.tf import TF
from tuner.spec.problem import Loop

#: The flags, by name, and what each means (the docs' list).
FLAGS = {
    "improper": "C has more zeros than poles: noise or a step reaching it unfiltered gives "
    "an unbounded u",
    "implausible effort": "the peak |u| of a unit reference step is above the loop's [time] "
    "peak_effort, else above settings.EFFORT_PLAUSIBLE_PER_UNIT_STEP",
}


def effort_threshold(loop: Loop) -> float:
    """The largest plausible peak effort of a unit reference step on ``loop``."""
    limit = loop.time.peak_effort
    if limit is None:
        return settings.EFFORT_PLAUSIBLE_PER_UNIT_STEP
    return settings.EFFORT_LIMIT_FACTOR * limit / loop.time.reference


def flags_of(loop: Loop, controller: TF, peak_effort: float | None) -> list[str]:
    """The flags of a controller whose worst unit-step peak effort is ``peak_effort`` (None:
    not measured; NaN: no stable sample to measure it on)."""
    found = []
    if len(controller.num) > len(controller.den):
        found.append("improper")
    measured = peak_effort is not None and not math.isnan(peak_effort)
    # Within the certificate's tolerance of the threshold is at it (a design on its limit).
    tolerance = 10.0 ** (settings.SPEC_TOL_DB / 20.0)
    if measured and peak_effort > effort_threshold(loop) * tolerance:
        found.append("implausible effort")
    return found


def flags_line(loop: Loop, found: list[str]) -> list[str]:
    """The printout's line of flags (none when there are none)."""
    said = {
        "improper": "improper (C has more zeros than poles)",
        "implausible effort": "implausible effort (peak |u| of a unit reference step above "
        f"{effort_threshold(loop):g})",
    }
    return [f"  flags: {'; '.join(said[name] for name in found)}"] if found else []
