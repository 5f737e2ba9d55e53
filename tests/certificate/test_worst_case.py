"""Tests of the capped certificate and its worst-case search (boxes too large to enumerate).

Reference values: closed forms written next to each case (a gain family's extremes at its
vertices; the worst plant of a family whose failure lies inside the box), and today's
enumerating certificate itself, run side by side with the capped one on every library problem.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tuner import settings
from tuner.certificate import verify
from tuner.certificate.worst_case import Budget, pole_score, worst_plants
from tuner.designs import Design
from tuner.lti.tf import TF
from tuner.spec.problem import from_dict, load

ROOT = Path(__file__).resolve().parents[2]


def _loop(plant: str, parameters: dict, qft: dict):
    table = {"plant": plant, "parameters": parameters, "qft": qft}
    return from_dict({"name": "test", "loops": {"main": table}}).loop("main")


def _lags(n: int):
    """The seed's joint 1 (problems/manipulator.toml) times n - 2 uncertain 1-10 ms lags."""
    lags = "".join(f"*(t{i}*s + 1)" for i in range(n - 2))
    box = {"K": [0.825, 0.975], "T": [0.05, 0.4]} | {f"t{i}": [1e-3, 1e-2] for i in range(n - 2)}
    return _loop(f"K/(s*(T*s + 1){lags})", box, {"stability": 1.3})


def test_a_box_beyond_the_enumeration_limit_is_sampled_capped_and_searched():
    loop = _lags(settings.VERIFY_ENUMERATE_UP_TO + 3)
    design = Design(TF((0.3, 2.25, 0.0), (1.0,)))
    certificate = verify(loop, design)
    info = certificate.samples
    assert "worst-case search" in info["kinds"]
    assert info["search"]["starts"] == settings.VERIFY_SEARCH_STARTS
    n = len(loop.plant.uncertain)
    enumerated = 1 + 2**n + n * 2 ** (n - 1) * (settings.EDGE_POINTS - 2)
    assert info["count"] < enumerated


def test_the_pole_search_finds_the_vertex_that_destabilises():
    # K/(s (T s + 1)(t s + 1)) under a gain kp: Routh gives instability iff kp K > (T + t)/(T t);
    # the worst plant is the largest K with the smallest (T + t)/(T t), i.e. the largest T and t.
    loop = _lags(3)
    design = Design(TF((40.0,), (1.0,)))
    family = loop.plant
    start = family.nominal_sample()
    found = worst_plants(family, start, [pole_score(design)], Budget(starts=1))
    point = found.point(0)
    assert point == pytest.approx({"K": 0.975, "T": 0.4, "t0": 1e-2})


def test_the_search_reaches_a_worst_plant_inside_the_box():
    # 1/(s^2 + c s + w^2) with c = (w - 1.7)^2 + 0.01 under C = 1: closed loop s^2 + c s + w^2 + 1,
    # underdamped over the box, its rightmost pole at Re = -c/2: least damped at w = 1.7, inside
    # the box, where neither end nor the nominal point is. The search ends within a step of it,
    # and no worse than the best of a dense scan of w (computed here by numpy's roots).
    family = _loop("1/(s^2 + ((w - 1.7)^2 + 0.01)*s + w^2)", {"w": [0.5, 3.0]},
                   {"stability": 2.0}).plant  # fmt: skip
    design = Design(TF((1.0,), (1.0,)))
    samples = family.capped(0, 1, 4)
    found = worst_plants(family, samples, [pole_score(design)], Budget(starts=1, steps=40))
    assert found.point(0)["w"] == pytest.approx(1.7, abs=3 * 2.5 / 64)
    scan = np.linspace(0.5, 3.0, 10_001)
    rightmost = [np.roots([1, (w - 1.7) ** 2 + 0.01, w * w + 1]).real.max() for w in scan]
    reached = -pole_score(design)(family.evaluate(found))[0]
    assert reached >= max(rightmost) - 0.01 * abs(max(rightmost)) - 2e-3


def _designs(problem):
    """A library problem's reference designs and the committed library run's designs that miss
    a spec there (one that meets every spec is not refuted by the enumerating certificate, so it
    tests nothing here; the test verifies the rest again with the enumerating certificate
    before comparing)."""
    loop = next(iter(problem.loops.values()))
    found = [ref.design(loop.name) for ref in loop.references.values()]
    for line in (ROOT / "results" / "library" / "records.jsonl").read_text().splitlines():
        record = json.loads(line)
        controller = record.get("controller")
        met = (record.get("all_specs") or {}).get("certified")
        if (
            record["problem"] == problem.name
            and record["method"] != "reference"
            and controller
            and not met
        ):
            prefilter = record.get("prefilter")
            found.append(Design(TF(**controller), TF(**prefilter) if prefilter else None))
    return loop, found


@pytest.mark.slow
@pytest.mark.parametrize("path", sorted((ROOT / "problems" / "library").glob("*.toml")),
                         ids=lambda p: p.stem)  # fmt: skip
def test_the_capped_certificate_refutes_whatever_the_enumerating_one_refutes(path, monkeypatch):
    problem = load(path)
    loop, designs = _designs(problem)
    for design in designs:
        enumerated = verify(loop, design)
        if enumerated.passed:
            continue
        with monkeypatch.context() as patch:
            patch.setattr(settings, "VERIFY_ENUMERATE_UP_TO", -1)
            capped = verify(loop, design)
        assert not capped.passed, f"{path.stem}: {design.controller}"
        if not enumerated.stability.passed:
            assert not capped.stability.passed
        for spec in enumerated.specs:
            if spec.passed is False:
                assert capped.spec(spec.name).passed is False, (path.stem, spec.name)
        assert np.isfinite(capped.samples["count"])
