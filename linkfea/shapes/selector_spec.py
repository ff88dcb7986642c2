"""Selectors written in a definition file, and the union of selectors.

A selector table in TOML names exactly one kind::

    clamp = { plane = { point = [-300, 0, 0], normal = [1, 0, 0] } }
    clamp = { box = { lo = [-301, -50, -50], hi = [-299, 50, 50] } }
    reference = { cylinder = { point = [0, 0, 0], axis = [0, 0, 1], radius = 5 } }
    clamp = { any = [ { cylinder = {...} }, { cylinder = {...} } ] }   # several bolt bores

(``cylinder`` also takes ``extent = [a, b]``, the allowed axial range relative
to ``point``; every kind takes ``tol``, the relative tolerance of
:mod:`linkfea.shapes.selectors`.)  :func:`parse_selector` checks such a table
and returns it normalised (plain lists of floats, so that it hashes into the
cache key); :func:`make_selector` turns the normalised table into a selector
object; :func:`transform_selector` re-expresses a selector after a rigid
placement.  Coordinates are mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..bounds import COORD_MAX
from ..errors import InputError, check_array
from .selectors import Box, Cylinder, Plane

#: Keys of each selector kind: (required, optional).
_KINDS = {
    "plane": (("point", "normal"), ("tol",)),
    "box": (("lo", "hi"), ("tol",)),
    "cylinder": (("point", "axis", "radius"), ("extent", "tol")),
    "any": ((), ()),
}


@dataclass(frozen=True)
class AnyOf:
    """Surfaces matched by any of several selectors (e.g. the bores of four bolts).

    A surface is matched when each of its sample points satisfies one of the
    members; use it with planes and cylinders (a :class:`Box` member is tested
    on the surface samples, not on the bounding box).
    """

    members: tuple

    def contains(self, xyz: np.ndarray) -> np.ndarray:
        out = np.zeros(np.asarray(xyz).shape[:-1], dtype=bool)
        for m in self.members:
            out |= np.asarray(m.contains(xyz), dtype=bool)
        return out


def parse_selector(v: Any, *, field: str, source: str | None = None) -> dict[str, Any]:
    """Check a selector table and return it normalised.

    Raises
    ------
    InputError
        Not a table, not exactly one kind, unknown or missing keys, vectors not
        of three finite numbers, a zero normal or axis, a radius <= 0.
    """
    kinds = ", ".join(_KINDS)
    if not isinstance(v, Mapping) or len(v) != 1:
        raise InputError(f"{v!r}: must be a table with exactly one of {kinds}", source=source, field=field)
    (kind, body), = v.items()
    if kind not in _KINDS:
        raise InputError(f"unknown selector {kind!r}; valid selectors: {kinds}", source=source, field=field)
    where = f"{field}.{kind}"
    if kind == "any":
        if not isinstance(body, (list, tuple)) or not body:
            raise InputError(f"{body!r}: must be a non-empty list of selector tables", source=source, field=where)
        return {"any": [parse_selector(b, field=f"{where}[{i}]", source=source) for i, b in enumerate(body)]}
    if not isinstance(body, Mapping):
        raise InputError(f"{body!r}: must be a table", source=source, field=where)
    required, optional = _KINDS[kind]
    unknown = sorted(set(body) - set(required) - set(optional))
    if unknown:
        raise InputError(f"unknown key {unknown[0]!r}; valid keys: {', '.join(required + optional)}",
                         source=source, field=f"{where}.{unknown[0]}")
    for k in required:
        if k not in body:
            raise InputError("missing", source=source, field=f"{where}.{k}")
    out: dict[str, Any] = {}
    for k, x in body.items():
        f = f"{where}.{k}"
        if k in ("point", "normal", "axis", "lo", "hi"):
            out[k] = _vector(x, 3, f, source)
            if k in ("normal", "axis") and math.hypot(*out[k]) == 0.0:
                raise InputError(f"{x!r}: must not be the zero vector", source=source, field=f)
        elif k == "extent":
            out[k] = _vector(x, 2, f, source)
            if out[k][0] > out[k][1]:
                raise InputError(f"{x!r}: must be [low, high] with low <= high", source=source, field=f)
        else:  # radius, tol
            out[k] = _vector([x], 1, f, source)[0]
            if out[k] <= 0:
                raise InputError(f"{x!r}: must be > 0", source=source, field=f)
    if kind == "box" and any(a > b for a, b in zip(out["lo"], out["hi"])):
        raise InputError(f"lo = {out['lo']} must be <= hi = {out['hi']} in every coordinate",
                         source=source, field=where)
    return {kind: out}


def _vector(x: Any, n: int, field: str, source: str | None) -> list[float]:
    """``n`` numbers within +-``COORD_MAX`` mm, each through :func:`linkfea.errors.check_array`."""
    what = "a number" if n == 1 else f"a list of {n} numbers"
    return check_array(x, (n,), source=source, field=field, what=what, minimum=-COORD_MAX,
                       maximum=COORD_MAX).tolist()


def make_selector(d: Mapping[str, Any]):
    """The selector object of a normalised table (see :func:`parse_selector`)."""
    (kind, body), = d.items()
    if kind == "any":
        return AnyOf(tuple(make_selector(b) for b in body))
    kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in body.items()}
    return {"plane": Plane, "box": Box, "cylinder": Cylinder}[kind](**kw)


def transform_selector(sel, R: np.ndarray, origin: np.ndarray):
    """The selector expressed in new coordinates ``x' = Rᵀ (x − origin)``.

    ``R``'s columns are the new axes in old coordinates.  A :class:`Box` is
    only exact when ``R`` permutes axes; otherwise it becomes the axis-aligned
    box around the rotated corners (a :class:`ValueError` is raised instead, so
    that a user is never given a silently enlarged region).
    """
    R = np.asarray(R, float)
    o = np.asarray(origin, float)

    def pt(p):
        return tuple(float(c) for c in R.T @ (np.asarray(p) - o))

    def vec(v):
        return tuple(float(c) for c in R.T @ np.asarray(v))

    if isinstance(sel, AnyOf):
        return AnyOf(tuple(transform_selector(m, R, o) for m in sel.members))
    if isinstance(sel, Plane):
        return Plane(pt(sel.point), vec(sel.normal), sel.tol)
    if isinstance(sel, Cylinder):
        return Cylinder(pt(sel.point), vec(sel.axis), sel.radius, sel.extent, sel.tol)
    if isinstance(sel, Box):
        if not np.allclose(np.abs(R), np.round(np.abs(R)), atol=1e-12):
            raise ValueError("a box selector can only be placed by an axis-permuting rotation")
        a, b = np.array(pt(sel.lo)), np.array(pt(sel.hi))
        return Box(tuple(map(float, np.minimum(a, b))), tuple(map(float, np.maximum(a, b))), sel.tol)
    raise TypeError(f"not a selector: {sel!r}")
