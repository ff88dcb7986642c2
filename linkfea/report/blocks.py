"""The blocks of a report document — :class:`Heading`, :class:`Paragraph`, :class:`Table`,
:class:`Image` — and the number formats every section uses (:func:`fmt`, :func:`pct`).

:mod:`.markdown` and :mod:`.html` render a list of these blocks; :mod:`.document` and
:mod:`.deflection` build them.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Heading:
    level: int
    text: str
    anchor: str = ""


@dataclass(frozen=True)
class Paragraph:
    text: str


@dataclass(frozen=True)
class Table:
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    caption: str = ""
    anchor: str = ""


@dataclass(frozen=True)
class Image:
    file: str
    title: str
    caption: str
    anchor: str = ""


def fmt(x, digits: int = 3) -> str:
    """A number in engineering-friendly form: ``2.78e-04``; ``∞`` for +inf (an unbounded compliance at a
    singular posture); ``—`` for missing/NaN."""
    if x is None:
        return "—"
    x = float(x)
    if x == np.inf:
        return "∞"
    if not np.isfinite(x):
        return "—"
    return f"{x:.{digits - 1}e}"


def pct(x) -> str:
    """A fraction as per cent with one decimal; ``—`` for missing/NaN."""
    if x is None or not np.isfinite(x):
        return "—"
    return f"{100 * float(x):.1f} %"


#: Anchors of the detailed tables.
ANCHOR_LINKS = "link-models"
ANCHOR_WORKSPACE = "workspace-extremes"
ANCHOR_WARNINGS = "warnings"


def anchor_manipulator(name: str) -> str:
    return "manipulator-" + _slug(name)


def anchor_deflection(name: str) -> str:
    return "deflection-" + _slug(name)


def anchor_picture(file: str) -> str:
    return "picture-" + _slug(file.rsplit(".", 1)[0])


def _slug(s: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", str(s).lower()).strip("-")
