"""The LMI route: γ-optimal synthesis by the projected LMIs of Gahinet & Apkarian (1994).

For the generalized plant ``x' = A x + B1 w + B2 u, z = C1 x + D11 w + D12 u, y = C2 x + D21 w``
(D22 = 0) a controller of the plant's order with ``||T_zw||_inf < γ`` exists if and only if
symmetric R, S satisfy

    N_R^T [A R + R A^T, R C1^T, B1; C1 R, -γ I, D11; B1^T, D11^T, -γ I] N_R < 0,
    N_S^T [A^T S + S A, S B1, C1^T; B1^T S, -γ I, D11^T; C1, D11, -γ I] N_S < 0,
    [R I; I S] >= 0,

with N_R (N_S) a basis of the null space of ``[B2^T D12^T]`` (``[C2 D21]``), padded with an
identity on the last block (Gahinet & Apkarian, Int. J. Robust Nonlinear Control 4, 1994;
Iwasaki & Skelton, Automatica 30, 1994). Everything is linear in (R, S, γ). No rank assumption
on D12 is needed (singular problems are solved as they stand), nor any on the imaginary axis: a
plant integrator (stabilisable and detectable) is handled as it is.

**States the controller can rebuild exactly.** Where D21 has full column rank, w is known from
y once x is, and an estimator fed ``ŵ = D21^+ (y - C2 x̂)`` has an error that w does not drive
(:class:`~tuner.designers.hinf.projected.Filter`). Every stable mode of that error, and every
state measured without noise, then has S unbounded at the optimum: an SDP that reaches for it is
ill conditioned (γ* 3 % high on Skogestad & Postlethwaite's Example 2.11 in scaled coordinates,
and a different 3 % under another BLAS kernel). SDP 1 poses the S side in that limit, on the
remaining modes only, and its optimum is then accurate (within 1e-6 of SB10AD's on the seed
paper's joints).

The steps:

1. **Least γ** (SDP 1, :mod:`tuner.designers.hinf.sdp`, on the data of
   :mod:`tuner.designers.hinf.projected`) with R and S bounded (the option ``lmi.bounds``: the
   first with which the solver does not break down), then once more in the coordinates its
   solution balances; the better optimum γ* is kept.
2. **γ_r** is the first point of the γ grid (:class:`~tuner.designers.hinf.scaling.GammaGrid`)
   at or above ``γ* (1 + margin)``: a rule whose outcome does not move with the last digits of
   γ*, so neither does anything built at γ_r.
3. **Reconstruction in closed form**: the central controller at γ_r
   (:func:`tuner.designers.hinf.riccati.central_controller`, on the plant as it stands where it
   is regular, else minimally regularised). The Riccati equations at a γ clear of the optimum
   are well conditioned, and the controller is a function of the data with no solver's
   tolerance in it: the same under any BLAS kernel to 1e-9 on the case set, where an SDP's
   reconstruction moved by 1e-4 to 1e-3.
4. **Otherwise by LMIs** (:mod:`tuner.designers.hinf.reconstruction`, where no posing of the
   Riccati equations admits γ_r): centring (SDP 2) at γ_r, R, S with the largest common slack
   of the projected LMIs, then those of least ``trace(R + S)`` keeping a fraction of it;
   reconstruction in the coordinates where ``R = S = diag(sigma)``: the closed-loop Lyapunov
   matrix is ``X_cl = [S N; N^T Z]`` with ``N N^T = S - R^-1`` per state; states whose coupling
   is tight (``sigma ~ 1``, a clear gap below the others: the option ``lmi.order_gap``) need no
   controller state; SDP 3 solves the bounded-real lemma for ``[AK BK; CK DK]`` with X_cl fixed
   (after the congruence that makes it the identity) for the controller of least norm strictly
   inside its boundary.
5. Each controller is judged by the caller's independent check (the closed loop's poles and its
   H∞ norm on the unscaled plant); a controller that fails it is followed by the next variant,
   then by a larger margin (``synthesis.margins``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from tuner.designers.base import Stopwatch
from tuner.designers.hinf import riccati, sdp
from tuner.designers.hinf.generalized import GeneralizedPlant
from tuner.designers.hinf.options import LMIOptions, RiccatiOptions, SynthesisOptions
from tuner.designers.hinf.projected import Projected, positive_definite, unit
from tuner.designers.hinf.reconstruction import lyapunov_candidates
from tuner.designers.hinf.scaling import GammaGrid, Outcome, balance_pair
from tuner.lti.statespace import StateSpace

# --- SDP 1: the least γ ------------------------------------------------------------------------


@dataclass(frozen=True)
class Least:
    """SDP 1's outcome: the solver's status, the least γ (nan without a point), the LMIs' data,
    and R and the S variable at the optimum (None without a point)."""

    status: str
    gamma: float
    data: Projected
    R: np.ndarray | None = None
    S: np.ndarray | None = None


def _least_gamma_once(data: Projected, watch: Stopwatch, options: LMIOptions) -> Least:
    """SDP 1 within the first bound of ``options.bounds`` the solver does not break down on (a
    bound far above the solution, which only keeps the SDP bounded, can still spoil the interior
    point's scaling)."""
    size = data.size
    for bound in options.bounds:
        constraints = data.constraints(None, slack=False) + data.bounded(bound)
        result = sdp.solve(
            size, constraints, unit(size, -1), watch=watch, clarabel_settings=options.clarabel
        )
        if result.status != "error":
            break
    if result.x is None:
        return Least(result.status, math.nan, data)
    R, S = data.split(result.x)
    return Least(result.status, float(result.x[-1]), data, R, S)


def least_gamma(
    plant: GeneralizedPlant, attempts: list[dict[str, Any]], watch: Stopwatch,
    options: SynthesisOptions,
) -> Least:  # fmt: skip
    """SDP 1, then once more in the coordinates its solution balances (R = S diagonal, or R = I
    when S is reduced): the first coordinates (LQG-balanced) depend on a regularisation where w
    or z does not reach a mode. The better of the two is kept; the second pass is always made,
    so which coordinates the rest works in does not depend on how the first solve went. Each
    solve is noted in ``attempts``."""
    first = _least_gamma_once(Projected.of(plant, options), watch, options.lmi)
    attempts.append({"sdp": "least gamma", "status": first.status, "gamma": first.gamma})
    if first.R is None or not positive_definite(first.R):
        return first
    S = first.S if not first.data.filter.reduced else np.linalg.inv(first.R)
    if not positive_definite(S):
        return first
    balanced = plant.transformed(balance_pair(first.R, S))
    second = _least_gamma_once(Projected.of(balanced, options), watch, options.lmi)
    attempts.append(
        {"sdp": "least gamma, rebalanced", "status": second.status, "gamma": second.gamma}
    )
    if second.R is None or not second.gamma < first.gamma:
        return first
    return second


# --- reconstruction in closed form -----------------------------------------------------------


def _central_candidates(
    posings: list[riccati.Posed], gamma: float, watch: Stopwatch, options: RiccatiOptions
) -> Iterator[tuple[StateSpace | None, dict[str, Any]]]:
    """The central controller at γ of the first posing of the plant that admits it
    (:func:`tuner.designers.hinf.riccati.central_controller`): closed-form, well conditioned
    at a γ clear of the optimum, and a function of the data with no solver in between."""
    if not posings:
        return
    reasons = []
    for posed in posings:
        with watch.stage("reconstruction"):
            controller = riccati.central_controller(posed, gamma, options)
        if not isinstance(controller, str):
            yield controller, {"reconstruction": f"central ({posed.regularisation})"}
            return
        reasons.append(f"{posed.regularisation}: {controller}")
    yield None, {"reconstruction": "central: " + "; ".join(reasons)}


# --- the route ---------------------------------------------------------------------------------


def solve(
    plant: GeneralizedPlant,
    central_plant: GeneralizedPlant | None,
    grid: GammaGrid,
    check: Callable[[StateSpace], float],
    watch: Stopwatch,
    options: SynthesisOptions,
    *,
    floor: float = 0.0,
) -> Outcome:
    """Least γ, then controllers at γ_r above it until ``check`` accepts one.

    ``plant`` is the scaled generalized plant (D22 = 0) in LQG-balanced coordinates, where the
    SDPs are posed; ``central_plant`` the same plant in the coordinates the Riccati route uses,
    where the central controller is built (its regularisation, sized by the blocks, depends on
    the coordinates); None leaves only the reconstruction by LMIs. ``check`` returns the
    achieved norm of a controller on the true plant (inf if the loop is unstable); a controller
    is accepted when that is at most ``γ_r + options.lmi.accept_fraction (γ_r - γ*)``, for each
    margin of ``options.margins`` in turn. ``floor`` is added to ``γ* (1 + margin)`` (an optimum
    of 0 leaves a relative margin no room).
    """
    attempts: list[dict[str, Any]] = []
    with watch.stage("sdp_gamma"):
        least = least_gamma(plant, attempts, watch, options)
    if least.R is None:
        return Outcome(
            None, math.inf, math.nan, math.nan,
            f"the γ-minimisation SDP returned {least.status}", attempts,
        )  # fmt: skip
    gamma_lower = least.gamma
    # The centring and the Lyapunov reconstruction need S whole, its unbounded block bounded
    # again: in the given (LQG-balanced) coordinates, where R and S are of one scale.
    data = Projected.full(plant, options)
    bound = options.lmi.bounds[0]
    with watch.stage("reconstruction"):
        posings = riccati.posings(central_plant, options) if central_plant is not None else []
    tried = set()
    for margin in options.margins:
        gamma_r = grid.above(max(gamma_lower, 0.0) * (1.0 + margin) + floor)
        if gamma_r in tried:
            continue
        tried.add(gamma_r)
        candidates = itertools.chain(
            _central_candidates(posings, gamma_r, watch, options.riccati),
            lyapunov_candidates(data, gamma_r, gamma_lower, bound, watch, options.lmi),
        )
        for controller, note in candidates:
            attempt: dict[str, Any] = {"margin": margin, "gamma_target": gamma_r, **note}
            attempts.append(attempt)
            if controller is None:
                continue
            with watch.stage("check"):
                achieved = check(controller)
            attempt.update(gamma=achieved, order=controller.order)
            if achieved <= gamma_r + options.lmi.accept_fraction * (gamma_r - gamma_lower):
                return Outcome(controller, achieved, gamma_lower, gamma_r, None, attempts)
    return Outcome(
        None, math.inf, gamma_lower, math.nan,
        "no reconstructed controller passed the closed-loop check", attempts,
    )  # fmt: skip
