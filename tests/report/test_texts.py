"""Diagnoses in words: every entry of a record's diagnosis reads as a sentence (which spec, where,
by how much, the worst plant, what to try), and a design that misses by less than
settings.NEAR_MISS_DB says it is a near miss."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tuner import settings
from tuner.designs import Design, Status
from tuner.lti.tf import TF
from tuner.report.texts import (
    diagnosis_lines,
    diagnosis_summary,
    diagnosis_text,
    near_miss_db,
    status_text,
)

MISS = {"spec": "stability", "margin_db": -0.0003, "frequency": 2.1, "parameters": {"K": 0.975}}
UNSTABLE = {
    "spec": "closed-loop poles",
    "unstable_samples": 3,
    "rightmost_real_part": 0.25,
    "parameters": {"K": 0.9, "T": 0.4},
    "prefilter_stable": True,
}
REFUSAL = {"spec": "synthesis", "reason": "no stabilising controller exists"}


def record(*diagnosis, status=Status.INFEASIBLE) -> Design:
    return Design(TF((1.0,), (1.0,)), method="qft", loop="main", status=status, diagnosis=diagnosis)


def test_a_near_miss_names_spec_frequency_size_plant_and_hint():
    text = diagnosis_text(MISS)
    assert text.startswith(
        "the stability margin (|T| bound) missed by 0.0003 dB at 2.1 rad/s (worst plant K=0.975): "
        "a near miss (within 0.1 dB); try more starts (--starts) first"
    )
    assert "--controller lead-lag" in text


def test_a_large_miss_gets_the_spec_hint_only():
    text = diagnosis_text({**MISS, "spec": "tracking_lower", "margin_db": -4.25})
    assert text == (
        "the tracking band's lower bound (|F T|) missed by 4.25 dB at 2.1 rad/s (worst plant "
        "K=0.975); widen the tracking band or add a prefilter (--prefilter first-order or "
        "second-order)"
    )


@pytest.mark.parametrize(
    ("spec", "hint"),
    [
        ("sensitivity", "relax the sensitivity bound"),
        ("input_disturbance", "relax the input-disturbance bound"),
        ("control_effort", "loosen the effort bound"),
        ("tracking_upper", "add a prefilter"),
        ("hinf_norm", "raise max_norm"),
    ],
)
def test_every_spec_has_its_hint(spec, hint):
    assert hint in diagnosis_text({**MISS, "spec": spec, "margin_db": -3.0})


def test_instability_says_how_many_plants_where_and_what_to_try():
    assert diagnosis_text(UNSTABLE) == (
        "the closed loop is unstable on 3 plant sample(s); rightmost pole at Re = 0.25 (plant "
        "K=0.9, T=0.4); try more starts (--starts) or another controller structure "
        "(--controller, --structure)"
    )
    only_prefilter = {**UNSTABLE, "unstable_samples": 0, "prefilter_stable": False}
    assert diagnosis_text(only_prefilter).startswith("the prefilter is unstable; try another")
    both = {**UNSTABLE, "prefilter_stable": False}
    assert ", and the prefilter is unstable;" in diagnosis_text(both)


def test_a_refusal_names_its_stage_and_reason():
    assert diagnosis_text(REFUSAL).startswith(
        "synthesis found no controller: no stabilising controller exists; relax the specs"
    )


def test_a_miss_without_frequency_or_plant():
    text = diagnosis_text({"spec": "hinf_norm", "margin_db": -1.0, "frequency": None})
    assert text.startswith("the H∞ norm bound (max_norm) missed by 1 dB (worst plant the nominal")


def test_an_entry_of_unknown_shape_is_still_words():
    assert diagnosis_text({"spec": "x", "note": 1}) == "spec = x, note = 1"


def test_near_miss_needs_every_entry_a_small_miss():
    assert near_miss_db([MISS]) == pytest.approx(0.0003)
    assert near_miss_db([MISS, {**MISS, "margin_db": -0.05}]) == pytest.approx(0.05)
    assert near_miss_db([MISS, {**MISS, "margin_db": -settings.NEAR_MISS_DB}]) is None
    assert near_miss_db([MISS, UNSTABLE]) is None
    assert near_miss_db([REFUSAL]) is None
    assert near_miss_db([]) is None


def test_status_text_flags_a_near_miss_in_the_headline():
    assert status_text(record(MISS)) == "INFEASIBLE, a near miss (by 0.0003 dB)"
    assert status_text(record({**MISS, "margin_db": -2.0})) == "INFEASIBLE"
    assert status_text(record(status=Status.CERTIFIED)) == "CERTIFIED"


def test_lines_and_summary_are_sentences_not_dicts():
    lines = diagnosis_lines(record(UNSTABLE, MISS))
    assert [line.split(":")[0] for line in lines] == ["  diagnosis", "  diagnosis"]
    assert not any("{" in line for line in lines)
    assert diagnosis_summary([UNSTABLE, MISS]) == "; ".join(map(diagnosis_text, [UNSTABLE, MISS]))
    assert diagnosis_summary("ValueError: boom") == "ValueError: boom"
    assert diagnosis_summary(None) == ""


NAMES = st.sampled_from(["K", "T", "tau", "wn"])
SPECS = ["stability", "sensitivity", "input_disturbance", "control_effort", "tracking_upper",
         "tracking_lower", "hinf_norm", "something_new"]  # fmt: skip


@given(
    st.sampled_from(SPECS),
    st.floats(-200, 0, allow_nan=False),
    st.one_of(st.none(), st.just(math.nan), st.floats(1e-6, 1e6)),
    st.one_of(st.none(), st.dictionaries(NAMES, st.floats(-1e3, 1e3), max_size=3)),
)
def test_every_miss_reads_as_a_sentence(spec, margin, frequency, parameters):
    item = {"spec": spec, "margin_db": margin, "frequency": frequency, "parameters": parameters}
    text = diagnosis_text(item)
    assert "{" not in text and "missed by" in text
    assert ("rad/s" in text) == (frequency is not None and not math.isnan(frequency))
    assert ("a near miss" in text) == (-margin < settings.NEAR_MISS_DB)
    for name in parameters or {}:
        assert f"{name}=" in text
