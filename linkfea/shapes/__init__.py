"""Link families: parametric solids built with gmsh's OpenCASCADE kernel.

Each family is a module of this package registered in :data:`FAMILIES`.  A
family module provides

``NAME``
    the family name used in ``[link] family = ...``;
``PARAMETERS``
    a dict ``name -> Param`` of its dimensions (mm) and options;
``check(params) -> str | None``
    cross-field constraints beyond ``PARAMETERS`` (return a message naming the
    field and the allowed range, or ``None``);
``build(params, *, block) -> ShapeBuild``
    called inside an open gmsh session (:func:`linkfea.mesh.gmsh_session`);
    creates the OCC volumes of the link in the link frame (origin at the
    reference point, x along the link from the clamped end, see
    :mod:`linkfea.conventions`) and, when ``block`` is a
    :class:`BlockOptions`, the auxiliary pseudo-rigid reference body
    touching the link on the reference surfaces.  It does not fragment,
    synchronise-and-mesh or add physical groups: :mod:`linkfea.mesh` does.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any, Mapping

from ..errors import InputError
from .selectors import Box, Cylinder, Plane, Selector  # noqa: F401  (re-export)

_FAMILY_MODULES = ("box", "tube")


@dataclass(frozen=True)
class Param:
    """One parameter of a family.

    Parameters
    ----------
    doc
        Meaning, with its unit.
    default
        ``None`` when the parameter is required.
    minimum
        Lower bound; ``exclusive`` makes it strict.
    kind
        ``"float"``, ``"int"`` or ``"str"``.
    choices
        Allowed values for ``"str"`` parameters.
    """

    doc: str
    default: Any = None
    minimum: float | None = 0.0
    exclusive: bool = True
    kind: str = "float"
    choices: tuple[str, ...] = ()


@dataclass(frozen=True)
class BlockOptions:
    """The auxiliary pseudo-rigid body: its thickness away from the reference surface, mm."""

    thickness: float


@dataclass(frozen=True)
class ShapeBuild:
    """What a family's ``build`` returns.

    Attributes
    ----------
    link
        OCC volume tags of the link solid(s).
    clamp
        Selector of the boundary surfaces fixed to the ground (the link origin).
    reference
        Selector of the boundary surfaces the reference body is attached to
        (tied by the ``rigid`` model, loaded and read by ``distributing``,
        shared with the block by ``block``).
    block
        OCC volume tags of the pseudo-rigid block (empty unless asked for).
    length
        Distance from the clamped end to the reference point along x, mm.
    volume
        Analytic volume of the link alone (without block), mm³, or ``None``.
    """

    link: tuple[int, ...]
    clamp: Selector
    reference: Selector
    length: float
    block: tuple[int, ...] = ()
    volume: float | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)


def family(name: str, *, source: str | None = None) -> ModuleType:
    """The family module called ``name``; an :class:`InputError` lists the valid names."""
    fams = families()
    if name not in fams:
        raise InputError(
            f"unknown family {name!r}; valid families: {', '.join(sorted(fams))}",
            source=source,
            field="link.family",
        )
    return fams[name]


def families() -> dict[str, ModuleType]:
    """All registered families, by name."""
    out = {}
    for mod in _FAMILY_MODULES:
        m = importlib.import_module(f"{__name__}.{mod}")
        out[m.NAME] = m
    return out


def check_params(fam: ModuleType, raw: Mapping[str, Any], *, source: str | None = None) -> dict[str, Any]:
    """Validate ``raw`` against ``fam.PARAMETERS`` and ``fam.check``; fill defaults.

    Raises
    ------
    InputError
        One line naming the file, the field ``link.<name>``, the value and what is allowed.
    """
    spec: Mapping[str, Param] = fam.PARAMETERS
    unknown = sorted(set(raw) - set(spec))
    if unknown:
        raise InputError(
            f"unknown key {unknown[0]!r} for family {fam.NAME!r}; valid keys: {', '.join(spec)}",
            source=source,
            field=f"link.{unknown[0]}",
        )
    out: dict[str, Any] = {}
    for name, p in spec.items():
        where = f"link.{name}"
        if name not in raw:
            if p.default is None:
                raise InputError(f"missing; {p.doc}", source=source, field=where)
            out[name] = p.default
            continue
        v = raw[name]
        if p.kind == "str":
            if not isinstance(v, str) or (p.choices and v not in p.choices):
                raise InputError(f"{v!r}: must be one of {', '.join(p.choices)}", source=source, field=where)
            out[name] = v
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InputError(f"{v!r}: must be a number; {p.doc}", source=source, field=where)
        if p.kind == "int" and int(v) != v:
            raise InputError(f"{v!r}: must be a whole number; {p.doc}", source=source, field=where)
        if v != v or v in (float("inf"), float("-inf")):
            raise InputError(f"{v!r}: must be a finite number; {p.doc}", source=source, field=where)
        if p.minimum is not None and (v <= p.minimum if p.exclusive else v < p.minimum):
            rel = ">" if p.exclusive else ">="
            raise InputError(f"{v!r}: must be {rel} {p.minimum:g}; {p.doc}", source=source, field=where)
        out[name] = int(v) if p.kind == "int" else float(v)
    msg = fam.check(out)
    if msg:
        raise InputError(msg, source=source)
    return out
