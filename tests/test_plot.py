"""Tests of tuner.plot: every figure is written as a complete PNG, atomically, or not at all.

The design drawn is the manipulator's joint 1 with the seed paper's QFT design (Table I, Link 1:
PID 43.5 + 8.5/s + 5 s, prefilter 3.815/(s + 3.815); ``problems/manipulator.toml``).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tuner.errors import SpecError
from tuner.lti.response import freqresp
from tuner.qft_charts.bounds import bounds
from tuner.qft_charts.templates import templates
from tuner.report import plot
from tuner.spec import problem

MANIPULATOR = Path(__file__).resolve().parents[1] / "problems" / "manipulator.toml"
#: The first eight bytes of every PNG file (PNG specification, section 5.2).
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
W = np.array([0.2, 1.0, 5.0, 20.0, 60.0])


@pytest.fixture(scope="module")
def joint1():
    return problem.load(MANIPULATOR).loop("joint1")


@pytest.fixture(scope="module")
def design(joint1):
    return joint1.reference("paper_qft").design("joint1")


@pytest.fixture(scope="module")
def joint1_templates(joint1):
    return templates(joint1.plant, W, grid_points=4, edge_points=6)


@pytest.fixture(scope="module")
def joint1_bounds(joint1, joint1_templates):
    return bounds(joint1, joint1_templates)


@pytest.fixture(scope="module")
def nominal_loop(joint1, design):
    w = np.logspace(-2, 3, 400)
    plant = joint1.plant.evaluate(joint1.plant.nominal_sample())
    return w, (freqresp(plant, w) * freqresp(design.controller, w))[0]


def _is_png(path: Path) -> bool:
    data = path.read_bytes()
    return len(data) > 1000 and data[:8] == PNG_SIGNATURE


def _only(folder: Path, name: str) -> None:
    """``folder`` holds exactly ``name``: no temporary file is left beside it."""
    assert sorted(p.name for p in folder.iterdir()) == [name]


def test_nichols_templates(tmp_path, joint1_templates):
    path = plot.nichols_templates(joint1_templates, tmp_path / "templates.png")
    assert path == tmp_path / "templates.png" and _is_png(path)
    _only(tmp_path, "templates.png")


def test_nichols_bounds_alone_and_with_the_nominal_loop(tmp_path, joint1_bounds, nominal_loop):
    alone = plot.nichols_bounds(joint1_bounds, tmp_path / "bounds.png")
    shaped = plot.nichols_bounds(joint1_bounds, tmp_path / "loop.png", loop_nominal=nominal_loop)
    assert _is_png(alone) and _is_png(shaped)
    assert alone.read_bytes() != shaped.read_bytes()


def test_nichols_bounds_repeat_across_a_loop_phase_beyond_minus_360(tmp_path, joint1_bounds):
    w = np.logspace(-1, 2, 200)
    delayed = 10.0 / (1j * w) ** 2 * np.exp(-1j * w * 0.2)  # phase reaches far below -360
    path = plot.nichols_bounds(joint1_bounds, tmp_path / "delay.png", loop_nominal=(w, delayed))
    assert _is_png(path)
    assert plot._phase_shifts(np.array([-180.0, -700.0])) == [-360.0, 0.0]


def test_nichols_bounds_rejects_a_malformed_nominal_loop(tmp_path, joint1_bounds):
    with pytest.raises(SpecError, match="loop_nominal"):
        plot.nichols_bounds(joint1_bounds, tmp_path / "x.png", loop_nominal=([1.0], [1.0, 2.0]))
    assert not any(tmp_path.iterdir())


def test_validation(tmp_path, joint1, design):
    samples = joint1.plant.corners().concat(joint1.plant.edges(5))
    path = plot.validation(joint1, design, tmp_path / "validation.png", samples=samples)
    assert _is_png(path)


def test_validation_with_default_samples_and_every_magnitude_kind(tmp_path, joint1, design):
    loop = problem.from_dict(
        {
            "name": "t",
            "loops": {
                "a": {
                    "plant": joint1.plant.expression.text,
                    "parameters": {"K": [0.825, 0.975], "T": [0.05, 0.4]},
                    "qft": {
                        "stability": 1.3,
                        "sensitivity": {"bound": "2*s/(s + 1)", "up_to": 50},
                        "input_disturbance": "0.1",
                        "control_effort": {"bound": "100", "from": 1},
                    },
                }
            },
        }
    ).loop("a")
    assert _is_png(plot.validation(loop, design, tmp_path / "all.png"))


def test_step_responses(tmp_path, joint1, design):
    path = plot.step_responses(joint1, design, tmp_path / "steps.png")
    assert _is_png(path)


def test_step_responses_without_a_prefilter(tmp_path, joint1):
    design = joint1.reference("paper_hinf").design("joint1")
    assert _is_png(plot.step_responses(joint1, design, tmp_path / "hinf.png"))


def test_design_figures_writes_every_figure(tmp_path, joint1, design):
    written = plot.design_figures(joint1, design, tmp_path / "figures", frequencies=W)
    assert [p.name for p in written] == list(plot.FIGURES)
    assert all(_is_png(p) for p in written)
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == sorted(plot.FIGURES)


def test_design_figures_takes_the_frequencies_of_a_designer_record(joint1, design):
    record = type(design)(design.controller, design.prefilter, info={"design_frequencies": [2.0]})
    np.testing.assert_array_equal(plot._design_frequencies(joint1, record, None), [2.0])
    # Without any: from two decades below to one above the nominal loop's crossover, where
    # |0.825 (5 (jw)^2 + 43.5 jw + 8.5)| = |(jw)^2 (0.05 jw + 1)|, a cubic in x = w^2:
    # 0.0025 x^3 + x^2 - 0.825^2 (25 x^2 - (2*5*8.5 - 43.5^2) x + 8.5^2) = 0.
    k = 0.825**2
    cubic = [0.0025, 1.0 - 25.0 * k, k * (2 * 5 * 8.5 - 43.5**2), -k * 8.5**2]
    crossover = math.sqrt(max(r.real for r in np.roots(cubic) if abs(r.imag) < 1e-9))
    fallback = plot._design_frequencies(joint1, design, None)
    assert fallback.size == 8
    np.testing.assert_allclose(
        [fallback[0], fallback[-1]], [crossover / 100, crossover * 10], rtol=1e-3
    )


def test_missing_folders_are_created(tmp_path, joint1_templates):
    path = plot.nichols_templates(joint1_templates, tmp_path / "a" / "b" / "templates.png")
    assert _is_png(path)
    _only(tmp_path / "a" / "b", "templates.png")


def test_a_failure_while_writing_leaves_no_file(tmp_path, monkeypatch, joint1_templates):
    from matplotlib.figure import Figure

    def broken(self, stream, **kwargs):
        stream.write(PNG_SIGNATURE + b"partial")  # half a file, then the failure
        raise RuntimeError("disk full")

    monkeypatch.setattr(Figure, "savefig", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        plot.nichols_templates(joint1_templates, tmp_path / "templates.png")
    assert not any(tmp_path.iterdir())


def test_a_failure_while_drawing_keeps_the_previous_file(tmp_path, joint1, design, monkeypatch):
    path = plot.step_responses(joint1, design, tmp_path / "steps.png")
    before = path.read_bytes()

    def broken(*args, **kwargs):
        raise ValueError("drawing failed")

    monkeypatch.setattr(plot, "_reference", broken)
    with pytest.raises(ValueError, match="drawing failed"):
        plot.step_responses(joint1, design, path)
    assert path.read_bytes() == before
    _only(tmp_path, "steps.png")


def test_an_unwritable_destination_raises_and_leaves_nothing(tmp_path, joint1_templates):
    # A regular file where a folder should be: no user, root included, can write below it.
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(OSError):
        plot.nichols_templates(joint1_templates, blocker / "templates.png")
    _only(tmp_path, "file")


def test_importing_tuner_plot_does_not_import_matplotlib():
    code = "import sys, tuner.report.plot; print('matplotlib' in sys.modules)"
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "False"
