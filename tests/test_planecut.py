"""Sections of a free-form STEP part from its triangulation put back on the CAD (issue #11 item 3).

:func:`linkfea.models.planecut.plane_sections` replaces OpenCASCADE's boolean of the planes with a
solid whose faces are all B-splines (the bundled STEP foot): the cut :func:`link_cut` returns for
it must be today's within the documented section-mesh error.  References and tolerances:

* The boolean route (today's path, still the code for analytic solids and the fallback; forced
  here by declaring every face analytic): the polygons of both routes are inscribed in the same
  exact section curves with at least 128 segments per full circle, vertices on the curves; they
  differ only where the vertices sit along a curved edge.  So the geometric integrals (A, Iy, Iz,
  Iyz, centroid) differ by at most twice the chord error of the curved parts, ``θ²/6`` of their
  area (θ = 2π/128: 4e-4; the foot's curved section edges are its bolt circles, 1.3e-5 of the
  flange's area): ``GEOM_TOL`` 1e-4 of A, I (Iyz and the centroid of ``sqrt(Iy Iz)`` and the
  size).  The warping constants (J, shear coefficients) are solved on section meshes of the two
  polygons: within the documented section-mesh error ``SECTION_MESH_ERROR`` (5.6e-3, README
  "Beam models"; shear centre 1.1e-4 of the size), the bound the issue sets; so are the single-
  and multi-beam compliances (each entry of ``sqrt(C_ii C_jj)``).
* Closed forms of the foot's CAD (it is the ``orthoglide_foot`` family's solid, placed): every
  polygon vertex lies on a face of the part — the web's planes ``|y| = t/2``, ``|z| = h(x)/2``,
  the boss and bore cylinders ``z² + x² = R²``, the lightening holes ``z² + (x - x_c)² = r²``,
  the bolt holes ``(y - y_c)² + (z - z_c)² = r²``, the flange's edges — within ``ON_CAD`` (1e-9 mm:
  Newton stops at 1e-12 of the part's size, 1.5e-10 mm, on ``x - x_plane`` and the move along the
  curve; measured: <= 8e-11 mm, also 0.13 mm from a Ø14 hole's edge, where the plane is nearly
  tangent to the hole).  The triangulation's own slice misses the curved faces by its chord error (~1e-3
  mm): checked to fail this test with the projection switched off.
* A tube written as an all-B-spline STEP (``convertToNURBS``): every vertex on ``r = 10`` or
  ``r = 8`` within ``ON_CAD``, the area of the annulus within ``π θ² R²/6`` of ``π (R² - r²)``
  (an inscribed polygon of edges subtending at most θ), its torsion constant within ``1.5 θ²/3``
  of the true tube's (the chord error, as tests/test_fast_sections.py's 128-gon annulus).  Not
  against the boolean's polygons: gmsh's 1-D mesh of the boolean's B-spline cut circles there has
  fewer than 128 segments per circle (its area is 4.5e-4 short), coarser than the new route's.
* A failed check of the route (:class:`NotExact`; e.g. a plane within the triangulation's chord
  error bound of a face's end) falls back on the boolean: bit-for-bit its polygons; an analytic
  solid (a parametric family) never takes the route.
"""

from __future__ import annotations

import importlib
import logging
import math

import closed_form as cf
import numpy as np
import pytest

from linkfea.errors import GeometryError
from linkfea.materials import beam_moduli
from linkfea.mesh import gmsh_session
from linkfea.models import (
    beam_models,
    link_features,
    link_sections,
    multibeam,
    section_properties,
    single_beam,
)
from linkfea.models.sections import clear_cache
from linkfea.shapes import check_params, family
from linkfea.shapes import orthoglide_foot as foot_family
from linkfea.spec import load_link

surface = importlib.import_module("linkfea.models.surface")
planecut = importlib.import_module("linkfea.models.planecut")
cuts = importlib.import_module("linkfea.models.cuts")

GEOM_TOL = 1e-4
SECTION_MESH_ERROR = 5.6e-3
SHEAR_CENTRE_ERROR = 1.1e-4
ON_CAD = 1e-9
THETA = 2 * math.pi / 128
STEP, FOOT = "geometry/orthoglide_foot_step.toml", "geometry/orthoglide_foot.toml"


def _link(path):
    spec = load_link(path)
    E, G, nu, _ = beam_moduli(spec.region_laws())
    return family(spec.family), dict(spec.params), E, G, nu


def _boolean(m):
    """Today's boolean route for every solid (the faces declared analytic)."""
    m.setattr(surface, "free_form", lambda gmsh, faces: False)


class _Spy:
    """Counts the cuts by the triangulation route that came through (no fallback on the boolean)."""

    def __init__(self, m):
        self.calls = 0
        real = surface.plane_sections
        polygon = surface._polygon_from_segments

        def spy(*a, **k):
            out = real(*a, **k)
            self.calls += 1
            return out

        def closed(*a, **k):   # a strict (route) polygon that does not close undoes the count
            try:
                return polygon(*a, **k)
            except planecut.NotExact:
                self.calls -= 1 if k.get("strict") else 0
                raise
        m.setattr(surface, "plane_sections", spy)
        m.setattr(surface, "_polygon_from_segments", closed)


def _model_planes(monkeypatch, fam, params, E, G, nu):
    """The planes the single beam and the multi-beam (N = 4) cut, in one list."""
    got = []
    real = cuts.link_cut

    def spy(fam, params, plan, **kw):
        c = real(fam, params, plan, **kw)
        got.extend(c.xs)
        return c
    with monkeypatch.context() as m:
        m.setattr(cuts, "link_cut", spy)
        beam_models(fam, params, E, nu, G=G, n=4)
    clear_cache()
    return got


def _planes(fam, params, k=6):
    """A grid of planes and one in the middle of every feature piece (the bore's, x = 0, holds the
    Ø36 boss cylinder's seam line: a B-rep edge in the plane)."""
    f = link_features(fam, params)
    inner = [0.5 * (a + b) for a, b in zip(f.xs[:-1], f.xs[1:])]
    return inner + list(np.linspace(f.xmin, f.xmax, k + 2)[1:-1])


def _vertices(poly):
    rings = [r for g in getattr(poly, "geoms", [poly]) for r in [g.exterior, *g.interiors]]
    return np.vstack([np.asarray(r.coords)[:-1] for r in rings])


def _assert_same_section(a, b, what):
    pa, pb = section_properties(a, nu=0.33), section_properties(b, nu=0.33)
    size = math.hypot(b.bounds[2] - b.bounds[0], b.bounds[3] - b.bounds[1])
    rot = math.sqrt(pb.iy * pb.iz)
    assert pa.area == pytest.approx(pb.area, rel=GEOM_TOL), what
    assert pa.iy == pytest.approx(pb.iy, rel=GEOM_TOL) and pa.iz == pytest.approx(pb.iz, rel=GEOM_TOL), what
    assert abs(pa.iyz - pb.iyz) <= GEOM_TOL * rot, what
    assert math.dist(pa.centroid, pb.centroid) <= GEOM_TOL * size, what
    for name in ("j", "ky", "kz"):
        assert getattr(pa, name) == pytest.approx(getattr(pb, name), rel=SECTION_MESH_ERROR), f"{what}: {name}"
    assert math.dist(pa.shear_centre, pb.shear_centre) <= SHEAR_CENTRE_ERROR * size, what


def _foot_residual(v: np.ndarray, x: float) -> np.ndarray:
    """Distance (mm) of section vertices ``v`` (y, z) at ``x`` from the nearest face of the foot."""
    p = dict(load_link(FOOT).params)
    y, z = np.abs(v[:, 0]), np.abs(v[:, 1])
    cand = []
    if x < -p["length"] + p["base_thickness"]:        # the flange: its edges and the bolt holes
        cand += [np.abs(y - p["base_width"] / 2), np.abs(z - p["base_height"] / 2)]
        cand += [np.abs(np.hypot(v[:, 0] - a, v[:, 1] - b) - p["bolt_diameter"] / 2)
                 for a, b in foot_family.bolt_centres(p)]
    else:                                             # the web, its holes, the boss and its bore
        cand += [np.abs(y - p["web_thickness"] / 2), np.abs(z - foot_family.web_height(p, x) / 2),
                 np.abs(y - p["boss_length"] / 2)]
        for xc in foot_family.hole_centres(p):
            cand.append(np.abs(np.hypot(z, x - xc) - p["hole_diameter"] / 2))
        cand += [np.abs(np.hypot(z, x) - p["boss_diameter"] / 2), np.abs(np.hypot(z, x) - p["boss_bore"] / 2)]
    return np.min(cand, axis=0)


def _route_and_boolean(monkeypatch, fam, params, xs):
    """The sections at ``xs`` by the default route and by the boolean forced, and how many times the
    triangulation route succeeded in each (``_Spy``)."""
    with monkeypatch.context() as m:
        spy = _Spy(m)
        new = link_sections(fam, params, xs)
        n_new = spy.calls
    with monkeypatch.context() as m:
        _boolean(m)
        spy = _Spy(m)
        old = link_sections(fam, params, xs)
        n_old = spy.calls
    return new, old, (n_new, n_old)


# ------------------------------------------------------------------------ the bundled STEP foot
def test_step_foot_sections_equal_the_booleans(monkeypatch):
    fam, params, E, G, nu = _link(STEP)
    xs = _model_planes(monkeypatch, fam, params, E, G, nu) + _planes(fam, params)
    new, old, calls = _route_and_boolean(monkeypatch, fam, params, xs)
    assert calls == (1, 0)
    clear_cache()
    for x, a, b in zip(xs, new, old):
        assert a.geom_type == b.geom_type and a.is_valid, f"x = {x:g} mm"
        assert a.symmetric_difference(b).area <= GEOM_TOL * b.area, f"x = {x:g} mm"
        _assert_same_section(a, b, f"{STEP} x = {x:g} mm")
    clear_cache()


def test_step_foot_vertices_lie_on_its_faces(monkeypatch):
    fam, params, *_ = _link(STEP)
    xs = [-105.0, -96.0, -70.0, -66.0, -65.8, -50.0, -40.0, -15.0, -5.0, 0.0, 3.0, 12.0]
    worst = {}
    for x, poly in zip(xs, link_sections(fam, params, xs)):
        worst[x] = float(_foot_residual(_vertices(poly), x).max())
    assert max(worst.values()) <= ON_CAD, worst
    # the check can fail: the triangulation's own slice (no projection) is off the curved faces
    with monkeypatch.context() as m:
        m.setattr(planecut, "_on_surface", lambda gmsh, seeds, f, q, c, tol, uv=None:
                  (q.copy(), _normals(q), np.zeros((len(q), 2))))
        m.setattr(planecut, "_on_curve", lambda gmsh, cv, q, c, t, tol, closest: q.copy())
        with gmsh_session() as gmsh:
            build = fam.build(dict(params), block=None)
            gmsh.model.occ.synchronize()
            faces = [abs(t) for _, t in gmsh.model.getBoundary([(3, v) for v in build.link], oriented=False)]
            (raw,) = planecut.plane_sections(gmsh, faces, [-105.0], segments=128, scale=150.0)
    assert _foot_residual(raw.reshape(-1, 2), -105.0).max() > 1e3 * ON_CAD   # the bolt circles' chords


def _normals(q):
    """Unit in-plane vectors (a stand-in for the surface normal: no segment is split)."""
    return np.tile([1.0, 0.0], (len(q), 1))


def test_step_foot_beam_models_equal_the_boolean_route(monkeypatch):
    fam, params, E, G, nu = _link(STEP)
    clear_cache()
    with monkeypatch.context() as m:
        spy = _Spy(m)
        new_s, new_m = single_beam(fam, params, E, nu, G=G), multibeam(fam, params, E, nu, G=G, n=4)
    assert spy.calls == 2
    with monkeypatch.context() as m:
        _boolean(m)
        clear_cache()
        old_s, old_m = single_beam(fam, params, E, nu, G=G), multibeam(fam, params, E, nu, G=G, n=4)
    clear_cache()
    assert new_m.breaks == pytest.approx(old_m.breaks, abs=1e-9)
    assert new_m.stations == pytest.approx(old_m.stations, abs=1e-9)
    for new, old, what in ((new_s.matrix, old_s.matrix, "single"), (new_m.matrix, old_m.matrix, "multi")):
        d = np.sqrt(np.outer(np.diag(old), np.diag(old)))
        err = float(np.max(np.abs(new - old) / d))
        assert err <= SECTION_MESH_ERROR, f"{what}: largest scaled compliance difference {err:.3g}"


def test_a_plane_missing_the_step_part_is_an_error():
    fam, params, *_ = _link(STEP)
    with pytest.raises(GeometryError, match="does not cut"):
        link_sections(fam, params, [-50.0, 40.0])


# ------------------------------------------------------------------------ fallback, analytic solids
@pytest.mark.parametrize("error, level", [(planecut.NotExact, logging.INFO),   # a failed check
                                          (Exception, logging.WARNING)])       # gmsh's plain Exception
def test_a_failed_check_falls_back_on_the_boolean(error, level, monkeypatch, caplog):
    fam, params, *_ = _link(STEP)
    xs = [-105.0, -60.0, 0.0]

    def fail(*a, **k):
        raise error("test")
    with monkeypatch.context() as m:
        m.setattr(surface, "plane_sections", fail)
        with caplog.at_level(logging.INFO, logger="linkfea.models.surface"):
            got = link_sections(fam, params, xs)
    assert any("cut by the boolean" in r.getMessage() and r.levelno == level for r in caplog.records)
    with monkeypatch.context() as m:
        _boolean(m)
        ref = link_sections(fam, params, xs)
    for a, b in zip(got, ref):
        assert a.normalize().wkb == b.normalize().wkb


def test_a_plane_near_a_faces_end_takes_the_boolean(monkeypatch, caplog):
    x = 17.99   # 0.01 mm inside the Ø36 boss's end x = 18 mm (its triangles end 1.6e-3 mm short of it)
    fam, params, *_ = _link(STEP)
    with caplog.at_level(logging.INFO, logger="linkfea.models.surface"):
        got = link_sections(fam, params, [-60.0, x])
    assert any("within" in r.getMessage() and "cut by the boolean" in r.getMessage() for r in caplog.records)
    with monkeypatch.context() as m:
        _boolean(m)
        ref = link_sections(fam, params, [-60.0, x])
    for a, b in zip(got, ref):
        assert a.normalize().wkb == b.normalize().wkb


@pytest.mark.parametrize("path", ["geometry/box_300x20x10.toml", FOOT])
def test_analytic_solids_keep_the_boolean(path, monkeypatch):
    fam, params, *_ = _link(path)
    spy = _Spy(monkeypatch)
    link_sections(fam, params, [-50.0])
    assert spy.calls == 0


# ------------------------------------------------------------------------ an all-B-spline tube
R_OUT, R_IN, LENGTH = 10.0, 8.0, 300.0


@pytest.fixture(scope="module")
def nurbs_tube(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("nurbs") / "tube.step")
    with gmsh_session() as gmsh:
        occ = gmsh.model.occ
        a = occ.addCylinder(-LENGTH, 0, 0, LENGTH, 0, 0, R_OUT)
        b = occ.addCylinder(-LENGTH, 0, 0, LENGTH, 0, 0, R_IN)
        (tube,), _ = occ.cut([(3, a)], [(3, b)])
        occ.convertToNURBS([tube])
        occ.synchronize()
        gmsh.write(path)
    fam = family("step")
    plane = lambda x, n: {"plane": {"point": [x, 0.0, 0.0], "normal": [n, 0.0, 0.0]}}  # noqa: E731
    return fam, check_params(fam, {"file": path, "clamp": plane(-LENGTH, 1.0), "reference": plane(0.0, -1.0)})


def test_nurbs_tube_sections_are_on_its_circles(nurbs_tube, monkeypatch):
    fam, params = nurbs_tube
    xs = [-250.0, -150.0, -10.0]
    new, old, calls = _route_and_boolean(monkeypatch, fam, params, xs)
    assert calls == (1, 0)
    exact = math.pi * (R_OUT**2 - R_IN**2)
    counts = []
    for x, a, b in zip(xs, new, old):
        r = np.hypot(*_vertices(a).T)
        assert np.min(np.minimum(np.abs(r - R_OUT), np.abs(r - R_IN))) <= ON_CAD
        assert np.max(np.minimum(np.abs(r - R_OUT), np.abs(r - R_IN))) <= ON_CAD, f"x = {x:g} mm"
        assert abs(a.area - exact) <= math.pi * THETA**2 * R_OUT**2 / 6, f"x = {x:g} mm"
        assert len(a.exterior.coords) - 1 >= 128 and len(a.interiors[0].coords) - 1 >= 128
        assert section_properties(a, nu=0.0).j == pytest.approx(cf.tube(2 * R_OUT, 2 * R_IN, 0.0).J,
                                                                rel=1.5 * THETA**2 / 3)
        # the boolean's 1-D mesh of these B-spline cut curves is coarser than 128 per circle
        counts.append((len(a.exterior.coords), len(b.exterior.coords)))
    assert min(n for n, _ in counts) >= min(n for _, n in counts)
    clear_cache()


def test_a_plane_near_a_long_faces_end_is_checked_on_its_triangles(nurbs_tube, monkeypatch, caplog):
    # The tube's faces are 300 mm long: OpenCASCADE's deflection bound (1e-3 of a face's size, twice)
    # puts their ends' reach at 0.6 mm; the triangles there are measured instead (their chord error
    # across the circles, measured 0.024 mm): a plane 0.5 mm from the end is cut by the route, one
    # 0.01 mm from it not.
    fam, params = nurbs_tube
    with monkeypatch.context() as m:
        spy = _Spy(m)
        (near,) = link_sections(fam, params, [-0.5])
    assert spy.calls == 1
    r = np.hypot(*_vertices(near).T)
    assert np.max(np.minimum(np.abs(r - R_OUT), np.abs(r - R_IN))) <= ON_CAD
    with caplog.at_level(logging.INFO, logger="linkfea.models.surface"):
        link_sections(fam, params, [-0.01])
    assert any("within" in r.getMessage() and "cut by the boolean" in r.getMessage() for r in caplog.records)
