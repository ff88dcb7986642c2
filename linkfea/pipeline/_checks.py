"""Small validators of study-file values: one-line :class:`~linkfea.errors.InputError` naming
the file, the field, the bad value and what is allowed."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import InputError, check_array, check_number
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


def _number(v, src, fld, *, minimum=None, exclusive=True, integer=False, unit="", maximum=None):
    """:func:`linkfea.errors.check_number` with the study-file message (``minimum`` ``None``: no
    lower bound but -1e15)."""
    return check_number(v, source=str(src), field=fld, minimum=minimum, exclusive=exclusive, integer=integer,
                        maximum=maximum, unit=f" ({unit})" if unit else "")


def _vector(v, src, fld, n, what, unit, *, bound):
    """A list of ``n`` numbers, each within +-``bound`` (:func:`linkfea.errors.check_array`)."""
    return check_array(v, (n,), source=str(src), field=fld, what=what, unit=f" ({unit})" if unit else "",
                       minimum=-bound, maximum=bound)


def _table(v, src, fld) -> Mapping[str, Any]:
    if not isinstance(v, Mapping):
        raise _err(f"{v!r}: must be a table", src, fld)
    return v


def _keys(table, allowed, src, prefix):
    for k in table:
        if k not in allowed:
            raise _err(f"unknown key {k!r}; valid keys: {_choices(allowed)}", src, f"{prefix}.{k}" if prefix else k)


def _matrix6(v, src, fld) -> np.ndarray:
    M = check_array(v, (6, 6), source=str(src), field=fld, what="a 6x6 array of numbers")
    asym = np.linalg.norm(M - M.T) / max(np.linalg.norm(M), 1e-300)
    if asym > 1e-6:
        raise _err(f"is not symmetric (||M - M^T||/||M|| = {asym:.2e} > 1e-6)", src, fld)
    M = 0.5 * (M + M.T)
    ev = np.linalg.eigvalsh(M)
    if ev[0] <= 0:
        raise _err(f"is not positive definite (smallest eigenvalue {ev[0]:.3e})", src, fld)
    return M
