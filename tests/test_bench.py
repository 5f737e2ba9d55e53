"""Tests of tuner.bench: the method registry, identical records from identical seeds, failing
designers as records, and atomic output that an interrupt cannot leave half-written.

The problem is a tiny one built here (a double integrator with a lag, one uncertain gain, a
|T| bound), so that a QFT design takes a second or two; the reference designs are hand-made.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from tuner.certificate import verify
from tuner.designs import Design
from tuner.errors import SpecError
from tuner.harness import bench
from tuner.lti.tf import TF
from tuner.report import tables
from tuner.spec import problem as problem_mod

#: PNG signature (PNG specification, section 5.2).
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

TINY = {
    "name": "tiny",
    "loops": {
        "main": {
            "plant": "K/(s*(s + 1))",
            "parameters": {"K": [1, 2]},
            "qft": {"stability": 1.5},
            "evaluate": {"horizon": 20, "samples": 10},
            "reference": {"lead": {"controller": "0.5*(s + 0.2)/(s + 2)"}},
        }
    },
}
#: A quick QFT design: two starts, no exact solve from the first certified design.
QUICK = {"qft": {"starts": 2, "descend": False}}


@pytest.fixture(scope="module")
def tiny():
    return problem_mod.from_dict(TINY)


@pytest.fixture(scope="module")
def first(tiny):
    return bench.run(tiny, ["qft", "reference"], options=QUICK)


class _Crashing(bench.Method):
    def design(self, problem, loop, options):
        raise RuntimeError("solver exploded")


class _GivingUp(bench.Method):
    """A designer whose solver broke down: status failed, a placeholder controller."""

    def design(self, problem, loop, options):
        info = {"diagnosis": [{"spec": "synthesis", "reason": "the SDP returned error"}]}
        return Design(TF((0.0,), (1.0,)), None, "gives-up", loop.name, "failed", info)


def test_default_methods_are_the_available_ones(monkeypatch):
    monkeypatch.setitem(bench.METHODS, "later", bench.Method("later", "tuner.designers.later"))
    status = bench.available()
    assert "No module named 'tuner.designers.later'" in status["later"]
    chosen = bench.choose(None)
    assert "later" not in chosen and chosen[0] == "qft" and chosen[-1] == bench.REFERENCE


def test_unavailable_or_unknown_method_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(bench.METHODS, "later", bench.Method("later", "tuner.designers.later"))
    with pytest.raises(
        SpecError, match=r"method 'later' is not available: module tuner\.designers"
    ):
        bench.choose(["qft", "later"])
    with pytest.raises(SpecError, match="unknown method"):
        bench.choose(["lqr"])
    with pytest.raises(SpecError, match="options for methods not run"):
        bench.run(problem_mod.from_dict(TINY), ["reference"], options=QUICK)


def test_records_score_every_design_alike(first, tiny):
    labels = [(r["design"], r["method"]) for r in first.records]
    assert labels == [("qft", "qft"), ("lead", "reference")]
    loop = tiny.loop("main")
    for record in first.records:
        design = first.designs["main"][record["design"]]
        # The record's verdict is the independent certificate's, recomputed.
        assert record["certified"] == verify(loop, design).passed
        assert len(record["corners"]) == 2 and record["random"]["count"] == 10
        assert set(record["loop_margins"]) == {
            "gain_margin_db",
            "phase_margin_deg",
            "peak_sensitivity",
            "peak_complementary",
        }
        # |T| bound 1.5: the certificate's margin and the margins' peak of |T| agree.
        peak = record["loop_margins"]["peak_complementary"]["value"]
        assert record["margins_db"]["stability"] == pytest.approx(
            20 * math.log10(1.5 / peak), abs=1e-4
        )
    assert first.records[0]["status"] == "certified"
    assert first.records[0]["timings"]["design"] > 0


def test_same_seeds_give_identical_records(first, tiny):
    again = bench.run(tiny, ["qft", "reference"], options=QUICK)
    assert [bench.comparable(r) for r in again.records] == [
        bench.comparable(r) for r in first.records
    ]
    assert bench.records_text(map(bench.comparable, again.records)) == bench.records_text(
        map(bench.comparable, first.records)
    )
    # Another seed draws other random plants: the records notice.
    other = bench.run(tiny, ["reference"], seed=8)
    assert other.records[0]["random"] != first.records[1]["random"]
    assert other.records[0]["random"]["seed"] == 8


def test_a_crashing_designer_is_a_failed_record(tiny, monkeypatch):
    monkeypatch.setitem(bench.METHODS, "boom", _Crashing("boom", "tuner.designers.qft"))
    monkeypatch.setitem(bench.METHODS, "gives-up", _GivingUp("gives-up", "tuner.designers.qft"))
    result = bench.run(tiny, ["boom", "gives-up", "reference"])
    failed, gave_up, lead = result.records
    assert failed["status"] == "failed" and "solver exploded" in failed["diagnosis"]
    # A failed design's placeholder controller is not scored, nor drawn; its diagnosis stays.
    assert gave_up["status"] == "failed" and gave_up["diagnosis"][0]["spec"] == "synthesis"
    assert "certified" not in failed and "certified" not in gave_up and lead["certified"] is True
    assert list(result.designs["main"]) == ["lead"]
    # The tables show the failed method as a row without numbers.
    summary = tables.summary(result.records)
    assert summary.rows[0][:4] == ["main", "boom", "failed", "failed"]


def test_write_produces_every_output(first, tmp_path):
    out = tmp_path / "out"
    written = bench.write(first, out, command="tuner bench tiny.toml")
    names = {p.relative_to(out).as_posix() for p in written}
    assert names == {
        "records.jsonl",
        "manifest.json",
        "README.md",
        "figures/steps_main.png",
        "figures/summary.png",
        *(f"{layout}.{suffix}" for layout in tables.LAYOUTS for suffix in ("md", "tex", "csv")),
    }
    assert tables.read_records(out / "records.jsonl") == json.loads(
        "[" + ",".join(bench.records_text(first.records).splitlines()) + "]"
    )
    # Every table file is what `tuner table` renders from the stored records.
    stored = tables.read_records(out / "records.jsonl")
    assert (out / "paper.tex").read_text() == tables.render(stored, "latex", "paper")
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["methods"] == ["qft", "reference"]
    assert manifest["seeds"]["evaluate"]["main"] == {
        "horizon": 20.0,
        "random_plants": 10,
        "seed": 7,
    }
    assert manifest["packages"]["numpy"] and manifest["options"] == {
        "qft": QUICK["qft"],
        "reference": {},
    }
    assert set(manifest["timings"]) >= {"design", "score", "tables", "plots", "total"}
    assert "tuner bench tiny.toml" in (out / "README.md").read_text()
    for figure in ("steps_main.png", "summary.png"):
        assert (out / "figures" / figure).read_bytes()[:8] == PNG_SIGNATURE


def test_an_interrupt_leaves_no_half_written_file(first, tmp_path, monkeypatch):
    out = tmp_path / "out"
    bench.write(first, out, command="tuner bench tiny.toml", plots=False)
    before = {p: p.read_bytes() for p in out.rglob("*")}
    calls = []
    render = tables.render

    def interrupted(records, fmt, layout):
        calls.append(fmt)
        if len(calls) == 4:
            raise KeyboardInterrupt
        return render(records, fmt, layout) + "% changed\n"

    monkeypatch.setattr(tables, "render", interrupted)
    with pytest.raises(KeyboardInterrupt):
        bench.write(first, out, command="tuner bench tiny.toml", plots=False)
    after = {p: p.read_bytes() for p in out.rglob("*")}
    assert set(after) == set(before)  # no temporary file left behind
    changed = sorted(Path(p).name for p in after if after[p] != before[p])
    assert changed == ["summary.csv", "summary.md", "summary.tex"]  # complete new versions
