"""Uncertain plant families: an expression over a box of parameters, and ways to sample the box."""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from tuner import settings
from tuner.errors import SpecError
from tuner.lti.tf import Rational
from tuner.spec.expr import Expression


@dataclass(frozen=True)
class Parameter:
    """A plant parameter: an interval ``[low, high]``, or a fixed value when ``low == high``."""

    name: str
    low: float
    high: float

    @property
    def fixed(self) -> bool:
        """Whether the parameter has a single value."""
        return self.low == self.high


@dataclass(frozen=True, eq=False)
class Samples:
    """Parameter points, one row each: ``values[i, j]`` is parameter ``names[j]`` of sample i."""

    names: tuple[str, ...]
    values: np.ndarray

    def __post_init__(self) -> None:
        values = np.array(self.values, dtype=float)
        # reshape(-1, 0) is ambiguous: without parameters, keep the row count as given.
        rows = -1 if self.names else len(values)
        values = values.reshape(rows, len(self.names))
        values.setflags(write=False)
        object.__setattr__(self, "values", values)

    def __len__(self) -> int:
        return self.values.shape[0]

    def as_mapping(self) -> dict[str, np.ndarray]:
        """Parameter name -> column of values, shape ``(N,)``."""
        return {name: self.values[:, j] for j, name in enumerate(self.names)}

    def point(self, i: int) -> dict[str, float]:
        """The parameters of sample ``i``."""
        return {name: float(v) for name, v in zip(self.names, self.values[i], strict=True)}

    def take(self, index: ArrayLike) -> Samples:
        """The samples at ``index`` (an index array or slice)."""
        return Samples(self.names, self.values[index])

    def concat(self, *others: Samples) -> Samples:
        """These samples followed by ``others`` (same parameter names)."""
        for other in others:
            if other.names != self.names:
                raise SpecError(
                    f"cannot join samples over {other.names} to samples over {self.names}"
                )
        return Samples(self.names, np.vstack([self.values, *(o.values for o in others)]))

    def unique(self) -> Samples:
        """The distinct samples, in order of first appearance."""
        _, first = np.unique(self.values, axis=0, return_index=True)
        return self.take(np.sort(first))


@runtime_checkable
class Family(Protocol):
    """What a plant family must offer: an :class:`~tuner.spec.expr.Expression` does, and so does
    a Python callable of the parameters wrapped by :func:`tuner.spec.interop.callable_family`."""

    text: str
    parameters: frozenset[str]
    has_s: bool
    has_delay: bool

    def evaluate(self, values: Mapping[str, ArrayLike] | None = None) -> Rational:
        """Coefficient batches at parameter values (name -> scalar or array of shape ``(N,)``)."""
        ...


@dataclass(frozen=True)
class UncertainPlant:
    """A SISO plant family ``P(s, p)`` with ``p`` in a box.

    Attributes
    ----------
    expression
        The plant as an expression in s and the parameters (or another :class:`Family`).
    parameters
        The box, one :class:`Parameter` per name the expression uses.
    nominal
        The nominal point, one value per parameter.
    """

    expression: Expression | Family
    parameters: tuple[Parameter, ...]
    nominal: tuple[tuple[str, float], ...]

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names, in declaration order."""
        return tuple(p.name for p in self.parameters)

    @property
    def uncertain(self) -> tuple[Parameter, ...]:
        """The parameters that vary (``low < high``)."""
        return tuple(p for p in self.parameters if not p.fixed)

    def _lows_highs(self) -> tuple[np.ndarray, np.ndarray]:
        lows = np.array([p.low for p in self.parameters], dtype=float)
        highs = np.array([p.high for p in self.parameters], dtype=float)
        return lows, highs

    def from_unit(self, unit: np.ndarray) -> Samples:
        """Map points of the unit cube over the uncertain axes (rows) into the box."""
        lows, highs = self._lows_highs()
        values = np.tile(lows, (unit.shape[0], 1))
        axes = [j for j, p in enumerate(self.parameters) if not p.fixed]
        values[:, axes] = lows[axes] + unit * (highs[axes] - lows[axes])
        return Samples(self.names, values)

    def unit_of(self, samples: Samples) -> np.ndarray:
        """The samples as points of the unit cube over the uncertain axes (rows)."""
        lows, highs = self._lows_highs()
        axes = [j for j, p in enumerate(self.parameters) if not p.fixed]
        return (samples.values[:, axes] - lows[axes]) / (highs[axes] - lows[axes])

    def nominal_sample(self) -> Samples:
        """The nominal point as a one-row sample set."""
        values = dict(self.nominal)
        return Samples(self.names, [[values[n] for n in self.names]])

    def corners(self) -> Samples:
        """The ``2^k`` corners of the box (k uncertain parameters)."""
        k = len(self.uncertain)
        unit = np.array(list(itertools.product((0.0, 1.0), repeat=k))).reshape(2**k, k)
        return self.from_unit(unit)

    def axes(self) -> Samples:
        """The ``2k`` points with one uncertain parameter at a bound and the others at their
        nominal values (each parameter's reach alone: a template that grows linearly in k)."""
        unit = np.tile(_nominal_unit(self), (2 * len(self.uncertain), 1))
        for j in range(len(self.uncertain)):
            unit[2 * j, j], unit[2 * j + 1, j] = 0.0, 1.0
        return self.from_unit(unit)

    def grid(self, points: int = settings.GRID_POINTS) -> Samples:
        """A full grid with ``points`` values per uncertain axis (edges included), or fewer
        (never fewer than 2) where ``points^k`` would exceed ``settings.MAX_GRID_ROWS``."""
        _check_count("points", points, 1)
        k = len(self.uncertain)
        while points > 2 and points**k > settings.MAX_GRID_ROWS:
            points -= 1
        axis = np.linspace(0.0, 1.0, points) if points > 1 else np.array([0.5])
        unit = np.array(list(itertools.product(axis, repeat=k))).reshape(axis.size**k, k)
        return self.from_unit(unit)

    def edges(self, points: int = settings.EDGE_POINTS) -> Samples:
        """``points`` values along every edge of the box, corners included, without repeats."""
        _check_count("points", points, 2)
        k = len(self.uncertain)
        if k == 0:
            return self.from_unit(np.zeros((1, 0)))
        along = np.linspace(0.0, 1.0, points)
        blocks = []
        for axis in range(k):
            for corner in itertools.product((0.0, 1.0), repeat=k - 1):
                block = np.empty((points, k))
                block[:, axis] = along
                block[:, [j for j in range(k) if j != axis]] = corner
                blocks.append(block)
        return self.from_unit(np.vstack(blocks)).unique()

    def random(self, count: int, seed: int) -> Samples:
        """``count`` uniform draws from the box, reproducible from ``seed``."""
        _check_count("count", count, 0)
        rng = np.random.default_rng(seed)
        return self.from_unit(rng.random((count, len(self.uncertain))))

    def latin_hypercube(self, count: int, seed: int) -> Samples:
        """``count`` Latin-hypercube draws from the box, reproducible from ``seed``."""
        _check_count("count", count, 0)
        k = len(self.uncertain)
        if k == 0 or count == 0:
            return self.from_unit(np.full((count, k), 0.5))
        # Imported here, not at the top: scipy.stats costs about 1 s of start-up, and every
        # command (`tuner --help`, `tuner check`) imports this module.
        from scipy.stats import qmc

        return self.from_unit(qmc.LatinHypercube(d=k, seed=seed).random(count))

    def points(self, rows: Sequence[Mapping[str, float]]) -> Samples:
        """User-given points (each a full or partial mapping; missing names take nominal values)."""
        nominal = dict(self.nominal)
        values = []
        for row in rows:
            unknown = set(row) - set(self.names)
            if unknown:
                raise SpecError(
                    f"unknown parameter(s) {sorted(unknown)}", expected=f"one of {list(self.names)}"
                )
            values.append([float(row.get(n, nominal[n])) for n in self.names])
        return Samples(self.names, np.array(values).reshape(len(values), len(self.names)))

    def capped(self, random: int, seed: int, corners: int) -> Samples:
        """Nominal, axis points, the corners (all if at most ``corners``, else that many distinct
        ones drawn from ``seed``) and ``random`` uniform draws: a set linear in the parameters
        for a box too large to enumerate."""
        k = len(self.uncertain)
        if 2**k <= corners:
            vertices = self.corners()
        else:
            rng = np.random.default_rng(seed)
            vertices = self.from_unit(rng.integers(0, 2, size=(corners, k)).astype(float))
        return (
            self.nominal_sample()
            .concat(self.axes(), vertices.unique(), self.random(random, seed))
            .unique()
        )

    def dense(self, random: int, seed: int, edge_points: int = settings.EDGE_POINTS) -> Samples:
        """Nominal, corners, edges and ``random`` uniform draws: the verification set."""
        return (
            self.nominal_sample()
            .concat(self.corners(), self.edges(edge_points), self.random(random, seed))
            .unique()
        )

    def evaluate(self, samples: Samples) -> Rational:
        """Plant coefficients at every sample (rows in sample order)."""
        return self.expression.evaluate(samples.as_mapping())

    def contains(self, samples: Samples) -> np.ndarray:
        """Boolean per sample: inside the box (bounds included)."""
        lows, highs = self._lows_highs()
        return np.all((samples.values >= lows) & (samples.values <= highs), axis=1)


def _check_count(name: str, value: int, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise SpecError(f"`{name} >= {minimum}` must hold", expected="an integer", got=value)


def check_family(plant: UncertainPlant, *, source: str | None, key: str | None) -> None:
    """Reject plant families that no designer can use.

    The checks run at the points of :func:`checkpoints` (where a degree drop or a sign change of
    a coefficient would show): the plant must depend on s, be proper, keep its degree over the
    box, stay within ``settings.MAX_ORDER``, and have a non-negative dead time that is either
    zero or positive everywhere.
    """

    def fail(reason: str, got: object = None) -> SpecError:
        return SpecError(reason, source=source, key=key, got=got)

    if not plant.expression.has_s:
        raise fail("the plant is not a function of s", got=plant.expression.text)
    try:
        checkpoints = checkpoints_of(plant)
        value = plant.evaluate(checkpoints)
    except SpecError as exc:
        raise exc.located(source=source, key=key) from None
    num, den = value.num, value.den
    order = max(num.shape[1], den.shape[1]) - 1
    if order > settings.MAX_ORDER:
        raise fail(f"plant order {order}; at most {settings.MAX_ORDER} (settings.MAX_ORDER)")
    if num.shape[1] > den.shape[1]:
        raise fail(
            f"the plant is improper (numerator degree {num.shape[1] - 1} > denominator degree "
            f"{den.shape[1] - 1})",
            got=plant.expression.text,
        )
    # The leading coefficient must keep its sign and not vanish beside its own size elsewhere in
    # the box. (Not beside the other coefficients: those of a high-order denominator with poles
    # from 0.01 to 100 rad/s span 1e12 and more at one fixed plant.) Judged beside itself, the
    # check is blind to the time unit: s -> alpha s scales the coefficient by alpha^n at every
    # point alike, so a stiff plant (K/(s (0.05 s + 1) (0.001 s + 1)^4), coefficients from 5e-14
    # to 1) loads in seconds as in milliseconds (tests/spec/test_plant.py, "stiff plants").
    leading = den[:, 0]
    lead = (np.abs(leading) <= settings.COEFF_ZERO_RTOL * np.abs(leading).max()) | (
        np.sign(leading) != np.sign(leading[0])
    )
    if np.any(lead):
        bad = checkpoints.point(int(np.argmax(lead)))
        raise fail("the denominator's degree drops inside the parameter box", got=bad)
    if np.all(np.abs(num) == 0.0):
        raise fail("the plant is identically zero", got=plant.expression.text)
    delay = np.broadcast_to(value.delay, (len(checkpoints),))
    if np.any(delay < 0):
        raise fail(
            "negative dead time inside the parameter box",
            got=checkpoints.point(int(np.argmin(delay))),
        )
    if np.any(delay > 0) and np.any(delay == 0):
        raise fail(
            "the dead time is zero at some corners and positive at others; keep it positive "
            "over the whole box (or fix it at 0)",
            got=checkpoints.point(int(np.argmin(delay))),
        )


def checkpoints_of(plant: UncertainPlant) -> Samples:
    """Where :func:`check_family` looks: the nominal point and every corner for up to
    ``settings.LOAD_CORNER_PARAMETERS`` uncertain parameters; for more (2^k corners would be
    unbounded work), the nominal point, the 2k ends of the axes through it, the corners a greedy
    descent visits towards the least leading denominator coefficient (relative to its sign at
    the nominal point), and ``settings.LOAD_CHECK_SAMPLES`` Latin-hypercube draws: at most
    3k + 2 + LOAD_CHECK_SAMPLES points, after k^2 + 2k plants evaluated by the descent."""
    k = len(plant.uncertain)
    if k <= settings.LOAD_CORNER_PARAMETERS:
        return plant.nominal_sample().concat(plant.corners())
    centre = _nominal_unit(plant)
    ends = np.repeat(centre[None, :], 2 * k, axis=0)
    ends[np.arange(2 * k), np.repeat(np.arange(k), 2)] = np.tile([0.0, 1.0], k)
    draws = plant.latin_hypercube(settings.LOAD_CHECK_SAMPLES, settings.LOAD_CHECK_SEED)
    return plant.nominal_sample().concat(
        plant.from_unit(ends), _descent(plant, np.round(centre)), draws
    )


def _nominal_unit(plant: UncertainPlant) -> np.ndarray:
    """The nominal point in the unit cube of the uncertain axes."""
    nominal = dict(plant.nominal)
    return np.array([(nominal[p.name] - p.low) / (p.high - p.low) for p in plant.uncertain])


def _descent(plant: UncertainPlant, corner: np.ndarray) -> Samples:
    """The corners visited from ``corner`` by flipping, while one lowers it, the one parameter
    that lowers most the leading denominator coefficient (times its sign at the nominal point):
    at most k steps of k + 2 plants each. Where the coefficient is multilinear in the parameters
    (products of them, the usual case), its least value over the box is at a corner."""
    k = corner.size
    visited = [corner]
    for _ in range(k):
        flips = np.repeat(corner[None, :], k, axis=0)
        flips[np.arange(k), np.arange(k)] = 1.0 - corner
        batch = plant.nominal_sample().concat(plant.from_unit(np.vstack([corner, flips])))
        # A denominator free of the parameters comes back as one row for the whole batch.
        lead = np.broadcast_to(plant.evaluate(batch).den[:, 0], (len(batch),))
        score = np.sign(lead[0]) * lead[1:]
        best = int(np.argmin(score[1:]))
        if not score[1 + best] < score[0]:
            break
        corner = flips[best]
        visited.append(corner)
    return plant.from_unit(np.array(visited))
