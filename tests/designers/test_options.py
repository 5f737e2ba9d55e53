"""Typed designer options: plain data in and out, located errors, nested groups, the docs' rows.

A small Options class defined here exercises every field kind the designers use (numbers,
integers, switches, choices, optional values, lists, tables, nested groups, a parsed value);
hypothesis draws values of each and checks they come back from JSON as they went in.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Literal

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tuner.designers.options import Options, option, require
from tuner.errors import SpecError
from tuner.spec.specs import ControllerStructure


@dataclass(frozen=True)
class Inner(Options):
    margin_db: float = option(0.02, help="a margin")
    cluster: tuple[float, ...] = option((0.9, 1.0, 1.1), help="factors")

    def __post_init__(self) -> None:
        require(self.margin_db >= 0, "margin_db >= 0", "margin_db", self.margin_db)


@dataclass(frozen=True)
class Sample(Options):
    starts: int = option(8, help="starts")
    descend: bool = option(True, help="a switch")
    prefilter: Literal["none", "first-order"] | None = option(None, help="a choice")
    frequencies: tuple[float, ...] | None = option(None, help="a list")
    limits: dict[str, tuple[float, float]] = option({}, help="a table of pairs")
    solver: dict[str, Any] = option({"max_iter": 100}, help="solver settings")
    controller: ControllerStructure = option(
        ControllerStructure("pid"), help="a parsed value",
        parse=ControllerStructure.parse, dump=ControllerStructure.to_dict,
    )  # fmt: skip
    inner: Inner = option(Inner(), help="a group")


_finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
_positive = st.floats(min_value=1e-6, max_value=1e6)


@given(
    starts=st.integers(min_value=0, max_value=1000),
    descend=st.booleans(),
    prefilter=st.sampled_from([None, "none", "first-order"]),
    frequencies=st.none() | st.lists(_positive, min_size=1, max_size=5),
    limits=st.dictionaries(st.sampled_from(["kp", "kd"]), st.tuples(_finite, _finite), max_size=2),
    kind=st.sampled_from(["gain", "pid", "pid-filter", "order-3"]),
    margin=st.floats(min_value=0.0, max_value=10.0),
)  # fmt: skip
def test_any_valid_options_round_trip_through_json(
    starts, descend, prefilter, frequencies, limits, kind, margin
):
    data = {
        "starts": starts, "descend": descend, "prefilter": prefilter,
        "frequencies": frequencies, "limits": {k: list(v) for k, v in limits.items()},
        "controller": kind, "inner": {"margin_db": margin},
    }  # fmt: skip
    options = Sample.from_dict(data)
    assert options.starts == starts and options.inner.margin_db == margin
    assert options.controller == ControllerStructure.parse(kind)
    again = Sample.from_dict(json.loads(json.dumps(options.to_dict())))
    assert again == options


@pytest.mark.parametrize(
    ("data", "key", "message"),
    [
        ({"startz": 1}, "options.startz", r"unknown option 'startz'.*did you mean 'starts'\?$"),
        ({"starts": 1.0}, "options.starts", "wrong type; expected an integer"),
        ({"starts": True}, "options.starts", "wrong type"),
        ({"descend": "yes"}, "options.descend", "expected true or false"),
        ({"prefilter": "third"}, "options.prefilter", "unknown value"),
        ({"frequencies": [1, "x"]}, "options.frequencies", "wrong type"),
        ({"limits": {"kd": [1]}}, "options.limits.kd", "expected a list of 2 numbers"),
        ({"controller": "fuzzy"}, "options.controller", "unknown controller structure"),
        ({"inner": {"margin": 1}}, "options.inner.margin", "unknown option 'margin'.*'margin_db'"),
        ({"zzz": 1}, "options.zzz", r"unknown option 'zzz'; expected one of \[[^]]*\]$"),
        ({"inner": {"margin_db": -1}}, "options.inner.margin_db", "`margin_db >= 0` must hold"),
        ({"inner": 3}, "options.inner", "not a table"),
    ],
)
def test_bad_values_are_located_errors(data, key, message):
    with pytest.raises(SpecError, match=message) as caught:
        Sample.from_dict(data, source="plan.toml")
    assert str(caught.value).startswith(f"plan.toml: {key}: ")


def test_defaults_are_copied_and_groups_expand_in_the_docs_rows():
    first, second = Sample(), Sample()
    assert first.solver == second.solver and first.solver is not second.solver
    rows = {name: (kind, default) for name, kind, default, _ in Sample.describe()}
    assert rows["inner.margin_db"] == ("a number", "0.02")
    assert rows["starts"] == ("an integer", "8")
    assert rows["controller"][1] == '{"structure": "pid"}'
    assert Sample().replace(starts=2).starts == 2
    with pytest.raises(SpecError, match=r"options\.starts"):
        Sample().replace(starts="two")
