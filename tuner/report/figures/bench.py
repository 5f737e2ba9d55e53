"""Figures of a benchmark (``tuner bench``): every design's unit-step responses at the corners
(:func:`method_steps`), bars of the summary with each design's certificate verdict
(:func:`summary`), and every design's Bode and Nyquist over each loop's family
(:mod:`tuner.report.figures.loops`); :func:`benchmark` writes them into a folder as
``steps_LOOP.png``, ``bode_LOOP.png``, ``nyquist_LOOP.png`` and :data:`SUMMARY`."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tuner import names
from tuner.report.figures import loops
from tuner.report.figures.base import colours, figure, save
from tuner.report.figures.data import VERDICTS, BenchData, MethodStepsData, SummaryData
from tuner.report.figures.qft import MODEL_STYLES

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: The summary's file name in :func:`benchmark`.
SUMMARY = "summary.png"
#: How a bar shows its design's verdict (:data:`VERDICTS`): filled or not, and its hatch.
VERDICT_STYLES = {"all": (True, None), "scope": (True, "///"), "no": (False, "xx")}


def benchmark(data: BenchData, folder: str | Path) -> list[Path]:
    """Each loop's :func:`method_steps` as ``steps_LOOP.png``, its Bode and Nyquist as
    ``bode_LOOP.png`` and ``nyquist_LOOP.png``, then the :func:`summary`, into ``folder``
    (created if missing).

    Returns
    -------
    list of pathlib.Path
        The written files.
    """
    folder = Path(folder)
    written = []
    for name, steps in data.steps.items():  # loop names (checked at load, and joined inside)
        written.append(method_steps(steps, names.inside(folder, f"steps_{name}.png")))
        if name in data.bode:
            written.append(loops.bode(data.bode[name], names.inside(folder, f"bode_{name}.png")))
        if name in data.nyquist:
            path = names.inside(folder, f"nyquist_{name}.png")
            written.append(loops.nyquist(data.nyquist[name], path))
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
    axis, one bar per design (log scale where a panel spans a decade; NaN leaves a gap); each
    bar's fill says its design's verdict (:data:`VERDICT_STYLES`: solid certified against every
    spec, hatched and pale certified in its designer's scope only, outlined and crossed not
    certified).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    loops, labels = data.loops, data.designs
    fig, axes = figure(len(data.panels), height=2.6 * len(data.panels) + 0.8)
    width = 0.8 / max(len(labels), 1)
    verdicts = data.verdicts
    for ax, panel in zip(axes, data.panels, strict=True):
        for j, colour in enumerate(colours(len(labels))):
            x = np.arange(len(loops)) + (j - (len(labels) - 1) / 2) * width
            for k in range(len(loops)):
                verdict = verdicts[j, k] if verdicts is not None else "all"
                ax.bar(x[k], panel.values[j, k], width=width, **_verdict_style(verdict, colour))
        finite = panel.values[np.isfinite(panel.values)]
        # A log axis where the values span a decade or more (else it only blurs the ticks).
        if finite.size and finite.max() >= 10 * finite.min():
            ax.set_yscale("log")
        ax.set_xticks(np.arange(len(loops)), loops)
        ax.set_title(panel.title, fontsize="medium")
        ax.grid(True, axis="y", alpha=0.3)
    _summary_legend(fig, labels, verdicts is not None)
    fig.suptitle(data.title)
    return save(fig, path)


def _summary_legend(fig: Figure, labels: tuple[str, ...], verdicts: bool) -> None:
    """One colour per design, then (with ``verdicts``) the fill of each verdict, right of the
    panels."""
    from matplotlib.patches import Patch

    pairs = zip(labels, colours(len(labels)), strict=True)
    handles = [Patch(facecolor=colour, label=label) for label, colour in pairs]
    if verdicts:
        handles += [Patch(**_verdict_style(code, "grey"), label=VERDICTS[code])
                    for code in VERDICT_STYLES]  # fmt: skip
    fig.legend(handles=handles, fontsize="small", loc="outside right center")


def _verdict_style(verdict: str, colour: Any) -> dict[str, Any]:
    """The bar style of a verdict (:data:`VERDICT_STYLES`; an unknown one, as certified)."""
    filled, hatch = VERDICT_STYLES.get(verdict, VERDICT_STYLES["all"])
    edge = "white" if filled and hatch else colour
    return {
        "facecolor": colour,
        "fill": filled,
        "hatch": hatch,
        "edgecolor": edge,
        "linewidth": 1.2,
    }
