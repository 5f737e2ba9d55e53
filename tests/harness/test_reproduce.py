"""Paper reproduction: Table III (QFT) within 2 % on IAE/ITAE for the Link-1 variant, and our
numbers against an independent computation with python-control."""

from __future__ import annotations

import control
import numpy as np
import pytest

from tuner.errors import SpecError
from tuner.harness import reproduce


@pytest.fixture(scope="module")
def records():
    return reproduce.reproduce(reproduce.load("paper"))


def test_every_published_row_is_reproduced_for_both_variants(records):
    # Tables II and III each have 3 links x 4 corners (the paper's layout), for 2 variants.
    assert len(records) == 2 * 2 * 12
    keys = {"table", "variant", "link", "K", "T", "ise", "iae", "itae"}
    keys |= {"paper_ise", "paper_iae", "paper_itae"}
    assert all(keys <= set(r) for r in records)


def test_table_iii_link1_variant_within_two_percent(records):
    # Done-when of the foundation issue: with Table I's Link 1 row on every joint, every IAE and
    # ITAE of Table III (after the flagged Link 3 corrections) within 2 %.
    rows = [r for r in records if r["table"] == "III" and r["variant"] == "link1"]
    assert len(rows) == 12
    worst = max(abs(r[f"rel_err_{i}"]) for r in rows for i in ("iae", "itae"))
    assert worst < 0.02


def test_table_iii_own_variant_does_not_reproduce_links_2_and_3(records):
    # NOTES.md: with each joint's own Table I row, Links 2 and 3 miss by 40-500 %.
    rows = [r for r in records if r["table"] == "III" and r["variant"] == "own" and r["link"] > 1]
    assert min(abs(r["rel_err_iae"]) for r in rows) > 0.1


def test_link3_corrections_are_flagged_and_applied(records):
    rows = {
        (r["K"], r["T"]): r
        for r in records
        if r["table"] == "III" and r["variant"] == "link1" and r["link"] == 3
    }
    # Printed Table III, Link 3 row (1.035, 0.2): IAE 0.0719, ITAE 0.0367 (columns swapped).
    swapped = rows[(1.035, 0.2)]
    assert (swapped["printed_iae"], swapped["printed_itae"]) == (0.0719, 0.0367)
    assert (swapped["paper_iae"], swapped["paper_itae"]) == (0.0367, 0.0719)
    # Printed rows (1.665, 0.04) and (1.665, 0.2) are in each other's places.
    assert rows[(1.665, 0.04)]["paper_iae"] == 0.0218
    assert rows[(1.665, 0.2)]["paper_iae"] == 0.0227
    assert rows[(1.665, 0.2)]["flag"] and rows[(1.035, 0.2)]["flag"]
    assert not rows[(1.035, 0.04)]["flag"]


def _independent_indices(controller, prefilter, K, T, horizon=10.0, points=40_001):
    """ISE/IAE/ITAE of e = F r - y from python-control's step response on a fine grid."""
    s = control.tf("s")
    plant = K / (s * (T * s + 1))
    loop = plant * controller
    error = prefilter * control.feedback(1, loop)
    t = np.linspace(0.0, horizon, points)
    e = control.step_response(error, t).outputs
    return (
        np.trapezoid(e**2, t),
        np.trapezoid(np.abs(e), t),
        np.trapezoid(t * np.abs(e), t),
    )


@pytest.mark.slow
@pytest.mark.parametrize("link", [1, 2, 3])
def test_our_indices_agree_with_python_control(records, link):
    # Independent computation: python-control step_response of F*S on a 40k-point grid.
    s = control.tf("s")
    controller = 43.5 + 8.5 / s + 5 * s  # Table I, Link 1
    prefilter = 3.815 / (s + 3.815)
    rows = [
        r for r in records if r["table"] == "III" and r["variant"] == "link1" and r["link"] == link
    ]
    for r in rows:
        ise, iae, itae = _independent_indices(controller, prefilter, r["K"], r["T"])
        assert r["ise"] == pytest.approx(ise, rel=1e-4)
        assert r["iae"] == pytest.approx(iae, rel=1e-4)
        assert r["itae"] == pytest.approx(itae, rel=1e-4)


def test_unknown_reproduction_is_a_clear_error():
    with pytest.raises(SpecError, match="no reproduction named 'nope'"):
        reproduce.load("nope")


def test_bad_reproduction_file_names_file_and_key(tmp_path):
    path = tmp_path / "bad.toml"
    manipulator = reproduce.REPRODUCTIONS.parent / "manipulator.toml"
    path.write_text(
        f'problem = "{manipulator}"\nlinks = {{}}\n[variants]\nown = ""\n'
        '[[tables]]\nid = "II"\ntitle = "t"\nreference = "paper_hinf"\n'
        "[tables.rows]\njoint1 = [[0.825, 0.05, 1.0]]\n"
    )
    with pytest.raises(SpecError) as info:
        reproduce.load(str(path))
    assert str(path) in str(info.value)
    assert "tables[0].rows.joint1[0]" in str(info.value)
