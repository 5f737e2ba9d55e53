"""The ``tuner`` command: check, verify, evaluate, design, reproduce, bench, table, batch, sweep,
identify, simulate.

A thin layer over :mod:`tuner.api` (the same calls a script makes, so the same results and
errors): :mod:`~tuner.cli.parser` builds the parser (``tuner design``'s methods and flags from the
designer registry), the handlers in :mod:`~tuner.cli.commands`, :mod:`~tuner.cli.robot` and
:mod:`~tuner.cli.runs` parse what is left and print.

Exit codes: 0 success (for ``verify``: the design passed; for ``design``: every design
certified), 1 the design failed its certificate, 2 bad input (a clear message on standard error,
no traceback), 130 interrupted. With ``--json`` standard output holds only the JSON document;
logs go to standard error.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from tuner.cli import commands, parser, robot, runs
from tuner.cli.commands import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK
from tuner.errors import TunerError

#: The handler of each command.
HANDLERS = {
    "check": commands.check,
    "verify": commands.verify,
    "evaluate": commands.evaluate,
    "design": commands.design,
    "reproduce": commands.reproduce,
    "bench": commands.bench,
    "table": commands.table,
    "identify": robot.identify,
    "simulate": robot.simulate,
    "batch": runs.batch,
    "sweep": runs.sweep,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.build(HANDLERS).parse_args(argv)
    args.argv = argv  # the command as typed, for "regenerate with" lines
    try:
        return args.run(args)
    except TunerError as exc:
        print(f"tuner: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        # Output folders that cannot be written, and the like: a message, not a traceback.
        print(
            f"tuner: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "),
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("tuner: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


__all__ = ["EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_OK", "HANDLERS", "main"]
