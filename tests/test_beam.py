"""Beam model (eq. 13) from sliced sections vs closed-form theory.

References: tests/closed_form.py (eq. 13, Timoshenko & Goodier torsion, Cowper) and
hand derivations written out in each test.

Tolerances
----------
- Entries built from A, Iy, Iz only: the sliced polygons of box and tube are exact (the box)
  or the exact inscribed 128-gon (the tube), and sectionproperties integrates polygons
  exactly, so 1e-9 relative.
- The torsion entry uses J from the warping FE: 1e-3 (see test_sections.py).
- The tube against the true circle: the polygon's chord error, θ²/6 on A and θ²/3 on I and J
  (θ = 2π/128), with a factor 1.5 of margin.
- Timoshenko shear terms: sectionproperties' energy shear coefficients differ from Cowper's by
  up to 8 % at ν = 0.3 (see linkfea/models/sections.py), i.e. 1/k by up to 9 %, so the
  transverse translation entries may differ by 10 % of the shear share φ = (L/kGA) / C[dy,Fy].
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import closed_form as cf
from linkfea.errors import GeometryError, InputError
from linkfea.models import SectionProperties, beam_compliance, link_sections, single_beam
from linkfea.models.surface import link_surface, slice_section
from linkfea.shapes import check_params, family

E, NU = 2.1e5, 0.3
G = E / (2 * (1 + NU))
EXACT = 1e-9
J_TOL = 1e-3
TORSION = (3, 3)


def _rel(C, ref, mask):
    """Largest relative error over the entries in mask, relative to each entry."""
    return float(np.max(np.abs(C - ref)[mask] / np.abs(ref)[mask]))


def _masks(ref):
    nz = np.abs(ref) > 0
    tors = np.zeros_like(nz)
    tors[TORSION] = True
    return nz & ~tors, tors, ~nz


def _check(C, ref, *, exact=EXACT, torsion=J_TOL):
    plain, tors, zero = _masks(ref)
    assert _rel(C, ref, plain) < exact
    assert _rel(C, ref, tors) < torsion
    # entries zero in theory: zero up to round-off/shear-centre noise relative to the scale of their row and column
    scale = np.sqrt(np.outer(np.diag(ref), np.diag(ref)))
    assert np.all(np.abs(C[zero]) < 1e-6 * scale[zero])


BOX = {"length": 300.0, "width": 20.0, "height": 10.0}


def test_box_euler_equals_eq13():
    m = single_beam("box", BOX, E, NU, theory="euler")
    s = cf.rectangle(20.0, 10.0, NU)
    _check(m.matrix, cf.cantilever_compliance(300.0, E, G, s.A, s.Iy, s.Iz, s.J))
    assert m.stations == (-150.0,) and m.breaks == (-300.0, 0.0)


def test_box_timoshenko_vs_cowper():
    m = single_beam("box", BOX, E, NU, theory="timoshenko")
    s = cf.rectangle(20.0, 10.0, NU)
    ref = cf.cantilever_compliance(300.0, E, G, s.A, s.Iy, s.Iz, s.J, s.ky, s.kz)
    for i, I in ((1, s.Iz), (2, s.Iy)):
        phi = (300.0 / (s.ky * G * s.A)) / ref[i, i]
        assert m.matrix[i, i] == pytest.approx(ref[i, i], rel=0.10 * phi)
        assert m.matrix[i, i] > 300.0**3 / (3 * E * I)           # shear makes it softer
    mask = np.ones((6, 6), bool)
    mask[1, 1] = mask[2, 2] = False
    _check(np.where(mask, m.matrix, ref), ref)


def test_tube_against_polygon_and_circle():
    p = {"length": 250.0, "outer_diameter": 20.0, "inner_diameter": 14.0}
    m = single_beam("tube", p, E, NU, theory="euler", segments=128)
    A, I = cf.regular_polygon_annulus(10.0, 7.0, 128)
    t = cf.tube(20.0, 14.0, NU)
    # exact for the polygon (J of the ring ≈ its polar moment 2I, see test_sections.py)
    _check(m.matrix, cf.cantilever_compliance(250.0, E, G, A, I, I, t.J), torsion=1.5 * (2 * math.pi / 128) ** 2 / 3)
    # and for the true circle within the chord error
    th2 = (2 * math.pi / 128) ** 2
    _check(m.matrix, cf.cantilever_compliance(250.0, E, G, t.A, t.Iy, t.Iz, t.J), exact=1.5 * th2 / 3,
           torsion=1.5 * th2 / 3)


def test_solid_rod_timoshenko_nu0():
    # at ν = 0 the energy shear coefficient of a circle equals Cowper's 6/7 (FE error 1e-4)
    p = {"length": 100.0, "outer_diameter": 20.0, "inner_diameter": 0.0}
    m = single_beam("tube", p, E, 0.0, theory="timoshenko")
    A, I = cf.regular_polygon_annulus(10.0, 0.0, 128)
    k = cf.cowper_circle(0.0)
    ref = cf.cantilever_compliance(100.0, E, E / 2, A, I, I, 2 * I, k, k)
    phi = (100.0 / (k * E / 2 * A)) / ref[1, 1]
    assert m.matrix[1, 1] == pytest.approx(ref[1, 1], rel=1e-3 * phi + EXACT)
    assert m.matrix[2, 2] == pytest.approx(ref[2, 2], rel=1e-3 * phi + EXACT)


def _section(**kw):
    base = dict(area=200.0, iy=2000.0 / 12 * 10, iz=8000.0 / 12 * 5, iyz=0.0, j=4000.0, ky=0.85, kz=0.85,
                centroid=(0.0, 0.0), shear_centre=(0.0, 0.0), nu=NU, elements=0)
    base.update(kw)
    return SectionProperties(**base)


def test_offset_centroid_by_hand():
    # Beam axis at y = yc (the section centroid), force Fx at the origin.  The force's moment about
    # the axis point (0, yc, 0) is M = -(p × F) = (0, 0, yc Fx): the beam stretches by L/EA and
    # bends with rz = yc Fx L/(E Iz); the origin, offset by -yc from the axis, moves along x by
    # rz · yc more: C[dx,Fx] = L/EA + yc² L/(E Iz), C[rz,Fx] = yc L/(E Iz),
    # C[dy,Fx] = yc L²/(2 E Iz).
    L, yc = 120.0, 7.0
    s = _section(centroid=(yc, 0.0), shear_centre=(yc, 0.0))
    C = beam_compliance(L, s, E, NU, theory="euler")
    assert C[0, 0] == pytest.approx(L / (E * s.area) + yc**2 * L / (E * s.iz), rel=1e-12)
    assert C[5, 0] == pytest.approx(yc * L / (E * s.iz), rel=1e-12)
    assert C[1, 0] == pytest.approx(yc * L**2 / (2 * E * s.iz), rel=1e-12)
    assert np.allclose(C, C.T, rtol=0, atol=1e-15 * np.abs(C).max())


def test_offset_shear_centre_couples_shear_and_twist():
    # Shear centre at +ez above the centroid: a force Fy through the centroid has the torque
    # T = ez Fy about the shear centre, so rx = ez L/(G J) Fy and, by Maxwell, dy under Mx too;
    # C[dy,Fy] gains ez² L/(G J).
    L, ez = 80.0, 3.0
    s = _section(shear_centre=(0.0, ez))
    C = beam_compliance(L, s, E, NU, theory="euler")
    C0 = beam_compliance(L, _section(), E, NU, theory="euler")
    assert C[3, 1] == pytest.approx(ez * L / (G * s.j), rel=1e-12)
    assert C[1, 3] == pytest.approx(C[3, 1], rel=1e-12)
    assert C[1, 1] - C0[1, 1] == pytest.approx(ez**2 * L / (G * s.j), rel=1e-9)
    assert C[3, 2] == 0.0


def test_product_of_inertia_rotated_section():
    # A section with principal axes turned by α about x: its bending compliance in y-z is the
    # principal one rotated, C_rot[rot block] = R diag(L/EI1, L/EI2) Rᵀ.  Built from Iy, Iz, Iyz
    # by the Mohr transformation.
    L, a = 100.0, 0.3
    I1, I2 = 5000.0, 800.0          # about the principal axes y', z'
    c, s_ = math.cos(a), math.sin(a)
    # y' = (c, s) in (y, z); ∫z² = I1 c² + I2 s² ... with I1 = ∫z'², I2 = ∫y'²
    iy = I1 * c**2 + I2 * s_**2
    iz = I1 * s_**2 + I2 * c**2
    iyz = (I2 - I1) * s_ * c
    C = beam_compliance(L, _section(iy=iy, iz=iz, iyz=iyz), E, NU, theory="euler")
    R = np.array([[c, -s_], [s_, c]])            # columns: y', z' in (y, z)
    ref = R @ np.diag([L / (E * I1), L / (E * I2)]) @ R.T
    np.testing.assert_allclose(C[4:, 4:], ref, rtol=1e-12)


def test_bad_input():
    with pytest.raises(InputError, match="theory"):
        single_beam("box", BOX, E, NU, theory="bernoulli")
    with pytest.raises(InputError, match="at = "):
        single_beam("box", BOX, E, NU, at=10.0)
    with pytest.raises(InputError, match="unknown family"):
        single_beam("nope", BOX, E, NU)
    with pytest.raises(GeometryError, match="does not cut"):
        link_sections(family("box"), check_params(family("box"), BOX), [5.0])


def test_trimesh_slice_of_box_surface():
    # The trimesh path (surface mesh + plane section) gives the exact rectangle on a box.
    fam = family("box")
    surf = link_surface(fam, check_params(fam, BOX))
    assert surf.mesh.volume == pytest.approx(300 * 20 * 10, rel=EXACT)
    for x in (-299.0, -150.0, -12.345):
        poly = slice_section(surf, x)
        assert poly.area == pytest.approx(200.0, rel=EXACT)
        assert poly.bounds == pytest.approx((-10.0, -5.0, 10.0, 5.0), abs=EXACT)
    with pytest.raises(GeometryError, match="does not cut"):
        slice_section(surf, 1.0)


def test_trimesh_slice_of_short_tube():
    # A curved surface: slice points lie on mesh edges between vertices on the circle, so the
    # polygon is inside the circle; with 64 elements per circle its area is within θ²/6·1.5 (θ = 2π/64)
    # below the annulus and above 0.99 of it.
    fam = family("tube")
    p = check_params(fam, {"length": 10.0, "outer_diameter": 20.0, "inner_diameter": 12.0})
    surf = link_surface(fam, p, segments=64)
    poly = slice_section(surf, -5.0)
    t = cf.tube(20.0, 12.0)
    assert len(poly.interiors) == 1
    assert t.A * (1 - 1.5 * (2 * math.pi / 64) ** 2 / 6) < poly.area < t.A


def test_cut_of_a_link_built_from_touching_volumes():
    # Two 10×10 boxes side by side (touching along y = 0) are one 20×10 link: one section.
    import types

    from linkfea.shapes import Plane, ShapeBuild

    def build(p, *, block=None):
        import gmsh

        occ = gmsh.model.occ
        a = occ.addBox(-100, -10, -5, 100, 10, 10)
        b = occ.addBox(-100, 0, -5, 100, 10, 10)
        return ShapeBuild(link=(a, b), clamp=Plane((-100, 0, 0), (1, 0, 0)),
                          reference=Plane((0, 0, 0), (1, 0, 0)), length=100.0)

    fam = types.SimpleNamespace(NAME="two", build=build)
    (q,) = link_sections(fam, {"length": 100.0}, [-50.0])
    assert q.geom_type == "Polygon" and not q.interiors
    assert q.area == pytest.approx(200.0, rel=EXACT)
    assert q.bounds == pytest.approx((-10.0, -5.0, 10.0, 5.0), abs=EXACT)


def test_doctests():
    import doctest

    import linkfea.models.beam as beam

    res = doctest.testmod(beam)
    assert res.attempted > 0 and res.failed == 0


def test_length_from_the_build_when_params_have_none():
    # (the `step` family's length is optional): the beam then spans the build's length.
    import types

    from linkfea.shapes import Plane, ShapeBuild

    def build(p, *, block=None):
        import gmsh

        gmsh.model.occ.addBox(-120, -10, -5, 120, 20, 10)
        return ShapeBuild(link=(1,), clamp=Plane((-120, 0, 0), (1, 0, 0)),
                          reference=Plane((0, 0, 0), (1, 0, 0)), length=120.0)

    fam = types.SimpleNamespace(NAME="nolength", build=build)
    m = single_beam(fam, {"length": None}, E, NU, theory="euler")
    s = cf.rectangle(20.0, 10.0, NU)
    assert m.breaks == (-120.0, 0.0)
    assert m.matrix[2, 2] == pytest.approx(120.0**3 / (3 * E * s.Iy), rel=EXACT)
