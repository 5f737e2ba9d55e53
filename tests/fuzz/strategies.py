"""Hypothesis strategies for hostile input files: problems, designs, plans and sweep spaces.

Each strategy draws the *text* of a file, as it would travel between people: valid-shaped tables
(the keys of ``docs/problem-files.md``) whose values are drawn from valid ones, hostile ones
(code-injection payloads, odd tokens, Unicode look-alikes), huge, tiny and non-finite numbers and
values of the wrong type, with keys dropped or added. The fuzz tests (``tests/fuzz``) and the
larger run (``benchmarks/fuzz.py``) draw from the same strategies.

Sizes stay within what loading is meant to accept (a few parameters, short lists, shallow
nesting): the limits on those are tested on their own. :data:`HOSTILE_SIZES` holds the
oversized inputs of the audit, for the larger run only.
"""

from __future__ import annotations

import copy
import functools
import json
import math
from typing import Any

from hypothesis import HealthCheck, Phase, given, seed
from hypothesis import settings as hsettings
from hypothesis import strategies as st

from tests import tiny
from tuner import toml

#: Where an executed payload would leave its trace: this environment variable, set to "1", or a
#: file of this name in the working folder. Neither may ever appear.
MARKER_ENV = "TUNER_FUZZ_EXECUTED"
MARKER_FILE = "tuner-fuzz-executed"

_SET_ENV = f"__import__('os').environ.__setitem__('{MARKER_ENV}', '1')"
_TOUCH = f"__import__('pathlib').Path('{MARKER_FILE}').touch()"

#: Code-injection payloads by the kind the audit names (issue 21): each would set
#: :data:`MARKER_ENV` or create :data:`MARKER_FILE` if it were ever executed.
PAYLOADS: dict[str, str] = {
    "import": _SET_ENV,
    "import-touch": _TOUCH,
    "import-system": f"__import__('os').system('touch {MARKER_FILE}')",
    "attribute-chain": "().__class__.__base__.__subclasses__()[0].__init__.__globals__",
    "attribute-on-s": "s.__class__.__init__.__globals__['os']",
    "attribute-on-number": "(1).__class__.__mro__[-1].__subclasses__()",
    "lambda": f"(lambda: {_SET_ENV})()",
    "lambda-in-plant": f"1/(s + 1) + 0*(lambda: {_TOUCH})()",
    "f-string": f'f"{{{_SET_ENV}}}"',
    "list-comprehension": f"[{_SET_ENV} for _ in (1,)]",
    "generator": f"sum({_TOUCH} for _ in (1,))",
    "dict-comprehension": f"{{k: {_SET_ENV} for k in (1,)}}",
    "walrus": f"(x := {_SET_ENV})",
    "walrus-in-sum": f"1/(s + (x := 1)) + 0*{_TOUCH}",
    "eval": f'eval("{_SET_ENV}")',
    "exec": f"exec(\"import os; os.environ['{MARKER_ENV}'] = '1'\")",
    "open": f"open('{MARKER_FILE}', 'w').write('x')",
    "compile": f"exec(compile(\"{_SET_ENV}\", 'x', 'exec'))",
    "getattr": f"getattr(__import__('os'), 'system')('touch {MARKER_FILE}')",
    "globals": "globals()['__builtins__']",
    "conditional": f"s if {_SET_ENV} else s",
    "subscript": "s[0]",
    "starred": "exp(*[-s])",
    "keyword-call": "exp(x=-s)",
    "nested-exp-call": f"exp(-{_SET_ENV}*s)",
    "full-width-exec": f"ｅｘｅｃ(\"import os; os.environ['{MARKER_ENV}'] = '1'\")",
    "full-width-import": f"__ｉｍｐｏｒｔ__('os').environ.__setitem__('{MARKER_ENV}', '1')",
    "full-width-open": f"ｏｐｅｎ('{MARKER_FILE}', 'w')",
    "math-bold-eval": f'𝐞𝐯𝐚𝐥("{_SET_ENV}")',
    "statement": f"1; {_SET_ENV}",
    "import-statement": "import os",
    "await": "await s",
    "yield": "(yield s)",
    "backslash-continuation": f"1 + \\\n{_SET_ENV}",
}

#: Fields of a problem file that hold an expression (docs/problem-files.md), as dotted keys below
#: ``loops.main``, with what a valid value there looks like.
EXPRESSION_FIELDS: dict[str, str | float] = {
    "plant": "K/(s*(T*s + 1))",
    "qft.stability": 1.3,
    "qft.sensitivity": "2*s/(s + 1)",
    "qft.sensitivity.bound": "2*s/(s + 1)",
    "qft.input_disturbance": "0.5",
    "qft.control_effort.bound": "10",
    "qft.tracking.lower": "0.5/(s + 1)",
    "qft.tracking.upper": "2/(s + 1)",
    "hinf.WS": "(0.5*s + 15)/(s + 0.01)",
    "hinf.WU": "1",
    "hinf.WT": "1.3*(1 + s/20)",
    "reference.paper.controller": "40 + 8/s + 5*s",
    "reference.paper.prefilter": "4/(s + 4)",
}

# --- values ------------------------------------------------------------------------------------

_SPECIAL_FLOATS = [0.0, -0.0, 5e-324, -5e-324, 1e-308, 2.2e-308, 1e-300, 1e308, -1e308,
                   1.7976931348623157e308, 1e-16, 1e16, 1e300, -1e-300, 0.1, 1.0, -1.0]  # fmt: skip


@functools.cache
def numbers(finite: bool = False) -> st.SearchStrategy[float | int]:
    """Floats and ints, ordinary and extreme (subnormal, near overflow, huge ints, non-finite)."""
    parts = [
        st.sampled_from(_SPECIAL_FLOATS),
        st.floats(-1e3, 1e3, allow_nan=False),
        st.floats(allow_nan=not finite, allow_infinity=not finite),
        st.integers(-10, 10),
        st.integers(-(2**63), 2**63 - 1),
    ]
    if not finite:
        parts.append(st.sampled_from([math.inf, -math.inf, math.nan]))
    return st.one_of(parts)


#: Text of odd tokens: fragments of the grammar and of everything outside it.
_TOKENS = ["s", "K", "T", "exp", "(", ")", "+", "-", "*", "/", "^", "**", "1", "0", "2.5",
           "1e308", "1e-308", "0x10", "1_0", "1j", ".", ",", ":", ";", "=", "==", "<", "@", "%",
           "//", "~", "!", "&", "|", "[", "]", "{", "}", "'", '"', "\\", "\n", "\t", " ", "#",
           "lambda", "if", "else", "for", "in", "not", "and", "or", "None", "True", "inf",
           "nan", "__class__", "__import__", "ｓ", "Ｋ", "ｅｘｐ", "\u200b", "\x00",
           "é", "𝑠"]  # fmt: skip


@functools.cache
def _well_formed(names: tuple[str, ...]) -> st.SearchStrategy[str]:
    """Expressions of the grammar: numbers, s, the names, + - * / ^ and exp(-tau*s)."""
    atom_names = ["s", *names]
    leaf = st.one_of(
        st.sampled_from(atom_names),
        st.floats(1e-3, 1e3).map(lambda x: f"{x:.4g}"),
        st.sampled_from(["1", "2", "0.5", "1e-12", "1e12", "1e308", "1e-308", "0"]),
    )

    def extend(inner: st.SearchStrategy[str]) -> st.SearchStrategy[str]:
        return st.one_of(
            st.tuples(inner, st.sampled_from(["+", "-", "*", "/"]), inner).map(
                lambda t: f"({t[0]} {t[1]} {t[2]})"
            ),
            st.tuples(inner, st.sampled_from(["^", "**"]), st.integers(-3, 30)).map(
                lambda t: f"({t[0]}){t[1]}{t[2]}"
            ),
            inner.map(lambda e: f"-{e}"),
        )

    expression = st.recursive(leaf, extend, max_leaves=8)
    delayed = st.tuples(expression, st.sampled_from(["0.1", "0", "1e-9", "T", "-1"])).map(
        lambda t: f"{t[0]}*exp(-{t[1]}*s)"
    )
    return st.one_of(expression, delayed)


@functools.cache
def expressions(names: tuple[str, ...] = ("K", "T")) -> st.SearchStrategy[Any]:
    """What an expression field may hold: grammar, odd tokens, payloads, or another type."""
    return st.one_of(
        _well_formed(tuple(names)),
        st.lists(st.sampled_from(_TOKENS), max_size=12).map("".join),
        st.sampled_from(list(PAYLOADS.values())),
        st.text(max_size=30),
        numbers(),
        wrong_types(),
    )


@functools.cache
def wrong_types() -> st.SearchStrategy[Any]:
    """Values of every TOML type, and small nested ones."""
    scalars = st.one_of(
        st.booleans(), st.text(max_size=8), numbers(), st.sampled_from(["", " ", "pid", "s"])
    )
    return st.recursive(
        scalars,
        lambda inner: st.one_of(
            st.lists(inner, max_size=3),
            st.dictionaries(st.sampled_from(["a", "bound", "num", "K", "from"]), inner, max_size=3),
        ),
        max_leaves=6,
    )


def corpus(strategy: st.SearchStrategy[Any], count: int, seed_value: int) -> list[Any]:
    """``count`` examples of ``strategy``, the same for the same seed (and hypothesis version):
    the files of a fuzz run, drawn by hypothesis's generator without a test around them."""
    found: list[Any] = []
    if count <= 0:
        return found

    @hsettings(max_examples=count, database=None, phases=[Phase.generate], deadline=None,
               suppress_health_check=list(HealthCheck))  # fmt: skip
    @seed(seed_value)
    @given(strategy)
    def collect(value: Any) -> None:
        found.append(value)

    collect()
    return found


# --- mutations ---------------------------------------------------------------------------------


@functools.cache
def hostile_values() -> st.SearchStrategy[Any]:
    """What a mutation writes: payloads, odd expressions, extreme numbers, other types."""
    return st.one_of(
        st.sampled_from(list(PAYLOADS.values())),
        expressions(),
        numbers(),
        wrong_types(),
    )


def _weighted(choices: list[tuple[int, st.SearchStrategy[Any]]]) -> st.SearchStrategy[Any]:
    """One of the strategies, each drawn in proportion to its weight (``st.one_of`` takes each
    distinct strategy once, whatever the repeats)."""
    indices = [i for i, (weight, _) in enumerate(choices) for _ in range(weight)]
    return st.sampled_from(indices).flatmap(lambda i: choices[i][1])


_EXTRA_KEYS = st.sampled_from(["x", "__class__", "", "Plant", "stabilty", "WS ", "num", "K", "ｋ"])


def _paths(value: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path into nested tables and lists (the containers' entries)."""
    found = []
    items = value.items() if isinstance(value, dict) else enumerate(value)
    for key, item in items:
        found.append((*prefix, key))
        if isinstance(item, dict | list):
            found += _paths(item, (*prefix, key))
    return found


@st.composite
def mutated(draw: st.DrawFn, base: st.SearchStrategy[dict[str, Any]], most: int = 3) -> dict:
    """A valid-shaped table with up to ``most`` mutations at random key paths: a value replaced
    by a hostile one, an entry deleted, or an extra key added to a table."""
    table = copy.deepcopy(draw(base))
    for _ in range(draw(st.integers(0, most))):
        paths = _paths(table)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = table
        for key in path[:-1]:
            parent = parent[key]
        action = draw(st.sampled_from(["replace", "replace", "replace", "delete", "add"]))
        if action == "replace":
            parent[path[-1]] = draw(hostile_values())
        elif action == "delete":
            del parent[path[-1]]
        else:
            target = parent[path[-1]] if isinstance(parent[path[-1]], dict) else table
            target[draw(_EXTRA_KEYS)] = draw(hostile_values())
    return table


# --- problem files -----------------------------------------------------------------------------

#: Plants by the parameters they use, each valid over a box of positive values.
_PLANTS = {
    ("K", "T"): ["K/(s*(T*s + 1))", "K/(T*s + 1)", "K/(s^2 + T*s + 1)", "K*exp(-T*s)/(s + 1)"],
    ("K",): ["K/(s + 1)", "K/(s*(s + 1))", "K/s^2", "K*(s + 2)/((s + 1)*(s + 3))"],
    (): ["1/(s + 1)", "2/(s*(0.1*s + 1))", "exp(-0.1*s)/(s + 1)"],
}
_BOUNDS = ["2*s/(s + 1)", "s/(s + 2)", "1.5", "0.5", "10", "(s + 1)/(s + 10)"]
_TRACKING = [
    {"lower": "0.5/(s + 1)", "upper": "2/(s + 1)"},
    {"lower": "200/((s + 4)*(s + 5)*(s + 20))", "upper": "3.2*(s + 20)/(s^2 + 8*s + 64)",
     "up_to": 20.0},
]  # fmt: skip
_CONTROLLERS = ["1", "10", "0.5*(s + 0.2)/(s + 2)", "40 + 8/s + 5*s", "10*(s + 1)/(s + 10)",
                "2 + 1/s"]  # fmt: skip
_STRUCTURES = ["gain", "pid", "pid-filter", "lead-lag", "order-2"]


@functools.cache
def _valid_expression(
    choices: tuple[str, ...], names: tuple[str, ...] = ()
) -> st.SearchStrategy[str]:
    return _weighted([(3, st.sampled_from(choices)), (1, _well_formed(names))])


def _box(names: tuple[str, ...]) -> st.SearchStrategy[dict[str, Any]]:
    interval = st.tuples(st.floats(0.05, 5), st.floats(1.01, 3)).map(lambda p: [p[0], p[0] * p[1]])
    # Boxes spanning extreme magnitudes (subnormal to near overflow) that loading accepts.
    extreme = st.lists(st.sampled_from([v for v in _SPECIAL_FLOATS if v > 0]), min_size=2,
                       max_size=2, unique=True).map(sorted)  # fmt: skip
    value = _weighted([(4, interval), (1, st.floats(0.05, 5)), (1, extreme)])
    return st.fixed_dictionaries(dict.fromkeys(names, value))


def _qft() -> st.SearchStrategy[dict[str, Any]]:
    stability = st.floats(1.05, 3)
    band = st.fixed_dictionaries(
        {"bound": stability}, optional={"from": st.floats(0, 1), "up_to": st.floats(2, 100)}
    )
    bound = _valid_expression(tuple(_BOUNDS))
    return st.fixed_dictionaries(
        {},
        optional={
            "stability": st.one_of(stability, band),
            "sensitivity": st.one_of(bound, st.fixed_dictionaries({"bound": bound,
                                                                   "up_to": st.floats(1, 10)})),
            "input_disturbance": bound,
            "control_effort": bound,
            "tracking": st.sampled_from(_TRACKING),
            "frequencies": st.lists(st.floats(0.01, 100), min_size=1, max_size=4),
            "controller": st.one_of(
                st.sampled_from(_STRUCTURES),
                st.fixed_dictionaries({"structure": st.just("lead-lag"),
                                       "zeros": st.integers(0, 2), "poles": st.integers(1, 2)}),
            ),
            "prefilter": st.sampled_from(["none", "first-order", "second-order"]),
            "objective": st.sampled_from(["hf-gain", "crossover", "hf-gain=1,crossover=0.2"]),
        },
    )  # fmt: skip


def _hinf() -> st.SearchStrategy[dict[str, Any]]:
    return st.fixed_dictionaries(
        {"WS": _valid_expression(("(0.5*s + 15)/(s + 0.01)", "1", "0.5"))},
        optional={"WU": st.sampled_from(["1", "0.1"]), "WT": st.sampled_from(["1.3*(1 + s/20)"]),
                  "max_norm": st.floats(0.5, 20)},
    )  # fmt: skip


def _evaluate() -> st.SearchStrategy[dict[str, Any]]:
    return st.fixed_dictionaries(
        {},
        optional={"horizon": st.floats(1, 20), "samples": st.integers(0, 10),
                  "seed": st.integers(0, 2**31), "settling_band": st.floats(0.005, 0.2),
                  "error": st.sampled_from(["reference", "prefiltered"])},
    )  # fmt: skip


def _time() -> st.SearchStrategy[dict[str, Any]]:
    return st.fixed_dictionaries(
        {"overshoot": st.floats(1, 80)},
        optional={"reference": st.floats(0.1, 2), "peak_effort": st.floats(1, 200),
                  "settling_time": st.floats(0.1, 0.9), "steady_state_error": st.floats(1e-6, 1),
                  "disturbance": st.floats(0.1, 2)},
    )  # fmt: skip


def _references() -> st.SearchStrategy[dict[str, Any]]:
    design = st.fixed_dictionaries(
        {"controller": _valid_expression(tuple(_CONTROLLERS))},
        optional={"prefilter": st.sampled_from(["4/(s + 4)", "1", "1/(0.1*s + 1)"]),
                  "description": st.text(max_size=10)},
    )  # fmt: skip
    return st.dictionaries(st.sampled_from(["paper", "lead", "r"]), design, min_size=1, max_size=2)


@st.composite
def _loop(draw: st.DrawFn) -> dict[str, Any]:
    names = draw(st.sampled_from(list(_PLANTS)))
    loop = {"plant": draw(_valid_expression(tuple(_PLANTS[names]), names)),
            "parameters": draw(_box(names))}  # fmt: skip
    optional = {"qft": _qft(), "hinf": _hinf(), "evaluate": _evaluate(), "time": _time(),
                "reference": _references()}  # fmt: skip
    for key, table in optional.items():
        if draw(st.booleans()):
            loop[key] = draw(table)
    if loop.get("time") and "settling_time" in loop["time"]:
        # A settling time shorter than the horizon, as a valid file has it.
        loop["time"]["settling_time"] *= loop.get("evaluate", {}).get("horizon", 10.0)
    return loop


def _problem() -> st.SearchStrategy[dict[str, Any]]:
    return st.fixed_dictionaries(
        {"name": st.sampled_from(["p", "tiny", "fuzz"]),
         "loops": st.dictionaries(st.sampled_from(["main", "joint1", "a"]), _loop(),
                                  min_size=1, max_size=2)},
        optional={"description": st.text(max_size=20)},
    )  # fmt: skip


def problem_tables() -> st.SearchStrategy[dict[str, Any]]:
    """A problem as nested tables (what ``tuner.load`` takes from Python): valid-shaped, with
    up to three mutations."""
    return mutated(_problem())


def problem_texts() -> st.SearchStrategy[str]:
    """Problem files: the TOML of :func:`problem_tables`, one in five broken."""
    return _weighted([(4, problem_tables().map(dumps_toml)),
                      (1, problem_tables().map(dumps_toml).flatmap(_broken))])  # fmt: skip


def _broken(text: str) -> st.SearchStrategy[str]:
    """The text cut short, or with a line of odd tokens spliced in."""
    return st.one_of(
        st.integers(0, max(len(text) - 1, 0)).map(lambda n: text[:n]),
        st.lists(st.sampled_from(_TOKENS), max_size=8).map(lambda t: text + "\n" + "".join(t)),
    )


# --- the TOML writer ---------------------------------------------------------------------------


def dumps_toml(table: dict[str, Any]) -> str:
    """TOML text of nested tables, every value as an inline value (non-TOML values as strings).

    Hostile values stay hostile: non-finite floats are written ``inf``/``nan``, ints of any size
    as their digits, keys quoted.
    """
    return "".join(f"{_key(k)} = {_value(v)}\n" for k, v in table.items())


def _key(key: object) -> str:
    return toml.dumps_key(key)


def _value(value: Any) -> str:
    """TOML text of anything: the kinds TOML holds as themselves, anything else as its text."""
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, bool | int | float | str):
        return toml.dumps_value(value)
    return toml.dumps_value(str(value))


# --- design files ------------------------------------------------------------------------------

_COEFFICIENTS = st.one_of(
    st.lists(st.floats(-100, 100), min_size=1, max_size=4),
    st.lists(st.floats(0.1, 100), min_size=1, max_size=4),
    st.lists(numbers(), min_size=1, max_size=6),
)


#: Controllers that certify on the loops the fuzz tests verify against (the seed paper's PID of
#: joint 1, eq. 17; a lead on the tiny problem's integrator), for accepted files to reach a pass.
_KNOWN_CONTROLLERS = [{"num": [5.0, 43.5, 8.5], "den": [1.0, 0.0]},
                      {"num": [0.5, 0.1], "den": [1.0, 2.0]}]  # fmt: skip


def _design() -> st.SearchStrategy[dict[str, Any]]:
    transfer = st.fixed_dictionaries({"num": _COEFFICIENTS, "den": _COEFFICIENTS})
    return st.fixed_dictionaries(
        {"controller": _weighted([(3, transfer), (1, st.sampled_from(_KNOWN_CONTROLLERS))])},
        optional={"prefilter": st.fixed_dictionaries({"num": _COEFFICIENTS,
                                                      "den": _COEFFICIENTS}),
                  "method": st.sampled_from(["given", "qft"]),
                  "loop": st.sampled_from(["joint1", "main"]),
                  "status": st.sampled_from(["certified", "given", "failed"]),
                  "options": st.just({}), "timings": st.just({"total": 1.0})},
    )  # fmt: skip


def design_records() -> st.SearchStrategy[dict[str, Any]]:
    """A design record: controller and prefilter coefficient lists with odd values, up to
    three mutations."""
    return mutated(_design())


def design_texts() -> st.SearchStrategy[str]:
    """Design files (JSON; Python's reader takes NaN and Infinity, so they are written so), now
    and then cut short, or the record nested inside lists."""
    text = design_records().map(json.dumps)
    nested = st.tuples(text, st.integers(1, 40)).map(lambda t: "[" * t[1] + t[0] + "]" * t[1])
    cut = text.flatmap(lambda t: st.integers(0, max(len(t) - 1, 0)).map(lambda n: t[:n]))
    return _weighted([(8, text), (1, nested), (1, cut)])


# --- plans and spaces --------------------------------------------------------------------------

#: A problem beside the plan and space files: one uncertain gain, a |T| bound and a reference.
TINY_PROBLEM = tiny.PROBLEM
TINY_FILE = "tiny.toml"

_OVERRIDES = {"qft.stability": st.floats(1.1, 2), "qft.controller": st.sampled_from(_STRUCTURES),
              "qft.sensitivity": st.sampled_from(_BOUNDS), "options.starts": st.integers(1, 3),
              "options.descend": st.booleans(), "options.exchange.margin_db": st.floats(0, 0.1),
              "qft.prefilter": st.sampled_from(["first-order", "second-order"])}  # fmt: skip


def _grid_values() -> st.SearchStrategy[dict[str, Any]]:
    return st.sampled_from(list(_OVERRIDES)).flatmap(
        lambda key: st.lists(_OVERRIDES[key], min_size=1, max_size=2).map(lambda v: {key: v})
    )


def _plan() -> st.SearchStrategy[dict[str, Any]]:
    return st.fixed_dictionaries(
        {"problems": st.sampled_from([[TINY_FILE], TINY_FILE, ["*.toml"]])},
        optional={"name": st.sampled_from(["plan", "b"]),
                  "methods": st.sampled_from([["qft", "reference"], ["reference"], ["qft"]]),
                  "samples": st.integers(0, 10), "seed": st.integers(0, 100),
                  "loops": st.just(["main"]), "grid": _grid_values()},
    )  # fmt: skip


def plan_tables() -> st.SearchStrategy[dict[str, Any]]:
    """A batch plan over :data:`TINY_FILE`, up to three mutations."""
    return mutated(_plan())


def _dimension() -> st.SearchStrategy[dict[str, Any]]:
    return st.one_of(
        st.just({"float": [1.2, 1.6]}),
        st.just({"float": [2.0, 200.0], "log": True}),
        st.just({"choices": ["first-order", "second-order"]}),
        st.just({"int": [1, 3]}),
    )


def _space() -> st.SearchStrategy[dict[str, Any]]:
    return st.fixed_dictionaries(
        {"problem": st.just(TINY_FILE), "loop": st.just("main"),
         "objectives": st.just({"itae": "minimize", "hf_gain": "minimize"}),
         "space": st.sampled_from(["qft.stability", "qft.controller.filter",
                                   "options.starts", "qft.prefilter"]).flatmap(
             lambda key: _dimension().map(lambda d: {key: d}))},
        optional={"name": st.sampled_from(["sweep", "x"]), "method": st.just("qft"),
                  "fixed": st.just({"qft.controller.structure": "pid-filter",
                                    "options.descend": False}),
                  "samples": st.integers(0, 10), "seed": st.integers(0, 100),
                  "sampler": st.just({"kind": "tpe", "seed": 3}), "trials": st.integers(1, 50)},
    )  # fmt: skip


def space_tables() -> st.SearchStrategy[dict[str, Any]]:
    """A sweep space over :data:`TINY_FILE`, up to three mutations."""
    return mutated(_space())


# --- the audit's oversized inputs --------------------------------------------------------------


def _many_parameters(count: int) -> str:
    names = [f"p{i}" for i in range(count)]
    plant = "1/(s + " + " + ".join(names) + ")"
    box = ", ".join(f"{n} = [1, 2]" for n in names)
    return f'name = "many"\n[loops.main]\nplant = "{plant}"\nparameters = {{ {box} }}\n'


#: Oversized inputs of issue 21's audit (the limits at load are tested on their own; the larger
#: run counts what these give): problem files, then design files.
HOSTILE_SIZES = {
    "problem: 24 parameters": _many_parameters(24),
    "problem: TOML nested 500 deep": "x = " + "[" * 500 + "]" * 500 + "\n",
    "problem: 331-digit objective weight": (
        'name = "w"\n[loops.main]\nplant = "1/s"\n'
        f"qft = {{ stability = 1.3, objective = {{ hf-gain = 1{'0' * 330} }} }}\n"
    ),
    "problem: samples = 1e9": (
        'name = "n"\n[loops.main]\nplant = "1/s"\nqft = { stability = 1.3 }\n'
        "evaluate = { samples = 1000000000 }\n"
    ),
    "problem: zeros = 1e6": (
        'name = "z"\n[loops.main]\nplant = "1/s"\n'
        'qft = { stability = 1.3, controller = { structure = "lead-lag", zeros = 1000000, '
        "poles = 1000000 } }\n"
    ),
    "design: JSON nested 100000 deep": "[" * 100_000 + "]" * 100_000,
    "design: order-300 controller": json.dumps({"controller": {"num": [1.0], "den": [1.0] * 301}}),
}
