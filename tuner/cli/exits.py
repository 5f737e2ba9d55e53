"""The ``tuner`` command's exit codes, a contract every command keeps, and the report of an
internal error.

==== ==================================================================================
code meaning
==== ==================================================================================
0    pass: ``verify`` every spec met; ``design`` every design certified in its method's
     scope (``--require all``: every spec of its loop); ``simulate`` every joint settled;
     every other command: done (a bench, batch or sweep whose designs fail is done: the
     verdicts are in its records)
1    a verdict of fail: ``verify`` a spec not met, ``design`` infeasible or not certified,
     ``simulate`` a joint that did not settle
2    bad input: a file or flag that cannot be accepted (:class:`tuner.errors.TunerError`,
     argparse's usage errors), a file that cannot be read, an output that cannot be written;
     one message naming it, never a traceback
3    internal error (any other exception: a bug, or a resource lost mid-run): one line on
     standard error; the traceback in a log file the line names, or on standard error
     with ``tuner --debug``
130  interrupted (Ctrl-C)
==== ==================================================================================
"""

from __future__ import annotations

import os
import sys
import tempfile
import traceback
from collections.abc import Sequence
from pathlib import Path

from tuner import __version__, files

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130

#: ``tuner --help``'s epilog: the table above (the README's "Exit codes" says the same).
EPILOG = """\
exit codes (every command):
  0    pass: verify every spec met; design every design certified in its method's scope
       (--require all: every spec); simulate every joint settled; the other commands: done
  1    a verdict of fail: verify a spec not met, design infeasible or not certified,
       simulate a joint that did not settle
  2    bad input: a file or flag that cannot be accepted, a file that cannot be read, an
       output that cannot be written (a message naming it, no traceback)
  3    internal error (a bug, or a resource lost mid-run): a one-line message; the traceback
       in the log file it names, or on standard error with tuner --debug
  130  interrupted (Ctrl-C)"""

#: The longest exception message the one-line report quotes (a longer one is cut, with "...").
MESSAGE_CHARS = 300


def crash_log() -> Path:
    """Where an internal error's traceback is written: one file per process in the system's
    temporary folder (``tuner-crash-PID.log``)."""
    return Path(tempfile.gettempdir()) / f"tuner-crash-{os.getpid()}.log"


def internal_error(exc: BaseException, argv: Sequence[str], *, debug: bool) -> int:
    """Report an exception tuner did not raise on purpose and return :data:`EXIT_INTERNAL`.

    One line on standard error names the exception; its traceback goes to standard error with
    ``debug`` (``tuner --debug``), else into :func:`crash_log`, whose path the line names.
    """
    text = "".join(traceback.format_exception(exc))
    if debug:
        sys.stderr.write(text)
        where = "the traceback is above"
    else:
        log = crash_log()
        try:
            files.write_text(log, f"tuner {' '.join(argv)}\ntuner {__version__}, Python "
                                  f"{sys.version.split()[0]}\n\n{text}")  # fmt: skip
            where = f"the traceback is in {log}, or rerun with tuner --debug"
        except OSError:
            where = "rerun with tuner --debug for the traceback"
    print(f"tuner: internal error: {_one_line(exc)} (a bug; {where})", file=sys.stderr)
    return EXIT_INTERNAL


def _one_line(exc: BaseException) -> str:
    message = " ".join(str(exc).split())
    if len(message) > MESSAGE_CHARS:
        message = message[: MESSAGE_CHARS - 3] + "..."
    return f"{type(exc).__name__}: {message}" if message else type(exc).__name__
