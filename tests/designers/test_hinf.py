"""Tests of tuner.designers.hinf, the full-order H∞ designer (LMIs in cvxpy/Clarabel).

Reference values and where they come from:

- Skogestad & Postlethwaite, *Multivariable Feedback Control* (2nd ed.), Example 2.11 (the
  mixed-sensitivity S/KS design of G = 200/((10s+1)(0.05s+1)^2) with W_P = (s/M + wB)/(s + wB A),
  M = 1.5, wB = 10, A = 1e-4, W_U = 1): γ = 1.37 as printed, which python-control's own
  ``control/tests/robust_test.py::TestMixsyn::testSiso`` asserts with ``atol = 1e-2``.
- python-control ``control/tests/robust_test.py::TestHinf::testHinfsyn``: the plant
  ``ss(-1, [1 1], [1; 1], [0 1; 1 0])`` whose H∞ controller from SB10AD (Octave) is
  ``A = -3, B = 1, C = -1, D = 0``, i.e. K = -1/(s + 3), with closed-loop norm 0.
- slycot (SB10AD via ``control.hinfsyn``), run here in the same session on the same plant.
- The seed paper's controllers K1-K3 (problems/manipulator.toml, ``paper_hinf``), whose norm on
  the synthesis plant is computed here by the certificate (:func:`tuner.verify.verify`).

Nothing is compared with numbers taken from the designer itself; achieved norms are always
recomputed by code that shares nothing with the LMIs (the certificate, or the Hamiltonian test).
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import control
import numpy as np
import pytest

from tuner import settings
from tuner.cli import main
from tuner.designers import hinf
from tuner.designers.base import Status
from tuner.errors import SpecError
from tuner.freq.statespace import GeneralizedPlant, StateSpace, hinf_norm, mixed_sensitivity
from tuner.spec.design import TF, Design
from tuner.spec.expr import parse
from tuner.spec.plant import Parameter, UncertainPlant
from tuner.spec.problem import from_dict, load
from tuner.verify import verify

MANIPULATOR = Path(__file__).resolve().parents[2] / "problems" / "manipulator.toml"
JOINTS = ("joint1", "joint2", "joint3")
#: S&P Example 2.11.
SP_PLANT = TF((200.0,), tuple(np.polymul([10.0, 1.0], np.polymul([0.05, 1.0], [0.05, 1.0]))))
SP_WP = TF((1 / 1.5, 10.0), (1.0, 10.0 * 1e-4))
ONE = TF((1.0,), (1.0,))


def _slycot(plant: GeneralizedPlant):
    """python-control's hinfsyn (slycot SB10AD) on our generalized plant: (K, CL, γ)."""
    A, B, C, D = plant.system.matrices()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        K, CL, gamma, _ = control.hinfsyn(control.ss(A, B, C, D), plant.ny, plant.nu)
    return K, CL, float(gamma)


@pytest.fixture(scope="module")
def manipulator():
    return load(MANIPULATOR)


@pytest.fixture(scope="module")
def joint_designs(manipulator):
    return {name: hinf.design(manipulator.loop(name)) for name in JOINTS}


def _norm_at(loop, design: Design, point: dict[str, float]) -> float:
    """The mixed-sensitivity norm of ``design`` on the one plant at ``point`` (certificate)."""
    fixed = tuple(Parameter(p.name, point[p.name], point[p.name]) for p in loop.plant.parameters)
    family = UncertainPlant(loop.plant.expression, fixed, tuple(point.items()))
    one_plant = dataclasses.replace(loop, plant=family)
    return verify(one_plant, design, random_samples=0).spec("hinf_norm").value


# --- textbook and peer references ----------------------------------------------------------------


def test_skogestad_example_2_11_matches_the_book_and_slycot():
    plant = mixed_sensitivity(SP_PLANT, SP_WP, ONE)
    ours = hinf.synthesize(plant)
    _, CL, slycot_gamma = _slycot(plant)
    assert ours.status is Status.CERTIFIED
    # S&P print γ = 1.37 (2 decimals): the optimum lies in [1.365, 1.375].
    assert 1.365 <= ours.gamma <= 1.375 * 1.005
    assert abs(ours.gamma / slycot_gamma - 1.0) <= 0.005
    # The solver's optimum bounds every controller's norm from below, slycot's included, up to
    # the SDP's stopping tolerance (it stops 1e-4 above the exact optimum here).
    assert ours.gamma_optimal <= slycot_gamma * (1 + 5e-4)
    # The achieved γ is recomputed on the closed loop, not read from the solver.
    achieved, _ = hinf_norm(plant.closed_loop(ours.controller))
    assert achieved == pytest.approx(ours.gamma, rel=1e-9)
    assert plant.closed_loop(ours.controller).is_stable()
    # And slycot's own closed loop, by the same independent norm, has slycot's γ.
    theirs, _ = hinf_norm(StateSpace(CL.A, CL.B, CL.C, CL.D))
    assert theirs == pytest.approx(slycot_gamma, rel=1e-4)


@pytest.mark.parametrize(
    ("M", "wB", "wU", "A"),
    [(1.5, 1.0, 1.0, 1e-4), (2.0, 1.0, 1.0, 1e-4), (1.5, 10.0, 0.1, 1e-4), (2.0, 10.0, 0.1, 1e-4)],
)
def test_example_2_11_variants_within_half_a_percent_of_slycot(M, wB, wU, A):
    # Example 2.11's plant with other W_P = (s/M + wB)/(s + wB A) and W_U = wU.
    plant = mixed_sensitivity(SP_PLANT, TF((1 / M, wB), (1.0, wB * A)), TF((wU,), (1.0,)))
    ours = hinf.synthesize(plant)
    _, CL, _ = _slycot(plant)
    theirs, _ = hinf_norm(StateSpace(CL.A, CL.B, CL.C, CL.D))
    assert ours.status is Status.CERTIFIED and np.isfinite(theirs)
    assert ours.gamma <= theirs * 1.005


def test_python_control_hinfsyn_reference_controller():
    p = control.ss(-1, [[1, 1]], [[1], [1]], [[0, 1], [1, 0]])
    plant = GeneralizedPlant.from_matrices(p.A, p.B, p.C, p.D, nw=1, nu=1, nz=1, ny=1)
    ours = hinf.synthesize(plant)
    assert ours.status is Status.CERTIFIED
    # The optimum is 0 (z can be cancelled exactly); ours is within the absolute floor.
    assert ours.gamma <= 2e-4
    # K = -1/(s + 3), as SB10AD/Octave give (robust_test.py): compare responses.
    w = np.logspace(-2, 2, 9)
    expected = -1.0 / (1j * w + 3.0)
    got = ours.controller.response(w)[:, 0, 0]
    np.testing.assert_allclose(got, expected, rtol=2e-3, atol=1e-4)


def test_singular_d12_without_control_weight_still_gives_a_verified_controller():
    # W_S and W_T only, W_T P strictly proper: D12 = 0, outside SB10AD's assumptions (slycot
    # is not called: on this plant it did not return within 10 minutes in our runs).
    plant = mixed_sensitivity(SP_PLANT, SP_WP, None, TF((1.0, 0.0), (0.01, 1.0)))
    assert not np.any(plant.blocks()["D12"])
    ours = hinf.synthesize(plant)
    assert ours.status is Status.CERTIFIED
    loop = plant.closed_loop(ours.controller)
    assert loop.is_stable()
    achieved, _ = hinf_norm(loop)
    assert ours.gamma_optimal * (1 - 1e-6) <= achieved <= ours.gamma_bound * 1.01


def test_small_gain_plant_where_the_loosest_bound_breaks_the_solver():
    # The PUMA 560's waist as `make robot` identifies it (results/robot/puma560_identified.toml:
    # K/(s (T s + 1)), K = 0.0372, T = 0.0203 nominal) with the seed paper's weights (eq. 18,
    # Link 1): with R, S bounded by 1e8 Clarabel breaks down on the first SDP; with the next
    # bound of settings.HINF_BOUNDS it solves, and the controller passes the independent check.
    P = TF((0.037246935896887615,), (0.02027246011117361, 1.0, 0.0))
    WS = TF((0.5, 15.1), (1.0, 15.1e-4))
    WT = parse("1.3*(1 + s/20)*(1 + s/50)*(1 + s/80)/(1 + s/120)^2").evaluate()
    WT = TF(tuple(WT.num[0]), tuple(WT.den[0]))
    ours = hinf.synthesize(mixed_sensitivity(P, WS, TF((1.0,), (1.0,)), WT))
    assert ours.status is Status.CERTIFIED, ours.reason
    first = ours.attempts[0]
    assert first["sdp"] == "least gamma" and first["bound"] == settings.HINF_BOUNDS[1]
    plant = mixed_sensitivity(P, WS, TF((1.0,), (1.0,)), WT)
    achieved, _ = hinf_norm(plant.closed_loop(ours.controller))
    assert achieved == pytest.approx(ours.gamma, rel=1e-9)
    assert ours.gamma_optimal * (1 - 1e-6) <= achieved <= ours.gamma_bound * 1.01


# --- the seed paper's joints --------------------------------------------------------------------


def test_joints_beat_the_papers_controllers_where_slycot_fails(manipulator, joint_designs):
    for name in JOINTS:
        loop = manipulator.loop(name)
        record = joint_designs[name]
        assert record.status == "certified", record.info.get("diagnosis")
        point = record.info["plant"]["parameters"]
        assert point == dict(loop.plant.nominal)
        ours = _norm_at(loop, record, point)
        paper = _norm_at(loop, loop.reference("paper_hinf").design(name), point)
        assert ours == pytest.approx(record.info["gamma"], rel=1e-9)
        assert ours < paper
        # The certificate's worst case over the box is at least the nominal value.
        assert record.info["worst_case_norm"]["value"] >= ours * (1 - 1e-9)
        # slycot refuses the plant integrator (SB10AD's rank test at w = 0).
        weights, _ = hinf._weights(loop)
        plant = mixed_sensitivity(hinf._plant_tf(loop, point), **weights)
        with pytest.raises(Exception, match="full row rank"):
            _slycot(plant)


def test_record_holds_every_field(joint_designs):
    record = joint_designs["joint3"]
    data = json.loads(json.dumps(record.to_dict()))
    for key in ("gamma", "gamma_bound", "gamma_optimal", "order", "certificate", "timings"):
        assert key in data
    assert data["method"] == "hinf"
    assert data["order"] == len(data["controller"]["den"]) - 1
    assert data["gamma_optimal"] * (1 - 1e-6) <= data["gamma"]
    assert data["certificate"]["passed"] is True
    # The QFT specs are reported, not deciding (the paper's W_T does not enforce |T| <= 1.3).
    assert "passed" in data["qft_certificate"]


def test_order_reduction_keeps_the_loop_stable(manipulator, joint_designs):
    loop = manipulator.loop("joint1")
    full = joint_designs["joint1"]
    reduced = hinf.design(loop, order=3)
    assert reduced.status == "certified"
    assert reduced.info["order"] == 3 and len(reduced.controller.den) == 4
    assert reduced.info["reduction"]["method"] in ("truncation", "residualisation")
    point = reduced.info["plant"]["parameters"]
    assert _norm_at(loop, reduced, point) <= full.info["gamma"] * 1.02


def test_weight_pole_on_the_axis_is_shifted_and_reported():
    problem = from_dict(
        {
            "name": "t",
            "loops": {
                "l": {
                    "plant": "K/(s*(0.1*s + 1))",
                    "parameters": {"K": [1.0, 2.0]},
                    "hinf": {"WS": "(0.5*s + 2)/s", "WU": "0.1"},
                }
            },
        }
    )
    record = hinf.design(problem.loop("l"))
    assert record.status == "certified", record.info.get("diagnosis")
    shift = record.info["weight_shifts"]
    assert [s["weight"] for s in shift] == ["WS"] and shift[0]["pole"] == [0.0, 0.0]
    # Achieved on the true weight (pole at 0) beside the shifted problem's norm.
    assert np.isfinite(record.info["gamma"])
    assert record.info["gamma"] == pytest.approx(record.info["gamma_statespace"], rel=0.05)


# --- bad input ----------------------------------------------------------------------------------


def test_wrongly_sized_generalized_plant_is_refused():
    A, B, C, D = -np.eye(2), np.ones((2, 2)), np.ones((2, 2)), np.zeros((2, 2))
    with pytest.raises(SpecError, match="A must be a non-empty square"):
        GeneralizedPlant.from_matrices(np.ones((2, 3)), B, C, D, nw=1, nu=1, nz=1, ny=1)
    with pytest.raises(SpecError, match="B has the wrong shape"):
        GeneralizedPlant.from_matrices(A, np.ones((2, 3)), C, D, nw=1, nu=1, nz=1, ny=1)
    with pytest.raises(SpecError, match="wrong shape"):
        GeneralizedPlant.from_matrices(A, B, C, D, nw=1, nu=1, nz=2, ny=1)


def test_improper_wt_p_names_the_weight(manipulator):
    loop = manipulator.loop("joint1")
    bad = dataclasses.replace(loop.hinf, WT=parse("(1 + s)^3"))
    with pytest.raises(SpecError, match="W_T P is improper") as info:
        hinf.design(dataclasses.replace(loop, hinf=bad))
    assert info.value.key == "loops.joint1.hinf.WT"


def test_unstabilisable_plant_is_infeasible_with_the_reason():
    # x1' = x1 (unstable) reached by w only, not by u: no controller can stabilise it.
    A = np.diag([1.0, -1.0])
    B = np.array([[1.0, 0.0], [0.0, 1.0]])
    C = np.array([[1.0, 1.0], [1.0, 1.0]])
    D = np.array([[0.0, 1.0], [1.0, 0.0]])
    result = hinf.synthesize(GeneralizedPlant.from_matrices(A, B, C, D, nw=1, nu=1, nz=1, ny=1))
    assert result.status is Status.INFEASIBLE
    assert "s = 1" in result.reason and "not stabilisable from u" in result.reason


def test_loop_without_weights_and_plant_outside_the_box_are_refused(manipulator):
    bare = from_dict({"name": "t", "loops": {"l": {"plant": "1/(s + 1)"}}}).loop("l")
    with pytest.raises(SpecError, match="no H∞ weights"):
        hinf.design(bare)
    with pytest.raises(SpecError, match="outside"):
        hinf.design(manipulator.loop("joint1"), plant={"K": 5.0})


# --- command line -------------------------------------------------------------------------------


def test_cli_design_hinf_json(capsys):
    code = main(
        [
            "design", str(MANIPULATOR), "--loop", "joint3", "--method", "hinf", "--json",
            "--plant", "K=1.2,T=0.1",
        ]
    )  # fmt: skip
    record = json.loads(capsys.readouterr().out)
    assert code == 0
    assert record["status"] == "certified"
    assert record["plant"]["parameters"] == {"K": 1.2, "T": 0.1}
    assert set(record["controller"]) == {"num", "den"}


@pytest.mark.parametrize(
    "extra",
    [["--plant", "K=abc"], ["--order", "-1"], ["--controller", "pid"]],
)
def test_cli_design_hinf_bad_options(capsys, extra):
    code = main(["design", str(MANIPULATOR), "--loop", "joint1", "--method", "hinf", *extra])
    assert code == 2
    assert "tuner: error:" in capsys.readouterr().err
