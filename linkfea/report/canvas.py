"""The figures' canvas: matplotlib figures drawn off-screen (Agg) at one resolution, and the record of a
drawn plot.  Shared by :mod:`.plots` and :mod:`.pictures`."""

from __future__ import annotations

from dataclasses import dataclass

#: Resolution of the PNG files, dots per inch.
DPI = 90


@dataclass(frozen=True)
class Figure:
    """A drawn plot: ``file`` (name inside the output folder), ``title``, ``caption``, ``group``."""

    file: str
    title: str
    caption: str
    group: str


def new_figure(w, h):
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # lazy: matplotlib is heavy (~0.5 s)
    from matplotlib.figure import Figure as MplFigure  # lazy: as above

    fig = MplFigure(figsize=(w, h), dpi=DPI)  # no layout engine: constrained layout costs ~1 s a figure
    FigureCanvasAgg(fig)
    return fig
