"""Every script in examples/ runs, with fast settings, and shows what it says it shows.

Reference values: a unit-DC prefilter ahead of a loop whose plant has an integrator tracks a step
with zero steady-state error (final-value theorem), so the motor example's y(5 s) is near 1; the
paper's designs (problems/manipulator.toml) appear in the tables by their reference names.
"""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def example(name: str):
    return runpy.run_path(str(EXAMPLES / name), run_name="example")["main"]


def test_every_example_is_tested():
    tested = {"design_all_joints.py", "custom_plant_family.py", "latex_table.py"}
    assert {p.name for p in EXAMPLES.glob("*.py")} == tested


@pytest.mark.slow
def test_design_all_joints(capsys):
    text = example("design_all_joints.py")(["--starts", "1", "--no-descend", "--samples", "5"])
    out = capsys.readouterr().out
    for joint in ("joint1", "joint2", "joint3"):
        assert f"{joint}: certified" in out and joint in text
    assert text.count("paper_qft") == 3 and text.count("tuner") >= 3


@pytest.mark.slow
def test_custom_plant_family():
    found = example("custom_plant_family.py")(["--starts", "1"])
    assert found["design"].status == "certified" and found["certificate"].passed
    assert np.all(np.real(found["poles"]) < 0)
    assert found["step"][-1] == pytest.approx(1.0, abs=0.02)


@pytest.mark.slow
def test_latex_table(tmp_path, capsys):
    out = tmp_path / "table.tex"
    text = example("latex_table.py")(
        ["--methods", "reference", "--samples", "5", "--out", str(out)]
    )
    assert out.read_text(encoding="utf-8") == text == capsys.readouterr().out
    assert r"\begin{table}" in text and r"\toprule" in text
    assert "paper\\_qft" in text and "paper\\_hinf" in text
