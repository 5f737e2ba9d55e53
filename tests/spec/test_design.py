"""Designs: transfer-function records, their JSON form, and located errors when reading them."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tuner.designs import Design, load_design
from tuner.errors import SpecError
from tuner.lti.tf import TF
from tuner.spec.expr import parse

# Table I of the seed paper, link 1: C = 43.5 + 8.5/s + 5 s = (5 s^2 + 43.5 s + 8.5)/s,
# F = 3.815/(s + 3.815).
PID = {"num": [5.0, 43.5, 8.5], "den": [1.0, 0.0]}
PREFILTER = {"num": [3.815], "den": [1.0, 3.815]}


def write(tmp_path, content, name="design.json"):
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif isinstance(content, str):
        path.write_text(content, encoding="utf-8")
    else:
        path.write_text(json.dumps(content), encoding="utf-8")
    return path


# --- TF ----------------------------------------------------------------------------------------


def test_tf_strips_leading_zeros():
    tf = TF((0, 0, 1, 2), (0.0, 1, 3))
    assert tf.num == (1.0, 2.0) and tf.den == (1.0, 3.0)
    assert all(type(c) is float for c in (*tf.num, *tf.den))
    # Interior and trailing zeros stay; an all-zero (or empty) numerator is the zero polynomial.
    assert TF((1, 0, 0), (1, 0)).num == (1.0, 0.0, 0.0)
    assert TF((0, 0), (1,)).num == (0.0,)
    assert TF((), (1,)).num == (0.0,)


@pytest.mark.parametrize(
    ("num", "den"),
    [
        ((float("nan"),), (1.0,)),
        ((1.0,), (1.0, float("inf"))),
        ((-float("inf"), 1.0), (1.0,)),
        ((10**400,), (1.0,)),
    ],
    ids=["nan", "inf", "-inf", "huge int"],
)
def test_tf_rejects_non_finite(num, den):
    with pytest.raises(SpecError, match="coefficients must be finite"):
        TF(num, den)


@pytest.mark.parametrize("den", [(0.0,), (0, 0, 0), ()])
def test_tf_rejects_zero_denominator(den):
    with pytest.raises(SpecError, match="the denominator is zero"):
        TF((1.0,), den)


def test_tf_properties():
    pid = TF(tuple(PID["num"]), tuple(PID["den"]))
    assert not pid.proper and TF(tuple(PREFILTER["num"]), tuple(PREFILTER["den"])).proper
    assert TF((1, 2), (3, 4)).proper
    rational = pid.rational()
    np.testing.assert_array_equal(rational.num, [PID["num"]])
    np.testing.assert_array_equal(rational.den, [PID["den"]])
    np.testing.assert_array_equal(rational.delay, [0.0])
    assert pid.to_dict() == PID


def test_tf_from_expression():
    tf = parse("43.5 + 8.5/s + 5*s").tf()
    assert tf.to_dict() == PID
    with pytest.raises(SpecError, match=r"expression uses parameters \['K'\]"):
        parse("K/s", ["K"]).tf()
    with pytest.raises(SpecError, match="a dead time is not allowed here"):
        parse("exp(-s)/s").tf()


@pytest.mark.parametrize(
    ("data", "key", "reason"),
    [
        ([1, 2], "controller", "not a table"),
        ({"num": [1], "den": [1], "gain": 2}, "controller", r"unknown key\(s\) \['gain'\]"),
        ({"den": [1]}, "controller.num", "missing or not a list of numbers"),
        ({"num": "1", "den": [1]}, "controller.num", "missing or not a list of numbers"),
        ({"num": [], "den": [1]}, "controller.num", "missing or not a list of numbers"),
        ({"num": [1], "den": [True]}, "controller.den", "missing or not a list of numbers"),
        ({"num": [1], "den": ["1"]}, "controller.den", "missing or not a list of numbers"),
        ({"num": [1], "den": [None]}, "controller.den", "missing or not a list of numbers"),
        ({"num": [1], "den": [0, 0]}, "controller", "the denominator is zero"),
        ({"num": [float("nan")], "den": [1]}, "controller", "coefficients must be finite"),
        ({"num": [10**400], "den": [1]}, "controller", "coefficients must be finite"),
    ],
)
def test_tf_from_dict_errors(data, key, reason):
    with pytest.raises(SpecError, match=reason) as info:
        TF.from_dict(data, source="d.json", key="controller")
    assert str(info.value).startswith(f"d.json: {key}: ")


# --- Design ------------------------------------------------------------------------------------

RECORD = {
    "method": "qft",
    "loop": "joint1",
    "status": "certified",
    "controller": PID,
    "prefilter": PREFILTER,
    "certificate": {"passed": True, "worst": [0.825, 0.4]},
    "seconds": 1.5,
}


def test_design_from_dict():
    design = Design.from_dict(RECORD, source="d.json")
    assert design.controller == TF((5.0, 43.5, 8.5), (1.0, 0.0))
    assert design.prefilter == TF((3.815,), (1.0, 3.815))
    assert (design.method, design.loop, design.status) == ("qft", "joint1", "certified")
    assert design.info == {"certificate": {"passed": True, "worst": [0.825, 0.4]}, "seconds": 1.5}


def test_design_defaults():
    design = Design.from_dict({"controller": {"num": [2], "den": [1, 1]}})
    assert design.prefilter is None and design.loop is None
    assert (design.method, design.status) == ("given", "given") and design.info == {}
    assert Design.from_dict({"controller": PID, "prefilter": None}).prefilter is None


def test_round_trips():
    # dict -> Design -> dict gives back the record; Design -> dict -> Design the design.
    assert Design.from_dict(RECORD).to_dict() == RECORD
    design = Design(TF((1.0,), (1.0, 2.0)), method="hinf", info={"note": "x"})
    assert Design.from_dict(design.to_dict()) == design
    # Through JSON text too.
    assert Design.from_dict(json.loads(json.dumps(design.to_dict()))) == design
    assert Design.from_dict(json.loads(json.dumps(RECORD))).to_dict() == RECORD


@pytest.mark.parametrize(
    ("data", "key", "reason"),
    [
        ({"prefilter": PREFILTER}, "controller", "missing key"),
        ({"controller": "43.5 + 8.5/s"}, "controller", "not a table"),
        ({"controller": PID, "prefilter": PID}, "prefilter", "the prefilter is improper"),
        ({"controller": PID, "prefilter": {"num": [1]}}, "prefilter.den", "not a list"),
        ({"controller": PID, "method": 3}, "method", "not a string"),
        ({"controller": PID, "loop": ["joint1"]}, "loop", "not a string"),
        ({"controller": PID, "status": False}, "status", "not a string"),
    ],
)
def test_design_from_dict_errors(data, key, reason):
    with pytest.raises(SpecError, match=reason) as info:
        Design.from_dict(data, source="d.json")
    assert str(info.value).startswith(f"d.json: {key}: ")


def test_design_must_be_an_object():
    with pytest.raises(SpecError, match="a design file must hold a JSON object") as info:
        Design.from_dict([PID], source="d.json")
    assert str(info.value).startswith("d.json: ")


# --- load_design -------------------------------------------------------------------------------


def test_load_design(tmp_path):
    path = write(tmp_path, RECORD)
    assert load_design(path) == Design.from_dict(RECORD)
    assert load_design(str(path)).to_dict() == RECORD


def test_load_design_missing_file(tmp_path):
    path = tmp_path / "missing.json"
    with pytest.raises(SpecError, match="cannot read design file") as info:
        load_design(path)
    assert str(info.value).startswith(f"{path}: ")


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        ('{"controller": ', r"not valid JSON \(line 1, column 16"),
        ("", "not valid JSON"),
        ("{'controller': 1}", "not valid JSON"),
        # Python's int-to-string limit (4300 digits) makes json refuse this integer.
        ('{"controller": {"num": [1' + "0" * 5000 + '], "den": [1]}}', "not valid JSON"),
        (json.dumps(RECORD).encode("utf-8").replace(b"joint1", b"joint\xff"), "not UTF-8 text"),
        ("[1, 2]", "a design file must hold a JSON object"),
    ],
    ids=["truncated", "empty", "single quotes", "long integer", "latin-1", "list"],
)
def test_load_design_unreadable(tmp_path, content, reason):
    path = write(tmp_path, content)
    with pytest.raises(SpecError, match=reason) as info:
        load_design(path)
    assert str(info.value).startswith(f"{path}: ")


@pytest.mark.parametrize(
    ("record", "key", "reason"),
    [
        ({"method": "qft"}, "controller", "missing key"),
        ({"controller": {"num": "1", "den": [1]}}, "controller.num", "not a list of numbers"),
        ({"controller": {"num": [1], "den": {"a": 1}}}, "controller.den", "not a list of numbers"),
        ({"controller": PID, "loop": 1}, "loop", "not a string"),
        ({"controller": PID, "prefilter": [1]}, "prefilter", "not a table"),
        ({"controller": {"num": [1], "den": [0]}}, "controller", "the denominator is zero"),
    ],
)
def test_load_design_errors_name_file_and_key(tmp_path, record, key, reason):
    path = write(tmp_path, record)
    with pytest.raises(SpecError, match=reason) as info:
        load_design(path)
    assert str(info.value).startswith(f"{path}: {key}: ")


def test_load_design_non_finite_json(tmp_path):
    # Python's json reads NaN and 1e999 (inf); neither is a coefficient.
    for text in (
        '{"controller": {"num": [NaN], "den": [1]}}',
        '{"controller": {"num": [1e999], "den": [1]}}',
    ):
        path = write(tmp_path, text)
        with pytest.raises(SpecError, match="coefficients must be finite") as info:
            load_design(path)
        assert str(info.value).startswith(f"{path}: controller: ")


def test_message_form(tmp_path):
    path = write(tmp_path, {"controller": {"num": "1", "den": [1]}})
    with pytest.raises(SpecError) as info:
        load_design(path)
    assert str(info.value) == (
        f"{path}: controller.num: missing or not a list of numbers; "
        "expected a non-empty list of numbers, got '1'"
    )
