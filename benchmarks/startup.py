"""Start-up: wall time of ``tuner --help`` and ``tuner check`` beside ``python -c pass``.

Each command runs as a fresh process (``python -m tuner.cli ...``, what the ``tuner`` script
runs) ``--repeat`` times; the table gives the median and the least wall time. The peer, the
interpreter's own start-up (``python -c pass``), runs in the same loop, so a busy machine shows
in both. With ``--previous DIR`` (a checkout of an earlier revision, e.g. ``git archive
REV | tar -x -C DIR``) the same commands run there too, in the same loop.
The test that keeps start-up light asserts what is imported, not these times
(tests/cli/test_startup.py).

Regenerate: ``.venv/bin/python benchmarks/startup.py --out results/benchmarks`` (the committed
table also has ``--previous`` at the commit before issue 18's start-up work, 8c37cfb).
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

from tuner import files

ROOT = Path(__file__).resolve().parent.parent
#: The issue's target for ``tuner --help`` (issue 18, "Done when").
TARGET = 0.5
COMMANDS = {
    "python -c pass (peer)": ["-c", "pass"],
    "tuner --help": ["-m", "tuner.cli", "--help"],
    "tuner check problems/manipulator.toml": [
        *("-m", "tuner.cli", "check"),
        "problems/manipulator.toml",
    ],
}


def wall_time(argv: list[str], root: Path) -> float:
    """Wall seconds of one run of ``python argv`` in the folder ``root`` (its tuner first on the
    path: ``-m`` puts the working folder there)."""
    tic = time.perf_counter()
    subprocess.run([sys.executable, *argv], cwd=root, stdout=subprocess.DEVNULL, check=True)
    return time.perf_counter() - tic


def markdown(rows: list[dict], repeat: int) -> str:
    """The table of ``rows`` (the peer first)."""
    lines = [
        "# Start-up",
        "",
        "Regenerate: `.venv/bin/python benchmarks/startup.py --out results/benchmarks` "
        f"(date {datetime.date.today()}, {platform.python_version()}, {os.cpu_count()} cores).",
        "",
        f"Wall seconds of a fresh process, {repeat} runs each, interleaved with the peer "
        f"(`python -c pass`). The issue's target for `tuner --help`: <= {TARGET} s.",
        "",
        "| command | median s | least s | median minus peer s |",
        "| --- | ---: | ---: | ---: |",
    ]
    peer = rows[0]["median"]
    for row in rows:
        lines.append(
            f"| {row['command']} | {row['median']:.3f} | {row['least']:.3f} | "
            f"{row['median'] - peer:.3f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=9)
    parser.add_argument("--out", type=Path, help="folder for startup.{json,md}")
    parser.add_argument("--previous", type=Path, help="a checkout of an earlier revision")
    args = parser.parse_args(argv)
    cases = {name: (command, ROOT) for name, command in COMMANDS.items()}
    if args.previous is not None:
        cases |= {
            f"{name}, previous code": (command, args.previous.resolve())
            for name, command in list(COMMANDS.items())[1:]
        }
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.repeat):  # interleaved: a burst of load hits every command alike
        for name, (command, root) in cases.items():
            times[name].append(wall_time(command, root))
    rows = [
        {"command": name, "median": statistics.median(found), "least": min(found)}
        for name, found in times.items()
    ]
    text = markdown(rows, args.repeat)
    print(text)
    if args.out is not None:
        files.write_text(args.out / "startup.md", text)
        document = {"repeat": args.repeat, "rows": rows}
        files.write_text(args.out / "startup.json", files.dumps(document))
    return 0


if __name__ == "__main__":
    sys.exit(main())
