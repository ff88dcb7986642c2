"""Dotted paths into a parsed TOML document (``"manipulators.puu.actuator_stiffness"``).

The same paths as sweep files (issue #9); the lead will merge this helper with the sweep's one.
A path segment that is a whole number indexes a list (``"geometry.tool_offset.0"``).
"""

from __future__ import annotations

from typing import Any, MutableMapping


def _step(node, key: str):
    if isinstance(node, list) and key.isdigit() and int(key) < len(node):
        return node[int(key)]
    if isinstance(node, MutableMapping) and key in node:
        return node[key]
    raise KeyError(key)


def get_path(doc: MutableMapping, path: str) -> Any:
    """The value at ``path`` in ``doc``; :class:`KeyError` naming the first missing segment."""
    node = doc
    for key in path.split("."):
        node = _step(node, key)
    return node


def _set_path(doc: MutableMapping, path: str, value: Any) -> None:
    """Set the EXISTING value at ``path`` in ``doc`` to ``value`` (in place; :class:`KeyError` if absent).

    >>> d = {"a": {"b": [1.0, 2.0]}}
    >>> _set_path(d, "a.b.1", 5.0); d
    {'a': {'b': [1.0, 5.0]}}
    """
    head, _, last = path.rpartition(".")
    node = get_path(doc, head) if head else doc
    _step(node, last)  # must exist
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
