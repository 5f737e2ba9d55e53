"""A loop's step-response specs as a QFT tracking band: the tracking models of QFT practice.

Where a loop limits the settling time (and perhaps the overshoot) of its reference step but
sets no tracking band, the QFT designer designs for a band ``|T_L| <= |F T| <= |T_U|`` derived
from those figures of merit, the classic translation of time-domain specs into tracking
models (Horowitz 1963; Houpis, Rasmussen and Garcia-Sanz, *Quantitative Feedback Theory:
Fundamentals and Applications*, 2006), and the certificate judges the step responses
themselves:

- ``T_L = 1/(tau s + 1)^2``, the slowest response admitted: a double real pole whose step
  enters the settling band ``beta`` at the settling time, ``tau = T_s / x`` with
  ``(1 + x) exp(-x) = beta`` (x = 5.83 for 2 %);
- ``T_U = w_n^2/(s^2 + 2 zeta w_n s + w_n^2)``, the fastest: ``zeta`` the damping whose step
  overshoots by the limit ``M`` (``zeta = -ln M / sqrt(pi^2 + ln^2 M)``), ``w_n`` =
  ``options.speed_ratio / tau``;
- the band up to ``w_n``, where ``|T_U| / |T_L|`` has opened to about ``speed_ratio^2``.

The time exchange (:func:`~tuner.designers.exchange.time_exchange`) tightens the model where
the certificate finds a step failing: the overshoot ``M`` and the settling time ``T_s`` are
multiplied by their factors.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

from scipy.optimize import brentq

from tuner.designers.qft.options import TrackingModelOptions
from tuner.designs import Design
from tuner.spec import expr
from tuner.spec.problem import Loop
from tuner.spec.specs import Band, TrackingSpec

#: The time specs the tracking model stands for.
PROXIED = ("overshoot", "settling_time")


def applies(loop: Loop) -> bool:
    """Whether ``loop`` is designed for a tracking model: a settling time and no tracking band
    of its own (a band given is the designer's to meet, the time specs are judged)."""
    return loop.qft.tracking is None and loop.time.settling_time is not None


def modelled(
    loop: Loop, time_loop: Loop, options: TrackingModelOptions, factors: Mapping[str, float]
) -> Loop:
    """``loop`` with the tracking band of ``time_loop``'s step specs (module docstring),
    tightened by ``factors``; ``loop`` itself where the model does not apply."""
    if not applies(time_loop):
        return loop
    specs = time_loop.time
    settling = specs.settling_time * factors.get("settling_time", 1.0)
    overshoot = specs.overshoot if specs.overshoot is not None else options.overshoot
    overshoot *= factors.get("overshoot", 1.0)
    tau = settling / double_pole_settling(time_loop.evaluate.settling_band)
    wn = options.speed_ratio / tau
    zeta = damping(overshoot)
    lower = expr.parse(f"1/({tau!r}*s + 1)^2")
    upper = expr.parse(f"{wn * wn!r}/(s^2 + {2 * zeta * wn!r}*s + {wn * wn!r})")
    tracking = TrackingSpec(lower, upper, Band(0.0, wn))
    return dataclasses.replace(loop, qft=dataclasses.replace(loop.qft, tracking=tracking))


def noted(record: Design, loop: Loop) -> Design:
    """``record`` with the tracking model ``loop`` was designed for, ``details["tracking_model"]``
    (its lower and upper models and band edge)."""
    band = loop.qft.tracking
    model = {"lower": band.lower.text, "upper": band.upper.text, "up_to": band.band.high}
    return dataclasses.replace(record, details={**record.details, "tracking_model": model})


def damping(overshoot: float) -> float:
    """The damping ratio of a second-order step that overshoots by ``overshoot`` percent (1 for
    none)."""
    m = overshoot / 100.0
    if m <= 0.0:
        return 1.0
    if m >= 1.0:
        return 0.0
    return -math.log(m) / math.hypot(math.pi, math.log(m))


def double_pole_settling(band: float) -> float:
    """``x`` with ``(1 + x) exp(-x) = band``: the settling time of ``1/(tau s + 1)^2`` in units
    of ``tau`` (its step is ``1 - (1 + t/tau) exp(-t/tau)``, falling monotonically)."""
    return brentq(lambda x: (1.0 + x) * math.exp(-x) - band, 0.0, 1e3)
