"""Start-up: wall time of ``tuner --help`` and ``tuner check`` beside ``python -c pass``.

Each command runs as a fresh process (``python -m tuner.cli ...``, what the ``tuner`` script
runs) ``--repeat`` times; the table gives the median and the least wall time. The peer, the
interpreter's own start-up (``python -c pass``), runs in the same loop, so a busy machine shows
in both. Two settings: with bytecode cached, as an installed tuner runs (``PYTHONPYCACHEPREFIX``
a temporary folder, warmed by one run), and with none written (``PYTHONDONTWRITEBYTECODE=1``:
every module compiled from source at every start). With ``--previous DIR`` (a checkout of an
earlier revision, e.g. ``git archive REV | tar -x -C DIR``) the same commands run there too, in
the same loop. The test that keeps start-up light asserts what is imported, not these times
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
import tempfile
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


def wall_time(argv: list[str], root: Path, env: dict[str, str]) -> float:
    """Wall seconds of one run of ``python argv`` in the folder ``root`` (its tuner first on the
    path: ``-m`` puts the working folder there)."""
    tic = time.perf_counter()
    subprocess.run(
        [sys.executable, *argv], cwd=root, env=env, stdout=subprocess.DEVNULL, check=True
    )
    return time.perf_counter() - tic


def environments(cache: Path) -> dict[str, dict[str, str]]:
    """The two settings' environments: bytecode cached under ``cache``, and none written."""
    plain = {k: v for k, v in os.environ.items() if k not in ("PYTHONDONTWRITEBYTECODE",)}
    return {
        "bytecode cached": plain | {"PYTHONPYCACHEPREFIX": str(cache)},
        "no bytecode": plain | {"PYTHONDONTWRITEBYTECODE": "1"},
    }


def cases(previous: Path | None) -> dict[str, tuple[list[str], Path]]:
    """Every command to time, by name: this code's, and the previous code's but the peer."""
    found = {name: (command, ROOT) for name, command in COMMANDS.items()}
    if previous is not None:
        found |= {
            f"{name}, previous code": (command, previous.resolve())
            for name, command in list(COMMANDS.items())[1:]
        }
    return found


def measure(repeat: int, previous: Path | None) -> list[dict]:
    """The rows of the table: each case's median and least wall time in each setting."""
    rows = []
    with tempfile.TemporaryDirectory() as cache:
        for setting, env in environments(Path(cache)).items():
            timed = cases(previous)
            for command, root in timed.values():  # warm: the cache, the file system's pages
                wall_time(command, root, env)
            times: dict[str, list[float]] = {name: [] for name in timed}
            for _ in range(repeat):  # interleaved: a burst of load hits every command alike
                for name, (command, root) in timed.items():
                    times[name].append(wall_time(command, root, env))
            rows += [
                {"setting": setting, "command": name, "median": statistics.median(found),
                 "least": min(found)}
                for name, found in times.items()
            ]  # fmt: skip
    return rows


def markdown(rows: list[dict], repeat: int) -> str:
    """The table of ``rows`` (each setting's peer first)."""
    lines = [
        "# Start-up",
        "",
        "Regenerate: `.venv/bin/python benchmarks/startup.py --out results/benchmarks "
        f"--previous DIR` (date {datetime.date.today()}, Python {platform.python_version()}, "
        f"{os.cpu_count()} cores shared with other work).",
        "",
        f"Wall seconds of a fresh process, {repeat} runs each, interleaved with the peer "
        "(`python -c pass`); *bytecode cached* is how an installed tuner starts, *no bytecode* "
        "compiles every module at every start (`PYTHONDONTWRITEBYTECODE=1`). The issue's target "
        f"for `tuner --help`: <= {TARGET} s. *Previous code*: the commit before issue 18 "
        "(8c37cfb), which imported scipy.stats at start-up.",
        "",
        "| setting | command | median s | least s | median minus peer s |",
        "| --- | --- | ---: | ---: | ---: |",
    ]
    peers = {r["setting"]: r["median"] for r in rows if r["command"] == next(iter(COMMANDS))}
    for row in rows:
        lines.append(
            f"| {row['setting']} | {row['command']} | {row['median']:.3f} | {row['least']:.3f} | "
            f"{row['median'] - peers[row['setting']]:.3f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=9)
    parser.add_argument("--out", type=Path, help="folder for startup.{json,md}")
    parser.add_argument("--previous", type=Path, help="a checkout of an earlier revision")
    args = parser.parse_args(argv)
    rows = measure(args.repeat, args.previous)
    text = markdown(rows, args.repeat)
    print(text)
    if args.out is not None:
        files.write_text(args.out / "startup.md", text)
        document = {"repeat": args.repeat, "rows": rows}
        files.write_text(args.out / "startup.json", files.dumps(document))
    return 0


if __name__ == "__main__":
    sys.exit(main())
