"""The benchmark harness (``tuner bench``): every design method on every loop, scored alike.

For each loop of a problem, each method of :data:`METHODS` designs a controller (``reference``
takes the loop's reference designs, e.g. the paper's), and every design is judged on the same
footing: the independent certificate and the step indices at the corners and over seeded random
plants (:func:`tuner.compare.row`, which runs :func:`tuner.verify.verify` and
:func:`tuner.evaluate.evaluate`), and the classical loop margins over the certificate's plants
(:func:`tuner.freq.margins.margins`). The result is a list of plain records, one per design, that
:mod:`tuner.tables` renders and :func:`write` stores with a manifest, tables and figures.

A method is a designer module with ``design(loop, **options) -> Design``, imported only when the
method runs; a module that cannot be imported makes its method unavailable (asked for by name,
that is an error that says why).
"""

from __future__ import annotations

import datetime
import importlib
import importlib.metadata
import json
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tuner import __version__, files, settings
from tuner.designers.base import Status
from tuner.designs import Design
from tuner.errors import SpecError
from tuner.harness import compare
from tuner.lti.margins import margins
from tuner.report import tables
from tuner.scoring.evaluate import evaluate
from tuner.spec.problem import Loop, Problem

#: The pseudo-method that stands for the loop's reference designs.
REFERENCE = "reference"
#: Packages whose versions the manifest records (absent ones are recorded as null).
PACKAGES = ("numpy", "scipy", "control", "casadi", "cvxpy", "clarabel", "slycot", "matplotlib")
#: Keys of a record that hold wall times: the only ones that differ between identical runs.
TIMING_KEYS = ("timings",)


@dataclass(frozen=True)
class Method:
    """A design method: the module whose ``design(loop, **options)`` returns a Design."""

    name: str
    module: str

    def unavailable(self) -> str | None:
        """Why the method cannot run here (its module does not import, or has no ``design``
        yet), or None."""
        try:
            module = importlib.import_module(self.module)
        except ImportError as exc:
            return f"module {self.module} cannot be imported ({exc})"
        if not callable(getattr(module, "design", None)):
            return f"module {self.module} has no design() yet"
        return None

    def design(self, problem: Problem, loop: Loop, options: Mapping[str, Any]) -> Design:
        """Design ``loop`` (``problem`` is there for methods that need more than the loop)."""
        return importlib.import_module(self.module).design(loop, **options)


#: The registry, in the order ``tuner bench`` runs the methods; a designer plugs in with a line.
METHODS: dict[str, Method] = {
    "qft": Method("qft", "tuner.designers.qft"),
    "hinf": Method("hinf", "tuner.designers.hinf"),
    "hinf-robust": Method("hinf-robust", "tuner.designers.hinf_robust"),
}


def available() -> dict[str, str | None]:
    """Every method name (``reference`` last) -> None if it can run, else why not."""
    found: dict[str, str | None] = {name: m.unavailable() for name, m in METHODS.items()}
    found[REFERENCE] = None
    return found


def choose(names: Sequence[str] | None) -> list[str]:
    """The methods to run: ``names`` (each must exist and be available) or every available one.

    Raises
    ------
    SpecError
        For an unknown method, or one whose module cannot be imported here.
    """
    status = available()
    if names is None:
        return [name for name, reason in status.items() if reason is None]
    chosen = []
    for name in names:
        if name not in status:
            raise SpecError(
                "unknown method", key="--methods", expected=f"one of {list(status)}", got=name
            )
        if status[name] is not None:
            ready = [n for n, reason in status.items() if reason is None]
            raise SpecError(
                f"method {name!r} is not available: {status[name]}",
                key="--methods",
                expected=f"one of the available methods {ready}",
            )
        if name not in chosen:
            chosen.append(name)
    return chosen


@dataclass
class Result:
    """What :func:`run` found: the records, the designs behind them and how the run went."""

    problem: Problem
    records: list[dict[str, Any]]
    designs: dict[str, dict[str, Design]]
    manifest: dict[str, Any]
    timings: dict[str, float] = field(default_factory=dict)


def silent(message: str) -> None:
    """A progress log that says nothing (the default of the functions that take one)."""


def run(
    problem: Problem,
    methods: Sequence[str] | None = None,
    *,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    samples: int | None = None,
    seed: int | None = None,
    loops: Sequence[str] | None = None,
    log: Callable[[str], None] = silent,
) -> Result:
    """Design every loop with every method and score every design alike.

    Parameters
    ----------
    problem
        The problem.
    methods
        Method names (default: every available one, see :func:`choose`).
    options
        Per method, keyword options of its ``design`` call (e.g. ``{"qft": {"starts": 2}}``).
    samples, seed
        Random plants of the step scoring and their seed (default: each loop's ``[evaluate]``).
    loops
        Loop names (default: all, in the problem's order).
    log
        Receives one progress line per step.

    Returns
    -------
    Result
        One record per (loop, design), in loop then method order (a method's designs in the
        order it gives them).
    """
    chosen = choose(methods)
    unknown = sorted(set(options or {}) - set(chosen))
    if unknown:
        raise SpecError("options for methods not run", expected=f"some of {chosen}", got=unknown)
    options = {name: dict((options or {}).get(name, {})) for name in chosen}
    selected = [problem.loop(name) for name in (loops or list(problem.loops))]
    started = time.perf_counter()
    records, designs = [], {}
    steps = len(selected) * len(chosen)
    step = 0
    design_seconds = score_seconds = 0.0
    for loop in selected:
        designs[loop.name] = {}
        for name in chosen:
            step += 1
            log(f"[{step}/{steps}] {loop.name}: {name} ...")
            for outcome in _designs(problem, loop, name, options.get(name, {})):
                design_seconds += outcome.seconds
                tic = time.perf_counter()
                head = {"problem": problem.name, "loop": loop.name, "design": outcome.label}
                if outcome.design is None:
                    record = {**head, "method": name, "status": outcome.status,
                              "diagnosis": outcome.diagnosis}  # fmt: skip
                elif outcome.design.status == Status.FAILED:
                    # The solver broke down: its controller is a placeholder, not a design.
                    record = {**head, "method": name, "status": outcome.design.status,
                              "diagnosis": outcome.design.info.get("diagnosis")}  # fmt: skip
                else:
                    record = {**head, **score(loop, outcome.design, name, samples, seed)}
                    designs[loop.name][outcome.label] = outcome.design
                record["timings"] = {"design": outcome.seconds, "score": time.perf_counter() - tic}
                score_seconds += record["timings"]["score"]
                records.append(record)
                log(f"[{step}/{steps}] {loop.name}: {outcome.label} {_verdict(record)}")
    timings = {
        "design": design_seconds,
        "score": score_seconds,
        "total": time.perf_counter() - started,
    }
    manifest = _manifest(problem, chosen, options, samples, seed, [loop.name for loop in selected])
    return Result(problem, records, designs, manifest, timings)


@dataclass(frozen=True)
class _Outcome:
    """One design a method gave for a loop, or why it gave none (``status`` skipped/failed)."""

    label: str
    design: Design | None
    seconds: float
    status: str = ""
    diagnosis: str = ""


def _designs(problem: Problem, loop: Loop, name: str, options: Mapping[str, Any]) -> list[_Outcome]:
    """What method ``name`` gives on ``loop``: one design, or every reference design."""
    if name == REFERENCE:
        return [_Outcome(ref, r.design(loop.name), 0.0) for ref, r in loop.references.items()]
    tic = time.perf_counter()
    try:
        design = METHODS[name].design(problem, loop, options)
    except SpecError as exc:
        # The loop lacks what the method needs (e.g. no [hinf] weights): a record, not an abort.
        return [_Outcome(name, None, time.perf_counter() - tic, "skipped", str(exc))]
    except Exception as exc:  # a crashing designer must not sink the other methods' results
        message = f"{type(exc).__name__}: {exc}"
        return [_Outcome(name, None, time.perf_counter() - tic, "failed", message)]
    return [_Outcome(name, design, time.perf_counter() - tic)]


def score(
    loop: Loop,
    design: Design,
    method: str,
    samples: int | None = None,
    seed: int | None = None,
) -> dict[str, Any]:
    """What one design is, its certificate, step indices and loop margins, as plain data.

    Keys: ``method``, ``status`` (the designer's), ``controller``, ``prefilter``, ``design_info``
    (the designer's scalar facts), ``diagnosis`` when there is one; then
    :func:`tuner.compare.row`'s ``gains``, ``hf_gain``, ``relative_degree``, ``certified``,
    ``stable``, ``margins_db``, ``hinf_norm`` (with weights), ``worst``, ``corners``, ``random``
    (``samples`` plants drawn with ``seed``, default the loop's; error ``error_signal``, the
    paper's ``F r - y`` for a prefiltered design); ``tracking``: the same step indices with the
    tracking error ``r - y`` for every design; and ``loop_margins`` (:func:`loop_margins`).
    """
    head: dict[str, Any] = {
        "method": method,
        "status": design.status,
        "controller": design.controller.to_dict(),
        "prefilter": design.prefilter.to_dict() if design.prefilter else None,
        "design_info": design_info(design),
    }
    if "diagnosis" in design.info:
        head["diagnosis"] = design.info["diagnosis"]
    row = compare.row(loop, method, design, random=samples, seed=seed)
    for key in ("loop", "design", "status"):
        row.pop(key)
    # The paper's convention scores a prefiltered design on F r - y (``worst``, ``corners``);
    # on the same footing for every design, the tracking error is r - y.
    tracking = evaluate(loop, design, random=samples, seed=seed, error="reference")
    same_footing = {"worst": compare.worst(tracking), **tracking.to_dict()}
    return {
        **head,
        **row,
        "error_signal": "F r - y" if design.prefilter is not None else "r - y",
        "tracking": same_footing,
        "loop_margins": loop_margins(loop, design),
    }


def design_info(design: Design) -> dict[str, Any]:
    """The designer's scalar facts about a design (its record's ``design_info``)."""
    return {
        k: v
        for k, v in design.info.items()
        if isinstance(v, (str, int, float, bool)) and k != "hf_gain"
    }


def loop_margins(loop: Loop, design: Design) -> dict[str, dict[str, Any]]:
    """Worst classical margins over the certificate's plant samples (nominal, corners, edges and
    ``settings.VERIFY_RANDOM_SAMPLES`` seeded random plants)."""
    samples = loop.plant.dense(settings.VERIFY_RANDOM_SAMPLES, settings.VERIFY_SEED)
    found = margins(loop.plant.evaluate(samples), design.controller)
    picks = {
        # The margins closest to instability: least in magnitude (a negative gain margin is a
        # lower one); the peaks: largest.
        "gain_margin_db": (found.gain_margin_db, found.gain_margin_frequency, np.argmin, True),
        "phase_margin_deg": (found.phase_margin_deg, found.phase_margin_frequency, np.argmin, True),
        "peak_sensitivity": (
            found.peak_sensitivity,
            found.peak_sensitivity_frequency,
            np.argmax,
            False,
        ),
        "peak_complementary": (
            found.peak_complementary,
            found.peak_complementary_frequency,
            np.argmax,
            False,
        ),
    }
    result = {}
    for name, (value, frequency, pick, by_magnitude) in picks.items():
        i = int(pick(np.abs(value) if by_magnitude else value))
        result[name] = {
            "value": float(value[i]),
            "frequency": float(frequency[i]),
            "parameters": samples.point(i),
        }
    return result


def _verdict(record: Mapping[str, Any]) -> str:
    if "certified" not in record:
        return f"{record['status'].upper()}: {record.get('diagnosis')}"
    verdict = "certified" if record["certified"] else "not certified"
    seconds = record["timings"]["design"]
    return f"{verdict} (design {seconds:.1f} s, scoring {record['timings']['score']:.1f} s)"


# --- manifest ----------------------------------------------------------------------------------


def _manifest(
    problem: Problem,
    methods: list[str],
    options: Mapping[str, Any],
    samples: int | None,
    seed: int | None,
    loops: list[str],
) -> dict[str, Any]:
    """Everything that fixes the records: versions, revision, seeds, options."""
    evaluate_settings = {
        name: {
            "horizon": problem.loop(name).evaluate.horizon,
            "random_plants": problem.loop(name).evaluate.samples if samples is None else samples,
            "seed": problem.loop(name).evaluate.seed if seed is None else seed,
        }
        for name in loops
    }
    return {
        "tuner": __version__,
        "python": platform.python_version(),
        "packages": {name: _version(name) for name in PACKAGES},
        "git": _git(),
        "problem": {"name": problem.name, "source": problem.source},
        "loops": loops,
        "methods": methods,
        "unavailable": {k: v for k, v in available().items() if v is not None},
        "options": options,
        "seeds": {
            "evaluate": evaluate_settings,
            "certificate": {
                "random_plants": settings.VERIFY_RANDOM_SAMPLES,
                "seed": settings.VERIFY_SEED,
            },
            "qft": settings.QFT_SEED,
        },
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "processor": platform.machine()},
    }


def _version(package: str) -> str | None:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None


def _git() -> dict[str, Any] | None:
    """The checkout's revision and whether it has uncommitted changes (None outside git)."""
    here = Path(__file__).resolve().parent

    def git(*argv: str) -> str:
        done = subprocess.run(
            ["git", *argv], cwd=here, capture_output=True, text=True, check=True, timeout=30
        )
        return done.stdout.strip()

    try:
        return {"revision": git("rev-parse", "HEAD"), "dirty": bool(git("status", "--porcelain"))}
    except (OSError, subprocess.SubprocessError):
        return None


# --- output ------------------------------------------------------------------------------------

#: Files :func:`write` puts in the output folder (figures go into ``figures/``).
RECORDS, MANIFEST, README = "records.jsonl", "manifest.json", "README.md"


def records_text(records: Sequence[Mapping[str, Any]]) -> str:
    """JSON lines: one strict-JSON record per line (non-finite numbers as null)."""
    return "".join(
        json.dumps(files.json_safe(r), allow_nan=False, separators=(",", ":")) + "\n"
        for r in records
    )


def write(
    result: Result,
    out: str | Path,
    *,
    command: str,
    plots: bool = True,
    log: Callable[[str], None] = silent,
) -> list[Path]:
    """Write records, manifest, tables (Markdown, LaTeX, CSV; paper and summary layouts),
    figures and a README into ``out``; every file atomically.

    Returns
    -------
    list of pathlib.Path
        The written files.
    """
    out = Path(out)
    tic = time.perf_counter()
    written, stored = write_records(out, RECORDS, result.records, tables.LAYOUTS)
    result.timings["tables"] = time.perf_counter() - tic
    if plots:
        tic = time.perf_counter()
        written += _figures(result, out / "figures", log)
        result.timings["plots"] = time.perf_counter() - tic
    manifest = {**result.manifest, "command": command, "timings": result.timings}
    written.append(files.write_text(out / MANIFEST, files.dumps(manifest)))
    written.append(files.write_text(out / README, readme(result, stored, command)))
    return written


def write_records(
    out: Path, name: str, records: Sequence[Mapping[str, Any]], layouts: Sequence[str]
) -> tuple[list[Path], list[dict[str, Any]]]:
    """Write ``records`` as JSON lines to ``out/name`` and each layout's table as
    ``out/LAYOUT.{md,tex,csv}``, atomically; the written files and the records as stored.

    The tables are rendered from the records as stored (infinities read back as null), so that
    they are exactly what ``tuner table`` renders from the file.
    """
    text = records_text(records)
    written = [files.write_text(out / name, text)]
    stored = [json.loads(line) for line in text.splitlines()]
    for layout in layouts:
        for fmt, suffix in tables.SUFFIXES.items():
            rendered = tables.render(stored, fmt, layout)
            written.append(files.write_text(out / f"{layout}.{suffix}", rendered))
    return written, stored


def _figures(result: Result, folder: Path, log: Callable[[str], None]) -> list[Path]:
    from tuner.report import plot

    written = []
    for loop_name, designs in result.designs.items():
        if designs:
            log(f"figures: {loop_name} step responses")
            loop = result.problem.loop(loop_name)
            written.append(plot.method_steps(loop, designs, folder / f"steps_{loop_name}.png"))
    written.append(plot.bench_summary(result.records, folder / "summary.png"))
    return written


def readme(result: Result, records: Sequence[Mapping[str, Any]], command: str) -> str:
    """The output folder's README: how to regenerate it, how long each stage took, what beat
    what (the summary and the head-to-head tables of ``records``, as stored)."""
    t = result.timings
    per_design = [
        f"{r['loop']} {r['design']} {r['timings']['design']:.1f} s"
        for r in records
        if r["method"] != REFERENCE
    ]
    lines = [
        f"# Benchmark: {result.problem.name}",
        "",
        f"Regenerate with `{command}` (or `make demo`); the same seeds give the same records",
        "apart from `timings` (and the manifest's date).",
        "",
        f"Stages of this run: designs {t['design']:.1f} s ({', '.join(per_design) or 'none'}), "
        f"scoring {t['score']:.1f} s (certificate, step indices, margins of "
        f"{len(records)} designs), tables {t.get('tables', 0.0):.1f} s, figures "
        f"{t.get('plots', 0.0):.1f} s. Methods: {', '.join(result.manifest['methods'])}"
        + _unavailable_text(result.manifest["unavailable"])
        + ".",
        "",
        "Files: `records.jsonl` (one record per design), `manifest.json` (versions, revision,",
        "seeds, options, date, timings), `summary.{md,tex,csv}` (one row per loop x design),",
        "`paper.{md,tex,csv}` (ISE/IAE/ITAE at the corners, the paper's Tables II/III layout),",
        "`versus.{md,tex,csv}` (each design against each reference), `figures/`.",
        "`tuner table records.jsonl --format latex --layout summary` re-renders a table.",
        "",
        "## What beat what",
        "",
        *tables.verdicts(records),
        "",
        "## Summary",
        "",
        tables.render(records, "markdown", "summary"),
        "## Head to head (ratio ours / reference)",
        "",
        tables.render(records, "markdown", "versus"),
    ]
    return "\n".join(lines)


def _unavailable_text(unavailable: Mapping[str, str]) -> str:
    if not unavailable:
        return ""
    return " (not available here: " + "; ".join(f"{k}: {v}" for k, v in unavailable.items()) + ")"


def comparable(record: Mapping[str, Any]) -> dict[str, Any]:
    """A record as stored (non-finite numbers as None) without its wall times: what identical
    runs must agree on."""
    return files.json_safe({k: v for k, v in record.items() if k not in TIMING_KEYS})


def progress(message: str) -> None:
    """A progress line on standard error (never on standard output)."""
    print(f"tuner: bench: {message}", file=sys.stderr, flush=True)
