"""Tests of tuner.freq.response: batched frequency responses and the closed loops of one loop.

Every reference value is computed here with python-control (``TransferFunction`` evaluated at jw),
a dead time multiplying it by exp(-j w tau).
"""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from tuner.lti.response import LoopResponse, freqresp
from tuner.lti.tf import TF
from tuner.spec.expr import parse

W = np.logspace(-2, 3, 301)
POINTS = [(0.825, 0.05), (0.825, 0.4), (0.975, 0.05), (0.975, 0.4), (0.9, 0.2)]


def _plant(text: str, names: tuple[str, ...], points: list[tuple[float, ...]]):
    """A parsed plant expression evaluated at a batch of parameter points."""
    columns = np.array(points, dtype=float).T
    return parse(text, names).evaluate(dict(zip(names, columns, strict=True)))


def test_freqresp_of_a_plant_batch_matches_python_control():
    plant = _plant("K/(s*(T*s + 1))", ("K", "T"), POINTS)
    expected = np.array([ct.tf([K], [T, 1, 0])(1j * W) for K, T in POINTS])
    value = freqresp(plant, W)
    assert value.shape == (len(POINTS), W.size)
    np.testing.assert_allclose(value, expected, rtol=1e-12)


def test_freqresp_with_a_dead_time_matches_python_control():
    plant = _plant("K*exp(-0.1*s)/(s*(T*s + 1))", ("K", "T"), POINTS)
    delay = np.exp(-1j * W * 0.1)
    expected = np.array([ct.tf([K], [T, 1, 0])(1j * W) * delay for K, T in POINTS])
    np.testing.assert_allclose(freqresp(plant, W), expected, rtol=1e-12)


def test_freqresp_with_a_dead_time_per_row():
    taus = [0.0, 0.01, 0.1, 1.0]
    plant = _plant("exp(-tau*s)/(s + 1)", ("tau",), [(tau,) for tau in taus])
    lag = ct.tf([1], [1, 1])(1j * W)
    expected = np.array([lag * np.exp(-1j * W * tau) for tau in taus])
    np.testing.assert_allclose(freqresp(plant, W), expected, rtol=1e-12)


def test_freqresp_of_a_fixed_transfer_function():
    # The paper's Link-1 H-infinity controller K1 (problems/manipulator.toml, paper Section IV.A).
    num = (108.9, 1e4, 3.22e4, 2.067e-6)
    den = (1.0, 112.9, 2284.0, 1.292e4, 19.51)
    value = freqresp(TF(num, den), W)
    assert value.shape == (1, W.size)
    np.testing.assert_allclose(value[0], ct.tf(num, den)(1j * W), rtol=1e-12)


def test_loop_response_matches_python_control_closed_loops():
    plant = _plant("K/(s*(T*s + 1))", ("K", "T"), POINTS)
    # The paper's Table I PID for Link 1, 43.5 + 8.5/s + 5 s, and its prefilter 3.815/(s + 3.815).
    controller = TF((5.0, 43.5, 8.5), (1.0, 0.0))
    prefilter = TF((3.815,), (1.0, 3.815))
    response = LoopResponse.of(plant, controller, prefilter, W)
    C = ct.tf([5.0, 43.5, 8.5], [1, 0])
    assert response.P.shape == response.L.shape == (len(POINTS), W.size)
    assert response.C.shape == response.F.shape == (1, W.size)
    for row, (K, T) in enumerate(POINTS):
        P = ct.tf([K], [T, 1, 0])
        np.testing.assert_allclose(response.L[row], (P * C)(1j * W), rtol=1e-12)
        np.testing.assert_allclose(response.S[row], ct.feedback(1, P * C)(1j * W), rtol=1e-9)
        np.testing.assert_allclose(response.T[row], ct.feedback(P * C, 1)(1j * W), rtol=1e-9)
    np.testing.assert_allclose(response.F[0], ct.tf([3.815], [1, 3.815])(1j * W), rtol=1e-12)


@pytest.mark.parametrize("text", ["K/(s*(T*s + 1))", "K*exp(-0.1*s)/(s*(T*s + 1))"])
def test_sensitivity_and_complementary_sensitivity_sum_to_one(text):
    plant = _plant(text, ("K", "T"), POINTS)
    response = LoopResponse.of(plant, TF((2.0, 1.0), (0.1, 1.0)), None, W)
    np.testing.assert_allclose(response.S + response.T, 1.0, rtol=0, atol=1e-12)


def test_loop_response_without_prefilter_has_unit_prefilter():
    plant = _plant("K/(s + 1)", ("K",), [(1.0,), (3.0,)])
    response = LoopResponse.of(plant, TF((1.0,), (1.0,)), None, W)
    assert response.F.shape == (1, W.size)
    assert np.all(response.F == 1.0)
