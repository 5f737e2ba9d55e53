"""Linear matrix inequalities as Clarabel problems, without a modelling layer in between.

Every SDP of the H∞ designer has the same shape: a linear cost over one variable vector x and
LMIs ``G(x) + G(x)^T <= 0`` (or ``>= 0``) with G affine in x (one-sided, so that products such
as ``A R`` need no symmetrising), sometimes a second-order cone. They are passed to Clarabel
directly: each LMI becomes a ``PSDTriangleConeT`` block of the constraint ``A x + s = b``, in
Clarabel's layout (upper triangle, column by column, off-diagonal entries scaled by sqrt(2)).
Building the data costs a few Kronecker products; a modelling layer (cvxpy) spent more time
compiling these small problems than Clarabel spent solving them.

Clarabel's statuses are mapped to the few that the designer acts on (:data:`STATUSES`); a point
is returned whenever the solver has one, since every controller built from it is judged by an
independent closed-loop check anyway.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp

from tuner.designers.base import Stopwatch


class Affine:
    """``G(x) = mat(F x + f)`` (column-major, ``m x m``) of a variable vector x; the LMI it
    stands for is ``G + G^T``."""

    def __init__(self, m: int, size: int) -> None:
        self.m, self.size = m, size
        self.F = np.zeros((m * m, size))
        self.f = np.zeros(m * m)

    def add_product(self, left: np.ndarray, right: np.ndarray, columns: slice, basis) -> None:
        """``G += left V right^T`` for the matrix variable ``vec(V) = basis x[columns]``."""
        self.F[:, columns] += np.kron(right, left) @ basis

    def add_scalar(self, M: np.ndarray, column: int) -> None:
        """``G += x[column] M``."""
        self.F[:, column] += M.reshape(-1, order="F")

    def add_constant(self, M: np.ndarray) -> None:
        """``G += M``."""
        self.f += M.reshape(-1, order="F")


#: An LMI: the affine map and its sign (-1: ``G + G^T <= 0``, +1: ``G + G^T >= 0``).
Constraint = tuple[Affine, int]

#: Clarabel's statuses as the designer reads them: ``solved`` and ``inaccurate`` (Clarabel's
#: reduced tolerances) carry a point; so may ``stalled`` (no progress, or the iteration limit);
#: ``infeasible`` and ``unbounded`` are certificates; ``error`` is a breakdown.
STATUSES = {
    "Solved": "solved",
    "AlmostSolved": "inaccurate",
    "InsufficientProgress": "stalled",
    "MaxIterations": "stalled",
    "MaxTime": "stalled",
    "PrimalInfeasible": "infeasible",
    "AlmostPrimalInfeasible": "infeasible",
    "DualInfeasible": "unbounded",
    "AlmostDualInfeasible": "unbounded",
}

#: The statuses whose point is worth using.
USABLE = ("solved", "inaccurate", "stalled")


@dataclass(frozen=True)
class Result:
    """A solve: the mapped status, the point (None when there is none) and the iterations."""

    status: str
    x: np.ndarray | None
    iterations: int = 0


@cache
def _triangle(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row indices into ``vec(G)`` of Clarabel's triangle (upper, by columns) and each entry's
    weight: ``(i + m j, j + m i, 1 or sqrt(2))``."""
    cols, rows = np.nonzero(np.tril(np.ones((m, m), dtype=bool)))  # (j, i) pairs, i <= j
    weight = np.where(rows == cols, 1.0, math.sqrt(2.0))
    return rows + m * cols, cols + m * rows, weight


def _cone_rows(lmi: Affine, sign: int) -> tuple[np.ndarray, np.ndarray]:
    """``(A, b)`` with ``b - A x = svec(sign (G + G^T))`` (a point of the PSD cone)."""
    upper, lower, weight = _triangle(lmi.m)
    F = (lmi.F[upper] + lmi.F[lower]) * weight[:, None]
    f = (lmi.f[upper] + lmi.f[lower]) * weight
    return -sign * F, sign * f


def solve(
    size: int,
    constraints: list[Constraint],
    cost: np.ndarray,
    norm_bound: slice | None = None,
    *,
    watch: Stopwatch | None = None,
    clarabel_settings: Mapping[str, Any] | None = None,
) -> Result:
    """Minimise ``cost @ x`` over x (``size`` entries) subject to the LMIs and, with
    ``norm_bound``, ``||x[norm_bound]||_2 <= x[-1]``.

    ``clarabel_settings`` are set on Clarabel's defaults (the designer's are
    :attr:`~tuner.designers.hinf.options.LMIOptions.clarabel`; None keeps Clarabel's own); its
    setup and solve are timed in ``watch``'s stage ``clarabel`` (inside the caller's own
    stages). Non-finite data is a breakdown (``error``), not an exception.
    """
    rows, rhs, cones = [], [], []
    for lmi, sign in constraints:
        A, b = _cone_rows(lmi, sign)
        rows.append(A)
        rhs.append(b)
        cones.append(clarabel.PSDTriangleConeT(lmi.m))
    if norm_bound is not None:  # s = (x[-1], x[norm_bound]) in the second-order cone
        entries = np.arange(size)[norm_bound]
        A = np.zeros((entries.size + 1, size))
        A[0, -1] = -1.0
        A[1 + np.arange(entries.size), entries] = -1.0
        rows.append(A)
        rhs.append(np.zeros(entries.size + 1))
        cones.append(clarabel.SecondOrderConeT(entries.size + 1))
    A, b = np.vstack(rows), np.concatenate(rhs)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b)) and np.all(np.isfinite(cost))):
        return Result("error", None)
    options = clarabel.DefaultSettings()
    options.verbose = False
    for key, value in (clarabel_settings or {}).items():
        setattr(options, key, value)
    with watch.stage("clarabel") if watch is not None else contextlib.nullcontext():
        solver = clarabel.DefaultSolver(
            sp.csc_matrix((size, size)), np.asarray(cost, dtype=float), sp.csc_matrix(A), b,
            cones, options,
        )  # fmt: skip
        solution = solver.solve()
    status = STATUSES.get(str(solution.status), "error")
    x = np.asarray(solution.x, dtype=float)
    if status not in USABLE or x.size != size or not np.all(np.isfinite(x)):
        return Result(status if status != "stalled" else "error", None, solution.iterations)
    return Result(status, x, solution.iterations)
