"""Robust stability by zero exclusion: known answers and a family that sampling misses.

With the controller C = 1 and the plant ``(a0 + a1 s)/(s^3 + a2 s^2)`` the closed-loop
characteristic polynomial is the monic interval cubic ``s^3 + a2 s^2 + a1 s + a0`` with
independent coefficients. Kharitonov's theorem (Bhattacharyya, Chapellat & Keel, "Robust
Control: The Parametric Approach", 1995, Thm. 5.1; Barmish, "New Tools for Robustness of Linear
Systems", 1994, ch. 5): such a box is stable exactly when its four Kharitonov polynomials are;
the test computes them and their roots with numpy, and the proof must agree. The edge theorem
(Bartlett, Hollot & Huang, 1988; BCK ch. 6) says a polytope is decided by its edges, not its
vertices: a segment between two stable cubics with an unstable middle is refuted although both
vertices are stable. Every counterexample is checked with numpy's roots.
"""

from __future__ import annotations

import numpy as np
import pytest

from tuner import api
from tuner.designs import Design
from tuner.lti.tf import TF

UNIT = Design(TF((1.0,), (1.0,)))
CUBIC = "(a0 + a1*s)/(s^3 + a2*s^2)"


def _kharitonov_stable(box: dict[str, tuple[float, float]]) -> bool:
    """The four Kharitonov polynomials of the monic cubic, all Hurwitz (numpy roots)."""
    patterns = ((0, 0, 1), (1, 1, 0), (1, 0, 0), (0, 1, 1))  # a0, a1, a2: 0 = low, 1 = high
    for pattern in patterns:
        a0, a1, a2 = (box[name][end] for name, end in zip(("a0", "a1", "a2"), pattern, strict=True))
        if np.roots([1.0, a2, a1, a0]).real.max() >= 0.0:
            return False
    return True


def _prove(plant: str, box: dict[str, tuple[float, float]]):
    loop = api.loop("family", plant=plant, parameters={k: list(v) for k, v in box.items()})
    return api.verify(loop, UNIT, level="proof", scope="hinf")


def _unstable(coefficients: list[float]) -> bool:
    return bool(np.roots(coefficients).real.max() > 0.0)


@pytest.mark.parametrize(
    "box",
    [
        {"a0": (1.0, 3.8), "a1": (2.0, 3.0), "a2": (2.0, 3.0)},  # a1- a2- = 4 > a0+: stable
        {"a0": (1.0, 4.3), "a1": (2.0, 3.0), "a2": (2.0, 3.0)},  # 4 < 4.3: unstable
        {"a0": (0.5, 1.2), "a1": (0.8, 1.5), "a2": (1.0, 2.5)},  # 0.8 < 1.2: unstable
        {"a0": (0.1, 0.7), "a1": (0.8, 1.5), "a2": (1.0, 2.5)},  # 0.8 > 0.7: stable
    ],
)
def test_an_interval_cubic_is_proven_exactly_when_its_kharitonov_polynomials_are_stable(box):
    proof = _prove(CUBIC, box)
    expected = "proven" if _kharitonov_stable(box) else "refuted"
    assert proof.stability.level == expected
    if expected == "refuted":
        at = proof.stability.parameters
        assert all(box[k][0] <= at[k] <= box[k][1] for k in box)
        assert _unstable([1.0, at["a2"], at["a1"], at["a0"]])
        assert proof.stability.real_part > 0.0


def test_a_segment_with_stable_vertices_and_an_unstable_middle_is_refuted():
    # s^3 + (0.2 + 2l) s^2 + (0.2 + 2l) s + (0.03 + 4.4 l): Hurwitz iff (0.2 + 2l)^2 > 0.03 +
    # 4.4 l, i.e. outside 4 l^2 - 3.6 l + 0.01 < 0, l in (0.0028, 0.8972) (hand derivation).
    segment = "((0.03 + 4.4*l) + (0.2 + 2*l)*s)/(s^3 + (0.2 + 2*l)*s^2)"
    for vertex in (0.0, 1.0):
        b = 0.2 + 2 * vertex
        assert not _unstable([1.0, b, b, 0.03 + 4.4 * vertex])
    proof = _prove(segment, {"l": (0.0, 1.0)})
    assert proof.stability.level == "refuted"
    at = proof.stability.parameters["l"]
    assert 0.0028 < at < 0.8972
    assert _unstable([1.0, 0.2 + 2 * at, 0.2 + 2 * at, 0.03 + 4.4 * at])


def test_an_instability_in_a_small_disk_that_sampling_misses_is_refuted_inside_the_disk():
    # s^3 + s^2 + s + a0 with a0 = 1.0005 - 0.5 d^2/(d^2 + 0.01), d the distance of (a, b) to
    # (0.37, 0.61): Hurwitz iff a0 < 1 (a1 a2 = 1), i.e. unstable only for d^2 < 1e-5/0.999
    # (a disk of radius 3.2e-3, 3e-5 of the box).
    d2 = "((a - 0.37)^2 + (b - 0.61)^2)"
    plant = f"(1.0005 - 0.5*{d2}/({d2} + 0.01) + s)/(s^3 + s^2)"
    loop = api.loop("bump", plant=plant, parameters={"a": [0, 1], "b": [0, 1]})
    assert api.verify(loop, UNIT).stability.passed  # the dense sampling misses the disk
    proof = api.verify(loop, UNIT, level="proof")
    assert proof.stability.level == "refuted"
    at = proof.stability.parameters
    d = np.hypot(at["a"] - 0.37, at["b"] - 0.61)
    assert d**2 < 1e-5 / 0.999
    a0 = 1.0005 - 0.5 * d**2 / (d**2 + 0.01)
    assert _unstable([1.0, 1.0, 1.0, a0])


def test_a_dead_time_loop_of_retarded_type_is_proven_from_its_delay_free_member():
    # K e^{-tau s}/(s + 1) under C = 1: 1 + K e^{-s tau}/(s + 1) has no root in the closed right
    # half-plane for K < 1 whatever tau (|L(jw)| < 1 at every w: the small-gain theorem).
    loop = api.loop(
        "delay", plant="K*exp(-tau*s)/(s + 1)", parameters={"K": [0.2, 0.9], "tau": [0.1, 2.0]}
    )
    assert api.verify(loop, UNIT, level="proof").stability.level == "proven"


@pytest.mark.parametrize("gain", [2.0, 3.0])
def test_a_dead_time_loop_beyond_its_delay_margin_is_refuted(gain):
    # K e^{-tau s}/(s + 1): unstable for tau > (pi - atan(w))/w with w = sqrt(K^2 - 1) (the
    # crossover's phase reaches -pi): 1.21 s for K = 2, 0.67 s for K = 3 (hand derivation).
    loop = api.loop(
        "delay", plant="K*exp(-tau*s)/(s + 1)", parameters={"K": gain, "tau": [0.1, 2.0]}
    )
    proof = api.verify(loop, UNIT, level="proof")
    assert proof.stability.level == "refuted"
    w = np.sqrt(gain**2 - 1.0)
    assert proof.stability.parameters["tau"] > (np.pi - np.arctan(w)) / w


def test_every_counterexample_of_random_boxes_is_unstable_and_every_proof_agrees_with_the_roots():
    # Random boxes of the interval cubic: the verdict must agree with Kharitonov's theorem.
    rng = np.random.default_rng(19)
    for _ in range(6):
        lows = rng.uniform(0.2, 2.0, 3)
        widths = rng.uniform(0, 1, 3)
        box = {k: (lo, lo + w) for k, lo, w in zip(("a0", "a1", "a2"), lows, widths, strict=True)}
        proof = _prove(CUBIC, box)
        assert proof.stability.level == ("proven" if _kharitonov_stable(box) else "refuted")
        if proof.stability.level == "refuted":
            at = proof.stability.parameters
            assert _unstable([1.0, at["a2"], at["a1"], at["a0"]])
