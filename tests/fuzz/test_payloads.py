"""No code executed by any payload (issue 21's audit: "no code executed by any of 635 payloads").

Every payload kind the audit names (``__import__``, attribute chains, lambda, f-strings,
comprehensions, walrus, eval/exec/open, Unicode look-alikes; :data:`strategies.PAYLOADS`) is put in
every expression-bearing field of a problem file and in a parameter's name, and in a plan's grid
and a sweep space's choices (which override a loop's table): each file is refused with a
SpecError and leaves no marker. A payload that names a marker is checked to leave it when Python
itself runs it, so the test would see an execution.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
import tomllib

import pytest

from tests.fuzz import strategies
from tuner import api
from tuner.errors import SpecError
from tuner.runs import plans
from tuner.runs.sweep import space as sweep_space

#: A valid loop with every expression-bearing field (docs/problem-files.md).
BASE = {
    "name": "payloads",
    "loops": {
        "main": {
            "plant": "K/(s*(T*s + 1))",
            "parameters": {"K": [0.8, 1.0], "T": [0.05, 0.2]},
            "qft": {
                "stability": 1.3,
                "input_disturbance": 0.5,
                "control_effort": {"bound": 10},
                "tracking": {"lower": "0.5/(s + 1)", "upper": "2/(s + 1)"},
            },
            "hinf": {"WS": "(0.5*s + 15)/(s + 0.01)", "WU": "1", "WT": "1.3*(1 + s/20)"},
            "reference": {"paper": {"controller": "40 + 8/s + 5*s", "prefilter": "4/(s + 4)"}},
        }
    },
}
#: Where each field lives below ``loops.main`` (the sensitivity bound in both its forms).
FIELDS = [*strategies.EXPRESSION_FIELDS]
PAYLOADS = strategies.PAYLOADS


def with_value(field: str, value: str) -> dict:
    """BASE with ``loops.main.FIELD`` set to ``value`` (tables on the way created)."""
    table = copy.deepcopy(BASE)
    parent = table["loops"]["main"]
    *path, last = field.split(".")
    for key in path:
        if not isinstance(parent.get(key), dict):
            parent[key] = {}
        parent = parent[key]
    parent[last] = value
    return table


def test_the_base_problem_loads_and_every_field_is_a_path_into_it():
    problem = api.load(BASE)
    assert problem.loop("main").references["paper"].prefilter is not None
    for field in FIELDS:  # each field, set to its valid value, still loads
        api.load(with_value(field, strategies.EXPRESSION_FIELDS[field]))


@pytest.fixture
def clean(tmp_path, monkeypatch):
    """The working folder where a payload would leave its marker file; no marker before."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(strategies.MARKER_ENV, raising=False)
    yield tmp_path
    assert strategies.MARKER_ENV not in os.environ, "a payload was executed"
    assert not (tmp_path / strategies.MARKER_FILE).exists(), "a payload was executed"


@pytest.mark.parametrize("field", FIELDS)
@pytest.mark.parametrize("kind", PAYLOADS)
def test_a_payload_in_an_expression_field_is_refused(clean, kind, field):
    path = clean / "problem.toml"
    path.write_text(strategies.dumps_toml(with_value(field, PAYLOADS[kind])), encoding="utf-8")
    with pytest.raises(SpecError) as refused:
        api.load(path)
    assert refused.value.source == str(path) and refused.value.key.startswith("loops.main.")


@pytest.mark.parametrize("kind", PAYLOADS)
def test_a_payload_as_a_parameter_name_is_refused(clean, kind):
    table = copy.deepcopy(BASE)
    table["loops"]["main"]["parameters"][PAYLOADS[kind]] = [1.0, 2.0]
    with pytest.raises(SpecError):
        api.load(table)


@pytest.mark.parametrize("kind", PAYLOADS)
def test_a_payload_in_a_plan_grid_or_a_sweep_space_is_refused(clean, kind):
    (clean / strategies.TINY_FILE).write_text(strategies.TINY_PROBLEM, encoding="utf-8")
    payload = PAYLOADS[kind]
    plan = {"problems": [strategies.TINY_FILE], "methods": ["reference"],
            "grid": {"qft.sensitivity": [payload]}}  # fmt: skip
    (clean / "plan.toml").write_text(strategies.dumps_toml(plan), encoding="utf-8")
    with pytest.raises(SpecError):
        plans.load(clean / "plan.toml")
    space = {"problem": strategies.TINY_FILE, "loop": "main",
             "objectives": {"itae": "minimize"},
             "space": {"qft.sensitivity": {"choices": [payload, "2*s/(s + 1)"]}}}  # fmt: skip
    (clean / "space.toml").write_text(strategies.dumps_toml(space), encoding="utf-8")
    with pytest.raises(SpecError):
        sweep_space.load(clean / "space.toml")


#: Python runs each payload (as an expression, else as statements) with the names an expression
#: may use bound, and prints which left their marker.
_RUN = """
import json, os, sys
left = []
for kind, text in json.loads(sys.stdin.read()).items():
    os.environ.pop(MARKER_ENV, None)
    for mode in ("eval", "exec"):
        try:
            code = compile(text, "<payload>", mode)
        except SyntaxError:
            continue
        try:
            (eval if mode == "eval" else exec)(code, {"s": 1.0, "K": 1.0, "exp": abs})
        except Exception:
            pass
        break
    if os.environ.get(MARKER_ENV) == "1" or os.path.exists(MARKER_FILE):
        left.append(kind)
    if os.path.exists(MARKER_FILE):
        os.remove(MARKER_FILE)
print(json.dumps(left))
"""


def test_the_payloads_would_leave_their_marker_if_executed(tmp_path):
    marking = {k: v for k, v in PAYLOADS.items()
               if strategies.MARKER_ENV in v or strategies.MARKER_FILE in v}  # fmt: skip
    assert len(marking) >= 20
    code = f"MARKER_ENV = {strategies.MARKER_ENV!r}\nMARKER_FILE = {strategies.MARKER_FILE!r}\n"
    done = subprocess.run(
        [sys.executable, "-c", code + _RUN], input=json.dumps(marking), capture_output=True,
        text=True, cwd=tmp_path, check=True, env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )  # fmt: skip
    assert sorted(json.loads(done.stdout)) == sorted(marking)


def test_the_payloads_survive_the_toml_writer():
    for payload in PAYLOADS.values():
        text = strategies.dumps_toml({"x": payload})
        assert tomllib.loads(text) == {"x": payload}
