"""The public Python API of tuner: load a problem, design, verify, evaluate, bench, tabulate.

Each function delegates to the module the command line uses (:mod:`tuner.spec.problem`,
:mod:`tuner.bench`, :mod:`tuner.verify`, :mod:`tuner.evaluate`, :mod:`tuner.tables`), so a bad
input raises the same :class:`~tuner.errors.SpecError` as ``tuner`` does. Plants, weights and
controllers may be python-control systems (:mod:`tuner.spec.interop`).

Examples
--------
A loop in code: an integrator with an uncertain lag, and a robust-stability bound ``|T| <= 1.3``.

>>> import control
>>> from tuner import api
>>> arm = api.loop(
...     "arm",
...     plant=lambda K, T: control.tf([K], [T, 1, 0]),
...     parameters={"K": [0.8, 1.0], "T": [0.05, 0.2]},
...     qft={"stability": 1.3},
... )
>>> arm.plant.names
('K', 'T')

With ``C = 1`` the loop ``T = K/(T s^2 + s + K)`` is overdamped over the whole box (damping
``1/(2 sqrt(K T)) >= 1.12``), so ``max |T| = 1`` and the margin is ``20 log10(1.3) = 2.279`` dB:

>>> certificate = api.verify(arm, control.tf([1.0], [1.0]))
>>> certificate.passed, round(certificate.spec("stability").margin_db, 3)
(True, 2.279)
"""

from __future__ import annotations

import importlib
import inspect
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from tuner.certificate import verify as verify_mod
from tuner.certificate import Certificate, SpecResult, StabilityResult
from tuner.designs import Design, load_design
from tuner.errors import SpecError
from tuner.harness import bench as bench_mod
from tuner.lti.tf import TF
from tuner.report import tables
from tuner.scoring import evaluate as evaluate_mod
from tuner.scoring.family import Evaluation
from tuner.spec import interop
from tuner.spec import problem as problem_mod
from tuner.spec.interop import ClosedLoops
from tuner.spec.problem import Loop, Problem
from tuner.spec.specs import ControllerStructure, Objective

__all__ = [
    "TF",
    "Certificate",
    "ClosedLoops",
    "Design",
    "Evaluation",
    "Loop",
    "Problem",
    "SpecError",
    "as_design",
    "bench",
    "certificate_from_dict",
    "design",
    "evaluate",
    "load",
    "loop",
    "methods",
    "record",
    "table",
    "to_control",
    "verify",
    "write_results",
]

_API = "<api>"


def load(source: str | Path | Mapping[str, Any]) -> Problem:
    """A problem from a file (TOML) or from nested mappings laid out like one.

    Parameters
    ----------
    source
        A path, or a mapping with ``name`` and ``loops`` as in a problem file (see
        ``docs/problem-files.md``); in a mapping, python-control systems may stand for
        expressions and a loop's ``plant`` may be a callable of its parameters.

    Raises
    ------
    SpecError
        For anything the problem parser rejects, located by source and key.

    Examples
    --------
    >>> problem = load("problems/manipulator.toml")
    >>> list(problem.loops)
    ['joint1', 'joint2', 'joint3']
    """
    if isinstance(source, Mapping):
        return interop.problem(source, source=_API)
    if isinstance(source, (str, Path)):
        return problem_mod.load(source)
    raise SpecError(
        "wrong type", source=_API, expected="a path or a mapping of problem tables", got=source
    )


def loop(name: str = "loop", **tables_: Any) -> Loop:
    """One loop built in code: keyword arguments are the tables of ``[loops.NAME]``.

    Parameters
    ----------
    name
        The loop's name.
    **tables_
        ``plant`` (an expression, a python-control system, or a callable of the parameters
        returning one), ``parameters``, ``nominal``, ``qft``, ``hinf``, ``evaluate``,
        ``reference``, as in a problem file.

    Raises
    ------
    SpecError
        As for a problem file, keys under ``loops.NAME``.

    Examples
    --------
    >>> loop("double", plant="1/s^2", qft={"stability": 1.2}).plant.expression.text
    '1/s^2'
    """
    return load({"name": name, "loops": {name: tables_}}).loop(name)


def methods() -> dict[str, str | None]:
    """Every design method -> None if it can run here, else why not.

    Examples
    --------
    >>> sorted(m for m, why in methods().items() if why is None)
    ['hinf', 'hinf-robust', 'qft', 'reference']
    """
    return bench_mod.available()


def design(loop: Loop, method: str = "qft", **options: Any) -> Design:
    """Design a controller for ``loop`` with ``method``, certified by the independent check.

    Parameters
    ----------
    loop
        The loop.
    method
        ``qft``, ``hinf`` or ``hinf-robust`` (``docs/methods.md``).
    **options
        Keyword options of the method's designer (``tuner.designers.<method>.design``). Given
        as plain data, as in a problem file, they are converted: ``controller`` (a structure
        name or table) and ``objective`` of ``qft``; ``init`` of ``hinf-robust`` may be a
        python-control system.

    Returns
    -------
    Design
        The record; ``status`` says ``certified``, ``infeasible`` (with ``info["diagnosis"]``)
        or ``failed``.

    Raises
    ------
    SpecError
        For an unknown method or option, or an invalid option value.

    Examples
    --------
    >>> problem = load("problems/manipulator.toml")
    >>> record = design(problem.loop("joint1"), "qft", starts=1)
    >>> record.method, record.status
    ('qft', 'certified')
    """
    function = _designer(method)
    allowed = [p for p in inspect.signature(function).parameters if p != "loop"]
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise SpecError(
            f"unknown option(s) of method {method!r}",
            source=_API,
            key="options",
            expected=f"some of {allowed}",
            got=unknown,
        )
    converters = _CONVERTERS.get(method, {})
    given = {
        name: converters[name](value) if name in converters and value is not None else value
        for name, value in options.items()
    }
    return function(loop, **given)


def _designer(method: object) -> Callable[..., Design]:
    if not isinstance(method, str) or method not in bench_mod.METHODS:
        raise SpecError(
            "unknown method",
            source=_API,
            key="method",
            expected=f"one of {list(bench_mod.METHODS)}",
            got=method,
        )
    why = bench_mod.METHODS[method].unavailable()
    if why is not None:
        raise SpecError(f"method {method!r} is not available: {why}", source=_API, key="method")
    return importlib.import_module(bench_mod.METHODS[method].module).design


def _plain(key: str, kind: type, build: Callable[[Any], Any]) -> Callable[[Any], Any]:
    """A converter of option ``key``: a ``kind`` as it is, plain data through ``build``."""

    def convert(value: Any) -> Any:
        if isinstance(value, kind):
            return value
        try:
            return build(value)
        except SpecError as exc:
            raise exc.located(source=_API, key=key) from None

    return convert


def _init(value: Any) -> Any:
    return value if isinstance(value, (str, TF)) else interop.as_tf(value, key="init")


_CONVERTERS: dict[str, dict[str, Callable[[Any], Any]]] = {
    "qft": {
        "controller": _plain("controller", ControllerStructure, problem_mod.controller_structure),
        "objective": _plain("objective", Objective, Objective.parse),
    },
    "hinf-robust": {"init": _init},
}


def as_design(
    value: Design | Mapping[str, Any] | str | Path | Any, prefilter: Any = None
) -> Design:
    """A design from a :class:`Design`, a JSON record (a mapping, or the path of a design file)
    or a python-control controller (with an optional python-control ``prefilter``).

    Raises
    ------
    SpecError
        For a missing or invalid design file or record, or a system that is not SISO.
    """
    if isinstance(value, Design):
        return value
    if isinstance(value, Mapping):
        return Design.from_dict(value, source=_API)
    if isinstance(value, (str, Path)):
        return load_design(value)
    return interop.design_of(value, prefilter)


def verify(loop: Loop, design: Design | Mapping[str, Any] | Any, **options: Any) -> Certificate:
    """The independent certificate of ``design`` on ``loop`` (:func:`tuner.verify.verify`).

    ``design`` is a :class:`Design`, a JSON record or a python-control controller; ``options``
    are ``random_samples``, ``seed`` and ``points``.
    """
    return verify_mod.verify(loop, as_design(design), **options)


def certificate_from_dict(data: Mapping[str, Any]) -> Certificate:
    """A certificate from its JSON form (``Certificate.to_dict()``, or a design record's
    ``info["certificate"]``). JSON has no infinities: a number stored as null comes back as NaN.

    Raises
    ------
    SpecError
        If ``data`` is not a certificate's JSON form.

    Examples
    --------
    >>> joint1 = load("problems/manipulator.toml").loop("joint1")
    >>> found = verify(joint1, joint1.reference("paper_qft").design("joint1"), random_samples=5)
    >>> again = certificate_from_dict(found.to_dict())
    >>> again.passed, again.spec("stability").margin_db == found.spec("stability").margin_db
    (False, True)
    """

    def numbers(row: Mapping[str, Any], names: tuple[str, ...]) -> dict[str, Any]:
        return {k: math.nan if k in names and v is None else v for k, v in row.items()}

    try:
        stability = StabilityResult(**numbers(data["stability"], ("worst_real_part",)))
        specs = tuple(
            SpecResult(
                **{
                    **numbers(spec, ("margin_db", "value", "limit")),
                    "violations": tuple(spec.get("violations", ())),
                }
            )
            for spec in data["specs"]
        )
        return Certificate(
            bool(data["passed"]), stability, specs, dict(data["grid"]), dict(data["samples"])
        )
    except (KeyError, TypeError, AttributeError) as exc:
        raise SpecError(
            f"not a certificate ({type(exc).__name__}: {exc})",
            source=_API,
            expected="the JSON form of a Certificate (Certificate.to_dict())",
        ) from None


def evaluate(loop: Loop, design: Design | Mapping[str, Any] | Any, **options: Any) -> Evaluation:
    """Step-response scores of ``design`` on ``loop`` (:func:`tuner.evaluate.evaluate`).

    ``options`` are ``random``, ``seed`` and ``error`` (``auto`` or ``reference``).

    Examples
    --------
    >>> problem = load("problems/manipulator.toml")
    >>> joint1 = problem.loop("joint1")
    >>> scores = evaluate(joint1, joint1.reference("paper_qft").design("joint1"), random=5)
    >>> scores.corners.samples.point(0)
    {'K': 0.825, 'T': 0.05}

    The seed paper's Table III gives IAE = 0.0441 for this corner and design:

    >>> round(float(scores.corners.indices.iae[0]), 3)
    0.044
    """
    return evaluate_mod.evaluate(loop, as_design(design), **options)


def record(
    loop: Loop,
    design: Design | Mapping[str, Any] | Any,
    name: str | None = None,
    *,
    samples: int | None = None,
    seed: int | None = None,
) -> dict[str, Any]:
    """A benchmark record of one design, as :func:`bench` makes them (certificate, step indices,
    margins), ready for :func:`table`; ``name`` labels the design (default: its method)."""
    given = as_design(design)
    label = name or given.method
    scored = bench_mod.score(loop, given, given.method, samples, seed)
    return {"loop": loop.name, "design": label, **scored}


def bench(
    problem: Problem,
    methods: Sequence[str] | None = None,
    *,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    samples: int | None = None,
    seed: int | None = None,
    loops: Sequence[str] | None = None,
    log: Callable[[str], None] = bench_mod.silent,
) -> bench_mod.Result:
    """Every method on every loop, scored alike (:func:`tuner.bench.run`; nothing is written:
    see :func:`write_results`).

    Parameters
    ----------
    problem
        The problem.
    methods
        Method names (default: every available one, and ``reference``: the loop's references).
    options
        Per method, keyword options of its designer, e.g. ``{"qft": {"starts": 2}}``.
    samples, seed
        Random plants of the step scoring and their seed (default: each loop's).
    loops
        Loop names (default: all).
    log
        Called with a line of progress now and then (default: nothing is said).

    Returns
    -------
    tuner.bench.Result
        ``.records`` (one per loop and design, for :func:`table`), ``.designs``, ``.manifest``.

    Examples
    --------
    The seed paper's designs of joint 2, scored; neither is certified (its QFT design misses the
    upper tracking bound by 0.004 dB, its H∞ design has no prefilter and leaves the band; see the
    README's "Reproducing the paper"):

    >>> problem = load("problems/manipulator.toml")
    >>> result = bench(problem, ["reference"], samples=5, loops=["joint2"])
    >>> [(r["design"], r["certified"]) for r in result.records]
    [('paper_qft', False), ('paper_hinf', False)]
    """
    return bench_mod.run(
        problem, methods, options=options, samples=samples, seed=seed, loops=loops,
        log=log,
    )  # fmt: skip


def write_results(
    result: bench_mod.Result,
    out: str | Path,
    *,
    command: str = "tuner.api.bench",
    plots: bool = True,
    log: Callable[[str], None] = bench_mod.silent,
) -> list[Path]:
    """Write a :func:`bench` result into the folder ``out``, every file atomically: the records
    (``records.jsonl``, for :func:`table`), a manifest, tables (Markdown, LaTeX, CSV) in every
    layout, figures (unless ``plots`` is false) and a README saying what beat what and how to
    regenerate it (``command``). Returns the written files (:func:`tuner.bench.write`)."""
    return bench_mod.write(result, out, command=command, plots=plots, log=log)


def table(
    records: Sequence[Mapping[str, Any]] | str | Path,
    format: str = "markdown",
    layout: str = "summary",
) -> str:
    """Records (or the path of a JSON-lines records file, as :func:`write_results` writes) as a
    table: ``format`` markdown, latex or csv; ``layout`` summary, paper, versus or robot
    (:func:`tuner.tables.render`)."""
    if isinstance(records, (str, Path)):
        records = tables.read_records(records)
    return tables.render(records, format, layout)


def to_control(
    design: Design | Mapping[str, Any], loop: Loop, parameters: Mapping[str, float] | None = None
) -> ClosedLoops:
    """The design as python-control systems at one plant of ``loop``: ``plant``, ``controller``,
    ``prefilter``, and the closed loops ``S``, ``T``, ``KS``.

    Parameters
    ----------
    parameters
        The plant sample (default: nominal; missing names take their nominal values).

    Examples
    --------
    >>> joint1 = load("problems/manipulator.toml").loop("joint1")
    >>> loops = to_control(joint1.reference("paper_qft").design("joint1"), joint1)
    >>> import control
    >>> bool(all(p.real < 0 for p in control.poles(loops.T)))
    True
    """
    return interop.closed_loops(as_design(design), loop, parameters)
