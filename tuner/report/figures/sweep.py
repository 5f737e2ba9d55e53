"""Figures of a sweep (``tuner sweep``): the optimisation history (:func:`history`) and the
Pareto front of two objectives (:func:`pareto`); :func:`sweep` writes them into a folder as
:data:`HISTORY` and :data:`PARETO`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tuner.report.figures.base import figure, save
from tuner.report.figures.data import HistoryData, ParetoData, SweepData

#: File names written by :func:`sweep`.
HISTORY, PARETO = "history.png", "pareto.png"
#: Pareto-front points labelled with their trial numbers in :func:`pareto`, at most.
PARETO_LABELS = 8


def sweep(data: SweepData, folder: str | Path) -> list[Path]:
    """The :func:`history`, then the :func:`pareto` front if there is one, into ``folder``
    (created if missing).

    Returns
    -------
    list of pathlib.Path
        The written files.
    """
    folder = Path(folder)
    written = [history(data.history, folder / HISTORY)]
    if data.pareto is not None:
        written.append(pareto(data.pareto, folder / PARETO))
    return written


def history(data: HistoryData, path: str | Path) -> Path:
    """Each objective per trial (certified, uncertified) and the best certified value so far.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    fig, axes = figure(len(data.panels), height=2.8 * len(data.panels) + 0.8)
    for ax, panel in zip(axes, data.panels, strict=True):
        for points, marker, label in (
            (panel.certified, "o", "certified"),
            (panel.uncertified, "x", "not certified"),
        ):
            ax.plot(points.x, points.y, marker, label=label, alpha=0.8)
        if panel.best.x.size:
            ax.step(panel.best.x, panel.best.y, where="post", label="best certified so far")
        ax.set_ylabel(panel.name)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("trial")
    axes[0].legend(fontsize="small", loc="best")
    fig.suptitle(data.title)
    return save(fig, path)


def pareto(data: ParetoData, path: str | Path) -> Path:
    """Two objectives against each other: certified and uncertified trials, the certified Pareto
    front joined in order (its first :data:`PARETO_LABELS` points numbered); log axes where the
    values span a decade or more.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    fig, (ax,) = figure(1)
    for points, marker, label in (
        (data.certified, "o", "certified"),
        (data.uncertified, "x", "not certified"),
    ):
        ax.plot(points.x, points.y, marker, label=label, alpha=0.6)
    front = data.front
    if front.x.size:
        ax.plot(front.x, front.y, "s-", color="C3", label="Pareto front")
        labelled = zip(front.x, front.y, data.numbers[:PARETO_LABELS], strict=False)
        for x, y, number in labelled:  # more would only overlap
            ax.annotate(str(number), (x, y), textcoords="offset points", xytext=(4, 4),
                        fontsize="x-small")  # fmt: skip
    # Log axes where the values span a decade or more (the front is then not squashed).
    for axis, set_scale in (("x", ax.set_xscale), ("y", ax.set_yscale)):
        values = np.concatenate(
            [getattr(p, axis) for p in (data.certified, data.uncertified, front)]
        )
        values = values[np.isfinite(values) & (values > 0)]
        if values.size and values.max() >= 10 * values.min():
            set_scale("log")
    ax.set_xlabel(data.names[0])
    ax.set_ylabel(data.names[1])
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="best")
    ax.set_title(data.title)
    return save(fig, path)
