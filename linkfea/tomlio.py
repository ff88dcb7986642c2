"""Reading TOML files with one-line errors naming the file and the line."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from .errors import InputError, value_repr

#: Largest input file read (bytes): a link, study or sweep file is a few kB.
MAX_FILE_BYTES = 4 * 1024 * 1024
#: Deepest nesting of arrays/tables accepted (a 6x6 matrix in a study table is depth 5).
MAX_DEPTH = 32
#: Longest string value or key (paths, names, notes).
MAX_STRING = 4096

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse the TOML file at ``path``.

    Raises
    ------
    InputError
        The file is missing or unreadable, or is not valid TOML (the message
        carries tomllib's line and column).
    """
    path = Path(path)
    try:
        if path.is_file() and path.stat().st_size > MAX_FILE_BYTES:
            raise InputError(f"{path.stat().st_size} bytes: larger than the limit of {MAX_FILE_BYTES} bytes "
                             "for an input file", source=str(path))
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError("file not found", source=str(path)) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", source=str(path)) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text ({exc.reason} at byte {exc.start})", source=str(path)) from None
    return loads(text, source=str(path))


def loads(text: str, *, source: str | None = None) -> dict[str, Any]:
    """Parse TOML ``text`` and check its shape (:func:`check_shape`); one-line :class:`InputError`.

    tomllib recurses once per nesting level: an array nested ~1000 deep ends in ``RecursionError``
    and a 5000-digit integer in ``ValueError`` (Python's int-string limit); both become one line.
    A cheap pre-scan refuses more than :data:`MAX_DEPTH` consecutive opening brackets first.
    """
    if "[" * (MAX_DEPTH + 1) in text.replace(" ", "").replace("\t", "").replace("\n", "").replace("\r", ""):
        raise InputError(f"nested deeper than {MAX_DEPTH} levels", source=source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"malformed TOML: {' '.join(str(exc).split())}", source=source) from None
    except RecursionError:
        raise InputError(f"nested deeper than {MAX_DEPTH} levels", source=source) from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise InputError(f"malformed TOML: {' '.join(str(exc).split())[:200]}", source=source) from None
    check_shape(data, source=source)
    return data


def check_shape(data: Any, *, source: str | None = None) -> None:
    """Refuse nesting deeper than :data:`MAX_DEPTH` and strings or keys longer than :data:`MAX_STRING`
    (iterative: no recursion on hostile input)."""
    stack = [(data, 0, "")]
    while stack:
        x, depth, where = stack.pop()
        if depth > MAX_DEPTH:
            raise InputError(f"nested deeper than {MAX_DEPTH} levels", source=source, field=where or None)
        if isinstance(x, dict):
            for k, v in x.items():
                f = f"{where}.{k}" if where else str(k)
                if len(k) > MAX_STRING:
                    raise InputError(f"key of {len(k)} characters: longer than {MAX_STRING}", source=source,
                                     field=value_repr(k))
                stack.append((v, depth + 1, f))
        elif isinstance(x, list):
            stack.extend((v, depth + 1, f"{where}[{j}]") for j, v in enumerate(x))
        elif isinstance(x, str) and len(x) > MAX_STRING:
            raise InputError(f"{value_repr(x)}: a string of {len(x)} characters: longer than {MAX_STRING}",
                             source=source, field=where or None)
