"""The design methods: one registry of designers (:data:`DESIGNERS`).

Every designer is a :class:`~tuner.designers.base.Designer`; the command line's ``--method``
choices, its design flags and printers, the figures of ``tuner design --plot``, the benchmark
harness's methods and the docs' tables are all derived from this one dict, in its order (the
order ``tuner bench`` runs them). Importing it imports no solver: each designer imports its own
(casadi, cvxpy, clarabel) when it designs. Adding a method is one package and one line here
(``docs/methods.md``, "Adding a designer").
"""

from __future__ import annotations

import importlib

from tuner.designers.base import Designer
from tuner.errors import SpecError

#: Every design method's package (each defines ``DESIGNER``), in the order the benchmark runs
#: them: adding a method is its package and one line here.
PACKAGES = {
    "qft": "tuner.designers.qft",
    "hinf": "tuner.designers.hinf",
    "hinf-robust": "tuner.designers.hinf_robust",
}

#: The registry: every design method by name.
DESIGNERS: dict[str, Designer] = {
    name: importlib.import_module(package).DESIGNER for name, package in PACKAGES.items()
}


def designer(name: object, *, key: str = "method") -> Designer:
    """The designer called ``name``, if it can run here.

    Raises
    ------
    SpecError
        For an unknown name, or a designer that cannot run here (saying why).
    """
    if not isinstance(name, str) or name not in DESIGNERS:
        raise SpecError("unknown method", key=key, expected=f"one of {list(DESIGNERS)}", got=name)
    found = DESIGNERS[name]
    why = found.available()
    if why is not None:
        ready = [n for n, d in DESIGNERS.items() if d.available() is None]
        raise SpecError(
            f"method {name!r} is not available: {why}", key=key,
            expected=f"one of the available methods {ready}",
        )  # fmt: skip
    return found


__all__ = ["DESIGNERS", "Designer", "designer"]
