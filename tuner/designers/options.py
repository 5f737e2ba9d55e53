"""Typed designer options, built from plain data and written back as plain data.

Every designer's tunables are the fields of one frozen dataclass deriving from :class:`Options`:
each field has a type annotation, a default and (in its metadata) a ``help`` text. From plain data
(a problem file's table, a batch plan's grid values, JSON, keyword arguments) an Options is built
by :meth:`Options.from_dict`, which rejects an unknown name or a value of the wrong type with a
located :class:`~tuner.errors.SpecError` (``options.starts: wrong type; expected an integer, got
'x'``); :meth:`Options.to_dict` gives the plain data back, so an Options round-trips through JSON
and is recorded in every design. A field whose type is itself an Options holds a group of
tunables (``options.exchange.margin_db``); a field whose values are not plain data names its
``parse`` (plain data -> value) and ``dump`` (value -> plain data) in its metadata.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, Literal, Self

from tuner.errors import SpecError, nearest
from tuner.toml import check_limit


def option(default: Any = dataclasses.MISSING, *, help: str, **metadata: Any) -> Any:
    """A field of an Options: its default and its help text (optional: ``parse`` and ``dump``
    for values that are not plain data, ``kind`` for the docs' word for their type).

    A mutable default (a dict of solver options) is copied for every instance.
    """
    extra = {"help": help, **metadata}
    if isinstance(default, (dict, list)):
        return dataclasses.field(default_factory=lambda: _copy(default), metadata=extra)
    if isinstance(default, Options):
        return dataclasses.field(default_factory=lambda: default, metadata=extra)
    return dataclasses.field(default=default, metadata=extra)


def _copy(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copy(v) for v in value]
    return value


@dataclasses.dataclass(frozen=True)
class Options:
    """Base of every designer's options (a frozen dataclass of typed, documented fields)."""

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any] | Options | None = None, *, source: str | None = None,
        key: str = "options",
    ) -> Self:  # fmt: skip
        """Options from plain data; absent names take their defaults.

        Raises
        ------
        SpecError
            For an unknown name or a wrong value, located at ``key.NAME`` of ``source``.
        """
        if isinstance(data, cls):
            return data
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise SpecError("not a table", source=source, key=key, expected="a table", got=data)
        known = [f.name for f in dataclasses.fields(cls)]
        unknown = [name for name in data if name not in known]
        if unknown:
            near = nearest(unknown[0], known)
            hint = f"; did you mean {near!r}?" if near else ""
            raise SpecError(
                f"unknown option {unknown[0]!r}", source=source, key=f"{key}.{unknown[0]}",
                expected=f"one of {known}{hint}",
            )  # fmt: skip
        hints = typing.get_type_hints(cls)
        values = {
            f.name: _coerce(data[f.name], hints[f.name], f, source, f"{key}.{f.name}")
            for f in dataclasses.fields(cls)
            if f.name in data
        }
        try:
            return cls(**values)
        except SpecError as exc:
            where = f"{key}.{exc.key}" if exc.key else key
            raise SpecError(
                exc.detail, source=source, key=where, expected=exc.expected, got=exc.got
            ) from None

    def to_dict(self) -> dict[str, Any]:
        """The options as plain JSON data (what :meth:`from_dict` reads back)."""
        return {f.name: _dump(getattr(self, f.name), f) for f in dataclasses.fields(self)}

    def replace(self, **changes: Any) -> Self:
        """A copy with some options changed (checked as :meth:`from_dict` checks them)."""
        return type(self).from_dict({**self.to_dict(), **changes})

    @classmethod
    def describe(cls, prefix: str = "") -> list[tuple[str, str, str, str]]:
        """Every option as (dotted name, type, default, help), groups expanded: the docs table."""
        rows = []
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            hint = hints[f.name]
            default = _default(f)
            if isinstance(hint, type) and issubclass(hint, Options):
                rows += hint.describe(f"{prefix}{f.name}.")
                continue
            text = (
                json.dumps(_dump(default, f)) if default is not dataclasses.MISSING else "required"
            )
            kind = f.metadata.get("kind") or type_text(hint)
            rows.append((prefix + f.name, kind, text, f.metadata.get("help", "")))
        return rows


def require(condition: bool, rule: str, name: str, got: Any) -> None:
    """SpecError at option ``name`` unless ``condition``: "`rule` must hold, but got ..."."""
    if not condition:
        raise SpecError(f"`{rule}` must hold", key=name, got=got)


def unknown_structure(kind: str, method: str, supported: tuple[str, ...]) -> SpecError:
    """The error of a controller structure that ``method`` does not shape."""
    return SpecError(
        f"method {method!r} does not shape a {kind!r} controller",
        key="controller",
        expected=f"one of {list(supported)}",
        got=kind,
    )


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def _dump(value: Any, f: dataclasses.Field | None = None) -> Any:
    dump = f.metadata.get("dump") if f is not None else None
    if dump is not None and value is not None:
        return dump(value)
    if isinstance(value, Options):
        return value.to_dict()
    if isinstance(value, (tuple, list)):
        return [_dump(v) for v in value]
    if isinstance(value, Mapping):
        return {k: _dump(v) for k, v in value.items()}
    return value


def _coerce(value: Any, hint: Any, f: dataclasses.Field, source: str | None, key: str) -> Any:
    """``value`` as the field's type, by its ``parse`` if it has one."""
    parse: Callable[[Any], Any] | None = f.metadata.get("parse")
    if parse is not None:
        if value is None and _optional(hint):
            return None
        try:
            return parse(value)
        except SpecError as exc:
            raise SpecError(
                exc.detail, source=source, key=key, expected=exc.expected, got=exc.got
            ) from None
    return _as(value, hint, source, key)


def _optional(hint: Any) -> bool:
    return type(None) in typing.get_args(hint)


def _as(value: Any, hint: Any, source: str | None, key: str) -> Any:
    """``value`` checked against (and converted to) the type ``hint``."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        return _union(value, args, hint, source, key)
    if isinstance(hint, type) and issubclass(hint, Options):
        return hint.from_dict(value, source=source, key=key)
    ok, converted = _scalar(value, hint, origin, args, source, key)
    if not ok:
        raise _mismatch(value, hint, source, key)
    # Every integer option but a seed counts work (starts, rounds, points, iterations, order).
    if hint is int and not key.endswith("seed"):
        check_limit(converted, "MAX_OPTION_COUNT", source=source, key=key)
    return converted


def _mismatch(value: Any, hint: Any, source: str | None, key: str) -> SpecError:
    """The error of a value that is not a ``hint``: an unknown choice, or a wrong type."""
    choices = typing.get_origin(hint) is Literal or any(
        typing.get_origin(a) is Literal for a in typing.get_args(hint)
    )
    message = "unknown value" if choices else "wrong type"
    return SpecError(message, source=source, key=key, expected=type_text(hint), got=value)


def _union(value: Any, args: tuple, hint: Any, source: str | None, key: str) -> Any:
    if value is None and type(None) in args:
        return None
    for arg in (a for a in args if a is not type(None)):
        try:
            return _as(value, arg, source, key)
        except SpecError:
            continue
    raise _mismatch(value, hint, source, key)


def _scalar(value: Any, hint: Any, origin: Any, args: tuple, source, key) -> tuple[bool, Any]:
    """(whether ``value`` is a ``hint``, its converted value) for the non-union types."""
    if origin is Literal:
        return value in args, value
    if hint is bool:
        return isinstance(value, bool), value
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool), value
    if hint is float:
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        return number and math.isfinite(value), float(value) if number else value
    if hint is str:
        return isinstance(value, str), value
    if origin is tuple:
        return _sequence(value, args, source, key)
    if origin in (dict, Mapping) or hint in (dict, Mapping):
        if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
            return False, value
        inner = args[1] if args else Any
        return True, {k: _as(v, inner, source, f"{key}.{k}") for k, v in value.items()}
    if isinstance(hint, type):
        return isinstance(value, hint), value
    return False, value


def _sequence(value: Any, args: tuple, source, key) -> tuple[bool, Any]:
    if not isinstance(value, (list, tuple)):
        return False, value
    if len(args) == 2 and args[1] is Ellipsis:
        kinds = [args[0]] * len(value)
    elif len(args) != len(value):
        return False, value
    else:
        kinds = list(args)
    return True, tuple(
        _as(v, kind, source, f"{key}[{i}]")
        for i, (v, kind) in enumerate(zip(value, kinds, strict=True))
    )


def type_text(hint: Any) -> str:
    """A type annotation in words, for messages and the docs (``an integer``, ``a list of
    numbers``)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(type_text(a) for a in args if a is not type(None)) + (
            " or null" if type(None) in args else ""
        )
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_plural(args[0])}"
        return f"a list of {len(args)} {_plural(args[0])}" if len(set(args)) == 1 else "a list"
    if origin in (dict, Mapping) or hint in (dict, Mapping):
        return "a table"
    words = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}
    if hint in words:
        return words[hint]
    if isinstance(hint, type) and issubclass(hint, Options):
        return "a table of options"
    return getattr(hint, "__name__", str(hint))


def _plural(hint: Any) -> str:
    words = {int: "integers", float: "numbers", str: "strings", bool: "booleans"}
    if hint in words:
        return words[hint]
    if typing.get_origin(hint) in (dict, Mapping) or hint in (dict, Mapping):
        return "tables"
    return type_text(hint)


@dataclasses.dataclass(frozen=True)
class TimeOptions(Options):
    """How a designer meets a loop's time-domain specs (``[time]``) by exchange: it designs for
    frequency-domain proxies of them (each designer names its own, ``docs/methods.md``), has the
    certificate judge the step responses, and tightens the proxy of every failing spec by the
    ratio it missed by, times ``safety``, until the certificate passes or ``rounds`` are run."""

    rounds: int = option(4, help="designs at most (the first, and the tightened ones after it)")
    safety: float = option(
        0.9, help="a failing spec's proxy is tightened by limit/value times this (< 1: a margin)"
    )
    improper_factor: float = option(
        0.1, help="the tightening where the value is infinite (an improper effort) or undefined"
    )
    integral_gain: float = option(
        1e-3, help="least integral gain of a PID when a steady-state-error spec needs integral "
        "action (an integrating structure otherwise gets its integrator)",
    )  # fmt: skip

    def __post_init__(self) -> None:
        require(self.rounds >= 1, "rounds >= 1", "rounds", self.rounds)
        for name in ("safety", "improper_factor"):
            value = getattr(self, name)
            require(0 < value <= 1, f"0 < {name} <= 1", name, value)
        require(self.integral_gain > 0, "integral_gain > 0", "integral_gain", self.integral_gain)
