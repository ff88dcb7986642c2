"""The blocks of a report document — :class:`Heading`, :class:`Paragraph`, :class:`Table`,
:class:`Image` — and the number formats every section uses (:func:`fmt`, :func:`pct`).

:mod:`.markdown` and :mod:`.html` render a list of these blocks; :mod:`.document` and
:mod:`.deflection` build them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Heading:
    level: int
    text: str


@dataclass(frozen=True)
class Paragraph:
    text: str


@dataclass(frozen=True)
class Table:
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    caption: str = ""


@dataclass(frozen=True)
class Image:
    file: str
    title: str
    caption: str


def fmt(x, digits: int = 3) -> str:
    """A number in engineering-friendly form: ``2.78e-04``; ``—`` for missing/NaN."""
    if x is None:
        return "—"
    x = float(x)
    if not np.isfinite(x):
        return "—"
    return f"{x:.{digits - 1}e}"


def pct(x) -> str:
    """A fraction as per cent with one decimal; ``—`` for missing/NaN."""
    if x is None or not np.isfinite(x):
        return "—"
    return f"{100 * float(x):.1f} %"
