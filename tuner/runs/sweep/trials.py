"""A sweep's trials: one designed and scored, the workers that run them, the ones killed.

Each trial designs the loop with the sampled values (:meth:`tuner.runs.sweep.space.Space.task`),
scores it as the benchmark harness does (:func:`tuner.harness.run.run`) and reports the
objectives read off the record (:func:`tuner.harness.records.value`). Several workers (processes
or Dask workers, :mod:`tuner.runs.executors`) run trials on one shared study until it holds the
trials asked for; a trial cut short (its process killed, Ctrl-C) does not count, and is failed
with the reason (:func:`reap`) by the next worker on its machine.
"""

from __future__ import annotations

import contextlib
import math
import os
import socket
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tuner import files, settings
from tuner.certificate import Scope, verify
from tuner.designs import Design
from tuner.errors import SpecError
from tuner.harness.records import QUANTITIES, Record, scored, value
from tuner.harness.run import run as run_harness
from tuner.report.texts import diagnosis_summary
from tuner.runs import executors
from tuner.runs.plans import variant_problem
from tuner.runs.sweep.space import Space
from tuner.runs.sweep.study import FAILURE, RESULT, WORKER, best, open_study

if TYPE_CHECKING:
    import optuna

#: Failure reasons of trials cut short, not failed: they do not count towards ``--trials``.
UNCOUNTED = ("lost", "interrupted")


class TrialFailed(Exception):
    """A trial that gave no design to score (the designer raised or its solver failed)."""


def evaluate(space: Space, values: Mapping[str, Any]) -> dict[str, Any]:
    """Design and score one point of the space, as plain JSON data.

    Returns
    -------
    dict
        ``values`` (one per objective, in order; inf where unbounded), ``certified`` (in the
        design's scope, against the problem with the trial's values), ``violation_db`` (0 for a
        certified design, else how far its certificate fails), ``as_written`` (the verdict in
        the same scope against the problem file as written: :func:`as_written`), ``design``
        (the design record) and ``scores`` (every quantity of
        :data:`tuner.harness.records.QUANTITIES`).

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
    result = run_harness(
        problem, [space.method], options={space.method: task.variant.option_data()},
        samples=space.samples, seed=space.seed, loops=[space.loop],
    )  # fmt: skip
    record = result.records[0]
    if not scored(record):  # a designer that raised, or whose solver failed
        why = diagnosis_summary(record.get("diagnosis"))
        raise TrialFailed(f"{value(record, 'status')}: {why}")
    found = []
    for name in space.objective_names:
        number = value(record, name)
        if number is None:
            raise TrialFailed(f"objective {name!r} is not defined for this design")
        found.append(float(number))
    design = result.designs[space.loop][value(record, "design")]
    return {
        "values": found,
        "certified": bool(value(record, "certified")),
        "violation_db": violation(record),
        "as_written": as_written(space, design, Scope(value(record, "scope"))),
        "design": {"problem": problem.name, **design.to_dict()},
        "scores": files.json_safe({name: value(record, name) for name in QUANTITIES}),
    }


def as_written(space: Space, design: Design, scope: Scope) -> dict[str, Any]:
    """The certificate of ``design`` against the problem file as written, in ``scope``.

    A swept (or fixed) spec level makes a trial's certificate judge the trial's own level; this
    judges the same specs at the file's own levels (``tuner verify`` on the file judges them too,
    beside any spec outside ``scope``).

    Returns
    -------
    dict
        ``problem`` (the file), ``loop``, ``scope``, ``certified``, ``stable`` (every sample)
        and ``worst_margin_db`` (the worst margin of the specs in scope, None where none is
        bounded).
    """
    loop = space.problem_as_written().loop(space.loop)
    certificate = verify(loop, design, scope=scope)
    margins = [m for m in certificate.margins_db().values() if m is not None]
    return files.json_safe({
        "problem": space.problem_name,
        "loop": space.loop,
        "scope": str(scope),
        "certified": certificate.passed,
        "stable": certificate.stability.passed,
        "worst_margin_db": min(margins) if margins else None,
    })  # fmt: skip


def violation(record: Record) -> float:
    """0 for a design certified in its scope; else the worst margin's shortfall (dB), or
    ``settings.SWEEP_UNMEASURED_VIOLATION_DB`` where no margin measures it (instability)."""
    if value(record, "certified"):
        return 0.0
    worst = value(record, "worst_margin_db")
    measured = worst is not None and math.isfinite(worst) and worst < 0
    return -worst if measured else settings.SWEEP_UNMEASURED_VIOLATION_DB


@dataclass(frozen=True)
class Job:
    """What one worker needs (plain data: it is pickled to a process or a Dask node)."""

    space: Space
    storage: str
    trials: int
    timeout: float | None
    index: int


def work(job: Job) -> int:
    """Run trials on the shared study until it has ``job.trials`` or the timeout passes.

    Returns
    -------
    int
        The number of trials this worker finished.
    """
    probe = open_study(job.space, job.storage)
    reap(probe)
    # A seed of its own: other workers, and earlier runs of this study, drew with other seeds.
    entropy = [job.space.sampler_seed, job.index, len(probe.trials)]
    seed = int(np.random.SeedSequence(entropy).generate_state(1)[0])
    study = open_study(job.space, job.storage, seed=seed)
    if taken(study) >= job.trials:
        return 0
    finished = [0]

    def after(study: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
        finished[0] += 1
        progress(trial_line(study, trial, job.space))
        if taken(study) >= job.trials:
            study.stop()

    study.optimize(
        lambda trial: objective(job, trial), timeout=job.timeout, callbacks=[after],
        catch=(TrialFailed,), gc_after_trial=False,
    )  # fmt: skip
    return finished[0]


def objective(job: Job, trial: optuna.Trial) -> list[float]:
    """One trial of ``job``'s worker: announce the worker, sample, evaluate, record.

    Raises
    ------
    TrialFailed
        For a trial that gave no design, or whose scoring crashed (the reason is recorded in
        the trial's ``failure`` attribute).
    """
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


def taken(study: optuna.Study) -> int:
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
        if trial.state == TrialState.COMPLETE or running or (failed and not lost(trial)):
            count += 1
    return count


def lost(trial: optuna.trial.FrozenTrial) -> bool:
    """Whether a failed trial was cut short (killed, Ctrl-C) rather than failing by itself."""
    return str(trial.user_attrs.get(FAILURE, "")).startswith(UNCOUNTED)


def reap(study: optuna.Study) -> int:
    """Fail the running trials whose process on this machine is gone (killed), with the reason.

    Trials of other machines are left to the heartbeat: optuna fails them once they have been
    silent for ``settings.SWEEP_GRACE`` seconds.

    Returns
    -------
    int
        The number of trials reaped here.
    """
    from optuna.exceptions import UpdateFinishedTrialError
    from optuna.trial import TrialState

    host = socket.gethostname()
    reaped = 0
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        worker = trial.user_attrs.get(WORKER)
        if not worker or worker.get("host") != host or alive(worker.get("pid")):
            continue
        reason = f"lost: process {worker['pid']} on {host} ended before the trial finished"
        try:
            # optuna has no public call that fails another process's trial.
            study._storage.set_trial_user_attr(trial._trial_id, FAILURE, reason)
            study._storage.set_trial_state_values(trial._trial_id, state=TrialState.FAIL)
            reaped += 1
        except UpdateFinishedTrialError:
            pass  # another process reaped it first
    return reaped


def alive(pid: object) -> bool:
    """Whether process ``pid`` of this machine runs (True where that cannot be told). A zombie
    (ended, not yet reaped: a killed run's worker, until its new parent collects it) does not."""
    if not isinstance(pid, int):
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return not zombie(pid)


def zombie(pid: int) -> bool:
    """Whether process ``pid`` has ended but not been reaped (Linux's /proc tells; elsewhere
    False)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2 :].startswith("Z")


def check_trials(trials: int | None, timeout: float | None) -> None:
    """Reject a trial count below one or a non-positive timeout.

    Raises
    ------
    SpecError
        For ``trials < 1`` or ``timeout <= 0``.
    """
    if trials is not None and trials < 1:
        raise SpecError("--trials must be >= 1", got=trials)
    if timeout is not None and not timeout > 0:
        raise SpecError("--timeout must be > 0 (seconds)", got=timeout)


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
    ``trials`` trials (default: the space's) or ``timeout`` seconds pass.

    One worker runs in this process; more run in spawned processes (or on the Dask cluster),
    each with its own connection to the storage.

    Returns
    -------
    float
        The seconds it took.

    Raises
    ------
    SpecError
        For a bad worker or trial count or timeout, a bad storage, or a study of that name made
        from another space.
    """
    executors.check_workers(workers)
    check_trials(trials, timeout)
    target = space.trials if trials is None else trials
    open_study(space, storage)  # fails early on a bad storage or a different space
    jobs = [Job(space, storage, target, timeout, i) for i in range(workers)]
    started = time.perf_counter()
    if scheduler is not None:
        list(executors.on_dask(work, jobs, len(jobs), scheduler))
    elif workers == 1:
        work(jobs[0])
    else:
        executors.on_processes(worker, jobs, "tuner-sweep")
    return time.perf_counter() - started


def worker(job: Job) -> None:
    """A worker process's body: :func:`work`, with Ctrl-C a quiet exit (the trial is recorded)."""
    with contextlib.suppress(KeyboardInterrupt):
        work(job)


def trial_line(study: optuna.Study, trial: optuna.trial.FrozenTrial, space: Space) -> str:
    """One progress line of a finished trial: its verdict and values, the best so far, the
    count."""
    names = space.objective_names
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
    return text + f" | {taken(study)}/{len(study.trials)} counted"


def progress(message: str) -> None:
    """A progress line on standard error (never on standard output)."""
    print(f"tuner: sweep: {message}", file=sys.stderr, flush=True)
