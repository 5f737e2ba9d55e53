"""QFT templates: the plant family's frequency responses at the design frequencies.

A template at frequency w is the set ``{P(jw, p) : p in the box}``, represented by the responses
of a finite set of parameter points: the nominal point first, then a box grid (which fills the
template) and points along every edge of the box (where, for the usual rational families, the
template's boundary lies), then any extra points the caller supplies, without repeats.

Phases are made continuous across the family and along frequency: the nominal phase is tracked
continuously from w -> 0 (factor by factor, see :func:`continuous_phase`) and every other point
adds ``angle(P/P0)`` in (-180, 180], so a template never splits at the +-180 degree cut.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from tuner import settings
from tuner.errors import SpecError
from tuner.lti import poly
from tuner.lti.response import freqresp
from tuner.lti.tf import Rational
from tuner.spec.plant import Samples, UncertainPlant


@dataclass(frozen=True, eq=False)
class Templates:
    """Plant templates at the design frequencies.

    Attributes
    ----------
    w
        ``(K,)`` design frequencies in rad/s, increasing.
    samples
        The ``N`` parameter points of the template, nominal first.
    values
        ``(N, K)`` complex ``P(jw)`` of every point at every design frequency.
    nominal
        ``(K,)`` complex ``P0(jw)`` of the plant's nominal point (row 0 of ``values``).
    nominal_phase
        ``(K,)`` continuous phase of ``P0(jw)`` in degrees (see :func:`continuous_phase`); when
        absent, the nominal phase is unwrapped along ``w`` instead.
    """

    w: np.ndarray
    samples: Samples
    values: np.ndarray
    nominal: np.ndarray
    nominal_phase: np.ndarray | None = None

    def magnitude_db(self) -> np.ndarray:
        """``20 log10 |P(jw)|``, shape ``(N, K)``."""
        with np.errstate(divide="ignore"):
            return 20.0 * np.log10(np.abs(self.values))

    def phase_deg(self) -> np.ndarray:
        """Phase of ``P(jw)`` in degrees, shape ``(N, K)``, continuous across the family.

        The nominal phase (continuous along w) plus ``angle(P/P0)`` wrapped into (-180, 180].
        """
        if self.nominal_phase is not None:
            base = np.asarray(self.nominal_phase, dtype=float)
        else:
            base = np.degrees(np.unwrap(np.angle(self.nominal)))
        relative = wrap_180(np.degrees(np.angle(self.values / self.nominal[None, :])))
        return base[None, :] + relative


def templates(
    plant: UncertainPlant,
    w: ArrayLike,
    *,
    grid_points: int = settings.TEMPLATE_GRID_POINTS,
    edge_points: int = settings.TEMPLATE_EDGE_POINTS,
    extra: Samples | None = None,
) -> Templates:
    """The templates of ``plant`` at the design frequencies ``w``.

    Parameters
    ----------
    plant
        The plant family.
    w
        Design frequencies in rad/s: finite and positive; they are sorted and repeats dropped.
    grid_points
        Points per uncertain axis of the box grid (at least 1).
    edge_points
        Points along every edge of the box, corners included (at least 2).
    extra
        Further parameter points (e.g. worst cases found by a certificate), over the plant's
        parameter names.

    Returns
    -------
    Templates
        Samples nominal first, then grid, edges and ``extra``, de-duplicated.

    Raises
    ------
    SpecError
        On bad frequencies or counts, ``extra`` over other parameter names, a response that is
        not finite at a design frequency (a pole on the imaginary axis), or a nominal response
        that is zero there (a template is drawn relative to it).
    """
    w = _frequencies(w)
    samples = plant.nominal_sample().concat(plant.grid(grid_points), plant.edges(edge_points))
    if extra is not None:
        samples = samples.concat(extra)
    samples = samples.unique()
    rational = plant.evaluate(samples)
    values = np.broadcast_to(freqresp(rational, w), (len(samples), w.size)).copy()
    if not np.all(np.isfinite(values)):
        i, k = np.argwhere(~np.isfinite(values))[0]
        raise SpecError(
            f"the plant's response is not finite at the design frequency {w[k]:g} rad/s",
            got=samples.point(int(i)),
        )
    nominal = values[0].copy()
    if np.any(nominal == 0.0):
        k = int(np.argmax(nominal == 0.0))
        raise SpecError(f"the nominal plant is zero at the design frequency {w[k]:g} rad/s")
    phase = continuous_phase(plant.evaluate(plant.nominal_sample()), w, nominal)
    for array in (w, values, nominal, phase):
        array.setflags(write=False)
    return Templates(w, samples, values, nominal, phase)


def continuous_phase(
    system: Rational, w: np.ndarray, value: np.ndarray | None = None
) -> np.ndarray:
    """Phase in degrees of one rational function ``G(jw)``, continuous along w from w -> 0.

    The phase is summed factor by factor, ``G = g (s - z_1)... / (s - p_1)... exp(-tau s)``: every
    factor with a root off the imaginary axis has a phase continuous in w (left-half-plane roots
    in (-90, 90), right-half-plane roots in (90, 270)); roots on the axis contribute +-90 (the
    phase of G genuinely jumps by 180 degrees where |G| passes through 0 or infinity). A negative
    gain ``g`` contributes -180. The sum is finally corrected by the (rounding-sized) residual to
    ``angle(G(jw))``, so the result equals the true angle modulo 360 exactly.

    Parameters
    ----------
    system
        A one-row :class:`~tuner.spec.expr.Rational`.
    w
        ``(K,)`` frequencies, rad/s.
    value
        ``G(jw)`` if already computed.
    """
    num, den = system.num[0], system.den[0]
    delay = float(np.atleast_1d(system.delay)[0])
    if value is None:
        value = freqresp(system, w)[0]
    jw = 1j * np.asarray(w, dtype=float)
    gain = num[0] / den[0]
    phase = np.full(jw.shape, -180.0 if gain < 0 else 0.0)
    phase += _factor_phase(poly.roots(num[None, :])[0], jw)
    phase -= _factor_phase(poly.roots(den[None, :])[0], jw)
    phase -= np.degrees(delay * np.asarray(w, dtype=float))
    return phase + wrap_180(np.degrees(np.angle(value)) - phase)


def _factor_phase(roots: np.ndarray, jw: np.ndarray) -> np.ndarray:
    """Sum over roots r of the continuous phase of ``(jw - r)``, degrees, shape ``(K,)``.

    Each term starts (w -> 0) at the principal angle of ``-r``, so a real polynomial's factors
    start at its own sign (0 or 180 per negative root) and a conjugate pair's at 0.
    """
    if roots.size == 0:
        return np.zeros(jw.shape)
    r = roots[:, None]
    left = np.degrees(np.angle(jw[None, :] - r))
    # For Re r > 0, jw - r = -conj(jw + conj(r)) and jw + conj(r) stays in the right half plane,
    # so 180 - angle(jw + conj(r)) is continuous where angle(jw - r) would cross the cut; for
    # Im r > 0 it starts 360 above angle(-r), hence the shift.
    start = np.where(r.imag > 0.0, -180.0, 180.0)
    right = start - np.degrees(np.angle(jw[None, :] + np.conj(r)))
    return np.where(r.real > 0.0, right, left).sum(axis=0)


def wrap_180(degrees: ArrayLike) -> np.ndarray:
    """Angles wrapped into (-180, 180] degrees."""
    wrapped = 180.0 - np.mod(180.0 - np.asarray(degrees, dtype=float), 360.0)
    return wrapped


def _frequencies(w: ArrayLike) -> np.ndarray:
    try:
        array = np.asarray(w, dtype=float)
    except (TypeError, ValueError):
        raise SpecError("design frequencies must be numbers", got=w) from None
    array = np.atleast_1d(array)
    if array.ndim != 1 or array.size == 0:
        raise SpecError("design frequencies must be a non-empty 1-D array", got=w)
    if not np.all(np.isfinite(array) & (array > 0.0)):
        raise SpecError("design frequencies must be finite and > 0 rad/s", got=w)
    return np.unique(array)
