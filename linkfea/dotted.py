"""Dotted paths into parsed TOML documents (``"link.width"``, ``"links.foot.material.name"``).

Used by ``linkfea sweep`` and ``linkfea calibrate``: a parameter is addressed by a
dotted path into the base file's parsed TOML; :func:`assign` applies values to a deep copy and the
caller validates the modified document with the same loader a hand-written file goes through.

Rules: every table on the way must exist in the document; the last key may be new (a key the file
omits, e.g. an optional family parameter or ``fea.size``) — the loader then accepts or refuses it
with its own list of valid keys.  An unknown table is refused here, naming the valid paths nearby.
A key that is a whole number indexes an existing list element (``"geometry.tool_offset.0"``).

>>> doc = {"link": {"width": 20.0, "height": 10.0}, "mesh": {"size": 3.0}}
>>> assign(doc, {"link.width": 12.0})["link"]
{'width': 12.0, 'height': 10.0}
>>> doc["link"]["width"]
20.0
>>> get(doc, "mesh.size")
3.0
"""

from __future__ import annotations

import copy
import difflib
from typing import Any, Iterable, Mapping

from .errors import InputError

__all__ = ["split", "get", "assign", "leaf_paths", "check_path"]


def split(path: str, *, source: str | None = None, field: str | None = None) -> list[str]:
    """The keys of ``path``; an :class:`InputError` if it is not ``a.b.c`` of non-empty keys."""
    parts = path.split(".") if isinstance(path, str) else []
    if not parts or any(not p.strip() for p in parts):
        raise InputError(f"{path!r}: must be a dotted path like \"link.width\"", source=source,
                         field=field or str(path))
    return parts


def leaf_paths(doc: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Every dotted path to a non-table value of ``doc`` (lists of tables are not entered)."""
    out = []
    for k, v in doc.items():
        p = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, Mapping):
            out += leaf_paths(v, p)
        else:
            out.append(p)
    return out


def _nearby(doc: Mapping[str, Any], parts: list[str], depth: int) -> str:
    """Valid paths next to where ``parts`` left the document (at ``depth``), closest first."""
    prefix = ".".join(parts[:depth])
    here = get(doc, prefix) if prefix else doc
    cands = leaf_paths(here, prefix) if isinstance(here, Mapping) else []
    wanted = ".".join(parts)
    close = difflib.get_close_matches(wanted, cands, n=8, cutoff=0.0)
    rest = [c for c in cands if c not in close]
    shown = close + rest
    more = f" (and {len(shown) - 12} more)" if len(shown) > 12 else ""
    return ", ".join(shown[:12]) + more


def check_path(doc: Mapping[str, Any], path: str, *, source: str | None = None) -> list[str]:
    """Check that every table of ``path`` exists in ``doc``; return its keys.

    Raises
    ------
    InputError
        ``<source>: <path>: unknown path (no table 'x'); valid paths here: ...``.
    """
    parts = split(path, source=source)
    node: Any = doc
    for i, key in enumerate(parts[:-1]):
        child = _child(node, key)
        if not isinstance(child, (Mapping, list)):
            what = "no table" if child is _MISSING else "not a table"
            raise InputError(f"unknown path ({what} {'.'.join(parts[:i + 1])!r}); valid paths: "
                             f"{_nearby(doc, parts, i)}", source=source, field=path)
        node = child
    if isinstance(node, list) and _child(node, parts[-1]) is _MISSING:
        raise InputError(f"no element {parts[-1]!r} in a list of {len(node)}", source=source, field=path)
    if isinstance(_child(node, parts[-1]), Mapping):
        raise InputError(f"is a table, not a value; valid paths: {_nearby(doc, parts, len(parts))}",
                         source=source, field=path)
    return parts


_MISSING = object()


def _child(node: Any, key: str) -> Any:
    """``node[key]`` for a table, ``node[int(key)]`` for a list and a whole-number key; else missing."""
    if isinstance(node, Mapping):
        return node.get(key, _MISSING)
    if isinstance(node, list) and key.isdigit() and int(key) < len(node):
        return node[int(key)]
    return _MISSING


def get(doc: Mapping[str, Any], path: str, default: Any = KeyError) -> Any:
    """The value at ``path``; ``default`` (or a KeyError) when it is missing.

    >>> get({"g": {"offset": [0.0, 0.0, 30.0]}}, "g.offset.2")
    30.0
    """
    node: Any = doc
    for key in split(path):
        node = _child(node, key)
        if node is _MISSING:
            if default is KeyError:
                raise KeyError(path)
            return default
    return node


def assign(doc: Mapping[str, Any], values: Mapping[str, Any] | Iterable[tuple[str, Any]], *,
           source: str | None = None) -> dict[str, Any]:
    """A deep copy of ``doc`` with each ``path = value`` set (see :func:`check_path`)."""
    out = copy.deepcopy(dict(doc))
    items = values.items() if isinstance(values, Mapping) else values
    for path, value in items:
        parts = check_path(out, path, source=source)
        node = out
        for key in parts[:-1]:
            node = _child(node, key)
        if isinstance(node, list):
            node[int(parts[-1])] = copy.deepcopy(value)
        else:
            node[parts[-1]] = copy.deepcopy(value)
    return out
