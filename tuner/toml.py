"""The one reader of validated tables: problem files, plans, sweep spaces, robots, reproductions.

A :class:`Table` is a view of one TOML table (or any mapping of plain data) that knows where it
lives (the file and the dotted key) and remembers which keys were read: :meth:`Table.finish`
rejects the rest, so a misspelt key is an error, never silently ignored; :meth:`Table.expect`
declares a table's keys up front, so that a misspelt key is reported before anything else. The
error (:class:`~tuner.errors.UnknownKey`) names the key, suggests the nearest valid one and lists
them all. Every getter checks the
type and range of its value and raises :class:`~tuner.errors.SpecError` naming the file, the key,
what was expected and what was found.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

from tuner import files, names, settings
from tuner.errors import SpecError, UnknownKey


def load(path: str | Path, what: str) -> Table:
    """The top table of the TOML file ``path`` (a ``what``, e.g. "plan file", for messages)."""
    return Table(files.read_toml(path, what), str(path), "")


class Table:
    """A validated view of one table at ``path`` (a dotted key) of ``source`` (a file)."""

    def __init__(self, data: object, source: str | None, path: str = "") -> None:
        if not isinstance(data, Mapping):
            raise SpecError(
                "not a table", source=source, key=path or None, expected="a table", got=data
            )
        odd = next((k for k in data if not isinstance(k, str)), None)
        if odd is not None:
            raise SpecError("keys must be strings", source=source, key=path or None, got=odd)
        self.data = data
        self.source = source
        self.path = path
        self.read: set[str] = set()
        self.valid: set[str] = set()

    def key(self, name: str) -> str:
        """The dotted key of ``name`` in this table."""
        return f"{self.path}.{name}" if self.path else name

    def error(
        self, name: str, message: str, expected: str | None = None, got: object = None
    ) -> SpecError:
        """A SpecError located at ``name`` of this table."""
        return SpecError(
            message, source=self.source, key=self.key(name), expected=expected, got=got
        )

    def keys(self) -> list[str]:
        """The table's keys, in order."""
        return list(self.data.keys())

    def __iter__(self) -> Iterator[str]:
        return iter(self.data)

    def has(self, name: str) -> bool:
        """Whether the table holds ``name``."""
        return name in self.data

    def raw(self, name: str, required: bool = False) -> Any:
        """The value at ``name`` as it is (None when absent, or an error when ``required``)."""
        self.read.add(name)
        if self.data.get(name) is None:  # absent, or None from a caller building tables in code
            if required:
                raise self.error(name, "missing key")
            return None
        return self.data[name]

    def table(self, name: str, required: bool = False) -> Table:
        """The sub-table at ``name`` (empty when absent)."""
        value = self.raw(name, required)
        return Table({} if value is None else value, self.source, self.key(name))

    def string(self, name: str, required: bool = False, default: str = "") -> str:
        """A string."""
        value = self.raw(name, required)
        if value is None:
            return default
        if not isinstance(value, str):
            raise self.error(name, "wrong type", expected="a string", got=value)
        return value

    def choice(self, name: str, choices: tuple[str, ...], default: str | None = None) -> str | None:
        """A string that is one of ``choices``."""
        value = self.string(name, default="") or default
        if value is not None and value not in choices:
            raise self.error(name, "unknown value", expected=f"one of {list(choices)}", got=value)
        return value

    def boolean(self, name: str, default: bool = False) -> bool:
        """True or false."""
        value = self.raw(name)
        if value is None:
            return default
        if not isinstance(value, bool):
            raise self.error(name, "wrong type", expected="true or false", got=value)
        return value

    def number(
        self,
        name: str,
        *,
        required: bool = False,
        default: float | None = None,
        positive: bool = False,
    ) -> float | None:
        """A finite number (positive, if asked)."""
        value = self.raw(name, required)
        if value is None:
            return default
        return self.as_number(name, value, positive=positive)

    def as_number(self, name: str, value: object, *, positive: bool = False) -> float:
        """``value`` (found at ``name``) as a finite float; errors located at ``name``."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, "wrong type", "a number", value)
        try:
            number = float(value)
        except OverflowError:  # an int too large for a float
            number = math.inf
        if not math.isfinite(number):
            raise self.error(name, "non-finite number", "a finite number", value)
        if positive and number <= 0:
            raise self.error(name, "wrong value", "a number > 0", value)
        return number

    def numbers(
        self, name: str, count: int | None = None, required: bool = False
    ) -> tuple[float, ...] | None:
        """A list of finite numbers (of length ``count``, if given); None when absent."""
        value = self.raw(name, required)
        if value is None:
            return None
        size = "" if count is None else f"{count} "
        if not isinstance(value, list) or not value or (count is not None and len(value) != count):
            raise self.error(name, "wrong type", expected=f"a list of {size}numbers", got=value)
        return tuple(self.as_number(name, v) for v in value)

    def integer(
        self, name: str, default: int | None = None, minimum: int = 0, limit: str | None = None
    ) -> int | None:
        """An integer ``>= minimum`` and, with ``limit`` (the name of a constant of
        :mod:`tuner.settings`, e.g. ``"MAX_SAMPLES"``), at most that limit."""
        value = self.raw(name)
        if value is None:
            return default
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise self.error(name, "wrong value", expected=f"an integer >= {minimum}", got=value)
        if limit is not None:
            check_limit(value, limit, source=self.source, key=self.key(name))
        return value

    def strings(self, name: str, required: bool = False) -> list[str]:
        """A string or a non-empty list of strings, as a list (empty when absent)."""
        value = self.raw(name, required)
        if value is None:
            return []
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise self.error(name, "wrong type", expected="a list of strings", got=value)
        return value

    def name(self, name: str, what: str, *, stem: str | None = None) -> str:
        """A string that becomes a file or folder name (``what``, e.g. "plan name"), checked by
        :func:`tuner.names.check_name`; required unless the file's ``stem`` stands in for it."""
        value = self.string(name, required=stem is None, default=stem or "")
        if not self.has(name):
            what = f"{what} (the file's name, as it sets no {name!r})"
        return names.check_name(value, what, source=self.source, key=self.key(name))

    def expect(self, valid: Iterable[str]) -> None:
        """Declare every key the table takes, and reject any other now: a misspelt key is
        reported before any value of the table is parsed (a misspelt ``parameters`` would
        otherwise surface as an unknown name in the plant)."""
        self.valid.update(valid)
        self._reject([k for k in self.data if k not in self.valid])

    def finish(self) -> None:
        """Reject every key that no getter read and :meth:`expect` did not declare."""
        self._reject([k for k in self.data if k not in self.read | self.valid])

    def _reject(self, unknown: list[str]) -> None:
        if unknown:
            raise UnknownKey(
                unknown[0], table=self.path, valid=self.read | self.valid, source=self.source
            )


def check_limit(
    value: int, limit: str, *, source: str | None, key: str | None, what: str = ""
) -> None:
    """Refuse ``value`` above ``settings.<limit>`` with a located error naming the limit, e.g.
    ``loops.joint1.evaluate.samples: 20000; at most 10000 (settings.MAX_SAMPLES)``; ``what``
    names the counted thing (``"uncertain parameters"``)."""
    maximum = getattr(settings, limit)
    if value > maximum:
        counted = f"{value} {what}".strip()
        raise SpecError(f"{counted}; at most {maximum} (settings.{limit})", source=source, key=key)


# --- writing TOML --------------------------------------------------------------------------------

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def dumps_key(key: object) -> str:
    """A TOML key: bare where TOML allows it, else a quoted string."""
    text = str(key)
    return text if _BARE_KEY.fullmatch(text) else dumps_value(text)


def dumps_value(value: object) -> str:
    """The TOML text of a value of the kinds TOML holds (boolean, integer, float, including
    ``inf`` and ``nan``; string; array; inline table).

    Strings are written with JSON's escapes, which are TOML's basic-string escapes too (control
    characters as ``\\uXXXX``); a lone surrogate, which no UTF-8 file can hold, becomes U+FFFD.

    Raises
    ------
    SpecError
        For a value of another kind.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        text = json.dumps(value.encode("utf-8", "replace").decode("utf-8"), ensure_ascii=False)
        return text.replace("\x7f", "\\u007f")  # DEL: JSON leaves it, TOML refuses it
    if isinstance(value, list | tuple):
        return "[" + ", ".join(dumps_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        inner = ", ".join(f"{dumps_key(k)} = {dumps_value(v)}" for k, v in value.items())
        return "{ " + inner + " }"
    raise SpecError("a value TOML cannot hold", got=value)
