"""Beam model of a link (eq. 13 of Pashkevich, Chablat & Wenger), from its real cross-section.

A straight prismatic beam segment runs along x on the centroidal line of its
section, from ``x0`` to ``x1`` (``x0 < x1 <= 0``, the clamp side first).  Its
compliance is returned in the link frame about the link's reference point (the
origin), see :mod:`linkfea.conventions`.

Derivation (stated once, used by :mod:`linkfea.models.multibeam` too)
---------------------------------------------------------------------
Let the tip point of the segment be ``p = (x1, yc, zc)`` (``yc, zc`` the
centroid).  A wrench ``w`` at ``p`` produces at the section a distance ``s``
before the tip (``s ∈ [−l, 0]``, ``l = x1 − x0``) the resultants
``w_s = Ad(s)ᵀ w`` with ``Ad(s) = [[I, s X], [0, I]]``, ``X = skew(e_x)``.  A slice
``ds`` deforms by the twist ``c w_s ds`` (``c`` the section compliance per length,
below), which moves the tip by ``Ad(s) c w_s ds``.  So

    C_p = ∫ Ad(s) c Ad(s)ᵀ ds = [[l a − (l²/2)(X bᵀ + b Xᵀ) + (l³/3) X d Xᵀ,  l b − (l²/2) X d],
                                 [(…)ᵀ,                                       l d]]

for ``c = [[a, b], [bᵀ, d]]``, and about the origin ``C = Ad(p) C_p Ad(p)ᵀ``
(:func:`linkfea.conventions.transform_compliance`).  With ``c`` diagonal this is
eq. 13 with ``C[dy, Mz] = +l²/(2 E Iz)``, ``C[dz, My] = −l²/(2 E Iy)``.

Section compliance per length ``c``: the resultants at the centroid
``[Fx, Fy, Fz, Mx, My, Mz]`` give the normal force ``N = Fx``, the shear forces
``Vy, Vz``, the bending moments ``My, Mz`` and the torque about the *shear
centre* ``T = Mx − ey Fz + ez Fy`` (``e`` = shear centre − centroid).  With
``D = diag(1/EA, 1/(ky G A), 1/(kz G A), 1/(G J))`` on ``(N, Vy, Vz, T)`` and the
inverse of ``E [[Iy, −Iyz], [−Iyz, Iz]]`` on ``(My, Mz)`` (from ``σ = E(ε − y κz +
z κy)``), ``c = Tᵀ D T``.  Euler-Bernoulli drops the shear terms.  So an offset
shear centre couples transverse force and twist; an offset centroid moves the
beam axis off the link's x axis and is accounted for by the transport.  The
cross shear flexibility ``Vy``-``Vz`` of unsymmetric sections is neglected.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Mapping

import numpy as np

from ..conventions import skew, transform_compliance
from ..errors import InputError
from ..mesh import gmsh_session
from ..shapes import check_params, family
from .sections import SectionProperties

logger = logging.getLogger(__name__)

THEORIES = ("timoshenko", "euler")


@dataclass(frozen=True, eq=False)
class BeamModel:
    """A link modelled by one or more serial beam segments.

    Attributes
    ----------
    matrix : (6, 6) ndarray
        Compliance in the link frame about the reference point (see :mod:`linkfea.conventions`).
    theory : str
        ``"timoshenko"`` or ``"euler"``.
    breaks : tuple of float
        Segment ends along x, mm, from the clamp (``−L``) to the tip.
    stations : tuple of float
        Where the sections were cut, mm: one per segment for the one-cut scheme (the single
        beam, or ``multibeam(..., stations=...)``), every Gauss cut for the effective
        sections of :func:`linkfea.models.multibeam.multibeam`.
    sections : tuple of SectionProperties
        One per segment (the cut, or the segment's effective section).
    """

    matrix: np.ndarray
    theory: str
    breaks: tuple[float, ...]
    stations: tuple[float, ...]
    sections: tuple[SectionProperties, ...]

    @property
    def stiffness(self) -> np.ndarray:
        """``inv(matrix)``."""
        return np.linalg.inv(self.matrix)


def section_compliance(section: SectionProperties, E: float, nu: float, *, theory: str = "timoshenko",
                       G: float | None = None) -> np.ndarray:
    """Compliance per unit length ``c`` (6×6) of a section, resultants taken at its centroid.

    See the module docstring for the derivation.  Units: the diagonal is
    ``1/(EA)`` (1/N), ``1/(kGA)`` (1/N), ``1/(GJ)``, ``1/(EI)`` (1/(N·mm²)).
    ``G`` (MPa) defaults to the isotropic ``E / 2(1 + nu)``; an orthotropic beam along its material
    axis 1 passes ``E = E1`` and ``G = G12`` (:meth:`linkfea.materials.Material.beam_moduli`).
    """
    _check_theory(theory)
    G = E / (2.0 * (1.0 + nu)) if G is None else float(G)
    A = section.area
    ey = section.shear_centre[0] - section.centroid[0]
    ez = section.shear_centre[1] - section.centroid[1]
    T = np.eye(6)
    T[3, 1], T[3, 2] = ez, -ey
    D = np.zeros((6, 6))
    D[0, 0] = 1.0 / (E * A)
    if theory == "timoshenko":
        D[1, 1] = 1.0 / (section.ky * G * A)
        D[2, 2] = 1.0 / (section.kz * G * A)
    D[3, 3] = 1.0 / (G * section.j)
    D[4:, 4:] = np.linalg.inv(E * np.array([[section.iy, -section.iyz], [-section.iyz, section.iz]]))
    return T.T @ D @ T


def segment_compliance(x0: float, x1: float, section: SectionProperties, E: float, nu: float, *,
                       theory: str = "timoshenko", G: float | None = None) -> np.ndarray:
    """Compliance of a prismatic segment from ``x0`` to ``x1`` on its centroidal line, about the origin.

    Parameters
    ----------
    x0, x1 : float
        Clamp-side and tip-side ends along x, mm (``x0 < x1``).
    section
        Its (constant) section.
    E, nu
        Young's modulus (MPa) and Poisson's ratio.
    theory
        ``"timoshenko"`` (with shear deflection) or ``"euler"``.
    """
    if not x1 > x0:
        raise InputError(f"segment from x = {x0:g} to {x1:g} mm: the end must lie beyond the start")
    l = float(x1 - x0)
    c = section_compliance(section, E, nu, theory=theory, G=G)
    a, b, d = c[:3, :3], c[:3, 3:], c[3:, 3:]
    X = skew([1.0, 0.0, 0.0])
    Cp = np.empty((6, 6))
    Cp[:3, :3] = l * a - (l * l / 2.0) * (X @ b.T + b @ X.T) + (l**3 / 3.0) * (X @ d @ X.T)
    Cp[:3, 3:] = l * b - (l * l / 2.0) * (X @ d)
    Cp[3:, :3] = Cp[:3, 3:].T
    Cp[3:, 3:] = l * d
    p = np.array([x1, section.centroid[0], section.centroid[1]])
    return transform_compliance(Cp, np.eye(3), p)


def beam_compliance(length: float, section: SectionProperties, E: float, nu: float, *,
                    theory: str = "timoshenko", G: float | None = None) -> np.ndarray:
    """Eq. 13: a prismatic cantilever of ``length`` (clamp at ``x = −length``) in the link frame.

    The beam axis is the section's centroidal line ``(y, z) = centroid``; the result is
    about the link origin (the transport from the beam's tip point is included).

    >>> s = SectionProperties(200.0, 1e4 / 6, 2e4 / 3, 0.0, 4580.0, 0.85, 0.85, (0.0, 0.0), (0.0, 0.0), 0.3, 0)
    >>> C = beam_compliance(300.0, s, 2.1e5, 0.3, theory="euler")
    >>> bool(np.isclose(C[1, 5], 300.0**2 / (2 * 2.1e5 * s.iz)))
    True
    """
    return segment_compliance(-float(length), 0.0, section, E, nu, theory=theory, G=G)


def resolve_family(fam, params):
    """``(module, validated params)`` from a family module or name."""
    if isinstance(fam, str):
        fam = family(fam)
        params = check_params(fam, params)
    return fam, dict(params)


def _length(fam: ModuleType, params: Mapping[str, Any]) -> float:
    """The family's link length, read from its parameters or, failing that, from a build."""
    if isinstance(params.get("length"), (int, float)) and not isinstance(params.get("length"), bool):
        return float(params["length"])
    with gmsh_session("length"):
        return float(fam.build(dict(params), block=None).length)


def _check_theory(theory: str) -> None:
    if theory not in THEORIES:
        raise InputError(f"theory = {theory!r}: must be one of {', '.join(THEORIES)}", field="model.theory")
