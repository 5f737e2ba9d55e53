"""Fixed transfer functions: coefficient records, their JSON form and located errors."""

from __future__ import annotations

import numpy as np
import pytest

from tuner.errors import SpecError
from tuner.lti.tf import TF
from tuner.spec.expr import parse

# Table I of the seed paper, link 1: C = 43.5 + 8.5/s + 5 s = (5 s^2 + 43.5 s + 8.5)/s,
# F = 3.815/(s + 3.815).
PID = {"num": [5.0, 43.5, 8.5], "den": [1.0, 0.0]}
PREFILTER = {"num": [3.815], "den": [1.0, 3.815]}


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
