"""Tests of tuner.report.figures: every figure is drawn from hand-made data and written as a
complete PNG, atomically, or not at all, without a warning (this module runs with warnings as
errors); importing the figures imports neither matplotlib nor the harness."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from tuner.report.figures import bench, hinf, loops, qft, robot, sweep
from tuner.report.figures.data import (
    BenchData,
    BoundCurve,
    BoundsData,
    DesignSteps,
    HistoryData,
    HistoryPanel,
    Limit,
    LinearRun,
    LoopShapingData,
    MagnitudePanel,
    MethodStepsData,
    MixedSensitivityData,
    NominalLoop,
    NominalMark,
    ParetoData,
    Points,
    RobotCaseData,
    Series,
    SigmaData,
    SigmaPanel,
    StepsData,
    SummaryData,
    SummaryPanel,
    SweepData,
    TemplatesData,
    ValidationData,
    Worst,
)
from tuner.report.figures.data_loops import (
    BodeData,
    BodePanel,
    Circle,
    Envelope,
    NyquistCurves,
    NyquistData,
)

#: A warning while drawing (a legend that does not fit, a degenerate axis) fails the test.
pytestmark = pytest.mark.filterwarnings("error")

#: The first eight bytes of every PNG file (PNG specification, section 5.2).
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
W = np.array([0.5, 2.0, 8.0])
FREQUENCIES = np.logspace(-2, 2, 60)
TIME = np.linspace(0.0, 5.0, 50)
#: Every module of tuner.report.figures.
MODULES = ("base", "bench", "data", "data_loops", "hinf", "loops", "qft", "robot", "sweep")


def _is_png(path) -> bool:
    data = path.read_bytes()
    return len(data) > 1000 and data[:8] == PNG_SIGNATURE


def _only(folder, *names: str) -> None:
    """``folder`` holds exactly ``names``: no temporary file is left beside them."""
    assert sorted(p.name for p in folder.iterdir()) == sorted(names)


def _templates() -> TemplatesData:
    phase = -90.0 - np.array([[10.0, 30.0, 60.0], [12.0, 40.0, 80.0], [8.0, 35.0, 70.0]])
    magnitude = np.array([[20.0, 5.0, -10.0], [22.0, 6.0, -12.0], [18.0, 4.0, -11.0]])
    return TemplatesData(W, phase, magnitude, "Plant templates (3 parameter points)", (0.5, 8.0))


def _many_templates(count: int = 120) -> TemplatesData:
    """``count`` design frequencies, two named: the legend stays bounded however many."""
    w = np.logspace(-3, 3, count)
    phase = -90.0 - 80.0 * np.vstack([np.tanh(w), np.tanh(1.2 * w)])
    magnitude = -20.0 * np.log10(w)[None, :] + np.array([[0.0], [2.0]])
    return TemplatesData(w, phase, magnitude, "many", (float(w[0]), float(w[-1])))


def _bounds(nominal: NominalLoop | None = None) -> BoundsData:
    phase = np.linspace(-360.0, 0.0, 73)
    lower = np.where(np.abs(phase + 180.0) < 60.0, -6.0, np.nan)
    upper = np.where(np.abs(phase + 180.0) < 60.0, 6.0, np.nan)
    open_ended = np.where(np.abs(phase + 180.0) < 30.0, -np.inf, np.nan)
    curves = (
        BoundCurve(0.5, phase, lower + 10.0, upper + 10.0),
        BoundCurve(2.0, phase, open_ended, np.where(np.isnan(open_ended), np.nan, 3.0)),
    )
    shifts = (0.0,) if nominal is None else (-360.0, 0.0)
    window = None if nominal is None else ((-540.0, -90.0), (-50.0, 50.0))
    return BoundsData(W, curves, shifts, nominal, "QFT bounds", (0.5,), window)


def _nominal() -> NominalLoop:
    phase = np.linspace(-100.0, -500.0, 80)
    magnitude = np.linspace(40.0, -40.0, 80)
    marks = (NominalMark(0.5, -150.0, 20.0), NominalMark(8.0, -400.0, -20.0, labelled=False))
    return NominalLoop(phase, magnitude, marks)


def _validation() -> ValidationData:
    value = np.abs(1.0 / (1.0 + 10.0 / (1j * FREQUENCIES)))[None, :] * np.array([[1.0], [1.2]])
    limit = Limit(np.where(FREQUENCIES < 50.0, 1.3, np.nan), "bound")
    worst = Worst(2.0, 0.9, "worst margin 1 dB at 2 rad/s")
    panels = (
        MagnitudePanel("|1/(1+L)|", value, (limit,), (worst,), (0.0, 50.0), "Sensitivity"),
        MagnitudePanel("|L/(1+L)|", value, (Limit(value[0], "T_L", ":", frames=False),)),
        MagnitudePanel("|L/(1+L)| (no QFT specs)", value),
    )
    return ValidationData(FREQUENCIES, panels, "validation over 2 plants")


def _steps() -> StepsData:
    outputs = (Series(1.0 - np.exp(-TIME), "K=1"), Series(1.0 - np.exp(-2.0 * TIME), "K=2"))
    models = (Series(1.0 - np.exp(-3.0 * TIME), "T_U step"),)
    return StepsData(TIME, outputs, Series(np.ones_like(TIME), "reference r"), models, "steps")


def _sigma() -> SigmaData:
    value = np.abs(1.0 / (1.0 + 10.0 / (1j * FREQUENCIES)))[None, :] * np.array([[1.0], [0.9]])
    panel = SigmaPanel("|S|", value, Series(np.full_like(FREQUENCIES, 2.0), "1/|W_S|"))
    return SigmaData(FREQUENCIES, (panel, panel), "sigma, achieved γ = 1", "synthesis plant")


def _bode(designs: int = 1) -> BodeData:
    value = 10.0 / (1j * FREQUENCIES * (1j * FREQUENCIES + 1.0))
    gain = Envelope("qft", np.abs(value), 0.8 * np.abs(value), 1.2 * np.abs(value))
    phase = np.degrees(np.unwrap(np.angle(value)))
    turn = Envelope("qft", phase, phase - 10.0, phase + 10.0)
    bound = Limit(np.where(FREQUENCIES < 10.0, 1.3, np.nan), "stability spec <= 1.3")
    weight = Limit(np.full_like(FREQUENCIES, 2.0), "1/|W_T| (H∞ weight)", ":", frames=False)
    panels = (
        BodePanel("|L|", (gain,) * designs, guides=(0.0,)),
        BodePanel("phase of L", (turn,) * designs, phase=True, window=(-360, 0), guides=(-180,)),
        BodePanel("|T|", (gain,) * designs, (bound, weight)),
    )
    return BodeData(FREQUENCIES, panels, "Bode")


def _nyquist(designs: int = 1) -> NyquistData:
    value = 10.0 / (1j * FREQUENCIES * (1j * FREQUENCIES + 1.0))
    family = np.vstack([value, 1.2 * value, np.full_like(value, np.nan)])
    curves = tuple(NyquistCurves(f"design {k}", family) for k in range(designs))
    circles = (Circle(-2.45, 1.88, "|T| = 1.3"), Circle(-1.0, 0.5, "|S| = 2"))
    return NyquistData(curves, circles, (-4.0, 2.0, -3.0, 3.0), "Nyquist", "no RHP pole")


def _method_steps() -> MethodStepsData:
    y = np.vstack([1.0 - np.exp(-TIME), np.full_like(TIME, np.nan)])
    designs = (
        DesignSteps("qft", y, np.array([True, False])),
        DesignSteps("hinf", y[::-1], np.array([False, True])),
    )
    models = (Series(np.ones_like(TIME), "T_U step"), Series(np.ones_like(TIME), "T_L step"))
    return MethodStepsData(TIME, ("K = 1", "K = 2"), designs, models, "joint1: steps")


def _summary() -> SummaryData:
    values = np.array([[1.0, 2.0], [30.0, np.nan]])  # a decade or more: a log axis
    panels = (SummaryPanel("IAE", values), SummaryPanel("ITAE", values / 10.0 + 1.0))
    verdicts = np.array([["all", "scope"], ["no", ""]], dtype=object)
    return SummaryData(("joint1", "joint2"), ("qft", "hinf"), panels, "summary", verdicts)


def _sweep(pareto: bool = True) -> SweepData:
    trials = np.arange(6.0)
    panel = HistoryPanel(
        "iae", Points(trials[:3], np.array([3.0, 2.0, np.nan])), Points(trials[3:], trials[3:]),
        Points(trials, np.array([3.0, 2.0, 2.0, 2.0, 2.0, 2.0])),
    )  # fmt: skip
    empty = HistoryPanel("effort", Points(trials[:0], trials[:0]), Points(trials, trials),
                         Points(trials[:0], trials[:0]))  # fmt: skip
    front = Points(np.array([1.0, 2.0, 500.0]), np.array([5.0, 3.0, 1.0]))
    found = ParetoData(
        ("iae", "effort"), Points(np.array([4.0]), np.array([6.0])),
        Points(np.array([np.nan, 3.0]), np.array([1.0, np.inf])), front, (1, 4, 7), "front",
    )  # fmt: skip
    return SweepData(HistoryData((panel, empty), "history"), found if pareto else None)


def _robot(linear: bool) -> RobotCaseData:
    q = np.vstack([np.sin(TIME), np.cos(TIME)])
    beside = LinearRun(TIME, 1.1 * q, 0.1 * q) if linear else None
    return RobotCaseData(
        TIME, ("joint 1", "joint 2"), q, q + 0.1, 0.1 * q, 3.0 * q, beside, "robot: step (step)",
        "applied voltage (peak 3 V)",
    )  # fmt: skip


@pytest.mark.parametrize(
    ("draw", "data"),
    [
        (qft.nichols_templates, _templates()),
        (qft.nichols_templates, _many_templates()),
        (loops.bode, _bode()),
        (loops.bode, _bode(designs=3)),
        (loops.nyquist, _nyquist()),
        (loops.nyquist, _nyquist(designs=3)),
        (qft.nichols_bounds, _bounds()),
        (qft.nichols_bounds, _bounds(_nominal())),
        (qft.validation, _validation()),
        (qft.step_responses, _steps()),
        (hinf.sigma, _sigma()),
        (bench.method_steps, _method_steps()),
        (bench.summary, _summary()),
        (sweep.history, _sweep().history),
        (sweep.pareto, _sweep().pareto),
        (robot.robot_case, _robot(linear=True)),
        (robot.robot_case, _robot(linear=False)),
    ],
)
def test_every_figure_is_written_as_one_png(tmp_path, draw, data):
    path = draw(data, tmp_path / "figure.png")
    assert path == tmp_path / "figure.png" and _is_png(path)
    _only(tmp_path, "figure.png")


def test_the_nominal_loop_changes_the_bounds_chart(tmp_path):
    alone = qft.nichols_bounds(_bounds(), tmp_path / "bounds.png")
    shaped = qft.nichols_bounds(_bounds(_nominal()), tmp_path / "loop.png")
    assert alone.read_bytes() != shaped.read_bytes()


def test_a_legend_names_the_frequencies_it_is_handed_only(tmp_path):
    few = qft.nichols_templates(_many_templates(), tmp_path / "few.png")
    many = _many_templates()
    named = TemplatesData(many.frequencies, many.phase, many.magnitude, "many",
                          tuple(float(w) for w in many.frequencies[::3]))  # fmt: skip
    crowded = qft.nichols_templates(named, tmp_path / "crowded.png")
    assert few.read_bytes() != crowded.read_bytes()


def test_the_summary_draws_the_verdicts(tmp_path):
    plain = dataclasses.replace(_summary(), verdicts=None)
    marked = bench.summary(_summary(), tmp_path / "marked.png")
    unmarked = bench.summary(plain, tmp_path / "plain.png")
    assert marked.read_bytes() != unmarked.read_bytes()


@pytest.mark.slow
def test_a_loop_shaping_set_writes_its_seven_files(tmp_path):
    data = LoopShapingData(
        _templates(), _bounds(), _bounds(_nominal()), _validation(), _steps(), _bode(), _nyquist()
    )
    written = qft.loop_shaping(data, tmp_path / "figures")
    assert [p.name for p in written] == list(qft.FIGURES)
    assert all(_is_png(p) for p in written)
    _only(tmp_path / "figures", *qft.FIGURES)


@pytest.mark.slow
def test_a_mixed_sensitivity_set_writes_sigma_and_steps(tmp_path):
    data = MixedSensitivityData(_sigma(), _steps(), _bode(), _nyquist())
    written = hinf.mixed_sensitivity(data, tmp_path)
    names = ["sigma.png", "steps.png", "bode.png", "nyquist.png"]
    assert [p.name for p in written] == names == list(hinf.FIGURES)
    _only(tmp_path, *hinf.FIGURES)


@pytest.mark.slow
def test_a_benchmark_writes_steps_per_loop_and_the_summary(tmp_path):
    steps = {"joint1": _method_steps(), "joint2": _method_steps()}
    data = BenchData(steps, _summary(), {"joint1": _bode(2)}, {"joint1": _nyquist(2)})
    written = bench.benchmark(data, tmp_path / "figures")
    names = ["steps_joint1.png", "bode_joint1.png", "nyquist_joint1.png", "steps_joint2.png",
             "summary.png"]  # fmt: skip
    assert [p.name for p in written] == names
    _only(tmp_path / "figures", *names)


@pytest.mark.parametrize(("pareto", "names"), [(True, ["history.png", "pareto.png"]),
                                               (False, ["history.png"])])  # fmt: skip
def test_a_sweep_writes_its_history_and_a_front_when_there_is_one(tmp_path, pareto, names):
    written = sweep.sweep(_sweep(pareto), tmp_path)
    assert [p.name for p in written] == names
    _only(tmp_path, *names)


def test_missing_folders_are_created(tmp_path):
    path = qft.nichols_templates(_templates(), tmp_path / "a" / "b" / "templates.png")
    assert _is_png(path)
    _only(tmp_path / "a" / "b", "templates.png")


def test_a_failure_while_writing_leaves_no_file(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    def broken(self, stream, **kwargs):
        stream.write(PNG_SIGNATURE + b"partial")  # half a file, then the failure
        raise RuntimeError("disk full")

    monkeypatch.setattr(Figure, "savefig", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        qft.nichols_templates(_templates(), tmp_path / "templates.png")
    assert not any(tmp_path.iterdir())


def test_a_failure_while_drawing_keeps_the_previous_file(tmp_path):
    path = qft.step_responses(_steps(), tmp_path / "steps.png")
    before = path.read_bytes()
    steps = _steps()
    broken = StepsData(TIME, steps.outputs, Series(np.ones(3), "r"), (), "too short a reference")
    with pytest.raises(ValueError, match="same first dimension"):
        qft.step_responses(broken, path)
    assert path.read_bytes() == before
    _only(tmp_path, "steps.png")


def test_an_unwritable_destination_raises_and_leaves_nothing(tmp_path):
    # A regular file where a folder should be: no user, root included, can write below it.
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(OSError):
        qft.nichols_templates(_templates(), blocker / "templates.png")
    _only(tmp_path, "file")


def test_importing_the_figures_imports_neither_matplotlib_nor_the_harness():
    modules = ", ".join(f"tuner.report.figures.{m}" for m in MODULES)
    code = (
        f"import sys, {modules}; "
        "print('matplotlib' in sys.modules, "
        "any(m.startswith('tuner.harness') for m in sys.modules))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "False False"
