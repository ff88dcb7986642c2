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

Optional hooks of a family module: ``regions(params) -> tuple[str, ...]`` (the names of the
material regions the family builds, see :func:`region_names`; ``build`` then fills
:attr:`ShapeBuild.regions`), ``default_block_thickness(params) -> float``
(mm, read by :mod:`linkfea.spec`) and ``normalise(params, *, source) -> dict``
(called by :func:`check_params` after the per-field checks, e.g. to record a
file's checksum in the parameters so that it enters the cache key).

Parameter kinds (:class:`Param`): ``"float"``, ``"int"``, ``"str"``, ``"path"``
(a file name, resolved relative to the directory of the definition file and
stored as an absolute path; it must exist), ``"vector"`` (three numbers),
``"selector"`` (a geometric selector table, see
:func:`linkfea.shapes.selector_spec.parse_selector`) and ``"table"`` (any TOML
table, checked by the family's ``check``/``normalise``).

Bundled families: ``box``, ``tube``, ``parallelogram_bar``, ``puu_limb``,
``delta_arm``, ``orthoglide_foot``, ``step``, ``l_bracket`` (and ``taper`` when present).
"""

from __future__ import annotations

import importlib
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any, Mapping

from ..bounds import COORD_MAX, LENGTH_MAX, LENGTH_MIN
from ..errors import InputError, check_number, value_repr
from ..reference import BlockOptions  # noqa: F401  (the families' build API; defined with the reference body)
from .selector_spec import parse_selector
from .selectors import Box, Cylinder, Plane, Selector  # noqa: F401  (re-export)

logger = logging.getLogger(__name__)

#: Modules of this package that define families; a name whose module does not
#: exist (yet) is skipped, so that families written by others can be listed early.
_FAMILY_MODULES = (
    "box",
    "tube",
    "taper",
    "parallelogram_bar",
    "puu_limb",
    "delta_arm",
    "orthoglide_foot",
    "step",
    "l_bracket",
)
#: Parameter kinds understood by :func:`check_params`.
PARAM_KINDS = ("float", "int", "str", "path", "vector", "selector", "table")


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
        One of :data:`PARAM_KINDS`.
    choices
        Allowed values for ``"str"`` parameters.
    optional
        The parameter may be left out although it has no default; it is then
        ``None`` in the validated parameters.
    """

    doc: str
    default: Any = None
    minimum: float | None = 0.0
    exclusive: bool = True
    kind: str = "float"
    choices: tuple[str, ...] = ()
    optional: bool = False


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
        Volume of the link alone (without block), mm³: the closed form where the
        family has one, else the CAD volume (``gmsh.model.occ.getMass``), or ``None``.
    regions
        Material regions: name -> OCC volume tags (a partition of ``link``; see
        :func:`region_names`).  Empty: every link volume is in the family's first region.
    extra
        Family-specific facts; bundled families set ``volume_source``
        (``"analytic"`` or ``"cad"``) and ``reference_point`` (the origin, mm).
    """

    link: tuple[int, ...]
    clamp: Selector
    reference: Selector
    length: float
    block: tuple[int, ...] = ()
    volume: float | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)
    regions: Mapping[str, tuple[int, ...]] = field(default_factory=dict)


#: The material region of a family without regions.
DEFAULT_REGION = "link"


def region_names(fam: ModuleType, params: Mapping[str, Any]) -> tuple[str, ...]:
    """The material regions a family builds with ``params`` (its optional ``regions(params)`` hook,
    else ``("link",)``); ``[material.REGION]`` tables of a link file name them."""
    hook = getattr(fam, "regions", None)
    return tuple(hook(params)) if hook is not None else (DEFAULT_REGION,)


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
        full = f"{__name__}.{mod}"
        try:
            m = importlib.import_module(full)
        except ModuleNotFoundError as exc:
            if exc.name != full:
                raise
            logger.debug("family module %s not present; skipped", full)
            continue
        out[m.NAME] = m
    return out


def check_params(fam: ModuleType, raw: Mapping[str, Any], *, source: str | None = None) -> dict[str, Any]:
    """Validate ``raw`` against ``fam.PARAMETERS`` and ``fam.check``; fill defaults.

    Validation is idempotent: the result passes ``check_params`` again unchanged
    (paths are already absolute, selector tables already normalised).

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
        if name not in raw or (p.optional and raw[name] is None):
            if p.optional:
                out[name] = None
            elif p.default is None:
                raise InputError(f"missing; {p.doc}", source=source, field=where)
            else:
                out[name] = p.default
            continue
        out[name] = _check_value(p, raw[name], where, source)
    normalise = getattr(fam, "normalise", None)
    if normalise is not None:
        out = normalise(out, source=source)
    msg = fam.check(out)
    if msg:
        raise InputError(msg, source=source)
    return out


def _check_value(p: Param, v: Any, where: str, source: str | None) -> Any:
    if p.kind == "str":
        if not isinstance(v, str) or (p.choices and v not in p.choices):
            allowed = f"one of {', '.join(p.choices)}" if p.choices else "a string"
            raise InputError(f"{v!r}: must be {allowed}", source=source, field=where)
        return v
    if p.kind == "path":
        return _check_path(p, v, where, source)
    if p.kind == "vector":
        if not isinstance(v, (list, tuple)) or len(v) != 3:
            raise InputError(f"{value_repr(v)}: must be a list of three numbers; {p.doc}", source=source, field=where)
        return [_finite(x, p, where, source, minimum=-COORD_MAX, maximum=COORD_MAX) for x in v]
    if p.kind == "selector":
        return parse_selector(v, field=where, source=source)
    if p.kind == "table":
        if not isinstance(v, Mapping):
            raise InputError(f"{value_repr(v)}: must be a table; {p.doc}", source=source, field=where)
        return dict(v)
    lo = p.minimum
    if lo == 0.0 and p.exclusive and p.kind == "float":
        lo = LENGTH_MIN  # a dimension: (1e-3, 1e5] mm (linkfea.bounds)
    v = _finite(v, p, where, source, minimum=lo, exclusive=p.exclusive, maximum=LENGTH_MAX,
                integer=p.kind == "int")
    return int(v) if p.kind == "int" else float(v)


def _finite(v: Any, p: Param, where: str, source: str | None, *, minimum=None, exclusive=False,
            maximum=None, integer=False) -> float:
    """:func:`linkfea.errors.check_number` with the parameter's documentation in the message."""
    try:
        return check_number(v, minimum=minimum, exclusive=exclusive, maximum=maximum, integer=integer)
    except InputError as e:
        raise InputError(f"{e.detail}; {p.doc}", source=source, field=where) from None


def _check_path(p: Param, v: Any, where: str, source: str | None) -> str:
    """A file name relative to the definition file's directory -> an existing absolute path."""
    if not isinstance(v, str) or not v:
        raise InputError(f"{v!r}: must be a file name (string); {p.doc}", source=source, field=where)
    path = Path(v).expanduser()
    if not path.is_absolute():
        base = Path(source).parent if source and Path(source).is_file() else Path.cwd()
        path = base / path
    if not path.is_file():
        raise InputError(f"{v!r}: no such file ({path.resolve()})", source=source, field=where)
    return str(path.resolve())
