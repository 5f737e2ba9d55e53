"""Tests of tuner.freq.templates: the plant family's responses at the design frequencies.

Reference values: python-control (``TransferFunction`` evaluated at jw) for the responses, and the
textbook phase of a product of first-order factors, ``arg(1 + jwT) = atan(wT)``,
``arg(1 - jw) = -atan(w)``, ``arg(jw) = 90 deg``, ``arg(exp(-jw tau)) = -w tau``, for the
continuous phases (Ogata, *Modern Control Engineering*, 5th ed., sec. 7-2).
"""

from __future__ import annotations

from pathlib import Path

import control as ct
import numpy as np
import pytest

from tuner.errors import SpecError
from tuner.qft_charts.templates import Templates, continuous_phase, templates, wrap_180
from tuner.spec import problem
from tuner.spec.plant import Samples

MANIPULATOR = Path(__file__).resolve().parents[2] / "problems" / "manipulator.toml"
W = np.array([0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0])


@pytest.fixture(scope="module")
def joint1():
    return problem.load(MANIPULATOR).loop("joint1")


@pytest.fixture(scope="module")
def joint1_templates(joint1):
    return templates(joint1.plant, W)


def _family(plant: str, parameters: dict | None = None, nominal: dict | None = None):
    """The plant family of a one-loop problem built from a table (as a problem file would)."""
    loop = {"plant": plant, "parameters": parameters or {}}
    if nominal:
        loop["nominal"] = nominal
    return problem.from_dict({"name": "t", "loops": {"a": loop}}).loop("a").plant


def test_shapes_and_nominal_first(joint1, joint1_templates):
    t = joint1_templates
    n = len(t.samples)
    assert t.w.shape == (W.size,) and np.array_equal(t.w, W)
    assert t.values.shape == (n, W.size) and t.nominal.shape == (W.size,)
    assert t.magnitude_db().shape == (n, W.size) and t.phase_deg().shape == (n, W.size)
    assert t.samples.point(0) == dict(joint1.plant.nominal)
    np.testing.assert_array_equal(t.values[0], t.nominal)


def test_samples_hold_grid_edges_and_corners_without_repeats(joint1, joint1_templates):
    values = joint1_templates.samples.values
    assert len(np.unique(values, axis=0)) == len(values)
    plant = joint1.plant
    for part in (plant.grid(7), plant.edges(21), plant.corners()):
        for row in part.values:
            assert np.any(np.all(values == row, axis=1)), row
    # A 7 x 7 grid (49) and 80 distinct edge points, which share the corners and the edge
    # midpoints (8) with the grid; the nominal point is a corner here.
    assert len(values) == 49 + 80 - 8


def test_values_equal_python_control(joint1_templates):
    t = joint1_templates
    expected = np.array([ct.tf([k], [tau, 1.0, 0.0])(1j * W) for k, tau in t.samples.values])
    np.testing.assert_allclose(t.values, expected, rtol=1e-12)
    k, tau = t.samples.values.T
    magnitude = 20 * np.log10(k[:, None] / (W * np.sqrt(1.0 + (W * tau[:, None]) ** 2)))
    np.testing.assert_allclose(t.magnitude_db(), magnitude, atol=1e-10)


def test_phases_are_the_textbook_phase_of_every_point(joint1_templates):
    t = joint1_templates
    tau = t.samples.values[:, 1]
    expected = -90.0 - np.degrees(np.arctan(W * tau[:, None]))
    np.testing.assert_allclose(t.phase_deg(), expected, atol=1e-9)


def test_phase_stays_continuous_through_the_180_degree_cut():
    # K/(s (T s + 1)^2): phase -90 - 2 atan(wT) passes -180 at wT = 1, where angle() jumps.
    plant = _family("K/(s*(T*s + 1)^2)", {"K": [1.0, 2.0], "T": [0.5, 2.0]})
    w = np.logspace(-2, 2, 200)
    t = templates(plant, w, grid_points=3, edge_points=3)
    tau = t.samples.values[:, 1]
    expected = -90.0 - 2.0 * np.degrees(np.arctan(w * tau[:, None]))
    np.testing.assert_allclose(t.phase_deg(), expected, atol=1e-9)
    assert np.all(np.abs(np.diff(t.phase_deg(), axis=1)) < 10.0)


def test_right_half_plane_zero_and_dead_time_phases():
    # (1 - s)/(s + 1)^2 exp(-0.5 s): phase -atan(w) - 2 atan(w) - 0.5 w, far past -360.
    plant = _family("(1 - s)*exp(-0.5*s)/(s + 1)^2")
    w = np.logspace(-2, 2, 300)
    t = templates(plant, w)
    assert len(t.samples) == 1
    expected = -3.0 * np.degrees(np.arctan(w)) - np.degrees(0.5 * w)
    np.testing.assert_allclose(t.phase_deg()[0], expected, atol=1e-8)


def test_unwrap_fallback_without_a_stored_nominal_phase(joint1_templates):
    t = joint1_templates
    bare = Templates(t.w, t.samples, t.values, t.nominal)
    np.testing.assert_allclose(bare.phase_deg(), t.phase_deg(), atol=1e-9)


def test_continuous_phase_of_complex_factors_in_both_half_planes():
    # Right-half-plane zero pair, a real pole and a lightly damped pole pair. Textbook phase of
    # s^2 + 2 z wn s + wn^2 at s = jw: atan2(2 z wn w, wn^2 - w^2), continuous for w > 0 since
    # the imaginary part keeps its sign; here 0 -> -180 for the zeros and 0 -> 180 for the poles.
    rational = _family("(s^2 - 2*s + 5)/((s + 3)*(s^2 + 0.2*s + 4))").evaluate(
        Samples((), np.zeros((1, 0)))
    )
    w = np.logspace(-2, 2, 500)
    expected = np.degrees(
        np.arctan2(-2.0 * w, 5.0 - w**2) - np.arctan(w / 3.0) - np.arctan2(0.2 * w, 4.0 - w**2)
    )
    phase = continuous_phase(rational, w)
    np.testing.assert_allclose(phase, expected, atol=1e-9)
    value = ct.tf([1, -2, 5], np.polymul([1, 3], [1, 0.2, 4]))(1j * w)
    np.testing.assert_allclose(wrap_180(phase - np.degrees(np.angle(value))), 0.0, atol=1e-9)


def test_negative_gain_contributes_minus_180():
    plant = _family("-2/(s + 1)")
    w = np.logspace(-2, 2, 50)
    expected = -180.0 - np.degrees(np.arctan(w))
    np.testing.assert_allclose(templates(plant, w).phase_deg()[0], expected, atol=1e-9)


def test_extra_points_are_appended_once(joint1):
    extra = joint1.plant.points([{"K": 0.9, "T": 0.123}, {"K": 0.825, "T": 0.05}])
    t = templates(joint1.plant, W, grid_points=2, edge_points=2, extra=extra)
    assert len(t.samples) == 5  # the 4 corners (nominal among them) and one new point
    assert t.samples.point(4) == {"K": 0.9, "T": 0.123}
    with pytest.raises(SpecError, match="cannot join"):
        templates(joint1.plant, W, extra=Samples(("K",), [[0.9]]))


def test_frequencies_are_sorted_and_unique(joint1):
    t = templates(joint1.plant, [10.0, 1.0, 10.0], grid_points=2, edge_points=2)
    np.testing.assert_array_equal(t.w, [1.0, 10.0])


@pytest.mark.parametrize("w", [[], [0.0, 1.0], [-1.0], [np.inf], [[1.0, 2.0]], ["a"]])
def test_bad_frequencies_are_rejected(joint1, w):
    with pytest.raises(SpecError, match="design frequencies"):
        templates(joint1.plant, w)


def test_a_pole_at_a_design_frequency_is_rejected():
    plant = _family("K/(s^2 + 1)", {"K": [1.0, 2.0]})
    with pytest.raises(SpecError, match="not finite at the design frequency 1 rad/s"):
        templates(plant, [0.5, 1.0])


def test_a_nominal_zero_at_a_design_frequency_is_rejected():
    plant = _family("(s^2 + 4)/(s + K)^3", {"K": [1.0, 2.0]})
    with pytest.raises(SpecError, match="nominal plant is zero"):
        templates(plant, [2.0])


def test_arrays_are_read_only(joint1_templates):
    with pytest.raises(ValueError):
        joint1_templates.values[0, 0] = 0.0
