"""The robot commands: ``tuner identify`` and ``tuner simulate``, their files and exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tuner.cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, main
from tuner.spec import problem as problem_mod

ROOT = Path(__file__).resolve().parents[2]
PUMA = str(ROOT / "problems" / "robots" / "puma560.toml")
MANIPULATOR = str(ROOT / "problems" / "manipulator.toml")


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_identify_writes_a_problem_and_its_fits(capsys, tmp_path):
    out = tmp_path / "id.toml"
    code, text, err = run(
        capsys, "identify", PUMA, "--joints", "2,3", "--points", "2", "--specs", MANIPULATOR,
        "--out", str(out),
    )  # fmt: skip
    assert code == EXIT_OK, err
    assert "intervals (covering every fit" in text
    problem = problem_mod.load(out)
    assert list(problem.loops) == ["joint2", "joint3"]
    report = json.loads(out.with_suffix(".json").read_text(encoding="utf-8"))
    assert len(report["experiments"]) == 4
    assert report["intervals"]["joint2"]["K"] == [
        next(p for p in problem.loop("joint2").plant.parameters if p.name == "K").low,
        next(p for p in problem.loop("joint2").plant.parameters if p.name == "K").high,
    ]
    assert "Regenerate with: tuner identify" in out.read_text(encoding="utf-8")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--joints", "1,9", "--points", "2"], "no joint 9"),
        (["--joints", "x", "--points", "2"], "not a comma-separated list"),
        (["--points", "0"], "too few operating points"),
        (["--points", "1", "--noise", "-1"], "wrong noise level"),
    ],
)
def test_identify_bad_input_exits_2(capsys, argv, message):
    code, _, err = run(capsys, "identify", PUMA, *argv)
    assert code == EXIT_BAD_INPUT
    assert message in err
    assert "Traceback" not in err


@pytest.mark.slow
def test_simulate_scores_designs_and_writes_results(capsys, tmp_path):
    problem = tmp_path / "id.toml"
    assert run(capsys, "identify", PUMA, "--joints", "1", "--points", "2", "--specs",
               MANIPULATOR, "--out", str(problem))[0] == EXIT_OK  # fmt: skip
    designs = tmp_path / "designs"
    code, _, err = run(capsys, "design", str(problem), "--loop", "all", "--starts", "1",
                       "--out", str(designs / "joint1.json"))  # fmt: skip
    assert code == EXIT_OK, err
    code, text, err = run(
        capsys, "simulate", PUMA, "--designs", str(designs), "--problem", str(problem),
        "--configurations", "1", "--horizon", "6", "--out", str(tmp_path / "sim"),
        "--plot", str(tmp_path / "fig"),
    )  # fmt: skip
    assert code in (EXIT_OK, EXIT_FAILED), err
    record = json.loads((tmp_path / "sim" / "validation.json").read_text(encoding="utf-8"))
    assert [c["scenario"] for c in record["cases"]] == ["step1", "trajectory"]
    assert record["options"]["method"] == "LSODA"
    assert code == (EXIT_OK if record["stable"] else EXIT_FAILED)
    assert (tmp_path / "fig" / "step1.png").stat().st_size > 0
    assert "Regenerate with `tuner simulate" in (tmp_path / "sim" / "README.md").read_text()
    assert "lin iae" in text


def test_simulate_bad_design_exits_2(capsys, tmp_path):
    path = tmp_path / "d.json"
    path.write_text(json.dumps({"loop": "wrist", "controller": {"num": [1], "den": [1]}}))
    code, _, err = run(capsys, "simulate", PUMA, "--designs", str(path))
    assert code == EXIT_BAD_INPUT
    assert "a robot design must be for a loop named jointN" in err
    code, _, err = run(capsys, "simulate", PUMA, "--designs", str(tmp_path))
    assert code == EXIT_BAD_INPUT  # d.json is not a joint*.json design
