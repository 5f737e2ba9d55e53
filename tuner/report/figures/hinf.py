"""Figures of a mixed-sensitivity (H∞) design: the weighted closed loops against the inverse
weights (:func:`sigma`) and the unit-step responses at the corners
(:func:`tuner.report.figures.qft.step_responses`, the seed paper's Fig. 8);
:func:`mixed_sensitivity` writes both, and Bode and Nyquist over the family
(:mod:`tuner.report.figures.loops`), into a folder, as :data:`FIGURES`."""

from __future__ import annotations

from pathlib import Path

from tuner.report.figures import loops
from tuner.report.figures.base import db, figure, save
from tuner.report.figures.data import MixedSensitivityData, SigmaData
from tuner.report.figures.qft import step_responses

#: File names written by :func:`mixed_sensitivity`, in order.
FIGURES = ("sigma.png", "steps.png", "bode.png", "nyquist.png")


def mixed_sensitivity(data: MixedSensitivityData, folder: str | Path) -> list[Path]:
    """Every figure of a mixed-sensitivity design, written into ``folder`` (created if missing).

    Returns
    -------
    list of pathlib.Path
        The written files, named and ordered as :data:`FIGURES`.
    """
    paths = [Path(folder) / name for name in FIGURES]
    return [
        sigma(data.sigma, paths[0]),
        step_responses(data.steps, paths[1]),
        loops.bode(data.bode, paths[2]),
        loops.nyquist(data.nyquist, paths[3]),
    ]


def sigma(data: SigmaData, path: str | Path) -> Path:
    """|S|, |K S| and |T| against 1/|W_S|, 1/|W_U|, 1/|W_T| (one panel per weight): the
    synthesis (or nominal) plant bold, the box corners thin (the weights bound the first, the
    others show what the uncertainty does).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    w = data.frequencies
    fig, axes = figure(len(data.panels), height=2.6 * len(data.panels) + 0.8)
    for ax, panel in zip(axes, data.panels, strict=True):
        mag = db(panel.magnitude)
        ax.semilogx(w, mag[1:].T, color="tab:blue", linewidth=0.5, alpha=0.5)
        ax.semilogx(w, mag[0], color="black", linewidth=1.4, label=f"{panel.label}, {data.plant}")
        ax.plot([], [], color="tab:blue", linewidth=0.8, label=f"{panel.label}, corners")
        ax.semilogx(w, db(panel.bound.values), color="tab:red", linestyle="--", linewidth=1.3,
                    label=panel.bound.label)  # fmt: skip
        ax.set_ylabel("Magnitude (dB)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize="small", loc="best")
    axes[-1].set_xlabel("Frequency (rad/s)")
    fig.suptitle(data.title)
    return save(fig, path)
