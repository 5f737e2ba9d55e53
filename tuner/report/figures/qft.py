"""Figures of a loop-shaping (QFT) design, after the seed paper's Figs. 4-11.

- :func:`nichols_templates`: plant templates on the Nichols chart (Fig. 4);
- :func:`nichols_bounds`: bounds per design frequency (Figs. 5-6), optionally with the shaped
  nominal loop over them (Fig. 7);
- :func:`validation`: closed-loop magnitudes of sampled plants against every spec (Figs. 10-11);
- :func:`step_responses`: unit-step responses of the corner plants (Figs. 8-9);
- :func:`loop_shaping`: all of them, and Bode and Nyquist over the family
  (:mod:`tuner.report.figures.loops`), into a folder, as :data:`FIGURES`.

A legend names the frequencies it is handed (a bounded selection); the others keep their colour.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tuner.report.figures import loops
from tuner.report.figures.base import colours, db, figure, save
from tuner.report.figures.data import (
    BoundCurve,
    BoundsData,
    LoopShapingData,
    MagnitudePanel,
    NominalLoop,
    StepsData,
    TemplatesData,
    ValidationData,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes

#: File names written by :func:`loop_shaping`, in order.
FIGURES = (
    "templates.png", "bounds.png", "nominal_loop.png", "validation.png", "steps.png",
    "bode.png", "nyquist.png",
)  # fmt: skip
#: Depth (dB) of the magnitude axes of :func:`validation` below their highest curve.
DB_RANGE = 100.0
#: Line styles of the tracking models' steps (``T_U``, ``T_L``), in order.
MODEL_STYLES = ("-.", ":")


def loop_shaping(data: LoopShapingData, folder: str | Path) -> list[Path]:
    """Every figure of a loop-shaping design, written into ``folder`` (created if missing).

    Returns
    -------
    list of pathlib.Path
        The written files, named and ordered as :data:`FIGURES`.
    """
    paths = [Path(folder) / name for name in FIGURES]
    return [
        nichols_templates(data.templates, paths[0]),
        nichols_bounds(data.bounds, paths[1]),
        nichols_bounds(data.nominal_loop, paths[2]),
        validation(data.validation, paths[3]),
        step_responses(data.steps, paths[4]),
        loops.bode(data.bode, paths[5]),
        loops.nyquist(data.nyquist, paths[6]),
    ]


# --- Nichols charts ---------------------------------------------------------------------------


def nichols_templates(data: TemplatesData, path: str | Path) -> Path:
    """Draw the templates on the Nichols chart, one colour per design frequency (Fig. 4).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    fig, (ax,) = figure(1)
    count = data.frequencies.size
    for k, (w, colour) in enumerate(zip(data.frequencies, colours(count), strict=True)):
        label = f"{w:.3g} rad/s" if float(w) in data.named else None
        ax.scatter(data.phase[:, k], data.magnitude[:, k], s=7, color=colour, label=label)
    ax.plot(
        data.phase[0],
        data.magnitude[0],
        linestyle="none",
        marker="o",
        markersize=6,
        markerfacecolor="white",
        markeredgecolor="black",
        label="nominal plant",
    )
    ax.set_xlabel("Phase (deg)")
    ax.set_ylabel("Magnitude (dB)")
    ax.set_title(data.title)
    ax.grid(True, alpha=0.3)
    _unnamed(ax, count - len(data.named))
    fig.legend(fontsize="small", loc="outside right upper")
    return save(fig, path)


def _unnamed(ax: Axes, count: int) -> None:
    """A legend line saying how many frequencies are drawn but not named."""
    if count > 0:
        ax.plot([], [], linestyle="none", label=f"+ {count} more frequencies\n(colours between)")


def nichols_bounds(data: BoundsData, path: str | Path) -> Path:
    """Draw the bound of every design frequency on the Nichols chart (Figs. 5-7).

    Each frequency's bound is drawn in one colour: the upper edge of the forbidden region solid
    (the loop must pass above it), the lower edge dashed (or below it), repeated at every phase
    shift. With a nominal loop, it is drawn over the bounds with the design frequencies marked.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    keys = [float(w) for w in data.frequencies]
    by_w = dict(zip(keys, colours(len(keys)), strict=True))
    shifts = list(data.shifts)
    fig, (ax,) = figure(1)
    finite = []
    for bound in data.bounds:
        for shift in shifts:
            named = shift == shifts[0] and bound.frequency in data.named
            label = f"{bound.frequency:.3g} rad/s" if named else None
            _draw_bound(ax, bound, shift, by_w[bound.frequency], label)
        finite.extend(v[np.isfinite(v)] for v in (bound.lower, bound.upper))
    _unnamed(ax, len(data.bounds) - len(data.named))
    if data.nominal is not None:
        finite.append(_draw_nominal(ax, data.nominal, by_w))
    ax.plot(
        [-180.0 + s for s in shifts],
        [0.0] * len(shifts),
        "r+",
        markersize=10,
        label="critical point",
    )
    _style_nichols(ax, np.concatenate(finite) if finite else np.zeros(0), shifts, data.window)
    ax.plot([], [], color="grey", label="upper edge (stay above)")
    ax.plot([], [], color="grey", linestyle="--", label="lower edge (stay below)")
    ax.set_title(data.title)
    fig.legend(fontsize="small", loc="outside right upper")
    return save(fig, path)


def _draw_bound(ax: Axes, bound: BoundCurve, shift: float, colour: Any, label: str | None) -> None:
    """Upper edge solid, lower edge dashed, closed by vertical dashes where a closed forbidden
    region (both edges finite) begins or ends."""
    phase = bound.phase + shift
    ax.plot(phase, _finite(bound.upper), color=colour, linewidth=1.4, label=label)
    ax.plot(phase, _finite(bound.lower), color=colour, linewidth=1.1, linestyle="--")
    forbidden = np.concatenate([[False], ~np.isnan(bound.lower), [False]])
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


def _draw_nominal(ax: Axes, nominal: NominalLoop, by_w: dict[float, Any]) -> np.ndarray:
    """The nominal loop with the design frequencies marked, the labelled ones written beside
    their mark (rad/s); returns the marked magnitudes."""
    ax.plot(nominal.phase, nominal.magnitude, color="black", linewidth=1.5, label="nominal loop L0")
    for mark in nominal.marks:
        colour = by_w[mark.frequency]
        ax.plot(mark.phase, mark.magnitude, marker="o", markersize=7, color=colour,
                markeredgecolor="black")  # fmt: skip
        if mark.labelled:
            ax.annotate(f"{mark.frequency:.3g}", (mark.phase, mark.magnitude),
                        textcoords="offset points", xytext=(6, 4), fontsize=7,
                        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none",
                              "alpha": 0.7})  # fmt: skip
    ax.plot([], [], linestyle="none", marker="o", color="white", markeredgecolor="black",
            label="design frequencies (rad/s)")  # fmt: skip
    return np.array([mark.magnitude for mark in nominal.marks])


def _style_nichols(
    ax: Axes, values: np.ndarray, shifts: list[float],
    window: tuple[tuple[float, float], tuple[float, float]] | None,
) -> None:  # fmt: skip
    """Axes, limits (the ``window``, else every finite bound edge and marked point, padded, over
    the bounds' copies) and the phase ticks."""
    if window is not None:
        (left, right), (bottom, top) = window
        ax.set_ylim(bottom, top)
    else:
        left, right = -360.0 + min(shifts), max(shifts)
        if values.size:
            low, high = float(values.min()), float(values.max())
            pad = max(5.0, 0.1 * (high - low))
            ax.set_ylim(low - pad, high + pad)
    ax.set_xlim(left, right)
    # 45-degree ticks over one turn, coarser over more.
    step = 45.0 if right - left <= 360.0 else 90.0 if right - left <= 720.0 else 180.0
    ax.set_xticks(np.arange(step * np.ceil(left / step), right + 1.0, step))
    ax.tick_params(axis="x", labelsize=8)
    ax.set_xlabel("Open-loop phase (deg)")
    ax.set_ylabel("Open-loop magnitude (dB)")
    ax.grid(True, alpha=0.3)


def _finite(values: np.ndarray) -> np.ndarray:
    """Infinite bound edges are not drawn."""
    return np.where(np.isfinite(values), values, np.nan)


# --- validation over the family ---------------------------------------------------------------


def validation(data: ValidationData, path: str | Path) -> Path:
    """Closed-loop magnitudes of sampled plants against every spec (Figs. 10-11): one panel per
    spec, the nominal bold, each limit red, the least margins marked, the frequencies outside a
    spec's band greyed.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    count = len(data.panels)
    fig, axes = figure(count, height=3.0 * count + 0.8)
    for ax, panel in zip(axes, data.panels, strict=True):
        _magnitude_panel(ax, panel, data.frequencies)
    axes[-1].set_xlabel("Frequency (rad/s)")
    fig.suptitle(data.title)
    return save(fig, path)


def _magnitude_panel(ax: Axes, panel: MagnitudePanel, w: np.ndarray) -> None:
    """One panel of :func:`validation`."""
    _curves(ax, w, panel.magnitude, panel.label)
    for limit in panel.limits:
        ax.plot(w, db(limit.magnitude), color="red", linestyle=limit.linestyle, linewidth=1.6,
                label=limit.label)  # fmt: skip
    for worst in panel.worst:
        ax.plot(worst.frequency, db(worst.magnitude), worst.marker, markersize=9,
                label=worst.label)  # fmt: skip
    if panel.band is not None:
        _shade_outside(ax, panel.band, w)
    framing = [db(limit.magnitude) for limit in panel.limits if limit.frames]
    _db_limits(ax, db(panel.magnitude), *framing)
    if panel.title is not None:
        ax.set_title(panel.title)
    if panel.limits:
        ax.legend(fontsize="small", loc="best")


def _curves(ax: Axes, w: np.ndarray, magnitude: np.ndarray, label: str) -> None:
    """Every sample's magnitude (thin), the nominal (first sample) bold, on a log-frequency
    axis; the legend says ``label, nominal`` and ``label, N plants``."""
    mag = db(magnitude)
    ax.semilogx(w, mag[1:].T, color="tab:blue", linewidth=0.5, alpha=0.35)
    ax.semilogx(w, mag[0], color="black", linewidth=1.4, label=f"{label}, nominal")
    ax.plot([], [], color="tab:blue", linewidth=0.8, label=f"{label}, {len(mag)} plants")
    ax.set_ylabel("Magnitude (dB)")
    ax.grid(True, which="both", alpha=0.3)


def _db_limits(ax: Axes, *arrays: np.ndarray) -> None:
    """Magnitude limits over every finite value drawn, at most :data:`DB_RANGE` dB deep."""
    values = np.concatenate([np.ravel(a) for a in arrays])
    values = values[np.isfinite(values)]
    if values.size:
        top = float(values.max())
        ax.set_ylim(max(float(values.min()), top - DB_RANGE) - 5.0, top + 5.0)


def _shade_outside(ax: Axes, band: tuple[float, float], w: np.ndarray) -> None:
    """Grey out the frequencies outside ``band``."""
    low, high = band
    if low > w[0]:
        ax.axvspan(w[0], low, color="grey", alpha=0.12, linewidth=0)
    if high < w[-1]:
        ax.axvspan(high, w[-1], color="grey", alpha=0.12, linewidth=0,
                   label="outside the spec's band")  # fmt: skip


# --- step responses ---------------------------------------------------------------------------


def step_responses(data: StepsData, path: str | Path) -> Path:
    """Unit-step responses of the plants drawn, the reference and the tracking models
    (Figs. 8-9).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    fig, (ax,) = figure(1)
    for output in data.outputs:
        ax.plot(data.time, output.values, linewidth=1.3, label=output.label)
    ax.plot(data.time, data.reference.values, color="black", linestyle="--", linewidth=1.4,
            label=data.reference.label)  # fmt: skip
    for model, style in zip(data.models, MODEL_STYLES, strict=False):
        ax.plot(data.time, model.values, color="grey", linestyle=style, linewidth=1.4,
                label=model.label)  # fmt: skip
    ax.set_title(data.title)
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("Output y(t)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="best")
    return save(fig, path)
