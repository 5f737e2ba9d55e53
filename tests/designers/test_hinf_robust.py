"""Tests of tuner.designers.hinf_robust, the robust fixed-order H∞ designer (cvxpy/Clarabel).

Reference values and where they come from:

- Skogestad & Postlethwaite, *Multivariable Feedback Control* (2nd ed.), Example 2.11: the
  mixed-sensitivity S/KS design of G = 200/((10s+1)(0.05s+1)^2) with W_P = (s/M + wB)/(s + wB A),
  M = 1.5, wB = 10, A = 1e-4, W_U = 1 has the optimum γ = 1.37 as printed (python-control's
  ``control/tests/robust_test.py::TestMixsyn::testSiso`` asserts it with ``atol = 1e-2``). At
  the optimum one of the central controller's four states decouples (its pole goes to
  infinity: Glover & Doyle 1988), so a proper order-3 structure can reach the optimum.
- The full-order LMI synthesis :func:`tuner.designers.hinf.design` (Gahinet & Apkarian), run
  in the same session, for the per-plant optimum γ* no controller can beat.
- Every γ asserted of a design is recomputed here by the certificate (:func:`tuner.verify.verify`
  or :func:`tuner.verify.mixed_sensitivity_norms`), never read from the designer alone, and
  stability by the roots of the closed-loop characteristic polynomials (numpy).
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
from pathlib import Path

import cvxpy as cp
import numpy as np
import pytest

from tuner.certificate import mixed_sensitivity_norms, verify
from tuner.cli import main
from tuner.designers import hinf, hinf_robust
from tuner.designers.hinf_robust import Structure
from tuner.designs import Design
from tuner.errors import SpecError
from tuner.lti.loops import rational_plant
from tuner.lti.tf import TF
from tuner.spec.problem import from_dict, load
from tuner.spec.specs import QFTSpecs

MANIPULATOR = Path(__file__).resolve().parents[2] / "problems" / "manipulator.toml"
#: S&P Example 2.11 (one plant), and the same plant with a gain k in [0.5, 2].
SP_PLANT = "200/((10*s + 1)*(0.05*s + 1)^2)"
SP_WEIGHTS = {"WS": "(s/1.5 + 10)/(s + 1e-3)", "WU": "1"}


def _loop(plant: str, parameters: dict | None = None):
    table = {"plant": plant, "hinf": SP_WEIGHTS}
    if parameters:
        table["parameters"] = parameters
    return from_dict({"name": "t", "loops": {"l": table}}).loop("l")


@pytest.fixture(scope="module")
def joint3():
    """The seed paper's joint 3, designed through the command line (its JSON record read back)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["design", str(MANIPULATOR), "--loop", "joint3", "--method", "hinf-robust",
                     "--structure", "pid", "--json"])  # fmt: skip
    record = json.loads(out.getvalue())
    assert code == 0 and record["method"] == "hinf-robust"
    return load(MANIPULATOR).loop("joint3"), record


def _certified_norm(loop, record: Design) -> float:
    return verify(dataclasses.replace(loop, qft=QFTSpecs()), record).spec("hinf_norm").value


# --- structures ---------------------------------------------------------------------------------


def test_pid_structure_round_trips_named_gains():
    kp, ki, kd, n = 3.0, 0.5, 0.2, 40.0
    # kp + ki/s + kd N s/(s + N) over the common denominator s (s + N).
    pid = TF((kp + kd * n, kp * n + ki, ki * n), (1.0, n, 0.0))
    shape = Structure.parse("pid")
    z = shape.fit(pid, a=100.0)
    assert shape.gains(z) == pytest.approx({"kp": kp, "ki": ki, "kd": kd, "N": n})
    assert shape.tf(z) == pid


def test_order_n_fit_pads_and_rolls_off():
    shape = Structure.parse("order-3")  # strictly proper
    z = shape.fit(TF((2.0, 1.0), (1.0, 3.0)), a=10.0)  # biproper, order 1
    X, Y = shape.split(z)
    assert len(Y) == 4 and len(X) == 3 and Y[0] == 1.0
    # The same controller times 10/(s + 10) (roll-off), padded by (s + 10) (cancels).
    w = np.array([0.1, 1.0, 30.0])
    expected = (2j * w + 1) / (1j * w + 3) * 10 / (1j * w + 10)
    assert np.polyval(X, 1j * w) / np.polyval(Y, 1j * w) == pytest.approx(expected)
    integrating = Structure.parse("order-2", proper=True, integrator=True)
    assert integrating.split(integrating.fit(TF((1.0, 1.0), (1.0, 2.0, 1.0)), a=5.0))[1][-1] == 0


# --- known answers ------------------------------------------------------------------------------


def test_single_plant_reaches_the_full_order_optimum():
    loop = _loop(SP_PLANT)
    full = hinf.design(loop)
    record = hinf_robust.design(loop, structure="order-3", proper=True, init="loop-shaping")
    assert record.status == "certified"
    gamma = _certified_norm(loop, record)
    assert gamma == pytest.approx(1.37, abs=1e-2)  # S&P Example 2.11
    # Not below the LMI optimum γ* (up to its solver tolerance), and as good as the full-order
    # controller (γ_r 0.1 % above the optimum).
    assert full.info["gamma_optimal"] * (1 - 1e-4) <= gamma <= full.info["gamma"] * (1 + 1e-3)


def test_worst_plant_of_a_gain_family_is_the_corner_the_sweep_finds():
    loop = _loop("k*" + SP_PLANT, {"k": [0.5, 2.0]})
    record = hinf_robust.design(loop, structure="pid")
    assert record.status == "certified"
    # Independent sweep of the gain with the certificate's evaluator.
    sweep = loop.plant.points([{"k": k} for k in np.linspace(0.5, 2.0, 151)])
    norms = mixed_sensitivity_norms(loop, record, sweep)
    worst = norms.samples.point(norms.worst())["k"]
    assert worst in (0.5, 2.0)  # a corner of the box
    assert record.info["worst_plant"]["parameters"]["k"] == pytest.approx(worst)
    assert record.info["gamma_worst"] == pytest.approx(norms.norms.max(), rel=1e-3)


# --- guarantees on the seed paper (designed through the command line) --------------------------


def test_returned_design_is_stable_on_every_sample_and_reports_the_certified_gamma(joint3):
    loop, data = joint3
    record = Design.from_dict(data)
    assert record.status == "certified"
    assert {"gamma_nominal", "worst_plant", "iterations", "timings", "gains"} <= set(data)
    # Stability by the roots of every dense sample's characteristic polynomial.
    samples = loop.plant.dense(600, 20260917)
    num, den = rational_plant(loop.plant.evaluate(samples))
    c = record.controller
    for n, d in zip(np.broadcast_to(num, (len(samples), num.shape[1])), den, strict=True):
        poles = np.roots(np.polyadd(np.polymul(d, c.den), np.polymul(n, c.num)))
        assert np.all(poles.real < 0)
    assert record.info["gamma_worst"] == _certified_norm(loop, record)
    nominal = mixed_sensitivity_norms(loop, record, loop.plant.nominal_sample()).norms[0]
    assert record.info["gamma_nominal"] == pytest.approx(nominal)
    # Below the paper's K3 (certified alike) and above every per-plant optimum.
    paper = _certified_norm(loop, loop.reference("paper_hinf").design("joint3"))
    assert record.info["gamma_worst"] < paper
    corner = hinf.design(loop, plant=record.info["worst_plant"]["parameters"])
    assert record.info["gamma_worst"] >= corner.info["gamma_optimal"] * (1 - 1e-4)
    gains = record.info["gains"]
    assert set(gains) == {"kp", "ki", "kd", "N"} and gains["N"] > 0


# --- failure modes ------------------------------------------------------------------------------


def test_no_stabilising_initial_controller_is_infeasible_with_the_reason():
    loop = _loop(SP_PLANT)
    record = hinf_robust.design(loop, structure="pid", init=TF((-5.0, -1.0), (1.0, 0.0)))
    assert record.status == "infeasible"
    assert "no stabilising initial controller" in record.info["diagnosis"][0]["reason"]


def test_starting_near_the_optimum_neither_loses_nor_beats_it():
    # The full-order design (0.1 % above the optimum) as the start of an order-4 structure:
    # the convex-concave iterations never raise the design-set norm, and no controller beats
    # the LMI optimum. (Which stop reason ends them, and after how many iterations, is the
    # solver's path and is not asserted.)
    loop = _loop(SP_PLANT)
    full = hinf.design(loop)
    start = _certified_norm(loop, Design(full.controller))
    record = hinf_robust.design(loop, structure="order-4", proper=True, init=full.controller)
    assert record.status == "certified"
    gamma = record.info["gamma_worst"]
    assert gamma == pytest.approx(_certified_norm(loop, record), rel=1e-12)
    assert full.info["gamma_optimal"] * (1 - 1e-4) <= gamma <= start * (1 + 1e-6)


def test_solver_error_is_a_failed_status(monkeypatch):
    def broken(self, *args, **kwargs):
        raise cp.error.SolverError("broken on purpose")

    monkeypatch.setattr(cp.Problem, "solve", broken)
    record = hinf_robust.design(_loop(SP_PLANT), structure="pid", init="loop-shaping")
    assert record.status == "failed"
    assert "solver error" in record.info["diagnosis"][0]["reason"]


def test_bad_input_is_refused():
    with pytest.raises(SpecError, match="unknown structure"):
        hinf_robust.design(_loop(SP_PLANT), structure="order-x")
    with pytest.raises(SpecError, match="initial controller"):
        hinf_robust.design(_loop(SP_PLANT), init="guess")
    bare = from_dict({"name": "t", "loops": {"l": {"plant": "1/(s + 1)"}}}).loop("l")
    with pytest.raises(SpecError, match="no H∞ weights"):
        hinf_robust.design(bare)


# --- command line -------------------------------------------------------------------------------


def test_cli_rejects_options_of_other_methods():
    with pytest.raises(SystemExit):
        main(["design", str(MANIPULATOR), "--loop", "joint3", "--method", "nope"])
    assert main(["design", str(MANIPULATOR), "--loop", "joint3", "--method", "hinf-robust",
                 "--order", "3"]) == 2  # fmt: skip
