"""The data of every figure (:mod:`tuner.report.figures.data`), and writing the figures.

The figures (:mod:`tuner.report.figures`) draw and compute nothing; this module computes what they
draw (with :mod:`tuner.harness.figures_design` for one design's figures), and composes the two
for the callers:

- a design (``tuner design --plot``): :func:`design_data`, :func:`write_design_figures`; its
  figure set (:func:`figure_set`) is its designer's (``DESIGNERS[method].figures``), and for a
  record no designer made (given, ``reference:NAME``), loop-shaping where the loop has QFT specs
  (or no H∞ weights either), else mixed-sensitivity;
- a benchmark (``tuner bench``): :func:`bench_data`, :func:`write_bench_figures`;
- a sweep (``tuner sweep``): :func:`sweep_data`, :func:`write_sweep_figures`;
- a robot validation case (``tuner robot validate --plot``): :func:`robot_data`,
  :func:`write_robot_figure`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tuner.designers import DESIGNERS
from tuner.designs import Design
from tuner.harness.figures_design import (
    corner_steps,
    loop_shaping_data,
    mixed_sensitivity_data,
    step_times,
    tracking_models,
)
from tuner.harness.figures_loops import bode_data, nyquist_data
from tuner.harness.records import value
from tuner.report.figures import bench, hinf, qft, sweep
from tuner.report.figures.data import (
    BenchData,
    DesignSteps,
    HistoryData,
    HistoryPanel,
    LinearRun,
    LoopShapingData,
    MethodStepsData,
    MixedSensitivityData,
    ParetoData,
    Points,
    RobotCaseData,
    SummaryData,
    SummaryPanel,
    SweepData,
)
from tuner.report.figures.robot import robot_case
from tuner.spec.problem import Loop, Problem

if TYPE_CHECKING:
    from tuner.robot.validation import Case

#: The figure sets of a design (a designer's ``figures``).
LOOP_SHAPING, MIXED_SENSITIVITY = "loop-shaping", "mixed-sensitivity"


# --- a design ---------------------------------------------------------------------------------


def figure_set(loop: Loop, record: Design) -> str:
    """:data:`LOOP_SHAPING` or :data:`MIXED_SENSITIVITY`: the record's designer's figures; for a
    record no designer made, loop-shaping where the loop has QFT specs or no H∞ weights."""
    designer = DESIGNERS.get(record.method)
    if designer is not None:
        return designer.figures
    qft = bool(loop.qft.magnitudes) or loop.qft.tracking is not None
    return LOOP_SHAPING if qft or not loop.hinf.present else MIXED_SENSITIVITY


def design_data(
    loop: Loop, record: Design, frequencies: Sequence[float] | None = None
) -> LoopShapingData | MixedSensitivityData:
    """The data of the record's :func:`figure_set`.

    Parameters
    ----------
    loop
        The loop and its specs.
    record
        The design (its controller, prefilter, method and details).
    frequencies
        Loop-shaping: the design frequencies of the templates and bounds (rad/s), default
        :func:`tuner.harness.figures_design.design_frequencies`.
    """
    if figure_set(loop, record) == MIXED_SENSITIVITY:
        return mixed_sensitivity_data(loop, record)
    return loop_shaping_data(loop, record, frequencies)


def write_design_figures(
    loop: Loop, record: Design, folder: str | Path, frequencies: Sequence[float] | None = None
) -> list[Path]:
    """Draw :func:`design_data` into ``folder`` (created if missing): ``templates.png``,
    ``bounds.png``, ``nominal_loop.png``, ``validation.png``, ``steps.png`` (loop-shaping) or
    ``sigma.png``, ``steps.png`` (mixed-sensitivity), then ``bode.png`` and ``nyquist.png``.

    Returns
    -------
    list of pathlib.Path
        The written files.
    """
    data = design_data(loop, record, frequencies)
    if isinstance(data, LoopShapingData):
        return qft.loop_shaping(data, folder)
    return hinf.mixed_sensitivity(data, folder)


# --- a benchmark ------------------------------------------------------------------------------


def method_steps_data(loop: Loop, designs: Mapping[str, Design]) -> MethodStepsData:
    """Unit-step responses of every design (label -> design, in this order) at every corner of
    the box, with the tracking models, over the loop's ``[evaluate] horizon``."""
    corners = loop.plant.corners()
    plant = loop.plant.evaluate(corners)
    t = step_times(loop)
    steps = tuple(
        DesignSteps(label, *corner_steps(plant, design, t)) for label, design in designs.items()
    )
    titles = tuple(
        ", ".join(f"{k} = {v:.4g}" for k, v in corners.point(i).items()) or "plant"
        for i in range(len(corners))
    )
    title = f"{loop.name}: unit-step responses at the corners"
    return MethodStepsData(t, titles, steps, tracking_models(loop, t), title)


#: Panels of the benchmark summary: title and the record quantity (read by ``records.value``).
SUMMARY_PANELS = (
    ("worst IAE of r - y (corners and random plants)", "iae"),
    ("worst ITAE of r - y", "itae"),
    ("peak control effort |u|", "peak_effort"),
    ("peak |S| over the certificate's plants", "peak_s"),
)


def summary_data(records: Sequence[Mapping[str, Any]]) -> SummaryData:
    """Grouped bars of :data:`SUMMARY_PANELS` from benchmark records (plain dicts with ``loop``
    and ``design``): the loops and designs in their first order among the records that have
    some quantity (a design run that gave none is left out); a missing, non-finite or
    non-positive value is NaN (a gap)."""
    scored = [r for r in records if any(value(r, q) is not None for _, q in SUMMARY_PANELS)]
    loops = tuple(dict.fromkeys(r["loop"] for r in scored))
    labels = tuple(dict.fromkeys(r["design"] for r in scored))
    by_key: dict[tuple[str, str], Mapping[str, Any]] = {}
    for r in scored:  # the first record of a (loop, design) counts
        by_key.setdefault((r["loop"], r["design"]), r)
    panels = []
    for title, quantity in SUMMARY_PANELS:
        values = np.full((len(labels), len(loops)), np.nan)
        for (loop, label), r in by_key.items():
            values[labels.index(label), loops.index(loop)] = _positive(value(r, quantity))
        panels.append(SummaryPanel(title, values))
    verdicts = np.full((len(labels), len(loops)), "", dtype=object)
    for (loop, label), r in by_key.items():
        verdicts[labels.index(label), loops.index(loop)] = verdict(r)
    return SummaryData(
        loops, labels, tuple(panels), "Benchmark summary (lower is better)", verdicts
    )


def verdict(record: Mapping[str, Any]) -> str:
    """A record's certificate verdict (:data:`tuner.report.figures.data.VERDICTS`): ``all``
    where certified against every spec of the loop, ``scope`` where only in its designer's
    scope, else ``no``."""
    if value(record, "all_specs") is True:
        return "all"
    return "scope" if value(record, "certified") is True else "no"


def bench_data(
    problem: Problem,
    designs: Mapping[str, Mapping[str, Design]],
    records: Sequence[Mapping[str, Any]],
) -> BenchData:
    """The benchmark's figures: :func:`method_steps_data`, Bode and Nyquist of every loop with
    designs (``{loop_name: {label: Design}}``), and the :func:`summary_data` of its
    ``records``."""
    chosen = {name: found for name, found in designs.items() if found}
    steps = {name: method_steps_data(problem.loop(name), found) for name, found in chosen.items()}
    bode = {name: bode_data(problem.loop(name), found) for name, found in chosen.items()}
    nyquist = {name: nyquist_data(problem.loop(name), found) for name, found in chosen.items()}
    return BenchData(steps, summary_data(records), bode, nyquist)


def write_bench_figures(
    problem: Problem,
    designs: Mapping[str, Mapping[str, Design]],
    records: Sequence[Mapping[str, Any]],
    folder: str | Path,
) -> list[Path]:
    """Draw :func:`bench_data` into ``folder`` (created if missing): ``steps_LOOP.png``,
    ``bode_LOOP.png`` and ``nyquist_LOOP.png`` per loop with designs, then ``summary.png``.

    Returns
    -------
    list of pathlib.Path
        The written files.
    """
    return bench.benchmark(bench_data(problem, designs, records), folder)


def _positive(value: Any) -> float:
    """``value`` where it is a finite positive number (drawn on a log axis), else NaN."""
    if isinstance(value, (int, float)) and math.isfinite(value) and value > 0:
        return float(value)
    return math.nan


# --- a sweep ----------------------------------------------------------------------------------


def sweep_data(
    rows: Sequence[Mapping[str, Any]],
    names: Sequence[str],
    directions: Sequence[str],
    front: set[int],
) -> SweepData:
    """The sweep's figures: the history of every objective, and with two objectives or more the
    Pareto front of the first two.

    Parameters
    ----------
    rows
        The trials (``trial``, ``state``, ``certified``, one key per objective), as
        :func:`tuner.runs.sweep.rows` gives them; only ``complete`` ones are drawn.
    names, directions
        The objectives and ``minimize`` / ``maximize``, in order.
    front
        The trial numbers of the certified Pareto front.
    """
    done = [t for t in rows if t["state"] == "complete"]
    panels = tuple(
        _history_panel(done, name, direction)
        for name, direction in zip(names, directions, strict=True)
    )
    history = HistoryData(panels, f"Optimisation history ({len(done)} complete trials)")
    pareto = _pareto_data(done, (names[0], names[1]), front) if len(names) >= 2 else None
    return SweepData(history, pareto)


def write_sweep_figures(
    rows: Sequence[Mapping[str, Any]],
    names: Sequence[str],
    directions: Sequence[str],
    front: set[int],
    folder: str | Path,
) -> list[Path]:
    """Draw :func:`sweep_data` into ``folder`` (created if missing): ``history.png``, and
    ``pareto.png`` with two objectives or more.

    Returns
    -------
    list of pathlib.Path
        The written files.
    """
    return sweep.sweep(sweep_data(rows, names, directions, front), folder)


def _history_panel(done: list[Mapping[str, Any]], name: str, direction: str) -> HistoryPanel:
    """One objective per trial, and the best certified value so far (in ``direction``)."""
    picked = {
        certified: _points(
            [(t["trial"], t[name]) for t in done if bool(t["certified"]) == certified]
        )
        for certified in (True, False)
    }
    best, steps = math.nan, []
    pick = min if direction == "minimize" else max
    for t in done:
        if t["certified"] and math.isfinite(_finite_or_nan(t[name])):
            best = t[name] if math.isnan(best) else pick(best, t[name])
        steps.append((t["trial"], best))
    return HistoryPanel(name, picked[True], picked[False], _points(steps))


def _pareto_data(
    done: list[Mapping[str, Any]], names: tuple[str, str], front: set[int]
) -> ParetoData:
    """The trials off the front (certified, uncertified) and the front sorted by x."""
    x, y = names
    off = [t for t in done if t["trial"] not in front]
    certified = _points([(t[x], t[y]) for t in off if t["certified"]])
    uncertified = _points([(t[x], t[y]) for t in off if not t["certified"]])
    best = sorted((t[x], t[y], t["trial"]) for t in done if t["trial"] in front)
    on = Points(np.array([b[0] for b in best], float), np.array([b[1] for b in best], float))
    title = f"Pareto front of the certified designs ({len(best)} of {len(done)} trials)"
    return ParetoData(names, certified, uncertified, on, tuple(b[2] for b in best), title)


def _points(pairs: Sequence[tuple[Any, Any]]) -> Points:
    """Points of ``(x, y)`` pairs, each coordinate NaN (not drawn) where missing or infinite."""
    x = np.array([_finite_or_nan(p[0]) for p in pairs], dtype=float)
    y = np.array([_finite_or_nan(p[1]) for p in pairs], dtype=float)
    return Points(x, y)


def _finite_or_nan(value: Any) -> float:
    """``value`` as a float, NaN where missing or infinite."""
    if isinstance(value, (int, float)) and math.isfinite(value):
        return float(value)
    return math.nan


# --- a robot validation case ------------------------------------------------------------------


def robot_data(case: Case, robot: str = "robot") -> RobotCaseData:
    """One case of :func:`tuner.robot.validation.validate`: the moves ``q - q(0)``, the
    prefiltered reference, the errors and voltages of the nonlinear run, and the linear-model
    run's moves and errors (``robot``: the robot's name, for the title)."""
    run, linear = case.nonlinear, case.linear
    start = run.q[:, :1]
    joints = tuple(f"joint {row['joint']}" for row in case.nonlinear_scores)
    beside = None
    if linear is not None:
        beside = LinearRun(linear.t, linear.q - start, linear.error)
    note = " (dashed: linear nominal model; dotted: F r)" if linear is not None else ""
    title = f"{robot}: {case.scenario.name} ({case.scenario.kind}){note}"
    peak = float(np.nanmax(np.abs(run.voltage)))
    return RobotCaseData(
        run.t, joints, run.q - start, run.error + run.q - start, run.error, run.voltage, beside,
        title, f"applied voltage (peak {peak:.3g} V)",
    )  # fmt: skip


def write_robot_figure(case: Case, path: str | Path, *, robot: str = "robot") -> Path:
    """Draw :func:`robot_data` of ``case`` as the PNG file ``path``.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    return robot_case(robot_data(case, robot), path)
