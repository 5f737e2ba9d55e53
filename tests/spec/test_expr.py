"""Expressions: coefficients against hand derivations and python-control; the grammar's limits."""

from __future__ import annotations

import cmath
import contextlib
import sys

import control
import numpy as np
import pytest
from hypothesis import HealthCheck, given, reject
from hypothesis import settings as hsettings
from hypothesis import strategies as st

from tuner import settings
from tuner.errors import SpecError
from tuner.spec.expr import check_parameter_name, parse

S = control.tf("s")


def normalised(num, den):
    """Coefficients divided by the leading denominator coefficient (a unique form)."""
    num, den = np.asarray(num, float), np.asarray(den, float)
    return num / den[0], den / den[0]


def coefficients(text, values=None):
    """Normalised (num, den) of a one-row evaluation."""
    parameters = sorted(values or {})
    value = parse(text, parameters).evaluate(values)
    assert value.num.shape[0] == value.den.shape[0] == 1
    return normalised(value.num[0], value.den[0])


def assert_coefficients(text, num, den, values=None):
    got_num, got_den = coefficients(text, values)
    want_num, want_den = normalised(num, den)
    assert got_num.shape == want_num.shape and got_den.shape == want_den.shape
    np.testing.assert_allclose(got_num, want_num, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(got_den, want_den, rtol=1e-12, atol=1e-15)


# --- coefficients ------------------------------------------------------------------------------

# (text, num, den), each derived by hand.
HAND = [
    ("1e-4", [1e-4], [1]),
    ("3", [3], [1]),
    ("s", [1, 0], [1]),
    # '^' is power, binding tighter than '+': s^2 + 8s, not s^(2 + 8s) (nor Python's xor).
    ("s^2+8*s", [1, 8, 0], [1]),
    ("s**2+8*s", [1, 8, 0], [1]),
    ("2*s^2", [2, 0, 0], [1]),
    # Unary minus binds looser than the power, as in mathematics: -s^2 = -(s^2).
    ("-s^2", [-1, 0, 0], [1]),
    ("(-s)^2", [1, 0, 0], [1]),
    ("-(s+1)", [-1, -1], [1]),
    ("--s", [1, 0], [1]),
    ("+s", [1, 0], [1]),
    ("s - -1", [1, 1], [1]),
    ("s^0", [1], [1]),
    ("2^3", [8], [1]),
    ("2^-1", [0.5], [1]),
    ("s^-1", [1], [1, 0]),
    ("s^(-2)", [1], [1, 0, 0]),
    # (s+1)^-2 = 1/(s^2 + 2s + 1).
    ("(s+1)^-2", [1], [1, 2, 1]),
    ("1/(s+1)", [1], [1, 1]),
    ("(s+1)/(2*s)", [1, 1], [2, 0]),
    # 1/s - 1/s: numerator s - s = 0 over s^2 (no cancellation is attempted).
    ("1/s - 1/s", [0], [1, 0, 0]),
    # Joint 1's tracking bounds (problems/manipulator.toml):
    # (s+4)(s+5)(s+20) = (s^2 + 9s + 20)(s + 20) = s^3 + 29s^2 + 200s + 400.
    ("200/((s+4)*(s+5)*(s+20))", [200], [1, 29, 200, 400]),
    ("3.2*(s+20)/(s^2+8*s+64)", [3.2, 64], [1, 8, 64]),
    # W_S: (0.5 s + 15.1)/(s + 0.00151).
    ("(0.5*s + 15.1)/(s + 15.1e-4)", [0.5, 15.1], [1, 0.00151]),
    # Table I PID, link 1: 43.5 + 8.5/s + 5s = (5s^2 + 43.5s + 8.5)/s.
    ("43.5 + 8.5/s + 5*s", [5, 43.5, 8.5], [1, 0]),
    # W_T = 1.3 (s+20)(s+50)(s+80)/(20*50*80) * 120^2/(s+120)^2, improper (3 zeros, 2 poles):
    # (s+20)(s+50)(s+80) = s^3 + 150s^2 + 6600s + 80000, (s+120)^2 = s^2 + 240s + 14400,
    # gain 1.3 * 14400 / 80000 = 0.234.
    (
        "1.3*(1 + s/20)*(1 + s/50)*(1 + s/80)/(1 + s/120)^2",
        [0.234, 0.234 * 150, 0.234 * 6600, 0.234 * 80000],
        [1, 240, 14400],
    ),
]


@pytest.mark.parametrize(("text", "num", "den"), HAND, ids=[t for t, _, _ in HAND])
def test_coefficients_by_hand(text, num, den):
    assert_coefficients(text, num, den)


# (text, the same function built from python-control's tf('s')); compared after normalisation.
CONTROL = [
    ("s^3 + 2*s^2 - 3", lambda: S**3 + 2 * S**2 - 3),
    ("(s+1)^3", lambda: (S + 1) ** 3),
    ("(s+1)/(s^2+2*s+5) * 3 - 2/s", lambda: (S + 1) / (S**2 + 2 * S + 5) * 3 - 2 / S),
    ("1/(s+1) + 1/(s+2)", lambda: 1 / (S + 1) + 1 / (S + 2)),
    ("(2*s+1)^-2", lambda: 1 / (2 * S + 1) ** 2),
    ("5/(s*(0.2*s + 1))", lambda: 5 / (S * (0.2 * S + 1))),
    (
        "(108.9*s^3 + 1e4*s^2 + 3.22e4*s + 2.067e-6)"
        "/(s^4 + 112.9*s^3 + 2284*s^2 + 1.292e4*s + 19.51)",
        lambda: (
            (108.9 * S**3 + 1e4 * S**2 + 3.22e4 * S + 2.067e-6)
            / (S**4 + 112.9 * S**3 + 2284 * S**2 + 1.292e4 * S + 19.51)
        ),
    ),
    (
        "1.3*(1 + s/20)*(1 + s/50)*(1 + s/80)/(1 + s/120)^2",
        lambda: 1.3 * (1 + S / 20) * (1 + S / 50) * (1 + S / 80) / (1 + S / 120) ** 2,
    ),
]


@pytest.mark.parametrize(("text", "build"), CONTROL, ids=[t for t, _ in CONTROL])
def test_coefficients_match_python_control(text, build):
    g = build()
    assert_coefficients(text, g.num[0][0], g.den[0][0])


def test_power_spellings_agree():
    # '^' is rewritten to '**' before parsing, so both spell the same tree.
    for caret, stars in [("s^2", "s**2"), ("(s+1)^-3", "(s+1)**-3"), ("2*s^3+s", "2*s**3+s")]:
        a, b = coefficients(caret), coefficients(stars)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])


def test_numbers_are_accepted_as_constants():
    assert parse(2).evaluate().num.tolist() == [[2.0]]
    assert parse(1e-4).evaluate().num.tolist() == [[1e-4]]
    assert parse(2).text == "2"


def test_parameters_evaluate_as_batches():
    # K/(s (T s + 1)) = K / (T s^2 + s): num [K], den [T, 1, 0] per row, as in parse's docstring.
    k = np.array([0.825, 0.9, 0.975, 0.85])
    t = np.array([0.05, 0.1, 0.4, 0.2])
    value = parse("K/(s*(T*s + 1))", ["K", "T"]).evaluate({"K": k, "T": t})
    assert value.num.shape == (4, 1) and value.den.shape == (4, 3) and value.rows == 4
    np.testing.assert_array_equal(value.num[:, 0], k)
    np.testing.assert_array_equal(value.den, np.column_stack([t, np.ones(4), np.zeros(4)]))
    np.testing.assert_array_equal(value.delay, np.zeros(1))
    # Row by row, python-control agrees.
    for i in range(4):
        g = k[i] / (S * (t[i] * S + 1))
        want = normalised(g.num[0][0], g.den[0][0])
        got = normalised(value.num[i], value.den[i])
        np.testing.assert_allclose(got[0], want[0], rtol=1e-12)
        np.testing.assert_allclose(got[1], want[1], rtol=1e-12)


def test_scalar_and_batch_parameters_broadcast():
    value = parse("K/(T*s + 1)", ["K", "T"]).evaluate({"K": [1.0, 2.0, 3.0], "T": 0.5})
    assert value.num.shape == (3, 1) and value.den.shape == (1, 2) and value.rows == 3


def test_evaluate_ignores_unused_names_and_requires_used_ones():
    e = parse("K/(s+1)", ["K", "T"])
    assert e.parameters == frozenset({"K"})
    assert e.evaluate({"K": 2.0, "other": 5.0}).num.tolist() == [[2.0]]
    with pytest.raises(SpecError, match=r"no value for parameter\(s\) \['K'\]"):
        e.evaluate({})


def test_evaluate_rejects_non_finite_coefficients():
    # K^24 at K = 1e300 overflows to inf.
    with pytest.raises(SpecError, match="non-finite coefficients"):
        parse("K^24/(s+1)", ["K"]).evaluate({"K": 1e300})


def test_flags():
    e = parse("K*exp(-tau*s)/(s+1)", ["K", "tau", "unused"])
    assert e.parameters == frozenset({"K", "tau"}) and e.has_s and e.has_delay
    # s inside a dead time alone does not make a function of s.
    e = parse("exp(-s)")
    assert not e.has_s and e.has_delay
    e = parse("K", ["K"])
    assert not e.has_s and not e.has_delay


# --- dead time ---------------------------------------------------------------------------------

# (text, values, num, den, delay), by hand.
DELAYS = [
    ("exp(-0.1*s)/(s+1)", {}, [1], [1, 1], [0.1]),
    ("exp(-s/4)", {}, [1], [1], [0.25]),
    ("exp(-s)*exp(-2*s)", {}, [1], [1], [3.0]),
    ("exp(-s)^2", {}, [1], [1], [2.0]),
    ("exp(-(s*2))*3/(s+1)", {}, [3], [1, 1], [2.0]),
    # Terms with the same delay add: (1 + 1/s) exp(-s) = (s + 1)/s exp(-s).
    ("exp(-s) + exp(-s)/s", {}, [1, 1], [1, 0], [1.0]),
    ("K*exp(-tau*s)/(T*s+1)", {"K": 2.0, "T": 0.5, "tau": 0.3}, [2], [0.5, 1], [0.3]),
    # tau = 0 is a dead time of zero (exp(-0 s) = 1).
    ("exp(-tau*s)/(s+1)", {"tau": 0.0}, [1], [1, 1], [0.0]),
]


@pytest.mark.parametrize(
    ("text", "values", "num", "den", "delay"), DELAYS, ids=[d[0] for d in DELAYS]
)
def test_dead_time(text, values, num, den, delay):
    value = parse(text, sorted(values)).evaluate(values)
    np.testing.assert_allclose(normalised(value.num[0], value.den[0])[0], normalised(num, den)[0])
    np.testing.assert_allclose(normalised(value.num[0], value.den[0])[1], normalised(num, den)[1])
    np.testing.assert_allclose(value.delay, delay, rtol=1e-15)


def test_dead_time_batch():
    tau = np.array([0.0, 0.1, 0.5])
    value = parse("exp(-tau*s)/(s+1)", ["tau"]).evaluate({"tau": tau})
    np.testing.assert_allclose(value.delay, tau)


# --- rejections --------------------------------------------------------------------------------

REJECTED = [
    ("s.real", "attribute is not allowed"),
    ("s.__class__", "attribute is not allowed"),
    ("sin(s)", "the only function allowed is exp"),
    ("__import__('os')", "the only function allowed is exp"),
    ("(lambda: 1)()", "the only function allowed is exp"),
    ("exp(-s, 1)", "exactly one argument"),
    ("exp(x=-s)", "exactly one argument"),
    ("exp", "exp is a function"),
    ("exp(exp(-s))", "exp inside exp"),
    ("lambda: s", "lambda is not allowed"),
    ("[s for s in [1]]", "listcomp is not allowed"),
    ("{s for s in [1]}", "setcomp is not allowed"),
    ("(s for s in [1])", "generatorexp is not allowed"),
    ("'s'", "constant 's' is not a real number"),
    ("b's'", "constant b's' is not a real number"),
    ("f'{s}'", "joinedstr is not allowed"),
    ("True", "constant True is not a real number"),
    ("None", "constant None is not a real number"),
    ("1j", "constant 1j is not a real number"),
    ("...", "constant Ellipsis is not a real number"),
    ("Q/(s+1)", "unknown name 'Q'"),
    ("s^2.0", "exponents must be integer literals"),
    ("s^s", "exponents must be integer literals"),
    ("s^(1+1)", "exponents must be integer literals"),
    ("s^True", "exponents must be integer literals"),
    # 2^24^24 is 2^(24^24): the exponent is itself a power, not a literal.
    ("2^24^24", "exponents must be integer literals"),
    (f"s^{settings.EXPR_MAX_EXPONENT + 1}", f"exponent larger than {settings.EXPR_MAX_EXPONENT}"),
    (f"s^-{settings.EXPR_MAX_EXPONENT + 1}", f"exponent larger than {settings.EXPR_MAX_EXPONENT}"),
    # Degree 4*4 = 16, then 16*4 = 64 > 40: refused before the power is formed.
    ("((s^4)^4)^4", f"degree exceeds {settings.EXPR_MAX_DEGREE}"),
    ("(s^24)^24", f"degree exceeds {settings.EXPR_MAX_DEGREE}"),
    ("s^24*s^24", f"degree exceeds {settings.EXPR_MAX_DEGREE}"),
    ("s+" * (settings.EXPR_MAX_LENGTH // 2) + "s", "longer than"),
    ("1/0", "division by zero"),
    ("1/(s-s)", "division by zero"),
    ("exp(s)", "not causal"),
    ("exp(-s)^-1", "not causal"),
    ("exp(-s)+1", "must multiply the whole expression"),
    ("exp(-s)/(s+1) - exp(-2*s)", "must multiply the whole expression"),
    ("exp(-s*s)", "must be a dead time"),
    ("exp(-1)", "must be a dead time"),
    ("exp(-s+1)", "must be a dead time"),
    ("exp(-1/s)", "must be a dead time"),
    ("1e400", "non-finite number"),
    ("1" + "0" * 400, "non-finite number"),
    # (2^24)^24 = 2^576 is finite; once more to the 24th overflows.
    ("((2^24)^24)^24", "non-finite coefficients"),
    ("s if s else 1", "ifexp is not allowed"),
    ("s == 1", "compare is not allowed"),
    ("s and 1", "boolop is not allowed"),
    ("(s := 1)", "namedexpr is not allowed"),
    ("(s, 1)", "tuple is not allowed"),
    ("[s]", "list is not allowed"),
    ("s[0]", "subscript is not allowed"),
    ("~s", "operator Invert is not allowed"),
    ("not s", "operator Not is not allowed"),
    ("s % 2", "operator Mod is not allowed"),
    ("s // 2", "operator FloorDiv is not allowed"),
    ("s @ s", "operator MatMult is not allowed"),
    ("s << 1", "operator LShift is not allowed"),
    ("s +", "syntax error"),
    ("import os", "syntax error"),
    ("s\x00", "malformed|syntax error"),
    ("", "empty expression"),
    ("   ", "empty expression"),
]


@pytest.mark.parametrize(("text", "reason"), REJECTED, ids=[repr(t)[:40] for t, _ in REJECTED])
def test_rejected_text(text, reason):
    with pytest.raises(SpecError, match=reason) as info:
        parse(text, ["K"], source="p.toml", key="loops.a.plant")
    # FILE: KEY: what; expected X, got Y (the text, shortened).
    assert str(info.value).startswith("p.toml: loops.a.plant: ")
    assert "; expected an expression in s, got " in str(info.value)
    assert info.value.source == "p.toml" and info.value.key == "loops.a.plant"


@pytest.mark.parametrize(
    "value",
    [
        None,
        True,
        False,
        b"s",
        1 + 2j,
        [1],
        {"s": 1},
        float("nan"),
        float("inf"),
        -float("inf"),
        10**400,
    ],
    ids=repr,
)
def test_rejected_values(value):
    with pytest.raises(SpecError, match=r"not a string or number|non-finite number") as info:
        parse(value, source="p.toml", key="k")
    assert str(info.value).startswith("p.toml: k: ")


def test_message_form():
    with pytest.raises(SpecError) as info:
        parse("s^2.0", source="file.toml", key="loops.j.plant")
    assert str(info.value) == (
        "file.toml: loops.j.plant: exponents must be integer literals; "
        "expected an expression in s, got 's^2.0'"
    )


def test_parameter_names():
    assert check_parameter_name("K1") and check_parameter_name("tau")
    for bad in ("s", "exp", "lambda", "1K", "K-1", "", "K T"):
        assert not check_parameter_name(bad)


# --- nesting and the recursion limit -----------------------------------------------------------


def _at_depth(depth, f):
    """Call ``f`` from ``depth`` extra stack frames."""
    return f() if depth <= 0 else _at_depth(depth - 1, f)


def _stack_depth():
    frame, depth = sys._getframe(), 0
    while frame is not None:
        frame, depth = frame.f_back, depth + 1
    return depth


@pytest.mark.slow
@pytest.mark.parametrize("text", ["1+" * 300 + "s", "-" * 300 + "s", "1*" * 300 + "s"])
def test_deep_nesting_near_the_recursion_limit(text):
    # Parsing and evaluating walk the tree recursively; whichever hits Python's recursion limit
    # first must say so as a SpecError. Sweep the stack depth the call starts from, so that the
    # limit falls in the checker, in the evaluator at parse time, and in a later evaluation.
    def attempt():
        try:
            parse(text).evaluate()
        except SpecError:
            return "spec error"
        return "ok"

    room = sys.getrecursionlimit() - _stack_depth()
    outcomes = {_at_depth(used, attempt) for used in range(room - 900, room - 20, 10)}
    assert outcomes == {"ok", "spec error"}


# --- properties --------------------------------------------------------------------------------

EXPRESSION_CHARS = "s0123456789.eE+-*/^() KTexp_,[]{}'\"!=<>|&~%:;@#\\\t\n"


@hsettings(max_examples=400, deadline=None)
@given(st.one_of(st.text(EXPRESSION_CHARS, max_size=80), st.text(max_size=80)))
def test_any_text_parses_or_raises_spec_error(text):
    with contextlib.suppress(SpecError):
        parse(text, ["K", "T"]).evaluate({"K": 0.7, "T": 1.3})


PARAMS = {"K": 1.3, "T": 0.7}


def _leaf():
    numbers = st.one_of(
        st.integers(1, 9).map(str), st.floats(0.25, 4.0).map(lambda x: repr(round(x, 3)))
    )
    return st.one_of(
        numbers.map(lambda n: ("num", n)),
        st.sampled_from(["s", "K", "T"]).map(lambda n: ("name", n)),
    )


def _extend(children):
    binary = st.tuples(st.sampled_from("+-*/"), children, children)
    negate = st.tuples(st.just("neg"), children)
    power = st.tuples(st.sampled_from(["^", "**"]), children, st.integers(-3, 3))
    return st.one_of(binary, negate, power)


TREES = st.recursive(_leaf(), _extend, max_leaves=10)


def render(tree):
    kind = tree[0]
    if kind in ("num", "name"):
        return tree[1]
    if kind == "neg":
        return f"(-{render(tree[1])})"
    if kind in ("^", "**"):
        exponent = tree[2]
        return f"({render(tree[1])}){kind}{exponent}"
    return f"({render(tree[1])}{kind}{render(tree[2])})"


class IllConditioned(Exception):
    """The direct evaluation divides by (nearly) zero."""


def direct(tree, z):
    """(value, size of its terms) of the tree at s = z, by complex arithmetic."""
    kind = tree[0]
    if kind == "num":
        v = complex(float(tree[1]))
        return v, abs(v)
    if kind == "name":
        v = z if tree[1] == "s" else complex(PARAMS[tree[1]])
        return v, abs(v)
    if kind == "neg":
        v, m = direct(tree[1], z)
        return -v, m
    if kind in ("^", "**"):
        v, m = direct(tree[1], z)
        n = tree[2]
        w, mw = v ** abs(n), m ** abs(n)
        return (w, mw) if n >= 0 else _divide(1.0, 1.0, w, mw)
    a, ma = direct(tree[1], z)
    b, mb = direct(tree[2], z)
    if kind == "+":
        return a + b, ma + mb
    if kind == "-":
        return a - b, ma + mb
    if kind == "*":
        return a * b, ma * mb
    return _divide(a, ma, b, mb)


def _divide(a, ma, b, mb):
    # First-order propagation: d(a/b) = da/b - a db/b^2.
    if abs(b) < 1e-3 * max(mb, 1.0):
        raise IllConditioned
    return a / b, ma / abs(b) + abs(a) * mb / abs(b) ** 2


@hsettings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(TREES, st.floats(0.3, 3.0), st.floats(-3.0, 3.0))
def test_coefficients_evaluate_like_the_tree(tree, radius, angle):
    z = cmath.rect(radius, angle)
    text = render(tree)
    try:
        value = parse(text, PARAMS).evaluate(PARAMS)
    except SpecError as exc:
        # A random tree may exceed the degree limit or divide by an identically zero expression.
        if "degree exceeds" in exc.detail or "division by zero" in exc.detail:
            reject()
        raise
    try:
        want, magnitude = direct(tree, z)
    except IllConditioned:
        reject()
    if not (cmath.isfinite(want) and magnitude < 1e6):
        reject()
    num = np.polyval(value.num[0], z)
    den = np.polyval(value.den[0], z)
    den_magnitude = np.polyval(np.abs(value.den[0]), abs(z))
    if abs(den) < 1e-6 * den_magnitude:
        reject()
    assert abs(num / den - want) <= 1e-7 * max(1.0, magnitude)
