"""Reports of a study: one document model rendered as Markdown and as self-contained HTML.

:func:`build_document` (:mod:`.document`) turns a :class:`linkfea.pipeline.StudyResult` (and the
plots drawn by :mod:`.plots`) into a list of blocks (:mod:`.blocks`) — :class:`Heading`,
:class:`Paragraph`, :class:`Table`, :class:`Image` — that :mod:`.markdown` and :mod:`.html` render;
both reports therefore hold the same tables.  With a ``[load] wrench`` the section "Deflection
under the study's load" (:mod:`.deflection`) shows the platform deflections and which virtual
springs take them (the shares computed by :mod:`linkfea.pipeline.shares`).  ``results.json``
(:mod:`.jsonout`) holds every number.  The report formats; the pipeline computes.
"""

from __future__ import annotations

from .blocks import Heading, Image, Paragraph, Table, fmt, pct
from .document import HEADLINE_TEXT, build_document
from .jsonout import HEADLINE_DEFINITION

__all__ = ["HEADLINE_DEFINITION", "HEADLINE_TEXT", "Heading", "Image", "Paragraph", "Table", "build_document",
           "fmt", "pct"]
