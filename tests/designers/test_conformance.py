"""One conformance suite over every designer of the registry, and over the docs' example designer.

Each designer (:class:`tuner.designers.base.Designer`) must:

- return a :class:`~tuner.designs.Design` with a :class:`~tuner.designs.Status`, its options
  recorded, its details those it documents;
- give the same record for the same seed (timings aside);
- round-trip its ``Options`` through JSON;
- raise a located SpecError for an unknown option;
- raise a clear :class:`~tuner.errors.UnsupportedProblem` for a loop without the specs it needs;
- pass ``verify`` (in its own scope) on a smoke problem.

The smoke problem is an integrator with a lag and an uncertain gain (``K/(s (s + 1))``, K in
[1, 2]) with a robust-stability bound ``|T| <= 1.5`` and mixed-sensitivity weights: every
designer of the registry certifies on it. The example designer is the fixed gain shown in
``docs/methods.md`` ("Adding a designer"), run from the docs' own text.
"""

from __future__ import annotations

import json
import re
import sys
import types
from pathlib import Path

import pytest

from tuner.certificate import verify
from tuner.designers import DESIGNERS, PACKAGES
from tuner.designers.base import Designer
from tuner.designs import Design, Status
from tuner.errors import SpecError, UnsupportedProblem
from tuner.harness.records import comparable
from tuner.spec.problem import from_dict

ROOT = Path(__file__).resolve().parents[2]
SMOKE = {
    "name": "smoke",
    "loops": {
        "main": {
            "plant": "K/(s*(s + 1))",
            "parameters": {"K": [1, 2]},
            "qft": {"stability": 1.5},
            "hinf": {"WS": "(0.5*s + 1)/(s + 1e-3)", "WU": "0.1"},
            "evaluate": {"horizon": 20, "samples": 5},
        },
        "bare": {"plant": "1/(s + 1)"},
    },
}
#: Options that keep each designer quick on the smoke problem (test data, not defaults).
QUICK = {"qft": {"starts": 2, "descend": False}, "fixed-gain": {"gain": 0.5}}


def example_designer() -> Designer:
    """The designer of the docs' "Adding a designer" example, built from the docs' code."""
    text = (ROOT / "docs" / "methods.md").read_text(encoding="utf-8")
    (code,) = re.findall(r"```python\n# tuner/designers/fixed_gain/__init__.py\n(.*?)```", text,
                         flags=re.S)  # fmt: skip
    module = types.ModuleType("docs_fixed_gain")  # a module of its own, as a package would be
    sys.modules[module.__name__] = module
    exec(compile(code, "docs/methods.md", "exec"), module.__dict__)  # our own docs' code
    return module.DESIGNER


EXAMPLE = example_designer()
EVERY = [*DESIGNERS.values(), EXAMPLE]
IDS = [d.name for d in EVERY]
#: The designers whose smoke design is not fast (the fast loop runs the example alone).
SLOW = {"hinf-robust", "hinf", "qft"}


def _marks(designers):
    return [
        pytest.param(d, id=d.name, marks=[pytest.mark.slow] if d.name in SLOW else [])
        for d in designers
    ]


@pytest.fixture(scope="module")
def smoke():
    return from_dict(SMOKE)


_RECORDS: dict[str, Design] = {}


def smoke_record(designer: Designer, smoke) -> Design:
    """The designer's record on the smoke loop (designed once per module)."""
    if designer.name not in _RECORDS:
        _RECORDS[designer.name] = designer.run(smoke.loop("main"), QUICK.get(designer.name, {}))
    return _RECORDS[designer.name]


def test_the_registry_names_its_designers():
    assert list(DESIGNERS) == list(PACKAGES)
    for name, designer in DESIGNERS.items():
        assert designer.name == name and isinstance(designer, Designer)
        assert designer.available() is None  # every dependency is installed here


@pytest.mark.parametrize("designer", _marks(EVERY))
def test_returns_a_design_with_a_status(designer, smoke):
    record = smoke_record(designer, smoke)
    assert isinstance(record, Design) and isinstance(record.status, Status)
    assert record.method == designer.name and record.loop == "main"
    # Its options are recorded, and read back as the designer's options.
    assert designer.Options.from_dict(record.options).to_dict() == record.options
    # Its details are the ones it documents.
    assert set(record.details) <= {d.name for d in designer.details}
    assert all(isinstance(line, str) for line in designer.lines(smoke.loop("main"), record))


@pytest.mark.parametrize("designer", _marks(EVERY))
def test_passes_verify_on_the_smoke_problem(designer, smoke):
    record = smoke_record(designer, smoke)
    assert record.status is Status.CERTIFIED
    assert record.certificate["scope"] == str(designer.scope)
    assert verify(smoke.loop("main"), record, scope=designer.scope).passed


@pytest.mark.parametrize("designer", _marks(EVERY))
def test_the_same_seed_gives_the_same_record(designer, smoke):
    first = smoke_record(designer, smoke)
    again = designer.run(smoke.loop("main"), QUICK.get(designer.name, {}))
    assert comparable(again.to_dict()) == comparable(first.to_dict())


@pytest.mark.parametrize("designer", EVERY, ids=IDS)
def test_options_round_trip_through_json(designer):
    for given in ({}, QUICK.get(designer.name, {})):
        options = designer.options(given)
        again = designer.Options.from_dict(json.loads(json.dumps(options.to_dict())))
        assert again == options and again.to_dict() == options.to_dict()


@pytest.mark.parametrize("designer", EVERY, ids=IDS)
def test_an_unknown_option_is_a_located_error(designer):
    with pytest.raises(SpecError, match=r"^plan\.toml: options\.no_such_option: unknown option"):
        designer.options({"no_such_option": 1}, source="plan.toml")


@pytest.mark.parametrize("designer", EVERY, ids=IDS)
def test_a_loop_without_the_specs_it_needs_is_unsupported(designer, smoke):
    bare = smoke.loop("bare")
    if designer.scope.value == "all":
        designer.check(bare)  # a designer judged by every spec needs none in particular
        return
    with pytest.raises(UnsupportedProblem, match="loop 'bare' has no"):
        designer.check(bare)
    with pytest.raises(UnsupportedProblem):
        designer.run(bare)


def test_flags_read_alike_in_every_designer():
    # A flag several designers read is one flag: same type, same help.
    seen = {}
    for designer in DESIGNERS.values():
        for flag in designer.flags:
            assert seen.setdefault(flag.name, flag) == flag, flag.name
