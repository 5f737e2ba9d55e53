"""Fuzzed files through the command line, in-process: ``tuner check`` and ``tuner verify``
follow the exit codes (0 pass, 1 a failed verdict, 2 bad input), and no traceback reaches the
user (issue 21: "no traceback reaches the user for any input in the fuzz corpus")."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given
from hypothesis import settings as hsettings

from tests.fuzz import strategies
from tuner.cli import main

#: The exit codes a user may see for any file (3, an internal error, is a bug).
CONTRACT = {0, 1, 2}
COMMANDS = hsettings(
    max_examples=12,
    deadline=None,  # tuner verify's full certificate (600 random plants) on the tiny loop
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.function_scoped_fixture,
    ],
)


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    found = tmp_path_factory.mktemp("fuzz-cli")
    (found / strategies.TINY_FILE).write_text(strategies.TINY_PROBLEM, encoding="utf-8")
    return found


def run(argv: list[str], capsys) -> int:
    """``tuner ARGV`` in-process; no exception but SystemExit may leave main."""
    capsys.readouterr()
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own exit
        code = exc.code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if code == 2:
        assert err.startswith("tuner: error: ") or err.startswith("usage:"), err
    return code


@COMMANDS
@given(text=strategies.problem_texts())
def test_check_follows_the_exit_codes(folder, capsys, text):
    path = folder / "problem.toml"
    path.write_text(text, encoding="utf-8")
    assert run(["check", str(path)], capsys) in CONTRACT


@pytest.mark.slow
@COMMANDS
@given(text=strategies.design_texts())
def test_verify_follows_the_exit_codes(folder, capsys, text):
    path = folder / "design.json"
    path.write_text(text, encoding="utf-8")
    problem = str(folder / strategies.TINY_FILE)
    argv = ["verify", problem, "--loop", "main", "--design", str(path)]
    assert run(argv, capsys) in CONTRACT


#: The audit's design beyond floating point (issue 21): bad input now, its coefficients outside
#: settings.COEFF_MIN_MAGNITUDE .. COEFF_MAX_MAGNITUDE (the certificate's verdict on such a design
#: built in Python: tests/certificate/test_verify.py).
AUDIT_DESIGN = '{"controller": {"num": [1e308], "den": [1e-308, 1]}}'


@pytest.mark.parametrize(("design", "codes"), [("lead", {0, 1}), ("audit.json", {2})])
def test_verify_of_a_reference_and_of_an_audit_design(folder, capsys, design, codes):
    (folder / "audit.json").write_text(AUDIT_DESIGN, encoding="utf-8")
    given = design if design == "lead" else str(folder / design)
    argv = ["verify", str(folder / strategies.TINY_FILE), "--loop", "main", "--design", given]
    assert run(argv, capsys) in codes
