"""Argument checks of the step-response engine: shapes, finiteness, ranges (SpecError)."""

from __future__ import annotations

import math
import operator

import numpy as np

from tuner.errors import SpecError


def coefficients(value: object, name: str) -> np.ndarray:
    """A 2-D array of finite real coefficients, or SpecError."""
    try:
        array = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise SpecError(f"{name} is not an array", expected="a 2-D real array", got=value) from exc
    if array.dtype.kind not in "iuf":
        raise SpecError(
            f"{name} must hold real numbers", expected="a real dtype", got=str(array.dtype)
        )
    if array.ndim != 2:
        raise SpecError(
            f"{name} must be 2-D, one polynomial per row",
            expected="shape (N, degree+1)",
            got=array.shape,
        )
    array = array.astype(float)
    if not np.isfinite(array).all():
        raise SpecError(f"{name} has non-finite coefficients", expected="finite numbers")
    return array


def denominator(value: object) -> np.ndarray:
    den = coefficients(value, "den")
    if den.shape[1] < 2:
        raise SpecError(
            "den must have degree n >= 1", expected="shape (N, n+1) with n >= 1", got=den.shape
        )
    bad = np.nonzero(den[:, 0] == 0)[0]
    if bad.size:
        raise SpecError(
            f"den has a zero leading coefficient in rows {bad[:10].tolist()}",
            expected="den[:, 0] != 0 (every row of the same degree n)",
        )
    return den


def numerator(
    value: object, name: str, rows: int, width: int, *, proper: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Numerator padded or trimmed to the denominator's width, and which rows are proper.

    Leading columns beyond the denominator's degree are allowed where they are zero; with
    ``proper`` a nonzero one is an error (the step response would contain impulses).
    """
    num = coefficients(value, name)
    if num.shape[0] != rows or num.shape[1] < 1:
        raise SpecError(
            f"{name} must have one row per denominator row",
            expected=f"shape ({rows}, m+1)",
            got=num.shape,
        )
    excess = max(0, num.shape[1] - width)
    row_proper = ~(num[:, :excess] != 0).any(axis=1)
    if proper and not row_proper.all():
        raise SpecError(
            f"{name} must be proper (degree at most that of den)",
            expected=f"at most {width} coefficients, or zero leading extras",
            got=num.shape,
        )
    num = num[:, excess:]
    padded = np.zeros((rows, width))
    padded[:, width - num.shape[1] :] = num
    return padded, row_proper


def times(value: object) -> np.ndarray:
    try:
        t = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise SpecError("t is not an array of times", expected="1-D real array", got=value) from exc
    if t.dtype.kind not in "iuf" or t.ndim != 1:
        raise SpecError(
            "t must be a 1-D array of real times", expected="shape (T,), real", got=t.shape
        )
    t = t.astype(float)
    if not np.isfinite(t).all() or (t < 0).any() or (np.diff(t) < 0).any():
        raise SpecError("t must be finite, >= 0 and sorted", expected="sorted times >= 0")
    return t


def positive_float(value: object, name: str) -> float:
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise SpecError(
            f"{name} is not a number", expected="a finite number > 0", got=value
        ) from exc
    if not (math.isfinite(number) and number > 0):
        raise SpecError(f"{name} out of range", expected="a finite number > 0", got=value)
    return number


def integer_at_least(value: object, name: str, low: int) -> int:
    try:
        number = operator.index(value)  # type: ignore[arg-type]
    except TypeError as exc:
        raise SpecError(
            f"{name} is not an integer", expected=f"an integer >= {low}", got=value
        ) from exc
    if isinstance(value, bool) or number < low:
        raise SpecError(f"{name} out of range", expected=f"an integer >= {low}", got=value)
    return number
