"""Names that become path components (problem, loop, plan, sweep and robot names) follow one
rule, :func:`check_name`, checked where they are read; every writer that joins a name to a folder
joins it with :func:`inside`, which refuses a path that leaves the folder.
"""

from __future__ import annotations

import os
import re
import unicodedata
from pathlib import Path

from tuner import settings
from tuner.errors import SpecError

#: What :func:`check_name` accepts, in words (the POSIX portable file-name characters).
NAME_RULE = (
    f"1 to {settings.NAME_MAX_LENGTH} characters of A-Z a-z 0-9 _ - . (a dot only between two "
    "others)"
)
_NAME = re.compile(r"[A-Za-z0-9_-]+(?:\.[A-Za-z0-9_-]+)*")


def check_name(
    name: object, what: str, *, source: str | None = None, key: str | None = None
) -> str:
    """``name`` if it may become a path component (a file or folder name), else an error.

    The rule (:data:`NAME_RULE`): POSIX portable file-name characters only, so no separator, no
    absolute path, no ``..`` and no hidden file; not empty and at most
    :data:`tuner.settings.NAME_MAX_LENGTH` characters; and unchanged by Unicode NFKC
    normalisation (:func:`check_normalised`).

    Parameters
    ----------
    name
        The name (anything but a string is refused too).
    what
        What it names, for the message (e.g. ``"loop name"``).
    source, key
        Where it was found (the file and the dotted key).

    Raises
    ------
    SpecError
        Located at ``source`` and ``key``, saying which part of the rule fails.
    """
    if not isinstance(name, str):
        raise SpecError(f"invalid {what}", source=source, key=key, expected="a string", got=name)
    check_normalised(name, what, source=source, key=key)
    if not name:
        problem = "empty"
    elif len(name) > settings.NAME_MAX_LENGTH:
        problem = f"{len(name)} characters long"
    elif _NAME.fullmatch(name) is None:
        problem = "not a safe file name"
    else:
        return name
    raise SpecError(
        f"invalid {what} ({problem}: it becomes a file or folder name)", source=source,
        key=key, expected=NAME_RULE, got=name,
    )  # fmt: skip


def check_normalised(
    name: str, what: str, *, source: str | None = None, key: str | None = None
) -> str:
    """``name`` if Unicode NFKC normalisation leaves it as it is, else an error naming the
    normalised form: Python normalises identifiers so (a full-width ``ｋ`` in an expression is
    ``k``), and two names that look alike must not name two things.

    Raises
    ------
    SpecError
        Located at ``source`` and ``key``.
    """
    normalised = unicodedata.normalize("NFKC", name)
    if normalised != name:
        raise SpecError(
            f"invalid {what}: Unicode normalisation (NFKC) changes it to {normalised!r}",
            source=source, key=key, expected=f"{normalised!r} as written", got=name,
        )  # fmt: skip
    return name


def inside(folder: str | Path, *parts: str) -> Path:
    """The path ``folder/parts...``, checked to lie below ``folder`` once both are resolved
    (the second line of defence behind :func:`check_name`: a name joined to a folder never
    writes outside it, whatever it holds).

    Raises
    ------
    SpecError
        If the joined path is ``folder`` itself or lies outside it.
    """
    joined = Path(folder).joinpath(*parts)
    base = Path(folder).resolve()
    # The last component is not followed: a file written there replaces a link, not its target.
    target = Path(os.path.normpath(base.joinpath(*parts)))
    target = target.parent.resolve() / target.name
    if base not in target.parents:
        raise SpecError(
            "a name would write outside its output folder", source=str(folder),
            expected=f"a path inside {str(folder)!r}", got=str(joined),
        )  # fmt: skip
    return joined
