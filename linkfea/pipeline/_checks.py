"""Small validators of study-file values: one-line :class:`~linkfea.errors.InputError` naming
the file, the field, the bad value and what is allowed."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import InputError
from ..paths import repo_root


def _err(msg, src, fld):
    return InputError(msg, source=str(src), field=fld)


def _choices(xs) -> str:
    return ", ".join(str(x) for x in xs) if xs else "(none)"


def _resolve_path(value, base: Path, src, fld) -> Path:
    if not isinstance(value, str) or not value:
        raise _err(f"{value!r}: must be a file path (string)", src, fld)
    p = Path(value).expanduser()
    cands = [p] if p.is_absolute() else [base / p, repo_root() / p]
    for c in cands:
        if c.is_file():
            return c.resolve()
    raise _err(f"{value!r}: file not found (looked in {', '.join(str(c.parent) for c in cands)})", src, fld)


def _number(v, src, fld, *, minimum=None, exclusive=True, integer=False, unit=""):
    ok = isinstance(v, (int, float)) and not isinstance(v, bool)
    if ok and integer and not float(v).is_integer():
        ok = False
    if ok and not math.isfinite(float(v)):
        ok = False
    if ok and minimum is not None:
        ok = v > minimum if exclusive else v >= minimum
    if not ok:
        what = "an integer" if integer else "a number"
        if minimum is not None:
            what += f" {'>' if exclusive else '>='} {minimum:g}"
        raise _err(f"{v!r}: must be {what}{' (' + unit + ')' if unit else ''}", src, fld)
    return int(v) if integer else float(v)


def _table(v, src, fld) -> Mapping[str, Any]:
    if not isinstance(v, Mapping):
        raise _err(f"{v!r}: must be a table", src, fld)
    return v


def _keys(table, allowed, src, prefix):
    for k in table:
        if k not in allowed:
            raise _err(f"unknown key {k!r}; valid keys: {_choices(allowed)}", src, f"{prefix}.{k}" if prefix else k)


def _matrix6(v, src, fld) -> np.ndarray:
    try:
        M = np.array(v, dtype=float)
    except (TypeError, ValueError):
        raise _err("must be a 6x6 array of numbers", src, fld) from None
    if M.shape != (6, 6):
        raise _err(f"must be a 6x6 array of numbers, got shape {M.shape}", src, fld)
    if not np.all(np.isfinite(M)):
        raise _err("has non-finite entries", src, fld)
    asym = np.linalg.norm(M - M.T) / max(np.linalg.norm(M), 1e-300)
    if asym > 1e-6:
        raise _err(f"is not symmetric (||M - M^T||/||M|| = {asym:.2e} > 1e-6)", src, fld)
    M = 0.5 * (M + M.T)
    ev = np.linalg.eigvalsh(M)
    if ev[0] <= 0:
        raise _err(f"is not positive definite (smallest eigenvalue {ev[0]:.3e})", src, fld)
    return M
