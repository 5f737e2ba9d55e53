"""What a sweep's study holds, as rows, text and files (never figures: those are the caller's).

:func:`report` writes ``trials.csv`` (every trial), ``best/trial-N.json`` (the best designs'
records, which ``tuner verify`` reads) and ``README.md`` (:func:`summary`); the tables go
through the one renderer (:mod:`tuner.report.tables`). :func:`figure_data` gives what the
history and Pareto-front figures are drawn from (:func:`tuner.report.plot.sweep_history`,
:func:`tuner.report.plot.pareto_front`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tuner import files
from tuner.report.tables import render, rows_table
from tuner.runs.sweep.study import FAILURE, RESULT, WORKER, best, directions, objectives, redact

if TYPE_CHECKING:
    import optuna

#: Files :func:`report` writes in the output folder, and the folder of the best designs.
TRIALS, README, BEST = "trials.csv", "README.md", "best"
#: The figures of the output folder the caller draws (:func:`figure_data`).
HISTORY, PARETO = "figures/history.png", "figures/pareto.png"
#: Row keys the README's table of the best trials leaves out (they say the same for every one).
_BEST_OMITS = ("state", "failure")


def rows(study: optuna.Study) -> list[dict[str, Any]]:
    """One plain row per trial: number, state, certified, violation, objective values, params
    (``param KEY``), seconds, worker index, failure."""
    names = objectives(study)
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


@dataclass(frozen=True)
class FigureData:
    """What a sweep's figures are drawn from: the trials' :func:`rows`, the objectives' names
    and directions, and the numbers of the certified Pareto-optimal trials."""

    rows: list[dict[str, Any]]
    objectives: list[str]
    directions: list[str]
    front: set[int]

    @property
    def pareto(self) -> bool:
        """Whether there is a Pareto front to draw (two objectives or more)."""
        return len(self.objectives) >= 2


def figure_data(study: optuna.Study) -> FigureData:
    """The data of the study's figures: ``plot.sweep_history(d.rows, d.objectives,
    d.directions, path)`` and, if ``d.pareto``, ``plot.pareto_front(d.rows, d.objectives[:2],
    d.front, path)``."""
    return FigureData(
        rows(study), objectives(study), directions(study), {t.number for t in best(study)}
    )


def report(study: optuna.Study, out: str | Path, *, command: str, storage: str) -> list[Path]:
    """Write the trials table (CSV), the best designs (JSON records) and the README into
    ``out``, every file atomically.

    Returns
    -------
    list of pathlib.Path
        The written files.
    """
    out = Path(out)
    written = [files.write_text(out / TRIALS, render(rows_table(rows(study)), "csv"))]
    names = objectives(study)
    # best/ is replaced as a whole: no design of an earlier report stays (the study's database
    # may share ``out``, so only this folder is replaced, not ``out``).
    with files.replace_folder(out / BEST) as staging:
        for trial in best(study):
            record = {
                **trial.user_attrs[RESULT]["design"],
                "trial": trial.number,
                "params": trial.params,
                "objectives": dict(zip(names, trial.values, strict=True)),
            }
            name = f"trial-{trial.number:04d}.json"
            files.write_text(staging / name, files.dumps(record))
            written.append(out / BEST / name)
    written.append(files.write_text(out / README, summary(study, storage, command=command)))
    return written


def summary(study: optuna.Study, storage: str, *, command: str | None = None) -> str:
    """The study's state as Markdown (``tuner sweep show``): counts by state, the best trials,
    the failures; with ``command``, how to regenerate the report and what its files are."""
    table = rows(study)
    names = objectives(study)
    states: dict[str, int] = {}
    for row in table:
        states[row["state"]] = states.get(row["state"], 0) + 1
    feasible = sum(1 for row in table if row["certified"])
    aims = ", ".join(f"{n} ({d})" for n, d in zip(names, directions(study), strict=False))
    lines = [f"# Sweep: {study.study_name}", ""]
    if command:
        lines += [
            f"Regenerate (or resume) with `{command}`; `tuner sweep show {study.study_name} "
            f"--storage URL` prints the state. Files: `{TRIALS}` (every trial), "
            f"`{BEST}/trial-N.json` (the best designs' records, with the trial's `params`), "
            f"`{HISTORY}`, `{PARETO}` (two objectives or more).",
            "",
        ]
    lines += [
        f"Storage `{redact(storage)}`. Objectives: {aims}; feasible = certified in the "
        "design's scope (against the problem with the trial's values: a spec level swept is "
        "the trial's own).",
        "",
        f"{len(table)} trial(s): "
        + (", ".join(f"{n} {s}" for s, n in sorted(states.items())) or "none yet")
        + f"; {feasible} certified.",
        "",
        "## Best (certified, Pareto-optimal)" if len(names) > 1 else "## Best (certified)",
        "",
        _best_table(table, {t.number for t in best(study)}),
    ]
    failures = [row for row in table if row["failure"]]
    if failures:
        lines += ["", "## Failed trials", ""]
        lines += [f"- trial {row['trial']}: {row['failure']}" for row in failures]
    return "\n".join(lines) + "\n"


def _best_table(table: Sequence[dict[str, Any]], winners: set[int]) -> str:
    """The Markdown table of the best trials' rows, or a line saying there are none."""
    chosen = [
        {k: v for k, v in row.items() if k not in _BEST_OMITS}
        for row in table
        if row["trial"] in winners
    ]
    if not chosen:
        return "No certified design yet."
    return render(rows_table(chosen), "markdown").rstrip("\n")
