"""The figures' canvas: matplotlib figures drawn off-screen (Agg) at one resolution, and the record of a
drawn plot (:class:`Figure`) and of one to draw (:class:`Plot`).  Shared by :mod:`.plots` and
:mod:`.pictures`."""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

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


@dataclass(frozen=True)
class Plot:
    """One plot of a study to draw: its :class:`Figure` record and the call ``draw(*args, path, **kwargs)``.

    Plain data and a module-level function, so a plot can be drawn in another process
    (:func:`linkfea.report.plots.draw_all` with a Dask client); :func:`png_bytes` draws one and returns the file's bytes.
    """

    figure: Figure
    draw: Callable[..., Any]
    args: tuple = ()
    kwargs: Mapping[str, Any] = field(default_factory=dict)

    def __call__(self, path: Path):
        """Draw into ``path`` (PNG); returns what the drawing function returns."""
        return self.draw(*self.args, Path(path), **dict(self.kwargs))


def png_bytes(plot: Plot) -> bytes:
    """Draw ``plot`` into a temporary file and return the PNG's bytes (a worker's task of :func:`linkfea.report.plots.draw_all`)."""
    with tempfile.TemporaryDirectory(prefix="linkfea-plot-") as tmp:
        path = Path(tmp) / Path(plot.figure.file).name
        plot(path)
        return path.read_bytes()
