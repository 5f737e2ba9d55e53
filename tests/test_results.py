"""The committed results reproduce: the designs of results/manipulator/records.jsonl, made again
here by the designer registry, are the same designs.

``make test`` runs this module under OpenBLAS's default kernel and again under its Sandybridge
and Prescott kernels (``OPENBLAS_CORETYPE``), so it checks that the committed records do not
depend on the CPU's low bits: statuses, routes and orders exactly, every number of a QFT or H∞
design (controller and prefilter coefficients, the designer's scalar facts) within a relative
1e-6 of its own size, wall times aside.

The robust fixed-order designer (``hinf-robust``) is a local method that stops when an iteration
gains less than its option ``iterations.rtol``: its design is defined to that tolerance, and a
kernel that moves one feasibility test of its bisection across the boundary moves the stopping
point within it (seen: 3.5e-4 in γ on joint 1 under Sandybridge). Its records are held to that:
the status, its worst-case and nominal γ within twice the tolerance, and the controller's
frequency response within 2 % from 0.01 to 1000 rad/s.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from tuner.designers import DESIGNERS
from tuner.harness.score import design_info
from tuner.spec.problem import load

ROOT = Path(__file__).resolve().parents[1]
RECORDS = [
    json.loads(line)
    for line in (ROOT / "results" / "manipulator" / "records.jsonl").read_text().splitlines()
    if line.strip()
]
PROBLEM = load(ROOT / "problems" / "manipulator.toml")
RTOL = 1e-6


def _close(ours: float | None, committed: float | None) -> bool:
    """Equal within RTOL; the records store a non-finite number as null."""
    if committed is None:
        return ours is None or not math.isfinite(ours)
    return ours is not None and math.isclose(ours, committed, rel_tol=RTOL, abs_tol=0.0)


def _coefficients_close(ours: dict | None, theirs: dict | None) -> bool:
    if ours is None or theirs is None:
        return ours is theirs
    for key in ("num", "den"):
        a, b = np.asarray(ours[key], dtype=float), np.asarray(theirs[key], dtype=float)
        if a.shape != b.shape:
            return False
        scale = max(np.abs(b).max(), np.finfo(float).tiny)
        if np.abs(a - b).max() > RTOL * scale:
            return False
    return True


@pytest.mark.slow
@pytest.mark.parametrize(
    "committed",
    [r for r in RECORDS if r["method"] in DESIGNERS and r["method"] != "hinf-robust"],
    ids=lambda r: f"{r['loop']}-{r['method']}",
)
def test_a_committed_design_is_designed_again(committed):
    loop = PROBLEM.loop(committed["loop"])
    design = DESIGNERS[committed["method"]].run(loop)
    assert design.status == committed["status"]
    assert _coefficients_close(design.controller.to_dict(), committed["controller"])
    prefilter = design.prefilter.to_dict() if design.prefilter else None
    assert _coefficients_close(prefilter, committed["prefilter"])
    ours = design_info(design)
    for key, value in committed["design_info"].items():
        if isinstance(value, (str, bool, int)):
            assert ours[key] == value, key
        else:
            assert _close(ours.get(key), value), (key, ours.get(key), value)


@pytest.mark.slow
@pytest.mark.parametrize(
    "committed",
    [r for r in RECORDS if r["method"] == "hinf-robust"],
    ids=lambda r: r["loop"],
)
def test_a_committed_robust_design_is_designed_again_to_its_tolerance(committed):
    loop = PROBLEM.loop(committed["loop"])
    robust = DESIGNERS["hinf-robust"]
    design = robust.run(loop)
    assert design.status == committed["status"]
    tolerance = 2 * robust.options().iterations.rtol
    for key in ("gamma_worst", "gamma_nominal"):
        assert design.details[key] == pytest.approx(committed["design_info"][key], rel=tolerance)
    w = np.logspace(-2, 3, 101)
    ours = _response(design.controller.to_dict(), w)
    theirs = _response(committed["controller"], w)
    assert np.all(np.abs(ours / theirs - 1.0) <= 0.02)


def _response(tf: dict, w: np.ndarray) -> np.ndarray:
    return np.polyval(tf["num"], 1j * w) / np.polyval(tf["den"], 1j * w)
