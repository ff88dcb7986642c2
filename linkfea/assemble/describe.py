"""Chains described as data (a TOML table) → :class:`~linkfea.assemble.chain.Chain`.

:func:`chain_from_dict` validates a plain dict and builds the elements of :mod:`.chain`; a
``"parallelogram"`` element becomes the three elements of
:func:`linkfea.assemble.parallelogram.parallelogram_elements`.  This module sits above both
(it imports them, they do not import it).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from ..errors import InputError, check_number
from .chain import JOINT_KINDS, Chain, Fixed, Joint, Spring, rotation, translation, universal
from .parallelogram import DEFAULT_ELEMENT_MODEL, parallelogram_elements

#: Element types understood by :func:`chain_from_dict`.
ELEMENT_TYPES = ("fixed", "revolute", "prismatic", "universal", "spring", "parallelogram")


def _fixed_from_dict(d: Mapping, source, fld) -> np.ndarray:
    if "matrix" in d:
        return np.asarray(d["matrix"], dtype=float)
    T = translation(*_vec3(d.get("translation", (0, 0, 0)), source, f"{fld}.translation"))
    rots = d.get("rotation", [])
    if isinstance(rots, Mapping):
        rots = [rots]
    for j, r in enumerate(rots):
        if not isinstance(r, Mapping) or set(r) - {"axis", "angle"} or "axis" not in r:
            raise InputError(f"must be {{axis = ..., angle = <rad>}}, got {r!r}", source=source,
                             field=f"{fld}.rotation[{j}]")
        T = T @ rotation(r["axis"], float(r.get("angle", 0.0)))
    return T


def _vec3(v, source, fld):
    a = np.asarray(v, dtype=float)
    if a.shape != (3,):
        raise InputError(f"{v!r}: must be a list of 3 numbers (mm)", source=source, field=fld)
    return a


_KEYS = {
    "fixed": {"type", "name", "matrix", "translation", "rotation"},
    "revolute": {"type", "name", "axis", "value", "role", "stiffness"},
    "prismatic": {"type", "name", "axis", "value", "role", "stiffness"},
    "universal": {"type", "name", "axes", "values"},
    "spring": {"type", "name", "compliance", "stiffness"},
    "parallelogram": {"type", "name", "bar_compliance", "length", "width", "q", "model"},
}


def chain_from_dict(d: Mapping, source: str | None = None) -> Chain:
    """Build a :class:`Chain` from a plain dict (e.g. a TOML table), with validation.

    Format::

        name = "leg1"
        [[elements]]
        type = "fixed"            # matrix = 4x4 list, or translation = [x, y, z] (mm) and
        translation = [0, 0, 100] #   rotation = {axis = "z", angle = 0.3} (rad) or a list of them
        [[elements]]
        type = "prismatic"        # or "revolute"
        axis = "x"                # "x" | "y" | "z" | "-x" ... | [ax, ay, az]
        value = 12.0              # mm or rad
        role = "actuated"         # "passive" (default) | "actuated" | "locked"
        stiffness = 2.0e4         # K_act, only for role = "actuated"
        [[elements]]
        type = "universal"
        axes = ["x", "y"]
        values = [0.1, -0.2]
        [[elements]]
        type = "spring"
        compliance = [[...6 rows of 6...]]   # or stiffness = ...
        [[elements]]
        type = "parallelogram"    # eq. 14 done right, see linkfea.assemble.parallelogram
        bar_compliance = [[...]]  # ONE bar, its link frame
        length = 310.0            # mm
        width = 80.0              # mm, distance between the bars
        q = 0.2                   # rad
        model = "analytic"        # "numeric" | "analytic" (eq. 17) | "closed-form"

    Errors are :class:`~linkfea.errors.InputError` naming ``source`` and the field
    (``elements[3].type``) and listing the valid choices.

    >>> ch = chain_from_dict({"name": "c", "elements": [{"type": "revolute", "axis": "z"}]})
    >>> ch.elements[0].kind
    'revolute'
    """
    if not isinstance(d, Mapping):
        raise InputError(f"a chain must be a table, got {type(d).__name__}", source=source)
    name = str(d.get("name", ""))
    els = d.get("elements")
    if not isinstance(els, Sequence) or isinstance(els, (str, bytes)) or not els:
        raise InputError("must be a non-empty list of element tables", source=source, field="elements")
    out: list = []
    for i, e in enumerate(els):
        fld = f"elements[{i}]"
        if not isinstance(e, Mapping):
            raise InputError(f"must be a table, got {e!r}", source=source, field=fld)
        typ = e.get("type")
        if typ not in ELEMENT_TYPES:
            raise InputError(f"type = {typ!r}: must be one of {list(ELEMENT_TYPES)}", source=source,
                             field=f"{fld}.type")
        extra = set(e) - _KEYS[typ]
        if extra:
            raise InputError(f"unknown key(s) {sorted(extra)} for a {typ}: allowed {sorted(_KEYS[typ])}",
                             source=source, field=fld)
        _check_leaves(e, source, fld)
        ename = str(e.get("name", f"{typ}{i}"))
        try:
            if typ == "fixed":
                out.append(Fixed(_fixed_from_dict(e, source, fld), name=ename))
            elif typ in JOINT_KINDS:
                out.append(Joint(typ, e.get("axis", "z"), e.get("value", 0.0), role=e.get("role", "passive"),
                                 stiffness=e.get("stiffness"), name=ename))
            elif typ == "universal":
                axes, vals = e.get("axes"), e.get("values", (0.0, 0.0))
                if not isinstance(axes, Sequence) or len(axes) != 2 or len(vals) != 2:
                    raise InputError("a universal joint needs axes = [a1, a2] and values = [q1, q2]")
                out.extend(universal(axes[0], axes[1], vals[0], vals[1], name=ename))
            elif typ == "spring":
                out.append(Spring(compliance=e.get("compliance"), stiffness=e.get("stiffness"), name=ename))
            else:
                missing = [k for k in ("bar_compliance", "length", "width") if k not in e]
                if missing:
                    raise InputError(f"a parallelogram needs {missing}")
                out.extend(parallelogram_elements(e["bar_compliance"], float(e["length"]), float(e["width"]),
                                                  float(e.get("q", 0.0)), model=e.get("model", DEFAULT_ELEMENT_MODEL),
                                                  name=ename))
        except InputError as err:
            if err.source is None and err.field is None:
                raise InputError(err.detail, source=source, field=fld) from None
            raise
        except (TypeError, ValueError, OverflowError) as err:
            raise InputError(f"invalid {typ}: {err}", source=source, field=fld) from None
    return Chain(tuple(out), name=name)


def _check_leaves(e: Mapping, source, fld: str) -> None:
    """Every number of an element table through :func:`linkfea.errors.check_number` (finite,
    |x| <= 1e15, no booleans: an element has no true/false field), before any arithmetic."""
    stack = [(f"{fld}.{k}", v) for k, v in e.items()]
    while stack:
        f, v = stack.pop()
        if isinstance(v, Mapping):
            stack.extend((f"{f}.{k}", x) for k, x in v.items())
        elif isinstance(v, (list, tuple)):
            stack.extend((f"{f}[{j}]", x) for j, x in enumerate(v))
        elif isinstance(v, (bool, int, float)) and not isinstance(v, np.ndarray):
            check_number(v, source=source, field=f, minimum=None)
