"""Bench scoring: CPU seconds of ``tuner bench``'s scoring of one design, and of its loop margins.

The designs are the seed problem's published ones (``problems/manipulator.toml``: the paper's
QFT and H∞ controllers of its three joints), each scored as ``tuner bench`` scores a design
(:func:`tuner.harness.score.score`: the certificates, the step indices, the loop margins over
the certificate's 640 plants) and, apart, its loop margins alone
(:func:`tuner.harness.score.loop_margins`). Best of ``--repeat`` in CPU seconds, BLAS pinned to
one thread, each run a fresh process. With ``--previous DIR`` (a checkout of an earlier
revision, e.g. ``git archive REV | tar -x -C DIR``) the same measurement runs on that code too,
the two alternated, and the table gives the largest relative difference of the records' numbers
between the two.

Regenerate: ``.venv/bin/python benchmarks/scoring.py --out results/benchmarks`` (the committed
table has ``--previous`` at the commit before issue 18's scoring work, 8c37cfb).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
LOOPS = ("joint1", "joint2", "joint3")
REFERENCES = ("paper_qft", "paper_hinf")


def cpu_time(run, repeat: int) -> tuple[float, object]:
    """The least CPU seconds of ``repeat`` calls of ``run`` and the last call's result."""
    best, result = math.inf, None
    for _ in range(repeat):
        tic = time.process_time()
        result = run()
        best = min(best, time.process_time() - tic)
    return best, result


def measure(repeat: int) -> dict:
    """Time the scoring of every published design with the tuner first on ``sys.path``."""
    from tuner.harness.score import loop_margins, score
    from tuner.spec import problem as problem_mod

    problem = problem_mod.load(ROOT / "problems" / "manipulator.toml")
    cases = [
        (problem.loop(name), problem.loop(name).reference(ref).design(name))
        for name in LOOPS
        for ref in REFERENCES
    ]
    score(*cases[0])  # warm: caches, lazy imports
    scored, records = cpu_time(lambda: [score(*case) for case in cases], repeat)
    margins, _ = cpu_time(lambda: [loop_margins(*case) for case in cases], repeat)
    return {"designs": len(cases), "score": scored, "margins": margins, "records": records}


def numbers(value, path=""):
    """Every float of a record with its path."""
    if isinstance(value, dict):
        for key, item in value.items():
            yield from numbers(item, f"{path}.{key}")
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from numbers(item, f"{path}[{i}]")
    elif isinstance(value, float) and math.isfinite(value):
        yield path, value


def largest_difference(a: list, b: list) -> float:
    """The largest relative difference of the two runs' record numbers (paths must agree)."""
    left, right = dict(numbers(a)), dict(numbers(b))
    assert left.keys() == right.keys(), "the records differ in shape"
    return max(abs(left[k] - right[k]) / max(abs(right[k]), 1e-300) for k in left)


def run_in(root: Path, repeat: int) -> dict:
    """:func:`measure` in a fresh process with ``root``'s tuner."""
    done = subprocess.run(
        [sys.executable, __file__, "--measure", "--repeat", str(repeat)],
        cwd=root, env={**os.environ, "PYTHONPATH": str(root)},
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    return json.loads(done.stdout)


def markdown(rows: dict[str, dict], repeat: int, difference: float | None) -> str:
    """The table of the runs (this code first)."""
    first = next(iter(rows.values()))
    lines = [
        "# Bench scoring",
        "",
        "Regenerate: `.venv/bin/python benchmarks/scoring.py --out results/benchmarks "
        f"--previous DIR` (date {datetime.date.today()}; DIR a checkout of 8c37cfb, the "
        "commit before issue 18).",
        "",
        f"CPU seconds to score the seed problem's {first['designs']} published designs as "
        "`tuner bench` does (certificates, step indices, loop margins over 640 plants), and "
        f"their loop margins alone; best of {repeat}, BLAS on one thread.",
        "",
        "| code | scoring s | loop margins s |",
        "| --- | ---: | ---: |",
    ]
    lines += [f"| {name} | {r['score']:.3f} | {r['margins']:.3f} |" for name, r in rows.items()]
    if difference is not None:
        lines += ["", f"Largest relative difference of the records' numbers: {difference:.1e}."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--previous", type=Path, help="a checkout of an earlier revision")
    parser.add_argument("--out", type=Path, help="folder for scoring.{json,md}")
    parser.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.measure:
        print(json.dumps(measure(args.repeat)))
        return 0
    roots = {"this code": ROOT}
    if args.previous is not None:
        roots["previous code"] = args.previous.resolve()
    rows: dict[str, dict] = {}
    for _ in range(args.repeat):  # alternated, one run each: a burst of load hits both alike
        for name, root in roots.items():
            found = run_in(root, 1)
            best = rows.setdefault(name, found)
            best["score"] = min(best["score"], found["score"])
            best["margins"] = min(best["margins"], found["margins"])
    difference = None
    if args.previous is not None:
        difference = largest_difference(
            rows["this code"]["records"], rows["previous code"]["records"]
        )
    text = markdown(rows, args.repeat, difference)
    print(text)
    if args.out is not None:
        from tuner import files

        summary = {name: {k: v for k, v in r.items() if k != "records"} for name, r in rows.items()}
        files.write_text(args.out / "scoring.md", text)
        files.write_text(
            args.out / "scoring.json",
            files.dumps({"repeat": args.repeat, "runs": summary, "difference": difference}),
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
