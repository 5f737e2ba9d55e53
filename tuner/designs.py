"""Designs as plain data: a controller and optional prefilter as transfer-function coefficients.

A design file is JSON with at least ``controller: {num: [...], den: [...]}`` (descending powers of
s), and optionally ``prefilter`` of the same form, ``method``, ``loop``, ``status`` and whatever a
designer records besides (certificate, timings, gains), which is kept in ``info``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tuner import files
from tuner.errors import SpecError
from tuner.lti.tf import TF


@dataclass(frozen=True)
class Design:
    """A design record: what a designer returns and what ``tuner verify`` reads.

    Attributes
    ----------
    controller
        The feedback controller C(s).
    prefilter
        The reference prefilter F(s), if any.
    method, loop, status
        Who made it, for which loop, and how it ended (e.g. ``"given"``, ``"certified"``).
    info
        Everything else the record holds (certificate, timings, gains), as plain JSON data.
    """

    controller: TF
    prefilter: TF | None = None
    method: str = "given"
    loop: str | None = None
    status: str = "given"
    info: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The JSON record."""
        record: dict[str, Any] = {
            "method": self.method,
            "loop": self.loop,
            "status": self.status,
            "controller": self.controller.to_dict(),
            "prefilter": self.prefilter.to_dict() if self.prefilter else None,
        }
        record.update(self.info)
        return record

    @classmethod
    def from_dict(cls, data: object, *, source: str | None = None) -> Design:
        """Read a design record (unknown keys are kept in ``info``)."""
        if not isinstance(data, Mapping):
            raise SpecError("a design file must hold a JSON object", source=source, got=data)
        if "controller" not in data:
            raise SpecError(
                "missing key", source=source, key="controller", expected="{num: [...], den: [...]}"
            )
        controller = TF.from_dict(data["controller"], source=source, key="controller")
        prefilter = data.get("prefilter")
        if prefilter is not None:
            prefilter = TF.from_dict(prefilter, source=source, key="prefilter")
            if not prefilter.proper:
                raise SpecError(
                    "the prefilter is improper",
                    source=source,
                    key="prefilter",
                    got=prefilter.to_dict(),
                )
        strings = {}
        for name, default in (("method", "given"), ("loop", None), ("status", "given")):
            value = data.get(name, default)
            if value is not None and not isinstance(value, str):
                raise SpecError(
                    "not a string", source=source, key=name, expected="a string", got=value
                )
            strings[name] = value
        known = {"controller", "prefilter", "method", "loop", "status"}
        info = {k: v for k, v in data.items() if k not in known}
        return cls(controller, prefilter, info=info, **strings)


def load_design(path: str | Path) -> Design:
    """Read a design file (JSON).

    Raises
    ------
    SpecError
        If the file is missing, is not JSON, or does not hold a valid design.
    """
    path = Path(path)
    text = files.read_text(path, "design file")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SpecError(
            f"not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})", source=str(path)
        ) from None
    except ValueError as exc:  # an integer too long to convert
        raise SpecError(f"not valid JSON ({exc})", source=str(path)) from None
    return Design.from_dict(data, source=str(path))
