"""Batch runs (``tuner batch PLAN.toml``): problems x loops x methods x option grids, in parallel.

A plan (TOML) names the problems (files or globs, relative to the plan), the loops (default: all),
the methods of :data:`tuner.bench.METHODS` (and ``reference``), the scoring's random plants and
seed, and a ``[grid]`` of values to combine::

    problems = ["../manipulator.toml"]
    methods = ["qft", "reference"]
    [grid]
    "qft.stability" = [1.2, 1.3]              # a key of the loop's table: every method
    [grid.qft]                                # values for one method only
    "qft.controller" = ["pid", "pid-filter"]
    "options.starts" = [2, 6]                 # a keyword of the designer's design() call

Every combination of the grid's values is one *variant*; a task is one (problem, loop, method,
variant), run by :func:`tuner.bench.run` and scored alike. ``options.*`` keys reach the designers
only (the reference designs take none); the other keys override the loop's table, so that the
methods given a shared key, the references included, are judged against the same specs.

Tasks run in a process pool (``workers``) or on a Dask cluster (``scheduler``: an address, or
``local`` for a :class:`dask.distributed.LocalCluster`); dask is imported only then. Each task's
records are written (atomically) as it finishes, into ``OUT/tasks/ID.json``, so an interrupted
batch resumes and skips the done tasks. The final records, tables and manifest are the benchmark
harness's (:mod:`tuner.bench`, :mod:`tuner.tables`).
"""

from __future__ import annotations

import concurrent.futures
import copy
import glob
import hashlib
import itertools
import json
import multiprocessing
import os
import sys
import time
import tomllib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tuner import __version__, files, settings
from tuner.errors import SpecError
from tuner.harness import bench
from tuner.report import tables
from tuner.spec import problem as problem_mod
from tuner.spec.problem import Problem

#: Grid keys with this prefix are designer keywords; every other key overrides the loop's table.
OPTION_PREFIX = "options."
#: The folder of the per-task records inside the output folder.
TASKS = "tasks"
#: ``scheduler`` value that starts a Dask LocalCluster.
LOCAL = "local"


@dataclass(frozen=True)
class Variant:
    """One combination of grid values: loop-table overrides and designer keywords."""

    overrides: tuple[tuple[str, Any], ...] = ()
    options: tuple[tuple[str, Any], ...] = ()

    def label(self) -> str:
        """``k=v, ...`` of every value, or the empty string for the plain problem."""
        return ", ".join(f"{k}={_text(v)}" for k, v in (*self.overrides, *self.options))


@dataclass(frozen=True)
class Task:
    """One unit of work, self-contained plain data (it is pickled to a worker process or node).

    ``problem_text`` is the problem file's TOML text, so that a worker needs no shared files.
    """

    problem_source: str
    problem_text: str
    loop: str
    method: str
    variant: Variant
    samples: int | None
    seed: int | None

    @property
    def key(self) -> dict[str, Any]:
        """What identifies the task (and its records) across runs: an edited problem file is
        another task (its records are made afresh on resume)."""
        return {
            "problem": self.problem_source,
            "problem_sha256": hashlib.sha256(self.problem_text.encode()).hexdigest(),
            "loop": self.loop,
            "method": self.method,
            "overrides": dict(self.variant.overrides),
            "options": dict(self.variant.options),
            "samples": self.samples,
            "seed": self.seed,
        }

    @property
    def id(self) -> str:
        """A stable short hash of :attr:`key` (the task's file name)."""
        text = json.dumps(self.key, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[: settings.BATCH_ID_LENGTH]


@dataclass(frozen=True)
class Plan:
    """A validated plan: its tasks, in problem, loop, method, variant order."""

    name: str
    source: str
    tasks: tuple[Task, ...]
    methods: tuple[str, ...]
    samples: int | None
    seed: int | None


# --- plan --------------------------------------------------------------------------------------


def load(path: str | Path) -> Plan:
    """Read and validate a plan file (TOML); every problem and variant is checked up front.

    Raises
    ------
    SpecError
        If the plan cannot be read, names no problem, an unknown or unavailable method, a loop a
        problem lacks, or a grid value a problem rejects.
    """
    path = Path(path)
    data = files.read_toml(path, "plan file")
    source = str(path)
    known = {"name", "description", "problems", "loops", "methods", "samples", "seed", "grid"}
    _reject_unknown(data, known, source, "")
    patterns = _string_list(data, "problems", source, required=True)
    problem_files = _expand(patterns, path.parent, source)
    methods = tuple(bench.choose(_string_list(data, "methods", source) or None))
    samples = _optional_int(data, "samples", source)
    seed = _optional_int(data, "seed", source)
    table = data.get("grid", {})
    if not isinstance(table, Mapping):
        raise SpecError("not a table", source=source, key="grid", got=table)
    strange = [k for k, v in table.items() if isinstance(v, Mapping) and k not in methods]
    if strange:
        raise SpecError(
            "a grid sub-table for a method not run",
            source=source,
            key=f"grid.{strange[0]}",
            expected=f"one of {list(methods)}",
        )
    variants = {method: grid(table, source, method) for method in methods}
    loops_wanted = _string_list(data, "loops", source)
    tasks = []
    for problem_file in problem_files:
        problem = problem_mod.load(problem_file)  # a bad file: its own located error
        text = problem_file.read_text(encoding="utf-8")
        # Named relative to the plan, so that a task's id does not depend on the working folder.
        relative = os.path.relpath(problem_file, path.parent)
        for loop in loops_wanted or list(problem.loops):
            problem.loop(loop)
            for method in methods:
                for variant in variants[method]:
                    # The references take no designer options: one task per override set.
                    kept = Variant(variant.overrides) if method == bench.REFERENCE else variant
                    task = Task(relative, text, loop, method, kept, samples, seed)
                    variant_problem(task)  # every grid value checked before anything runs
                    tasks.append(task)
    unique = tuple(dict((t.id, t) for t in tasks).values())
    name = data.get("name", path.stem)
    return Plan(str(name), source, unique, methods, samples, seed)


def grid(table: Mapping[str, Any], source: str, method: str) -> list[Variant]:
    """Every combination of a ``[grid]`` table's values for ``method``: the values of the shared
    keys and of the method's own sub-table ``[grid.METHOD]`` (a scalar is a one-value list)."""
    own = table.get(method, {})
    shared = {k: v for k, v in table.items() if not isinstance(v, Mapping)}
    axes = []
    for key, values in {**shared, **own}.items():
        where = f"grid.{method}.{key}" if key in own else f"grid.{key}"
        values = values if isinstance(values, list) else [values]
        if not values:
            raise SpecError("empty value list", source=source, key=where)
        axes.append([(key, v) for v in values])
    variants = []
    for combination in itertools.product(*axes):
        options = tuple((k[len(OPTION_PREFIX) :], v) for k, v in combination if _is_option(k))
        overrides = tuple((k, v) for k, v in combination if not _is_option(k))
        variants.append(Variant(overrides, options))
    return variants


def _is_option(key: str) -> bool:
    return key.startswith(OPTION_PREFIX)


def override(data: Mapping[str, Any], loop: str, values: Sequence[tuple[str, Any]]) -> dict:
    """A deep copy of problem ``data`` (parsed TOML) with dotted keys of ``loop``'s table set.

    ``("qft.stability", 1.2)`` sets ``loops.LOOP.qft.stability``; missing tables are created.
    """
    data = copy.deepcopy(dict(data))
    for dotted, value in values:
        table = data["loops"][loop]
        *parents, last = dotted.split(".")
        for part in parents:
            if not isinstance(table.get(part, {}), dict):
                raise SpecError(
                    f"cannot set {dotted!r}: {part!r} is not a table",
                    key=f"loops.{loop}.{dotted}",
                    got=table[part],
                )
            table = table.setdefault(part, {})
        table[last] = value
    return data


def variant_problem(task: Task) -> Problem:
    """The task's problem with its overrides applied (validated as a problem file is)."""
    data = tomllib.loads(task.problem_text)
    if not task.variant.overrides:
        return problem_mod.from_dict(data, source=task.problem_source)
    source = f"{task.problem_source} [{task.variant.label()}]"
    return problem_mod.from_dict(override(data, task.loop, task.variant.overrides), source=source)


# --- running -----------------------------------------------------------------------------------


def run_task(task: Task) -> dict[str, Any]:
    """Design and score one task (in whatever process runs it): its records as stored.

    A designer that fails or raises gives a record with that status (see :func:`tuner.bench.run`);
    nothing here raises for a failing design.
    """
    problem = variant_problem(task)
    options = {task.method: dict(task.variant.options)} if task.method != bench.REFERENCE else {}
    result = bench.run(
        problem, [task.method], options=options, samples=task.samples, seed=task.seed,
        loops=[task.loop],
    )  # fmt: skip
    label = task.variant.label()
    records = []
    for record in result.records:
        if label:
            record["design"] = f"{record['design']} [{label}]"
        record["variant"] = {
            "overrides": dict(task.variant.overrides),
            "options": dict(task.variant.options),
        }
        record["task"] = task.id
        records.append(files.json_safe(record))
    return {"task": task.key, "id": task.id, "records": records}


@dataclass
class Outcome:
    """What a batch run gave: every task's records (done earlier or now) and how it went."""

    records: list[dict[str, Any]]
    ran: int
    skipped: int
    seconds: float
    executor: str


def run(
    plan: Plan,
    out: str | Path,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    log: Callable[[str], None] = bench.silent,
) -> Outcome:
    """Run every task of ``plan`` not done yet, writing each one's records as it finishes.

    Parameters
    ----------
    plan
        The plan (:func:`load`).
    out
        Output folder; task records go to ``out/tasks/``.
    workers
        Parallel processes (or Dask workers of a local cluster).
    scheduler
        None for a process pool, ``"local"`` for a Dask LocalCluster, else a Dask scheduler
        address (``tcp://host:port``).
    resume
        Keep and skip the tasks done before; without it, an output folder holding task records
        is refused (nothing is overwritten by accident).

    Returns
    -------
    Outcome
        Every task's records in plan order.
    """
    if workers < 1:
        raise SpecError("--workers must be >= 1", got=workers)
    folder = Path(out) / TASKS
    done = _done(folder, plan)
    if done and not resume:
        raise SpecError(
            f"{len(done)} task record(s) of an earlier run are there",
            source=str(folder),
            expected="--resume to skip them, or another --out folder",
        )
    pending = [t for t in plan.tasks if t.id not in done]
    log(f"{len(plan.tasks)} task(s): {len(done)} done before, {len(pending)} to run")
    started = time.perf_counter()
    finished = 0
    executor = _executor_name(workers, scheduler)
    for result in _execute(pending, workers, scheduler):
        files.write_text(folder / f"{result['id']}.json", files.dumps(result))
        done[result["id"]] = result
        finished += 1
        log(f"[{finished}/{len(pending)}] {_summary(result)}")
    records = [r for t in plan.tasks for r in done[t.id]["records"]]
    return Outcome(records, finished, len(plan.tasks) - len(pending), _since(started), executor)


def _done(folder: Path, plan: Plan) -> dict[str, dict[str, Any]]:
    """Task records already in ``folder`` that belong to ``plan`` (others are left alone)."""
    wanted = {t.id for t in plan.tasks}
    done = {}
    for path in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        if path.stem in wanted:
            done[path.stem] = json.loads(path.read_text(encoding="utf-8"))
    return done


def _execute(tasks: Sequence[Task], workers: int, scheduler: str | None) -> Iterator[dict]:
    """Task results in the order they finish; pending work is cancelled if the caller stops."""
    if not tasks:
        return
    if scheduler is None and workers == 1:
        yield from map(run_task, tasks)  # in this process: no pool to start
    elif scheduler is None:
        yield from _pool(tasks, workers)
    else:
        yield from on_dask(run_task, tasks, workers, scheduler)


def _pool(tasks: Sequence[Task], workers: int) -> Iterator[dict]:
    # spawn: a fresh interpreter per worker (casadi and BLAS threads do not survive fork well).
    context = multiprocessing.get_context("spawn")
    pool = concurrent.futures.ProcessPoolExecutor(min(workers, len(tasks)), mp_context=context)
    try:
        futures = [pool.submit(run_task, task) for task in tasks]
        for future in concurrent.futures.as_completed(futures):
            yield future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def on_dask(
    function: Callable[[Any], Any], items: Sequence[Any], workers: int, scheduler: str
) -> Iterator[Any]:
    """``function`` of every item on a Dask cluster, results in the order they finish.

    ``scheduler`` is a scheduler address, or ``"local"`` for a LocalCluster of ``workers``
    single-threaded worker processes (closed at the end). Pending work is cancelled if the
    caller stops early (an error, Ctrl-C). dask is imported here only.
    """
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as exc:
        raise SpecError(
            f"--scheduler needs dask.distributed ({exc})",
            expected="pip install 'tuner[batch]'",
        ) from None
    cluster = None
    if scheduler == LOCAL:
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        )
    try:
        with Client(cluster if cluster is not None else scheduler) as client:
            futures = [client.submit(function, item, pure=False) for item in items]
            try:
                for future in as_completed(futures):
                    yield future.result()
            finally:
                client.cancel(futures)
    finally:
        if cluster is not None:
            cluster.close()


def _executor_name(workers: int, scheduler: str | None) -> str:
    if scheduler is None:
        return "this process" if workers == 1 else f"process pool, {workers} worker(s)"
    if scheduler == LOCAL:
        return f"dask LocalCluster, {workers} worker(s)"
    return f"dask scheduler {scheduler}"


def _summary(result: Mapping[str, Any]) -> str:
    key = result["task"]
    verdicts = []
    for record in result["records"]:
        verdict = record["status"] if "certified" not in record else (
            "certified" if record["certified"] else "not certified"
        )  # fmt: skip
        verdicts.append(f"{record['design']}: {verdict}")
    return f"{Path(key['problem']).name} {key['loop']}: " + "; ".join(verdicts)


def _since(started: float) -> float:
    return time.perf_counter() - started


# --- output ------------------------------------------------------------------------------------


def write(plan: Plan, outcome: Outcome, out: str | Path, *, command: str) -> list[Path]:
    """Write the records (JSON lines), the harness's tables, a manifest and a README into
    ``out``, every file atomically.

    Returns
    -------
    list of pathlib.Path
        The written files.
    """
    out = Path(out)
    text = bench.records_text(outcome.records)
    written = [files.write_text(out / bench.RECORDS, text)]
    stored = [json.loads(line) for line in text.splitlines()]
    for layout in tables.LAYOUTS:
        for fmt, suffix in tables.SUFFIXES.items():
            written.append(
                files.write_text(out / f"{layout}.{suffix}", tables.render(stored, fmt, layout))
            )
    manifest = {
        "tuner": __version__,
        "plan": plan.source,
        "command": command,
        "executor": outcome.executor,
        "methods": list(plan.methods),
        "samples": plan.samples,
        "seed": plan.seed,
        "tasks": [{"id": t.id, **t.key} for t in plan.tasks],
        "timings": {"run": outcome.seconds, "ran": outcome.ran, "skipped": outcome.skipped},
    }
    written.append(files.write_text(out / bench.MANIFEST, files.dumps(manifest)))
    written.append(files.write_text(out / bench.README, readme(plan, outcome, stored, command)))
    return written


def readme(plan: Plan, outcome: Outcome, records: Sequence[Mapping[str, Any]], command: str) -> str:
    """The output folder's README: how to regenerate it and the harness's summary table."""
    lines = [
        f"# Batch: {plan.name}",
        "",
        f"Regenerate with `{command}`; `--resume` skips the tasks whose records are in `tasks/`.",
        "The same plan gives the same records apart from `timings`.",
        "",
        f"{len(plan.tasks)} task(s) ({outcome.ran} run now, {outcome.skipped} done before) on "
        f"{outcome.executor}, {outcome.seconds:.1f} s.",
        "",
        "Files: `tasks/ID.json` (each task's records, written as it finished), `records.jsonl`",
        "(every record, in plan order), `summary`, `paper`, `versus` tables (`.md`, `.tex`,",
        "`.csv`), `manifest.json` (the tasks, options, executor, timings).",
        "",
        "## Summary",
        "",
        tables.render(records, "markdown", "summary"),
    ]
    return "\n".join(lines)


def progress(message: str) -> None:
    """A progress line on standard error (never on standard output)."""
    print(f"tuner: batch: {message}", file=sys.stderr, flush=True)


# --- validation helpers --------------------------------------------------------------------------


def _reject_unknown(data: Mapping[str, Any], known: set[str], source: str, prefix: str) -> None:
    unknown = sorted(set(data) - known)
    if unknown:
        raise SpecError(
            "unknown key",
            source=source,
            key=prefix + unknown[0],
            expected=f"one of {sorted(known)}",
        )


def _string_list(data: Mapping[str, Any], key: str, source: str, required: bool = False):
    value = data.get(key)
    if value is None:
        if required:
            raise SpecError("missing key", source=source, key=key)
        return []
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise SpecError(
            "wrong type", source=source, key=key, expected="a list of strings", got=value
        )
    return value


def _optional_int(data: Mapping[str, Any], key: str, source: str) -> int | None:
    value = data.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise SpecError(
            "wrong value", source=source, key=key, expected="an integer >= 0", got=value
        )
    return value


def _expand(patterns: Sequence[str], base: Path, source: str) -> list[Path]:
    """Problem files of ``patterns`` (relative to ``base``), each pattern matching at least one."""
    found: list[Path] = []
    for pattern in patterns:
        full = pattern if Path(pattern).is_absolute() else str(base / pattern)
        matches = sorted(Path(p) for p in glob.glob(full, recursive=True))
        if not matches:
            raise SpecError("no problem file matches", source=source, key="problems", got=pattern)
        found += [m for m in matches if m not in found]
    return found


def _text(value: Any) -> str:
    return json.dumps(value) if not isinstance(value, str) else value
