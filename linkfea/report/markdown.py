"""``report.md``: the document of :func:`linkfea.report.build_document` as GitHub Markdown."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from .blocks import Heading, Image, Paragraph, Table


def _cell(s: str) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def render(blocks: Sequence) -> str:
    """Markdown text of the blocks (images are linked by file name, next to the report)."""
    out: list[str] = []
    for b in blocks:
        if getattr(b, "anchor", ""):
            out.append(f'<a id="{b.anchor}"></a>')
            out.append("")
        if isinstance(b, Heading):
            out.append("#" * b.level + " " + b.text)
        elif isinstance(b, Paragraph):
            out.append(b.text)
        elif isinstance(b, Table):
            if b.caption:
                out.append(f"*{b.caption}*")
                out.append("")
            out.append("| " + " | ".join(_cell(h) for h in b.header) + " |")
            out.append("|" + "---|" * len(b.header))
            out += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in b.rows]
        elif isinstance(b, Image):
            out.append(f"![{b.title}]({b.file})")
            out.append("")
            out.append(f"*{b.title}.* {b.caption}")
        else:  # pragma: no cover - programming error
            raise TypeError(f"unknown block {b!r}")
        out.append("")
    return "\n".join(out)


def write(blocks: Sequence, path: Path) -> Path:
    path = Path(path)
    path.write_text(render(blocks), encoding="utf-8")
    return path
