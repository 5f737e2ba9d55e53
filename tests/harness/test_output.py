"""A benchmark run's output folder: replaced as a whole or not at all (an interrupt during the
figures leaves the earlier run's folder as it was), never a folder of the user's."""

from __future__ import annotations

import pytest

from tuner.errors import SpecError
from tuner.harness import output
from tuner.harness import run as harness
from tuner.harness.finished import PARTIAL
from tuner.spec import problem as problem_mod

TINY = {
    "name": "tiny",
    "loops": {
        "main": {
            "plant": "K/(s*(s + 1))",
            "parameters": {"K": [1, 2]},
            "qft": {"stability": 1.5},
            "evaluate": {"horizon": 20, "samples": 5},
            "reference": {"lead": {"controller": "0.5*(s + 0.2)/(s + 2)"}},
        }
    },
}


@pytest.fixture(scope="module")
def result():
    """The reference design of the tiny problem, scored (no designer runs: fast)."""
    return harness.run(problem_mod.from_dict(TINY), ["reference"])


def _figure(name: str):
    def draw(folder):
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / name
        path.write_text(name)
        return [path]

    return draw


def _tree(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*")
            if p.is_file()}  # fmt: skip


def test_a_new_run_replaces_the_whole_folder(result, tmp_path):
    out = tmp_path / "out"
    output.write(result, out, command="first", figures=_figure("old.png"))
    (out / PARTIAL).mkdir()
    (out / PARTIAL / "step.json").write_text("{}")  # an earlier run's finished step
    written = output.write(result, out, command="second", figures=_figure("new.png"))
    assert {p.relative_to(out).as_posix() for p in written} == set(_tree(out))
    assert "figures/new.png" in _tree(out) and "figures/old.png" not in _tree(out)
    assert not (out / PARTIAL).exists()
    assert "second" in (out / output.README).read_text()
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_ctrl_c_during_the_figures_leaves_the_earlier_folder_as_it_was(result, tmp_path):
    out = tmp_path / "out"
    output.write(result, out, command="first", figures=_figure("old.png"))
    before = _tree(out)

    def interrupted(folder):
        _figure("new.png")(folder)  # half of the figures drawn, the tables already written
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        output.write(result, out, command="second", figures=interrupted)
    assert _tree(out) == before
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no staging folder, no .tmp file


def test_a_folder_that_is_not_an_earlier_output_is_refused(result, tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(SpecError, match="holds files that are not an earlier output"):
        output.write(result, tmp_path, command="bench")
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]
