"""Tests of tuner.runs.plans: a plan read, checked (options included) and expanded into tasks.

Nothing here designs: every check of a plan happens when it loads.
"""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tuner.errors import SpecError
from tuner.runs import plans
from tuner.toml import Table


def test_plan_expands_every_combination(plan_file):
    plan = plans.load(plan_file)
    labels = [(t.method, t.variant.label()) for t in plan.tasks]
    # Method by method, two stability levels each (qft with its options, the reference without).
    assert labels == [
        ("qft", "qft.stability=1.5, starts=1, descend=false"),
        ("qft", "qft.stability=1.6, starts=1, descend=false"),
        ("reference", "qft.stability=1.5"),
        ("reference", "qft.stability=1.6"),
    ]
    problem = plans.variant_problem(plan.tasks[1])
    assert problem.loop("main").qft.by_kind("stability").bound.text == "1.6"
    assert plan.methods == ("qft", "reference") and plan.samples == 5 and plan.seed is None


def test_task_ids_hash_the_task_key(plan_file):
    plan = plans.load(plan_file)
    task = plan.tasks[0]
    assert task.key == {
        "problem": "problems/tiny.toml",
        "problem_sha256": task.key["problem_sha256"],
        "loop": "main",
        "method": "qft",
        "overrides": {"qft.stability": 1.5},
        "options": {"starts": 1, "descend": False},
        "samples": 5,
        "seed": None,
    }
    # The id of this key, as the batch runs before the redesign named its task file.
    assert task.id == "44e9191e76d1dcdc"
    assert len({t.id for t in plan.tasks}) == 4


def test_options_are_typed_at_load(plan_file):
    plan = plans.load(plan_file)
    options = plans.resolved_options("qft", plan.tasks[0].variant)
    assert (options.starts, options.descend, options.rounds) == (1, False, 12)
    assert plans.resolved_options("reference", plan.tasks[2].variant) is None


def test_a_dotted_option_key_reaches_its_group(make_plan, plan_file):
    text = plan_file.read_text().replace(
        '"options.descend" = false', '"options.exchange.margin_db" = [0.01, 0.05]'
    )
    plan = plans.load(make_plan(text))
    variants = [t.variant for t in plan.tasks if t.method == "qft"]
    assert variants[1].option_data() == {"starts": 1, "exchange": {"margin_db": 0.05}}
    assert variants[1].label() == "qft.stability=1.5, starts=1, exchange.margin_db=0.05"
    options = plans.resolved_options("qft", variants[1])
    assert options.exchange.margin_db == 0.05
    assert options.exchange.warm_starts == 3  # the group's other options keep their defaults


#: The plan's shared grid key (an edit that adds another puts it before this one).
STABILITY = '"qft.stability" = [1.5, 1.6]'


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("samples = 5", "sampels = 5"),
         r"plan\.toml: sampels: unknown key 'sampels'; did you mean 'samples'\? \(valid keys: "),
        (("problems/*.toml", "nowhere/*.toml"), r"plan\.toml: problems: no problem file matches"),
        (("[1.5, 1.6]", "[1.5, -1]"), r"qft\.stability"),
        (("[1.5, 1.6]", "[]"), r"plan\.toml: grid\.qft\.stability: empty value list"),
        (('"qft", "reference"', '"lqr"'), r"plan\.toml: methods: unknown method"),
        (("samples = 5", 'samples = 5\nloops = ["mian"]'), r"loops: no loop 'mian'"),
        (
            ('"qft", "reference"', '"reference"'),
            r"grid\.qft: a grid sub-table for a method not run",
        ),
        (
            ('"options.starts" = 1', '"options.startz" = [1, 2]'),
            r"plan\.toml: grid\.qft\.options\.startz: unknown option 'startz' \(method 'qft'\)",
        ),
        (
            ('"options.starts" = 1', '"options.starts" = [2.5]'),
            r"grid\.qft\.options\.starts: wrong type .*expected an integer, got 2\.5",
        ),
        (
            ('"options.starts" = 1', '"options.starts" = [0]'),
            r"grid\.qft\.options\.starts: `starts >= 1` must hold",
        ),
        (
            ('"options.starts" = 1', '"options.exchange.margn_db" = 0.1'),
            r"grid\.qft\.options\.exchange\.margn_db: unknown option 'margn_db'",
        ),
        (
            ('"options.starts" = 1', '"options.exchange" = {margin_db = 0.1}\n'
             '"options.exchange.margin_db" = 0.2'),
            r"grid\.qft\.options\.exchange\.margin_db: an option given twice",
        ),
        (
            # A shared option reaches every designer run: hinf has no multi-start.
            ('"qft", "reference"', '"qft", "hinf"',
             STABILITY, '"options.starts" = 2\n' + STABILITY),
            r"plan\.toml: grid\.options\.starts: unknown option 'starts' \(method 'hinf'\)",
        ),
        (
            ("[grid.qft]", "[grid.reference]"),
            r"grid\.reference\.options\.starts: the reference designs take no designer options",
        ),
    ],
)  # fmt: skip
def test_bad_plan_is_a_located_error(plan_file, make_plan, edit, message):
    text = plan_file.read_text()
    for old, new in zip(edit[::2], edit[1::2], strict=True):
        assert old in text
        text = text.replace(old, new)
    with pytest.raises(SpecError, match=message):
        plans.load(make_plan(text))


def test_shared_options_skip_the_references(plan_file, make_plan):
    text = plan_file.read_text().replace(
        '"qft.stability"', '"options.seed" = [1, 2]\n"qft.stability"'
    )
    plan = plans.load(make_plan(text))
    methods = [t.method for t in plan.tasks]
    assert methods.count("qft") == 4 and methods.count("reference") == 2


# --- properties of the grid ---------------------------------------------------------------------

#: Override keys (dotted, like a loop table's) and values of every TOML scalar kind; strings
#: of letters that JSON does not read as a literal (true, null), so that a label reads back.
KEYS = st.lists(st.from_regex(r"[a-z]{1,6}\.[a-z]{1,6}", fullmatch=True), unique=True, max_size=3)
SCALARS = st.one_of(
    st.integers(-1000, 1000),
    st.floats(allow_nan=False, allow_infinity=False),
    st.booleans(),
    st.text(alphabet="abcxyz", min_size=1, max_size=5),
)
VALUES = st.one_of(SCALARS, st.lists(SCALARS, min_size=1, max_size=3))
#: Option values the QFT designer takes (so that the grid's option checks pass).
OPTIONS = st.fixed_dictionaries(
    {},
    optional={
        "options.starts": st.lists(st.integers(1, 9), min_size=1, max_size=3),
        "options.descend": st.booleans(),
        "options.exchange.margin_db": st.lists(st.floats(0.001, 1.0), min_size=1, max_size=2),
    },
)


def _grid(keys, values, options) -> dict:
    return {**dict(zip(keys, values, strict=False)), **options}


def _read_label(label: str) -> dict:
    """A label's ``k=v, ...`` back as values (JSON text, or a plain string)."""
    found = {}
    for part in label.split(", ") if label else []:
        key, text = part.split("=", 1)
        try:
            found[key] = json.loads(text)
        except json.JSONDecodeError:
            found[key] = text
    return found


@settings(max_examples=40, deadline=None)
@given(keys=KEYS, values=st.lists(VALUES, min_size=3, max_size=3), options=OPTIONS)
def test_variants_are_the_product_of_the_value_lists(keys, values, options):
    data = _grid(keys, values, options)
    variants = plans.grids(Table(data, "plan.toml", "grid"), ["qft"])["qft"]
    sizes = [len(v) if isinstance(v, list) else 1 for v in data.values()]
    assert len(variants) == math.prod(sizes)
    # Every combination once: the variants differ wherever the value lists hold distinct values.
    distinct = [
        len({json.dumps(x) for x in (v if isinstance(v, list) else [v])}) for v in data.values()
    ]
    assert len({v.label() for v in variants}) == math.prod(distinct)


@settings(max_examples=40, deadline=None)
@given(keys=KEYS, values=st.lists(VALUES, min_size=3, max_size=3), options=OPTIONS)
def test_every_variant_label_round_trips(keys, values, options):
    data = _grid(keys, values, options)
    for variant in plans.grids(Table(data, "plan.toml", "grid"), ["qft"])["qft"]:
        given = {**dict(variant.overrides), **dict(variant.options)}
        assert _read_label(variant.label()) == given
        # Each value is one of its key's list (or the scalar itself).
        for key, value in given.items():
            listed = data[key if key in data else plans.OPTION_PREFIX + key]
            assert value in (listed if isinstance(listed, list) else [listed])
        assert (
            plans.Variant.of(
                [*variant.overrides, *((plans.OPTION_PREFIX + k, v) for k, v in variant.options)]
            )
            == variant
        )


@given(
    st.dictionaries(st.from_regex(r"[a-z]{1,4}", fullmatch=True), st.integers(), max_size=4),
    st.from_regex(r"[a-z]{1,4}", fullmatch=True),
)
def test_nest_puts_every_dotted_name_in_its_group(flat, group):
    items = [(f"{group}.{k}", v) for k, v in flat.items()]
    assert plans.nest(items) == ({group: flat} if flat else {})
