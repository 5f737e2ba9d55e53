"""Sweep throughput: trials per minute of ``tuner sweep`` with 1 and 2 worker processes.

Both runs sweep the same space (``problems/plans/manipulator-sweep.toml``: QFT designs of the
manipulator's joint 1, each scored by the benchmark harness), each into a fresh SQLite study in
a temporary folder, for the same number of trials, in the same invocation (so on the same
machine load). The wall time counts everything a user waits for: worker start-up (a spawned
interpreter imports tuner and optuna), every trial's design and scoring, the storage's writes.
The 1-worker run samples its points (seeded TPE); the 2-worker run is given the same points
(enqueued in the same order), so that both do the same work: with two workers the sampler's
draws would depend on timing, and trials differ in cost by a factor of a few.

Regenerate: ``.venv/bin/python benchmarks/sweep_throughput.py --out results/benchmarks``
(or ``make sweeps``). BLAS is pinned to one thread per process so that two workers means two
cores' worth of work, not a thread-count artefact.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import tuner  # noqa: E402
from tuner import files  # noqa: E402
from tuner.runs.sweep import space, study, trials  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SPACE = ROOT / "problems" / "plans" / "manipulator-sweep.toml"


def measure(swept: space.Space, count: int, workers: int, points: list[dict]) -> dict:
    """One sweep of ``count`` trials with ``workers`` processes into a fresh study, at the
    given ``points`` first (the rest sampled); the run's points are appended to ``points``."""
    with tempfile.TemporaryDirectory(prefix="tuner-sweep-bench-") as folder:
        storage = study.default_storage(folder)
        opened = study.open_study(swept, storage)
        for point in points:
            opened.enqueue_trial(point)
        seconds = trials.run(swept, storage, trials=count, workers=workers)
        found = study.load_study(swept.name, storage)
        states = [t.state.name.lower() for t in found.trials]
        durations = [t.duration.total_seconds() for t in found.trials if t.duration]
        if not points:
            points += [t.params for t in found.trials]
    return {
        "workers": workers,
        "trials": len(states),
        "complete": states.count("complete"),
        "failed": states.count("fail"),
        "seconds": seconds,
        "trials_per_minute": 60.0 * len(states) / seconds,
        "mean_trial_seconds": sum(durations) / len(durations),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=12, help="trials per run")
    parser.add_argument("--out", type=Path, help="folder for sweep_throughput.{json,md}")
    args = parser.parse_args(argv)
    swept = space.load(SPACE)
    points: list[dict] = []
    runs = [measure(swept, args.trials, workers, points) for workers in (1, 2)]
    speedup = runs[1]["trials_per_minute"] / runs[0]["trials_per_minute"]
    result = {
        "command": "python benchmarks/sweep_throughput.py --out results/benchmarks",
        "date": datetime.date.today().isoformat(),
        "tuner": tuner.__version__,
        "python": platform.python_version(),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
        "load_average_after": os.getloadavg(),
        "space": str(SPACE.relative_to(ROOT)),
        "runs": runs,
        "speedup": speedup,
    }
    rows = [
        f"| {r['workers']} | {r['trials']} ({r['complete']} complete, {r['failed']} failed) | "
        f"{r['seconds']:.1f} | {r['trials_per_minute']:.2f} | {r['mean_trial_seconds']:.2f} |"
        for r in runs
    ]
    load = ", ".join(f"{v:.2f}" for v in result["load_average_after"])
    text = "\n".join(
        [
            "# Sweep throughput",
            "",
            f"Regenerate: `{result['command']}` (date {result['date']}, "
            f"{os.cpu_count()} CPUs, load average after the runs {load}).",
            "",
            f"`tuner sweep` of `{result['space']}` (QFT designs of the manipulator's joint 1, "
            "each scored by the benchmark harness), a fresh SQLite study per run, the same "
            "points in both runs, BLAS pinned to one thread per process; wall time includes "
            "the workers' start-up.",
            "",
            "| workers | trials | seconds | trials/min | mean trial s |",
            "| ---: | --- | ---: | ---: | ---: |",
            *rows,
            "",
            f"**Speed-up with 2 workers: {speedup:.2f}x.**",
            "",
        ]
    )
    print(text)
    if args.out is not None:
        files.write_text(args.out / "sweep_throughput.json", json.dumps(result, indent=2) + "\n")
        files.write_text(args.out / "sweep_throughput.md", text)
        print(f"wrote {args.out}/sweep_throughput.{{json,md}}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
