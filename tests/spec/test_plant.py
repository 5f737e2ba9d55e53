"""Uncertain plant families: sampling the parameter box, and the checks on a family."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest
from hypothesis import given
from hypothesis import settings as hsettings
from hypothesis import strategies as st

from tuner import settings
from tuner.errors import SpecError
from tuner.spec.expr import parse
from tuner.spec.plant import Parameter, Samples, UncertainPlant, check_family

# Joint 1 of problems/manipulator.toml (eq. 9 of the seed paper).
JOINT1 = {"K": (0.825, 0.975), "T": (0.05, 0.4)}


def make_plant(text, box, nominal=None):
    parameters = tuple(Parameter(name, low, high) for name, (low, high) in box.items())
    nominal = nominal or {name: 0.5 * (low + high) for name, (low, high) in box.items()}
    return UncertainPlant(parse(text, box), parameters, tuple(nominal.items()))


@pytest.fixture
def joint1():
    return make_plant("K/(s*(T*s + 1))", JOINT1, {"K": 0.825, "T": 0.05})


@pytest.fixture
def box3():
    # Three uncertain parameters and one fixed (G = 2).
    box = {"K": (1.0, 2.0), "G": (2.0, 2.0), "T": (0.1, 0.5), "a": (-1.0, 3.0)}
    return make_plant("K*G/((T*s + 1)*(s + a + 2))", box)


def rows(samples):
    return {tuple(row) for row in samples.values.tolist()}


def on_bounds(samples, plant):
    """Per sample and axis: whether the value sits on a bound of its interval."""
    lows, highs = np.array([[p.low, p.high] for p in plant.parameters]).T
    return (samples.values == lows) | (samples.values == highs)


def test_names_and_uncertain(box3):
    assert box3.names == ("K", "G", "T", "a")
    assert [p.name for p in box3.uncertain] == ["K", "T", "a"]
    assert box3.parameters[1].fixed and not box3.parameters[0].fixed


def test_corners_are_every_combination_of_bounds(joint1, box3):
    assert rows(joint1.corners()) == set(itertools.product((0.825, 0.975), (0.05, 0.4)))
    corners = box3.corners()
    assert len(corners) == 2**3 and corners.names == box3.names
    want = {(k, 2.0, t, a) for k, t, a in itertools.product((1, 2), (0.1, 0.5), (-1, 3))}
    assert rows(corners) == want


@pytest.mark.parametrize("points", [1, 2, 3, settings.GRID_POINTS])
def test_grid_sizes(box3, points):
    grid = box3.grid(points)
    assert len(grid) == points**3 and len(rows(grid)) == points**3
    assert np.all(box3.contains(grid)) and np.all(grid.values[:, 1] == 2.0)
    if points == 1:
        # One point per axis is the centre of the box.
        np.testing.assert_allclose(grid.values, [[1.5, 2.0, 0.3, 1.0]])
    else:
        np.testing.assert_allclose(np.unique(grid.values[:, 0]), np.linspace(1.0, 2.0, points))


def test_default_grid(joint1):
    assert len(joint1.grid()) == settings.GRID_POINTS**2


@pytest.mark.parametrize(("k", "points"), [(1, 11), (2, 11), (2, 2), (3, 5), (3, 2)])
def test_edges(k, points):
    box = dict(list({"a": (0.0, 1.0), "b": (-2.0, 2.0), "c": (5.0, 9.0)}.items())[:k])
    plant = make_plant("/".join(["1"] + [f"(s + {n} + 10)" for n in box]), box)
    edges = plant.edges(points)
    # A k-cube has k 2^(k-1) edges of `points` points; each of its 2^k corners lies on k edges.
    assert len(edges) == k * 2 ** (k - 1) * points - 2**k * (k - 1)
    assert len(rows(edges)) == len(edges)
    # Every point is on an edge: at most one coordinate off the bounds; every corner is there.
    assert np.all(np.sum(~on_bounds(edges, plant), axis=1) <= 1)
    assert rows(plant.corners()) <= rows(edges)
    # Along an edge, the free coordinate takes `points` evenly spaced values: here the edge along
    # the first axis from the all-low corner.
    lows = np.array([p.low for p in plant.parameters])
    first_edge = edges.values[np.all(edges.values[:, 1:] == lows[1:], axis=1), 0]
    np.testing.assert_allclose(np.sort(first_edge), np.linspace(0.0, 1.0, points))


def test_edges_count_for_the_manipulator_box(joint1):
    # 4 edges of 11 points, minus the 4 corners each counted twice: 44 - 4 = 40.
    assert len(joint1.edges(11)) == 40
    assert len(joint1.edges()) == 4 * settings.EDGE_POINTS - 4


def test_random_is_reproducible_and_inside(box3):
    a, b = box3.random(50, seed=3), box3.random(50, seed=3)
    np.testing.assert_array_equal(a.values, b.values)
    assert not np.array_equal(a.values, box3.random(50, seed=4).values)
    assert np.all(box3.contains(a)) and np.all(a.values[:, 1] == 2.0)
    assert len(box3.random(0, seed=1)) == 0


def test_latin_hypercube_is_reproducible_inside_and_stratified(box3):
    n = 37
    a, b = box3.latin_hypercube(n, seed=11), box3.latin_hypercube(n, seed=11)
    np.testing.assert_array_equal(a.values, b.values)
    assert not np.array_equal(a.values, box3.latin_hypercube(n, seed=12).values)
    assert np.all(box3.contains(a)) and np.all(a.values[:, 1] == 2.0)
    # Each of the n equal strata of every uncertain axis holds exactly one point.
    for j, p in enumerate(box3.parameters):
        if p.fixed:
            continue
        strata = np.floor((a.values[:, j] - p.low) / (p.high - p.low) * n).astype(int)
        assert sorted(strata.tolist()) == list(range(n))
    assert len(box3.latin_hypercube(0, seed=1)) == 0


def test_dense_holds_nominal_corners_edges_and_draws(joint1):
    dense = joint1.dense(random=25, seed=5)
    assert len(rows(dense)) == len(dense)
    assert (0.825, 0.05) in rows(dense)
    assert rows(joint1.corners()) <= rows(dense)
    assert rows(joint1.edges()) <= rows(dense)
    assert rows(joint1.random(25, seed=5)) <= rows(dense)
    # The nominal (a corner here) comes first; corners, edges and draws add only new points.
    assert dense.point(0) == {"K": 0.825, "T": 0.05}
    assert len(dense) == 40 + 25
    assert np.all(joint1.contains(dense))


def test_fixed_parameters_stay_fixed(box3):
    for samples in (
        box3.corners(),
        box3.grid(3),
        box3.edges(4),
        box3.random(20, seed=1),
        box3.latin_hypercube(20, seed=1),
        box3.dense(10, seed=2, edge_points=3),
    ):
        assert np.all(samples.values[:, 1] == 2.0)


def test_all_parameters_fixed_or_none():
    # The box is a single point: every sampler gives that point (or `count` copies of it).
    fixed = make_plant("K/(s + a)", {"K": (2.0, 2.0), "a": (1.0, 1.0)})
    for samples in (fixed.corners(), fixed.grid(), fixed.edges(), fixed.dense(5, seed=1)):
        np.testing.assert_array_equal(samples.values, [[2.0, 1.0]])
    assert fixed.random(3, seed=1).values.shape == (3, 2)
    assert fixed.latin_hypercube(3, seed=1).values.shape == (3, 2)
    check_family(fixed, source="p.toml", key="loops.a.plant")
    bare = make_plant("1/(s + 1)", {})
    for samples in (bare.corners(), bare.grid(), bare.edges(), bare.dense(5, seed=1)):
        assert samples.values.shape == (1, 0)
    assert bare.points([{}, {}]).values.shape == (2, 0)
    check_family(bare, source="p.toml", key="loops.a.plant")


def test_points(joint1):
    given = joint1.points([{"K": 0.9}, {"T": 0.3}, {"K": 0.95, "T": 0.1}])
    np.testing.assert_array_equal(given.values, [[0.9, 0.05], [0.825, 0.3], [0.95, 0.1]])
    assert len(joint1.points([])) == 0
    with pytest.raises(SpecError, match=r"unknown parameter\(s\) \['Q'\]; expected one of"):
        joint1.points([{"K": 0.9, "Q": 1.0}])


def test_contains_includes_the_bounds(joint1):
    inside = joint1.points([{"K": 0.825, "T": 0.4}, {"K": 0.9, "T": 0.2}])
    outside = joint1.points([{"K": 0.8249}, {"T": 0.41}])
    assert joint1.contains(inside).tolist() == [True, True]
    assert joint1.contains(outside).tolist() == [False, False]


def test_evaluate_follows_sample_order(joint1):
    samples = joint1.points([{"K": 0.9, "T": 0.1}, {"K": 0.95, "T": 0.3}])
    value = joint1.evaluate(samples)
    # K/(s (T s + 1)): num [K], den [T, 1, 0].
    np.testing.assert_array_equal(value.num[:, 0], [0.9, 0.95])
    np.testing.assert_array_equal(value.den[:, 0], [0.1, 0.3])


@pytest.mark.parametrize("bad", [-1, 1.5, True, "3"])
def test_sample_counts_are_checked(joint1, bad):
    with pytest.raises(SpecError):
        joint1.random(bad, seed=1)
    with pytest.raises(SpecError):
        joint1.latin_hypercube(bad, seed=1)
    with pytest.raises(SpecError):
        joint1.grid(bad)


def test_edges_need_two_points(joint1):
    with pytest.raises(SpecError, match="points >= 2"):
        joint1.edges(1)


def test_samples():
    samples = Samples(("a", "b"), [[1, 2], [3, 4], [1, 2]])
    assert len(samples) == 3
    assert samples.point(1) == {"a": 3.0, "b": 4.0}
    np.testing.assert_array_equal(samples.as_mapping()["b"], [2, 4, 2])
    np.testing.assert_array_equal(samples.take([2, 0]).values, [[1, 2], [1, 2]])
    np.testing.assert_array_equal(samples.unique().values, [[1, 2], [3, 4]])
    joined = samples.concat(Samples(("a", "b"), [5, 6]))
    np.testing.assert_array_equal(joined.values[-1], [5, 6])
    with pytest.raises(SpecError, match="cannot join"):
        samples.concat(Samples(("b", "a"), [5, 6]))
    with pytest.raises(ValueError, match="read-only"):
        samples.values[0, 0] = 9.0


# --- check_family ------------------------------------------------------------------------------

FAMILY_ERRORS = [
    ("K", {"K": (1.0, 2.0)}, "not a function of s"),
    ("exp(-s)*K", {"K": (1.0, 2.0)}, "not a function of s"),
    ("K*s^2/(s + 1)", {"K": (1.0, 2.0)}, "improper"),
    ("K/(T*s + 1)", {"K": (1.0, 2.0), "T": (0.0, 1.0)}, "degree drops"),
    ("0*K/(s + 1)", {"K": (1.0, 2.0)}, "identically zero"),
    ("exp(-tau*s)/(s + 1)", {"tau": (-1.0, 1.0)}, "negative dead time"),
    ("exp(-tau*s)/(s + 1)", {"tau": (0.0, 1.0)}, "zero at some corners"),
    # K^24 overflows at K = 1e300: reported with the file and key like every other error.
    ("K^24/(s + 1)", {"K": (1.0, 1e300)}, "non-finite coefficients"),
]


@pytest.mark.parametrize(
    ("text", "box", "reason"), FAMILY_ERRORS, ids=[e[2] for e in FAMILY_ERRORS]
)
def test_check_family_errors(text, box, reason):
    plant = make_plant(text, box)
    with pytest.raises(SpecError, match=reason) as info:
        check_family(plant, source="p.toml", key="loops.a.plant")
    assert str(info.value).startswith("p.toml: loops.a.plant: ")


@pytest.mark.parametrize(
    ("text", "box"),
    [
        ("K/(s*(T*s + 1))", JOINT1),
        ("K*exp(-tau*s)/(T*s + 1)", {"K": (1.0, 2.0), "T": (0.1, 1.0), "tau": (0.1, 0.3)}),
        # A dead time fixed at zero is allowed (check_family's own advice).
        ("K*exp(-tau*s)/(T*s + 1)", {"K": (1.0, 2.0), "T": (0.1, 1.0), "tau": (0.0, 0.0)}),
        ("(s + a)/(s^2 + s + 1)", {"a": (-1.0, 1.0)}),
    ],
)
def test_check_family_accepts(text, box):
    assert check_family(make_plant(text, box), source="p.toml", key="loops.a.plant") is None


# --- stiff plants: the degree-drop check is blind to the time unit (issue 18, item 6) ----------
# check_family judges the denominator's leading coefficient beside its own largest size over the
# box, never beside the other coefficients: s -> alpha s multiplies it by alpha^n at every point
# of the box alike, so the time unit (seconds or milliseconds) never changes what loads.

#: The issue's stiff plant, and seven 10-30 ms lags (fixed, then each uncertain).
SEVEN_LAGS = "*".join(f"(T{i}*s + 1)" for i in range(1, 8))
STIFF = [
    ("K/(s*(0.05*s + 1)*(0.001*s + 1)^4)", {"K": (0.825, 0.975)}),
    ("K/(s*(T*s + 1)*(0.001*s + 1)^4)", JOINT1),
    (
        "K/(s*(0.01*s + 1)*(0.013*s + 1)*(0.016*s + 1)*(0.02*s + 1)*(0.023*s + 1)*(0.026*s + 1)"
        "*(0.03*s + 1))",
        {"K": (1.0, 2.0)},
    ),
    (f"K/(s*{SEVEN_LAGS})", {"K": (1.0, 2.0)} | {f"T{i}": (0.01, 0.03) for i in range(1, 8)}),
]


@pytest.mark.parametrize(("text", "box"), STIFF, ids=["issue", "joint1-box", "seven", "seven-box"])
def test_stiff_plants_load(text, box):
    assert check_family(make_plant(text, box), source="p.toml", key="loops.a.plant") is None


#: Genuine degree drops: the leading coefficient crosses zero in the box, or is zero at a corner.
DROPS = [
    ("1/(a*s^2 + s + 1)", {"a": (-1.0, 1.0)}),
    ("1/(a*s^2 + s + 1)", {"a": (0.0, 1.0)}),
    ("K/(s*(T*s + 1)*(0.001*s + 1)^4)", {"K": (1.0, 2.0), "T": (0.0, 0.4)}),
]


def _time_scaled(text: str, alpha: float) -> str:
    """``text`` with s replaced by ``alpha s`` (the same plant in another time unit)."""
    return re.sub(r"\bs\b", f"({alpha!r}*s)", text)


def _verdict(text: str, box: dict) -> str | None:
    """None where the family loads, else the reason check_family gives (without its ``got``)."""
    try:
        check_family(make_plant(text, box), source=None, key=None)
    except SpecError as exc:
        return str(exc).split(";")[0]
    return None


@pytest.mark.parametrize("alpha", [1e-4, 1e-3, 1.0, 1e3, 1e4])
@pytest.mark.parametrize(("text", "box"), DROPS, ids=["crosses-zero", "zero-corner", "lag-zero"])
def test_degree_drops_are_refused_in_any_time_unit(text, box, alpha):
    assert "degree drops" in _verdict(_time_scaled(text, alpha), box)


@st.composite
def families(draw):
    """A plant family: gain, maybe an integrator, lags fixed or uncertain from 0.1 ms to 1 s,
    and maybe a factor a s^2 + s + 1 whose a may cross zero or vanish at a corner."""
    box = {"K": (1.0, 2.0)}
    factors = ["s"] if draw(st.booleans()) else []
    time = st.floats(1e-4, 1.0)
    for i in range(draw(st.integers(0, 6))):
        low, high = sorted((draw(time), draw(time)))
        if draw(st.booleans()):
            box[f"T{i}"] = (low, high)
            factors.append(f"(T{i}*s + 1)")
        else:
            factors.append(f"({low!r}*s + 1)")
    if draw(st.booleans()):
        ends = st.sampled_from([-1.0, 0.0, 1e-14, 1e-6, 1e-3, 1.0])
        box["a"] = tuple(sorted((draw(ends), draw(ends))))
        factors.append("(a*s^2 + s + 1)")
    return f"K/({'*'.join(factors) or '1'})", box


@given(family=families(), log_alpha=st.floats(-4.0, 4.0))
@hsettings(max_examples=150, deadline=None)
def test_time_scaling_never_changes_what_loads(family, log_alpha):
    text, box = family
    scaled = _time_scaled(text, 10.0**log_alpha)
    assert (_verdict(scaled, box) is None) == (_verdict(text, box) is None)
    assert ("degree drops" in (_verdict(scaled, box) or "")) == (
        "degree drops" in (_verdict(text, box) or "")
    )
