"""``report.html``: the document of :func:`linkfea.report.build_document`, self-contained.

The PNG plots are embedded as ``data:image/png;base64`` URIs and the style sheet is
inline, so the file can be mailed or archived alone.
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path
from typing import Sequence

from .blocks import Heading, Image, Paragraph, Table

_CSS = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:0.5em 0 1.5em;font-size:0.85em}
th,td{border:1px solid #bbb;padding:3px 7px;text-align:right}
th{background:#eee} td:first-child,th:first-child{text-align:left}
caption{caption-side:top;text-align:left;font-style:italic;padding:2px}
figure{margin:1em 0} img{max-width:100%;height:auto} figcaption{font-size:0.85em;color:#444}
div.wide{max-width:100%;overflow-x:auto} a{color:#1558b0}
code{background:#f4f4f4;padding:0 3px}
"""


_LINK = re.compile(r"\[([^\]]+)\]\(#([A-Za-z0-9_-]+)\)")


def _links(t: str) -> str:
    """``[text](#anchor)`` (already escaped text) as an in-page link."""
    return _LINK.sub(r"<a href='#\2'>\1</a>", t)


def _inline(text: str) -> str:
    t = html.escape(text)
    t = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", t)
    t = re.sub(r"`(.+?)`", r"<code>\1</code>", t)
    return _links(t)


def _id(b) -> str:
    a = getattr(b, "anchor", "")
    return f" id='{html.escape(a)}'" if a else ""


def render(blocks: Sequence, folder: Path) -> str:
    """HTML text; images are read from ``folder`` and embedded."""
    title = next((b.text for b in blocks if isinstance(b, Heading)), "linkfea report")
    out = ["<!DOCTYPE html>", "<html lang='en'><head><meta charset='utf-8'>",
           f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"]
    for b in blocks:
        if isinstance(b, Heading):
            out.append(f"<h{b.level}{_id(b)}>{_inline(b.text)}</h{b.level}>")
        elif isinstance(b, Paragraph):
            out.append(f"<p>{_inline(b.text)}</p>")
        elif isinstance(b, Table):
            out.append(f"<div class='wide'><table{_id(b)}>")
            if b.caption:
                out.append(f"<caption>{_inline(b.caption)}</caption>")
            out.append("<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in b.header) + "</tr>")
            for row in b.rows:
                out.append("<tr>" + "".join(f"<td>{_links(html.escape(str(c)))}</td>" for c in row) + "</tr>")
            out.append("</table></div>")
        elif isinstance(b, Image):
            data = base64.b64encode((Path(folder) / b.file).read_bytes()).decode("ascii")
            out.append(f"<figure{_id(b)}><img alt='{html.escape(b.title)}' src='data:image/png;base64,{data}'>"
                       f"<figcaption><b>{html.escape(b.title)}.</b> {html.escape(b.caption)}</figcaption></figure>")
        else:  # pragma: no cover
            raise TypeError(f"unknown block {b!r}")
    out.append("</body></html>")
    return "\n".join(out)


def write(blocks: Sequence, folder: Path, path: Path) -> Path:
    path = Path(path)
    path.write_text(render(blocks, folder), encoding="utf-8")
    return path
