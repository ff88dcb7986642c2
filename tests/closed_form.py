"""Textbook references for the tests: section constants and cantilever compliances.

Independent of linkfea on purpose (numpy only), so that tests comparing
linkfea's results with these functions compare two separate derivations.

Conventions are those of ``linkfea.conventions`` restated here so this module
stands alone: units mm, N, MPa, rad; wrench ``[Fx, Fy, Fz, Mx, My, Mz]``, twist
``[dx, dy, dz, rx, ry, rz]``, compliance ``t = C w``.  The beam axis is x, the
section lies in the y-z plane, ``Iy = ∫ z² dA`` (bending about y, deflection
along z) and ``Iz = ∫ y² dA`` (bending about z, deflection along y).  A
cantilever is clamped at ``x = -L`` and loaded at its tip, the origin.

References
----------
[TG]  S. Timoshenko, J. N. Goodier, *Theory of Elasticity*, 3rd ed., McGraw-Hill
      1970, §109 (torsion of a rectangular bar, eq. 163 and table).
[C66] G. R. Cowper, "The shear coefficient in Timoshenko's beam theory",
      J. Appl. Mech. 33 (1966) 335-340, table 1.
[PCW] A. Pashkevich, D. Chablat, P. Wenger, *Stiffness analysis of 3-d.o.f.
      overconstrained translational parallel manipulators*, ICRA 2008, eq. 13.
[Y]   W. C. Young, R. G. Budynas, *Roark's Formulas for Stress and Strain*,
      7th ed., table 8.1 (cantilever, end load / end moment) and §8.10
      (shear deflection).

>>> s = rectangle(20.0, 10.0, nu=0.3)
>>> bool(np.isclose(s.A, 200.0)), bool(np.isclose(s.Iy, 20 * 10**3 / 12))
(True, True)
>>> bool(abs(s.J / (20 * 10**3) - 0.229) < 1e-3)      # [TG] table: a/b = 2 → β = 0.229
True
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

__all__ = [
    "Section",
    "rectangle",
    "rectangle_torsion",
    "cowper_rectangle",
    "circle",
    "tube",
    "cowper_circle",
    "cowper_tube",
    "regular_polygon_annulus",
    "cantilever_compliance",
    "castigliano_compliance",
]


class Section(NamedTuple):
    """Constants of a cross-section in the y-z plane, about its centroid.

    Attributes
    ----------
    A : float
        Area, mm².
    Iy, Iz : float
        Second moments ``∫ z² dA`` and ``∫ y² dA``, mm⁴.
    J : float
        Saint-Venant torsion constant, mm⁴.
    ky, kz : float
        Timoshenko shear coefficients for shear along y and along z
        (shear area = k A), dimensionless.
    """

    A: float
    Iy: float
    Iz: float
    J: float
    ky: float
    kz: float


# --------------------------------------------------------------------------- rectangle


def rectangle_torsion(a: float, b: float, *, terms: int = 50) -> float:
    """Saint-Venant torsion constant of a solid rectangle, mm⁴, by the exact series [TG] §109.

    ``J = a b³ [1/3 − (64/π⁵)(b/a) Σ_{n=1,3,5,...} tanh(nπa/(2b)) / n⁵]``
    with ``a ≥ b`` the long and short sides (the arguments are sorted here).
    The series converges as ``n⁻⁵``; 50 odd terms leave a remainder below 1e-9
    of the leading term.

    >>> bool(abs(rectangle_torsion(1.0, 1.0) - 0.1406) < 1e-4)   # square: β = 0.141 [TG]
    True
    """
    a, b = max(a, b), min(a, b)
    n = 2.0 * np.arange(terms) + 1.0
    s = np.sum(np.tanh(n * np.pi * a / (2.0 * b)) / n**5)
    return float(a * b**3 * (1.0 / 3.0 - (64.0 / np.pi**5) * (b / a) * s))


def cowper_rectangle(nu: float) -> float:
    """Cowper's shear coefficient of a solid rectangle, ``10(1+ν)/(12+11ν)`` [C66] table 1.

    The same for both shear directions (Cowper's value does not depend on the aspect ratio).
    """
    return 10.0 * (1.0 + nu) / (12.0 + 11.0 * nu)


def rectangle(width: float, height: float, nu: float = 0.3) -> Section:
    """A solid rectangle, ``width`` along y and ``height`` along z (mm).

    ``A = b h``, ``Iy = b h³/12``, ``Iz = h b³/12``, ``J`` by :func:`rectangle_torsion`,
    ``ky = kz`` by :func:`cowper_rectangle`.
    """
    b, h = float(width), float(height)
    k = cowper_rectangle(nu)
    return Section(A=b * h, Iy=b * h**3 / 12.0, Iz=h * b**3 / 12.0, J=rectangle_torsion(b, h), ky=k, kz=k)


# --------------------------------------------------------------------------- circle / tube


def cowper_circle(nu: float) -> float:
    """Cowper's shear coefficient of a solid circle, ``6(1+ν)/(7+6ν)`` [C66] table 1."""
    return 6.0 * (1.0 + nu) / (7.0 + 6.0 * nu)


def cowper_tube(nu: float, m: float) -> float:
    """Cowper's shear coefficient of a hollow circle with ``m = d/D`` [C66] table 1.

    ``k = 6(1+ν)(1+m²)² / ((7+6ν)(1+m²)² + (20+12ν) m²)``; ``m = 0`` gives the solid circle.
    """
    q = (1.0 + m * m) ** 2
    return 6.0 * (1.0 + nu) * q / ((7.0 + 6.0 * nu) * q + (20.0 + 12.0 * nu) * m * m)


def tube(outer_diameter: float, inner_diameter: float = 0.0, nu: float = 0.3) -> Section:
    """A circular tube (``inner_diameter = 0``: a solid circle), diameters in mm.

    ``A = π(D²−d²)/4``, ``Iy = Iz = π(D⁴−d⁴)/64``, ``J = π(D⁴−d⁴)/32`` (exact: the
    warping function of a circle or annulus vanishes), ``k`` by :func:`cowper_tube`.
    """
    D, d = float(outer_diameter), float(inner_diameter)
    I4 = D**4 - d**4
    k = cowper_tube(nu, d / D)
    return Section(A=np.pi * (D * D - d * d) / 4.0, Iy=np.pi * I4 / 64.0, Iz=np.pi * I4 / 64.0, J=np.pi * I4 / 32.0, ky=k, kz=k)


def circle(diameter: float, nu: float = 0.3) -> Section:
    """A solid circle: :func:`tube` with no bore."""
    return tube(diameter, 0.0, nu)


def regular_polygon_annulus(R: float, r: float, n: int) -> tuple[float, float]:
    """Exact ``(A, I)`` of a regular n-gon ring, vertices on circles of radii ``R`` and ``r``.

    Derivation: the n-gon of circumradius R is n triangles (centre, two vertices at
    angle θ = 2π/n apart).  Area of one is ``R² sin θ / 2``; its polar moment about
    the centre is ``(area/6)(|P1|² + |P2|² + P1·P2) = R⁴ sin θ (2 + cos θ)/12``.
    By the n-fold symmetry (n ≥ 3) ``Iy = Iz = Ip/2``.  So
    ``A = n sin θ (R² − r²)/2`` and ``I = n sin θ (2 + cos θ)(R⁴ − r⁴)/24``,
    which tend to the circle's ``π(R²−r²)`` and ``π(R⁴−r⁴)/4`` as n → ∞.

    This is the polygon shapely's ``Point.buffer`` produces (vertices on the circle),
    so sectionproperties can be checked on it without chord error.
    """
    th = 2.0 * np.pi / n
    A = n * np.sin(th) * (R * R - r * r) / 2.0
    I = n * np.sin(th) * (2.0 + np.cos(th)) * (R**4 - r**4) / 24.0
    return float(A), float(I)


# --------------------------------------------------------------------------- cantilever


def cantilever_compliance(L, E, G, A, Iy, Iz, J, ky=None, kz=None) -> np.ndarray:
    """6×6 tip compliance of a prismatic cantilever, clamp at ``x = -L``, tip at the origin.

    Euler-Bernoulli entries of [PCW] eq. 13 ([Y] table 8.1)::

        C[dx,Fx] = L/(EA)          C[rx,Mx] = L/(GJ)
        C[dy,Fy] = L³/(3EIz)       C[rz,Mz] = L/(EIz)      C[dy,Mz] = C[rz,Fy] = +L²/(2EIz)
        C[dz,Fz] = L³/(3EIy)       C[ry,My] = L/(EIy)      C[dz,My] = C[ry,Fz] = −L²/(2EIy)

    plus, when ``ky`` / ``kz`` are given, Timoshenko's shear deflection ``L/(k G A)``
    on ``C[dy,Fy]`` / ``C[dz,Fz]`` ([Y] §8.10; the section rotation is unchanged).

    Signs, derived from first principles (not copied from the paper): the slope of the
    deflected axis is ``dv/dx = rz`` (a rotation about +z turns +x towards +y) and
    ``dw/dx = −ry`` (a rotation about +y turns +x towards −z).  A tip moment ``Mz``
    gives the constant curvature ``rz' = Mz/(EIz)``, so with ``v(−L) = v'(−L) = 0``,
    ``v(0) = Mz L²/(2EIz) > 0``: a positive Mz bends the cantilever towards +y.  A tip
    moment ``My`` gives ``ry' = My/(EIy)``, ``w' = −ry``, ``w(0) = −My L²/(2EIy)``.
    Maxwell-Betti makes C symmetric.  This confirms [PCW] eq. 13: ``k_26 > 0``,
    ``k_35 < 0``.

    Parameters
    ----------
    L : float
        Length, mm.
    E, G : float
        Young's and shear moduli, MPa.
    A, Iy, Iz, J : float
        Section area (mm²), second moments and torsion constant (mm⁴).
    ky, kz : float, optional
        Shear coefficients; ``None`` (both) gives Euler-Bernoulli.
    """
    C = np.zeros((6, 6))
    C[0, 0] = L / (E * A)
    C[1, 1] = L**3 / (3.0 * E * Iz)
    C[2, 2] = L**3 / (3.0 * E * Iy)
    if ky is not None:
        C[1, 1] += L / (ky * G * A)
    if kz is not None:
        C[2, 2] += L / (kz * G * A)
    C[3, 3] = L / (G * J)
    C[4, 4] = L / (E * Iy)
    C[5, 5] = L / (E * Iz)
    C[1, 5] = C[5, 1] = L**2 / (2.0 * E * Iz)
    C[2, 4] = C[4, 2] = -(L**2) / (2.0 * E * Iy)
    return C


def castigliano_compliance(
    L: float,
    E: float,
    G: float,
    A: Callable,
    Iy: Callable,
    Iz: Callable,
    J: Callable,
    ky: Callable | None = None,
    kz: Callable | None = None,
    *,
    points: int = 200,
) -> np.ndarray:
    """Tip compliance of a straight cantilever of varying section, by Castigliano's theorem.

    The section constants are functions of ``x`` in ``[−L, 0]`` (clamp at ``−L``, tip at
    0), vectorised over numpy arrays.  A tip wrench ``(F, M)`` at the origin gives, at the
    section through ``p = (x, 0, 0)``, the resultants ``F`` and ``M − p × F =
    (Mx, My + x Fz, Mz − x Fy)``.  The complementary energy

        U = ½ ∫ [Fx²/EA + Fy²/(ky G A) + Fz²/(kz G A) + Mx²/GJ
                 + (My + x Fz)²/EIy + (Mz − x Fy)²/EIz] dx

    is quadratic in the wrench and ``C = ∂²U/∂w²`` ([Y] §8.1, unit-load method).
    Shear terms are dropped when ``ky`` / ``kz`` is ``None``.  The integral is done by
    Gauss-Legendre with ``points`` nodes (exact for polynomial integrands of degree
    < 2·points; for smooth tapers the error is negligible).

    With constant constants it equals :func:`cantilever_compliance`.
    """
    xi, wi = np.polynomial.legendre.leggauss(points)
    x = -L / 2.0 + (L / 2.0) * xi
    w = (L / 2.0) * wi
    a, iy, iz, j = (np.broadcast_to(np.asarray(f(x), dtype=float), x.shape) for f in (A, Iy, Iz, J))
    C = np.zeros((6, 6))
    C[0, 0] = np.sum(w / (E * a))
    C[3, 3] = np.sum(w / (G * j))
    C[1, 1] = np.sum(w * x**2 / (E * iz))
    C[2, 2] = np.sum(w * x**2 / (E * iy))
    if ky is not None:
        C[1, 1] += np.sum(w / (np.broadcast_to(ky(x), x.shape) * G * a))
    if kz is not None:
        C[2, 2] += np.sum(w / (np.broadcast_to(kz(x), x.shape) * G * a))
    C[4, 4] = np.sum(w / (E * iy))
    C[5, 5] = np.sum(w / (E * iz))
    C[1, 5] = C[5, 1] = np.sum(w * (-x) / (E * iz))
    C[2, 4] = C[4, 2] = np.sum(w * x / (E * iy))
    return C
