"""The ``tuner`` command: check, verify, evaluate, design, reproduce, bench, table, batch, library,
sweep, identify, simulate.

A thin layer over :mod:`tuner.api` (the same calls a script makes, so the same results and
errors): :mod:`~tuner.cli.parser` builds the parser (``tuner design``'s methods and flags from the
designer registry), the handlers in :mod:`~tuner.cli.commands`, :mod:`~tuner.cli.robot` and
:mod:`~tuner.cli.runs` parse what is left and print.

Exit codes, a contract of every command (:mod:`~tuner.cli.exits`): 0 pass (for ``verify``: the
design passed; for ``design``: every design certified; for ``simulate``: every joint settled;
else: done), 1 a verdict of fail, 2 bad input (a clear message on standard error, no
traceback), 3 internal error (one line on standard error; the traceback in a log file, or with
``tuner --debug``), 130 interrupted. With ``--json`` standard output holds only the JSON
document; logs go to standard error.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Sequence

from tuner.cli import exits, parser
from tuner.cli.exits import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
)
from tuner.errors import TunerError


def _handler(module: str, name: str) -> Callable:
    """The handler ``name`` of ``tuner.cli.<module>``, imported when the command runs.

    Why not imported at start-up: the handlers import :mod:`tuner.api` and with it the harness,
    the certificate and every designer; ``tuner --help`` and a usage error need none of that.
    """

    def run(args):
        return getattr(importlib.import_module(f"tuner.cli.{module}"), name)(args)

    run.__name__ = run.__qualname__ = name
    return run


#: The handler of each command (its module, its function).
HANDLERS = {
    command: _handler(module, command)
    for module, commands in (
        ("commands", ("check", "verify", "evaluate", "design", "reproduce", "bench", "table")),
        ("robot", ("identify", "simulate")),
        ("runs", ("batch", "library", "sweep")),
    )
    for command in commands
}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (argparse's usage errors, ``--help`` and
    ``--version`` exit by ``SystemExit``: 2, 0 and 0)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.build(HANDLERS, only=parser.command_of(argv)).parse_args(argv)
    # The command as typed without the global flags before it, for "regenerate with" lines.
    args.argv = argv[argv.index(args.command) :]
    try:
        return args.run(args)
    except TunerError as exc:
        print(f"tuner: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        if exc.errno is None:  # not the system's refusal: a library's error (a lost connection)
            return exits.internal_error(exc, argv, debug=args.debug)
        # A file that cannot be read, a folder or disk that cannot be written: a message.
        print(
            f"tuner: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "),
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("tuner: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:  # anything else is tuner's fault: a line, not a traceback
        return exits.internal_error(exc, argv, debug=args.debug)


__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_FAILED",
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "HANDLERS",
    "main",
]
