"""The one figure factory: bare Matplotlib figures, no ``pyplot``, no display.

Every figure of gmfloc is a :class:`matplotlib.figure.Figure` on the Agg canvas
with constrained layout — no global backend switch, nothing shown, safe in
worker processes and on headless machines — and is written with
:func:`save_figure`, atomically (:func:`gmfloc.files.atomic_write`).
Matplotlib is imported only when a figure is made.
"""

from __future__ import annotations

import os
from pathlib import Path

from gmfloc.files import atomic_write

__all__ = ["DPI", "new_axes", "new_figure", "save_figure"]

#: resolution of every saved PNG (dots per inch)
DPI = 120


def new_figure(width: float, height: float, dpi: float = 100.0):
    """A bare Figure of ``width × height`` inches on the Agg canvas (constrained layout)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def new_axes(nrows: int = 1, height: float = 4.5, width: float = 8.0):
    """A figure with ``nrows`` stacked axes sharing x: ``(fig, axes (nrows,))``."""
    fig = new_figure(width, height)
    axes = fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, axes


def save_figure(fig, path: str | os.PathLike) -> Path:
    """Write ``fig`` as PNG (:data:`DPI`) to ``path`` atomically; return the path."""
    return atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=DPI))
