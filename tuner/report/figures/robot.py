"""The figure of one nonlinear validation case of a robot (``tuner robot validate --plot``)."""

from __future__ import annotations

from pathlib import Path

from tuner.report.figures.base import colours, figure, save
from tuner.report.figures.data import RobotCaseData

#: The y labels of the three panels of :func:`robot_case`.
YLABELS = ("q - q(0) (rad)", "error F r - q (rad)", "voltage (V)")


def robot_case(data: RobotCaseData, path: str | Path) -> Path:
    """Joint trajectories, errors and voltages of one nonlinear validation case.

    Three panels, one colour per joint: the move ``q - q(0)`` with the prefiltered reference
    (dotted), the error ``F r - q`` and the applied (clipped) voltage. With a linear-model run,
    its moves and errors are dashed beside the nonlinear ones.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    t, linear = data.time, data.linear
    fig, axes = figure(3, height=9.0)
    for k, (label, colour) in enumerate(zip(data.joints, colours(len(data.joints)), strict=True)):
        axes[0].plot(t, data.move[k], color=colour, linewidth=1.4, label=label)
        axes[0].plot(t, data.reference[k], color=colour, linestyle=":")
        axes[1].plot(t, data.error[k], color=colour, linewidth=1.4, label=label)
        axes[2].plot(t, data.voltage[k], color=colour, linewidth=1.2, label=label)
        if linear is not None:
            axes[0].plot(linear.time, linear.move[k], color=colour, linestyle="--")
            axes[1].plot(linear.time, linear.error[k], color=colour, linestyle="--")
    for ax, ylabel in zip(axes, YLABELS, strict=True):
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    axes[2].set_xlabel("Time (s)")
    axes[0].set_title(data.title)
    axes[0].legend(fontsize="small", loc="best", ncol=min(len(data.joints), 3))
    axes[2].set_title(data.voltage_title, fontsize="medium")
    return save(fig, path)
