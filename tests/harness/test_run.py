"""The benchmark harness: the registry's methods, options checked before anything runs, identical
records from identical seeds, failing and skipped designers as records, the scope of each
verdict, and atomic output that an interrupt cannot leave half-written.

The problem is a tiny one built here (an integrator with a lag, one uncertain gain, a |T| bound),
so that a QFT design takes a second or two; the reference design is hand-made.
"""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from tuner.certificate import Scope, verify
from tuner.designers import DESIGNERS
from tuner.designers.base import Designer
from tuner.designers.options import Options, option
from tuner.designs import Status
from tuner.errors import SpecError
from tuner.harness import layouts, output
from tuner.harness import run as harness
from tuner.harness.records import comparable, read_records, records_text, value
from tuner.lti.tf import TF
from tuner.spec import problem as problem_mod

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


@dataclasses.dataclass(frozen=True)
class _NoOptions(Options):
    gain: float = option(0.5, help="the gain")


class _Crashing(Designer):
    name, Options = "boom", _NoOptions

    def design(self, loop, options):
        raise RuntimeError("solver exploded")


class _GivingUp(Designer):
    """A designer whose solver broke down: status failed, a placeholder controller."""

    name, Options = "gives-up", _NoOptions

    def design(self, loop, options):
        return self.refusal(loop, options, Status.FAILED, "the SDP returned error")


class _HinfOnly(Designer):
    """A designer of H∞ scope that returns a fixed gain (certified by its own scope)."""

    name, Options, scope = "gain-hinf", _NoOptions, Scope.HINF

    def design(self, loop, options):
        return self.record(loop, TF((options.gain,), (1.0,)), options)


@pytest.fixture(scope="module")
def tiny():
    return problem_mod.from_dict(TINY)


@pytest.fixture(scope="module")
def first(tiny):
    return harness.run(tiny, ["qft", "reference"], options=QUICK)


def test_default_methods_are_the_registry_s_available_ones(monkeypatch):
    class Later(_Crashing):
        name, requires = "later", ("tuner_package_that_is_not_installed",)

    monkeypatch.setitem(DESIGNERS, "later", Later())
    status = harness.available()
    assert "needs tuner_package_that_is_not_installed" in status["later"]
    chosen = harness.choose(None)
    assert "later" not in chosen and chosen[0] == "qft" and chosen[-1] == harness.REFERENCE
    with pytest.raises(SpecError, match=r"method 'later' is not available: needs"):
        harness.choose(["qft", "later"])


def test_unknown_methods_and_options_are_refused_before_anything_runs(tiny):
    with pytest.raises(SpecError, match="unknown method"):
        harness.choose(["lqr"])
    with pytest.raises(SpecError, match="options for methods not run"):
        harness.run(tiny, ["reference"], options=QUICK)
    with pytest.raises(SpecError, match=r"options\.qft\.startz: unknown option 'startz'"):
        harness.run(tiny, ["qft"], options={"qft": {"startz": 2}})
    with pytest.raises(SpecError, match=r"options\.qft\.starts: wrong type"):
        harness.run(tiny, ["qft"], options={"qft": {"starts": "2"}})


@pytest.mark.slow
def test_records_score_every_design_alike(first, tiny):
    labels = [(r["design"], r["method"]) for r in first.records]
    assert labels == [("qft", "qft"), ("lead", "reference")]
    loop = tiny.loop("main")
    for record in first.records:
        design = first.designs["main"][record["design"]]
        # The record's verdicts are the independent certificate's, recomputed: in the design's
        # scope (qft for the QFT designer, every spec for a reference) and against every spec.
        scope = Scope.QFT if record["method"] == "qft" else Scope.ALL
        assert record["scope"] == str(scope)
        assert record["certified"] == verify(loop, design, scope=scope).passed
        assert record["all_specs"]["certified"] == verify(loop, design).passed
        assert len(record["corners"]) == 2 and record["random"]["count"] == 10
        assert set(record["loop_margins"]) == {
            "gain_margin_db", "phase_margin_deg", "peak_sensitivity", "peak_complementary",
        }  # fmt: skip
        # |T| bound 1.5: the certificate's margin and the margins' peak of |T| agree.
        peak = value(record, "peak_t")
        assert record["margins_db"]["stability"] == pytest.approx(
            20 * math.log10(1.5 / peak), abs=1e-4
        )
    assert first.records[0]["status"] == "certified"
    assert first.records[0]["timings"]["design"] > 0


@pytest.mark.slow
def test_same_seeds_give_identical_records(first, tiny):
    again = harness.run(tiny, ["qft", "reference"], options=QUICK)
    assert [comparable(r) for r in again.records] == [comparable(r) for r in first.records]
    # Another seed draws other random plants: the records notice.
    other = harness.run(tiny, ["reference"], seed=8)
    assert other.records[0]["random"] != first.records[1]["random"]
    assert other.records[0]["random"]["seed"] == 8


def test_crashing_and_failing_designers_are_records(tiny, monkeypatch):
    monkeypatch.setitem(DESIGNERS, "boom", _Crashing())
    monkeypatch.setitem(DESIGNERS, "gives-up", _GivingUp())
    result = harness.run(tiny, ["boom", "gives-up", "reference"])
    failed, gave_up, lead = result.records
    assert failed["status"] == "failed" and "solver exploded" in failed["diagnosis"]
    # A failed design's placeholder controller is not scored, nor drawn; its diagnosis stays.
    assert gave_up["status"] == "failed" and gave_up["diagnosis"][0]["spec"] == "synthesis"
    assert "certified" not in failed and "certified" not in gave_up and lead["certified"] is True
    assert list(result.designs["main"]) == ["lead"]
    # The tables show the failed method as a row without numbers.
    summary = layouts.summary(result.records)
    assert summary.rows[0][:4] == ["main", "boom", "failed", None]


def test_a_method_that_does_not_apply_is_skipped(tiny):
    # The tiny loop has no H∞ weights: the H∞ designer does not apply, and says so.
    result = harness.run(tiny, ["hinf", "reference"])
    skipped = result.records[0]
    assert skipped["status"] == "skipped" and "has no H∞ weights" in skipped["diagnosis"]
    assert result.records[1]["certified"] is True


def test_certified_means_certified_in_the_design_s_scope(tiny, monkeypatch):
    # A fixed gain judged by its H∞ scope (stability; the loop sets no max_norm) is certified
    # there while it misses the loop's |T| bound: the record says both, under two names.
    loop = dataclasses.replace(
        tiny.loop("main"),
        hinf=problem_mod.from_dict(
            {"name": "w", "loops": {"main": {**TINY["loops"]["main"], "hinf": {"WS": "1"}}}}
        )
        .loop("main")
        .hinf,
    )
    problem = dataclasses.replace(tiny, loops={"main": loop})
    monkeypatch.setitem(DESIGNERS, "gain-hinf", _HinfOnly())
    (record,) = harness.run(problem, ["gain-hinf"], options={"gain-hinf": {"gain": 3.0}}).records
    assert record["status"] == "certified" and record["scope"] == "hinf"
    assert record["certified"] is True and record["all_specs"]["certified"] is False
    assert record["all_specs"]["margins_db"]["stability"] < 0


@pytest.mark.slow
def test_write_produces_every_output(first, tmp_path):
    out = tmp_path / "out"
    written = output.write(first, out, command="tuner bench tiny.toml")
    names = {p.relative_to(out).as_posix() for p in written}
    assert names == {
        "records.jsonl", "manifest.json", "README.md",
        *(f"{layout}.{suffix}" for layout in layouts.LAYOUTS for suffix in ("md", "tex", "csv")),
    }  # fmt: skip
    assert read_records(out / "records.jsonl") == json.loads(
        "[" + ",".join(records_text(first.records).splitlines()) + "]"
    )
    # Every table file is what `tuner table` renders from the stored records.
    stored = read_records(out / "records.jsonl")
    assert (out / "paper.tex").read_text() == layouts.render(stored, "latex", "paper")
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["methods"] == ["qft", "reference"]
    assert manifest["seeds"]["evaluate"]["main"] == {
        "horizon": 20.0, "random_plants": 10, "seed": 7,
    }  # fmt: skip
    # Every option the QFT designer ran with is recorded, defaults included.
    recorded = manifest["options"]["qft"]
    assert recorded["starts"] == 2 and recorded["descend"] is False and recorded["seed"] == 11
    assert set(manifest["timings"]) >= {"design", "score", "tables", "total"}
    assert "tuner bench tiny.toml" in (out / "README.md").read_text()


@pytest.mark.slow
def test_an_interrupt_leaves_no_half_written_file(first, tmp_path, monkeypatch):
    out = tmp_path / "out"
    output.write(first, out, command="tuner bench tiny.toml")
    before = {p: p.read_bytes() for p in out.rglob("*")}
    calls = []
    render = layouts.render

    def interrupted(records, fmt, layout):
        calls.append(fmt)
        if len(calls) == 4:
            raise KeyboardInterrupt
        return render(records, fmt, layout) + "% changed\n"

    monkeypatch.setattr(layouts, "render", interrupted)
    with pytest.raises(KeyboardInterrupt):
        output.write(first, out, command="tuner bench tiny.toml")
    after = {p: p.read_bytes() for p in out.rglob("*")}
    assert set(after) == set(before)  # no temporary file left behind
