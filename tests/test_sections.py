"""Section constants by sectionproperties vs closed-form theory (tests/closed_form.py).

Tolerances
----------
- A, Iy, Iz of polygons: sectionproperties integrates them exactly on straight-edged
  polygons (quadratic triangles, exact quadrature), so 1e-9 relative (round-off).
- J (warping FE, 6-node triangles): the error falls roughly as h^3.5; at the default mesh
  (300 triangles) a rectangle is within ~2e-4; we allow 1e-3.
- Shear centre of a doubly symmetric section: zero up to the FE error of the shear
  functions, measured ~1e-6 of the section size at 300 triangles; we allow 1e-4 of the size.
- Quantities from the FE solution (J, k, shear centre) of the same section meshed at another
  place differ by mesh noise: 1e-4 relative (each is within 2e-4 of the exact value).
- Shear coefficients at ν = 0: the Saint-Venant flexure solution is exactly parabolic
  for a rectangle (k = 5/6) and Cowper's values coincide with the energy ones; FE error
  ~1e-5 at the default mesh, we allow 1e-3.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import MultiPolygon, Point, Polygon, box

import closed_form as cf
from linkfea.errors import GeometryError, InputError
from linkfea.models.sections import clear_cache, section_properties

EXACT = 1e-9
J_TOL = 1e-3
K_TOL = 1e-3


@pytest.mark.parametrize("b,h", [(20.0, 10.0), (10.0, 10.0), (6.0, 30.0)], ids=["2:1", "square", "1:5"])
def test_rectangle(b, h):
    s = section_properties(box(-b / 2, -h / 2, b / 2, h / 2), nu=0.3)
    ref = cf.rectangle(b, h, 0.3)
    assert s.area == pytest.approx(ref.A, rel=EXACT)
    assert s.iy == pytest.approx(ref.Iy, rel=EXACT)       # ∫ z² dA, z along the height
    assert s.iz == pytest.approx(ref.Iz, rel=EXACT)
    assert abs(s.iyz) < EXACT * ref.Iy
    assert s.j == pytest.approx(ref.J, rel=J_TOL)
    assert s.centroid == pytest.approx((0.0, 0.0), abs=EXACT * b)
    assert s.shear_centre == pytest.approx((0.0, 0.0), abs=1e-4 * max(b, h))  # doubly symmetric


def test_torsion_converges_with_observed_rate():
    # Error of J against the exact series on a 2:1 rectangle for growing meshes; P2 triangles
    # should converge at least as h² (h ∝ elements^-1/2) — in practice ≈ h^3.5.
    ref = cf.rectangle_torsion(20.0, 10.0)
    n = np.array([40, 160, 640])
    err = [abs(section_properties(box(-10, -5, 10, 5), nu=0.3, elements=int(k)).j / ref - 1) for k in n]
    rate = np.polyfit(np.log(1 / np.sqrt(n)), np.log(err), 1)[0]
    assert rate > 2.5, (err, rate)


def test_shear_coefficients_nu0_equal_cowper():
    r = section_properties(box(-10, -5, 10, 5), nu=0.0)
    assert (r.ky, r.kz) == pytest.approx((5 / 6, 5 / 6), rel=K_TOL)
    c = section_properties(Point(0, 0).buffer(10, quad_segs=32), nu=0.0)
    assert (c.ky, c.kz) == pytest.approx((cf.cowper_circle(0.0),) * 2, rel=K_TOL)


def test_shear_coefficients_direction_and_nu():
    # A wide rectangle (20 along y, 10 along z) sheared along z (across the short side) has the
    # non-uniform shear stress over the width: its kz must be the smaller one.  With ν = 0.3 the
    # energy values stay within 8 % of Cowper's (the two definitions differ, see sections.py).
    r = section_properties(box(-10, -5, 10, 5), nu=0.3)
    assert r.kz < r.ky
    k = cf.cowper_rectangle(0.3)
    assert r.ky == pytest.approx(k, rel=0.08) and r.kz == pytest.approx(k, rel=0.08)
    sq = section_properties(box(-5, -5, 5, 5), nu=0.3)
    assert sq.ky == pytest.approx(sq.kz, rel=1e-6)    # square: by symmetry


def test_annulus_polygon():
    # shapely's buffer with quad_segs = 32 is the inscribed 128-gon: A and I are exact for it.
    R, r, n = 10.0, 7.0, 128
    poly = Point(0, 0).buffer(R, quad_segs=n // 4).difference(Point(0, 0).buffer(r, quad_segs=n // 4))
    s = section_properties(poly, nu=0.0)
    A, I = cf.regular_polygon_annulus(R, r, n)
    assert s.area == pytest.approx(A, rel=EXACT)
    assert s.iy == pytest.approx(I, rel=EXACT) and s.iz == pytest.approx(I, rel=EXACT)
    # Against the true circle: the polygon's chord error on I is θ²/3 (θ = 2π/n), 8e-4 here,
    # and J follows I (the warping of a near-circular ring is nearly zero): allow 1.5 θ²/3.
    th2 = (2 * math.pi / n) ** 2
    t = cf.tube(2 * R, 2 * r, 0.0)
    assert s.j == pytest.approx(t.J, rel=1.5 * th2 / 3)
    assert s.ky == pytest.approx(cf.cowper_tube(0.0, r / R), rel=K_TOL)


def test_offset_section_moves_centroid_only():
    # Translating a section changes its centroid by the translation and nothing else.
    a = section_properties(box(-10, -5, 10, 5), nu=0.3)
    b = section_properties(box(-10 + 3, -5 - 7, 10 + 3, 5 - 7), nu=0.3)
    assert b.centroid == pytest.approx((3.0, -7.0), abs=1e-9)
    assert b.shear_centre == pytest.approx((3.0, -7.0), abs=1e-4 * 20)
    for f in ("area", "iy", "iz"):
        assert getattr(b, f) == pytest.approx(getattr(a, f), rel=EXACT)
    for f in ("j", "ky", "kz"):
        assert getattr(b, f) == pytest.approx(getattr(a, f), rel=1e-4)


def test_channel_shear_centre():
    # Thin-walled channel: web (height h between flange mid-lines) on z, flanges of width b
    # (from the web mid-line) towards +y, thickness t.  Shear centre on the far side of the web at
    # e = 3 b² / (6 b + h) from the web mid-line (Timoshenko & Gere, thin-walled theory).  The
    # thin-wall idealisation is first order in t/b: with t/b = 1/20 allow 5 % (measured 0.3 %).
    b, h, t = 40.0, 80.0, 2.0
    web = box(-t / 2, -h / 2 - t / 2, t / 2, h / 2 + t / 2)
    top = box(t / 2, h / 2 - t / 2, b, h / 2 + t / 2)
    bot = box(t / 2, -h / 2 - t / 2, b, -h / 2 + t / 2)
    s = section_properties(web.union(top).union(bot), nu=0.3)
    e = 3 * b**2 / (6 * b + h)
    assert s.shear_centre[0] == pytest.approx(-e, rel=0.05)
    assert s.shear_centre[1] == pytest.approx(0.0, abs=1e-4 * h)
    assert s.iz > 0 and s.centroid[0] > 0        # the centroid lies towards the flanges


def test_disconnected_parts_combine():
    # Two 10×4 bars whose centres are 30 apart along y: A and J add, Iz by the parallel-axis
    # theorem, Iy adds.
    one = box(-5, -2, 5, 2)
    two = MultiPolygon([box(-20, -2, -10, 2), box(10, -2, 20, 2)])
    s1, s2 = section_properties(one, nu=0.3), section_properties(two, nu=0.3)
    ref = cf.rectangle(10.0, 4.0, 0.3)
    assert s2.area == pytest.approx(2 * ref.A, rel=EXACT)
    assert s2.iy == pytest.approx(2 * ref.Iy, rel=EXACT)
    assert s2.iz == pytest.approx(2 * (ref.Iz + ref.A * 15.0**2), rel=EXACT)
    assert s2.j == pytest.approx(2 * ref.J, rel=J_TOL) and s1.j == pytest.approx(ref.J, rel=J_TOL)
    assert s2.centroid == pytest.approx((0.0, 0.0), abs=1e-9)


def test_cache_hit_returns_same_object():
    clear_cache()
    p = box(0, 0, 3, 2)
    assert section_properties(p, nu=0.3) is section_properties(Polygon(p.exterior.coords), nu=0.3)
    assert section_properties(p, nu=0.3) is not section_properties(p, nu=0.2)


def test_bad_input():
    with pytest.raises(InputError, match="nu"):
        section_properties(box(0, 0, 1, 1), nu=0.5)
    with pytest.raises(InputError, match="elements"):
        section_properties(box(0, 0, 1, 1), elements=2.5)
    with pytest.raises(GeometryError, match="empty or invalid"):
        section_properties(Polygon())
