"""Materials: Young's modulus E (MPa) and Poisson's ratio nu, by name or given directly.

The named materials live in ``<data>/materials.toml`` (see :mod:`linkfea.paths`),
one table per name with ``E``, ``nu`` and an optional ``description``.

>>> m = material_by_name("steel")
>>> (m.E, m.nu)
(210000.0, 0.3)
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

from .bounds import E_MAX, E_MIN
from .errors import InputError, value_repr
from .paths import materials_file
from .tomlio import read_toml

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Material:
    """An isotropic linear elastic material.

    Attributes
    ----------
    E
        Young's modulus, MPa (N/mm²), > 0.
    nu
        Poisson's ratio, in (-1, 0.5).
    name
        Name in the material table, or ``None`` when E and nu were given directly.
    density
        Mass density in t/mm³ (the mass unit consistent with mm, N, MPa: 1 t/mm³ = 1e12 kg/m³;
        steel 7.85e-9), ``None`` when unknown.  Not part of the cache key (no compliance depends on it).
    """

    E: float
    nu: float
    name: str | None = None
    density: float | None = None  # t/mm³ (mm-N-MPa consistent: 7.85e-9 for steel), None if unknown


def check_material(E, nu, *, name: str | None = None, source: str | None = None,
                   prefix: str = "material", density=None) -> Material:
    """Validate ``E``, ``nu`` (and ``density``, t/mm³, if given) and return a :class:`Material`.

    Raises
    ------
    InputError
        ``E`` not a finite number > 0, or ``nu`` not a number in (-1, 0.5).
    """
    for key, v in (("E", E), ("nu", nu)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or abs(v) > E_MAX or not math.isfinite(v):
            raise InputError(f"{value_repr(v)}: must be a finite number", source=source, field=f"{prefix}.{key}")
    if not E_MIN <= E <= E_MAX:  # linkfea.bounds: 1/E and E*I stay finite
        raise InputError(f"{value_repr(E)}: must be in [{E_MIN:g}, {E_MAX:g}] (Young's modulus, MPa)",
                         source=source, field=f"{prefix}.E")
    if not -1.0 < nu < 0.5:
        raise InputError(f"{nu!r}: must be in (-1, 0.5) (Poisson's ratio)", source=source,
                         field=f"{prefix}.nu")
    if density is not None:
        if (isinstance(density, bool) or not isinstance(density, (int, float)) or abs(density) > 1
                or not math.isfinite(density)
                or not 0 < density < 1e-6):
            raise InputError(f"{value_repr(density)}: must be a number in (0, 1e-6) (density, t/mm³; steel 7.85e-9)",
                             source=source, field=f"{prefix}.density")
        density = float(density)
    return Material(E=float(E), nu=float(nu), name=name, density=density)


def load_materials(path: str | Path | None = None) -> dict[str, Material]:
    """All named materials of the table at ``path`` (default: :func:`linkfea.paths.materials_file`)."""
    path = Path(path) if path is not None else materials_file()
    table = read_toml(path)
    out = {}
    for name, entry in table.items():
        if not isinstance(entry, dict):
            raise InputError(f"{entry!r}: must be a table with E and nu", source=str(path), field=name)
        out[name] = check_material(entry.get("E"), entry.get("nu"), name=name, source=str(path),
                                   prefix=name, density=entry.get("density"))
    return out


def material_by_name(name: str, *, source: str | None = None, field: str = "material.name") -> Material:
    """The named material; an :class:`InputError` lists the valid names."""
    table = load_materials()
    if not isinstance(name, str) or name not in table:
        raise InputError(f"unknown material {name!r}; valid materials: {', '.join(sorted(table))}",
                         source=source, field=field)
    return table[name]
