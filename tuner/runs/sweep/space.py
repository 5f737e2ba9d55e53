"""A sweep's space file (see :mod:`tuner.runs.sweep`), read and checked up front.

Every key is read through :class:`tuner.toml.Table` (an unknown or misspelt one is an error);
every ``options.*`` value (fixed, a choice, a range's ends) is checked against the method's typed
options, and every override against the problem, each at its key of the space file: a space that
loads gives trials that run.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tuner import settings, toml
from tuner.designers import designer
from tuner.errors import SpecError
from tuner.harness.records import QUANTITIES
from tuner.runs.plans import Task, Variant, check_options, variant_problem
from tuner.spec import problem as problem_mod
from tuner.toml import Table

if TYPE_CHECKING:
    import optuna

#: Samplers a space may name (both honour optuna's constraints).
SAMPLERS = ("tpe", "nsga2")
DIRECTIONS = ("minimize", "maximize")
#: The method of a space that names none.
DEFAULT_METHOD = "qft"


@dataclass(frozen=True)
class Param:
    """One dimension of the search space: a float or int range (``log`` scale), or choices."""

    key: str
    kind: str  # "float", "int" or "categorical"
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: tuple[Any, ...] = ()

    def suggest(self, trial: optuna.Trial) -> Any:
        """The trial's value of this parameter."""
        if self.kind == "float":
            return trial.suggest_float(self.key, self.low, self.high, log=self.log)
        if self.kind == "int":
            return trial.suggest_int(self.key, int(self.low), int(self.high), log=self.log)
        return trial.suggest_categorical(self.key, list(self.choices))

    def ends(self) -> list[Any]:
        """The values that stand for the dimension in checks: every choice, or both ends of
        the range (of its kind: floats for a float range)."""
        if self.kind == "categorical":
            return list(self.choices)
        kind = float if self.kind == "float" else int
        return [kind(self.low), kind(self.high)]


@dataclass(frozen=True)
class Space:
    """A validated space file: what to design, what to minimise, over which choices."""

    name: str
    source: str
    problem_source: str
    problem_text: str
    loop: str
    method: str
    fixed: tuple[tuple[str, Any], ...]
    objectives: tuple[tuple[str, str], ...]
    params: tuple[Param, ...]
    samples: int | None
    seed: int | None
    sampler: str
    sampler_seed: int
    trials: int
    #: The space file's content as canonical JSON (comments and layout left out): what a study
    #: made from it records, so that a resume from another space is refused.
    identity: str = field(repr=False, default="")

    @property
    def directions(self) -> list[str]:
        """``minimize`` / ``maximize`` of each objective, in order."""
        return [direction for _, direction in self.objectives]

    @property
    def objective_names(self) -> list[str]:
        """The objectives' names (quantities of :data:`tuner.harness.records.QUANTITIES`)."""
        return [name for name, _ in self.objectives]

    def task(self, values: Mapping[str, Any]) -> Task:
        """The batch task of one trial: the fixed and sampled values, split into loop-table
        overrides and designer options."""
        variant = Variant.of({**dict(self.fixed), **values}.items())
        return Task(
            self.problem_source, self.problem_text, self.loop, self.method, variant, self.samples,
            self.seed,
        )  # fmt: skip

    def problem_as_written(self) -> problem_mod.Problem:
        """The problem file as written: none of the space's values (fixed or sampled) applied,
        so every spec at the file's own level."""
        task = Task(self.problem_source, self.problem_text, self.loop, self.method, Variant(),
                    self.samples, self.seed)  # fmt: skip
        return variant_problem(task)

    @property
    def problem_name(self) -> str:
        """The problem file's path, normalised (``problems/plans/../manipulator.toml`` reads
        ``problems/manipulator.toml``)."""
        return os.path.normpath(self.problem_source)


def load(path: str | Path) -> Space:
    """Read and validate a space file (TOML); every option value and override is checked.

    Raises
    ------
    SpecError
        Located in the space file (or the problem file): a missing or unknown key, a bad range,
        an unknown objective, method, sampler or option, a value the method or problem rejects.
    """
    path = Path(path)
    top = toml.load(path, "space file")
    top.expect(SPACE_KEYS)
    problem_file = Path(top.string("problem", required=True))
    problem_path = problem_file if problem_file.is_absolute() else path.parent / problem_file
    problem = problem_mod.load(problem_path)
    loop = top.string("loop", required=True)
    if loop not in problem.loops:
        raise top.error("loop", f"no loop {loop!r} in {problem_file}",
                        expected=f"one of {sorted(problem.loops)}")  # fmt: skip
    sampler, fixed = top.table("sampler"), top.table("fixed")
    space = Space(
        name=top.name("name", "sweep name", stem=path.stem),
        source=str(path),
        problem_source=str(problem_path),
        problem_text=problem_path.read_text(encoding="utf-8"),
        loop=loop,
        method=_method(top),
        fixed=tuple((key, fixed.raw(key)) for key in fixed),
        objectives=_objectives(top.table("objectives", required=True)),
        params=_params(top.table("space", required=True)),
        samples=top.integer("samples", limit="MAX_SAMPLES"),
        seed=top.integer("seed"),
        sampler=sampler.choice("kind", SAMPLERS, "tpe"),
        sampler_seed=sampler.integer("seed", settings.SWEEP_SEED),
        trials=top.integer("trials", settings.SWEEP_TRIALS, minimum=1),
        identity=json.dumps(dict(top.data), sort_keys=True),
    )
    top.string("description")
    for table in (top, sampler):
        table.finish()
    check(space, top)
    return space


#: The keys of a space file.
SPACE_KEYS = ("name", "description", "problem", "loop", "method", "fixed", "objectives", "space",
              "samples", "seed", "sampler", "trials")  # fmt: skip


def _method(top: Table) -> str:
    """The space's design method: a designer of the registry that can run here."""
    method = top.string("method", default=DEFAULT_METHOD)
    try:
        designer(method, key="method")
    except SpecError as exc:
        raise top.error("method", exc.detail, exc.expected, exc.got) from None
    return method


def _params(table: Table) -> tuple[Param, ...]:
    """The dimensions of the search space (at least one)."""
    if not table.keys():
        raise SpecError("a sweep needs a search space", source=table.source, key=table.path,
                        expected="a table of dimensions")  # fmt: skip
    return tuple(_param(table, key) for key in table)


def _objectives(table: Table) -> tuple[tuple[str, str], ...]:
    """Objective name -> direction: each a quantity of the benchmark record."""
    if not table.keys():
        raise SpecError("a sweep needs objectives", source=table.source, key=table.path,
                        expected="a table quantity -> minimize|maximize")  # fmt: skip
    for name in table:
        if name not in QUANTITIES:
            raise table.error(name, "unknown objective", expected=f"one of {sorted(QUANTITIES)}")
    return tuple((name, table.choice(name, DIRECTIONS)) for name in table)


def _param(space: Table, key: str) -> Param:
    """One dimension ``[space."KEY"]``: ``float = [low, high]``, ``int = [low, high]`` (either
    with ``log``) or ``choices = [...]``."""
    dimension = space.table(key)
    kinds = [kind for kind in ("float", "int", "choices") if dimension.has(kind)]
    if len(kinds) != 1:
        raise space.error(
            key, "a dimension is one of float = [low, high], int = [low, high] or "
            "choices = [...] (and log)", got=dict(dimension.data),
        )  # fmt: skip
    kind = kinds[0]
    if kind == "choices":
        choices = dimension.raw("choices")
        scalars = isinstance(choices, list) and choices and all(
            isinstance(c, (str, int, float, bool)) for c in choices
        )  # fmt: skip
        if not scalars:
            raise dimension.error(
                "choices",
                "wrong choices",
                expected="a non-empty list of strings or numbers",
                got=choices,
            )
        dimension.finish()
        return Param(key, "categorical", choices=tuple(choices))
    bounds = dimension.raw(kind)
    low, high = dimension.numbers(kind, count=2, required=True)
    if not low < high or (kind == "int" and not all(isinstance(b, int) for b in bounds)):
        raise dimension.error(kind, "wrong range", expected=f"[low, high], low < high ({kind}s)",
                              got=bounds)  # fmt: skip
    log = dimension.boolean("log")
    if log and low <= 0:
        raise dimension.error("log", "wrong log scale", expected="true with low > 0, or false",
                              got=log)  # fmt: skip
    dimension.finish()
    return Param(key, kind, *(bounds if kind == "int" else (low, high)), log=log)


def check(space: Space, top: Table) -> None:
    """Check that every trial of ``space`` can run: the problem and the method's options of the
    fixed values with each dimension's values in turn (every choice, both ends of a range; the
    other dimensions at their first), an error located at the key that gave the value.

    Raises
    ------
    SpecError
        For a value the method's options or the problem reject.
    """
    fixed, dimensions = top.table("fixed"), top.table("space")
    origins = {**dict.fromkeys(fixed, fixed), **{p.key: dimensions for p in space.params}}
    first = {p.key: p.ends()[0] for p in space.params}
    for point in ({**first, p.key: v} for p in space.params for v in p.ends()):
        task = space.task(point)
        variant_problem(task)
        check_options(space.method, task.variant, origins)
