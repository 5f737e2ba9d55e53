"""Tests of the QFT designer beyond one structure: the zero Routh pivot, the structure ladder,
continuation, starts from other designers' controllers, the budget.

Reference values are hand derivations written next to each case: the Routh array of the ACC
benchmark plant under a PID (Wie & Bernstein 1992's two-mass-spring plant, P = k/(s^2 (s^2 +
2k))), the gains of a PID fitted to a PID's own frequency response (exact), and the factor a
relaxation of d dB puts on a bound (10^(d/20)).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from tuner.designers import designer
from tuner.designers.qft.design_set import design_frequencies
from tuner.designers.qft.designer import resolved
from tuner.designers.qft.initial import reduced_starts
from tuner.designers.qft.ladder import climbed, relaxed, rungs
from tuner.designers.qft.nlp import Unstabilisable, routh_pivots
from tuner.designers.qft.options import QFTOptions
from tuner.designers.qft.structures import Formulation
from tuner.designs import Status
from tuner.spec.problem import from_dict, load
from tuner.spec.specs import ControllerStructure, magnitude

ROOT = Path(__file__).resolve().parents[2]
QFT = designer("qft")
ACC = {"plant": "k/(s^2*(s^2 + 2*k))", "parameters": {"k": [0.5, 2]}, "qft": {"stability": 2.25}}


def _loop(table: dict):
    return from_dict({"name": "test", "loops": {"main": table}}).loop("main")


def test_routh_pivots_of_a_hurwitz_polynomial_are_positive():
    # (s + 1)(s + 2)(s + 3) = s^3 + 6 s^2 + 11 s + 6: pivots 1, 6, (66 - 6)/6 = 10, 6.
    assert routh_pivots([1.0, 6.0, 11.0, 6.0]) == pytest.approx([1.0, 6.0, 10.0, 6.0])


def test_a_structurally_zero_pivot_is_a_verdict_not_a_crash():
    # The ACC plant under a PID: s (s^4 + 2k s^2) + k (kd s^2 + kp s + ki) has no s^4 term
    # whatever the gains, so the Routh array's second pivot is 0 and no gains make it Hurwitz.
    kp, ki, kd = ca.SX.sym("kp"), ca.SX.sym("ki"), ca.SX.sym("kd")
    k = 1.0
    with pytest.raises(Unstabilisable) as caught:
        routh_pivots([1.0, 0.0, 2 * k, k * kd, k * kp, k * ki])
    assert "marginally stable" in str(caught.value)


def test_the_acc_plant_under_a_pid_is_refused_with_a_diagnosis():
    # The issue's crash (ZeroDivisionError in the Routh array): now an infeasible record that
    # says why, for the structure the user fixed.
    record = QFT.run(_loop(ACC), {"controller": "pid"})
    assert record.status is Status.INFEASIBLE
    (entry,) = record.diagnosis
    assert entry["spec"] == "Routh-Hurwitz"
    assert "cannot stabilise" in entry["reason"]
    assert QFT.lines(_loop(ACC), record)  # printable


def test_the_ladder_starts_at_the_resolved_structure():
    loop = _loop(ACC)
    default = resolved(loop, QFTOptions())
    assert default.escalate is True
    kinds = [(r.kind, r.poles if r.kind == "lead-lag" else 0) for r in rungs(loop, default)]
    assert kinds == [("pid", 0), ("pid-filter", 0), *(("lead-lag", n) for n in range(1, 5))]
    # an integrating plant: the lead-lags have no integrator of their own
    assert not any(r.integrator for r in rungs(loop, default))
    given = resolved(loop, QFTOptions(controller=ControllerStructure("pid-filter")))
    assert given.escalate is False
    assert rungs(loop, given) == [ControllerStructure("pid-filter")]
    climbing = resolved(loop, QFTOptions(controller=ControllerStructure("gain"), escalate=True))
    assert [r.kind for r in rungs(loop, climbing)][:3] == ["gain", "pid", "pid-filter"]


@pytest.mark.parametrize(
    ("plant", "integrator"),
    [("1/(s + 1)^2", True), ("s/((s + 1)*(s - 2))", False), ("s^2/((s^2 - 9)*(s + 1))", False)],
)
def test_lead_lags_take_no_integrator_that_a_zero_at_the_origin_would_cancel(plant, integrator):
    # A rate gyro's s (qftex6) or a pendulum's s^2 (qftex10) at the origin: an integrator there
    # leaves a closed-loop pole at 0 for every gain, so the ladder's lead-lags go without one.
    loop = _loop({"plant": plant, "qft": {"stability": 2.0}})
    lead_lags = [r for r in rungs(loop, resolved(loop, QFTOptions())) if r.kind == "lead-lag"]
    assert lead_lags and all(r.integrator is integrator for r in lead_lags)


def test_limits_keep_the_rungs_that_have_the_gain():
    loop = _loop(ACC)
    options = resolved(loop, QFTOptions(limits={"kd": (0.1, 10.0)}, escalate=True))
    assert [r.kind for r in rungs(loop, options)] == ["pid", "pid-filter"]


@pytest.mark.parametrize("db", [6.0, 2.5])
def test_relaxation_scales_every_bound_by_its_factor(db):
    tracking = {"lower": "1/(s + 1)^2", "upper": "1.2/(s/3 + 1)", "up_to": 2}
    loop = _loop({"plant": "1/s", "parameters": {}, "qft": {
        "stability": 1.3, "sensitivity": "2*s/(s + 1)", "tracking": tracking}})  # fmt: skip
    loose = relaxed(loop, db)
    w = np.logspace(-2, 2, 9)
    factor = 10 ** (db / 20)
    for stated, relaxed_spec in zip(loop.qft.magnitudes, loose.qft.magnitudes, strict=True):
        assert relaxed_spec.limit(w) == pytest.approx(factor * stated.limit(w))
    lower, upper = loop.qft.tracking.lower, loop.qft.tracking.upper
    assert magnitude(loose.qft.tracking.upper, w) == pytest.approx(factor * magnitude(upper, w))
    assert magnitude(loose.qft.tracking.lower, w) == pytest.approx(magnitude(lower, w) / factor)
    assert relaxed(loop, 0.0) is loop


def test_a_given_pid_is_reduced_to_its_own_gains():
    # A PID fitted to the frequency response of kp + ki/s + kd s is that PID: the residual is 0
    # there (the fit is least squares of log C/C_given).
    kp, ki, kd = 4.0, 0.5, 2.0
    loop = _loop({"plant": "K/(s*(s + 1))", "parameters": {"K": [1, 2]}, "qft": {"stability": 1.3}})
    options = resolved(loop, QFTOptions(initial=({"num": (kd, kp, ki), "den": (1.0, 0.0)},)))
    formulation = Formulation.of(loop, options.replace(prefilter="none"))
    (start,) = reduced_starts(formulation, design_frequencies(loop, options.grid))
    values = formulation.controller.values(start)
    assert values == pytest.approx([kp, ki, kd], rel=1e-6)


def test_initial_controllers_round_trip_through_json():
    options = QFTOptions.from_dict(
        {"initial": [{"num": [1.0, 2.0], "den": [1.0, 3.0, 0.0]}], "budget": 30, "max_order": 4}
    )
    again = QFTOptions.from_dict(json.loads(json.dumps(options.to_dict())))
    assert again == options
    assert again.initial == ({"num": (1.0, 2.0), "den": (1.0, 3.0, 0.0)},)


@pytest.mark.parametrize(
    "initial", [[{"num": [1.0, math.inf], "den": [1.0, 0.0]}], [{"num": [1.0]}], [{"num": [1.0],
                "den": [0.0]}]],
)  # fmt: skip
def test_bad_initial_controllers_are_refused(initial):
    with pytest.raises(ValueError, match="initial"):
        QFTOptions.from_dict({"initial": initial})


def test_the_budget_returns_the_best_so_far():
    # The ACC plant with a tracking band no PID meets: the ladder is cut short by a budget far
    # below what it needs; the record is the closest miss so far, and it says the budget ran out.
    budget = 0.5
    start = time.perf_counter()
    record = QFT.run(_loop(ACC), {"budget": budget})
    elapsed = time.perf_counter() - start
    assert record.status is Status.INFEASIBLE
    assert record.details["budget_exhausted"] is True
    # nothing new starts after the budget: one rung's last solve and certificate at most
    assert elapsed < budget + 20
    assert math.isfinite(record.timings["total"])


@pytest.mark.parametrize("fair", [True, False])
def test_each_rung_gets_an_equal_share_of_the_budget_left(fair):
    # Six rungs (pid, pid-filter, lead-lag 1..4) under a 60 s budget: with the fair share each
    # rung's direct design may start nothing new after (time left) / (rungs left), so a slow
    # rung that cannot meet the specs leaves the richer ones their turn; without it, the whole
    # budget. (The attempt refuses at once: the deadlines handed out are what is tested.)
    loop = _loop({**ACC, "qft": {"stability": 2.25}})
    options = resolved(loop, QFTOptions(fair_share=fair))
    budget = 60.0
    deadline = time.monotonic() + budget
    handed = []

    def attempt(inner, chosen, seed, until):
        handed.append((until - time.monotonic(), deadline - time.monotonic()))
        return QFT.refusal(inner, chosen, Status.INFEASIBLE, "refused by the test", stage="test")

    climbed(QFT, loop, options, deadline, attempt)
    assert len(handed) == len(rungs(loop, options)) == 6
    for k, (share, left) in enumerate(handed):
        expected = left / (len(handed) - k) if fair else left
        assert share == pytest.approx(expected, abs=0.05)
        assert share <= left + 1e-3  # the two clock readings are microseconds apart


def _library(name: str):
    return load(ROOT / "problems" / "library" / f"{name}.toml").loop("main")


@pytest.mark.slow
def test_the_acc_benchmark_is_certified_by_escalation():
    # problems/library/acc-two-mass-spring.toml: no PID, filtered PID or first-order lead-lag
    # stabilises k/(s^2 (s^2 + 2k)) (each refused by its zero Routh pivot); a richer lead-lag is
    # certified, and the record says which and what was tried.
    record = QFT.run(_library("acc-two-mass-spring"))
    assert record.status is Status.CERTIFIED
    ladder = record.details["ladder"]
    assert [entry["structure"] for entry in ladder[:3]] == [
        "pid", "pid-filter", "lead-lag(1 zeros, 1 poles)"]  # fmt: skip
    assert all(entry["status"] == "infeasible" for entry in ladder[:-1])
    assert ladder[-1]["structure"] == record.details["structure"]


@pytest.mark.slow
def test_the_nmp_lightly_damped_plant_is_certified():
    # The issue's done-when plant (problems/library/nmp-lightly-damped.toml): |S| <= 6 dB and a
    # tracking band over k, z, w uncertain, certified by the independent certificate.
    record = QFT.run(_library("nmp-lightly-damped"))
    assert record.status is Status.CERTIFIED
    assert record.certificate["passed"]


@pytest.mark.slow
def test_the_closest_miss_is_the_best_of_the_ladder():
    # A tracking band faster than the loop can follow with |S| <= 2 on the NMP plant: whatever
    # the ladder reaches within its budget, the record misses by no more than any rung did.
    loop = _library("nmp-lightly-damped")
    band = {"lower": "1/(s/1.5 + 1)^2", "upper": "1.05/(s/4 + 1)", "up_to": 2}
    table = {"plant": "k*(1 - s/z)/(s^2 + 0.1*w*s + w^2)",
             "parameters": {"k": [1, 2], "z": [5, 10], "w": [0.8, 1.2]},
             "qft": {"sensitivity": 2.0, "tracking": band}}  # fmt: skip
    loop = _loop(table)
    record = QFT.run(loop, {"budget": 30, "continuation": {"steps": 1}})
    assert record.status is Status.INFEASIBLE
    worst = min((item["margin_db"] for item in record.diagnosis if "margin_db" in item),
                default=-math.inf)  # fmt: skip
    for entry in record.details.get("ladder", []):
        if entry["worst_margin_db"] is not None:
            assert worst >= entry["worst_margin_db"] - 1e-9


@pytest.mark.slow
def test_the_issues_acc_case_is_certified_with_default_options():
    # tuner issue 17: this loop with default options ended in a ZeroDivisionError in the Routh
    # array; the ladder climbs past the structures no gains stabilise to a certified lead-lag.
    record = QFT.run(_loop(ACC))
    assert record.status is Status.CERTIFIED
    assert record.details["structure"].startswith("lead-lag")


#: The robust H∞ PID with filter of the issue's NMP library plant (problems/library/
#: nmp-lightly-damped.toml), as the library run handed it to the QFT designer (results/library,
#: before starts became a second chance).
NMP_HINF_ROBUST = {
    "num": (5.845357167788851, 0.7077906916304522, 4.00597760439464),
    "den": (1.0, 8.146055510191406, 0.0),
}


@pytest.mark.slow
def test_other_designers_starts_never_change_a_design_certified_without_them():
    """Starts from other designers are a second chance: where the search certifies alone, the
    design is the one it finds alone (the issue's NMP plant, certified alone in 4 s, ended
    7e-4 dB short after 54 s when the robust H∞ controller crowded its warm starts)."""
    loop = load(ROOT / "problems" / "library" / "nmp-lightly-damped.toml").loop("main")
    alone = designer("qft").design(loop, QFTOptions(budget=60.0))
    helped = designer("qft").design(loop, QFTOptions(budget=60.0, initial=(NMP_HINF_ROBUST,)))
    assert alone.status is Status.CERTIFIED and helped.status is Status.CERTIFIED
    assert helped.controller == alone.controller
