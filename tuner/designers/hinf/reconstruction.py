"""The LMI route's reconstruction by LMIs, where no posing of the Riccati equations admits γ_r.

Centring (SDP 2) at γ_r: R, S with the largest common slack of the projected LMIs
(:class:`~tuner.designers.hinf.projected.Projected`), then those of least ``trace(R + S)``
keeping a fraction of it. Reconstruction (SDP 3) in the coordinates where ``R = S =
diag(sigma)``: the closed-loop Lyapunov matrix is ``X_cl = [S N; N^T Z]`` with ``N N^T = S -
R^-1`` per state; states whose coupling is tight (:func:`tight_states`) need no controller
state; the bounded-real lemma is solved for ``[AK BK; CK DK]`` with X_cl fixed (after the
congruence that makes it the identity) for the controller of least norm strictly inside its
boundary.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from tuner.designers.base import Stopwatch
from tuner.designers.hinf import sdp
from tuner.designers.hinf.generalized import GeneralizedPlant
from tuner.designers.hinf.options import LMIOptions
from tuner.designers.hinf.projected import Projected, positive_definite, unit
from tuner.designers.hinf.scaling import balance_pair
from tuner.lti.statespace import StateSpace

# --- SDP 2: centring ---------------------------------------------------------------------------


def _centre(
    data: Projected, gamma: float, bound: float, least: float | None, watch: Stopwatch,
    clarabel: Mapping[str, Any],
) -> tuple[str, float, np.ndarray | None, np.ndarray | None]:  # fmt: skip
    """SDP 2 at fixed γ: with ``least`` None, R and S with the largest common slack t of the two
    projected LMIs (``<= -t I``); with ``least`` given, the least ``trace(R + S)`` among those with
    slack at least ``least``. Returns the status, the slack, R and S (the S variable)."""
    size = data.size
    constraints = data.constraints(gamma, slack=True) + data.bounded(bound)
    if least is None:
        cost = -unit(size, -1)
    else:
        cost = np.zeros(size)
        for order, offset in ((data.n, 0), (data.filter.order, data.k)):
            rows, cols = np.tril_indices(order)
            cost[offset + np.flatnonzero(rows == cols)] = 1.0
        floor = sdp.Affine(1, size)  # t - least >= 0, a 1 x 1 LMI
        floor.add_scalar(np.full((1, 1), 0.5), size - 1)
        floor.add_constant(np.full((1, 1), -0.5 * least))
        constraints.append((floor, 1))
    result = sdp.solve(size, constraints, cost, watch=watch, clarabel_settings=clarabel)
    if result.x is None:
        return result.status, math.nan, None, None
    R, S = data.split(result.x)
    return result.status, float(result.x[-1]), R, S


@dataclass(frozen=True)
class _Centred:
    """R = S = diag(sigma) in the coordinates of ``plant`` (None when the SDP failed)."""

    plant: GeneralizedPlant | None
    sigma: np.ndarray | None
    note: dict[str, Any]


def _centred(
    data: Projected, gamma: float, bound: float, watch: Stopwatch, options: LMIOptions
) -> Iterator[_Centred]:
    """Strictly feasible R, S at γ (a full S side), one candidate at a time (each tried before the
    next is computed): the point of largest common slack t, then the least ``trace(R + S)``
    keeping ``options.slack_fraction t`` of it. Each comes in the coordinates where its
    R = S is diagonal."""
    with watch.stage("sdp_centre"):
        status, slack, R, S = _centre(data, gamma, bound, None, watch, options.clarabel)
    note: dict[str, Any] = {"centre": status, "slack": slack}
    yield _balanced(data.plant, R, S, note, slack > 0)
    if not slack > 0:
        return
    with watch.stage("sdp_centre"):
        least = options.slack_fraction * slack
        status, _, R, S = _centre(data, gamma, bound, least, watch, options.clarabel)
    yield _balanced(data.plant, R, S, {"centre": f"least trace: {status}"}, True)


def _balanced(
    plant: GeneralizedPlant, R: np.ndarray | None, S: np.ndarray | None, note: dict[str, Any],
    usable: bool,
) -> _Centred:  # fmt: skip
    """The balanced candidate of a centring solution (an empty one when it is not usable)."""
    if R is None or S is None or not usable or not (positive_definite(R) and positive_definite(S)):
        return _Centred(None, None, note)
    T = balance_pair(R, S)
    Ti = np.linalg.inv(T)
    sigma = np.sqrt(np.abs(np.diag(Ti @ R @ Ti.T) * np.diag(T.T @ S @ T)))
    return _Centred(plant.transformed(T), sigma, note)


# --- SDP 3: reconstruction ----------------------------------------------------------------------


def tight_states(sigma: np.ndarray, options: LMIOptions) -> np.ndarray:
    """Which balanced states have a tight coupling (``R S = I`` there): those whose excess
    ``sigma^2 - 1`` lies below the widest gap of the sorted excesses on a log scale, when that
    gap is at least ``options.order_gap`` and the excess below it is under
    ``options.order_tight`` (relative to the largest). A rule on a gap, not a threshold:
    the tight states sit at the solver's tolerance, and a threshold there would keep or drop
    them by the last digits of the solve."""
    excess = np.maximum(sigma**2 - 1.0, np.finfo(float).tiny)
    relative = excess / excess.max()
    order = np.argsort(relative)
    logs = np.log10(relative[order])
    if logs.size < 2:
        return np.zeros(sigma.size, dtype=bool)
    gaps = np.diff(logs)
    widest = int(np.argmax(gaps))
    tight = np.zeros(sigma.size, dtype=bool)
    if gaps[widest] >= math.log10(options.order_gap) and (
        relative[order[widest]] <= options.order_tight
    ):
        tight[order[: widest + 1]] = True
    return tight


def _closed_lyapunov(sigma: np.ndarray, options: LMIOptions) -> np.ndarray:
    """X_cl for balanced ``R = S = diag(sigma)``: ``[S N; N^T Z]`` with inverse ``[R *; * *]``.

    Per state ``[s n; n z]`` with ``n^2/z = s - 1/r = sigma - 1/sigma``; ``z = sigma`` and ``n =
    sqrt(sigma^2 - 1)`` make each 2x2 block as well conditioned as the coupling allows. Tight
    states (:func:`tight_states`) need no controller state: the controller's order is the number
    of the others.
    """
    keep = np.flatnonzero(~tight_states(sigma, options))
    excess = np.maximum(sigma**2 - 1.0, 0.0)
    n, k = sigma.size, keep.size
    N = np.zeros((n, k))
    N[keep, np.arange(k)] = np.sqrt(excess[keep])
    return np.block([[np.diag(sigma), N], [N.T, np.diag(sigma[keep])]])


def _controller_lmi(
    plant: GeneralizedPlant, X: np.ndarray, gamma: float, strict: float, watch: Stopwatch,
    clarabel: Mapping[str, Any],
) -> tuple[str, StateSpace | None]:  # fmt: skip
    """SDP 3: the controller of least Frobenius norm satisfying the bounded-real lemma with the
    closed-loop Lyapunov matrix X fixed, at γ (affine in ``Omega = [AK BK; CK DK]``; the
    controller's order is X's size less the plant's)."""
    b = plant.blocks()
    n, nw, nu, nz, ny = plant.system.order, plant.nw, plant.nu, plant.nz, plant.ny
    k = X.shape[0] - n
    zeros = np.zeros
    A0 = sla.block_diag(b["A"], zeros((k, k)))
    Bb = np.block([[zeros((n, k)), b["B2"]], [np.eye(k), zeros((k, nu))]])
    Cb = np.block([[zeros((k, n)), np.eye(k)], [b["C2"], zeros((ny, k))]])
    B0 = np.vstack([b["B1"], zeros((k, nw))])
    C0 = np.hstack([b["C1"], zeros((nz, k))])
    D12b = np.hstack([zeros((nz, k)), b["D12"]])
    D21b = np.vstack([zeros((k, nw)), b["D21"]])
    # Congruence with diag(X^-1/2, I, I): the closed loop in coordinates where its Lyapunov
    # matrix is I (exactly equivalent, and the SDP's data no longer spans X's condition number).
    w, V = np.linalg.eigh(X)
    if not (np.all(np.isfinite(w)) and w[0] > 0):
        return "singular Lyapunov matrix", None
    root, inverse_root = (V * np.sqrt(w)) @ V.T, (V / np.sqrt(w)) @ V.T
    A0, Bb, B0 = root @ A0 @ inverse_root, root @ Bb, root @ B0
    Cb, C0 = Cb @ inverse_root, C0 @ inverse_root
    m = n + k + nw + nz
    size = (k + nu) * (k + ny)
    lmi = sdp.Affine(m, size + 1)
    # Rows (x_cl, w, z); G + G^T is the bounded-real-lemma matrix of the closed loop.
    left = np.vstack([Bb, zeros((nw, k + nu)), D12b])
    right = np.vstack([Cb.T, D21b.T, zeros((nz, k + ny))])
    lmi.add_product(left, right, slice(0, size), np.eye(size))
    G0 = zeros((m, m))
    c = n + k
    G0[:c, :c] = A0
    G0[c : c + nw, :c] = B0.T
    G0[c + nw :, :c] = C0
    G0[c + nw :, c : c + nw] = b["D11"]
    G0[c:, c:] -= 0.5 * gamma * np.eye(nw + nz)
    # Strictly inside (by ``strict``): a controller on the lemma's boundary would be as likely to
    # miss γ as to meet it, by the solver's tolerance.
    lmi.add_constant(G0 + 0.5 * strict * np.eye(m))
    result = sdp.solve(
        size + 1, [(lmi, -1)], unit(size + 1, -1), slice(0, size), watch=watch,
        clarabel_settings=clarabel,
    )  # fmt: skip
    if result.x is None:
        return result.status, None
    omega = result.x[:size].reshape(k + nu, k + ny, order="F")
    return result.status, StateSpace(omega[:k, :k], omega[:k, k:], omega[k:, :k], omega[k:, k:])


def lyapunov_candidates(
    data: Projected, gamma: float, gamma_lower: float, bound: float, watch: Stopwatch,
    options: LMIOptions,
) -> Iterator[tuple[StateSpace | None, dict[str, Any]]]:  # fmt: skip
    """Controllers reconstructed at γ from centred R, S (``data``: a full S side, R and S at
    most ``bound``), each strictly inside the bounded-real lemma by a fraction of ``γ - γ*``
    (``options.strict_fractions``), one at a time; None where a step failed, with a note of
    how."""
    for candidate in _centred(data, gamma, bound, watch, options):
        if candidate.plant is None:
            yield None, candidate.note
            continue
        X = _closed_lyapunov(candidate.sigma, options)
        for fraction in options.strict_fractions:
            with watch.stage("reconstruction"):
                strict = fraction * (gamma - gamma_lower)
                status, controller = _controller_lmi(
                    candidate.plant, X, gamma, strict, watch, options.clarabel
                )
            yield controller, {**candidate.note, "controller": status}
