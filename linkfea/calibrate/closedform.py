"""Closed-form link compliances for the fit loop: rectangular, tube and tapered-web sections.

Each bundled family is approximated by prismatic (or tapered) beam segments whose section
constants are written in closed form (no section mesh), then integrated by
:func:`linkfea.models.beam.segment_compliance` (eq. 13 with Timoshenko shear), so one
evaluation costs microseconds instead of the ~0.2 s of a sectionproperties cut.

* ``box``, ``parallelogram_bar``, ``delta_arm``: the bar's rectangle (``width``/``bar_width`` along y,
  ``height``/``bar_height`` along z) over the whole length; the eyes and hubs are ignored;
* ``puu_limb``: the same with the width multiplied by ``area_factor``;
* ``tube``: the annulus;
* ``taper``, ``orthoglide_foot``: the rectangle varying linearly along x (the foot's web, thickness
  ``web_thickness`` along y, height ``web_root_height`` → ``web_tip_height`` along z, from the
  flange's face ``x = −length + base_thickness`` to the joint centre; the flange, the boss and the
  lightening holes are ignored), integrated over :data:`TAPER_SEGMENTS` segments.

Rectangle: ``A = b h``, ``Iy = b h³/12`` (∫z² dA), ``Iz = h b³/12``, ``J`` by Roark's series
formula, shear coefficient Cowper's ``10(1+ν)/(12+11ν)``; tube: Cowper's annulus coefficient.
These are approximations of the real links: the fit's result is confirmed by FEA
(:mod:`linkfea.calibrate.confirm`), and a start-point correction to a reference model is
available (:func:`correction`).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..errors import InputError
from ..models.beam import segment_compliance
from ..models.sections import SectionProperties

#: Segments of a tapered link (the midpoint section of each; converges as N⁻²).
TAPER_SEGMENTS = 16


def rectangle(b: float, h: float, nu: float) -> SectionProperties:
    """Closed-form constants of a solid ``b`` (y) × ``h`` (z) rectangle, mm."""
    a, c = max(b, h) / 2.0, min(b, h) / 2.0
    J = a * c**3 * (16.0 / 3.0 - 3.36 * c / a * (1.0 - c**4 / (12.0 * a**4)))  # Roark, Table 10.7
    k = 10.0 * (1.0 + nu) / (12.0 + 11.0 * nu)  # Cowper (1966)
    return SectionProperties(b * h, b * h**3 / 12.0, h * b**3 / 12.0, 0.0, J, k, k, (0.0, 0.0), (0.0, 0.0), nu, 0)


def annulus(D: float, d: float, nu: float) -> SectionProperties:
    """Closed-form constants of a tube of outer/inner diameter ``D``/``d`` (``d = 0``: a rod), mm."""
    I = np.pi * (D**4 - d**4) / 64.0
    m = d / D
    k = 6.0 * (1 + nu) * (1 + m * m) ** 2 / ((7 + 6 * nu) * (1 + m * m) ** 2 + (20 + 12 * nu) * m * m)  # Cowper
    return SectionProperties(np.pi * (D * D - d * d) / 4.0, I, I, 0.0, 2 * I, k, k, (0.0, 0.0), (0.0, 0.0), nu, 0)


def _prismatic(L, sec, E, nu):
    return segment_compliance(-L, 0.0, sec, E, nu)


def _tapered(x0, x1, b0, h0, b1, h1, E, nu, n=TAPER_SEGMENTS):
    """``Σ`` over ``n`` midpoint slices of ``Ad(p) c Ad(p)ᵀ`` (the beam integral of
    :mod:`linkfea.models.beam`, vectorised; rectangle sections on the x axis, no offsets)."""
    xs = np.linspace(x0, x1, n + 1)
    xm, dx = 0.5 * (xs[:-1] + xs[1:]), np.diff(xs)
    t = (xm - x0) / (x1 - x0)
    b, h = b0 + t * (b1 - b0), h0 + t * (h1 - h0)
    G = E / (2.0 * (1.0 + nu))
    k = 10.0 * (1.0 + nu) / (12.0 + 11.0 * nu)
    a, c = np.maximum(b, h) / 2.0, np.minimum(b, h) / 2.0
    J = a * c**3 * (16.0 / 3.0 - 3.36 * c / a * (1.0 - c**4 / (12.0 * a**4)))
    A, Iy, Iz = b * h, b * h**3 / 12.0, h * b**3 / 12.0
    fa, fs, ft, fy, fz = dx / (E * A), dx / (k * G * A), dx / (G * J), dx / (E * Iy), dx / (E * Iz)
    # a slice at x (< 0) moves the origin by Ad(x e_x): dy = rz (-x), dz = ry x; twist about the origin
    C = np.zeros((6, 6))
    C[0, 0] = fa.sum()
    C[1, 1] = (fs + fz * xm**2).sum()
    C[2, 2] = (fs + fy * xm**2).sum()
    C[3, 3] = ft.sum()
    C[4, 4] = fy.sum()
    C[5, 5] = fz.sum()
    C[1, 5] = C[5, 1] = (-fz * xm).sum()
    C[2, 4] = C[4, 2] = (fy * xm).sum()
    return C


def _num(p, k):
    return float(p[k])


def link_compliance(family: str, p: Mapping[str, Any], E: float, nu: float) -> np.ndarray:
    """The closed-form 6×6 compliance of a link of ``family`` with parameters ``p`` (link frame).

    Raises
    ------
    InputError
        For a family without a closed form (the valid ones are named).
    """
    if family == "box":
        return _prismatic(_num(p, "length"), rectangle(_num(p, "width"), _num(p, "height"), nu), E, nu)
    if family in ("parallelogram_bar", "delta_arm"):
        return _prismatic(_num(p, "length"), rectangle(_num(p, "bar_width"), _num(p, "bar_height"), nu), E, nu)
    if family == "puu_limb":
        b = _num(p, "bar_width") * float(p.get("area_factor") or 2.0)
        return _prismatic(_num(p, "length"), rectangle(b, _num(p, "bar_height"), nu), E, nu)
    if family == "tube":
        return _prismatic(_num(p, "length"), annulus(_num(p, "outer_diameter"), float(p.get("inner_diameter") or 0.0),
                                                     nu), E, nu)
    if family == "taper":
        L = _num(p, "length")
        return _tapered(-L, 0.0, _num(p, "width_root"), _num(p, "height_root"), _num(p, "width_tip"),
                        _num(p, "height_tip"), E, nu)
    if family == "orthoglide_foot":
        L, t = _num(p, "length"), _num(p, "web_thickness")
        return _tapered(-L + _num(p, "base_thickness"), 0.0, t, _num(p, "web_root_height"), t,
                        _num(p, "web_tip_height"), E, nu)
    raise InputError(f"{family!r}: no closed-form link model; families with one: {', '.join(FAMILIES)}",
                     field="model.links")


#: Families with a closed form.
FAMILIES = ("box", "parallelogram_bar", "delta_arm", "puu_limb", "tube", "taper", "orthoglide_foot")


def correction(C_model, C_reference) -> np.ndarray:
    """The congruence ``S`` with ``S C_model Sᵀ = C_reference`` (both SPD), for a start-point correction.

    ``S = D (C̃_r^{1/2} C̃_m^{-1/2}) D⁻¹`` with ``D = diag(sqrt(diag C_reference))`` and ``C̃ = D⁻¹ C D⁻¹``
    (unit-consistent); then ``S C(p) Sᵀ`` stays symmetric positive definite for every parameter set and
    equals the reference at the start.

    >>> A = np.diag([1.0, 2, 3, 4, 5, 6]); B = np.diag([2.0, 2, 3, 4, 5, 9])
    >>> S = correction(A, B); bool(np.allclose(S @ A @ S.T, B))
    True
    """
    Cm, Cr = np.asarray(C_model, float), np.asarray(C_reference, float)
    d = np.sqrt(np.diag(Cr))
    Dm = Cm / np.outer(d, d)
    Dr = Cr / np.outer(d, d)

    def _pow(M, e):
        w, V = np.linalg.eigh(0.5 * (M + M.T))
        return (V * w**e) @ V.T

    S = _pow(Dr, 0.5) @ _pow(Dm, -0.5)
    return (d[:, None] * S) / d[None, :]
