"""Shared by the tests of tuner.runs: a tiny problem, and plan and space files built on it.

The problem is an integrator with a lag, one uncertain gain and a |T| bound, so that a QFT design
and its scoring take about a second; its reference design is hand-made. 1.5 and 1.6 bounds are
met by a PID; 0.9 cannot be met by any loop whose |T| reaches 1 at DC (an integrating loop:
T(0) = 1, Horowitz, "Quantitative Feedback Design Theory", 1993).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from tests import tiny

PROBLEM = tiny.PROBLEM

#: A plan of four tasks: QFT (one start, no descent) and the reference, at two |T| bounds.
PLAN = """
name = "tiny-batch"
problems = ["problems/*.toml"]
methods = ["qft", "reference"]
samples = 5
[grid]
"qft.stability" = [1.5, 1.6]
[grid.qft]
"options.starts" = 1
"options.descend" = false
"""

#: A space over the |T| bound: two bounds a PID meets, one no design meets.
SPACE = """
name = "{name}"
problem = "problems/tiny.toml"
loop = "main"
method = "{method}"
samples = 5
trials = {trials}
[fixed]
"options.descend" = false
"options.starts" = 1
[objectives]
itae = "minimize"
hf_gain = "minimize"
[sampler]
seed = 3
[space."qft.stability"]
choices = [1.5, 1.6, 0.9]
"""


def _write_problem(folder: Path) -> None:
    (folder / "problems").mkdir(parents=True, exist_ok=True)
    (folder / "problems" / "tiny.toml").write_text(PROBLEM)


@pytest.fixture(scope="session")
def plan_file(tmp_path_factory) -> Path:
    """The tiny plan beside the tiny problem (shared: a test that edits it copies it)."""
    folder = tmp_path_factory.mktemp("plan")
    _write_problem(folder)
    (folder / "plan.toml").write_text(PLAN)
    return folder / "plan.toml"


@pytest.fixture
def make_plan(tmp_path) -> Callable[[str], Path]:
    """Writes a plan of the given text beside the tiny problem (in the test's folder)."""

    def make(text: str) -> Path:
        _write_problem(tmp_path)
        path = tmp_path / "plan.toml"
        path.write_text(text)
        return path

    return make


@pytest.fixture
def make_space(tmp_path) -> Callable[..., Path]:
    """Writes the space ``NAME.toml`` (``trials``, ``method``) beside the tiny problem."""

    def make(name: str, trials: int = 3, method: str = "qft") -> Path:
        _write_problem(tmp_path)
        path = tmp_path / f"{name}.toml"
        path.write_text(SPACE.format(name=name, trials=trials, method=method))
        return path

    return make
