"""The QFT designer beyond one structure's multi-start: escalation, continuation, closest miss.

**Escalation.** Where a structure cannot meet the specs, a richer one may: the ladder is
``gain``, ``pid``, ``pid-filter``, then lead-lags of ``n`` zeros and ``n`` poles for ``n = 1 ..
options.max_order`` (with an integrator unless the plant has a pole or a zero at the origin,
or as the given lead-lag has it). The first rung is the structure resolved for the loop (the
options', the loop's ``[qft]``, else ``pid``); the rungs above it follow, those below it are
never tried. With
``options.escalate`` the ladder is climbed until a rung is certified; it is by default where no
structure was given, so a structure the user names is the structure designed.

**Continuation.** Where no rung's direct design is certified (direct designs are cheap, a
continuation several times dearer: under a budget, a richer structure's direct design comes
first), the rungs are taken again in turn and each one's specs are relaxed (every
magnitude bound raised and the tracking band widened by ``continuation.start_db``), and tightened
in ``continuation.steps`` geometric steps to the stated ones, each design warm-started from the
one before: a path into a feasible region that the multi-start from scratch does not find.

**Closest miss.** The record is the first certified rung's; where none is, the design that
misses by the least over every rung and every continuation's last step (the stated specs), so
its diagnosis names the spec, frequency and plant that bind, and by how much, for the best
found, not for the last attempt. ``details["ladder"]`` lists what was tried.

**Near miss.** A design that misses every spec by less than ``settings.NEAR_MISS_DB`` is still
a miss (infeasible, and said to be a near miss); before it is returned, the rung designs once
more from it with the design margin raised past the miss.

**Budget.** Nothing new starts once ``options.budget`` seconds are spent (``deadline``); the
best design so far is returned, with ``details["budget_exhausted"]``. With ``options.fair_share``
each rung's direct design starts nothing new once it has spent an equal share of what is left
(the time left over the rungs not yet tried): a slow rung that cannot meet the specs (the PID
rungs of Åström-Hägglund's oscillatory P9, about 20 s each) does not starve the richer ones; what
a rung leaves over goes to the rungs after it and to the continuation.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

from tuner import settings
from tuner.designers.base import Designer
from tuner.designers.exchange import scaled
from tuner.designers.qft.nlp import Unstabilisable
from tuner.designers.qft.options import QFTOptions
from tuner.designers.qft.search import expired
from tuner.designers.qft.structures import controller_parametrisation
from tuner.designs import Design, Status
from tuner.report.texts import plant_text
from tuner.spec.problem import Loop
from tuner.spec.specs import ControllerStructure, MagnitudeSpec, TrackingSpec

#: ``attempt(loop, options, seed, deadline)``: the design of ``loop`` with the structure of
#: ``options`` (every prefilter structure tried), warm-started from ``seed`` (a design of that
#: structure), starting nothing new after ``deadline`` (``time.monotonic()``; None: never).
Attempt = Callable[[Loop, QFTOptions, Design | None, float | None], Design]


def rungs(loop: Loop, options: QFTOptions) -> list[ControllerStructure]:
    """The structures to try, in order: the resolved one, then (with ``options.escalate``) the
    ladder's rungs above it that take every gain ``options.limits`` names."""
    first = options.controller
    if not options.escalate:
        return [first]
    integrator = first.integrator if first.kind == "lead-lag" else _needs_integrator(loop)
    ladder = [ControllerStructure("gain"), ControllerStructure("pid"),
              ControllerStructure("pid-filter", filter=first.filter)]  # fmt: skip
    ladder += [
        ControllerStructure("lead-lag", zeros=n, poles=n, integrator=integrator)
        for n in range(1, options.max_order + 1)
    ]
    above = [r for r in ladder if _rank(r) > _rank(first)]
    value_range = options.search.value_range
    usable = [
        r for r in above
        if all(n in controller_parametrisation(r, value_range).names for n in options.limits)
    ]  # fmt: skip
    return [first, *usable]


def _rank(structure: ControllerStructure) -> tuple[int, int]:
    """Where a structure stands on the ladder (a lead-lag by its order)."""
    order = ("gain", "pid", "pid-filter", "lead-lag")
    return order.index(structure.kind), structure.poles if structure.kind == "lead-lag" else 0


def _needs_integrator(loop: Loop) -> bool:
    """Whether the ladder's lead-lags carry an integrator: unless the nominal plant has a pole
    at the origin (it integrates already) or a zero there (a rate gyro's ``s``, a pendulum's
    ``s^2``: the integrator would cancel it, a closed-loop pole at 0 for every gain)."""
    nominal = loop.plant.evaluate(loop.plant.nominal_sample())
    return bool(nominal.den[0][-1] != 0.0 and nominal.num[0][-1] != 0.0)


def climbed(
    designer: Designer, loop: Loop, options: QFTOptions, deadline: float | None,
    attempt: Attempt,
) -> Design:  # fmt: skip
    """The design of ``loop`` over the ladder (module docstring): the direct designs of the
    rungs in turn, then the continuations of those not certified, until one is; else the
    closest miss; ``details["ladder"]`` when more than a direct design was run."""
    start = time.perf_counter()
    tried: list[dict[str, Any]] = []
    records: list[Design] = []
    structures = rungs(loop, options)
    for k, structure in enumerate(structures):
        if tried and expired(deadline):
            break
        chosen = options.replace(controller=structure)
        share = _share(deadline, len(structures) - k) if options.fair_share else deadline
        record = _attempted(designer, loop, chosen, None, attempt, share)
        record, log = _near_miss_retried(designer, loop, chosen, deadline, attempt, record)
        tried.append(_entry(structure, record, log))
        records.append(record)
        if record.certified:
            return _summarised(record, tried, deadline, time.perf_counter() - start)
    best = max(records, key=_closeness)
    for k, direct in enumerate(records):
        if options.continuation.steps == 0 or expired(deadline) or _refused(direct):
            continue
        structure = structures[k]
        record, log = _continued_rung(designer, loop, options.replace(controller=structure),
                                      deadline, attempt, direct)  # fmt: skip
        tried[k] = _entry(structure, record, tried[k].get("continuation", []) + log)
        best = record if closer(record, best) else best
        if record.certified:
            break
    return _summarised(best, tried, deadline, time.perf_counter() - start)


def _share(deadline: float | None, rungs_left: int) -> float | None:
    """The deadline of a rung's direct design: an equal share of the time left over the
    ``rungs_left`` rungs not yet tried (None without a budget)."""
    if deadline is None:
        return None
    now = time.monotonic()
    return now + max(deadline - now, 0.0) / rungs_left


def _entry(structure: ControllerStructure, record: Design, log: list) -> dict[str, Any]:
    """The ladder's log entry of a rung."""
    entry = {"structure": structure.describe(), "status": str(record.status),
             "worst_margin_db": _least_margin(record),
             "seconds": record.timings.get("total")}  # fmt: skip
    return {**entry, **({"continuation": log} if log else {})}


def _continued_rung(
    designer: Designer, loop: Loop, options: QFTOptions, deadline: float | None,
    attempt: Attempt, direct: Design,
) -> tuple[Design, list[dict[str, Any]]]:  # fmt: skip
    """A rung whose direct design was not certified: its continuation, the closer of the two
    (its near miss retried), and the log of the continuation's steps and retries."""
    continued, log = _continued(designer, loop, options, deadline, attempt)
    record = direct
    if continued is not None and closer(continued, direct):
        record, retry_log = _near_miss_retried(
            designer, loop, options, deadline, attempt, continued
        )
        log += retry_log
    return record, log


def _near_miss_retried(
    designer: Designer, loop: Loop, options: QFTOptions, deadline: float | None,
    attempt: Attempt, record: Design,
) -> tuple[Design, list[dict[str, Any]]]:  # fmt: skip
    """``record``, or where it is a near miss (every spec missed by less than
    ``settings.NEAR_MISS_DB``: a peak between design frequencies, typically), the design again
    from it with the design margin raised past the miss (twice the margin plus the miss), if
    that is closer; and the retry's log entry."""
    miss = -worst_margin(record)
    if not 0 < miss < settings.NEAR_MISS_DB or expired(deadline):
        return record, []
    margin = 2 * (options.exchange.margin_db + miss)
    tighter = options.replace(exchange={**options.exchange.to_dict(), "margin_db": margin})
    retry = _attempted(designer, loop, tighter, record, attempt, deadline)
    entry = {"design_margin_db": margin, "status": str(retry.status),
             "seconds": retry.timings.get("total")}  # fmt: skip
    return (retry if closer(retry, record) else record), [entry]


def _attempted(
    designer: Designer, loop: Loop, options: QFTOptions, seed: Design | None, attempt: Attempt,
    deadline: float | None,
) -> Design:  # fmt: skip
    """``attempt`` (nothing new after ``deadline``), or the refusal of a structure that cannot
    stabilise the plant."""
    try:
        return attempt(loop, options, seed, deadline)
    except Unstabilisable as exc:
        reason = (f"the {options.controller.describe()} structure cannot stabilise the plant "
                  f"{plant_text(exc.parameters)}: {exc}")  # fmt: skip
        return designer.refusal(loop, options, Status.INFEASIBLE, reason, stage="Routh-Hurwitz")


def _refused(record: Design) -> bool:
    return any("reason" in item for item in record.diagnosis)


def _continued(
    designer: Designer, loop: Loop, options: QFTOptions, deadline: float | None,
    attempt: Attempt,
) -> tuple[Design | None, list[dict[str, Any]]]:  # fmt: skip
    """The continuation's design of the stated specs (None if the budget ran out before it)
    and its steps: relaxed by ``start_db``, less at every step, each warm-started from the
    design before."""
    steps, start_db = options.continuation.steps, options.continuation.start_db
    levels = [start_db * (steps - j) / steps for j in range(steps)] + [0.0]
    seed, log, record = None, [], None
    for relaxation in levels:
        if expired(deadline):
            return None, log
        record = _attempted(designer, relaxed(loop, relaxation), options, seed, attempt, deadline)
        log.append({"relaxed_db": relaxation, "status": str(record.status),
                    "seconds": record.timings.get("total")})  # fmt: skip
        # Continue from the last design certified on its relaxed specs; until there is one,
        # from the latest design.
        if not _refused(record) and (record.certified or seed is None or not seed.certified):
            seed = record
    return record, log


def relaxed(loop: Loop, db: float) -> Loop:
    """``loop`` with every magnitude bound raised by ``db`` and its tracking band widened by
    ``db`` either side (the loop itself for 0)."""
    if db == 0:
        return loop
    factor = 10 ** (db / 20)
    qft = loop.qft
    magnitudes = tuple(
        MagnitudeSpec(m.kind, scaled(m.bound, factor), m.band) for m in qft.magnitudes
    )
    tracking = qft.tracking
    if tracking is not None:
        tracking = TrackingSpec(
            scaled(tracking.lower, 1 / factor), scaled(tracking.upper, factor), tracking.band
        )
    return dataclasses.replace(
        loop, qft=dataclasses.replace(qft, magnitudes=magnitudes, tracking=tracking)
    )


def worst_margin(record: Design) -> float:
    """How far a record is from certified: inf if certified, else its least spec margin (dB);
    -inf for an unstable loop or a refusal (no margin to speak of)."""
    if record.certified:
        return math.inf
    margins = [item.get("margin_db") for item in record.diagnosis]
    if any(not isinstance(m, (int, float)) for m in margins):
        return -math.inf
    return min(margins, default=-math.inf)


def closer(a: Design, b: Design) -> bool:
    """Whether ``a`` is nearer certified than ``b``: the larger worst margin; between designs
    without one, an unstable loop with its rightmost pole further left beats one with it
    further right, and any controller beats a refusal (none shaped)."""
    return _closeness(a) > _closeness(b)


def _closeness(record: Design) -> tuple[float, float]:
    margin = worst_margin(record)
    if math.isfinite(margin) or margin > 0:
        return margin, 0.0
    if _refused(record):
        return -math.inf, -math.inf
    poles = [i.get("rightmost_real_part") for i in record.diagnosis if "rightmost_real_part" in i]
    rightmost = max((p for p in poles if isinstance(p, (int, float))), default=math.inf)
    return -math.inf, -rightmost


def _least_margin(record: Design) -> float | None:
    """A record's least spec margin (dB): its certificate's (met or missed), None where it has
    none (an unstable loop, a refusal)."""
    if record.certified:
        margins = [s["margin_db"] for s in (record.certificate or {}).get("specs", [])]
        return min((m for m in margins if isinstance(m, (int, float))), default=None)
    margin = worst_margin(record)
    return margin if math.isfinite(margin) else None


def _summarised(
    best: Design, tried: list[dict[str, Any]], deadline: float | None, seconds: float
) -> Design:
    """``best`` with what the ladder tried (when it tried more than one direct design) and
    whether the budget ran out; its total time is the whole ladder's."""
    details = dict(best.details)
    if len(tried) > 1 or "continuation" in tried[0]:
        details["ladder"] = tried
    if expired(deadline) and not best.certified:
        details["budget_exhausted"] = True
    if details == best.details:
        return best
    timings = {**best.timings, "total": seconds}
    return dataclasses.replace(best, details=details, timings=timings)
