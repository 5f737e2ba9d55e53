"""Hostile names on every writing command: a name that would become a path outside the output
folder (``../x/y``, an absolute path, ``a/b``, ``..``), a hidden name, a name that Unicode
normalisation changes (a full-width ``ｋ``), an empty name and a 1000-character name are refused at
load, with exit code 2 and a message naming the file and the key, and nothing is written anywhere
(the issue's audit: 6 of 7 commands wrote outside their folder, 44 files).

Every command runs in a fresh folder (``work/``, the current folder, so that the default output
folders ``results/...`` land there too); the absolute name points into the test's own folder, so
that a write through it would be seen.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tuner import settings
from tuner.cli import EXIT_BAD_INPUT, EXIT_OK, main

ROOT = Path(__file__).resolve().parents[2]
PUMA = ROOT / "problems" / "robots" / "puma560.toml"

#: The hostile names; "{abs}" stands for an absolute path into the test's folder.
HOSTILE = ["../x/y", "{abs}", "a/b", "..", ".hidden", "ｋ", "", "x" * 1000]


def problem_text(name: str = "tiny", loop: str = "main") -> str:
    """The runs' tiny problem (an integrator with a lag, one uncertain gain) named ``name``,
    its loop named ``loop`` (JSON strings are TOML basic strings)."""
    return (
        f"name = {json.dumps(name)}\n"
        f"[loops.{json.dumps(loop)}]\n"
        'plant = "K/(s*(s + 1))"\n'
        "parameters = { K = [1, 2] }\n"
        'qft = { stability = 1.5, controller = "pid" }\n'
        "evaluate = { horizon = 20, samples = 5 }\n"
    )


def snapshot(folder: Path) -> set[Path]:
    return set(folder.rglob("*"))


@pytest.fixture
def where(tmp_path, monkeypatch):
    """``(inputs, work)``: the folder of the input files, and the (current) working folder."""
    inputs, work = tmp_path / "in", tmp_path / "work"
    inputs.mkdir()
    work.mkdir()
    monkeypatch.chdir(work)
    return inputs, work


def refused(capsys, tmp_path: Path, argv: list[str], source: Path | None, message: str) -> None:
    """Run ``argv``: exit 2, the message (and ``source``) on standard error, no traceback, and
    no file or folder made anywhere under ``tmp_path``."""
    before = snapshot(tmp_path)
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT, err
    assert message in err
    assert source is None or str(source) in err
    assert "Traceback" not in err
    assert snapshot(tmp_path) - before == set()


def hostile(name: str, tmp_path: Path) -> str:
    return name.replace("{abs}", str(tmp_path / "abs" / "y"))


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("name", HOSTILE)
@pytest.mark.parametrize(
    "argv",
    [
        ["design", "{problem}", "--loop", "all", "--out", "out"],
        ["design", "{problem}", "--loop", "all", "--plot", "figures"],
        ["bench", "{problem}", "--out", "out", "--no-plots"],
        ["check", "{problem}"],
    ],
    ids=["design-out", "design-plot", "bench-out", "check"],
)
def test_a_hostile_loop_name_is_refused_at_load(capsys, tmp_path, where, name, argv):
    inputs, _ = where
    name = hostile(name, tmp_path)
    problem = write(inputs, "p.toml", problem_text(loop=name))
    argv = [str(problem) if a == "{problem}" else a for a in argv]
    refused(capsys, tmp_path, argv, problem, "invalid loop name")


@pytest.mark.parametrize("name", HOSTILE)
def test_a_hostile_problem_name_is_refused_before_bench_makes_its_default_folder(
    capsys, tmp_path, where, name
):
    inputs, _ = where
    problem = write(inputs, "p.toml", problem_text(name=hostile(name, tmp_path)))
    refused(capsys, tmp_path, ["bench", problem, "--no-plots"], problem, "invalid problem name")


@pytest.mark.parametrize("name", HOSTILE)
def test_a_hostile_plan_name_is_refused_before_batch_makes_its_default_folder(
    capsys, tmp_path, where, name
):
    inputs, _ = where
    write(inputs, "tiny.toml", problem_text())
    text = f'name = {json.dumps(hostile(name, tmp_path))}\nproblems = ["tiny.toml"]\n'
    plan = write(inputs, "plan.toml", text + 'methods = ["reference"]\n')
    refused(capsys, tmp_path, ["batch", plan], plan, "invalid plan name")


@pytest.mark.parametrize("name", HOSTILE)
def test_a_hostile_sweep_name_is_refused_before_sweep_makes_its_default_folder(
    capsys, tmp_path, where, name
):
    inputs, _ = where
    write(inputs, "tiny.toml", problem_text())
    text = (
        f'name = {json.dumps(hostile(name, tmp_path))}\nproblem = "tiny.toml"\nloop = "main"\n'
        'method = "qft"\n[objectives]\niae = "minimize"\n[space]\n"qft.stability" = [1.2, 1.5]\n'
    )
    space = write(inputs, "space.toml", text)
    refused(capsys, tmp_path, ["sweep", space, "--trials", "1"], space, "invalid sweep name")


@pytest.mark.parametrize("name", [n for n in HOSTILE if n])  # an empty one: "needs the name"
def test_a_hostile_study_name_is_refused_before_sweep_show_reads_its_default_folder(
    capsys, tmp_path, where, name
):
    refused(capsys, tmp_path, ["sweep", "show", hostile(name, tmp_path)], None, "STUDY")


def test_a_plan_without_a_name_is_named_by_its_file_and_that_name_is_checked(
    capsys, tmp_path, where
):
    inputs, _ = where
    write(inputs, "tiny.toml", problem_text())
    plan = write(inputs, ".hidden.toml", 'problems = ["tiny.toml"]\nmethods = ["reference"]\n')
    refused(capsys, tmp_path, ["batch", plan], plan, "the file's name, as it sets no 'name'")


@pytest.mark.parametrize("name", HOSTILE)
def test_a_reproduction_of_a_problem_with_a_hostile_loop_name_is_refused(
    capsys, tmp_path, where, name
):
    inputs, _ = where
    problem = write(inputs, "p.toml", problem_text(loop=hostile(name, tmp_path)))
    reproduction = write(inputs, "r.toml", 'problem = "p.toml"\n')
    argv = ["reproduce", reproduction, "--out", "out"]
    refused(capsys, tmp_path, argv, problem, "invalid loop name")


@pytest.mark.parametrize("name", ["../x/y", "{abs}", "a/b", ".hidden", "ｋ"])
def test_a_hostile_reproduction_name_is_refused(capsys, tmp_path, where, name):
    # ("..", "" name existing folders: refused as unreadable reproduction files.)
    argv = ["reproduce", hostile(name, tmp_path), "--out", "out"]
    refused(capsys, tmp_path, argv, None, "invalid reproduction name")


@pytest.mark.parametrize("name", HOSTILE)
@pytest.mark.parametrize(
    "argv",
    [
        ["identify", "{robot}", "--joints", "1", "--points", "2", "--out", "id.toml"],
        ["simulate", "{robot}", "--designs", "{robot}", "--out", "sim", "--plot", "figures"],
    ],
    ids=["identify", "simulate"],
)
def test_a_hostile_robot_name_is_refused_at_load(capsys, tmp_path, where, name, argv):
    inputs, _ = where
    text = PUMA.read_text(encoding="utf-8").replace(
        'name = "puma560"', f"name = {json.dumps(hostile(name, tmp_path))}", 1
    )
    robot = write(inputs, "robot.toml", text)
    argv = [str(robot) if a == "{robot}" else a for a in argv]
    refused(capsys, tmp_path, argv, robot, "invalid robot name")


def test_a_robot_name_too_long_to_name_its_identified_problem_is_refused_before_identifying(
    capsys, tmp_path, where
):
    inputs, _ = where
    name = "r" * (settings.NAME_MAX_LENGTH - 1)  # a name, but not with "-identified" appended
    text = PUMA.read_text(encoding="utf-8").replace('name = "puma560"', f'name = "{name}"', 1)
    robot = write(inputs, "robot.toml", text)
    argv = ["identify", robot, "--joints", "1", "--points", "2", "--out", "id.toml"]
    refused(capsys, tmp_path, argv, robot, "the identified problem's name")


def test_the_robot_file_names_its_robot_as_the_hostile_tests_assume():
    assert 'name = "puma560"' in PUMA.read_text(encoding="utf-8")


def test_a_name_like_a_reserved_windows_device_is_accepted(capsys, where):
    inputs, _ = where
    problem = write(inputs, "p.toml", problem_text(name="con", loop="con"))
    assert main(["check", str(problem)]) == EXIT_OK
    assert "problem 'con' is valid" in capsys.readouterr().out
