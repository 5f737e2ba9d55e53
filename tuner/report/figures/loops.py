"""Figures of designs over a loop's plant family, beside the Nichols charts:

- :func:`bode`: ``|L|``, the phase of ``L``, ``|S|`` and ``|T|`` of each design, the family as a
  band (least to greatest) around the nominal plant's curve, against the spec bounds;
- :func:`nyquist`: ``L(jw)`` of a few plants per design around the critical point -1, with the
  specs' M-circles.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tuner.report.figures.base import colours, db, figure, save
from tuner.report.figures.data_loops import BodeData, BodePanel, NyquistData

if TYPE_CHECKING:
    from matplotlib.axes import Axes

#: Depth (dB) of a Bode magnitude axis below its highest curve.
DB_RANGE = 120.0
#: Colours of the limits of a Bode panel, in order (spec bounds, then the H∞ weights').
LIMIT_COLOURS = ("tab:red", "tab:orange", "tab:purple", "tab:brown")


def _design_colours(count: int) -> list:
    """One colour per design: black alone, else the shared map."""
    return ["black"] if count == 1 else colours(count)


def bode(data: BodeData, path: str | Path) -> Path:
    """One panel per :class:`BodePanel`, on a shared log-frequency axis: each design's band over
    the family (shaded) and its nominal curve, the limits (red; dotted ones are H∞ weights'
    inverses, not judged by a QFT certificate) and the guides (0 dB, the critical phases).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    count = len(data.panels)
    fig, axes = figure(count, height=2.3 * count + 0.8)
    for k, (ax, panel) in enumerate(zip(axes, data.panels, strict=True)):
        _bode_panel(ax, panel, data.frequencies, named=k == 0)
    axes[-1].set_xlabel("Frequency (rad/s)")
    fig.suptitle(data.title)
    return save(fig, path)


def _bode_panel(ax: Axes, panel: BodePanel, w: np.ndarray, *, named: bool) -> None:
    """One panel of :func:`bode`; its legend names the designs where ``named`` (the first
    panel), and the limits."""
    convert = (lambda v: v) if panel.phase else db
    drawn = []
    shades = _design_colours(len(panel.envelopes))
    for envelope, colour in zip(panel.envelopes, shades, strict=True):
        low, high, nominal = (convert(v) for v in (envelope.low, envelope.high, envelope.nominal))
        ax.fill_between(w, low, high, color=colour, alpha=0.18, linewidth=0)
        label = f"{envelope.label}, nominal" if named else None
        ax.semilogx(w, nominal, color=colour, linewidth=1.3, label=label)
        drawn.extend([low, high])
    for limit, colour in zip(panel.limits, LIMIT_COLOURS * len(panel.limits), strict=False):
        ax.semilogx(w, db(limit.magnitude), color=colour, linestyle=limit.linestyle,
                    linewidth=1.5, label=limit.label)  # fmt: skip
        if limit.frames:
            drawn.append(db(limit.magnitude))
    for guide in panel.guides:
        ax.axhline(guide, color="grey", linewidth=0.8, linestyle="-.")
    if panel.window is not None:
        ax.set_ylim(*panel.window)
        ax.set_yticks(np.arange(45.0 * np.ceil(panel.window[0] / 45.0), panel.window[1] + 1, 90.0))
    else:
        _fit(ax, drawn)
    ax.set_ylabel(f"{panel.quantity} ({'deg' if panel.phase else 'dB'})", fontsize="small")
    ax.grid(True, which="major", alpha=0.3)
    if named or panel.limits:
        ax.legend(fontsize="x-small", loc="best")


def _fit(ax: Axes, arrays: list[np.ndarray]) -> None:
    """Magnitude limits over every finite value drawn, at most :data:`DB_RANGE` dB deep."""
    values = np.concatenate([np.ravel(a) for a in arrays]) if arrays else np.zeros(0)
    values = values[np.isfinite(values)]
    if values.size:
        top = float(values.max())
        ax.set_ylim(max(float(values.min()), top - DB_RANGE) - 5.0, top + 5.0)


def nyquist(data: NyquistData, path: str | Path) -> Path:
    """Each design's loops in the complex plane (the nominal bold, the other plants thin, one
    colour per design), the critical point -1, the specs' circles (dashed red; the loops must
    stay outside), equal axes over the data's window; the note under the title.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    fig, (ax,) = figure(1)
    shades = _design_colours(len(data.curves))
    for curves, colour in zip(data.curves, shades, strict=True):
        value = curves.value
        ax.plot(value[1:].real.T, value[1:].imag.T, color=colour, linewidth=0.6, alpha=0.5)
        ax.plot(value[0].real, value[0].imag, color=colour, linewidth=1.6,
                label=f"{curves.label}, nominal")  # fmt: skip
        if len(value) > 1:
            ax.plot([], [], color=colour, linewidth=0.6, alpha=0.5,
                    label=f"{curves.label}, {len(value) - 1} other plants")  # fmt: skip
    angle = np.linspace(0.0, 2.0 * np.pi, 241)
    for circle, style in zip(data.circles, ("--", ":", "-."), strict=False):
        ax.plot(circle.centre + circle.radius * np.cos(angle), circle.radius * np.sin(angle),
                color="tab:red", linestyle=style, linewidth=1.3, label=circle.label)  # fmt: skip
    ax.plot([-1.0], [0.0], "r+", markersize=12, markeredgewidth=2, label="critical point -1")
    x0, x1, y0, y1 = data.window
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.axhline(0.0, color="grey", linewidth=0.6)
    ax.axvline(0.0, color="grey", linewidth=0.6)
    ax.set_xlabel("Re L(jw)")
    ax.set_ylabel("Im L(jw)")
    ax.grid(True, alpha=0.3)
    ax.set_title(data.title, fontsize="medium")
    if data.note:
        ax.text(0.02, 0.98, data.note, transform=ax.transAxes, va="top", fontsize="small",
                wrap=True, bbox={"boxstyle": "round", "fc": "white", "alpha": 0.85})  # fmt: skip
    fig.legend(fontsize="small", loc="outside right upper")
    return save(fig, path)
