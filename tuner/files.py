"""Safe file output: a result file is either complete or absent, never half-written; an output
folder is replaced as a whole or not at all; every output location is checked before anything
runs; files and folders get the modes the umask asks for, as ``open`` and ``mkdir`` give them.

Names that become path components follow one rule (:mod:`tuner.names`). The temporaries of a
write (``.NAME.TAG.XXXXXXXX.tmp`` files, ``.NAME.TAG.XXXXXXXX.new`` and ``.old`` folders; TAG
names the writing host and process) that a killed process leaves behind are removed by the next
write of the same target (:func:`remove_orphans`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import re
import shutil
import socket
import tempfile
import time
import tomllib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from tuner import settings
from tuner.errors import SpecError


def read_text(path: str | Path, what: str) -> str:
    """The UTF-8 text of the file ``path`` (a ``what``, e.g. "problem file", for the message).

    Raises
    ------
    SpecError
        Naming the file, if it cannot be read or is not UTF-8 text.
    """
    try:
        return Path(path).read_bytes().decode("utf-8")
    except OSError as exc:
        raise SpecError(f"cannot read {what} ({exc.strerror})", source=str(path)) from None
    except UnicodeDecodeError:
        raise SpecError("not UTF-8 text", source=str(path)) from None


#: What a parser raises on a file nested too deep or too big to hold: bad input, not a crash,
#: when the file is the user's (the readers turn it into a SpecError naming the file).
UNPARSABLE = (RecursionError, MemoryError, OverflowError)


def unparsable(path: str | Path, kind: str, exc: BaseException) -> SpecError:
    """The error of a ``kind`` ("TOML", "JSON") file that :data:`UNPARSABLE` stopped (the
    parsers recurse into nested arrays and tables: a recursion error is a file nested too deep)."""
    if isinstance(exc, RecursionError):
        return _too_deep(path, None)
    return SpecError(
        f"{kind} too deeply nested or too large to parse ({type(exc).__name__})",
        source=str(path),
    )


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The parsed TOML file ``path`` (see :func:`read_text`), within :func:`check_limits`.

    Raises
    ------
    SpecError
        Naming the file, if it is not TOML, or is nested too deep or holds too large an integer.
    """
    text = read_text(path, what)
    try:
        data = tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer too long to convert
        raise SpecError(f"not valid TOML ({exc})", source=str(path)) from None
    except UNPARSABLE as exc:  # nested too deep, or too large to parse
        raise unparsable(path, "TOML", exc) from None
    check_limits(data, source=str(path))
    return data


def read_json(path: str | Path, what: str) -> Any:
    """The parsed JSON file ``path`` (see :func:`read_text`), within :func:`check_limits`.

    Raises
    ------
    SpecError
        Naming the file, if it is not JSON, or is nested too deep or holds too large an integer.
    """
    text = read_text(path, what)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SpecError(
            f"not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})", source=str(path)
        ) from None
    except ValueError as exc:  # an integer too long to convert
        raise SpecError(f"not valid JSON ({exc})", source=str(path)) from None
    except UNPARSABLE as exc:  # nested too deep, or too large to parse
        raise unparsable(path, "JSON", exc) from None
    check_limits(data, source=str(path))
    return data


def check_limits(data: Any, *, source: str | None) -> None:
    """Refuse parsed data nested deeper than ``settings.MAX_NESTING`` or holding an integer
    beyond ``settings.MAX_INTEGER``, naming the key; walks with a stack, never recursing.

    Raises
    ------
    SpecError
        Located at the first offending key.
    """
    stack: list[tuple[Any, str, int]] = [(data, "", 0)]
    while stack:
        value, key, depth = stack.pop()
        if isinstance(value, (dict, list)):
            if depth >= settings.MAX_NESTING:
                raise _too_deep(source, key or None)
            items = value.items() if isinstance(value, dict) else enumerate(value)
            for name, item in items:
                inner = f"{key}[{name}]" if isinstance(value, list) else _dotted(key, str(name))
                stack.append((item, inner, depth + 1))
        elif _too_large(value):
            digits = len(str(abs(value)))  # tomllib and json refuse more than 4300 digits
            raise SpecError(
                "integer too large", source=source, key=key or None,
                expected=f"|n| <= {settings.MAX_INTEGER} (settings.MAX_INTEGER)",
                got=f"an integer of {digits} digits",
            )  # fmt: skip


def _too_large(value: Any) -> bool:
    return (
        isinstance(value, int) and not isinstance(value, bool) and abs(value) > settings.MAX_INTEGER
    )


def _dotted(key: str, name: str) -> str:
    return f"{key}.{name}" if key else name


def _too_deep(source: str | Path | None, key: str | None) -> SpecError:
    return SpecError(
        f"nested deeper than {settings.MAX_NESTING} levels (settings.MAX_NESTING)",
        source=None if source is None else str(source), key=key,
        expected=f"tables and arrays nested at most {settings.MAX_NESTING} deep",
    )  # fmt: skip


def _umask() -> int:
    """The process's umask (read by setting it and setting it back: there is no getter)."""
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically as UTF-8 (see :func:`write_bytes`)."""
    return write_bytes(path, text.encode("utf-8"))


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, then rename),
    with the mode ``open`` would give a new file (0o666 less the umask); orphaned temporaries
    of ``path`` are removed first (:func:`remove_orphans`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_orphans(path)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=_temporary_prefix(path),
                                         suffix=".tmp")  # fmt: skip
    try:
        os.fchmod(handle, 0o666 & ~_umask())  # mkstemp makes it 0600, whatever the umask
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


def json_safe(value: Any) -> Any:
    """``value`` with non-finite floats replaced by None (JSON has no inf or NaN)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return json_safe(value.item())
    return value


def dumps(value: Any) -> str:
    """Strict JSON text of ``value`` (non-finite floats as null), indented, newline-terminated."""
    return json.dumps(json_safe(value), indent=2, allow_nan=False) + "\n"


def digest(value: Any) -> str:
    """A stable SHA-256 hex digest of plain data (and of dataclasses, sets and mappings in it):
    the same value gives the same digest in every process (sets are sorted, keys too)."""
    text = json.dumps(value, sort_keys=True, separators=(",", ":"), default=_canonical)
    return hashlib.sha256(text.encode()).hexdigest()


def _canonical(value: Any) -> Any:
    """``value`` as JSON data for :func:`digest`: a dataclass as the fields its equality
    compares (named by its type), a set sorted, a mapping as a dict; anything else is refused."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: getattr(value, f.name) for f in dataclasses.fields(value) if f.compare}
        return {"__type__": type(value).__name__, **fields}
    if isinstance(value, (set, frozenset)):
        return sorted(value, key=lambda item: json.dumps(item, sort_keys=True, default=_canonical))
    if hasattr(value, "items") and callable(value.items):
        return dict(value.items())
    if hasattr(value, "tolist") and callable(value.tolist):  # numpy arrays and scalars
        return value.tolist()
    raise TypeError(f"cannot digest a {type(value).__name__}")


def check_writable(path: str | Path, what: str, *, folder: bool = False) -> Path:
    """Check, creating nothing, that ``path`` can be written as a file (or, with ``folder``, as
    a folder to write files into): it is not the wrong kind of thing, and it or its nearest
    existing parent folder is writable. ``what`` names it in the message (e.g. ``--out``).

    Raises
    ------
    SpecError
        Naming the path and the reason.
    """
    path = Path(path)
    kind = "a folder" if folder else "a file"
    if path.exists():
        if folder and not path.is_dir():
            raise SpecError(f"{what}: is a file, expected a folder", source=str(path))
        if not folder and path.is_dir():
            raise SpecError(f"{what}: is a folder, expected a file", source=str(path))
        if not os.access(path, os.W_OK | (os.X_OK if folder else 0)):
            raise SpecError(f"{what}: not writable", source=str(path))
        return path
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise SpecError(f"{what}: cannot create {kind} here, {parent} is a file", source=str(path))
    if not os.access(parent, os.W_OK | os.X_OK):
        raise SpecError(f"{what}: cannot create {kind} here, {parent} is not writable",
                        source=str(path))  # fmt: skip
    return path


def check_replaceable(
    out: str | Path, what: str, *, marker: str | None = None, allowed: Sequence[str] = ()
) -> Path:
    """Check, creating nothing, that :func:`replace_folder` may replace the folder ``out``: it
    is writable (:func:`check_writable`) and, if it exists and ``marker`` is given, it holds
    ``marker`` (the file that shows it is an earlier output of the same kind) or nothing but
    the names ``allowed`` (so that a folder of the user's is never swept away).

    Raises
    ------
    SpecError
        Naming the folder and the reason.
    """
    out = check_writable(out, what, folder=True)
    here = Path.cwd()
    if here == out.absolute() or out.absolute() in here.parents:
        raise SpecError(f"{what}: the folder you are in cannot be replaced", source=str(out),
                        expected="a folder below it")  # fmt: skip
    if out.is_dir() and marker is not None and not (out / marker).exists():
        strange = sorted(p.name for p in out.iterdir() if p.name not in allowed)
        if strange:
            raise SpecError(
                f"{what}: holds files that are not an earlier output of this command (no "
                f"{marker}), and the folder is replaced as a whole",
                source=str(out),
                expected="a new or empty folder, or an earlier output folder",
                got=strange[:5],
            )
    return out


@contextlib.contextmanager
def replace_folder(
    out: str | Path, *, marker: str | None = None, keep: Sequence[str] = (),
    allowed: Sequence[str] = (),
) -> Iterator[Path]:  # fmt: skip
    """Replace the folder ``out`` as a whole or not at all: yields a new staging folder beside
    it to write the whole output into; when the block ends, the staging folder takes the place
    of ``out`` (the old folder is renamed aside, the new one in, the old one removed). If the
    block raises (Ctrl-C too), ``out`` is left as it was and the staging folder is removed.

    Parameters
    ----------
    out
        The output folder (made if absent; see :func:`check_replaceable` for ``marker``).
    marker, allowed
        An existing ``out`` must hold ``marker`` or only the names ``keep`` and ``allowed``.
    keep
        Names in the old folder carried over into the new one unless the block wrote them
        (e.g. a batch's per-task records).
    """
    out = check_replaceable(out, "output folder", marker=marker, allowed=(*keep, *allowed))
    out = out.absolute()  # "." has no name to put a staging folder beside
    out.parent.mkdir(parents=True, exist_ok=True)
    remove_orphans(out)
    staging = Path(tempfile.mkdtemp(dir=out.parent, prefix=_temporary_prefix(out), suffix=".new"))
    try:
        os.chmod(staging, 0o777 & ~_umask())  # mkdtemp makes it 0700, whatever the umask
        yield staging
        _swap(out, staging, keep)
    finally:
        shutil.rmtree(staging, ignore_errors=True)  # gone already if the swap went through


def _swap(out: Path, staging: Path, keep: Sequence[str]) -> None:
    """Put ``staging`` in the place of ``out``, carrying ``keep`` over from the old folder."""
    if not out.exists():
        os.rename(staging, out)
        return
    carried = [n for n in keep if (out / n).exists() and not (staging / n).exists()]
    for name in carried:
        os.rename(out / name, staging / name)
    aside = Path(tempfile.mkdtemp(dir=out.parent, prefix=_temporary_prefix(out), suffix=".old"))
    try:
        os.rename(out, aside / out.name)
    except BaseException:
        for name in carried:  # the old folder stays as it was
            os.rename(staging / name, out / name)
        aside.rmdir()
        raise
    try:
        os.rename(staging, out)
    except BaseException:
        os.rename(aside / out.name, out)
        for name in carried:
            os.rename(staging / name, out / name)
        raise
    finally:
        shutil.rmtree(aside, ignore_errors=True)


# --- Temporaries -------------------------------------------------------------------------------

#: The writer's tag in a temporary's name: a hash of the host's name, and the process id.
_HOST = hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]
_TEMPORARY = re.compile(r"\.(?P<host>[0-9a-f]{8})-(?P<pid>[0-9]+)\.[^.]+\.(?:tmp|new|old)")


def _temporary_prefix(target: Path) -> str:
    """The start of the name of a temporary of ``target``: hidden, naming the target, the host
    and the process, so that :func:`remove_orphans` can tell a live writer's from an orphan."""
    return f".{target.name}.{_HOST}-{os.getpid()}."


def remove_orphans(target: str | Path) -> list[Path]:
    """Remove the temporaries of ``target`` (files and folders beside it, see
    :func:`_temporary_prefix`) that a killed writer left: those of a process of this host that
    is no longer alive, and those of any host untouched for
    :data:`tuner.settings.TEMPORARY_MAX_AGE` seconds. A live writer's temporaries are kept.

    Returns
    -------
    list of pathlib.Path
        The removed temporaries.
    """
    target = Path(target)
    prefix = f".{target.name}"
    removed = []
    with contextlib.suppress(OSError), os.scandir(target.parent) as entries:
        for entry in entries:
            tail = entry.name[len(prefix) :] if entry.name.startswith(prefix) else ""
            found = _TEMPORARY.fullmatch(tail)
            if found and _orphaned(Path(entry.path), found["host"], int(found["pid"])):
                _remove(Path(entry.path))
                removed.append(Path(entry.path))
    return removed


def _orphaned(path: Path, host: str, pid: int) -> bool:
    """Whether the temporary ``path`` of process ``pid`` on ``host`` is an orphan."""
    try:
        age = time.time() - path.lstat().st_mtime
    except OSError:  # gone already: its writer renamed or removed it
        return False
    if age > settings.TEMPORARY_MAX_AGE:
        return True
    return host == _HOST and not _alive(pid)


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this host (signal 0 tests it without signalling)."""
    if pid <= 0:  # 0 and below would signal process groups: no writer has such an id
        return False
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, OverflowError):  # no such process; an id no process can have
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _remove(path: Path) -> None:
    """Remove a file or a folder tree, whatever is left of it."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)
