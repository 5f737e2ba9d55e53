"""The prefilter of least bandwidth for a fixed controller.

The joint solve finds a controller and some prefilter that keeps every template's ``|F T|``
inside the tracking band; with the controller fixed, the slowest such prefilter is found here:
in closed form for ``alpha/(s + alpha)``, by IPOPT for a second-order one.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from tuner.designers.qft.design_set import QFTSet
from tuner.designers.qft.nlp import succeeded, tracking_limits
from tuner.designers.qft.structures import Formulation, Parametrisation, at_jw, log_abs2, ratio
from tuner.lti.response import freqresp
from tuner.lti.tf import TF


def least_bandwidth_prefilter(
    formulation: Formulation, design_set: QFTSet, controller: TF, start: np.ndarray, margin: float
) -> TF | None:
    """With ``controller`` fixed, the slowest prefilter keeping every template in the tracking
    band (tightened by ``margin`` dB) at the design frequencies in it; None if there is none.

    ``start``: the prefilter's variables in the joint solution (where a solve starts).
    """
    loop, model = formulation.loop, formulation.prefilter
    tracking = loop.qft.tracking
    w = np.array(design_set.frequencies)
    w = w[tracking.band.mask(w)]
    loop_values = freqresp(loop.plant.evaluate(design_set.samples), w) * freqresp(controller, w)
    log_t = np.log(np.abs(loop_values / (1 + loop_values)) ** 2)
    lo, hi = tracking_limits(tracking, w, margin)
    if model.names == ("alpha",):
        alpha = first_order_pole(w, log_t, (lo, hi), model)
        values = None if alpha is None else np.array([alpha])
    else:
        values = _prefilter_nlp(w, log_t, (lo, hi), formulation, start)
    return None if values is None else model.transfer_function(values)


def first_order_pole(
    w: np.ndarray, log_t: np.ndarray, limits: tuple[np.ndarray, np.ndarray], model: Parametrisation
) -> float | None:
    """The least pole ``alpha`` of ``alpha/(s + alpha)`` within ``model``'s box with
    ``lo <= log|F T|^2 <= hi`` (``limits``, per frequency) at every template point (``log_t``:
    plants x frequencies), in closed form, or None if there is none.

    ``log|F|^2 = -log(1 + w^2/alpha^2)`` grows with alpha, so every lower limit is a least alpha
    and every upper limit a greatest one.
    """
    lo, hi = limits
    need_up = lo[None, :] - log_t  # log|F|^2 >= need_up; |F| < 1, so need_up must be < 0
    room = hi[None, :] - log_t  # log|F|^2 <= room; binding only where room < 0
    if np.any(need_up >= 0.0):
        return None
    w2 = np.broadcast_to(w**2, log_t.shape)
    least = np.sqrt(np.max(w2 / np.expm1(-need_up), initial=0.0))
    binding = room < 0.0
    most = np.sqrt(np.min(w2[binding] / np.expm1(-room[binding]), initial=np.inf))
    low, high = model.lower[0], model.upper[0]
    alpha = max(least, low)
    return float(alpha) if alpha <= min(most, high) else None


def _prefilter_nlp(
    w: np.ndarray,
    log_t: np.ndarray,
    limits: tuple[np.ndarray, np.ndarray],
    formulation: Formulation,
    start: np.ndarray,
) -> np.ndarray | None:
    """The least-bandwidth prefilter of a structure without a closed form, by IPOPT from
    ``start``: its variable values, or None if IPOPT fails."""
    model = formulation.prefilter
    lo, hi = limits
    x = ca.SX.sym("x", len(model.names))
    num, den = model.coefficients(model.values(x))
    plants = log_t.shape[0]
    grid = ca.DM(w)
    log_f = log_abs2(*ratio(at_jw(num, grid), at_jw(den, grid)))
    # Point i * W + k: plant i at frequency k.
    g = ca.repmat(log_f, plants, 1) + ca.DM(log_t.ravel())
    nlp = {"x": x, "f": x[0], "g": g}
    solver = ca.nlpsol("prefilter", "ipopt", nlp, formulation.options.search.ipopt)
    lbx, ubx = model.bounds()
    solution = solver(x0=start, lbx=lbx, ubx=ubx, lbg=np.tile(lo, plants), ubg=np.tile(hi, plants))
    return model.values(np.array(solution["x"]).ravel()) if succeeded(solver) else None
