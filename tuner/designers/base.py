"""What every designer shares: statuses, the diagnosis of a failed certificate, the record.

A designer formulates, solves, extracts and certifies; it returns a
:class:`~tuner.spec.design.Design` whose ``status`` is one of :class:`Status` and whose ``info``
holds the certificate, timings and a diagnosis. Infeasible is a status, never an exception;
exceptions are for bad input (:class:`~tuner.errors.SpecError`) and crashes.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from tuner.certificate.verify import Certificate


class Status(enum.StrEnum):
    """How a design run ended."""

    #: The independent certificate passed.
    CERTIFIED = "certified"
    #: No design found that passes the certificate; ``info["diagnosis"]`` says what fails.
    INFEASIBLE = "infeasible"
    #: The solver broke down (not a property of the specs).
    FAILED = "failed"


def diagnosis(certificate: Certificate) -> list[dict[str, Any]]:
    """What a failing certificate says, worst first: which spec, where, and by how much.

    Each entry has ``spec``, ``margin_db`` (negative: missed by that much), ``frequency`` (rad/s)
    and ``parameters`` (the worst plant), or for instability ``spec = "stability (poles)"`` with the
    rightmost pole's real part.
    """
    found = []
    stability = certificate.stability
    if not stability.passed:
        found.append(
            {
                "spec": "closed-loop poles",
                "unstable_samples": stability.unstable_samples,
                "rightmost_real_part": stability.worst_real_part,
                "parameters": stability.parameters,
                "prefilter_stable": stability.prefilter_stable,
            }
        )
    failing = [s for s in certificate.specs if s.passed is False]
    for spec in sorted(failing, key=lambda s: s.margin_db):
        found.append(
            {
                "spec": spec.name,
                "margin_db": spec.margin_db,
                "frequency": spec.frequency,
                "parameters": spec.parameters,
            }
        )
    return found


class Stopwatch:
    """Accumulates wall time per named stage (``timings`` of a record)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._start = time.perf_counter()

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the enclosed block and add it to ``name``."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - start

    def totals(self) -> dict[str, float]:
        """Every stage and the total since construction."""
        return {**self.seconds, "total": time.perf_counter() - self._start}
