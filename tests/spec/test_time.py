"""The ``[time]`` table: step-response specs and actuator limits, parsed and validated."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tuner.errors import SpecError
from tuner.robot.actuators import Motor
from tuner.spec import problem
from tuner.spec.specs import TIME_SPECS, TimeSpecs


def loop_with(time: object, evaluate: dict | None = None) -> dict:
    loop = {"plant": "K/s", "parameters": {"K": [1, 2]}, "time": time}
    if evaluate is not None:
        loop["evaluate"] = evaluate
    return {"name": "p", "loops": {"main": loop}}


def parsed(time: object, evaluate: dict | None = None):
    return problem.from_dict(loop_with(time, evaluate), source="p.toml").loop("main").time


def test_every_key_is_read_with_its_default():
    specs = parsed(
        {"peak_effort": 311.0, "overshoot": 20, "settling_time": 3, "steady_state_error": 1e-6}
    )
    assert (specs.reference, specs.disturbance) == (1.0, 1.0)
    assert specs.limits() == {
        "peak_effort": 311.0, "overshoot": 20.0, "settling_time": 3.0, "steady_state_error": 1e-6,
    }  # fmt: skip


def test_a_loop_without_the_table_has_no_time_specs():
    data = loop_with({"overshoot": 5})
    del data["loops"]["main"]["time"]
    assert not problem.from_dict(data).loop("main").time.present


@pytest.mark.parametrize(
    ("time", "key", "message"),
    [
        ({}, "loops.main.time", "needs at least one spec"),
        ({"reference": 2.0}, "loops.main.time", "needs at least one spec"),
        ({"overshot": 5}, "loops.main.time.overshot", "unknown key"),
        ({"overshoot": -5}, "loops.main.time.overshoot", "wrong value"),
        ({"peak_effort": 0}, "loops.main.time.peak_effort", "wrong value"),
        ({"peak_effort": "big"}, "loops.main.time.peak_effort", "wrong type"),
        ({"peak_effort": math.inf}, "loops.main.time.peak_effort", "non-finite"),
        ({"overshoot": 5, "reference": 0}, "loops.main.time.reference", "wrong value"),
        ({"overshoot": 5, "disturbance": 1}, "loops.main.time.disturbance", "judges nothing"),
        ({"settling_time": 10}, "loops.main.time.settling_time", "shorter than the"),
        ("fast", "loops.main.time", "not a table"),
    ],
)
def test_bad_tables_are_located_errors(time, key, message):
    with pytest.raises(SpecError) as caught:
        parsed(time)
    assert caught.value.key == key and caught.value.source == "p.toml"
    assert message in str(caught.value)


def test_the_settling_time_is_bounded_by_the_loops_own_horizon():
    assert parsed({"settling_time": 15}, {"horizon": 20}).settling_time == 15
    with pytest.raises(SpecError, match="horizon = 5 s"):
        parsed({"settling_time": 6}, {"horizon": 5})


POSITIVE = st.floats(min_value=1e-9, max_value=1e9, allow_nan=False)
ANY = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 5), st.text(max_size=3),
    st.booleans(), st.none(),
)  # fmt: skip


@given(st.dictionaries(st.sampled_from(list(TIME_SPECS)), POSITIVE, min_size=1), POSITIVE)
def test_any_positive_limits_parse_to_themselves(limits, reference):
    limits = {k: v for k, v in limits.items() if k != "settling_time" or v < 10}
    if not limits:
        limits = {"overshoot": 1.0}
    specs = parsed({**limits, "reference": reference})
    assert specs.limits() == pytest.approx(limits) and specs.reference == reference


@given(st.sampled_from([*TIME_SPECS, "reference", "disturbance"]), ANY)
def test_any_value_parses_or_is_an_error_at_its_key(name, value):
    table = {"overshoot": 5.0, "steady_state_error": 0.1, name: value}
    try:
        specs = parsed(table)
    except SpecError as error:
        assert error.key in (f"loops.main.time.{name}", "loops.main.time")
        return
    got = getattr(specs, name)
    assert value is None or (got == value and got > 0)


ROOT = Path(__file__).resolve().parents[2]


def test_the_limited_manipulator_is_the_paper_problem_with_the_pumas_voltage_rail():
    # The paper's plant input is the armature voltage (eq. (2)-(4), P = q/u in eq. (9)-(11)), so
    # the actuator limit is the amplifier rail of each joint's motor in the robot file.
    printed = problem.load(ROOT / "problems" / "manipulator.toml")
    limited = problem.load(ROOT / "problems" / "manipulator-limited.toml")
    robot = tomllib.loads((ROOT / "problems" / "robots" / "puma560.toml").read_text())
    assert list(limited.loops) == list(printed.loops)
    for number, (name, loop) in enumerate(limited.loops.items()):
        assert dataclasses.replace(loop, time=TimeSpecs()) == printed.loop(name)
        motor = Motor(**{**robot["joints"][number]["motor"], "Tc": (0.0, 0.0)})
        assert loop.time.reference == 1.0
        assert loop.time.peak_effort == motor.u_max
