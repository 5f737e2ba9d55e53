"""Robust fixed-order H∞: tuner's convex-concave designer against a certificate-only global search.

For each joint of the seed paper's manipulator (``problems/manipulator.toml``, its H∞ weights),
and each structure (``pid``: ``kp + ki/s + kd N s/(s + N)``; ``order-4``: strictly proper, four
poles), in the same run:

1. **tuner**: ``tuner.designers.hinf_robust.design`` with its defaults; its ``gamma_worst`` is the
   certificate's worst-case mixed-sensitivity norm over the dense plant samples.
2. **search**: ``scipy.optimize.differential_evolution`` over the same structure (PID: the
   logarithms of kp, ki, kd, N; order-4: the logarithms of the eight free coefficients, all
   positive, as Hurwitz polynomials' are), whose energy is only the certificate's evaluator
   (``tuner.verify.mixed_sensitivity_norms``: the worst per-plant norm over the designer's
   initial design plants on a lighter grid, unstable = ``PENALTY``), seeded; the winner is
   re-judged by the full certificate (``tuner.verify.verify``).
3. **bound**: the largest per-plant full-order optimum γ* over a set of box plants (corners,
   edge points and seeded random ones), each from ``tuner.designers.designer("hinf").run(loop,
   {"plant": ...})``: no controller of any order can do better on the box, so
   ``gamma_worst / bound - 1`` bounds how far tuner's result is from the robust optimum.
4. **paper**: the certificate's norm of the paper's K1-K3 (the loop's ``paper_hinf`` reference).

Regenerate: ``.venv/bin/python benchmarks/hinf_robust.py --out results/benchmarks`` (about 10 to
15 minutes on 2 cores). BLAS is pinned to one thread so times do not depend on the thread count.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import dataclasses  # noqa: E402
import datetime  # noqa: E402
import io  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from scipy.optimize import differential_evolution  # noqa: E402

from tuner import files  # noqa: E402
from tuner.certificate import mixed_sensitivity_norms, verify  # noqa: E402
from tuner.designers import designer, hinf_robust  # noqa: E402
from tuner.designs import Design  # noqa: E402
from tuner.lti.tf import TF  # noqa: E402
from tuner.spec import problem as problem_mod  # noqa: E402
from tuner.spec.problem import Loop  # noqa: E402
from tuner.spec.specs import QFTSpecs  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PROBLEM = "problems/manipulator.toml"
JOINTS = ("joint1", "joint2", "joint3")
STRUCTURES = ("pid", "order-4")
COMMAND = "python benchmarks/hinf_robust.py --out results/benchmarks"
#: Seed of the searches and of the bound's random plants.
SEED = 2025
#: Search boxes (natural logarithms are searched). PID: kp, ki, kd, N. Order 4: the numerator's
#: four coefficients, then the denominator's four below its monic leading one.
PID_BOUNDS = ((1e-3, 1e3), (1e-7, 1e2), (1e-4, 1e2), (1e-1, 1e4))
ORDER4_BOUNDS = ((1e-2, 1e6),) * 4 + ((1e-2, 1e7),) * 4
#: Differential evolution: population multiplier, generation limit, relative tolerance.
POPSIZE = 15
MAXITER = {"pid": 200, "order-4": 300}
TOL = 1e-6
#: Points of the certificate grid during the search (the winner gets the full 4000).
SEARCH_POINTS = 1000
#: Energy of a point that destabilises a search plant (above every finite norm seen here).
PENALTY = 1e6
#: The bound's box plants: points per edge (corners included) and random ones.
BOUND_EDGE_POINTS = 3
BOUND_RANDOM = 8


def _hinf_loop(loop: Loop) -> Loop:
    return dataclasses.replace(loop, qft=QFTSpecs())


def _certified(loop: Loop, controller: TF) -> tuple[float, bool]:
    certificate = verify(_hinf_loop(loop), Design(controller, loop=loop.name))
    return certificate.spec("hinf_norm").value, certificate.stability.passed


def _controller(structure: str, x: np.ndarray) -> TF:
    values = np.exp(x)
    if structure == "pid":
        kp, ki, kd, n = values
        return TF((kp + kd * n, kp * n + ki, ki * n), (1.0, n, 0.0))
    return TF(tuple(values[:4]), (1.0, *values[4:]))


def search(loop: Loop, structure: str) -> dict[str, Any]:
    """Differential evolution on the certificate's worst per-plant norm."""
    samples = hinf_robust.design_plants(loop)
    hinf_loop = _hinf_loop(loop)
    calls = 0

    def energy(x: np.ndarray) -> float:
        nonlocal calls
        calls += 1
        design = Design(_controller(structure, x), loop=loop.name)
        worst = float(
            np.max(mixed_sensitivity_norms(hinf_loop, design, samples, points=SEARCH_POINTS).norms)
        )
        return worst if math.isfinite(worst) else PENALTY

    bounds = PID_BOUNDS if structure == "pid" else ORDER4_BOUNDS
    start = time.perf_counter()
    result = differential_evolution(
        energy, [(math.log(lo), math.log(hi)) for lo, hi in bounds], popsize=POPSIZE,
        maxiter=MAXITER[structure], tol=TOL, seed=SEED, polish=False,
    )  # fmt: skip
    controller = _controller(structure, result.x)
    gamma, stable = _certified(loop, controller)
    return {
        "gamma": gamma if stable else math.inf,
        "seconds": time.perf_counter() - start,
        "calls": calls,
        "generations": int(result.nit),
        "message": str(result.message),
        "controller": controller.to_dict(),
    }


def ours(loop: Loop, structure: str) -> dict[str, Any]:
    start = time.perf_counter()
    record = hinf_robust.design(loop, structure=structure)
    seconds = time.perf_counter() - start
    info = record.info
    return {
        "gamma": info.get("gamma_worst", math.inf),
        "gamma_nominal": info.get("gamma_nominal"),
        "status": record.status,
        "seconds": seconds,
        "iterations": info.get("iterations"),
        "solves": info.get("solves"),
        "rounds": len(info.get("rounds", [])),
        "worst_plant": info.get("worst_plant"),
        "gains": info.get("gains"),
        "controller": record.controller.to_dict(),
    }


def bound(loop: Loop) -> dict[str, Any]:
    """The largest per-plant full-order optimum over corners, edge points and random plants."""
    family = loop.plant
    samples = (
        family.corners()
        .concat(family.edges(BOUND_EDGE_POINTS), family.random(BOUND_RANDOM, SEED))
        .unique()
    )
    start = time.perf_counter()
    best: dict[str, Any] = {"gamma": -math.inf}
    for i in range(len(samples)):
        point = samples.point(i)
        record = designer("hinf").run(loop, {"plant": point})
        gamma = record.details.get("gamma_optimal", math.nan)
        if record.status == "certified" and gamma > best["gamma"]:
            best = {"gamma": gamma, "achieved": record.details.get("gamma"), "parameters": point}
    best.update(plants=len(samples), seconds=time.perf_counter() - start)
    return best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "benchmarks")
    parser.add_argument("--joints", default=",".join(JOINTS))
    args = parser.parse_args(argv)
    problem = problem_mod.load(ROOT / PROBLEM)
    rows = []
    started = time.perf_counter()
    for joint in args.joints.split(","):
        loop = problem.loop(joint)
        print(f"{joint}: bound ...", file=sys.stderr)
        low = bound(loop)
        paper, _ = _certified(loop, loop.reference("paper_hinf").controller)
        for structure in STRUCTURES:
            print(f"{joint} {structure}: tuner ...", file=sys.stderr)
            mine = ours(loop, structure)
            print(f"{joint} {structure}: search ...", file=sys.stderr)
            reference = search(loop, structure)
            rows.append({"joint": joint, "structure": structure, "bound": low, "paper": paper,
                         "tuner": mine, "search": reference})  # fmt: skip
            print(
                f"  tuner {mine['gamma']:.4f} in {mine['seconds']:.1f} s, search "
                f"{reference['gamma']:.4f} in {reference['seconds']:.1f} s",
                file=sys.stderr,
            )
    total = time.perf_counter() - started
    files.write_text(args.out / "hinf_robust.csv", _csv(rows))
    files.write_text(args.out / "hinf_robust.md", _markdown(rows, total))
    files.write_text(args.out / "hinf_robust.json", files.dumps(rows))
    return 0


def _csv(rows: list[dict[str, Any]]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow([
        "joint", "structure", "bound", "bound_K", "bound_T", "paper", "tuner_gamma",
        "tuner_gamma_nominal", "tuner_status", "tuner_seconds", "tuner_iterations", "tuner_solves",
        "search_gamma", "search_seconds", "search_calls", "search_generations", "tuner_over_bound",
        "tuner_over_search", "search_over_tuner_time",
    ])  # fmt: skip
    for r in rows:
        t, s, b = r["tuner"], r["search"], r["bound"]
        writer.writerow([
            r["joint"], r["structure"], b["gamma"], b["parameters"].get("K"),
            b["parameters"].get("T"), r["paper"], t["gamma"], t["gamma_nominal"], t["status"],
            t["seconds"], t["iterations"], t["solves"], s["gamma"], s["seconds"], s["calls"],
            s["generations"], t["gamma"] / b["gamma"], t["gamma"] / s["gamma"],
            s["seconds"] / t["seconds"],
        ])  # fmt: skip
    return out.getvalue()


def _markdown(rows: list[dict[str, Any]], total: float) -> str:
    date = datetime.date.today().isoformat()
    lines = [
        "# Robust fixed-order H∞: tuner vs a certificate-only global search",
        "",
        f"Regenerate: `{COMMAND}` (date {date}, seed {SEED}; {total:.0f} s in all; BLAS pinned "
        "to one thread).",
        "",
        "Worst-case mixed-sensitivity norm ||[W_S S; W_U K S; W_T T]||∞ over each joint's "
        "parameter box (the certificate's 640 plants x 4000 frequencies with peak refinement), "
        "weights of `problems/manipulator.toml`. *bound*: the largest per-plant full-order "
        "optimum γ* over corners, edge points and seeded random plants of the box (a lower bound "
        "for any controller). *paper*: the paper's K1-K3. *tuner*: `tuner.designers.hinf_robust` "
        "(convex-concave SOCPs in cvxpy/Clarabel, exchange on the certificate). *search*: "
        f"scipy differential evolution (popsize {POPSIZE}, seed {SEED}) on the certificate's "
        "per-plant norms alone, winner re-certified.",
        "",
        "| joint | structure | bound | paper | tuner γ | tuner / bound | tuner s | search γ | "
        "search s | search calls | tuner / search γ | search / tuner time |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        t, s, b = r["tuner"], r["search"], r["bound"]
        lines.append(
            f"| {r['joint']} | {r['structure']} | {b['gamma']:.4g} | {r['paper']:.4g} | "
            f"{t['gamma']:.4g} | {t['gamma'] / b['gamma']:.3f} | {t['seconds']:.1f} | "
            f"{s['gamma']:.4g} | {s['seconds']:.1f} | {s['calls']} | "
            f"{t['gamma'] / s['gamma']:.4f} | {s['seconds'] / t['seconds']:.1f}x |"
        )
    lines += ["", "Details:", ""]
    for r in rows:
        t, s, b = r["tuner"], r["search"], r["bound"]
        lines.append(
            f"- {r['joint']} {r['structure']}: tuner {t['status']}, {t['iterations']} iterations, "
            f"{t['solves']} SOCP solves, {t['rounds']} exchange round(s), nominal γ "
            f"{t['gamma_nominal']:.4g}, worst plant {t['worst_plant']['parameters']} at "
            f"{t['worst_plant']['frequency']:.4g} rad/s"
            + (f", gains {_gains(t['gains'])}" if t["gains"] else "")
            + f"; search {s['generations']} generations ({s['message']})"
            + (
                "; the search's winner is far off: over the logarithms of eight coefficients, "
                "differential evolution meets few stabilising controllers"
                if s["gamma"] > 2 * t["gamma"]
                else ""
            )
            + "; bound at "
            f"{b['parameters']} (achieved {b['achieved']:.4g}) over {b['plants']} plants, "
            f"{b['seconds']:.0f} s."
        )
    return "\n".join(lines) + "\n"


def _gains(gains: dict[str, float]) -> str:
    return ", ".join(f"{k} = {v:.4g}" for k, v in gains.items())


if __name__ == "__main__":
    raise SystemExit(main())
