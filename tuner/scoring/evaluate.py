"""Exact unit-step scoring of many closed loops at once.

Every loop is given by three transfer functions over one shared denominator: the error
``E = num_error/den``, the output ``Y = num_output/den`` and the control effort
``U = num_effort/den``. The input is a unit step at ``t = 0``. The engine samples e, y and u on a
uniform grid *exactly* (matrix exponentials of a state-space realisation, no integrator with a step
error) and returns ISE, IAE, ITAE, overshoot, settling time, peak effort and final value.

Method, per loop (all loops of a chunk are processed together as stacked arrays):

1. Frequency scaling ``s = w0 s'`` with ``w0`` the geometric mean root magnitude, so the companion
   matrix has entries of order one whatever the bandwidth; time runs as ``t' = w0 t``.
2. Controllable canonical (companion) realisation of the scaled loop, with the constant step input
   carried as a state ``r`` (``r' = 0``, ``r(0) = 1``), so every response is a free response of
   ``x~ = [x, r]`` from ``x~(0) = [0, ..., 0, 1]``.
3. Augmented state ``[x~, I1, I2]`` with ``I1 = int e`` and ``I2 = int I1``, and the Van Loan block
   exponential, which give over one grid step, exactly: the transition matrix, the integral of e,
   its first moment and the Gramian whose quadratic form is the integral of e^2.
4. The Van Loan exponential is evaluated on a step halved until its norm is small (a short Taylor
   series is then exact to rounding) and doubled back, so neither the series nor the growing
   ``exp(-A^T t)`` block of Van Loan's matrix loses accuracy on stiff loops; the ISE over the
   horizon follows by binary accumulation of the Gramian over the grid steps.
5. All grid samples come from block propagation: rows ``c Phi^j`` for ``j < B`` times block-start
   states ``Phi^(mB) x~0``, one batched matrix product, no Python loop over the time steps. The
   sampled rows are e, y, u and, from the I1/I2 rows of the one-step transition matrix, the
   integral of e over the step that starts at each sample and its moment about the step's start.
   These per-step increments equal the differences of the running ``I1`` and ``t I1 - I2``
   exactly, without the cancellation of large running values late in the horizon.
6. IAE and ITAE sum the per-step increments in absolute value, splitting a step where e changes
   sign at the linearly interpolated zero; overshoot and peak effort take the sampled extremum
   refined by a parabola; the settling time interpolates linearly between samples.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from tuner import settings
from tuner.designs import Design
from tuner.errors import SpecError
from tuner.lti import poly
from tuner.lti.loops import characteristic, rational_plant
from tuner.lti.tf import TF, Rational
from tuner.spec.plant import Samples
from tuner.spec.problem import Loop

# Output rows of the grid sampler, in order: the three responses, then the two per-step
# functionals of the state at a step's start (integral of e over the step, and its first moment
# about the step's start).
_E, _Y, _U, _STEP_INTEGRAL, _STEP_MOMENT = range(5)
_ROWS = _STEP_MOMENT + 1


@dataclass(frozen=True)
class StepIndices:
    """Indices of the unit-step responses of N loops (one entry per loop).

    Attributes
    ----------
    ise
        Integral of the squared error, ``int_0^h e(t)^2 dt``.
    iae
        Integral of the absolute error, ``int_0^h |e(t)| dt``.
    itae
        Integral of the time-weighted absolute error, ``int_0^h t |e(t)| dt``.
    overshoot
        Percent overshoot of y past its final value,
        ``100 * max(0, max_t y(t) - y_final) / |y_final|``; for a negative final value the
        overshoot is measured downwards (the same formula applied to ``-y``).
    settling_time
        Seconds: last time ``|y - y_final|`` exceeds ``band * |y_final|`` (linear interpolation
        between samples); 0 if y is always inside the band, ``inf`` if it is still outside at the
        horizon.
    peak_effort
        ``max_t |u(t)|`` including ``u(0+)``; ``inf`` where the effort transfer function is
        improper.
    final_value
        ``y_final``, the DC gain ``num_output(0) / den(0)``.
    """

    ise: np.ndarray
    iae: np.ndarray
    itae: np.ndarray
    overshoot: np.ndarray
    settling_time: np.ndarray
    peak_effort: np.ndarray
    final_value: np.ndarray


def step_indices(
    den: np.ndarray,
    num_error: np.ndarray,
    num_output: np.ndarray,
    num_effort: np.ndarray,
    horizon: float,
    *,
    points: int = settings.STEP_POINTS,
    settling_band: float = settings.SETTLING_BAND,
    chunk: int = settings.STEP_CHUNK,
) -> StepIndices:
    """Score the unit-step responses of N loops on ``[0, horizon]``.

    Parameters
    ----------
    den
        ``(N, n+1)`` real coefficients of the shared denominator in descending powers of s, leading
        coefficient nonzero, ``n >= 1``. Assumed stable; an unstable row gives inf/nan entries
        rather than an exception.
    num_error, num_output
        ``(N, m+1)`` numerators of E and Y with ``m <= n`` (leading columns beyond ``n+1`` are
        accepted only if they are zero).
    num_effort
        ``(N, m+1)`` numerator of U, any ``m``; rows with a nonzero coefficient beyond degree n
        are improper and get ``peak_effort = inf``.
    horizon
        Length h > 0 of the scored interval, seconds.
    points
        Points of the uniform time grid on ``[0, h]`` (ends included), at least 2.
    settling_band
        Settling band as a fraction of ``|y_final|``.
    chunk
        Loops processed per vectorised block; bounds memory to about
        ``chunk * points * 5`` doubles and changes the results only by rounding.

    Returns
    -------
    StepIndices
        Arrays of shape ``(N,)``.

    Raises
    ------
    SpecError
        On wrong shapes, non-finite or non-real coefficients, a zero leading denominator
        coefficient, ``points < 2``, ``horizon <= 0`` or a bad band or chunk.
    """
    den = _denominator(den)
    rows, width = den.shape
    num_error, _ = _numerator(num_error, "num_error", rows, width, proper=True)
    num_output, _ = _numerator(num_output, "num_output", rows, width, proper=True)
    num_effort, effort_proper = _numerator(num_effort, "num_effort", rows, width, proper=False)
    horizon = _positive_float(horizon, "horizon")
    settling_band = _positive_float(settling_band, "settling_band")
    points = _integer_at_least(points, "points", 2)
    chunk = _integer_at_least(chunk, "chunk", 1)

    out = {field.name: np.empty(rows) for field in fields(StepIndices)}
    # One sample buffer serves every chunk: a fresh block of this size per chunk costs about as
    # much in page faults as the arithmetic that fills it.
    buffer = np.empty((min(chunk, rows), _ROWS, _grid_length(points)))
    with np.errstate(all="ignore"):
        out["final_value"][:] = num_output[:, -1] / den[:, -1]
        for start in range(0, rows, chunk):
            part = slice(start, start + chunk)
            scores = _score_chunk(
                den[part],
                np.stack([num_error[part], num_output[part], num_effort[part]], axis=1),
                out["final_value"][part],
                horizon,
                points,
                settling_band,
                buffer,
            )
            for name, value in scores.items():
                out[name][part] = value
        out["peak_effort"][~effort_proper] = np.inf
    return StepIndices(**out)


def step_responses(den: np.ndarray, numerators: Sequence[np.ndarray], t: np.ndarray) -> np.ndarray:
    """Exact unit-step responses of each ``numerators[j] / den`` at the times t.

    Each sample is computed from its own matrix exponential ``exp(A t_k)``, so the times need not
    be uniform and errors do not accumulate along t (meant for plots and cross-checks; scoring
    uses the faster grid sampler of :func:`step_indices`).

    Parameters
    ----------
    den
        ``(N, n+1)`` denominators, as in :func:`step_indices`.
    numerators
        Sequence of ``(N, m+1)`` proper numerators (``m <= n``).
    t
        1-D sorted (non-decreasing) finite times ``>= 0``, seconds.

    Returns
    -------
    numpy.ndarray
        ``(N, len(numerators), len(t))``; entry ``[i, j, k]`` is the response of
        ``numerators[j][i] / den[i]`` at ``t[k]``, with the value ``y(0+)`` at ``t = 0``.

    Raises
    ------
    SpecError
        On wrong shapes, non-finite coefficients or badly formed times.
    """
    den = _denominator(den)
    rows, width = den.shape
    nums = [
        _numerator(num, f"numerators[{j}]", rows, width, proper=True)[0]
        for j, num in enumerate(numerators)
    ]
    t = _times(t)
    out = np.empty((rows, len(nums), t.size))
    if not nums or t.size == 0:
        return out
    with np.errstate(all="ignore"):
        w0, a_tilde, c_tilde = _realise(den, np.stack(nums, axis=1))
        # Flatten (loop, time) pairs; each pair is one exponential of the scaled state matrix.
        loop = np.repeat(np.arange(rows), t.size)
        scaled_t = (w0[:, None] * t[None, :]).ravel()
        flat = np.empty((loop.size, len(nums)))
        for start in range(0, loop.size, settings.STEP_EXPM_BATCH):
            part = slice(start, start + settings.STEP_EXPM_BATCH)
            # x~(t) is the last column of exp(A t): the free response from x~(0) = e_n.
            state = _expm(a_tilde[loop[part]] * scaled_t[part, None, None])[:, :, -1]
            flat[part] = np.einsum("pqk,pk->pq", c_tilde[loop[part]], state)
        out[:] = flat.reshape(rows, t.size, len(nums)).transpose(0, 2, 1)
    return out


# --- Scoring of one chunk ------------------------------------------------------------------------


def _score_chunk(
    den: np.ndarray,
    nums: np.ndarray,
    final_value: np.ndarray,
    horizon: float,
    points: int,
    band: float,
    buffer: np.ndarray,
) -> dict[str, np.ndarray]:
    """Indices of the loops ``nums[:, j] / den`` (j = error, output, effort) of one chunk.

    ``buffer`` is scratch space for the samples, at least ``(len(den), 5, _grid_length(points))``.
    """
    w0, a_tilde, c_tilde = _realise(den, nums)
    steps = points - 1
    dt = w0 * (horizon / steps)  # grid step in scaled time, per loop
    phi_aug, gramian = _van_loan_step(a_tilde, c_tilde[:, 0], dt)
    k = a_tilde.shape[-1]
    phi = phi_aug[:, :k, :k]

    step_integral = phi_aug[:, k, :k]
    step_moment = dt[:, None] * step_integral - phi_aug[:, k + 1, :k]
    rows = np.concatenate([c_tilde, step_integral[:, None], step_moment[:, None]], axis=1)
    samples = _grid_samples(phi, rows, points, buffer[: len(den)])

    scores = {
        "ise": np.maximum(_ise(phi, gramian, steps), 0.0) / w0,  # clip rounding below 0
        "peak_effort": _peak_magnitude(samples[:, _U]),
        "overshoot": _overshoot(samples[:, _Y], final_value),
    }
    # The two calls below overwrite their samples, so they come last.
    scores["settling_time"] = _settling_time(samples[:, _Y], final_value, band, horizon / steps)
    iae, itae = _absolute_error_integrals(
        samples[:, _E], samples[:, _STEP_INTEGRAL : _STEP_MOMENT + 1, :-1], dt
    )
    scores["iae"] = iae / w0
    scores["itae"] = itae / w0**2
    return scores


def _ise(phi: np.ndarray, gramian: np.ndarray, steps: int) -> np.ndarray:
    """Integral of e^2 over ``steps`` grid steps from ``x~(0) = e_n``, in scaled time.

    ``steps`` is split into binary pieces of ``2^j`` grid steps laid end to end; each contributes
    the quadratic form of its Gramian at the state where it starts, and the pair (transition,
    Gramian) doubles as ``W(2a) = W(a) + Phi(a)^T W(a) Phi(a)``, ``Phi(2a) = Phi(a)^2``.
    """
    state = np.zeros(phi.shape[:-1])
    state[:, -1] = 1.0
    total = np.zeros(phi.shape[0])
    while True:
        if steps & 1:
            total += np.einsum("ni,nij,nj->n", state, gramian, state)
            state = np.einsum("nij,nj->ni", phi, state)
        steps >>= 1
        if not steps:
            return total
        gramian = gramian + _transpose(phi) @ gramian @ phi
        phi = phi @ phi


def _absolute_error_integrals(
    e: np.ndarray, step: np.ndarray, dt: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """IAE and ITAE (scaled time) from exact per-step integrals; overwrites ``step``.

    Over a step where e keeps its sign, ``int |e| = |int e|`` and
    ``int t |e| = t_k |int e| + |int (t - t_k) e|`` exactly (all three integrals share the sign
    of e). Where e changes sign between samples the step is split at the linearly interpolated
    zero: the smaller piece is estimated as a triangle and the other is the exact step total minus
    it, so only the small piece carries the interpolation error.

    Parameters
    ----------
    e
        ``(c, P)`` samples of e.
    step
        ``(c, 2, P-1)``: ``int e`` over each step, and ``int (t - t_k) e(t)`` about its start.
    dt
        ``(c,)`` step in scaled time.
    """
    # Sign changes, read before the absolute values overwrite ``step``. signbit also flags
    # +0 -> -0, which the product test drops; the product underflows to 0 only for
    # |e| < 1e-154, where a split changes nothing.
    negative = np.signbit(e)
    row, col = np.nonzero(negative[:, :-1] != negative[:, 1:])
    keep = e[row, col] * e[row, col + 1] < 0
    row, col = row[keep], col[keep]
    e0, e1, width = e[row, col], e[row, col + 1], dt[row]
    total, local = step[row, 0, col], step[row, 1, col]

    np.abs(step, out=step)
    weights = np.stack([np.ones(step.shape[2]), np.arange(step.shape[2])], axis=1)
    sums = step[:, 0] @ weights  # sum |int e| and sum k |int e|, one pass
    iae = sums[:, 0]
    itae = dt * sums[:, 1] + step[:, 1].sum(axis=1)

    t0 = width * col
    moment = t0 * total + local  # int t e(t) dt over the step
    zero = e0 / (e0 - e1)  # fraction of the step where the interpolated e crosses zero
    first_smaller = np.abs(e0) <= np.abs(e1)  # triangle areas go as e^2
    # Triangle before the zero (centroid a third of the way in) or after it (two thirds).
    piece = np.where(first_smaller, e0 * zero, e1 * (1 - zero)) * (width / 2)
    centroid = np.where(first_smaller, zero / 3, zero + 2 * (1 - zero) / 3) * width
    piece_moment = piece * (t0 + centroid)
    split = np.abs(piece) + np.abs(total - piece) - np.abs(total)
    split_moment = (
        np.abs(piece_moment) + np.abs(moment - piece_moment) - (t0 * np.abs(total) + np.abs(local))
    )
    iae += np.bincount(row, weights=split, minlength=iae.size)
    itae += np.bincount(row, weights=split_moment, minlength=itae.size)
    return iae, itae


def _overshoot(y: np.ndarray, final_value: np.ndarray) -> np.ndarray:
    """Percent overshoot of the samples y past ``final_value`` (downwards if it is negative)."""
    peak = np.argmax(y, axis=1)
    low = final_value < 0
    if low.any():
        peak[low] = np.argmin(y[low], axis=1)
    extreme = _vertex(y, peak)
    excess = np.where(low, -extreme, extreme) - np.abs(final_value)
    return np.where(excess > 0, 100 * excess / np.abs(final_value), 0.0)


def _peak_magnitude(u: np.ndarray) -> np.ndarray:
    """Largest ``|u|`` over the samples, refined at interior peaks."""
    high = _vertex(u, np.argmax(u, axis=1))
    low = _vertex(u, np.argmin(u, axis=1))
    return np.maximum(np.abs(high), np.abs(low))


def _settling_time(y: np.ndarray, final_value: np.ndarray, band: float, dt: float) -> np.ndarray:
    """Last time (seconds) the samples y are outside ``final_value +- band * |final_value|``.

    Overwrites y with ``|y - final_value|``.
    """
    np.subtract(y, final_value[:, None], out=y)
    np.abs(y, out=y)
    tolerance = band * np.abs(final_value)
    outside = y > tolerance[:, None]
    end = y.shape[1] - 1
    last = end - np.argmax(outside[:, ::-1], axis=1)  # ``end`` also when never outside
    rows = np.arange(y.shape[0])
    # Linear interpolation of |y - y_final| between the last outside sample and the next one.
    excess = y[rows, last] - tolerance
    fraction = excess / (excess - (y[rows, np.minimum(last + 1, end)] - tolerance))
    settling = np.where(last == end, np.inf, (last + fraction) * dt)
    # A non-finite last sample means the response blew up: it never settled.
    settling = np.where(np.isfinite(y[:, end]), settling, np.inf)
    return np.where(outside[rows, last], settling, 0.0)


def _vertex(v: np.ndarray, peak: np.ndarray) -> np.ndarray:
    """Samples ``v[i, peak[i]]`` at sampled extrema, refined to the vertex of the parabola
    through the extremum and its neighbours (the sample misses the true extremum by O(dt^2),
    the vertex by O(dt^3)); extrema at the ends stay as sampled."""
    rows = np.arange(v.shape[0])
    end = v.shape[1] - 1
    below = v[rows, np.maximum(peak - 1, 0)]
    top = v[rows, peak]
    above = v[rows, np.minimum(peak + 1, end)]
    curvature = below - 2 * top + above
    interior = (peak > 0) & (peak < end) & (curvature != 0)
    return np.where(interior, top - (above - below) ** 2 / (8 * curvature), top)


# --- Realisation and exponentials ----------------------------------------------------------------


def _realise(den: np.ndarray, nums: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frequency-scaled companion realisations of ``nums[:, j] / den``.

    Parameters
    ----------
    den
        ``(N, n+1)`` denominators.
    nums
        ``(N, q, n+1)`` numerators padded to the denominator's width.

    Returns
    -------
    w0
        ``(N,)`` frequency scale: ``s = w0 s'`` and ``t' = w0 t``.
    a_tilde
        ``(N, n+1, n+1)`` state matrix of ``x~ = [x, r]`` in scaled time: companion block
        (controllable canonical form, input on the first state) plus the constant input r.
    c_tilde
        ``(N, q, n+1)`` output rows ``[C, D]`` so that ``response_j = c_tilde[:, j] @ x~``.
    """
    n = den.shape[1] - 1
    w0 = _frequency_scale(den)
    # Coefficient k multiplies s^(n-k) = w0^(n-k) s'^(n-k); dividing by a_0 w0^n makes the scaled
    # denominator monic, which leaves coefficient k divided by a_0 w0^k.
    scale = den[:, :1] * w0[:, None] ** np.arange(n + 1)
    alpha = den / scale
    beta = nums / scale[:, None, :]
    a_tilde = np.zeros((den.shape[0], n + 1, n + 1))
    a_tilde[:, 0, :n] = -alpha[:, 1:]
    a_tilde[:, 0, n] = 1.0
    a_tilde[:, np.arange(1, n), np.arange(n - 1)] = 1.0
    direct = beta[:, :, :1]
    c_tilde = np.concatenate([beta[:, :, 1:] - direct * alpha[:, None, 1:], direct], axis=2)
    return w0, a_tilde, c_tilde


def _frequency_scale(den: np.ndarray) -> np.ndarray:
    """Geometric mean root magnitude ``|a_n / a_0|^(1/n)`` of each row (descending coefficients).

    A zero constant term (roots at the origin) would give 0: the lowest nonzero coefficient
    ``a_k`` is used instead, ``|a_k / a_0|^(1/k)``, the geometric mean of the nonzero roots'
    magnitudes. A row ``a_0 s^n`` gets 1.
    """
    nonzero = den != 0
    nonzero[:, 0] = False
    k = np.where(nonzero.any(axis=1), den.shape[1] - 1 - np.argmax(nonzero[:, ::-1], axis=1), 0)
    rows = np.arange(den.shape[0])
    ratio = np.abs(den[rows, k] / den[:, 0])
    return np.where(k > 0, ratio ** (1.0 / np.maximum(k, 1)), 1.0)


def _van_loan_step(
    a_tilde: np.ndarray, c_error: np.ndarray, dt: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact one-step matrices of the error integrals (Van Loan, 1978).

    With ``k = n+1`` and the augmented state ``[x~, I1, I2]`` (``I1' = e``, ``I2' = I1``), the
    block-triangular matrix ``[[-A~^T, c^T c, 0], [0, A_aug]] * dt`` has the exponential
    ``[[exp(-A~^T dt), G], [0, Phi_aug]]`` and ``W = Phi~^T G[:, :k]`` is the Gramian
    ``int_0^dt exp(A~^T s) c^T c exp(A~ s) ds``.

    The error row is normalised to unit length inside the matrix (and the results rescaled), so
    a large error gain does not inflate the norm below. The step is then halved p times so the
    matrix has 1-norm at most ``settings.STEP_EXPM_NORM`` (short, exact Taylor series); the
    halvings are undone on the pair (Phi_aug, W) by the doubling
    ``W(2a) = W(a) + Phi(a)^T W(a) Phi(a)``, which stays bounded for a stable loop where squaring
    the full matrix would overflow its ``exp(-A~^T t)`` block on stiff loops.

    Returns
    -------
    phi_aug
        ``(N, k+2, k+2)`` transition matrix of ``[x~, I1, I2]`` over dt.
    gramian
        ``(N, k, k)`` ISE Gramian over dt.
    """
    rows, k, _ = a_tilde.shape
    gain = np.linalg.norm(c_error, axis=1)
    gain[gain == 0] = 1.0  # e = 0: any scale will do
    unit = c_error / gain[:, None]
    m = np.zeros((rows, 2 * k + 2, 2 * k + 2))
    m[:, :k, :k] = -_transpose(a_tilde)
    m[:, :k, k : 2 * k] = unit[:, :, None] * unit[:, None, :]
    m[:, k : 2 * k, k : 2 * k] = a_tilde
    m[:, 2 * k, k : 2 * k] = unit  # I1' = e / gain
    m[:, 2 * k + 1, 2 * k] = 1.0  # I2' = I1
    halvings = _halvings(_norm1(m) * dt)
    f = _expm_taylor(m * (dt * 0.5**halvings)[:, None, None])
    phi_aug = f[:, k:, k:]
    gramian = _transpose(phi_aug[:, :k, :k]) @ f[:, :k, k : 2 * k]
    for level in range(int(halvings.max(initial=0))):
        idx = np.nonzero(halvings > level)[0]
        phi, w = phi_aug[idx], gramian[idx]
        gramian[idx] = w + _transpose(phi[:, :k, :k]) @ w @ phi[:, :k, :k]
        phi_aug[idx] = phi @ phi
    phi_aug[:, k:, :k] *= gain[:, None, None]  # back to I1 = int e
    return phi_aug, gramian * (gain**2)[:, None, None]


def _expm(x: np.ndarray) -> np.ndarray:
    """Exponentials of stacked square matrices by scaling, Taylor series and squaring.

    Each matrix gets its own number of halvings, so a stiff one does not cost the others.
    """
    halvings = _halvings(_norm1(x))
    f = _expm_taylor(x * (0.5**halvings)[:, None, None])
    for level in range(int(halvings.max(initial=0))):
        idx = np.nonzero(halvings > level)[0]
        f[idx] = f[idx] @ f[idx]
    return f


def _expm_taylor(x: np.ndarray) -> np.ndarray:
    """Exponentials of stacked matrices of 1-norm at most ``settings.STEP_EXPM_NORM``.

    Taylor series evaluated by Paterson-Stockmeyer (about ``2 sqrt(m)`` matrix products for
    degree m). The degree is the smallest whose remainder bound is below rounding at the norm
    bound; one degree for all matrices keeps each result independent of the batch it is in.
    """
    degree = _taylor_degree(settings.STEP_EXPM_NORM)
    stride = max(1, math.isqrt(degree))
    powers = [np.broadcast_to(np.eye(x.shape[-1]), x.shape), x]  # powers[j] = x^j, j <= stride
    while len(powers) <= stride:
        powers.append(powers[-1] @ x)
    coeff = [1 / math.factorial(j) for j in range(degree + 1)]

    def block(i: int) -> np.ndarray:
        # sum_j coeff[i*stride + j] x^j over j < stride: the i-th coefficient of the Horner
        # scheme in the variable x^stride.
        terms = range(i * stride, min((i + 1) * stride, degree + 1))
        return sum(coeff[j] * powers[j - i * stride] for j in terms)

    result = block(degree // stride)
    for i in range(degree // stride - 1, -1, -1):
        result = result @ powers[stride] + block(i)
    return result


def _taylor_degree(norm: float) -> int:
    """Smallest Taylor degree m with remainder ``norm^(m+1)/(m+1)! e^norm`` below
    ``eps/2 * e^-norm`` (the least possible ``||exp(X)||``), i.e. exact to rounding."""
    target = np.finfo(float).eps / 2 * math.exp(-2 * norm)
    degree, term = 0, norm
    while term > target:
        degree += 1
        term *= norm / (degree + 1)
    return degree


def _halvings(norm: np.ndarray) -> np.ndarray:
    """Halvings that bring each 1-norm to at most ``settings.STEP_EXPM_NORM`` (0 if non-finite)."""
    ratio = np.where(np.isfinite(norm), norm / settings.STEP_EXPM_NORM, 0.0)
    return np.ceil(np.log2(np.maximum(ratio, 1.0))).astype(int)


def _norm1(x: np.ndarray) -> np.ndarray:
    """Matrix 1-norm (largest absolute column sum) of stacked matrices."""
    return np.abs(x).sum(axis=-2).max(axis=-1)


def _transpose(x: np.ndarray) -> np.ndarray:
    return np.swapaxes(x, -1, -2)


def _grid_blocks(points: int) -> tuple[int, int]:
    """Block length ``B`` (about ``sqrt(points)``) and number of blocks covering the grid."""
    block = math.isqrt(points - 1) + 1
    return block, -(-points // block)


def _grid_length(points: int) -> int:
    """Samples the block sampler computes (the grid rounded up to whole blocks)."""
    block, blocks = _grid_blocks(points)
    return block * blocks


def _grid_samples(phi: np.ndarray, rows: np.ndarray, points: int, out: np.ndarray) -> np.ndarray:
    """Outputs ``rows @ x~_k`` at ``x~_k = phi^k e_n`` for ``k < points`` (block propagation).

    Rows ``rows @ phi^j`` for ``j < B`` and block starts ``phi^(mB) e_n`` cost about
    ``2 sqrt(points)`` small products; one batched product of the two gives all samples,
    ``x~_(mB+j) = phi^j phi^(mB) e_n``.

    Parameters
    ----------
    phi
        ``(c, k, k)`` one-step transition matrices.
    rows
        ``(c, q, k)`` output rows.
    points
        Grid points.
    out
        Contiguous ``(c, q, _grid_length(points))`` array that receives the samples.

    Returns
    -------
    numpy.ndarray
        ``(c, q, points)`` view of ``out``.
    """
    c, q, k = rows.shape
    block, blocks = _grid_blocks(points)
    row_powers = np.empty((c, q, k, block))
    row_powers[..., 0] = rows
    for j in range(1, block):
        row_powers[..., j] = row_powers[..., j - 1] @ phi
    jump = np.linalg.matrix_power(phi, block)
    starts = np.empty((c, blocks, k))
    starts[:, 0] = 0.0
    starts[:, 0, -1] = 1.0
    for m in range(1, blocks):
        starts[:, m] = np.einsum("nij,nj->ni", jump, starts[:, m - 1])
    np.matmul(starts[:, None], row_powers, out=out.reshape(c, q, blocks, block))
    return out[:, :, :points]


# --- Argument checks -----------------------------------------------------------------------------


def _coefficients(value: object, name: str) -> np.ndarray:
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


def _denominator(value: object) -> np.ndarray:
    den = _coefficients(value, "den")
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


def _numerator(
    value: object, name: str, rows: int, width: int, *, proper: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Numerator padded or trimmed to the denominator's width, and which rows are proper.

    Leading columns beyond the denominator's degree are allowed where they are zero; with
    ``proper`` a nonzero one is an error (the step response would contain impulses).
    """
    num = _coefficients(value, name)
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


def _times(value: object) -> np.ndarray:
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


def _positive_float(value: object, name: str) -> float:
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise SpecError(
            f"{name} is not a number", expected="a finite number > 0", got=value
        ) from exc
    if not (math.isfinite(number) and number > 0):
        raise SpecError(f"{name} out of range", expected="a finite number > 0", got=value)
    return number


def _integer_at_least(value: object, name: str, low: int) -> int:
    try:
        number = operator.index(value)  # type: ignore[arg-type]
    except TypeError as exc:
        raise SpecError(
            f"{name} is not an integer", expected=f"an integer >= {low}", got=value
        ) from exc
    if isinstance(value, bool) or number < low:
        raise SpecError(f"{name} out of range", expected=f"an integer >= {low}", got=value)
    return number


# --- loops: one design over samples of a plant family ----------------------------------------

#: The indices reported per sample (the final value is a property of the loop, not a score).
_REPORTED = tuple(f for f in fields(StepIndices) if f.name != "final_value")


@dataclass(frozen=True)
class Scores:
    """Step-response indices of one design on a set of plant samples.

    ``indices`` holds NaN for every sample whose closed loop is not stable (``stable`` False):
    an unstable loop has no finite index to compare.
    """

    samples: Samples
    stable: np.ndarray
    indices: StepIndices

    def row(self, i: int) -> dict[str, object]:
        """Sample ``i`` as plain data: parameters, stability and every index."""
        return {
            "parameters": self.samples.point(i),
            "stable": bool(self.stable[i]),
            "indices": {f.name: float(getattr(self.indices, f.name)[i]) for f in _REPORTED},
        }


@dataclass(frozen=True)
class ClosedLoop:
    """Step-response transfer functions of a loop for a batch of plants, over one denominator.

    With ``P = n/d``, ``C = c_n/c_d`` and ``F = f_n/f_d`` (1 without a prefilter) the loop is
    ``y = F T r``, ``e = F r - y = F S r`` and ``u = C e``; all three share the denominator
    ``f_d (d c_d + n c_n)``. Rows: one per plant; ``well_posed`` as in
    :class:`tuner.freq.loops.Characteristic`.
    """

    den: np.ndarray
    error: np.ndarray
    output: np.ndarray
    effort: np.ndarray
    well_posed: np.ndarray


#: Error signals a loop can be scored on: the loop's own ``F r - y`` where there is a prefilter
#: (the seed paper's convention), or the tracking error ``r - y`` for every design.
ERRORS = ("auto", "reference")


def closed_loop(plant: Rational, design: Design, *, error: str = "auto") -> ClosedLoop:
    """The loop's e, y and u transfer functions for a unit step reference, per plant.

    ``error = "auto"``: ``e = F r - y`` (``r - y`` without a prefilter); ``"reference"``:
    ``e = r - y`` whatever the prefilter, so designs with and without one compare alike.
    """
    if error not in ERRORS:
        raise SpecError("unknown error signal", expected=f"one of {list(ERRORS)}", got=error)
    num, den = rational_plant(plant)
    c = design.controller
    f = design.prefilter or TF((1.0,), (1.0,))
    closed = characteristic(num, den, c)
    rows = closed.polynomial.shape[0]
    shared = poly.mul(closed.polynomial, [f.den])
    output = poly.mul(poly.mul(num, [c.num]), [f.num])
    # F r - y = F S r has the numerator d c_d f_n; r - y is 1 - y over the shared denominator.
    prefiltered = poly.mul(poly.mul(den, [c.den]), [f.num])
    error_num = poly.add(shared, -output) if error == "reference" else prefiltered
    parts = (shared, error_num, output, poly.mul(poly.mul(den, [c.num]), [f.num]))
    den_, error_, output_, effort = (np.broadcast_to(p, (rows, p.shape[1])).copy() for p in parts)
    return ClosedLoop(den_, error_, output_, effort, closed.well_posed)


def score(loop: Loop, design: Design, samples: Samples, *, error: str = "auto") -> Scores:
    """Step-response indices of ``design`` on ``loop``'s plant at ``samples`` (``error`` as in
    :func:`closed_loop`)."""
    loop_tf = closed_loop(loop.plant.evaluate(samples), design, error=error)
    stable = loop_tf.well_posed & poly.hurwitz(loop_tf.den)
    n = len(samples)
    values = {f.name: np.full(n, np.nan) for f in fields(StepIndices)}
    if np.any(stable):
        # An unstable or ill-posed row keeps NaN; scoring it would only produce overflow.
        good = step_indices(
            loop_tf.den[stable],
            loop_tf.error[stable],
            loop_tf.output[stable],
            loop_tf.effort[stable],
            loop.evaluate.horizon,
            settling_band=loop.evaluate.settling_band,
        )
        for name, column in values.items():
            column[stable] = getattr(good, name)
    return Scores(samples, stable, StepIndices(**values))


@dataclass(frozen=True)
class Evaluation:
    """Step-response scores of a design at the corners and over random plants of a loop."""

    horizon: float
    error_signal: str
    corners: Scores
    random: Scores
    seed: int

    def to_dict(self) -> dict[str, object]:
        """Plain JSON data: every corner, and the worst and mean over the random plants."""
        rand = self.random
        stable = rand.stable
        summary: dict[str, object] = {
            "count": len(rand.samples),
            "seed": self.seed,
            "unstable": int(np.count_nonzero(~stable)),
        }
        worst, mean, worst_at = {}, {}, {}
        for f in _REPORTED:
            column = getattr(rand.indices, f.name)[stable]
            if column.size == 0:
                worst[f.name] = mean[f.name] = math.nan
                continue
            finite = column[np.isfinite(column)]
            i = int(np.flatnonzero(stable)[np.argmax(column)])
            worst[f.name] = float(column.max())
            mean[f.name] = float(finite.mean()) if finite.size == column.size else math.inf
            worst_at[f.name] = rand.samples.point(i)
        summary.update(worst=worst, mean=mean, worst_at=worst_at)
        return {
            "horizon": self.horizon,
            "error_signal": self.error_signal,
            "corners": [self.corners.row(i) for i in range(len(self.corners.samples))],
            "random": summary,
        }


def evaluate(
    loop: Loop,
    design: Design,
    *,
    random: int | None = None,
    seed: int | None = None,
    error: str = "auto",
) -> Evaluation:
    """Score ``design`` on ``loop``: every corner of the box and ``random`` seeded draws.

    Defaults come from the loop's ``[evaluate]`` table. The error is ``e = F r - y`` when the
    design has a prefilter and ``e = r - y`` otherwise; with ``error = "reference"`` it is
    ``r - y`` for every design.
    """
    count = loop.evaluate.samples if random is None else random
    seed = loop.evaluate.seed if seed is None else seed
    prefiltered = design.prefilter is not None and error == "auto"
    return Evaluation(
        horizon=loop.evaluate.horizon,
        error_signal="F r - y" if prefiltered else "r - y",
        corners=score(loop, design, loop.plant.corners(), error=error),
        random=score(loop, design, loop.plant.random(count, seed), error=error),
        seed=seed,
    )
