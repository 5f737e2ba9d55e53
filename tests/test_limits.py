"""The limits of input files (tuner.settings, docs/problem-files.md "Limits"): every limit at its
maximum runs under a 2 GB address-space cap in bounded time, and one past it is refused at load
with exit code 2 and an error that names the file, the key and the limit."""

from __future__ import annotations

import json
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import settings as settings_hypothesis
from hypothesis import strategies as st

from tuner import api, files, settings
from tuner.designers import designer
from tuner.designs import load_design
from tuner.errors import SpecError
from tuner.runs import plans
from tuner.runs.sweep import space as sweep_space
from tuner.spec.expr import parse
from tuner.spec.plant import Parameter, UncertainPlant, check_family, checkpoints_of

#: The cap of every run at a limit (the issue's: 2 GB), and a time bound far above the measured
#: times (2 to 17 s on the shared 2-core machine) so that load cannot make the test flaky.
MEMORY_CAP = 2 << 30
SECONDS = 150.0


def _cap() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))


def tuner(*args: str | Path) -> tuple[subprocess.CompletedProcess, float]:
    """Run the CLI under the memory cap; the process and its wall time."""
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "tuner.cli", *map(str, args)],
        preexec_fn=_cap, capture_output=True, text=True, timeout=2 * SECONDS,
    )  # fmt: skip
    return done, time.perf_counter() - start


def lag_chain(order: int) -> str:
    """``1/((s/p1 + 1) ... (s/pn + 1))`` over log-spread poles: a stable plant of that order."""
    return "*".join(f"(s/{p:.6g} + 1)" for p in np.logspace(0, 2, order))


def box_loop(parameters: int, name: str = "box", **given: str) -> str:
    """A loop ``name`` over ``parameters`` uncertain gains, with the given extra lines."""
    names = [f"a{i}" for i in range(parameters)]
    lines = {
        "plant": f'"{"*".join(names)}/(s*(0.1*s + 1))"',
        "parameters": "{ " + ", ".join(f"{n} = [0.9, 1.1]" for n in names) + " }",
        **given,
    }
    return f"[loops.{name}]\n" + "".join(f"{k} = {v}\n" for k, v in lines.items())


def at_maximum() -> str:
    """One problem file with every limit of a problem file at its maximum."""
    frequencies = ", ".join(f"{w:.6g}" for w in np.logspace(-1, 2, settings.MAX_FREQUENCIES))
    structure = f"{{ structure = 'lead-lag', zeros = {settings.MAX_LEAD_LAG}, "
    structure += f"poles = {settings.MAX_LEAD_LAG} }}"
    reference = "*".join(f"(s/{300 + i} + 1)/(s/{301 + i} + 1)" for i in range(settings.MAX_ORDER))
    return (
        'name = "limits"\n'
        + box_loop(settings.MAX_PARAMETERS)
        + f"[loops.box.qft]\nstability = 1.3\nfrequencies = [{frequencies}]\n"
        + f"controller = {structure}\nobjective = {{ hf-gain = {settings.MAX_INTEGER} }}\n"
        + f"[loops.box.evaluate]\nsamples = {settings.MAX_SAMPLES}\n"
        + f"seed = {settings.MAX_INTEGER}\n"
        + '[loops.box.reference.r]\ncontroller = "2*(s + 1)/(s/50 + 1)"\n'
        + box_loop(settings.MAX_PARAMETERS, "design")
        + "[loops.design.qft]\nstability = 1.3\n"
        + f'[loops.order]\nplant = "K/({lag_chain(settings.MAX_ORDER)})"\n'
        + "parameters = { K = [0.5, 1.0] }\n[loops.order.qft]\nstability = 1.3\n"
        + f'[loops.order.reference.r]\ncontroller = "0.2*{reference}"\n'
        + '[loops.pid]\nplant = "K/(s*(T*s + 1))"\n'
        + "parameters = { K = [0.8, 1.0], T = [0.05, 0.4] }\n"
        + f"[loops.pid.evaluate]\nsamples = {settings.MAX_SAMPLES}\n"
        + '[loops.pid.reference.r]\ncontroller = "43.5 + 8.5/s + 5*s"\n'
    )


def order_design(order: int) -> dict:
    """A stable controller of ``order``: near-cancelling lead pairs between 100 and 1000 rad/s,
    with its first coefficients at the edges of the design files' range."""
    zeros = -np.logspace(2, 3, order)
    num = 0.2 * np.poly(zeros) / np.prod(-zeros)
    den = np.poly(zeros * 1.001) / np.prod(-zeros * 1.001)
    return {"controller": {"num": num.tolist(), "den": den.tolist()}}


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("limits")


@pytest.mark.slow
@pytest.mark.parametrize(
    "args",
    [
        ("check", "{problem}"),
        # Verification of the MAX_PARAMETERS box: capped corners, axis points and the worst-case
        # search (more than settings.VERIFY_ENUMERATE_UP_TO parameters).
        ("verify", "{problem}", "--loop", "box", "--design", "r"),
        ("verify", "{problem}", "--loop", "order", "--design", "r"),
        ("verify", "{problem}", "--loop", "order", "--design", "{design}"),
        ("evaluate", "{problem}", "--loop", "pid", "--design", "r"),
        # The QFT designer's templates and constraints over the box (axis points beyond 4).
        ("design", "{problem}", "--loop", "design", "--starts", "1"),
    ],
    ids=[
        "check",
        "verify-parameters",
        "verify-orders",
        "verify-design-file",
        "evaluate-samples",
        "design-parameters",
    ],
)
def test_every_limit_at_its_maximum_runs_in_bounded_memory_and_time(folder, args):
    problem = folder / "limits.toml"
    problem.write_text(at_maximum())
    design = folder / "design.json"
    nested = "[" * (settings.MAX_NESTING - 1) + "]" * (settings.MAX_NESTING - 1)
    record = order_design(settings.MAX_ORDER)
    record_text = json.dumps(record)[:-1] + f', "note": {nested}}}'
    design.write_text(record_text)
    done, seconds = tuner(*(a.format(problem=problem, design=design) for a in args))
    assert done.returncode == 0, done.stderr[-2000:]
    assert seconds < SECONDS


# --- one past each limit ------------------------------------------------------------------------

LIMITED = 'name = "past"\n'


def past(limit: str, text: str, key: str):
    return pytest.param(text, key, f"settings.{limit}", id=limit)


PAST_PROBLEMS = [
    past("MAX_PARAMETERS", LIMITED + box_loop(settings.MAX_PARAMETERS + 1), "loops.box.parameters"),
    past(
        "MAX_ORDER",
        LIMITED + f'[loops.o]\nplant = "1/({lag_chain(settings.MAX_ORDER + 1)})"\n',
        "loops.o.plant",
    ),
    past(
        "MAX_ORDER",
        LIMITED
        + box_loop(1)
        + '[loops.box.reference.r]\ncontroller = "1/('
        + lag_chain(settings.MAX_ORDER + 1)
        + ')"\n',
        "loops.box.reference.r.controller.den",
    ),
    past(
        "MAX_SAMPLES",
        LIMITED + box_loop(1) + f"[loops.box.evaluate]\nsamples = {settings.MAX_SAMPLES + 1}\n",
        "loops.box.evaluate.samples",
    ),
    past(
        "MAX_FREQUENCIES",
        LIMITED
        + box_loop(1)
        + "[loops.box.qft]\nstability = 1.3\nfrequencies = ["
        + ", ".join(str(1 + i) for i in range(settings.MAX_FREQUENCIES + 1))
        + "]\n",
        "loops.box.qft.frequencies",
    ),
    past(
        "MIN_FREQUENCY",  # the fuzz run's: a band from 5e-324 rad/s left the certificate's grid
        LIMITED + box_loop(1) + "[loops.box.qft]\nstability = { bound = 1.3, from = 5e-324 }\n",
        "loops.box.qft.stability.from",
    ),
    past(
        "MIN_FREQUENCY",
        LIMITED + box_loop(1) + "[loops.box.qft]\nstability = 1.3\nfrequencies = [1, 1e12]\n",
        "loops.box.qft.frequencies",
    ),
    past(
        "MAX_LEAD_LAG",
        LIMITED + box_loop(1) + "[loops.box.qft]\nstability = 1.3\ncontroller = { structure = "
        f"'lead-lag', zeros = 1, poles = {settings.MAX_LEAD_LAG + 1} }}\n",
        "loops.box.qft.controller",
    ),
    past(
        "MAX_LEAD_LAG",  # the audit's: a million zeros ran 48 s into a scipy traceback
        LIMITED + box_loop(1) + "[loops.box.qft]\nstability = 1.3\ncontroller = { structure = "
        "'lead-lag', zeros = 1000000, poles = 1000000 }\n",
        "loops.box.qft.controller",
    ),
    past(
        "MAX_INTEGER",  # the audit's 331-digit objective weight (an OverflowError)
        LIMITED
        + box_loop(1)
        + "[loops.box.qft]\nstability = 1.3\nobjective = { hf-gain = "
        + "9" * 331
        + " }\n",
        "loops.box.qft.objective.hf-gain",
    ),
    past(
        "MAX_NESTING",
        LIMITED + "x = " + "[" * settings.MAX_NESTING + "]" * settings.MAX_NESTING + "\n",
        "x" + "[0]" * (settings.MAX_NESTING - 1),
    ),
    past("MAX_NESTING", LIMITED + "x = " + "[" * 5000 + "]" * 5000 + "\n", None),  # the audit's
]


@pytest.mark.parametrize(("text", "key", "limit"), PAST_PROBLEMS)
def test_one_past_each_problem_limit_is_a_located_error_naming_it(tmp_path, text, key, limit):
    path = tmp_path / "past.toml"
    path.write_text(text)
    with pytest.raises(SpecError) as info:
        api.load(path)
    assert info.value.source == str(path) and info.value.key == key
    assert limit in str(info.value)


PAST_DESIGNS = [
    pytest.param(order_design(settings.MAX_ORDER + 1), "controller.num", "MAX_ORDER", id="order"),
    # The audit's: a subnormal denominator (a TypeError in verify), 1e308 (a LinAlgError).
    pytest.param(
        {"controller": {"num": [1], "den": [5e-324]}},
        "controller.den",
        "COEFF_MIN_MAGNITUDE",
        id="subnormal",
    ),
    pytest.param(
        {"controller": {"num": [1e308], "den": [1e-308, 1]}},
        "controller.num",
        "COEFF_MAX_MAGNITUDE",
        id="huge",
    ),
    pytest.param(
        {"controller": {"num": [1], "den": [1, 1]}, "prefilter": {"num": [1e200], "den": [1e200]}},
        "prefilter.num",
        "COEFF_MAX_MAGNITUDE",
        id="prefilter",
    ),
]


@pytest.mark.parametrize(("record", "key", "limit"), PAST_DESIGNS)
def test_one_past_each_design_limit_is_a_located_error_naming_it(tmp_path, record, key, limit):
    path = tmp_path / "design.json"
    path.write_text(json.dumps(record))
    with pytest.raises(SpecError) as info:
        load_design(path)
    assert info.value.source == str(path) and info.value.key == key
    assert limit in str(info.value)


@pytest.mark.parametrize("depth", [settings.MAX_NESTING, 100_000])
def test_json_nested_past_the_limit_is_refused(tmp_path, depth):
    path = tmp_path / "design.json"
    path.write_text(
        '{"controller": {"num": [1], "den": [1]}, "note": ' + "[" * depth + "]" * depth + "}"
    )
    with pytest.raises(SpecError, match=r"settings\.MAX_NESTING"):
        load_design(path)


def test_nesting_at_the_limit_reads(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * (settings.MAX_NESTING - 1) + "]" * (settings.MAX_NESTING - 1))
    assert "x" in files.read_toml(path, "file")


def test_integer_at_the_limit_reads_and_one_past_does_not(tmp_path):
    path = tmp_path / "n.toml"
    path.write_text(f"n = {settings.MAX_INTEGER}\nm = [{-settings.MAX_INTEGER}]\n")
    assert files.read_toml(path, "file")["n"] == settings.MAX_INTEGER
    path.write_text(f"n = 1\nm = [0, {settings.MAX_INTEGER + 1}]\n")
    with pytest.raises(SpecError, match=r"settings\.MAX_INTEGER") as info:
        files.read_toml(path, "file")
    assert info.value.key == "m[1]"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ("check", "{problem}"),
            f"loops.box.parameters: {settings.MAX_PARAMETERS + 1} uncertain parameters; at most "
            f"{settings.MAX_PARAMETERS} (settings.MAX_PARAMETERS)",
        ),
        (
            (
                "bench",
                "problems/manipulator.toml",
                "--samples",
                str(settings.MAX_SAMPLES + 1),
                "--out",
                "{out}",
            ),
            f"--samples: {settings.MAX_SAMPLES + 1}; at most {settings.MAX_SAMPLES} "
            "(settings.MAX_SAMPLES)",
        ),
        (
            ("verify", "problems/manipulator.toml", "--loop", "joint1", "--design", "{design}"),
            f"controller.num: degree {settings.MAX_ORDER + 1}; at most {settings.MAX_ORDER} "
            "(settings.MAX_ORDER)",
        ),
    ],
    ids=["parameters", "bench-samples", "design-order"],
)
def test_the_command_line_exits_2_with_the_located_message(tmp_path, args, message):
    problem = tmp_path / "past.toml"
    problem.write_text(LIMITED + box_loop(settings.MAX_PARAMETERS + 1))
    design = tmp_path / "design.json"
    design.write_text(json.dumps(order_design(settings.MAX_ORDER + 1)))
    out = tmp_path / "out"
    done, _ = tuner(*(a.format(problem=problem, design=design, out=out) for a in args))
    assert done.returncode == 2 and message in done.stderr, done.stderr[-2000:]
    assert "Traceback" not in done.stderr and not out.exists()


# --- the load does not enumerate the corners ---------------------------------------------------


def gains(count: int, lead: str = "1") -> UncertainPlant:
    """``a0 ... a_{n-1}/(lead s^2 + s + 1)`` over gains in [0.5, 1.5] (built in code: the
    parameter limit belongs to the problem file, the check's cost to this function)."""
    names = [f"a{i}" for i in range(count)]
    expression = parse(f"{'*'.join(names)}/(({lead})*s^2 + s + 1)", names)
    box = tuple(Parameter(n, 0.5, 1.5) for n in names)
    return UncertainPlant(expression, box, tuple((n, 1.0) for n in names))


@pytest.mark.parametrize("count", [settings.MAX_PARAMETERS, 16, 24])
def test_the_family_check_does_not_grow_as_two_to_the_parameters(count):
    start = time.perf_counter()
    check_family(gains(count), source="p.toml", key="loops.a.plant")
    assert time.perf_counter() - start < 1.0  # 2^24 corners ran out of memory (the audit)


@pytest.mark.parametrize("count", [settings.LOAD_CORNER_PARAMETERS + 1, 16])
def test_a_leading_coefficient_that_vanishes_inside_a_large_box_is_refused(count):
    # The leading coefficient a0 + ... + a_{n-1} - 1.25 n is -0.25 n at the nominal point and
    # +0.25 n at the all-high corner, and negative at every end of an axis through the nominal
    # point: the greedy descent over corners (or, rarely, a random draw) finds its sign change.
    names = "+".join(f"a{i}" for i in range(count))
    plant = gains(count, f"{names} - {1.25 * count}")
    with pytest.raises(SpecError, match="degree drops"):
        check_family(plant, source="p.toml", key="loops.a.plant")


def test_grids_stay_within_their_row_limit():
    plant = gains(settings.MAX_PARAMETERS)
    grid = plant.grid(settings.TEMPLATE_GRID_POINTS)
    assert 2**settings.MAX_PARAMETERS <= len(grid) <= settings.MAX_GRID_ROWS
    assert len(plant.corners().concat(grid).unique()) == len(grid)  # the corners are in it


@pytest.mark.parametrize(
    ("method", "options", "key"),
    [
        ("qft", {"starts": settings.MAX_STARTS + 1}, "options.starts"),
        ("qft", {"rounds": settings.MAX_OPTION_COUNT + 1}, "options.rounds"),
        ("hinf", {"order": settings.MAX_ORDER + 1}, "options.order"),
    ],
)
def test_designer_options_have_upper_limits(method, options, key):
    with pytest.raises(SpecError, match=r"settings\.MAX_") as info:
        designer(method).options(options)
    assert info.value.key == key


def test_the_documented_limits_are_the_settings():
    doc = Path(__file__).resolve().parent.parent / "docs" / "problem-files.md"
    section = doc.read_text(encoding="utf-8").split("## Limits", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| [^`|][^|]* \| (`[^|]+`) \| ([^|]+) \|", section, flags=re.MULTILINE)
    named = set()
    for names, values in rows:
        for name, value in zip(re.findall(r"`(\w+)`", names), values.split(" / "), strict=True):
            shown = value.strip().replace(",", "").replace("2^63 - 1", str(2**63 - 1))
            number = int(shown) if shown.isdigit() else float(shown)
            assert number == getattr(settings, name), name
            named.add(name)
    limits = {"MAX_PARAMETERS", "MAX_ORDER", "MAX_SAMPLES", "MAX_FREQUENCIES", "MAX_LEAD_LAG",
              "MAX_NESTING", "MAX_INTEGER", "COEFF_MAX_MAGNITUDE", "MAX_OPTION_COUNT",
              "MAX_STARTS"}  # fmt: skip
    assert limits <= named


@given(st.integers(min_value=-(2**70), max_value=2**70))
@settings_hypothesis(max_examples=50, deadline=None)
def test_an_integer_reads_exactly_when_it_is_within_the_limit(tmp_path_factory, n):
    path = tmp_path_factory.mktemp("n") / "n.toml"
    path.write_text(f"n = {n}\n")
    if abs(n) <= settings.MAX_INTEGER:
        assert files.read_toml(path, "file") == {"n": n}
    else:
        with pytest.raises(SpecError, match=r"settings\.MAX_INTEGER"):
            files.read_toml(path, "file")


def test_a_huge_objective_weight_from_python_is_an_error_not_an_overflow():
    loop = {"plant": "1/(s + 1)", "qft": {"stability": 1.3, "objective": {"hf-gain": 10**331}}}
    with pytest.raises(SpecError, match="objective weight") as info:
        api.load({"name": "p", "loops": {"a": loop}})
    assert info.value.key == "loops.a.qft.objective"


def test_plan_and_space_samples_have_the_limit(tmp_path):
    root = Path(__file__).resolve().parent.parent / "problems"
    plan = (root / "plans" / "manipulator-batch.toml").read_text(encoding="utf-8")
    space = (root / "plans" / "manipulator-sweep.toml").read_text(encoding="utf-8")
    past_limit = f"samples = {settings.MAX_SAMPLES + 1}"
    for name, text, read in (("plan", plan, plans.load), ("space", space, sweep_space.load)):
        path = tmp_path / f"{name}.toml"
        text = re.sub(r"^samples = \d+", past_limit, text.replace("../", f"{root}/"), flags=re.M)
        path.write_text(text)
        with pytest.raises(SpecError, match=r"settings\.MAX_SAMPLES") as info:
            read(path)
        assert info.value.key == "samples"


@pytest.mark.parametrize("count", [settings.LOAD_CORNER_PARAMETERS + 1, 16, 24])
def test_the_load_checkpoints_grow_linearly(count):
    found = checkpoints_of(gains(count))
    assert len(found) <= 3 * count + 2 + settings.LOAD_CHECK_SAMPLES
    assert np.all(gains(count).contains(found))
