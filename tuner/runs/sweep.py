"""Hyperparameter sweeps (``tuner sweep SPACE.toml``): an optuna study over design choices.

A space file (TOML) names one loop of one problem, the design method, the objectives and the
search space::

    problem = "../manipulator.toml"
    loop = "joint1"
    method = "qft"
    [fixed]                        # values every trial takes (addressed as in [space])
    "options.descend" = false
    "qft.objective.hf-gain" = 1.0
    [objectives]                   # columns of the benchmark's summary table -> direction
    itae = "minimize"
    peak_effort = "minimize"
    [space."qft.controller"]       # a key of the loop's table in the problem file ...
    choices = ["pid", "pid-filter"]
    [space."qft.objective.crossover"]
    float = [0.01, 1.0]
    log = true
    [space."options.starts"]       # ... or, prefixed "options.", a designer keyword
    int = [1, 4]

Each trial designs the loop with the sampled values (:func:`tuner.batch.override`), scores it as
the benchmark harness does (:func:`tuner.bench.run`), and reports the objectives read off the
record by the summary table's own column getters (:func:`tuner.tables.summary`). Only certified
designs are feasible: an uncertified one keeps its true scores and is marked infeasible through
optuna's constraints (``trial.set_constraint``; the constraint is the certificate's worst
violation in dB). A trial whose designer raises or whose solver fails is a failed trial with the
reason in its ``failure`` attribute; the sweep goes on.

Storage: a SQLite file in the output folder by default, or any optuna RDB URL (PostgreSQL to share
one study among machines). Several processes (``workers``) or Dask workers (``scheduler``) run
trials on the same study at once; a re-run with the same study name resumes it. optuna is
imported here only, and only when a sweep runs.
"""

from __future__ import annotations

import contextlib
import json
import math
import multiprocessing
import os
import socket
import sys
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tuner import files, settings
from tuner.errors import SpecError
from tuner.harness import bench
from tuner.report import tables
from tuner.runs.batch import OPTION_PREFIX, Task, Variant, on_dask, variant_problem
from tuner.spec import problem as problem_mod

if TYPE_CHECKING:
    import optuna

#: Samplers a space may name (both honour optuna's constraints).
SAMPLERS = ("tpe", "nsga2")
DIRECTIONS = ("minimize", "maximize")
#: The database file of the default storage, inside the output folder.
DATABASE = "study.db"
#: Trial attributes this module writes.
FAILURE, RESULT, WORKER = "failure", "result", "worker"
#: Failure reasons of trials cut short, not failed: they do not count towards ``--trials``.
UNCOUNTED = ("lost", "interrupted")


@dataclass(frozen=True)
class Param:
    """One dimension of the search space: a float or int range (``log`` scale), or choices."""

    key: str
    kind: str  # "float", "int" or "categorical"
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: tuple[Any, ...] = ()

    def suggest(self, trial: optuna.Trial) -> Any:
        """The trial's value of this parameter."""
        if self.kind == "float":
            return trial.suggest_float(self.key, self.low, self.high, log=self.log)
        if self.kind == "int":
            return trial.suggest_int(self.key, int(self.low), int(self.high), log=self.log)
        return trial.suggest_categorical(self.key, list(self.choices))


@dataclass(frozen=True)
class Space:
    """A validated space file: what to design, what to minimise, over which choices."""

    name: str
    source: str
    problem_source: str
    problem_text: str
    loop: str
    method: str
    fixed: tuple[tuple[str, Any], ...]
    objectives: tuple[tuple[str, str], ...]
    params: tuple[Param, ...]
    samples: int | None
    seed: int | None
    sampler: str
    sampler_seed: int
    trials: int
    #: The space file's content as canonical JSON (comments and layout left out): what a study
    #: made from it records, so that a resume from another space is refused.
    identity: str = field(repr=False, default="")

    @property
    def directions(self) -> list[str]:
        """``minimize`` / ``maximize`` of each objective, in order."""
        return [direction for _, direction in self.objectives]

    def task(self, values: Mapping[str, Any]) -> Task:
        """The batch task of one trial: the fixed and sampled values, split into loop-table
        overrides and designer options."""
        every = {**dict(self.fixed), **values}
        overrides = tuple((k, v) for k, v in every.items() if not k.startswith(OPTION_PREFIX))
        options = tuple(
            (k[len(OPTION_PREFIX) :], v) for k, v in every.items() if k.startswith(OPTION_PREFIX)
        )
        variant = Variant(overrides, options)
        return Task(
            self.problem_source, self.problem_text, self.loop, self.method, variant, self.samples,
            self.seed,
        )  # fmt: skip


# --- space file --------------------------------------------------------------------------------


def objective_columns() -> dict[str, tables.Column]:
    """The numeric columns of the benchmark's summary table, by key: the objectives a space may
    name (read off a record exactly as the tables read them)."""
    return {c.key: c for c in tables.summary([]).columns if c.numeric}


def load(path: str | Path) -> Space:
    """Read and validate a space file (TOML); the problem and one trial's worth of values are
    checked up front.

    Raises
    ------
    SpecError
        For a missing or unknown key, a bad range, an unknown objective, method or sampler.
    """
    path = Path(path)
    source = str(path)
    data = files.read_toml(path, "space file")
    known = {
        "name", "description", "problem", "loop", "method", "fixed", "objectives", "space",
        "samples", "seed", "sampler", "trials",
    }  # fmt: skip
    unknown = sorted(set(data) - known)
    if unknown:
        raise SpecError(
            "unknown key", source=source, key=unknown[0], expected=f"one of {sorted(known)}"
        )
    problem_file = _string(data, "problem", source)
    problem_path = (
        Path(problem_file) if Path(problem_file).is_absolute() else path.parent / problem_file
    )
    problem = problem_mod.load(problem_path)
    loop = _string(data, "loop", source)
    problem.loop(loop)
    method = data.get("method", "qft")
    if method == bench.REFERENCE or method not in bench.METHODS:
        raise SpecError(
            "unknown method",
            source=source,
            key="method",
            expected=f"one of {list(bench.METHODS)}",
            got=method,
        )
    bench.choose([method])
    objectives = _objectives(data.get("objectives"), source)
    params = _params(data.get("space"), source)
    sampler = data.get("sampler", {})
    if not isinstance(sampler, Mapping) or set(sampler) - {"kind", "seed"}:
        raise SpecError(
            "wrong sampler table",
            source=source,
            key="sampler",
            expected="{kind, seed}",
            got=sampler,
        )
    kind = sampler.get("kind", "tpe")
    if kind not in SAMPLERS:
        raise SpecError(
            "unknown sampler",
            source=source,
            key="sampler.kind",
            expected=f"one of {list(SAMPLERS)}",
            got=kind,
        )
    fixed = data.get("fixed", {})
    if not isinstance(fixed, Mapping):
        raise SpecError("not a table", source=source, key="fixed", got=fixed)
    space = Space(
        name=str(data.get("name", path.stem)),
        source=source,
        problem_source=str(problem_path),
        problem_text=problem_path.read_text(encoding="utf-8"),
        loop=loop,
        method=method,
        fixed=tuple(fixed.items()),
        objectives=objectives,
        params=params,
        samples=_count(data, "samples", source, None),
        seed=_count(data, "seed", source, None),
        sampler=kind,
        sampler_seed=_count(sampler, "seed", source, settings.SWEEP_SEED, where="sampler.seed"),
        trials=_count(data, "trials", source, settings.SWEEP_TRIALS),
        identity=json.dumps(data, sort_keys=True),
    )
    # One value of every dimension (its low end, its first choice) must make a valid problem.
    variant_problem(space.task({p.key: p.choices[0] if p.choices else p.low for p in params}))
    return space


def _string(data: Mapping[str, Any], key: str, source: str) -> str:
    value = data.get(key)
    if not isinstance(value, str) or not value:
        raise SpecError("missing or not a string", source=source, key=key, got=value)
    return value


def _count(
    data: Mapping[str, Any], key: str, source: str, default: int | None, *, where: str = ""
) -> int | None:
    """An integer >= 0 at ``key`` (``where``: its dotted path, default ``key``), or ``default``."""
    value = data.get(key, default)
    if value is default:
        return value
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise SpecError(
            "wrong value", source=source, key=where or key, expected="an integer >= 0", got=value
        )
    return value


def _objectives(table: object, source: str) -> tuple[tuple[str, str], ...]:
    columns = objective_columns()
    if not isinstance(table, Mapping) or not table:
        raise SpecError(
            "a sweep needs objectives",
            source=source,
            key="objectives",
            expected="a table column -> minimize|maximize",
        )
    for name, direction in table.items():
        if name not in columns:
            raise SpecError(
                "unknown objective",
                source=source,
                key=f"objectives.{name}",
                expected=f"one of {sorted(columns)}",
            )
        if direction not in DIRECTIONS:
            raise SpecError(
                "wrong direction",
                source=source,
                key=f"objectives.{name}",
                expected=f"one of {list(DIRECTIONS)}",
                got=direction,
            )
    return tuple(table.items())


def _params(table: object, source: str) -> tuple[Param, ...]:
    if not isinstance(table, Mapping) or not table:
        raise SpecError(
            "a sweep needs a search space",
            source=source,
            key="space",
            expected="a table of dimensions",
        )
    params = []
    for key, spec in table.items():
        where = f"space.{key}"
        kinds = [k for k in ("float", "int", "choices") if isinstance(spec, Mapping) and k in spec]
        if len(kinds) != 1 or set(spec) - {"float", "int", "choices", "log"}:
            raise SpecError(
                "a dimension is one of float = [low, high], int = [low, high] or "
                "choices = [...] (and log)",
                source=source,
                key=where,
                got=spec,
            )
        kind = kinds[0]
        if kind == "choices":
            choices = spec["choices"]
            if (
                not isinstance(choices, list)
                or not choices
                or not all(isinstance(c, (str, int, float, bool)) for c in choices)
            ):
                raise SpecError(
                    "wrong choices",
                    source=source,
                    key=where,
                    expected="a non-empty list of strings or numbers",
                    got=choices,
                )
            params.append(Param(key, "categorical", choices=tuple(choices)))
            continue
        bounds, log = spec[kind], spec.get("log", False)
        numbers = (
            isinstance(bounds, list)
            and len(bounds) == 2
            and all(isinstance(b, (int, float)) and not isinstance(b, bool) for b in bounds)
        )
        if (
            not numbers
            or not bounds[0] < bounds[1]
            or (kind == "int" and not all(isinstance(b, int) for b in bounds))
        ):
            raise SpecError(
                "wrong range",
                source=source,
                key=f"{where}.{kind}",
                expected=f"[low, high], low < high ({kind}s)",
                got=bounds,
            )
        if not isinstance(log, bool) or (log and bounds[0] <= 0):
            raise SpecError(
                "wrong log scale",
                source=source,
                key=f"{where}.log",
                expected="true with low > 0, or false",
                got=log,
            )
        params.append(Param(key, "float" if kind == "float" else "int", bounds[0], bounds[1], log))
    return tuple(params)


# --- one trial ---------------------------------------------------------------------------------


class TrialFailed(Exception):
    """A trial that gave no design to score (the designer raised or its solver failed)."""


def evaluate(space: Space, values: Mapping[str, Any]) -> dict[str, Any]:
    """Design and score one point of the space, as plain JSON data.

    Returns
    -------
    dict
        ``values`` (one per objective, in order; inf where unbounded), ``certified``,
        ``violation_db`` (0 for a certified design, else how far the certificate fails),
        ``design`` (the design record) and ``scores`` (every summary-table quantity).

    Raises
    ------
    TrialFailed
        With the reason, when the method gave no design (it raised, its solver failed, or the
        values make an invalid problem).
    """
    task = space.task(values)
    try:
        problem = variant_problem(task)
    except SpecError as exc:
        raise TrialFailed(f"invalid problem: {exc}") from None
    result = bench.run(
        problem, [space.method], options={space.method: dict(task.variant.options)},
        samples=space.samples, seed=space.seed, loops=[space.loop],
    )  # fmt: skip
    record = result.records[0]
    if "certified" not in record:  # a designer that raised, or whose solver failed
        raise TrialFailed(f"{record['status']}: {record.get('diagnosis')}")
    columns = objective_columns()
    found = []
    for name, _ in space.objectives:
        value = columns[name].get(record)
        if value is None:
            raise TrialFailed(f"objective {name!r} is not defined for this design")
        found.append(float(value))
    design = result.designs[space.loop][record["design"]]
    return {
        "values": found,
        "certified": bool(record["certified"]),
        "violation_db": _violation(record),
        "design": {"problem": problem.name, **design.to_dict()},
        "scores": files.json_safe({k: c.get(record) for k, c in columns.items()}),
    }


def _violation(record: Mapping[str, Any]) -> float:
    """0 for a certified design; else the worst certificate margin's shortfall (dB), or
    ``settings.SWEEP_UNMEASURED_VIOLATION_DB`` where no margin measures it (instability)."""
    if record["certified"]:
        return 0.0
    margins = [m for m in record["margins_db"].values() if m is not None and math.isfinite(m)]
    worst = min(margins, default=0.0)
    return -worst if worst < 0 else settings.SWEEP_UNMEASURED_VIOLATION_DB


# --- storage and study -------------------------------------------------------------------------


def default_storage(out: str | Path) -> str:
    """The SQLite URL of the study file in the output folder (a relative folder stays relative,
    to the working folder of every process of the sweep)."""
    return f"sqlite:///{Path(out) / DATABASE}"


def _storage(url: str) -> optuna.storages.RDBStorage:
    import optuna

    engine: dict[str, Any] = {}
    if url.startswith("sqlite"):
        Path(url.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
        engine["connect_args"] = {"timeout": settings.SWEEP_SQLITE_TIMEOUT}
    else:
        engine["pool_pre_ping"] = True
    try:
        with warnings.catch_warnings():
            # The heartbeat is "experimental" in optuna; it is what fails killed trials.
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return optuna.storages.RDBStorage(
                url,
                engine_kwargs=engine,
                heartbeat_interval=settings.SWEEP_HEARTBEAT,
                grace_period=settings.SWEEP_GRACE,
            )
    except Exception as exc:  # sqlalchemy: bad URL, missing driver, server down
        raise SpecError(
            f"cannot open the storage ({type(exc).__name__}: {exc})",
            key="--storage",
            got=redact(url),
        ) from None


def redact(url: str) -> str:
    """``url`` with any password hidden."""
    from sqlalchemy.engine import make_url

    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:
        return "<unparseable URL>"


def _sampler(space: Space, seed: int) -> optuna.samplers.BaseSampler:
    import optuna

    if space.sampler == "nsga2":
        return optuna.samplers.NSGAIISampler(population_size=settings.SWEEP_POPULATION, seed=seed)
    return optuna.samplers.TPESampler(
        n_startup_trials=settings.SWEEP_STARTUP_TRIALS, seed=seed, multivariate=True
    )


def open_study(space: Space, storage: str, *, seed: int | None = None) -> optuna.Study:
    """Create the study or load it (a re-run resumes); one made from another space is refused."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        study_name=space.name,
        storage=_storage(storage),
        directions=space.directions,
        sampler=_sampler(space, space.sampler_seed if seed is None else seed),
        load_if_exists=True,
    )
    if [d.name.lower() for d in study.directions] != space.directions:
        raise SpecError(
            f"study {space.name!r} exists with other objectives",
            expected=str(space.directions),
            got=[d.name.lower() for d in study.directions],
        )
    made_from = study.user_attrs.get("space")
    if made_from is None:
        study.set_user_attr("space", space.identity)
        study.set_user_attr("objectives", [name for name, _ in space.objectives])
    elif made_from != space.identity:
        raise SpecError(
            f"study {space.name!r} in this storage was made from a different space file",
            source=space.source,
            expected="the same space file to resume, or another name",
        )
    return study


def load_study(name: str, storage: str) -> optuna.Study:
    """An existing study (for :func:`summary` and :func:`report`)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        return optuna.load_study(study_name=name, storage=_storage(storage))
    except KeyError:
        names = [s.study_name for s in optuna.get_all_study_summaries(_storage(storage))]
        raise SpecError(
            f"no study {name!r} in the storage", got=redact(storage), expected=f"one of {names}"
        ) from None


# --- running -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    """What one worker process needs (plain data: it is pickled to a process or a Dask node)."""

    space: Space
    storage: str
    trials: int
    timeout: float | None
    index: int
    quiet: bool = False


def work(job: Job) -> int:
    """Run trials on the shared study until it has ``job.trials`` or the timeout passes.

    Returns the number of trials this worker finished.
    """
    probe = open_study(job.space, job.storage)
    reap(probe)
    # A seed of its own: other workers, and earlier runs of this study, drew with other seeds.
    entropy = [job.space.sampler_seed, job.index, len(probe.trials)]
    seed = int(np.random.SeedSequence(entropy).generate_state(1)[0])
    study = open_study(job.space, job.storage, seed=seed)
    if _taken(study) >= job.trials:
        return 0
    finished = [0]

    def objective(trial: optuna.Trial) -> list[float]:
        trial.set_user_attr(
            WORKER, {"host": socket.gethostname(), "pid": os.getpid(), "index": job.index}
        )
        values = {p.key: p.suggest(trial) for p in job.space.params}
        try:
            found = evaluate(job.space, values)
        except TrialFailed as exc:
            trial.set_user_attr(FAILURE, str(exc))
            raise
        except KeyboardInterrupt:
            trial.set_user_attr(FAILURE, "interrupted: Ctrl-C")
            raise
        except Exception as exc:  # a crash in scoring must not end the sweep either
            trial.set_user_attr(FAILURE, f"{type(exc).__name__}: {exc}")
            raise TrialFailed(str(exc)) from exc
        trial.set_user_attr(RESULT, found)
        trial.set_constraint("certificate", found["violation_db"])
        return found["values"]

    def after(study: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
        finished[0] += 1
        if not job.quiet:
            progress(_trial_line(study, trial, job.space))
        if _taken(study) >= job.trials:
            study.stop()

    study.optimize(
        objective, timeout=job.timeout, callbacks=[after], catch=(TrialFailed,),
        gc_after_trial=False,
    )  # fmt: skip
    return finished[0]


def _taken(study: optuna.Study) -> int:
    """Trials that count towards the target: finished ones (complete, or failed for a reason)
    and those running now in other workers; a trial cut short (killed, Ctrl-C) does not.

    A running trial counts once its worker has announced itself (its first act): one killed
    before that is lost, yet stays running until the heartbeat's grace period fails it. Not
    counting it for the milliseconds a live one takes to announce itself can at worst start one
    trial too many, as two workers asking for the last trial at once can anyway.
    """
    from optuna.trial import TrialState

    count = 0
    for trial in study.get_trials(deepcopy=False):
        failed = trial.state == TrialState.FAIL and FAILURE in trial.user_attrs
        running = trial.state == TrialState.RUNNING and WORKER in trial.user_attrs
        if trial.state == TrialState.COMPLETE or running or (failed and not _lost(trial)):
            count += 1
    return count


def _lost(trial: optuna.trial.FrozenTrial) -> bool:
    """Whether a failed trial was cut short (killed, Ctrl-C) rather than failing by itself."""
    return str(trial.user_attrs.get(FAILURE, "")).startswith(UNCOUNTED)


def reap(study: optuna.Study) -> int:
    """Fail the running trials whose process on this machine is gone (killed), with the reason.

    Trials of other machines are left to the heartbeat: optuna fails them once they have been
    silent for ``settings.SWEEP_GRACE`` seconds. Returns the number of trials reaped here.
    """
    from optuna.exceptions import UpdateFinishedTrialError
    from optuna.trial import TrialState

    host = socket.gethostname()
    reaped = 0
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        worker = trial.user_attrs.get(WORKER)
        if not worker or worker.get("host") != host or _alive(worker.get("pid")):
            continue
        reason = f"lost: process {worker['pid']} on {host} ended before the trial finished"
        try:
            study._storage.set_trial_user_attr(trial._trial_id, FAILURE, reason)
            study._storage.set_trial_state_values(trial._trial_id, state=TrialState.FAIL)
            reaped += 1
        except UpdateFinishedTrialError:
            pass  # another process reaped it first
    return reaped


def _alive(pid: object) -> bool:
    if not isinstance(pid, int):
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def run(
    space: Space,
    storage: str,
    *,
    trials: int | None = None,
    timeout: float | None = None,
    workers: int = 1,
    scheduler: str | None = None,
) -> float:
    """Run the sweep: ``workers`` processes (or Dask workers) on one study until it holds
    ``trials`` trials (default: the space's) or ``timeout`` seconds pass. Returns the seconds.

    One worker runs in this process; more run in spawned processes (or on the Dask cluster),
    each with its own connection to the storage.
    """
    if workers < 1:
        raise SpecError("--workers must be >= 1", got=workers)
    target = space.trials if trials is None else trials
    open_study(space, storage)  # fails early on a bad storage or a different space
    jobs = [Job(space, storage, target, timeout, i) for i in range(workers)]
    started = time.perf_counter()
    if scheduler is not None:
        list(on_dask(work, jobs, len(jobs), scheduler))
    elif workers == 1:
        work(jobs[0])
    else:
        _on_processes(jobs)
    return time.perf_counter() - started


def _on_processes(jobs: Sequence[Job]) -> None:
    # spawn: a fresh interpreter per worker (casadi and BLAS threads do not survive fork well).
    context = multiprocessing.get_context("spawn")
    processes = [
        context.Process(target=_worker, args=(job,), name=f"tuner-sweep-{job.index}")
        for job in jobs
    ]
    for process in processes:
        process.start()
    try:
        for process in processes:
            process.join()
    except KeyboardInterrupt:
        # Ctrl-C reached the workers too (one process group): each marks its running trial
        # interrupted and exits; wait for that, so that no trial is left running.
        for process in processes:
            process.join()
        raise


def _worker(job: Job) -> None:
    """A worker process's body: :func:`work`, with Ctrl-C a quiet exit (the trial is recorded)."""
    with contextlib.suppress(KeyboardInterrupt):
        work(job)


# --- reporting ---------------------------------------------------------------------------------


def rows(study: optuna.Study) -> list[dict[str, Any]]:
    """One plain row per trial: number, state, objective values, params, certified, failure."""
    names = study.user_attrs.get("objectives") or [
        f"value{i}" for i in range(len(study.directions))
    ]
    found = []
    for trial in study.get_trials(deepcopy=False):
        result = trial.user_attrs.get(RESULT, {})
        state = trial.state.name.lower()
        failure = trial.user_attrs.get(FAILURE)
        if state == "fail" and failure is None:
            failure = "lost: its process stopped beating (killed?) before the trial finished"
        row = {
            "trial": trial.number,
            "state": state,
            "certified": result.get("certified"),
            "violation_db": result.get("violation_db"),
            **{name: (trial.values[i] if trial.values else None) for i, name in enumerate(names)},
            **{f"param {k}": v for k, v in trial.params.items()},
            "seconds": trial.duration.total_seconds() if trial.duration else None,
            "worker": (trial.user_attrs.get(WORKER) or {}).get("index"),
            "failure": failure,
        }
        found.append(row)
    return found


def best(study: optuna.Study) -> list[optuna.trial.FrozenTrial]:
    """The feasible (certified) Pareto-optimal trials (one objective: the best one), by number."""
    return sorted(study.best_trials, key=lambda t: t.number)


def report(study: optuna.Study, out: str | Path, *, command: str, storage: str) -> list[Path]:
    """Write the trials table (CSV), the best designs (JSON records), the optimisation history
    and Pareto front (PNG) and a Markdown summary into ``out``, every file atomically."""
    from tuner.report import plot

    out = Path(out)
    table = rows(study)
    names = study.user_attrs.get("objectives") or []
    written = [files.write_text(out / "trials.csv", _csv(table))]
    winners = best(study)
    for trial in winners:
        record = {
            **trial.user_attrs[RESULT]["design"],
            "trial": trial.number,
            "params": trial.params,
            "objectives": dict(zip(names, trial.values, strict=True)),
        }
        written.append(
            files.write_text(out / "best" / f"trial-{trial.number:04d}.json", files.dumps(record))
        )
    directions = [d.name.lower() for d in study.directions]
    written.append(plot.sweep_history(table, names, directions, out / "figures" / "history.png"))
    if len(names) >= 2:
        front = {t.number for t in winners}
        written.append(plot.pareto_front(table, names[:2], front, out / "figures" / "pareto.png"))
    written.append(files.write_text(out / "README.md", summary(study, storage, command=command)))
    return written


def summary(study: optuna.Study, storage: str, *, command: str | None = None) -> str:
    """The study's state as Markdown: counts by state, the best trials, the failures."""
    table = rows(study)
    names = study.user_attrs.get("objectives") or []
    states: dict[str, int] = {}
    for row in table:
        states[row["state"]] = states.get(row["state"], 0) + 1
    feasible = sum(1 for row in table if row["certified"])
    directions = ", ".join(
        f"{n} ({d.name.lower()})" for n, d in zip(names, study.directions, strict=False)
    )
    lines = [f"# Sweep: {study.study_name}", ""]
    if command:
        lines += [
            f"Regenerate (or resume) with `{command}`; `tuner sweep show {study.study_name} "
            "--storage URL` prints the state. Files: `trials.csv` (every trial), "
            "`best/trial-N.json` (the best designs' records, with the trial's `params`), "
            "`figures/history.png`, `figures/pareto.png` (two objectives or more).",
            "",
        ]
    lines += [
        f"Storage `{redact(storage)}`. Objectives: {directions}; feasible = certified (against "
        "the problem with the trial's values: a spec level swept is the trial's own).",
        "",
        f"{len(table)} trial(s): "
        + (", ".join(f"{n} {s}" for s, n in sorted(states.items())) or "none yet")
        + f"; {feasible} certified.",
        "",
        "## Best (certified, Pareto-optimal)" if len(names) > 1 else "## Best (certified)",
        "",
    ]
    winners = {t.number for t in best(study)}
    chosen = [row for row in table if row["trial"] in winners]
    lines.append(_markdown(chosen) if chosen else "No certified design yet.")
    failures = [row for row in table if row["failure"]]
    if failures:
        lines += ["", "## Failed trials", ""]
        lines += [f"- trial {row['trial']}: {row['failure']}" for row in failures]
    return "\n".join(lines) + "\n"


def _markdown(table: Sequence[Mapping[str, Any]]) -> str:
    columns = [c for c in table[0] if c not in ("failure", "state")]
    head = "| " + " | ".join(columns) + " |"
    rule = "| " + " | ".join("---" for _ in columns) + " |"
    body = ["| " + " | ".join(_cell(row.get(c)) for c in columns) + " |" for row in table]
    return "\n".join([head, rule, *body])


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.{settings.TABLE_DIGITS}g}"
    return "–" if value is None else str(value)


def _csv(table: Sequence[Mapping[str, Any]]) -> str:
    import csv
    import io

    columns = list(dict.fromkeys(k for row in table for k in row)) or ["trial"]
    stream = io.StringIO()
    writer = csv.DictWriter(stream, columns, lineterminator="\n")
    writer.writeheader()
    for row in table:
        writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
    return stream.getvalue()


def _trial_line(study: optuna.Study, trial: optuna.trial.FrozenTrial, space: Space) -> str:
    names = [name for name, _ in space.objectives]
    if trial.state.name == "COMPLETE":
        result = trial.user_attrs.get(RESULT, {})
        verdict = "certified" if result.get("certified") else "not certified (infeasible)"
        values = ", ".join(f"{n}={v:.4g}" for n, v in zip(names, trial.values, strict=True))
        text = f"trial {trial.number}: {verdict}, {values}"
    else:
        text = f"trial {trial.number}: failed: {trial.user_attrs.get(FAILURE)}"
    winners = best(study)
    if len(names) == 1 and winners:
        text += f" | best: trial {winners[0].number}, {names[0]}={winners[0].values[0]:.4g}"
    elif winners:
        text += f" | Pareto front: {len(winners)} certified trial(s)"
    return text + f" | {_taken(study)}/{len(study.trials)} counted"


def progress(message: str) -> None:
    """A progress line on standard error."""
    print(f"tuner: sweep: {message}", file=sys.stderr, flush=True)


def check_trials(trials: int | None, timeout: float | None) -> None:
    """Reject a negative trial count or a non-positive timeout."""
    if trials is not None and trials < 1:
        raise SpecError("--trials must be >= 1", got=trials)
    if timeout is not None and not timeout > 0:
        raise SpecError("--timeout must be > 0 (seconds)", got=timeout)
