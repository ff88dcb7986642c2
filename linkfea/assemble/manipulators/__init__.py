"""The bundled manipulators: ``"puu"`` (3-PUU), ``"orthoglide"`` (3-PRPaR) and ``"delta"`` (3-RRPaR).

Each is a frozen dataclass of documented geometry parameters and link data with

``inverse_kinematics(points) -> InverseKinematics``
    rigid inverse kinematics at world points ``(P, 3)`` (mm), vectorised;
    :class:`~linkfea.errors.KinematicsError` naming the posture and the chain outside the workspace;
``chains(points) -> tuple[Chain, Chain, Chain]``
    the VJM chains of :mod:`linkfea.assemble.chain`, batched over the postures, each ending at
    the platform point with machine-aligned axes;
``example(**overrides)``
    an instance with aluminium eq.-13 beam links, for demonstrations and benchmarks.

>>> m = build("orthoglide", foot_compliance=None, leg_compliance=None, geometry={"leg_length": 310.25})
>>> type(m).__name__, m.leg_length
('Orthoglide', 310.25)
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

import numpy as np

from ...bounds import COORD_MAX
from ...errors import InputError, check_array, check_number
from ._common import InverseKinematics  # noqa: F401  (re-export)
from .delta import Delta
from .orthoglide import Orthoglide
from .puu import PUU

#: Registry: type name -> class.
MANIPULATORS = {"puu": PUU, "orthoglide": Orthoglide, "delta": Delta}

#: Fields that are not geometry (set through their own keys, not ``[manipulators.*.geometry]``).
_NON_GEOMETRY = ("foot_compliance", "leg_compliance", "actuator_stiffness", "parallelogram")


def manipulator_class(kind: str, *, source: str | None = None, field: str | None = None):
    """The class registered under ``kind``; :class:`InputError` listing the valid names otherwise."""
    try:
        return MANIPULATORS[kind]
    except (KeyError, TypeError):
        raise InputError(f"unknown manipulator type {kind!r}: must be one of {sorted(MANIPULATORS)}",
                         source=source, field=field) from None


def geometry_parameters(kind: str) -> tuple[str, ...]:
    """Names of the geometry parameters of a manipulator type (keys of ``[manipulators.*.geometry]``)."""
    cls = manipulator_class(kind)
    return tuple(f.name for f in dataclasses.fields(cls) if f.name not in _NON_GEOMETRY)


#: Array-valued geometry parameters: shape and description.
_ARRAYS = {"placement": ((4, 4), "a 4x4 homogeneous matrix"),
           "foot_frame": ((3, 3), "a 3x3 rotation matrix [[...], [...], [...]] (columns: the foot's axes)"),
           "foot_offset": ((3,), "[x, y, z] (mm)"), "tool_offset": ((3,), "[x, y, z] (mm)")}


def build(kind: str, *, foot_compliance, leg_compliance, actuator_stiffness: float | None = None,
          parallelogram: str | None = None, geometry: Mapping[str, Any] | None = None,
          source: str | None = None, field: str | None = None):
    """Build a manipulator of type ``kind``.

    ``foot_compliance`` / ``leg_compliance`` ``None`` take the type's example (beam) links.
    ``geometry`` overrides documented geometry parameters; unknown keys raise :class:`InputError`.
    """
    cls = manipulator_class(kind, source=source, field=f"{field}.type" if field else "type")
    ex = cls.example()
    kw: dict[str, Any] = {}
    allowed = geometry_parameters(kind)
    for key, val in dict(geometry or {}).items():
        if key not in allowed:
            raise InputError(f"unknown geometry parameter {key!r} for {kind}: must be one of {sorted(allowed)}",
                             source=source, field=f"{field}.geometry.{key}" if field else f"geometry.{key}")
        if key in _ARRAYS:  # nested lists of numbers, each through errors.check_number
            fld = f"{field}.geometry.{key}" if field else f"geometry.{key}"
            shape, what = _ARRAYS[key]
            val = check_array(val, shape, source=source, field=fld, what=what, minimum=-COORD_MAX,
                              maximum=COORD_MAX)
        elif isinstance(val, bool) or isinstance(val, (int, float)):
            fld = f"{field}.geometry.{key}" if field else f"geometry.{key}"
            val = check_number(val, source=source, field=fld, minimum=None)
        kw[key] = val
    if actuator_stiffness is not None:
        kw["actuator_stiffness"] = actuator_stiffness
    if parallelogram is not None:
        if kind == "puu":
            raise InputError(f"parallelogram = {parallelogram!r} given for a puu (it has no parallelogram)",
                             source=source, field=f"{field}.parallelogram" if field else "parallelogram")
        kw["parallelogram"] = parallelogram
    kw["foot_compliance"] = ex.foot_compliance if foot_compliance is None else foot_compliance
    kw["leg_compliance"] = ex.leg_compliance if leg_compliance is None else leg_compliance
    try:
        return cls(**kw)
    except InputError as e:
        if source is None and field is None:
            raise
        f = e.field or ""
        if field and f.startswith(kind + "."):
            f = field + f[len(kind):]
        raise InputError(e.detail, source=source, field=f or field) from None
    except (TypeError, ValueError) as e:
        raise InputError(f"bad geometry for {kind}: {e}", source=source, field=field) from None


__all__ = ["MANIPULATORS", "PUU", "Orthoglide", "Delta", "InverseKinematics", "build", "manipulator_class",
           "geometry_parameters"]
