"""The public API: the full path in code alone, the same errors as the command line, doctests.

Reference values: the seed paper's joint 1 (eq. 9, ``K/(s (T s + 1))`` over K in [0.825, 0.975],
T in [0.05, 0.4]) with its specs (eqs. 15-16) and its Table I PID; python-control's own
``feedback`` for the closed loops; and the problem parser (through ``tuner check``) for errors.
"""

from __future__ import annotations

import doctest
import json
from pathlib import Path

import control
import numpy as np
import pytest

import tuner
from tuner import api, files, settings
from tuner.cli import EXIT_BAD_INPUT, main
from tuner.errors import SpecError
from tuner.harness.score import design_flags
from tuner.spec.specs import ControllerStructure

ROOT = Path(__file__).resolve().parents[1]
MANIPULATOR = ROOT / "problems" / "manipulator.toml"

# The paper's tracking bounds (eq. 16) as python-control systems, T_L = 200/((s+4)(s+5)(s+20)).
LOWER = control.tf([200], np.polymul(np.polymul([1, 4], [1, 5]), [1, 20]))
UPPER = control.tf([3.2, 64], [1, 8, 64])


def joint1(K, T):
    """Joint 1 of the seed paper (eq. 9), built with python-control."""
    return control.tf([K], [T, 1, 0])


def joint1_loop():
    return api.loop(
        "joint1",
        plant=joint1,
        parameters={"K": [0.825, 0.975], "T": [0.05, 0.4]},
        nominal={"K": 0.825, "T": 0.05},
        qft={"stability": 1.3, "tracking": {"lower": LOWER, "upper": UPPER, "up_to": 20}},
        evaluate={"horizon": 10, "samples": 10},
    )


@pytest.mark.slow
def test_full_path_in_code_alone():
    loop = joint1_loop()
    pid = ControllerStructure("pid")  # a typed option passes as is (a name would be converted)
    record = api.design(loop, "qft", controller=pid, prefilter="first-order", starts=1)
    assert record.status == "certified" and record.loop == "joint1"
    # The designer's claim is re-checked here by the independent certificate.
    certificate = api.verify(loop, record)
    assert certificate.passed
    # Passed: no spec misses by more than the certificate's tolerance (a least-Kd design lies on
    # its bounds).
    assert all(
        s.margin_db >= -settings.SPEC_TOL_DB for s in certificate.specs if s.passed is not None
    )
    scores = api.evaluate(loop, record)
    assert bool(scores.corners.stable.all()) and len(scores.corners.samples) == 4
    row = api.record(loop, record, "ours")
    paper = api.record(loop, control.tf([5, 43.5, 8.5], [1, 0]), "paper")  # Table I, Link 1
    text = api.table([row, paper], "latex")
    assert "joint1" in text and "ours" in text and "paper" in text and r"\toprule" in text
    # The record and its certificate round-trip through their JSON forms.
    assert api.Design.from_dict(record.to_dict()) == record
    stored = api.certificate_from_dict(record.certificate)
    assert stored.to_dict() == record.certificate and stored.passed
    assert stored.scope is api.Scope.QFT  # the QFT designer's designs answer to the QFT specs
    assert api.certificate_from_dict(certificate.to_dict()).to_dict() == certificate.to_dict()
    # And the design leaves as python-control systems whose loops agree with control.feedback.
    loops = api.to_control(record, loop, {"K": 0.975, "T": 0.4})
    P, C = joint1(0.975, 0.4), loops.controller
    for w in (0.1, 3.0, 40.0):
        s = 1j * w
        np.testing.assert_allclose(loops.T(s), control.feedback(P * C, 1)(s), rtol=1e-10)
        np.testing.assert_allclose(loops.KS(s), control.feedback(C, P)(s), rtol=1e-10)
        np.testing.assert_allclose(loops.S(s) + loops.T(s), 1.0, rtol=1e-12)


def test_the_top_level_names_are_the_api():
    assert tuner.design is api.design and tuner.load is api.load and tuner.Design is api.Design
    for name in tuner.__all__:
        assert getattr(tuner, name) is not None
    with pytest.raises(AttributeError):
        tuner.no_such_name  # noqa: B018
    # The verbs are functions (no submodule of tuner shadows them), and every API name is here.
    for verb in ("verify", "evaluate", "bench", "design", "table", "load", "record"):
        assert callable(getattr(tuner, verb)) and getattr(tuner, verb) is getattr(api, verb)
    assert set(tuner.__all__) - {"API", "__version__", "api"} == set(api.__all__)


def cli_error(capsys, tmp_path, text):
    path = tmp_path / "p.toml"
    path.write_text(text)
    assert main(["check", str(path)]) == EXIT_BAD_INPUT
    return capsys.readouterr().err.strip().removeprefix(f"tuner: error: {path}: ")


@pytest.mark.parametrize(
    ("toml", "tables"),
    [
        ('plant = "K/s"\nparameters = { K = "big" }', {"plant": "K/s", "parameters": {"K": "big"}}),
        (
            'plant = "K/s"\nparameters = { K = [2, 1] }',
            {"plant": "K/s", "parameters": {"K": [2, 1]}},
        ),
        ('plant = "1/s"\nqft = { stability = -1 }', {"plant": "1/s", "qft": {"stability": -1}}),
        ('plant = "1/s"\nhinf = { WX = "1" }', {"plant": "1/s", "hinf": {"WX": "1"}}),
        ('plant = "1/s"\nspeed = 3', {"plant": "1/s", "speed": 3}),
    ],
)
def test_bad_input_gives_the_cli_message(capsys, tmp_path, toml, tables):
    expected = cli_error(capsys, tmp_path, f'name = "p"\n[loops.main]\n{toml}\n')
    with pytest.raises(SpecError) as caught:
        api.loop("main", **tables)
    assert str(caught.value) == f"<api>: {expected}"


def small_loop():
    return api.loop("main", plant="K/(s*(s + 1))", parameters={"K": [1, 2]}, qft={"stability": 1.5})


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda loop: api.design(loop, "pid-magic"), "unknown method"),
        (lambda loop: api.design(loop, "qft", speed=3), "options.speed: unknown option 'speed'"),
        (lambda loop: api.design(loop, "qft", starts=0), "`starts >= 1` must hold"),
        (lambda loop: api.design(loop, "qft", controller="fuzzy"), "unknown controller structure"),
        (lambda loop: api.verify(loop, object()), "wrong type"),
        # A string is the path of a design file (as on the command line), not an expression.
        (lambda loop: api.verify(loop, "43.5 + 5*s"), "cannot read design file"),
        (lambda loop: api.verify(loop, {"controller": {"num": [1]}}), "controller.den"),
        (lambda loop: api.verify(loop, control.tf([[[1], [1]]], [[[1, 1], [1, 2]]])), "MIMO"),
        (lambda loop: api.to_control(api.as_design(control.tf(1, 1)), loop, {"Q": 1}), "unknown"),
        (lambda loop: api.load(42), "expected a path or a mapping"),
        (lambda loop: api.certificate_from_dict({"passed": True}), "not a certificate"),
    ],
)
def test_bad_api_input_is_a_spec_error(call, words):
    with pytest.raises(SpecError) as caught:
        call(small_loop())
    assert words in str(caught.value)


def test_hinf_needs_weights_like_the_cli(capsys, tmp_path):
    # `tuner design --method hinf` on a loop without [hinf] weights: the same message.
    path = tmp_path / "p.toml"
    path.write_text('name = "p"\n[loops.main]\nplant = "1/(s + 1)"\n')
    assert main(["design", str(path), "--loop", "main", "--method", "hinf"]) == EXIT_BAD_INPUT
    cli = capsys.readouterr().err.strip().splitlines()[-1].removeprefix("tuner: error: ")
    with pytest.raises(SpecError) as caught:
        api.design(api.loop("main", plant="1/(s + 1)"), "hinf")
    assert str(caught.value) == cli


@pytest.mark.slow
def test_the_cli_is_the_api(capsys, tmp_path):
    # `tuner design` makes the record api.design makes (timings aside) ...
    argv = ["design", str(MANIPULATOR), "--loop", "joint2", "--method", "qft", "--starts", "1"]
    assert main([*argv, "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    joint2 = api.load(MANIPULATOR).loop("joint2")
    designed = api.design(joint2, "qft", starts=1)
    record = designed.to_dict()
    for document in (printed, record):
        document.pop("timings")
    # The printout adds the design's flags (tuner.harness.score.design_flags): an ideal PD.
    assert printed.pop("flags") == design_flags(joint2, designed) == ["improper"]
    assert printed == {"problem": "manipulator", **json.loads(files.dumps(record))}
    # ... and `tuner table` prints what api.table makes of the records api.write_results wrote.
    problem = api.load(MANIPULATOR)
    result = api.bench(problem, ["reference"], samples=2, loops=["joint3"])
    written = api.write_results(result, tmp_path, plots=False)
    records = tmp_path / "records.jsonl"
    assert records in written
    assert main(["table", str(records), "--format", "csv"]) == 0
    assert capsys.readouterr().out == api.table(records, "csv")


@pytest.mark.slow
def test_docstring_examples_run(monkeypatch):
    monkeypatch.chdir(ROOT)  # the examples read problems/manipulator.toml
    result = doctest.testmod(api, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 10 and result.failed == 0


@pytest.mark.slow
@pytest.mark.parametrize(("method", "scope"), [("qft", "qft"), ("hinf-robust", "hinf")])
def test_a_stiff_plant_loads_and_designs(method, scope):
    # problems/stiff-lags.toml (issue 18, item 6): the seed's Link 1 with four 1 ms lags, at its
    # nominal point K/(s (0.05 s + 1) (0.001 s + 1)^4), coefficients spanning 5e-14 to 1.
    loop = api.load(ROOT / "problems" / "stiff-lags.toml").loop("joint1")
    found = api.design(loop, method)
    assert found.status == "certified"
    # The designer's claim re-checked by the independent certificate in the designer's scope.
    assert api.verify(loop, found, scope=scope).passed
