"""The certificate's verdict agrees with an independent dense check (issue 21's audit: "0
disagreements with an independent dense check on 43 designs").

The independent check is written here with python-control alone: for every plant of a grid over
the parameter box (corners included), the closed-loop poles of ``control.feedback(P C, 1)``, and
``|T|``, ``|S|`` and ``|F T|`` on a dense log grid, each against its bound. A design passes it when
every plant is stable and every bound holds. ``tests/certificate/test_verify.py`` checks the
certificate's *values* (margins, worst points) on hand-derived cases and the paper's designs; this
file checks its *verdicts* on the paper's reference designs and on seeded random lead designs.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import control as ct
import numpy as np
import pytest

from tuner import api
from tuner.designs import Design
from tuner.lti.tf import TF

MANIPULATOR = Path(__file__).resolve().parents[2] / "problems" / "manipulator.toml"
s = ct.tf("s")
#: The dense grid (rad/s) and the plant grid's points per parameter.
FREQUENCIES = np.logspace(-4, 4, 8001)
GRID = 7
#: A verdict within this much (dB) of a bound is a tie on the dense grid, not a disagreement.
TIE_DB = 1e-3
SEED = 20261217


def _box_plants(plant, box: dict[str, tuple[float, float]]):
    """``plant(**point)`` at every point of a GRID^n grid over the box (corners included)."""
    axes = [np.linspace(low, high, GRID) for low, high in box.values()]
    for values in itertools.product(*axes):
        yield plant(**dict(zip(box, values, strict=True)))


def _margin_db(limit: np.ndarray, value: np.ndarray, lower: bool = False) -> float:
    ratio = value / limit if lower else limit / value
    return float(20 * np.log10(np.min(ratio)))


def dense_check(plants, controller, prefilter, specs) -> tuple[bool, float]:
    """The independent verdict and the least margin (dB) over every plant and bound.

    ``specs`` maps ``T``, ``S``, ``FT_upper``, ``FT_lower`` to a python-control bound (or a
    number) and, for tracking, the band's top frequency.
    """
    least = math.inf
    jw = 1j * FREQUENCIES
    for P in plants:
        L = P * controller
        T = ct.feedback(L, 1)
        if np.max(ct.poles(T).real) >= 0:
            return False, -math.inf
        magnitudes = {"T": np.abs(T(jw)), "S": np.abs(ct.feedback(1, L)(jw))}
        magnitudes["FT"] = np.abs(prefilter(jw)) * magnitudes["T"]
        for name, (bound, up_to) in specs.items():
            band = np.less_equal(FREQUENCIES, up_to)
            limit = np.abs(bound(jw)) if isinstance(bound, ct.TransferFunction) else bound
            limit = np.broadcast_to(limit, FREQUENCIES.shape)[band]
            value = magnitudes[name.split("_")[0]][band]
            least = min(least, _margin_db(limit, value, lower=name.endswith("lower")))
    return least >= 0, least


def _tf(system: ct.TransferFunction) -> TF:
    return TF(tuple(system.num[0][0]), tuple(system.den[0][0]))


def _control(tf: TF | None) -> ct.TransferFunction:
    return ct.tf([1.0], [1.0]) if tf is None else ct.tf(list(tf.num), list(tf.den))


# --- the paper's reference designs -------------------------------------------------------------
# problems/manipulator.toml: P = K/(s (T s + 1)), |T| <= 1.3 and T_L <= |F T| <= T_U up to 20 rad/s
# (the seed paper's eqs. 15-16); boxes of its Section IV.A.
T_UPPER = 3.2 * (s + 20) / (s**2 + 8 * s + 64)
T_LOWER = 200 / ((s + 4) * (s + 5) * (s + 20))
PAPER_SPECS = {"T": (1.3, math.inf), "FT_upper": (T_UPPER, 20.0), "FT_lower": (T_LOWER, 20.0)}


def _paper_cases():
    problem = api.load(MANIPULATOR)
    for joint, loop in problem.loops.items():
        for name, reference in loop.references.items():
            yield pytest.param(loop, reference.design(joint), id=f"{joint}-{name}")


@pytest.mark.slow
@pytest.mark.parametrize(("loop", "design"), list(_paper_cases()))
def test_the_paper_designs_verdicts_agree(loop, design):
    box = {p.name: (p.low, p.high) for p in loop.plant.parameters}
    plants = list(_box_plants(lambda K, T: ct.tf([K], [T, 1, 0]), box))
    independent, least = dense_check(
        plants, _control(design.controller), _control(design.prefilter), PAPER_SPECS
    )
    assert abs(least) > TIE_DB, f"a tie at {least} dB: no verdict to compare"
    assert api.verify(loop, design).passed == independent


# --- seeded random lead designs on a small family ---------------------------------------------
SMALL = {
    "name": "agreement",
    "loops": {
        "main": {
            "plant": "K/(s*(T*s + 1))",
            "parameters": {"K": [1.0, 2.0], "T": [0.1, 0.3]},
            "qft": {"stability": 1.3, "sensitivity": 2.0},
        }
    },
}
SMALL_SPECS = {"T": (1.3, math.inf), "S": (2.0, math.inf)}


def _random_leads(count: int):
    """Lead controllers k (s + z)/(s + p), log-uniform: some certify, some fail, a few unstable."""
    rng = np.random.default_rng(SEED)
    for _ in range(count):
        k, z, p = 10 ** rng.uniform(-1, 1.5), 10 ** rng.uniform(-1, 1), 10 ** rng.uniform(0, 2)
        yield k * (s + z) / (s + p)


@pytest.mark.slow
def test_random_designs_verdicts_agree():
    loop = api.load(SMALL).loop("main")
    box = {p.name: (p.low, p.high) for p in loop.plant.parameters}
    plants = list(_box_plants(lambda K, T: ct.tf([K], [T, 1, 0]), box))
    verdicts, ties = [], 0
    for controller in _random_leads(16):
        independent, least = dense_check(plants, controller, ct.tf([1], [1]), SMALL_SPECS)
        if abs(least) <= TIE_DB:
            ties += 1
            continue
        certified = api.verify(loop, Design(_tf(controller))).passed
        verdicts.append((certified, independent, least))
    disagreements = [v for v in verdicts if v[0] != v[1]]
    assert disagreements == []
    assert ties <= 1
    # Both verdicts occur, so that agreement is not agreement on a single answer.
    assert {v[1] for v in verdicts} == {True, False}
