"""Figures of a benchmark (``tuner bench``): every design's unit-step responses at the corners
(:func:`method_steps`) and bars of the summary (:func:`summary`); :func:`benchmark` writes them
into a folder as ``steps_LOOP.png`` and :data:`SUMMARY`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tuner.report.figures.base import colours, figure, save
from tuner.report.figures.data import BenchData, MethodStepsData, SummaryData
from tuner.report.figures.qft import MODEL_STYLES

#: The summary's file name in :func:`benchmark`.
SUMMARY = "summary.png"


def benchmark(data: BenchData, folder: str | Path) -> list[Path]:
    """Each loop's :func:`method_steps` as ``steps_LOOP.png``, then the :func:`summary`, into
    ``folder`` (created if missing).

    Returns
    -------
    list of pathlib.Path
        The written files.
    """
    folder = Path(folder)
    written = [
        method_steps(steps, folder / f"steps_{name}.png") for name, steps in data.steps.items()
    ]
    return [*written, summary(data.summary, folder / SUMMARY)]


def method_steps(data: MethodStepsData, path: str | Path) -> Path:
    """Unit-step responses of every design at every corner of the box, one panel per corner,
    with the tracking models (the seed paper's Figs. 8-9, all methods at once).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    t = data.time
    fig, axes = figure(len(data.corners), height=2.6 * len(data.corners) + 0.8)
    for design, colour in zip(data.designs, colours(len(data.designs)), strict=True):
        for i, ax in enumerate(axes):
            text = design.label if design.stable[i] else f"{design.label} (unstable, not drawn)"
            ax.plot(t, design.outputs[i], color=colour, linewidth=1.4, label=text)
    for ax, corner in zip(axes, data.corners, strict=True):
        for model, style in zip(data.models, MODEL_STYLES, strict=False):
            ax.plot(t, model.values, color="grey", linestyle=style, linewidth=1.2,
                    label=model.label)  # fmt: skip
        ax.set_title(corner, fontsize="medium")
        ax.set_ylabel("y(t)")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small", loc="lower right")
    axes[-1].set_xlabel("Time (s)")
    fig.suptitle(data.title)
    return save(fig, path)


def summary(data: SummaryData, path: str | Path) -> Path:
    """Grouped bars of the benchmark's key quantities: one panel per quantity, loops along the
    axis, one bar per design (log scale where a panel spans a decade; NaN leaves a gap).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    loops, labels = data.loops, data.designs
    fig, axes = figure(len(data.panels), height=2.6 * len(data.panels) + 0.8)
    width = 0.8 / max(len(labels), 1)
    for ax, panel in zip(axes, data.panels, strict=True):
        for j, (label, colour) in enumerate(zip(labels, colours(len(labels)), strict=True)):
            x = np.arange(len(loops)) + (j - (len(labels) - 1) / 2) * width
            ax.bar(x, panel.values[j], width=width, color=colour, label=label)
        finite = panel.values[np.isfinite(panel.values)]
        # A log axis where the values span a decade or more (else it only blurs the ticks).
        if finite.size and finite.max() >= 10 * finite.min():
            ax.set_yscale("log")
        ax.set_xticks(np.arange(len(loops)), loops)
        ax.set_title(panel.title, fontsize="medium")
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].legend(fontsize="small", loc="best", ncol=min(len(labels), 4))
    fig.suptitle(data.title)
    return save(fig, path)
