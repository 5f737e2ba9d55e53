"""What every figure shares: the Agg figure, the atomic PNG file, colours, dB.

matplotlib is imported inside the functions (importing the figures stays cheap) and drives the
Agg canvas directly, without pyplot's global state. Every file is written atomically: drawn into
memory, then written by :func:`tuner.files.write_bytes` (a temporary file in the target folder,
created if missing, renamed over the target), so a failure leaves no partial file and keeps the
previous one.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tuner import files, settings

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def figure(rows: int, *, height: float | None = None) -> tuple[Figure, list[Axes]]:
    """A figure on the Agg canvas (no pyplot state) with ``rows`` stacked axes, of width
    ``settings.PLOT_SIZE[0]`` and ``height`` inches (default ``settings.PLOT_SIZE[1]``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    width, default_height = settings.PLOT_SIZE
    fig = Figure(
        figsize=(width, height or default_height), dpi=settings.PLOT_DPI, layout="constrained"
    )
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, squeeze=False)[:, 0]
    return fig, list(axes)


def colours(count: int) -> list[Any]:
    """``count`` colours of the viridis map, low (dark) to high (light)."""
    from matplotlib import colormaps

    return list(colormaps["viridis"](np.linspace(0.0, 0.9, max(count, 1))))[:count]


def db(value: np.ndarray) -> np.ndarray:
    """``20 log10 |value|`` of magnitudes (zero gives -inf, NaN stays NaN)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return 20.0 * np.log10(value)


def save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG to ``path`` atomically (:func:`tuner.files.write_bytes`).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    stream = io.BytesIO()
    fig.savefig(stream, format="png")
    return files.write_bytes(path, stream.getvalue())
