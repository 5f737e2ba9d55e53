"""Scoring throughput: step-response indices for many plants, tuner vs a python-control loop.

Both sides score the same plants (seeded random draws from the manipulator's joint 1 box, with the
paper's Table I Link 1 PID and prefilter) on the same 2001-point time grid over 10 s: ISE, IAE,
ITAE, overshoot, 2 % settling time and peak control effort. The peer builds each closed loop with
python-control and calls ``control.step_response`` once per plant, as a user would in a loop; it
is timed on a subset and its per-plant cost extrapolated. Best of ``--repeat`` runs each.

Regenerate: ``.venv/bin/python benchmarks/scoring_throughput.py --out results/benchmarks``
(or ``make bench``). BLAS is pinned to one thread so the ratio is not a thread-count artefact.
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
from pathlib import Path  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402
import scipy  # noqa: E402
from _timing import best_time  # noqa: E402

import tuner  # noqa: E402
from tuner import files, settings  # noqa: E402
from tuner.scoring.family import score  # noqa: E402
from tuner.spec import problem as problem_mod  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SEED = 2024


def peer_indices(plant_params, controller, prefilter, t, band, error_only=False):
    """python-control, one plant at a time: the loop a user would write.

    With ``error_only`` just the error's step response (ISE, IAE, ITAE), the cheapest peer; else
    also y and u, for the same six numbers tuner returns.
    """
    s = control.tf("s")
    rows = []
    for K, T in plant_params:
        plant = K / (s * (T * s + 1))
        sensitivity = control.feedback(1, plant * controller)
        e = control.step_response(prefilter * sensitivity, t).outputs
        row = [np.trapezoid(e**2, t), np.trapezoid(np.abs(e), t), np.trapezoid(t * np.abs(e), t)]
        if not error_only:
            y = control.step_response(prefilter * control.feedback(plant * controller, 1), t)
            u = control.step_response(prefilter * controller * sensitivity, t).outputs
            outside = np.flatnonzero(np.abs(y.outputs - 1.0) > band)
            row += [
                100 * max(0.0, y.outputs.max() - 1.0),
                t[outside[-1]] if outside.size else 0.0,
                np.abs(u).max(),
            ]
        rows.append(row)
    return np.array(rows)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", type=int, default=10_000, help="plants scored by tuner")
    parser.add_argument("--peer-plants", type=int, default=200, help="plants scored by the peer")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--out", type=Path, help="folder for scoring_throughput.{json,md}")
    args = parser.parse_args(argv)

    loop = problem_mod.load(ROOT / "problems" / "manipulator.toml").loop("joint1")
    design = loop.reference("paper_qft").design("joint1")
    samples = loop.plant.random(args.plants, SEED)
    horizon = loop.evaluate.horizon
    t = np.linspace(0.0, horizon, settings.STEP_POINTS)

    ours_time, ours = best_time(lambda: score(loop, design, samples), args.repeat)
    controller = control.tf(list(design.controller.num), list(design.controller.den))
    prefilter = control.tf(list(design.prefilter.num), list(design.prefilter.den))
    subset = samples.values[: args.peer_plants]
    band = loop.evaluate.settling_band
    peer_time, peer = best_time(
        lambda: peer_indices(subset, controller, prefilter, t, band), args.repeat
    )
    error_time, _ = best_time(
        lambda: peer_indices(subset, controller, prefilter, t, band, error_only=True), args.repeat
    )

    ours_rows = np.column_stack(
        [
            getattr(ours.indices, name)[: args.peer_plants]
            for name in ("ise", "iae", "itae", "overshoot", "settling_time", "peak_effort")
        ]
    )
    agreement = np.max(np.abs(ours_rows[:, :3] - peer[:, :3]) / np.abs(peer[:, :3]), axis=0)
    ours_rate = args.plants / ours_time
    peer_rate = args.peer_plants / peer_time
    error_rate = args.peer_plants / error_time
    result = {
        "benchmark": "scoring_throughput",
        "command": "python benchmarks/scoring_throughput.py --out results/benchmarks",
        "date": datetime.date.today().isoformat(),
        "seed": SEED,
        "problem": "problems/manipulator.toml joint1, reference paper_qft",
        "time_points": settings.STEP_POINTS,
        "tuner": {"plants": args.plants, "seconds": ours_time, "plants_per_second": ours_rate},
        "python_control_loop": {
            "plants": args.peer_plants,
            "seconds": peer_time,
            "plants_per_second": peer_rate,
        },
        "python_control_error_only": {
            "plants": args.peer_plants,
            "seconds": error_time,
            "plants_per_second": error_rate,
        },
        "speedup": ours_rate / peer_rate,
        "speedup_vs_error_only": ours_rate / error_rate,
        "max_relative_difference": dict(
            zip(("ise", "iae", "itae"), agreement.tolist(), strict=True)
        ),
        "versions": {
            "tuner": tuner.__version__,
            "python": platform.python_version(),
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "control": control.__version__,
        },
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
    }
    text = (
        "# Scoring throughput\n\n"
        f"Regenerate: `{result['command']}` (date {result['date']}, seed {SEED}).\n\n"
        f"Step-response indices (ISE, IAE, ITAE, overshoot, settling, peak effort) of the paper's "
        f"Link 1 QFT design on random plants of joint 1, {settings.STEP_POINTS} time points over "
        f"{horizon:g} s, BLAS pinned to one thread, best of {args.repeat}.\n\n"
        "| scorer | plants | seconds | plants/s |\n| --- | ---: | ---: | ---: |\n"
        f"| tuner (batched, exact) | {args.plants} | {ours_time:.3f} | {ours_rate:,.0f} |\n"
        f"| python-control `step_response` loop | {args.peer_plants} | {peer_time:.3f} | "
        f"{peer_rate:,.0f} |\n"
        f"| python-control, error response only (ISE/IAE/ITAE) | {args.peer_plants} | "
        f"{error_time:.3f} | {error_rate:,.0f} |\n\n"
        f"**Speed-up: {result['speedup']:.0f}x** for the same six indices, "
        f"{result['speedup_vs_error_only']:.0f}x against the error-only peer. "
        "Largest relative difference of the indices on "
        f"the shared plants (the peer integrates by the trapezoid rule): ISE {agreement[0]:.1e}, "
        f"IAE {agreement[1]:.1e}, ITAE {agreement[2]:.1e}.\n"
    )
    print(text)
    if args.out is not None:
        files.write_text(args.out / "scoring_throughput.json", json.dumps(result, indent=2) + "\n")
        files.write_text(args.out / "scoring_throughput.md", text)
        print(f"wrote {args.out}/scoring_throughput.{{json,md}}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
