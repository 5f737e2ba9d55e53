"""Figures of a QFT design, after the seed paper's Figs. 4-11, written as PNG files.

- :func:`nichols_templates`: plant templates on the Nichols chart (Fig. 4);
- :func:`nichols_bounds`: bounds per design frequency (Figs. 5-6), optionally with the shaped
  nominal loop over them (Fig. 7);
- :func:`validation`: closed-loop magnitudes of sampled plants against every spec (Figs. 10-11);
- :func:`step_responses`: unit-step responses of the corner plants (Figs. 8-9);
- :func:`design_figures`: all of them for one loop and design, into a folder;
- :func:`method_steps`, :func:`bench_summary`: every design of a benchmark at the corners, and
  bars of its summary (``tuner bench``).

matplotlib is imported inside the functions (importing this module stays cheap) and drives the
Agg canvas directly, without pyplot's global state. Every file is written atomically: drawn into
memory, saved to a temporary file in the target folder (created if missing), then renamed over the
target, so a failure leaves no partial file.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tuner import settings
from tuner.errors import SpecError
from tuner.spec.specs import MAGNITUDE_KINDS

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from tuner.designs import Design
    from tuner.lti.response import LoopResponse
    from tuner.qft_charts.bounds import Bound
    from tuner.qft_charts.templates import Templates
    from tuner.robot.simulate import Case
    from tuner.spec.plant import Samples
    from tuner.spec.problem import Loop

#: Depth (dB) of the magnitude axes of :func:`validation` below their highest curve.
_DB_RANGE = 100.0
#: Titles of the magnitude spec panels of :func:`validation`.
_SPEC_TITLES = {
    "stability": "Robust stability",
    "sensitivity": "Sensitivity",
    "input_disturbance": "Input disturbance rejection",
    "control_effort": "Control effort",
}


# --- Nichols charts ---------------------------------------------------------------------------


def nichols_templates(templates: Templates, path: str | Path, *, title: str | None = None) -> Path:
    """Draw the templates on the Nichols chart, one colour per design frequency (Fig. 4).

    Parameters
    ----------
    templates
        The templates (:func:`tuner.freq.templates.templates`).
    path
        The PNG file to write.
    title
        Figure title (default: "Plant templates" and the number of parameter points).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    fig, (ax,) = _figure(1)
    phase, mag = templates.phase_deg(), templates.magnitude_db()
    colours = _colours(templates.w.size)
    for k, w in enumerate(templates.w):
        ax.scatter(phase[:, k], mag[:, k], s=7, color=colours[k], label=f"{w:.3g} rad/s")
    ax.plot(
        phase[0],
        mag[0],
        linestyle="none",
        marker="o",
        markersize=6,
        markerfacecolor="white",
        markeredgecolor="black",
        label="nominal plant",
    )
    ax.set_xlabel("Phase (deg)")
    ax.set_ylabel("Magnitude (dB)")
    ax.set_title(title or f"Plant templates ({len(templates.samples)} parameter points)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="best", ncol=2 if templates.w.size > 6 else 1)
    return _save(fig, path)


def nichols_bounds(
    bounds_by_w: Mapping[float, Sequence[Bound]],
    path: str | Path,
    loop_nominal: tuple[np.ndarray, np.ndarray] | None = None,
    *,
    title: str | None = None,
) -> Path:
    """Draw the bound of every design frequency on the Nichols chart (Figs. 5-7).

    Each frequency's bounds are combined (:func:`tuner.freq.bounds.intersect`) and drawn in one
    colour: the upper edge of the forbidden region solid (the loop must pass above it), the lower
    edge dashed (or below it). With ``loop_nominal`` the nominal loop is drawn over the bounds
    with the design frequencies marked on it, the bounds repeated every 360 degrees across the
    loop's phase range.

    Parameters
    ----------
    bounds_by_w
        Design frequency -> its bounds (:func:`tuner.freq.bounds.bounds`).
    path
        The PNG file to write.
    loop_nominal
        ``(w, L0)``: increasing frequencies (rad/s) and the nominal loop ``P0(jw) C(jw)`` there.
    title
        Figure title.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    from tuner.qft_charts.bounds import intersect

    keys = sorted(float(w) for w in bounds_by_w)
    colours = dict(zip(keys, _colours(len(keys)), strict=True))
    composites = {float(w): intersect(list(b)) for w, b in bounds_by_w.items() if b}
    fig, (ax,) = _figure(1)
    curve = _nominal_curve(loop_nominal) if loop_nominal is not None else None
    shifts = _phase_shifts(curve[1] if curve is not None else None)
    finite = []
    for w, bound in sorted(composites.items()):
        for shift in shifts:
            _draw_bound(
                ax, bound, shift, colours[w], f"{w:.3g} rad/s" if shift == shifts[0] else None
            )
        finite.extend(v[np.isfinite(v)] for v in (bound.lower, bound.upper))
    if curve is not None:
        finite.append(_draw_nominal(ax, curve, colours))
    ax.plot(
        [-180.0 + s for s in shifts],
        [0.0] * len(shifts),
        "r+",
        markersize=10,
        label="critical point",
    )
    _style_nichols(ax, np.concatenate(finite) if finite else np.zeros(0), shifts)
    ax.plot([], [], color="grey", label="upper edge (stay above)")
    ax.plot([], [], color="grey", linestyle="--", label="lower edge (stay below)")
    ax.set_title(title or ("Nominal loop over its bounds" if curve else "QFT bounds"))
    ax.legend(fontsize="small", loc="best", ncol=2)
    return _save(fig, path)


def _draw_bound(ax: Axes, bound: Bound, shift: float, colour: Any, label: str | None) -> None:
    """Upper edge solid, lower edge dashed, closed by vertical dashes where a closed forbidden
    region (both edges finite) begins or ends."""
    phase = bound.phase + shift
    ax.plot(phase, _finite(bound.upper), color=colour, linewidth=1.4, label=label)
    ax.plot(phase, _finite(bound.lower), color=colour, linewidth=1.1, linestyle="--")
    forbidden = np.concatenate([[False], bound.forbidden, [False]])
    ends = forbidden[1:-1] & ~(forbidden[:-2] & forbidden[2:])
    ends &= np.isfinite(bound.lower) & np.isfinite(bound.upper)
    ax.vlines(
        phase[ends],
        bound.lower[ends],
        bound.upper[ends],
        colors=[colour],
        linewidth=1.1,
        linestyles="--",
    )


def _nominal_curve(loop_nominal: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, ...]:
    """``(w, phase_deg, magnitude_db)`` of the nominal loop, phase unwrapped along w and
    shifted by a multiple of 360 so that it starts in (-360, 0]."""
    w, value = (np.asarray(x) for x in loop_nominal)
    if w.ndim != 1 or value.shape != w.shape or w.size < 2:
        raise SpecError(
            "loop_nominal must be (w, L0) of one length >= 2",
            got={"w": w.shape, "L0": value.shape},
        )
    phase = np.degrees(np.unwrap(np.angle(value)))
    phase -= 360.0 * np.ceil(phase[0] / 360.0)
    with np.errstate(divide="ignore"):
        return w, phase, 20.0 * np.log10(np.abs(value))


def _phase_shifts(phase: np.ndarray | None) -> list[float]:
    """Multiples of 360 by which the [-360, 0] bounds repeat to cover the loop's phases."""
    if phase is None or phase.size == 0:
        return [0.0]
    low = np.floor(np.nanmin(phase) / 360.0) + 1
    high = np.ceil(np.nanmax(phase) / 360.0)
    return [360.0 * k for k in range(int(min(low, 0)), int(max(high, 0)) + 1)]


def _draw_nominal(ax: Axes, curve: tuple[np.ndarray, ...], colours: dict) -> np.ndarray:
    """The nominal loop with the design frequencies marked; returns the marked magnitudes."""
    w, phase, mag = curve
    ax.plot(phase, mag, color="black", linewidth=1.5, label="nominal loop L0")
    marked = [x for x in colours if w[0] <= x <= w[-1]]
    log_w = np.log(w)
    at_phase = np.interp(np.log(marked), log_w, phase)
    at_mag = np.interp(np.log(marked), log_w, mag)
    for x, p, m in zip(marked, at_phase, at_mag, strict=True):
        ax.plot(p, m, marker="o", markersize=7, color=colours[x], markeredgecolor="black")
        ax.annotate(f"{x:.3g}", (p, m), textcoords="offset points", xytext=(5, 4), fontsize=7)
    return at_mag


def _style_nichols(ax: Axes, values: np.ndarray, shifts: list[float]) -> None:
    """Axes, limits (every finite bound edge and marked point, padded) and the phase ticks."""
    if values.size:
        low, high = float(values.min()), float(values.max())
        pad = max(5.0, 0.1 * (high - low))
        ax.set_ylim(low - pad, high + pad)
    ax.set_xlim(-360.0 + min(shifts), max(shifts))
    # 45-degree ticks on the [-360, 0] chart, coarser when the bounds repeat.
    step = {1: 45.0, 2: 90.0}.get(len(shifts), 180.0)
    ax.set_xticks(np.arange(-360.0 + min(shifts), max(shifts) + 1.0, step))
    ax.tick_params(axis="x", labelsize=8)
    ax.set_xlabel("Open-loop phase (deg)")
    ax.set_ylabel("Open-loop magnitude (dB)")
    ax.grid(True, alpha=0.3)


def _finite(values: np.ndarray) -> np.ndarray:
    """Infinite bound edges are not drawn."""
    return np.where(np.isfinite(values), values, np.nan)


# --- validation over the family -------------------------------------------------------------


def validation(
    loop: Loop, design: Design, path: str | Path, samples: Samples | None = None
) -> Path:
    """Closed-loop magnitudes of sampled plants against every QFT spec (Figs. 10-11).

    One panel per magnitude spec (the spec's closed-loop function for every sample against its
    bound, within its band) and one for tracking (``|F T|`` against ``T_L`` and ``T_U``), over a
    log grid spanning decades around the family's crossovers and every band edge.

    Parameters
    ----------
    loop
        The loop and its specs.
    design
        The controller (and prefilter) to validate.
    path
        The PNG file to write.
    samples
        Plant parameter points (default: nominal, corners, edges and
        ``settings.PLOT_RANDOM_SAMPLES`` seeded random points).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    from tuner.lti.response import LoopResponse

    if samples is None:
        samples = loop.plant.dense(settings.PLOT_RANDOM_SAMPLES, settings.PLOT_SEED)
    plant = loop.plant.evaluate(samples)
    w = _validation_grid(loop, design, plant)
    response = LoopResponse.of(plant, design.controller, design.prefilter, w)
    specs = list(loop.qft.magnitudes)
    panels = len(specs) + (loop.qft.tracking is not None)
    fig, axes = _figure(max(1, panels), height=3.0 * max(1, panels) + 0.8)
    for ax, spec in zip(axes, specs, strict=False):
        _magnitude_panel(ax, spec, response, w)
    if loop.qft.tracking is not None:
        _tracking_panel(axes[len(specs)], loop.qft.tracking, response, w)
    if panels == 0:
        _curves(axes[0], w, np.abs(response.T), "|L/(1+L)| (no QFT specs)")
        _db_limits(axes[0], _db(np.abs(response.T)))
    axes[-1].set_xlabel("Frequency (rad/s)")
    fig.suptitle(f"{loop.name}: validation of {design.method} over {len(samples)} plants")
    return _save(fig, path)


def _validation_grid(loop: Loop, design: Design, plant: Any) -> np.ndarray:
    """Log grid around the family's crossovers, widened to every finite band edge."""
    from tuner.lti.grid import crossovers, dense_grid, log_grid
    from tuner.lti.response import LoopResponse

    coarse = log_grid(*settings.PLOT_COARSE_GRID)
    gain = LoopResponse.of(plant, design.controller, None, coarse).L
    cross = crossovers(np.broadcast_to(gain, (plant.rows, coarse.size)), coarse)
    cross = cross[np.isfinite(cross)]
    low, high = (cross.min(), cross.max()) if cross.size else (1.0, 1.0)
    bands = [spec.band for spec in loop.qft.magnitudes]
    if loop.qft.tracking is not None:
        bands.append(loop.qft.tracking.band)
    edges = tuple(x for band in bands for x in (band.low, band.high))
    return dense_grid(
        low,
        high,
        decades=settings.PLOT_DECADES_AROUND_CROSSOVER,
        points=settings.PLOT_FREQ_POINTS,
        include=edges,
    )


def _magnitude_panel(ax: Axes, spec: Any, response: LoopResponse, w: np.ndarray) -> None:
    with np.errstate(divide="ignore", invalid="ignore"):
        value = {
            "stability": response.T,
            "sensitivity": response.S,
            "input_disturbance": response.P * response.S,
            "control_effort": response.C * response.S,
        }[spec.kind]
    value = np.abs(np.broadcast_to(value, response.P.shape))
    _curves(ax, w, value, MAGNITUDE_KINDS[spec.kind])
    limit = np.where(spec.band.mask(w), spec.limit(w), np.nan)
    ax.plot(w, _db(limit), color="red", linestyle="--", linewidth=1.6, label="bound")
    _mark_worst(ax, w, value, _db(limit[None, :] / value), "worst margin")
    _shade_outside(ax, spec.band, w)
    _db_limits(ax, _db(value), _db(limit))
    limit_text = f"|{spec.bound.text}|" if spec.bound.has_s else spec.bound.text
    ax.set_title(f"{_SPEC_TITLES[spec.kind]}: {MAGNITUDE_KINDS[spec.kind]} <= {limit_text}")
    ax.legend(fontsize="small", loc="best")


def _tracking_panel(ax: Axes, tracking: Any, response: LoopResponse, w: np.ndarray) -> None:
    from tuner.spec.specs import magnitude

    value = np.abs(np.broadcast_to(response.F * response.T, response.P.shape))
    _curves(ax, w, value, "|F L/(1+L)|")
    inside = tracking.band.mask(w)
    limits = {}
    for expression, name, style in ((tracking.upper, "T_U", "--"), (tracking.lower, "T_L", ":")):
        limits[name] = magnitude(expression, w)
        ax.plot(
            w,
            _db(limits[name]),
            color="red",
            linestyle=style,
            linewidth=1.6,
            label=f"{name} = {expression.text}",
        )
    band_only = np.where(inside, 1.0, np.nan)[None, :]
    _mark_worst(ax, w, value, _db(limits["T_U"] / value) * band_only, "worst margin to T_U")
    _mark_worst(ax, w, value, _db(value / limits["T_L"]) * band_only, "worst margin to T_L", "k+")
    _shade_outside(ax, tracking.band, w)
    _db_limits(ax, _db(value), _db(limits["T_U"]))
    ax.set_title("Tracking: |T_L| <= |F L/(1+L)| <= |T_U|")
    ax.legend(fontsize="small", loc="best")


def _mark_worst(
    ax: Axes, w: np.ndarray, value: np.ndarray, margin: np.ndarray, text: str, marker: str = "kx"
) -> None:
    """Mark the sample and frequency of the least margin (dB) with its value in the legend."""
    margin = np.where(np.isfinite(margin), margin, np.nan)
    if np.all(np.isnan(margin)):
        return
    i, k = np.unravel_index(np.nanargmin(margin), margin.shape)
    ax.plot(
        w[k],
        _db(value[i, k]),
        marker,
        markersize=9,
        label=f"{text} {margin[i, k]:.3g} dB at {w[k]:.3g} rad/s",
    )


def _curves(ax: Axes, w: np.ndarray, value: np.ndarray, label: str) -> None:
    """Every sample's curve (thin), the nominal (first sample) bold, on a log-frequency axis."""
    mag = _db(value)
    ax.semilogx(w, mag[1:].T, color="tab:blue", linewidth=0.5, alpha=0.35)
    ax.semilogx(w, mag[0], color="black", linewidth=1.4, label=f"{label}, nominal")
    ax.plot([], [], color="tab:blue", linewidth=0.8, label=f"{label}, {len(mag)} plants")
    ax.set_ylabel("Magnitude (dB)")
    ax.grid(True, which="both", alpha=0.3)


def _db_limits(ax: Axes, *arrays: np.ndarray) -> None:
    """Magnitude limits over every finite value drawn, at most ``_DB_RANGE`` dB deep."""
    values = np.concatenate([np.ravel(a) for a in arrays])
    values = values[np.isfinite(values)]
    if values.size:
        top = float(values.max())
        ax.set_ylim(max(float(values.min()), top - _DB_RANGE) - 5.0, top + 5.0)


def _shade_outside(ax: Axes, band: Any, w: np.ndarray) -> None:
    """Grey out the frequencies where the spec does not apply."""
    if band.low > w[0]:
        ax.axvspan(w[0], band.low, color="grey", alpha=0.12, linewidth=0)
    if band.high < w[-1]:
        ax.axvspan(
            band.high, w[-1], color="grey", alpha=0.12, linewidth=0, label="outside the spec's band"
        )


# --- step responses ----------------------------------------------------------------------


def step_responses(loop: Loop, design: Design, path: str | Path) -> Path:
    """Unit-step responses of the corner plants, the prefiltered reference and the tracking
    models ``T_L``, ``T_U`` (Figs. 8-9), exact samples (:func:`tuner.evaluate.step_responses`).

    Parameters
    ----------
    loop
        The loop (its box corners and ``[evaluate] horizon``).
    design
        The controller (and prefilter).
    path
        The PNG file to write.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    corners = loop.plant.corners()
    t = np.linspace(0.0, loop.evaluate.horizon, settings.PLOT_STEP_POINTS)
    y, stable = _plant_steps(loop.plant.evaluate(corners), design, t)
    fig, (ax,) = _figure(1)
    for i in np.flatnonzero(stable):
        point = ", ".join(f"{k}={v:.4g}" for k, v in corners.point(int(i)).items())
        ax.plot(t, y[i], linewidth=1.3, label=point or "plant")
    reference = _reference(design, t)
    ax.plot(
        t,
        reference,
        color="black",
        linestyle="--",
        linewidth=1.4,
        label="reference F r" if design.prefilter is not None else "reference r",
    )
    for (name, response), style in zip(_tracking_models(loop, t), ("-.", ":"), strict=False):
        ax.plot(t, response, color="grey", linestyle=style, linewidth=1.4, label=f"{name} step")
    unstable = int(np.count_nonzero(~stable))
    note = f" ({unstable} unstable corner(s) not drawn)" if unstable else ""
    ax.set_title(f"{loop.name}: unit-step responses at the corners, {design.method}{note}")
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("Output y(t)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="best")
    return _save(fig, path)


def _plant_steps(plant: Any, design: Design, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit-step outputs of the closed loop at every plant of a batch (rows of NaN where it is
    unstable, not drawn) and which are stable."""
    from tuner.lti import poly
    from tuner.scoring import evaluate

    closed = evaluate.closed_loop(plant, design)
    stable = closed.well_posed & poly.hurwitz(closed.den)
    y = np.full((stable.size, t.size), np.nan)
    if np.any(stable):
        y[stable] = evaluate.step_responses(closed.den[stable], [closed.output[stable]], t)[:, 0]
    return y, stable


def _reference(design: Design, t: np.ndarray) -> np.ndarray:
    """The prefiltered unit step ``F r`` (or the step itself without a prefilter)."""
    if design.prefilter is None:
        return np.ones_like(t)
    return _step(np.array(design.prefilter.num), np.array(design.prefilter.den), t)


def _tracking_models(loop: Loop, t: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Step responses of ``T_L`` and ``T_U`` where they are proper and delay-free."""
    tracking = loop.qft.tracking
    if tracking is None:
        return []
    found = []
    for name, expression in (("T_U", tracking.upper), ("T_L", tracking.lower)):
        value = expression.evaluate()
        if np.any(value.delay != 0) or value.num.shape[1] > value.den.shape[1]:
            continue
        found.append((name, _step(value.num[0], value.den[0], t)))
    return found


def _step(num: np.ndarray, den: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Unit-step response of one proper ``num/den`` (a constant gain needs no realisation)."""
    from tuner.scoring import evaluate

    if den.size == 1:
        return np.full_like(t, num[-1] / den[0])
    return evaluate.step_responses(den[None, :], [num[None, :]], t)[0, 0]


# --- benchmark figures (tuner bench) -------------------------------------------------------


def method_steps(loop: Loop, designs: Mapping[str, Design], path: str | Path) -> Path:
    """Unit-step responses of every design at every corner of the box, one panel per corner,
    with the tracking models ``T_L``, ``T_U`` (the paper's Figs. 8-9, all methods at once).

    Parameters
    ----------
    loop
        The loop (its box corners and ``[evaluate] horizon``).
    designs
        Label -> design, drawn in this order.
    path
        The PNG file to write.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    corners = loop.plant.corners()
    plant = loop.plant.evaluate(corners)
    t = np.linspace(0.0, loop.evaluate.horizon, settings.PLOT_STEP_POINTS)
    fig, axes = _figure(len(corners), height=2.6 * len(corners) + 0.8)
    colours = _colours(len(designs))
    models = _tracking_models(loop, t)
    for (label, design), colour in zip(designs.items(), colours, strict=True):
        y, stable = _plant_steps(plant, design, t)
        for i, ax in enumerate(axes):
            text = label if stable[i] else f"{label} (unstable, not drawn)"
            ax.plot(t, y[i], color=colour, linewidth=1.4, label=text)
    for i, ax in enumerate(axes):
        for (name, response), style in zip(models, ("-.", ":"), strict=False):
            ax.plot(t, response, color="grey", linestyle=style, linewidth=1.2, label=f"{name} step")
        point = ", ".join(f"{k} = {v:.4g}" for k, v in corners.point(i).items())
        ax.set_title(point or "plant", fontsize="medium")
        ax.set_ylabel("y(t)")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small", loc="lower right")
    axes[-1].set_xlabel("Time (s)")
    fig.suptitle(f"{loop.name}: unit-step responses at the corners")
    return _save(fig, path)


#: Panels of :func:`bench_summary`: title and the path of the value in a benchmark record.
_SUMMARY_PANELS = (
    ("worst IAE of r - y (corners and random plants)", ("tracking", "worst", "iae")),
    ("worst ITAE of r - y", ("tracking", "worst", "itae")),
    ("peak control effort |u|", ("worst", "peak_effort")),
    ("peak |S| over the certificate's plants", ("loop_margins", "peak_sensitivity", "value")),
)


def bench_summary(records: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """Grouped bars of the benchmark's key quantities: one panel per quantity, loops along the
    axis, one bar per design (log scale where a panel spans a decade; a missing or non-finite
    value leaves a gap).

    Parameters
    ----------
    records
        Benchmark records (:func:`tuner.bench.run`); those without scores are left out.
    path
        The PNG file to write.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    scored = [r for r in records if "worst" in r]
    loops = list(dict.fromkeys(r["loop"] for r in scored))
    labels = list(dict.fromkeys(r["design"] for r in scored))
    fig, axes = _figure(len(_SUMMARY_PANELS), height=2.6 * len(_SUMMARY_PANELS) + 0.8)
    width = 0.8 / max(len(labels), 1)
    for ax, (title, keys) in zip(axes, _SUMMARY_PANELS, strict=True):
        drawn = []
        for j, (label, colour) in enumerate(zip(labels, _colours(len(labels)), strict=True)):
            values = [_record_value(scored, loop, label, keys) for loop in loops]
            x = np.arange(len(loops)) + (j - (len(labels) - 1) / 2) * width
            ax.bar(x, values, width=width, color=colour, label=label)
            drawn += values
        finite = np.array(drawn)[np.isfinite(drawn)]
        # A log axis where the values span a decade or more (else it only blurs the ticks).
        if finite.size and finite.max() >= 10 * finite.min():
            ax.set_yscale("log")
        ax.set_xticks(np.arange(len(loops)), loops)
        ax.set_title(title, fontsize="medium")
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].legend(fontsize="small", loc="best", ncol=min(len(labels), 4))
    fig.suptitle("Benchmark summary (lower is better)")
    return _save(fig, path)


def _record_value(records, loop: str, label: str, keys: tuple[str, ...]) -> float:
    """The value at ``keys`` of the record of (loop, label); NaN where absent or not positive."""
    for record in records:
        if record["loop"] == loop and record["design"] == label:
            value: Any = record
            for key in keys:
                value = value.get(key) if isinstance(value, Mapping) else None
            if isinstance(value, (int, float)) and np.isfinite(value) and value > 0:
                return float(value)
    return float("nan")


# --- all figures of a design -------------------------------------------------------------

#: File names written by :func:`design_figures`, in order.
FIGURES = ("templates.png", "bounds.png", "nominal_loop.png", "validation.png", "steps.png")


def design_figures(
    loop: Loop, design: Design, folder: str | Path, frequencies: Sequence[float] | None = None
) -> list[Path]:
    """Every figure of ``design`` on ``loop``, written into ``folder`` (created if missing).

    Parameters
    ----------
    loop
        The loop and its specs.
    design
        The controller (and prefilter).
    folder
        Where the PNG files :data:`FIGURES` go.
    frequencies
        Design frequencies of the templates and bounds (rad/s). Default: the design record's
        ``design_frequencies`` (as the QFT designer writes them), else the problem's
        ``[qft] frequencies``, else ``settings.PLOT_DESIGN_POINTS`` log-spaced frequencies
        around the nominal loop's crossover (``settings.PLOT_DESIGN_DECADES``).

    Returns
    -------
    list of pathlib.Path
        The written files, in the order of :data:`FIGURES`.
    """
    from tuner.lti.grid import log_grid
    from tuner.qft_charts.bounds import bounds
    from tuner.qft_charts.templates import templates

    paths = [Path(folder) / name for name in FIGURES]
    found = templates(loop.plant, _design_frequencies(loop, design, frequencies))
    by_w = bounds(loop, found)
    dense = log_grid(float(found.w[0]) / 10.0, float(found.w[-1]) * 10.0, settings.PLOT_FREQ_POINTS)
    nominal = (dense, _nominal_loop(loop, design, dense))
    return [
        nichols_templates(found, paths[0]),
        nichols_bounds(by_w, paths[1]),
        nichols_bounds(by_w, paths[2], loop_nominal=nominal),
        validation(loop, design, paths[3]),
        step_responses(loop, design, paths[4]),
    ]


def _design_frequencies(
    loop: Loop, design: Design, frequencies: Sequence[float] | None
) -> np.ndarray:
    """The design frequencies of :func:`design_figures` (see its ``frequencies``)."""
    given = (frequencies, design.info.get("design_frequencies"), loop.qft.options.frequencies)
    for chosen in given:
        if chosen is not None and len(chosen) > 0:
            return np.asarray(chosen, dtype=float)
    from tuner.lti.grid import crossovers, log_grid

    coarse = log_grid(*settings.PLOT_COARSE_GRID)
    cross = crossovers(_nominal_loop(loop, design, coarse)[None, :], coarse)[0]
    centre = float(cross) if np.isfinite(cross) else 1.0  # no crossover: centre on 1 rad/s
    below, above = settings.PLOT_DESIGN_DECADES
    return log_grid(centre / 10**below, centre * 10**above, settings.PLOT_DESIGN_POINTS)


def _nominal_loop(loop: Loop, design: Design, w: np.ndarray) -> np.ndarray:
    """``P0(jw) C(jw)`` of the nominal plant."""
    from tuner.lti.response import freqresp

    plant = loop.plant.evaluate(loop.plant.nominal_sample())
    return (freqresp(plant, w) * freqresp(design.controller, w))[0]


# --- H∞ designs ---------------------------------------------------------------------------

#: File names written by :func:`hinf_figures`, in order.
HINF_FIGURES = ("sigma.png", "steps.png")


def hinf_figures(loop: Loop, design: Design, folder: str | Path) -> list[Path]:
    """The figures of an H∞ design: :func:`hinf_sigma` and :func:`step_responses` (the paper's
    Fig. 8), written into ``folder`` as :data:`HINF_FIGURES`."""
    paths = [Path(folder) / name for name in HINF_FIGURES]
    return [hinf_sigma(loop, design, paths[0]), step_responses(loop, design, paths[1])]


def hinf_sigma(loop: Loop, design: Design, path: str | Path) -> Path:
    """|S|, |K S| and |T| against 1/|W_S|, 1/|W_U|, 1/|W_T| (one panel per weight the loop has).

    The synthesis plant (``design.info["plant"]["parameters"]``, else the nominal) is drawn bold,
    the box corners thin: the weights bound the first, the others show what the uncertainty does.
    """
    from tuner.lti.grid import log_grid
    from tuner.lti.response import LoopResponse
    from tuner.spec.specs import magnitude

    family = loop.plant
    point = design.info.get("plant", {}).get("parameters") or dict(family.nominal)
    samples = family.points([point]).concat(family.corners())
    plant = family.evaluate(samples)
    w = log_grid(*settings.PLOT_HINF_GRID)
    response = LoopResponse.of(plant, design.controller, None, w)
    functions = {
        "WS": ("|S|", response.S),
        "WU": ("|K S|", response.C * response.S),
        "WT": ("|T|", response.T),
    }
    panels = [(name, getattr(loop.hinf, name)) for name in functions]
    panels = [(name, weight) for name, weight in panels if weight is not None]
    fig, axes = _figure(len(panels), height=2.6 * len(panels) + 0.8)
    for ax, (name, weight) in zip(axes, panels, strict=True):
        label, value = functions[name]
        mag = _db(np.abs(value))
        ax.semilogx(w, mag[1:].T, color="tab:blue", linewidth=0.5, alpha=0.5)
        ax.semilogx(w, mag[0], color="black", linewidth=1.4, label=f"{label}, synthesis plant")
        ax.plot([], [], color="tab:blue", linewidth=0.8, label=f"{label}, corners")
        ax.semilogx(
            w, -_db(magnitude(weight, w)), color="tab:red", linestyle="--", linewidth=1.3,
            label=f"1/|{name[0]}_{name[1]}|",
        )  # fmt: skip
        ax.set_ylabel("Magnitude (dB)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize="small", loc="best")
    axes[-1].set_xlabel("Frequency (rad/s)")
    gamma = design.info.get("gamma")
    note = f", achieved γ = {gamma:.4g}" if isinstance(gamma, (int, float)) else ""
    fig.suptitle(f"{loop.name}: {design.method} closed loops against the inverse weights{note}")
    return _save(fig, path)


# --- sweeps (tuner.sweep) -----------------------------------------------------------------


def sweep_history(
    trials: Sequence[Mapping[str, Any]],
    objectives: Sequence[str],
    directions: Sequence[str],
    path: str | Path,
) -> Path:
    """Optimisation history: each objective per trial (certified, uncertified), and the best
    certified value so far (single-objective sense, per objective).

    Parameters
    ----------
    trials
        Rows of :func:`tuner.sweep.rows` (``trial``, ``state``, ``certified``, one key per
        objective).
    objectives, directions
        Objective names and ``minimize`` / ``maximize``, in order.
    path
        The PNG file to write.
    """
    done = [t for t in trials if t["state"] == "complete"]
    fig, axes = _figure(len(objectives), height=2.8 * len(objectives) + 0.8)
    for ax, name, direction in zip(axes, objectives, directions, strict=True):
        for certified, marker, label in ((True, "o", "certified"), (False, "x", "not certified")):
            picked = [t for t in done if bool(t["certified"]) == certified]
            ax.plot([t["trial"] for t in picked], [_finite_or_nan(t[name]) for t in picked],
                    marker, label=label, alpha=0.8)  # fmt: skip
        best, steps = math.nan, []
        pick = min if direction == "minimize" else max
        for t in done:
            if t["certified"] and math.isfinite(_finite_or_nan(t[name])):
                best = t[name] if math.isnan(best) else pick(best, t[name])
            steps.append((t["trial"], best))
        if steps:
            ax.step(*zip(*steps, strict=True), where="post", label="best certified so far")
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("trial")
    axes[0].legend(fontsize="small", loc="best")
    fig.suptitle(f"Optimisation history ({len(done)} complete trials)")
    return _save(fig, path)


def pareto_front(
    trials: Sequence[Mapping[str, Any]],
    objectives: Sequence[str],
    front: set[int],
    path: str | Path,
) -> Path:
    """Two objectives against each other: certified and uncertified trials, the certified Pareto
    front (trial numbers ``front``) joined in order."""
    done = [t for t in trials if t["state"] == "complete"]
    x, y = objectives
    fig, (ax,) = _figure(1)
    for certified, marker, label in ((True, "o", "certified"), (False, "x", "not certified")):
        picked = [t for t in done if bool(t["certified"]) == certified and t["trial"] not in front]
        ax.plot([_finite_or_nan(t[x]) for t in picked], [_finite_or_nan(t[y]) for t in picked],
                marker, label=label, alpha=0.6)  # fmt: skip
    best = sorted((t[x], t[y], t["trial"]) for t in done if t["trial"] in front)
    if best:
        ax.plot([b[0] for b in best], [b[1] for b in best], "s-", color="C3", label="Pareto front")
        for bx, by, number in best[:_PARETO_LABELS]:  # more would only overlap
            ax.annotate(str(number), (bx, by), textcoords="offset points", xytext=(4, 4),
                        fontsize="x-small")  # fmt: skip
    # Log axes where the values span a decade or more (the front is then not squashed).
    for name, set_scale in ((x, ax.set_xscale), (y, ax.set_yscale)):
        values = np.array([_finite_or_nan(t[name]) for t in done])
        values = values[np.isfinite(values) & (values > 0)]
        if values.size and values.max() >= 10 * values.min():
            set_scale("log")
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="best")
    ax.set_title(f"Pareto front of the certified designs ({len(best)} of {len(done)} trials)")
    return _save(fig, path)


#: Pareto-front points labelled with their trial numbers in :func:`pareto_front`, at most.
_PARETO_LABELS = 8


def _finite_or_nan(value: Any) -> float:
    """``value`` as a float, NaN (not drawn) where missing or infinite."""
    if isinstance(value, (int, float)) and math.isfinite(value):
        return float(value)
    return math.nan


# --- figures and files --------------------------------------------------------------------


def _figure(rows: int, *, height: float | None = None) -> tuple[Figure, list[Axes]]:
    """A figure on the Agg canvas (no pyplot state) with ``rows`` stacked axes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    width, default_height = settings.PLOT_SIZE
    fig = Figure(
        figsize=(width, height or default_height), dpi=settings.PLOT_DPI, layout="constrained"
    )
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, squeeze=False)[:, 0]
    return fig, list(axes)


def _colours(count: int) -> list[Any]:
    """One colour per design frequency, low to high."""
    from matplotlib import colormaps

    return list(colormaps["viridis"](np.linspace(0.0, 0.9, max(count, 1))))[:count]


def _db(value: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return 20.0 * np.log10(value)


def _save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG to ``path`` atomically (temporary file in the same folder, renamed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as stream:
            fig.savefig(stream, format="png")
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


# --- robot validation (tuner.robot.simulate) ---------------------------------------------------


def robot_case(case: Case, path: str | Path, *, robot: str = "robot") -> Path:
    """Joint trajectories, errors and voltages of one nonlinear validation case.

    Three panels, one colour per joint: the move ``q - q(0)`` with the prefiltered reference
    ``F r`` (dotted), the error ``e = F r - q`` and the applied (clipped) voltage. Where
    the case has a linear-model run, its curves are dashed beside the nonlinear ones.

    Parameters
    ----------
    case
        A case of :func:`tuner.robot.simulate.validate`.
    path
        The PNG file to write.
    robot
        The robot's name, for the title.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    run, linear = case.nonlinear, case.linear
    joints = [row["joint"] for row in case.nonlinear_scores]
    fig, axes = _figure(3, height=9.0)
    colours = _colours(len(joints))
    start = run.q[:, :1]
    for k, (joint, colour) in enumerate(zip(joints, colours, strict=True)):
        label = f"joint {joint}"
        axes[0].plot(run.t, run.q[k] - start[k], color=colour, linewidth=1.4, label=label)
        axes[0].plot(run.t, run.error[k] + run.q[k] - start[k], color=colour, linestyle=":")
        axes[1].plot(run.t, run.error[k], color=colour, linewidth=1.4, label=label)
        axes[2].plot(run.t, run.voltage[k], color=colour, linewidth=1.2, label=label)
        if linear is not None:
            axes[0].plot(linear.t, linear.q[k] - start[k], color=colour, linestyle="--")
            axes[1].plot(linear.t, linear.error[k], color=colour, linestyle="--")
    ylabels = ("q - q(0) (rad)", "error F r - q (rad)", "voltage (V)")
    for ax, ylabel in zip(axes, ylabels, strict=True):
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    axes[2].set_xlabel("Time (s)")
    note = " (dashed: linear nominal model; dotted: F r)" if linear is not None else ""
    axes[0].set_title(f"{robot}: {case.scenario.name} ({case.scenario.kind}){note}")
    axes[0].legend(fontsize="small", loc="best", ncol=min(len(joints), 3))
    peak = float(np.nanmax(np.abs(run.voltage)))
    axes[2].set_title(f"applied voltage (peak {peak:.3g} V)", fontsize="medium")
    return _save(fig, path)
