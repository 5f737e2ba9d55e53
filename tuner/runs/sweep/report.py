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
    """One plain row per trial: number, state, certified (against the problem with the trial's
    values), violation, certified against the problem file as written and its worst margin
    there, objective values, params (``param KEY``), seconds, worker index, failure."""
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
            "certified_as_written": result.get("as_written", {}).get("certified"),
            "margin_as_written_db": result.get("as_written", {}).get("worst_margin_db"),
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
    ``out``, every file atomically; ``best/`` is replaced as a whole, so that every record there
    is a row of the table.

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
            result = trial.user_attrs[RESULT]
            record = {
                **result["design"],
                "trial": trial.number,
                "params": trial.params,
                "objectives": dict(zip(names, trial.values, strict=True)),
                "as_written": result.get("as_written"),
            }
            name = record_name(trial.number)
            files.write_text(staging / Path(name).name, files.dumps(record))
            written.append(out / name)
    written.append(files.write_text(out / README, summary(study, storage, command=command)))
    return written


def record_name(number: int) -> str:
    """The file of trial ``number``'s best-design record, relative to the output folder."""
    return f"{BEST}/trial-{number:04d}.json"


def summary(study: optuna.Study, storage: str, *, command: str | None = None) -> str:
    """The study's state as Markdown (``tuner sweep show``): counts by state, the best trials,
    which of them pass the problem file as written, the failures; with ``command``, how to
    regenerate the report and what its files are."""
    table = rows(study)
    names = objectives(study)
    winners = best(study)
    states: dict[str, int] = {}
    for row in table:
        states[row["state"]] = states.get(row["state"], 0) + 1
    feasible = sum(1 for row in table if row["certified"])
    aims = ", ".join(f"{n} ({d})" for n, d in zip(names, directions(study), strict=False))
    lines = [f"# Sweep: {study.study_name}", ""]
    if command:
        lines += [_files_text(study.study_name, command, len(names) > 1), ""]
    lines += [
        f"Storage `{redact(storage)}`. Objectives: {aims}; feasible = `certified`: certified in "
        "the design's scope against the problem with the trial's values (a spec level swept is "
        "the trial's own); `certified_as_written`: certified in the same scope against the "
        "problem file as written (`margin_as_written_db`: the worst margin there).",
        "",
        f"{len(table)} trial(s): "
        + (", ".join(f"{n} {s}" for s, n in sorted(states.items())) or "none yet")
        + f"; {feasible} certified.",
        "",
        "## Best (certified, Pareto-optimal)" if len(names) > 1 else "## Best (certified)",
        "",
        _best_table(table, {t.number for t in winners}),
        *_as_written_text(winners),
    ]
    failures = [row for row in table if row["failure"]]
    if failures:
        lines += ["", "## Failed trials", ""]
        lines += [f"- trial {row['trial']}: {row['failure']}" for row in failures]
    return "\n".join(lines) + "\n"


def _files_text(name: str, command: str, pareto: bool) -> str:
    """How to regenerate the report, and its files: exactly those it and ``tuner sweep``
    write."""
    figures = [HISTORY, PARETO] if pareto else [HISTORY]
    return (
        f"Regenerate (or resume) with `{command}`; `tuner sweep show {name} --storage URL` "
        f"prints the state. Files: `{TRIALS}` (every trial), `{README}` (this summary), the "
        f"best designs' records `{BEST}/trial-N.json` named in the `record` column below (design "
        "records `tuner verify` reads, with the trial's `params`, `objectives` and `as_written`; "
        "no other record is kept there), "
        "and the figures " + ", ".join(f"`{figure}`" for figure in figures) + "."
    )


def _as_written_text(winners: Sequence[optuna.trial.FrozenTrial]) -> list[str]:
    """Lines saying which best designs pass the problem file as written, and which pass only
    their trial's own spec levels (none where there are no best designs)."""
    if not winners:
        return []
    checks = {t.number: t.user_attrs[RESULT].get("as_written") for t in winners}
    known = [check for check in checks.values() if check]
    lines = ["", "## Best designs against the problem as written", ""]
    if known:
        lines.append(
            f"Every best design is certified at its trial's own spec levels. Against "
            f"`{known[0]['problem']}` as written (loop `{known[0]['loop']}`, the specs of "
            f"scope `{known[0]['scope']}` at the file's own levels):"
        )
        lines.append("")
    passing = [n for n, check in checks.items() if check and check["certified"]]
    failing = [(n, check) for n, check in checks.items() if check and not check["certified"]]
    unchecked = [n for n, check in checks.items() if not check]
    lines.append(f"- pass the problem as written: {_trial_list(passing)}")
    lines.append(
        "- pass only their trial's own (swept or fixed) spec levels, not the problem as "
        "written: " + (", ".join(f"trial {n} ({_margin(check)})" for n, check in failing)
                       or "none")
    )  # fmt: skip
    if unchecked:
        lines.append(
            f"- not checked (recorded before sweeps checked it; re-run the sweep from an "
            f"empty storage): {_trial_list(unchecked)}"
        )
    return lines


def _trial_list(numbers: Sequence[int]) -> str:
    return ", ".join(f"trial {n}" for n in numbers) or "none"


def _margin(check: dict[str, Any]) -> str:
    if not check.get("stable", True):
        return "closed loop unstable"
    worst = check.get("worst_margin_db")
    return "no bounded spec" if worst is None else f"worst margin {worst:.3g} dB"


def _best_table(table: Sequence[dict[str, Any]], winners: set[int]) -> str:
    """The Markdown table of the best trials' rows, each with the file of its record, or a
    line saying there are none."""
    chosen = [
        {"trial": row["trial"], "record": record_name(row["trial"]),
         **{k: v for k, v in row.items() if k not in _BEST_OMITS}}
        for row in table
        if row["trial"] in winners
    ]  # fmt: skip
    if not chosen:
        return "No certified design yet."
    return render(rows_table(chosen), "markdown").rstrip("\n")
