"""Batched polynomial arithmetic on coefficient arrays.

A batch of polynomials is a 2-D float array of shape ``(N, d + 1)``: one row per plant sample,
coefficients in descending powers of s (numpy's ``polyval`` order). A leading dimension of 1
broadcasts against any N, so constants and controllers mix freely with plant batches.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tuner import settings

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


def as_batch(coeffs: ArrayLike) -> FloatArray:
    """Return ``coeffs`` as a float batch of shape ``(N, d + 1)`` (a 1-D input becomes one row)."""
    arr = np.asarray(coeffs, dtype=float)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr[None, :]
    return arr


def pad_to(a: FloatArray, width: int) -> FloatArray:
    """Prepend zero columns so that ``a`` has ``width`` coefficients."""
    a = as_batch(a)
    extra = width - a.shape[1]
    if extra <= 0:
        return a
    return np.concatenate([np.zeros((a.shape[0], extra)), a], axis=1)


def add(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Sum of two batches (broadcast over N, aligned at the constant term)."""
    a, b = as_batch(a), as_batch(b)
    width = max(a.shape[1], b.shape[1])
    return pad_to(a, width) + pad_to(b, width)


def mul(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Product of two batches: a row-wise convolution, looping over the shorter factor."""
    a, b = as_batch(a), as_batch(b)
    if a.shape[1] < b.shape[1]:
        a, b = b, a
    rows = np.broadcast_shapes(a.shape[:1], b.shape[:1])[0]  # a batch of none times one: none
    out = np.zeros((rows, a.shape[1] + b.shape[1] - 1))
    for j in range(b.shape[1]):
        out[:, j : j + a.shape[1]] += a * b[:, j : j + 1]
    return out


def power(a: ArrayLike, n: int) -> FloatArray:
    """``a`` to a non-negative integer power, by repeated squaring."""
    result = as_batch(1.0)
    base = as_batch(a)
    while n > 0:
        if n & 1:
            result = mul(result, base)
        base = mul(base, base)
        n >>= 1
    return result


def trim(a: ArrayLike, rtol: float = 0.0) -> FloatArray:
    """Drop leading columns that are zero in every row; keep at least one column.

    By default only exact zeros go: a small leading coefficient can be genuine (the Padé
    polynomials of a short dead time span many decades), so a relative ``rtol`` is opt-in.
    """
    a = as_batch(a)
    scale = np.max(np.abs(a), axis=1, keepdims=True)
    negligible = np.abs(a) <= rtol * np.where(scale > 0, scale, 1.0)
    keep_from = 0
    while keep_from < a.shape[1] - 1 and np.all(negligible[:, keep_from]):
        keep_from += 1
    return a[:, keep_from:]


def degree(a: ArrayLike) -> int:
    """Degree of a trimmed batch (the same for every row)."""
    return trim(a).shape[1] - 1


def polyval(a: ArrayLike, x: ArrayLike) -> ComplexArray:
    """Evaluate every row of ``a`` at points ``x`` by Horner's rule.

    ``x`` of shape ``(W,)`` is shared by all rows; ``(N, W)`` gives each row its own points.
    Returns shape ``(N, W)``.
    """
    a = as_batch(a)
    x = np.asarray(x)
    x2 = x[None, :] if x.ndim == 1 else x
    # In place: the same operations in the same order as ``out = out * x + a_k`` (the same
    # bits), without a new (N, W) array per degree; on the margins' and the certificate's grids
    # (hundreds of plants x thousands of frequencies) the allocations were most of the time.
    out = np.empty((a.shape[0], x2.shape[1]), dtype=complex)
    out[...] = a[:, :1]
    for k in range(1, a.shape[1]):
        out *= x2
        out += a[:, k : k + 1]
    return out


def roots(a: ArrayLike) -> ComplexArray:
    """Roots of every row (leading coefficient nonzero), via batched companion eigenvalues.

    Returns shape ``(N, d)``; a degree-0 batch returns shape ``(N, 0)``. A row whose roots lie
    beyond floating point (its monic coefficients overflow: a leading coefficient tiny beside the
    others, say 1e-308 beside 1) has NaN roots: no eigenvalue solver takes infinities.
    """
    a = as_batch(a)
    n = a.shape[1] - 1
    if n == 0:
        return np.zeros((a.shape[0], 0), dtype=complex)
    with np.errstate(all="ignore"):
        monic = a[:, 1:] / a[:, :1]
    finite = np.all(np.isfinite(monic), axis=1)
    companion = np.zeros((a.shape[0], n, n))
    companion[:, 0, :] = np.where(finite[:, None], -monic, 0.0)
    if n > 1:
        companion[:, np.arange(1, n), np.arange(n - 1)] = 1.0
    found = np.linalg.eigvals(companion).astype(complex)
    found[~finite] = np.nan
    return found


def pade(delay: ArrayLike, order: int = settings.PADE_ORDER) -> tuple[FloatArray, FloatArray]:
    """Diagonal Padé approximant of ``exp(-delay*s)`` for each delay of a batch.

    Returns numerator and denominator batches of degree ``order`` (a zero delay gives 1/1 padded).
    Coefficients: ``c_k = (2n-k)! n! / ((2n)! k! (n-k)!)``, numerator ``sum c_k (-tau s)^k``.
    """
    tau = np.atleast_1d(np.asarray(delay, dtype=float))
    k = np.arange(order + 1)
    c = np.ones(order + 1)
    for i in range(1, order + 1):
        c[i] = c[i - 1] * (order - i + 1) / ((2 * order - i + 1) * i)
    powers = tau[:, None] ** k[None, :]
    den = (c * powers)[:, ::-1]
    num = (c * (-1.0) ** k * powers)[:, ::-1]
    return num, den


def hurwitz(a: ArrayLike, rtol: float = settings.COEFF_ZERO_RTOL) -> np.ndarray:
    """Whether every root of each row lies in the open left half plane (Routh–Hurwitz).

    Decides from the coefficients, without computing roots, so a stable root very close to the
    origin (say at -1e-10, from a nearly cancelled integrator) is judged exactly where eigenvalues
    would be lost in rounding. A zero (or relatively negligible) pivot counts as not stable: the
    polynomial then has roots on, or numerically at, the imaginary axis. Returns shape ``(N,)``.
    """
    a = as_batch(a)
    a = a / a[:, :1]
    n = a.shape[1] - 1
    stable = np.all(a > 0.0, axis=1)
    width = n // 2 + 1
    upper = pad_to(a[:, 0::2][:, ::-1], width)[:, ::-1]
    lower = pad_to(a[:, 1::2][:, ::-1], width)[:, ::-1]
    # The magnitude of the terms each entry was computed from: a pivot below rtol times it is
    # cancellation noise. Entries of one row carry different powers of s, so comparing a pivot with
    # its row's largest entry would depend on the frequency scale (and fail e.g. Padé denominators).
    upper_size, lower_size = np.abs(upper), np.abs(lower)
    with np.errstate(all="ignore"):
        for _ in range(n):
            pivot = lower[:, 0]
            stable &= pivot > rtol * lower_size[:, 0]
            ratio = upper[:, :1] / pivot[:, None]
            nxt, nxt_size = np.zeros_like(upper), np.zeros_like(upper)
            nxt[:, :-1] = upper[:, 1:] - ratio * lower[:, 1:]
            nxt_size[:, :-1] = upper_size[:, 1:] + np.abs(ratio) * lower_size[:, 1:]
            upper, lower = lower, nxt
            upper_size, lower_size = lower_size, nxt_size
    return stable & np.all(np.isfinite(upper), axis=1)
