"""JSON helpers shared by every stage that writes JSON: plain types, and an atomic text write.

:func:`jsonable` turns numpy scalars and arrays into plain Python (non-finite floats become ``None``:
an unbounded compliance is written ``null`` beside its ``unbounded`` flag, never ``Infinity``, which
is not JSON).  :func:`write_text_atomic` writes a file so that a reader sees the old or the new
content, never half of it, and two writers never share a temporary file.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .outputs import umask

__all__ = ["jsonable", "write_text_atomic"]


def jsonable(obj: Any) -> Any:
    """Plain Python types for json: numpy scalars/arrays converted, non-finite floats to ``None``."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` through a private temporary file in the same folder and a rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~umask())  # mkstemp makes it 0600; a plain file's mode instead
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
