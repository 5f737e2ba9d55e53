"""The public H∞ case set (problems/hinf/cases.toml) through the designer of a loop.

Each case cites its optimum (a book's or a toolbox test's figure, slycot's SB10AD through
python-control otherwise; the file says which and how). On every case the design must be
certified, within 0.5 % of that optimum, and its recorded γ must agree within 1 % with a
recomputation that shares nothing with tuner: python-control's frequency responses of the
plant, the weights and the controller (the dead time as ``exp(-jw tau)``), combined into
``sqrt(|W_S S|^2 + |W_U K S|^2 + |W_T T|^2)`` on a dense sweep refined around its peak, and the
closed loop's poles by python-control (a dead time by its Padé approximant of order 10).
The stored slycot optima are recomputed from the peer (benchmarks/hinf_cases.py).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import control
import numpy as np
import pytest

from tuner.designers.base import Status
from tuner.designers.hinf import DESIGNER
from tuner.spec.problem import load

ROOT = Path(__file__).resolve().parents[2]
CASES = load(ROOT / "problems" / "hinf" / "cases.toml")


def _peer_tool():
    spec = importlib.util.spec_from_file_location(
        "hinf_cases", ROOT / "benchmarks" / "hinf_cases.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def _independent_norm(loop, controller) -> tuple[float, bool]:
    """The mixed-sensitivity norm and the closed loop's stability, by python-control."""
    value = loop.plant.evaluate(loop.plant.points([dict(loop.plant.nominal)]))
    P = control.tf(value.num[0], value.den[0])
    delay = float(np.atleast_1d(value.delay)[0])
    K = control.tf(controller.num, controller.den)
    weights = {
        name: control.tf(w.num, w.den) if w is not None else None
        for name, w in loop.hinf.transfer_functions().items()
    }

    def stack(w: np.ndarray) -> np.ndarray:
        s = 1j * w
        Pw = P(s) * np.exp(-s * delay)
        Kw = K(s)
        S = 1.0 / (1.0 + Pw * Kw)
        total = np.zeros(w.size)
        for name, function in (("WS", S), ("WU", Kw * S), ("WT", 1.0 - S)):
            if weights[name] is not None:
                total = total + np.abs(weights[name](s) * function) ** 2
        return np.sqrt(total)

    w = np.logspace(-8, 7, 30001)
    values = stack(w)
    peak = w[np.argmax(values)]
    norm = max(values.max(), stack(peak * np.logspace(-0.01, 0.01, 4001)).max())
    rational = P if not delay else P * control.tf(*control.pade(delay, 10))
    stable = bool(np.all(control.feedback(rational * K, 1).poles().real < 0))
    return float(norm), stable


@pytest.fixture(scope="module")
def designs():
    return {name: DESIGNER.run(loop) for name, loop in CASES.loops.items()}


def test_the_case_set_has_the_classes_the_issue_asks_for():
    names = set(CASES.loops)
    assert len(names) >= 20
    assert sum(name.startswith("random_") for name in names) >= 5  # orders 2 to 16
    assert {"dc_motor_delay", "fopdt", "sp_2_11_singular", "integrator"} <= names


@pytest.mark.slow  # the designs of the whole case set, about 8 s, fall to the first case
@pytest.mark.parametrize("name", sorted(CASES.loops))
def test_certified_near_the_cited_optimum_and_true_to_an_independent_norm(designs, name):
    loop = CASES.loop(name)
    record = designs[name]
    assert record.status is Status.CERTIFIED, record.diagnosis
    optimum = loop.hinf.optimum
    assert record.details["gamma"] <= optimum.value * 1.005, optimum.source
    norm, stable = _independent_norm(loop, record.controller)
    assert stable
    assert record.details["gamma"] == pytest.approx(norm, rel=0.01)


@pytest.mark.slow
def test_the_stored_slycot_optima_are_the_peers():
    # SB10AD's own answer moves with the BLAS kernel: under OpenBLAS's Sandybridge kernel by
    # 4e-4 on the singular case and on joint 1, by 0.9 % on the dead-time motor (Padé(10) with
    # its integrator moved to -1e-4), and on S&P's example its own loop is unstable there (the
    # tool then falls back to tuner's realisation). `benchmarks/hinf_cases.py --check` holds the
    # stored values to 1e-4 on the kernel they were written with; here, on any, within 2 %.
    tool = _peer_tool()
    assert tool.check(CASES, rtol=2e-2) == []
