"""QFT design: tuner's designer against a direct multi-model NLP and a certificate-only search.

For each joint of the seed paper's manipulator (``problems/manipulator.toml``), a PID controller
with a first-order prefilter is designed for the least high-frequency gain (for a PID, Kd) three
ways, and every result is judged by the same independent certificate (``tuner.certificate.verify``):

1. **tuner**: the registry's QFT designer (``tuner.designers.designer("qft").run``) with its
   default options (template of nominal, corners and edges; automatic design frequencies;
   certificate-driven exchange). Best wall time of
   ``--repeat`` runs, with the designer's own split (build, solve, prefilter, certificate).
2. **direct**: the same designer call with the template set to *all* the certificate's plant
   samples (``loop.plant.dense(VERIFY_RANDOM_SAMPLES, VERIFY_SEED)``), a dense design grid
   (``--direct-frequencies`` log-spaced points over the designer's default range, plus the
   specs' band edges in it), ``rounds=1`` and no exact solve: the brute-force multi-model NLP.
3. **search**: ``scipy.optimize.differential_evolution`` over the logarithms of kp, ki, kd and the
   prefilter pole alpha, using only the certificate (a cheaper one during the search), seeded.
   Energy: ``log kd`` if certified; ``10 + log(kd_max) + violation dB`` if stable but a spec is
   missed (above every certified energy); ``100 + rightmost pole`` if unstable. The winner is
   re-verified with the full default certificate; if it fails, the best fully certified member of
   the final population is taken instead (and the record says so). This is the reference optimum.

Reported per joint: times, statuses, gains, the certificates' worst margins, the speed ratio
direct/tuner and the ratio tuner Kd / search Kd (goal: at most 1.02; below 1 means tuner found a
smaller Kd than the search). Progress goes to standard error.

Regenerate: ``.venv/bin/python benchmarks/qft_design.py --out results/benchmarks`` (about 8 to 10
minutes on 2 cores). BLAS is pinned to one thread so times do not depend on the thread count.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Iterator  # noqa: E402
from contextlib import contextmanager  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import casadi  # noqa: E402
import numpy as np  # noqa: E402
import scipy  # noqa: E402
from scipy.optimize import differential_evolution  # noqa: E402

import tuner  # noqa: E402
from tuner import files, settings  # noqa: E402
from tuner.certificate import Certificate, verify  # noqa: E402
from tuner.designers import designer  # noqa: E402
from tuner.designers.qft.design_set import design_frequencies  # noqa: E402
from tuner.designers.qft.options import QFTOptions  # noqa: E402
from tuner.designs import Design  # noqa: E402
from tuner.files import json_safe  # noqa: E402
from tuner.lti.tf import TF  # noqa: E402
from tuner.spec import problem as problem_mod  # noqa: E402
from tuner.spec.problem import Loop  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PROBLEM = "problems/manipulator.toml"
JOINTS = ("joint1", "joint2", "joint3")
COMMAND = "python benchmarks/qft_design.py --out results/benchmarks"
#: The QFT designer, and its default options (what the benchmark measures).
QFT = designer("qft")
DEFAULTS = QFTOptions()
#: Seed of the differential-evolution search.
SEED = 2024
#: Search box (kp, ki, kd, alpha); the search runs over their natural logarithms. kd has the
#: designer's lower bound (DEFAULTS.search.value_range); ki may be zero, as in the designer: the
#: search axis of log ki extends KI_ZERO_NATS below its lower bound, and there ki = 0.
NAMES = ("kp", "ki", "kd", "alpha")
BOUNDS = ((1e-6, 1e3), (1e-6, 1e3), (1e-6, 1e2), (1e-2, 1e3))
KI_ZERO_NATS = 3.0
#: Energies of uncertified points: always above log(kd_max), the highest certified energy.
MISSED_BASE = 10.0 + math.log(BOUNDS[2][1])
UNSTABLE_BASE = 100.0
#: Violations (dB) and rightmost poles are clipped here, so the energy stays finite.
CLIP = 50.0


# --- designs and certificates ------------------------------------------------------------------


def gain_values(log_values: np.ndarray) -> np.ndarray:
    """(kp, ki, kd, alpha) of a search point: the exponentials, with ki = 0 in its zero region."""
    values = np.exp(log_values)
    if log_values[1] < math.log(BOUNDS[1][0]):
        values[1] = 0.0
    return values


def pid_design(log_values: np.ndarray) -> Design:
    """``kp + ki/s + kd s`` (``kp + kd s`` if ki = 0) with the prefilter ``alpha/(s + alpha)``."""
    kp, ki, kd, alpha = gain_values(log_values)
    controller = TF((kd, kp, ki), (1.0, 0.0)) if ki > 0 else TF((kd, kp), (1.0,))
    return Design(controller, TF((alpha,), (1.0, alpha)))


def worst_margin(certificate: Certificate) -> float:
    """The least margin (dB) over the deciding specs; -inf if the closed loop is unstable."""
    if not certificate.stability.passed:
        return -math.inf
    margins = [s.margin_db for s in certificate.specs if s.passed is not None]
    return min(margins, default=math.inf)


def margins_of(certificate: dict[str, Any] | Certificate) -> dict[str, Any]:
    """Pass/fail, worst margin and per-spec margins (with frequency and plant) of a certificate
    (or of its ``to_dict()`` form, as a designer records it)."""
    data = certificate if isinstance(certificate, dict) else certificate.to_dict()
    specs = {
        s["name"]: {"margin_db": _margin(s), "frequency": s["frequency"], "at": s["parameters"]}
        for s in data["specs"]
        if s["passed"] is not None
    }
    stable = data["stability"]["passed"]
    worst = min((s["margin_db"] for s in specs.values()), default=math.inf) if stable else -math.inf
    return {
        "passed": data["passed"],
        "stable": stable,
        "rightmost_pole": data["stability"]["worst_real_part"],
        "worst_margin_db": worst,
        "specs": specs,
    }


def _margin(spec: dict[str, Any]) -> float:
    """A spec's margin from plain data, where JSON turned an infinite margin into None."""
    if spec["margin_db"] is not None:
        return spec["margin_db"]
    return math.inf if spec["passed"] else -math.inf


def design_summary(design: Design) -> dict[str, Any]:
    """What the benchmark reports of a designer's record."""
    details = design.details
    return {
        "status": design.status,
        "kd": details["hf_gain"],
        "gains": details["gains"],
        "certificate": margins_of(dict(design.certificate)),
        "timings": dict(design.timings),
        "rounds": len(details["history"]),
        "history": details["history"],
        "design_frequencies": len(details["design_frequencies"]),
        "template_samples": details["template_samples"],
    }


def run_designer(loop: Loop, **options: Any) -> tuple[float, Design, dict[str, Any], float]:
    """Wall time, record, NLP solves and CPU time of one designer call (PID, first-order
    prefilter, hf-gain). The CPU time is what the call costs on a shared machine."""
    with solver_outcomes() as calls:
        start, cpu = time.perf_counter(), time.process_time()
        design = QFT.run(loop, {"controller": "pid", "prefilter": "first-order", **options})
        seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    return seconds, design, summarise_outcomes(calls), cpu


class _Recorded:
    """A casadi solver (SQP or IPOPT) that logs the return status and iterations of every call."""

    def __init__(self, name: str, solver: Any, calls: list[tuple[str, str, int]]) -> None:
        self._name, self._solver, self._calls = name, solver, calls

    def __call__(self, **arguments: Any) -> Any:
        solution = self._solver(**arguments)
        try:
            stats = self._solver.stats()
            outcome = (stats["return_status"], int(stats["iter_count"]))
        except RuntimeError:  # casadi's SQP has no stats after a failed evaluation
            outcome = ("evaluation failed", -1)
        self._calls.append((self._name, *outcome))
        return solution

    def __getattr__(self, attribute: str) -> Any:
        return getattr(self._solver, attribute)


@contextmanager
def solver_outcomes() -> Iterator[list[tuple[str, str, int]]]:
    """Log every NLP solve the designer runs: (solver name, return status, iterations)."""
    calls: list[tuple[str, str, int]] = []
    original = casadi.nlpsol

    def recording(name: str, *arguments: Any, **options: Any) -> _Recorded:
        return _Recorded(name, original(name, *arguments, **options), calls)

    casadi.nlpsol = recording
    try:
        yield calls
    finally:
        casadi.nlpsol = original


def summarise_outcomes(calls: list[tuple[str, str, int]]) -> dict[str, Any]:
    """Per ``solver: status``, the number of solves and their least and most iterations."""
    summary: dict[str, Any] = {}
    for name, status, iterations in calls:
        entry = summary.setdefault(f"{name}: {status}", {"solves": 0, "iterations": []})
        entry["solves"] += 1
        entry["iterations"].append(iterations)
    for entry in summary.values():
        entry["iterations"] = [min(entry["iterations"]), max(entry["iterations"])]
    return summary


# --- 1. tuner's designer -----------------------------------------------------------------------


def tuner_design(loop: Loop, repeat: int) -> dict[str, Any]:
    """The default designer, best wall time of ``repeat`` runs (the record of that run)."""
    runs = [run_designer(loop) for _ in range(repeat)]
    seconds, design, solves, cpu = min(runs, key=lambda run: run[0])
    return {
        "seconds": seconds,
        "cpu_seconds": cpu,
        "all_seconds": [run[0] for run in runs],
        **design_summary(design),
        "solves": solves,
    }


# --- 2. the direct multi-model NLP -------------------------------------------------------------


def direct_frequencies(loop: Loop, count: int) -> list[float]:
    """``count`` log-spaced points over the designer's default range, plus the band edges in it."""
    default = design_frequencies(loop, DEFAULTS.grid)
    low, high = min(default), max(default)
    grid = np.logspace(math.log10(low), math.log10(high), count).tolist()
    bands = [m.band for m in loop.qft.magnitudes]
    if loop.qft.tracking is not None:
        bands.append(loop.qft.tracking.band)
    edges = [e for b in bands for e in (b.low, b.high) if low <= e <= high]
    return sorted({*grid, *edges})


def direct_design(loop: Loop, count: int) -> dict[str, Any]:
    """The same designer on every certificate plant and a dense grid, without exchange."""
    plants = loop.plant.dense(settings.VERIFY_RANDOM_SAMPLES, settings.VERIFY_SEED)
    template = [plants.point(i) for i in range(len(plants))]
    grid = direct_frequencies(loop, count)
    seconds, design, solves, _ = run_designer(
        loop, template=template, frequencies=grid, rounds=1, descend=False
    )
    return {"seconds": seconds, "plants": len(template), **design_summary(design), "solves": solves}


# --- 3. the certificate-only global search -----------------------------------------------------


class Energy:
    """The search objective: ``log kd`` if the (cheap) certificate passes, penalties if not."""

    def __init__(self, loop: Loop, random_samples: int, points: int) -> None:
        self.loop, self.random_samples, self.points = loop, random_samples, points
        self.calls = 0

    def __call__(self, x: np.ndarray) -> float:
        self.calls += 1
        certificate = verify(
            self.loop, pid_design(x), random_samples=self.random_samples, points=self.points
        )
        return energy(certificate, float(x[2]))


def energy(certificate: Certificate, log_kd: float) -> float:
    """Feasibility first: every certified point beats every uncertified one."""
    if certificate.passed:
        return log_kd
    if not certificate.stability.passed:
        return UNSTABLE_BASE + min(CLIP, max(0.0, certificate.stability.worst_real_part))
    violation = -worst_margin(certificate)
    return MISSED_BASE + (CLIP if math.isnan(violation) else min(CLIP, max(0.0, violation)))


class Progress:
    """Per-generation callback: best so far to stderr every ``every`` generations, and a trace."""

    def __init__(self, name: str, objective: Energy, every: int = 10) -> None:
        self.name, self.objective, self.every = name, objective, every
        self.start = time.perf_counter()
        self.generation = 0
        self.trace: list[dict[str, Any]] = []

    def __call__(self, intermediate_result) -> None:
        self.generation += 1
        best = float(intermediate_result.fun)
        row = {
            "generation": self.generation,
            "calls": self.objective.calls,
            "seconds": time.perf_counter() - self.start,
            "best_energy": best,
            "best_kd": float(np.exp(intermediate_result.x[2])),
            "certified": best < MISSED_BASE,
        }
        if self.generation % self.every == 0 or self.generation == 1:
            self.trace.append(row)
            print(
                f"  {self.name} search gen {row['generation']:3d}: {row['calls']} calls, "
                f"{row['seconds']:.0f} s, best kd {row['best_kd']:.5g} "
                f"({'certified' if row['certified'] else 'not certified'})",
                file=sys.stderr,
            )


def global_search(loop: Loop, args: argparse.Namespace) -> dict[str, Any]:
    """Differential evolution on the cheap certificate, the winner re-verified in full."""
    objective = Energy(loop, args.search_samples, args.search_points)
    progress = Progress(loop.name, objective)
    bounds = [(math.log(low), math.log(high)) for low, high in BOUNDS]
    bounds[1] = (bounds[1][0] - KI_ZERO_NATS, bounds[1][1])
    start = time.perf_counter()
    result = differential_evolution(
        objective, bounds, popsize=args.popsize, maxiter=args.maxiter, tol=args.tol, rng=args.seed,
        polish=False, init="sobol", callback=progress,
    )  # fmt: skip
    chosen, full, full_calls, fallback = full_certified(loop, result)
    seconds = time.perf_counter() - start
    energies = result.population_energies
    certified_members = energies < MISSED_BASE
    return {
        "seconds": seconds,
        "certificate_calls": objective.calls,
        "full_certificate_calls": full_calls,
        "generations": int(result.nit),
        "message": str(result.message),
        "converged": bool(result.success),
        "winner_failed_full_certificate": fallback,
        "kd": float(np.exp(chosen[2])) if chosen is not None else None,
        "kd_at_search_bound": chosen is not None and np.exp(chosen[2]) <= 1.01 * BOUNDS[2][0],
        "gains": dict(zip(NAMES, gain_values(chosen).tolist(), strict=True))
        if chosen is not None
        else None,
        "certificate": margins_of(full) if full is not None else None,
        "search_winner": dict(zip(NAMES, gain_values(result.x).tolist(), strict=True)),
        "final_population": {
            "size": int(energies.size),
            "certified_by_search_certificate": int(certified_members.sum()),
            "kd_spread": kd_spread(result.population, certified_members),
        },
        "trace": progress.trace,
    }


def full_certified(loop: Loop, result) -> tuple[np.ndarray | None, Certificate | None, int, bool]:
    """The search winner if the full certificate passes, else the best member that passes."""
    order = np.argsort(result.population_energies)
    members = [result.x] + [result.population[i] for i in order]
    for calls, x in enumerate(members, start=1):
        certificate = verify(loop, pid_design(x))
        if certificate.passed:
            return x, certificate, calls, calls > 1
    return None, None, len(members), True


def kd_spread(population: np.ndarray, certified: np.ndarray) -> dict[str, float] | None:
    """Least and largest Kd of the certified members of the final population."""
    if not certified.any():
        return None
    kd = np.exp(population[certified, 2])
    return {"min": float(kd.min()), "max": float(kd.max())}


# --- per joint, report -------------------------------------------------------------------------


def paper_design(loop: Loop) -> dict[str, Any]:
    """Table I's design of this joint: Kd and its certificate."""
    design = loop.reference("paper_qft").design(loop.name)
    return {
        "kd": design.controller.num[0] / design.controller.den[0],
        "certificate": margins_of(verify(loop, design)),
    }


def joint_result(loop: Loop, args: argparse.Namespace) -> dict[str, Any]:
    say = lambda text: print(f"{loop.name}: {text}", file=sys.stderr)  # noqa: E731
    ours = tuner_design(loop, args.repeat)
    say(f"tuner {ours['status']} kd {ours['kd']:.5g} in {ours['seconds']:.3f} s")
    direct = direct_design(loop, args.direct_frequencies)
    say(f"direct {direct['status']} kd {direct['kd']:.5g} in {direct['seconds']:.1f} s")
    search = global_search(loop, args)
    say(f"search kd {search['kd']} in {search['seconds']:.0f} s")
    ratio = ours["kd"] / search["kd"] if search["kd"] else None
    return {
        "loop": loop.name,
        "paper": paper_design(loop),
        "tuner": ours,
        "direct": direct,
        "search": search,
        "speed_ratio_direct_over_tuner": direct["seconds"] / ours["seconds"],
        "kd_ratio_tuner_over_search": ratio,
        "kd_within_2_percent": ratio is not None and ratio <= 1.02,
        "tuner_under_one_second": ours["seconds"] < 1.0,
    }


def manifest(args: argparse.Namespace, started: float, load_at_start: list) -> dict[str, Any]:
    return {
        "benchmark": "qft_design",
        "command": COMMAND,
        "date": datetime.date.today().isoformat(),
        "problem": PROBLEM,
        "seeds": {
            "search": args.seed,
            "designer_starts": DEFAULTS.seed,
            "certificate": settings.VERIFY_SEED,
        },
        "options": {
            "repeat": args.repeat,
            "direct_frequencies": args.direct_frequencies,
            "search_certificate": {
                "random_samples": args.search_samples,
                "points": args.search_points,
            },
            "full_certificate": {
                "random_samples": settings.VERIFY_RANDOM_SAMPLES,
                "points": settings.VERIFY_FREQ_POINTS,
            },
            "popsize": args.popsize,
            "maxiter": args.maxiter,
            "tol": args.tol,
            "bounds": dict(zip(NAMES, BOUNDS, strict=True)),
            "designer": {
                "starts": DEFAULTS.starts,
                "rounds": DEFAULTS.rounds,
                "margin_db": DEFAULTS.exchange.margin_db,
                "ipopt_max_cpu_time": DEFAULTS.search.ipopt["ipopt.max_cpu_time"],
            },
            "spec_tolerance_db": settings.SPEC_TOL_DB,
        },
        "source": source(),
        "versions": {
            "tuner": tuner.__version__,
            "python": platform.python_version(),
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "casadi": casadi.__version__,
        },
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "load_average_at_start": load_at_start,
            "load_average_at_end": list(os.getloadavg()),
        },
        "total_seconds": time.perf_counter() - started,
    }


def _source_text(source: dict[str, Any]) -> str:
    commit = (source["commit"] or "unknown")[:10]
    changes = source["tuner_uncommitted_changes"]
    if changes is None:
        return f"from {source['tuner_package']}, checkout at {commit}"
    return f"at {commit}" + (" with uncommitted changes" if changes else "")


def _num(value: float | None, digits: int = 4) -> str:
    return "-" if value is None else f"{value:.{digits}g}"


def _worst(record: dict[str, Any] | None) -> str:
    if not record or record.get("certificate") is None:
        return "-"
    certificate = record["certificate"]
    if not certificate["stable"]:
        return "unstable"
    name, spec = min(certificate["specs"].items(), key=lambda item: item[1]["margin_db"])
    return f"{spec['margin_db']:.3g} ({name})"


def markdown(result: dict[str, Any]) -> str:
    rows = result["joints"]
    lines = [
        "# QFT design: tuner vs the direct multi-model NLP vs a certificate-only search\n",
        f"Regenerate: `{result['command']}` (date {result['date']}, search seed "
        f"{result['seeds']['search']}; {result['total_seconds']:.0f} s in all; load average "
        f"{result['machine']['load_average_at_start'][0]:.1f} at the start on "
        f"{result['machine']['cpus']} CPUs; tuner {_source_text(result['source'])}).\n",
        "PID `kp + ki/s + kd s` with prefilter `alpha/(s + alpha)`, least Kd, on each joint of "
        f"`{PROBLEM}`; every design judged by the full certificate (640 plants x 4000 "
        "frequencies). *tuner*: the default designer, best of "
        f"{result['options']['repeat']} wall times. *direct*: the same call with all 640 "
        f"certificate plants as template, {result['options']['direct_frequencies']} log-spaced "
        "design frequencies (plus band edges), one round. *search*: differential evolution on "
        "the certificate alone (cheaper certificate during the search, winner re-verified in "
        "full), the reference optimum. BLAS pinned to one thread.\n",
        "| joint | paper Kd | tuner Kd | tuner s (CPU s) | tuner status | direct Kd | direct s | "
        "direct status | direct/tuner time | search Kd | search s | certificate calls | "
        "tuner Kd / search Kd |",
        "| --- | ---: | ---: | ---: | --- | ---: | ---: | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        t, d, s = r["tuner"], r["direct"], r["search"]
        lines.append(
            f"| {r['loop']} | {_num(r['paper']['kd'])} | {_num(t['kd'])} | {t['seconds']:.3f} "
            f"({t['cpu_seconds']:.3f}) | "
            f"{t['status']} | {_num(d['kd'])} | {d['seconds']:.1f} | {d['status']} | "
            f"{r['speed_ratio_direct_over_tuner']:.0f}x | {_num(s['kd'])} | {s['seconds']:.0f} | "
            f"{s['certificate_calls']} + {s['full_certificate_calls']} | "
            f"{_num(r['kd_ratio_tuner_over_search'], 3)} |"
        )
    lines += ["", *_detail_tables(rows), "", *_findings(rows)]
    return "\n".join(lines) + "\n"


def _detail_tables(rows: list[dict[str, Any]]) -> list[str]:
    lines = [
        "Designer time split (s, the best run) and worst certificate margins (dB, spec):\n",
        "| joint | build | solve | prefilter | certificate | rounds | tuner worst margin | "
        "direct worst margin | search worst margin | paper worst margin |",
        "| --- | ---: | ---: | ---: | ---: | ---: | --- | --- | --- | --- |",
    ]
    for r in rows:
        timings = r["tuner"]["timings"]
        split = " | ".join(f"{timings.get(k, 0.0):.3f}" for k in ("build", "solve", "prefilter"))
        lines.append(
            f"| {r['loop']} | {split} | {timings.get('certificate', 0.0):.3f} | "
            f"{r['tuner']['rounds']} | {_worst(r['tuner'])} | {_worst(r['direct'])} | "
            f"{_worst(r['search'])} | {_worst(r['paper'])} |"
        )
    lines += [
        "",
        "Gains:\n",
        "| joint | design | kp | ki | kd | alpha |",
        "| --- | --- | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        for label in ("tuner", "direct", "search"):
            gains = r[label]["gains"] or {}
            values = " | ".join(_num(gains.get(n), 5) for n in NAMES)
            lines.append(f"| {r['loop']} | {label} | {values} |")
    return lines


def _findings(rows: list[dict[str, Any]]) -> list[str]:
    lines = []
    for r in rows:
        ratio = r["kd_ratio_tuner_over_search"]
        if ratio is None:
            verdict = "no certified search point to compare with"
        elif ratio < 1:
            verdict = "below the search"
        elif r["kd_within_2_percent"]:
            verdict = "within 2 % of the search"
        else:
            verdict = "**more than 2 % above** the search"
        speed = "under" if r["tuner_under_one_second"] else "**over**"
        s = r["search"]
        if s["kd"] is None:
            search = "found no point that passes the full certificate"
        elif s["winner_failed_full_certificate"]:
            search = "winner failed the full certificate, best certified member taken"
        else:
            search = "winner passed the full certificate"
        bound = (
            f", at the search's lower Kd bound {BOUNDS[2][0]:g} (the optimum may be lower still)"
            if s["kd_at_search_bound"]
            else ""
        )
        spread = s["final_population"]["kd_spread"]
        spread_text = f"{_num(spread['min'])} to {_num(spread['max'])}" if spread else "none"
        lines.append(
            f"- {r['loop']}: tuner Kd / search Kd = {_num(ratio, 4)} ({verdict}); "
            f"tuner {speed} one second ({r['tuner']['seconds']:.3f} s); search {search}{bound}; "
            f"{s['generations']} generations ({s['message'].rstrip('.')}), certified Kd of the "
            f"final population {spread_text}."
        )
        lines += _time_limit_note(r)
    return lines


def _time_limit_note(row: dict[str, Any]) -> list[str]:
    """The direct NLP's solver outcomes, with a warning when a solve stopped at the CPU-time
    limit (then the result depends on the machine's speed and load, not only on the problem)."""
    outcomes = row["direct"]["solves"]
    listed = "; ".join(
        f"{key} x{entry['solves']} ({entry['iterations'][0]}-{entry['iterations'][1]} iterations)"
        for key, entry in outcomes.items()
    )
    limit = DEFAULTS.search.ipopt["ipopt.max_cpu_time"]
    warning = (
        f" Some solves stopped at `ipopt.max_cpu_time` = {limit:g} s: the direct result can "
        "change with machine speed and load."
        if any("CpuTime" in key for key in outcomes)
        else ""
    )
    return [f"  - {row['loop']} direct, solvers: {listed}.{warning}"]


def source() -> dict[str, Any]:
    """Which tuner was measured: the checkout's commit, and whether tuner/ had local changes."""
    package = Path(tuner.__file__).resolve().parent

    def git(*arguments: str) -> str | None:
        try:
            done = subprocess.run(
                ["git", "-C", str(ROOT), *arguments], capture_output=True, text=True, check=True
            )
        except (OSError, subprocess.CalledProcessError):
            return None
        return done.stdout.strip()

    in_checkout = package == ROOT / "tuner"
    status = git("status", "--porcelain", "--", "tuner") if in_checkout else None
    return {
        "commit": git("rev-parse", "HEAD"),
        "tuner_package": str(package),
        "tuner_uncommitted_changes": None if status is None else bool(status),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--joints", nargs="+", default=list(JOINTS))
    parser.add_argument("--repeat", type=int, default=3, help="tuner runs per joint (best time)")
    parser.add_argument("--direct-frequencies", type=int, default=60)
    parser.add_argument("--popsize", type=int, default=8, help="DE population per variable")
    parser.add_argument("--maxiter", type=int, default=80, help="DE generations at most")
    parser.add_argument("--tol", type=float, default=1e-3, help="DE relative tolerance")
    parser.add_argument("--seed", type=int, default=SEED, help="DE seed")
    parser.add_argument("--search-samples", type=int, default=60, help="search certificate plants")
    parser.add_argument("--search-points", type=int, default=800, help="search certificate grid")
    parser.add_argument("--out", type=Path, help="folder for qft_design.{json,md}")
    args = parser.parse_args(argv)

    started, load_at_start = time.perf_counter(), list(os.getloadavg())
    problem = problem_mod.load(ROOT / PROBLEM)
    joints = [joint_result(problem.loop(name), args) for name in args.joints]
    result = {**manifest(args, started, load_at_start), "joints": joints}
    text = markdown(result)
    print(text)
    if args.out is not None:
        document = json.dumps(json_safe(result), indent=2) + "\n"
        files.write_text(args.out / "qft_design.json", document)
        files.write_text(args.out / "qft_design.md", text)
        print(f"wrote {args.out}/qft_design.{{json,md}}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
