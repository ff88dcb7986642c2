"""The fast beam-model path (issue #11 item 3) against the path it replaced, closed forms and its store.

References and tolerances
-------------------------
* Same mesh, two codes: :func:`linkfea.models.warping.warping_analysis` against sectionproperties'
  own ``Section`` (``reference_section_properties``) on the same 6-node mesh.  Same formulation,
  Gauss rule and meshes, so they differ by round-off only: 1e-9 relative (``Iyz`` relative to
  ``sqrt(Iy Iz)``, centroid and shear centre to 1e-9 of the section size).
* Cuts: the one-boolean, 1-D-mesh cut (``link_cut``) against the route before it (one boolean
  and a 2-D mesh per plane, the triangles' boundary edges; reproduced here as ``_old_sections``):
  the same polygons, compared as normalised WKB (bit for bit).  (A STEP part of B-spline faces is
  cut without the boolean since session 7; here the boolean route is forced, tests/test_planecut.py
  compares the two.)
* Beam models of every bundled link: today's fast path against the old fine-section path computed
  here (old cuts, sectionproperties ``Section`` per section, no store), within the documented
  section-mesh error ``SECTION_MESH_ERROR``: every compliance entry within that fraction of
  ``sqrt(C_ii C_jj)``.  The documented error is the measured one of the default 300-triangle mesh
  on the bundled sections against 1200 triangles (README "Beam models"): J 5.6e-3, shear
  coefficients 2.6e-3, shear centre 1.1e-4 of the section size; A and I exact.  Same meshes, so
  the observed differences are ~1e-9; the bound is the one the issue sets.
* Closed forms: rectangle (A, Iy, Iz exact to 1e-9; J against the series within 1e-3, the
  rectangle's documented mesh error being ~2e-4) and the 128-gon annulus (A, I exact for the
  polygon; J of the true tube within 1.5 θ²/3, θ = 2π/128, the chord error).
* Store: a warm call reads every section from disk (the solver is not called) and returns equal
  numbers (exact: JSON round-trips floats); a corrupt entry is a warning and recomputed; no
  temporary folders are left.
"""

from __future__ import annotations

import glob
import importlib
import json
import math
import warnings

import closed_form as cf
import numpy as np
import pytest
from shapely.geometry import Point, box

from linkfea.cache import CacheWarning
from linkfea.materials import beam_moduli
from linkfea.mesh import gmsh_session
from linkfea.models import multibeam, section_properties, single_beam
from linkfea.models.section_cache import SECTION_STORE, key_material, using_store
from linkfea.models.sections import (
    _mesh,
    _single_sectionproperties,
    clear_cache,
    reference_section_properties,
    triangle_mesh,
)
from linkfea.models.surface import (
    _boundary_edges,
    _polygon_from_segments,
    link_features,
    link_sections,
)
from linkfea.models.warping import warping_analysis
from linkfea.shapes import family
from linkfea.spec import load_link

mb = importlib.import_module("linkfea.models.multibeam")
cuts = importlib.import_module("linkfea.models.cuts")   # the SectionCutter cuts for the beam models
secs = importlib.import_module("linkfea.models.sections")
surface = importlib.import_module("linkfea.models.surface")

SAME = 1e-9
#: Documented section-mesh error of the default mesh (measured worst case on the bundled sections).
SECTION_MESH_ERROR = 5.6e-3
GEOMETRIES = sorted(glob.glob("geometry/*.toml"))
STEP = [g for g in GEOMETRIES if "step" in g]
QUICK = [g for g in GEOMETRIES if g not in STEP]


def _old_sections(fam, params, xs, *, segments=128):
    """The cut route before link_cut: per plane one boolean and a 2-D mesh of the cut faces."""
    xs = [float(x) for x in np.atleast_1d(xs)]
    out = []
    with gmsh_session("sections") as gmsh:
        occ = gmsh.model.occ
        build = fam.build(dict(params), block=None)
        vols = [(3, t) for t in build.link]
        if len(vols) > 1:
            vols, _ = occ.fuse(vols[:1], vols[1:])
        occ.synchronize()
        xmin, ymin, zmin, xmax, ymax, zmax = gmsh.model.getBoundingBox(-1, -1)
        pad = 0.1 * max(ymax - ymin, zmax - zmin) + 1.0
        scale = max(xmax - xmin, ymax - ymin, zmax - zmin)
        faces_at = []
        for x in xs:
            rect = occ.addRectangle(ymin - pad, zmin - pad, 0.0, ymax - ymin + 2 * pad, zmax - zmin + 2 * pad)
            occ.rotate([(2, rect)], 0, 0, 0, 1, 1, 1, 2 * np.pi / 3)
            occ.translate([(2, rect)], x, 0, 0)
            cut, _ = occ.intersect(occ.copy(vols), [(2, rect)], removeObject=True, removeTool=True)
            faces_at.append([t for d, t in cut if d == 2])
        occ.remove(vols, recursive=True)
        occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", segments)
        gmsh.option.setNumber("Mesh.MeshSizeMax", scale)
        gmsh.model.mesh.generate(2)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        index = np.full(int(np.max(tags)) + 1, -1)
        index[np.asarray(tags, dtype=int)] = np.arange(len(tags))
        yz = np.asarray(coords).reshape(-1, 3)[:, 1:]
        for x, faces in zip(xs, faces_at):
            tris = [np.asarray(gmsh.model.mesh.getElements(2, f)[2][0], dtype=int).reshape(-1, 3) for f in faces]
            out.append(_polygon_from_segments(yz[index[_boundary_edges(np.vstack(tris))]], scale, x))
    return out


class _LinkCut:
    def __init__(self, features, xs, polygons):
        self.features, self.xs, self.polygons = features, tuple(xs), tuple(polygons)


def _old_link_cut(fam, params, plan, *, segments=128, by_region=False):
    assert not by_region, "the old route cut one-material links only"
    feats = link_features(fam, params) if callable(plan) else None
    xs = [float(x) for x in np.atleast_1d(plan(feats) if callable(plan) else plan)]
    return _LinkCut(feats, xs, _old_sections(fam, params, xs, segments=segments))


@pytest.fixture
def old_path(monkeypatch):
    """The beam models as they were computed before: old cuts, sectionproperties per section."""
    monkeypatch.setattr(cuts, "link_cut", _old_link_cut)
    monkeypatch.setattr(secs, "_single", _single_sectionproperties)
    clear_cache()
    yield
    clear_cache()


def _link(path):
    spec = load_link(path)
    E, G, nu, _ = beam_moduli(spec.region_laws())
    return family(spec.family), dict(spec.params), E, G, nu


def _assert_compliance_close(new, old, tol, what):
    d = np.sqrt(np.outer(np.diag(old), np.diag(old)))
    err = float(np.max(np.abs(new - old) / d))
    assert err <= tol, f"{what}: largest scaled compliance difference {err:.3g} > {tol:g}"
    return err


# ------------------------------------------------------------------------ same mesh, two codes
def _sections_for_same_mesh():
    L = Point(0, 0).buffer(10, quad_segs=32).difference(Point(2, 1).buffer(6, quad_segs=32))  # eccentric ring
    two = box(0, 0, 40, 12).difference(Point(10, 6).buffer(3)).difference(Point(30, 6).buffer(4))  # two holes
    angle = box(0, 0, 30, 4).union(box(0, 0, 4, 20))                                          # L: Iyz != 0
    fam, params, *_ = _link("geometry/orthoglide_foot.toml")
    foot = link_sections(fam, params, [-60.0])[0]                                             # web with holes
    parts = list(getattr(foot, "geoms", [foot]))
    return [box(-10, -5, 10, 5), L, two, angle] + parts


def test_mesh_equals_sectionproperties_geometry_mesh():
    """triangle_mesh gives the very arrays sectionproperties' Geometry.create_mesh gives (holes,
    several holes, an L, the foot's parts, an offset rectangle)."""
    for poly in _sections_for_same_mesh() + [box(3.3, -1.7, 23.3, 8.3)]:
        a = 1.5 * poly.area / 300
        nodes, tri = triangle_mesh(poly, a)
        geom = _mesh(poly, 0.3, a)
        ref = np.array(geom.mesh["triangles"], dtype=int)
        ref[:, [3, 4, 5]] = ref[:, [5, 3, 4]]
        np.testing.assert_array_equal(nodes, np.asarray(geom.mesh["vertices"], float))
        np.testing.assert_array_equal(tri, ref)


def test_warping_equals_sectionproperties_on_the_same_mesh():
    for poly in _sections_for_same_mesh():
        geom = _mesh(poly, 0.3, 1.5 * poly.area / 300)
        tri = np.array(geom.mesh["triangles"], dtype=int)
        tri[:, [3, 4, 5]] = tri[:, [5, 3, 4]]
        fast = warping_analysis(np.asarray(geom.mesh["vertices"], float), tri, 0.3)
        ref = _single_sectionproperties(poly, 0.3, 1.5 * poly.area / 300)
        assert fast.elements == ref.elements
        size = math.hypot(poly.bounds[2] - poly.bounds[0], poly.bounds[3] - poly.bounds[1])
        for a, b in [(fast.area, ref.area), (fast.ixx, ref.iy), (fast.iyy, ref.iz), (fast.j, ref.j),
                     (fast.asx / fast.area, ref.ky), (fast.asy / fast.area, ref.kz)]:
            assert a == pytest.approx(b, rel=SAME)
        assert abs(fast.ixy - ref.iyz) <= SAME * math.sqrt(ref.iy * ref.iz)
        assert (fast.cx, fast.cy) == pytest.approx(ref.centroid, abs=SAME * size)
        assert (fast.scx, fast.scy) == pytest.approx(ref.shear_centre, abs=SAME * size)


def test_unsymmetric_section_has_its_shear_centre_off_the_centroid():
    """The L (equal-thickness legs): the shear centre lies near the legs' junction, not at the centroid."""
    s = section_properties(box(0, 0, 30, 4).union(box(0, 0, 4, 20)), nu=0.3)
    assert abs(s.iyz) > 0.1 * math.sqrt(s.iy * s.iz)
    assert math.hypot(s.shear_centre[0] - 2, s.shear_centre[1] - 2) < 1.0      # the legs' mid-lines meet at (2, 2)
    assert math.hypot(s.centroid[0] - 2, s.centroid[1] - 2) > 3.0


# ------------------------------------------------------------------------ closed forms
def test_closed_forms_rectangle_and_tube():
    clear_cache()
    r = section_properties(box(-10, -5, 10, 5), nu=0.3)
    ref = cf.rectangle(20.0, 10.0, 0.3)
    assert (r.area, r.iy, r.iz) == pytest.approx((ref.A, ref.Iy, ref.Iz), rel=SAME)
    assert r.j == pytest.approx(ref.J, rel=1e-3)
    R, q, n = 10.0, 8.0, 128
    ring = Point(0, 0).buffer(R, quad_segs=n // 4).difference(Point(0, 0).buffer(q, quad_segs=n // 4))
    t = section_properties(ring, nu=0.0)
    A, I = cf.regular_polygon_annulus(R, q, n)
    assert t.area == pytest.approx(A, rel=SAME) and t.iy == pytest.approx(I, rel=SAME)
    th2 = (2 * math.pi / n) ** 2
    assert t.j == pytest.approx(cf.tube(2 * R, 2 * q, 0.0).J, rel=1.5 * th2 / 3)


# ------------------------------------------------------------------------ cuts
def _planes(path, k=8):
    fam, params, *_ = _link(path)
    f = link_features(fam, params)
    inner = [0.5 * (a + b) for a, b in zip(f.xs[:-1], f.xs[1:])]          # one in every feature piece
    grid = list(np.linspace(f.xmin, f.xmax, k + 2)[1:-1])
    return fam, params, inner + grid


@pytest.mark.parametrize("path", QUICK + [pytest.param(g, marks=pytest.mark.slow) for g in STEP])
def test_cuts_equal_the_old_route(path, monkeypatch):
    fam, params, xs = _planes(path)
    # the boolean route (a STEP part of B-spline faces is cut without it: tests/test_planecut.py)
    monkeypatch.setattr(surface, "free_form", lambda gmsh, faces: False)
    new = link_sections(fam, params, xs)
    old = _old_sections(fam, params, xs)
    for x, a, b in zip(xs, new, old):
        assert a.normalize().wkb == b.normalize().wkb, f"{path}: the cut at x = {x:g} mm differs"


# ------------------------------------------------------------------------ beam models vs the old path
@pytest.mark.parametrize("path", QUICK + [pytest.param(g, marks=pytest.mark.slow) for g in STEP])
def test_single_beam_equals_the_old_path(path, monkeypatch):
    fam, params, E, G, nu = _link(path)
    clear_cache()
    new = single_beam(fam, params, E, nu, G=G).matrix
    with monkeypatch.context() as m:
        m.setattr(cuts, "link_cut", _old_link_cut)
        m.setattr(secs, "_single", _single_sectionproperties)
        clear_cache()
        old = single_beam(fam, params, E, nu, G=G).matrix
    clear_cache()
    _assert_compliance_close(new, old, SECTION_MESH_ERROR, path)


#: Links whose old multi-beam path is quick (a few distinct sections).
MULTI_QUICK = ["geometry/l_bracket.toml", "geometry/delta_forearm_cfrp.toml", "geometry/box_300x20x10.toml"]


@pytest.mark.parametrize("path", MULTI_QUICK + [pytest.param(g, marks=pytest.mark.slow)
                                                for g in GEOMETRIES if g not in MULTI_QUICK])
def test_multibeam_equals_the_old_path(path, monkeypatch):
    fam, params, E, G, nu = _link(path)
    clear_cache()
    new = multibeam(fam, params, E, nu, G=G, n=4)
    with monkeypatch.context() as m:
        m.setattr(cuts, "link_cut", _old_link_cut)
        m.setattr(secs, "_single", _single_sectionproperties)
        clear_cache()
        old = multibeam(fam, params, E, nu, G=G, n=4)
    clear_cache()
    assert new.breaks == pytest.approx(old.breaks, abs=1e-9) and new.stations == pytest.approx(old.stations, abs=1e-9)
    _assert_compliance_close(new.matrix, old.matrix, SECTION_MESH_ERROR, path)


def test_reference_path_is_sectionproperties_itself():
    """reference_section_properties is the un-normalised, un-stored sectionproperties result (the
    old numbers): the fast path on the same polygon equals it to round-off."""
    p = box(3, 1, 23, 11)
    clear_cache()
    a, b = section_properties(p, nu=0.3), reference_section_properties(p, nu=0.3)
    assert a.j == pytest.approx(b.j, rel=1e-3) and a.area == pytest.approx(b.area, rel=SAME)


# ------------------------------------------------------------------------ the store
def test_store_cold_then_warm(tmp_path, monkeypatch):
    fam, params, E, G, nu = _link("geometry/parallelogram_bar.toml")
    clear_cache()
    with using_store(tmp_path):
        cold = multibeam(fam, params, E, nu, G=G, n=4)
    entries = [p for p in (tmp_path / SECTION_STORE).iterdir()]
    assert entries and not [p for p in entries if p.name.startswith(".tmp")]
    n_cold = secs._cached.cache_info().misses
    assert len(entries) == n_cold        # one entry per distinct shape

    def boom(*a, **k):
        raise AssertionError("a warm call solved a section")
    clear_cache()
    monkeypatch.setattr(secs, "_cached", boom)
    with using_store(tmp_path):
        warm = multibeam(fam, params, E, nu, G=G, n=4)
    np.testing.assert_array_equal(warm.matrix, cold.matrix)


def test_store_keys_and_congruent_shapes(tmp_path):
    clear_cache()
    with using_store(tmp_path):
        section_properties(box(0, 0, 20, 10), nu=0.3)
        section_properties(box(5, 7, 25, 17), nu=0.3)       # congruent: same entry
        section_properties(box(0, 0, 20, 10), nu=0.25)      # another nu: another entry
        section_properties(box(0, 0, 20, 10), nu=0.3, elements=200)
    assert len(list((tmp_path / SECTION_STORE).iterdir())) == 3
    k = key_material(b"x", 0.3, 300)
    assert {"shape_sha256", "nu", "elements", "versions", "source", "schema"} <= set(k)


def test_store_corrupt_entry_is_recomputed(tmp_path):
    clear_cache()
    with using_store(tmp_path):
        good = section_properties(box(0, 0, 20, 10), nu=0.3)
    (entry,) = (tmp_path / SECTION_STORE).iterdir()
    payload = json.loads((entry / "payload.json").read_text())
    payload["section"]["j"] = -1.0                         # a valid checksum over a wrong number
    data = json.dumps(payload).encode()
    (entry / "payload.json").write_bytes(data)
    import hashlib
    (entry / "payload.sha256").write_text(hashlib.sha256(data).hexdigest())
    clear_cache()
    with warnings.catch_warnings(record=True) as w, using_store(tmp_path):
        warnings.simplefilter("always")
        again = section_properties(box(0, 0, 20, 10), nu=0.3)
    assert any(issubclass(x.category, CacheWarning) and "corrupt section entry" in str(x.message) for x in w)
    assert again.j == pytest.approx(good.j, rel=SAME)
    clear_cache()
    with using_store(tmp_path):                            # rewritten: read back without a warning
        with warnings.catch_warnings():
            warnings.simplefilter("error", CacheWarning)
            assert section_properties(box(0, 0, 20, 10), nu=0.3).j == pytest.approx(good.j, rel=SAME)


def test_store_off_outside_the_block(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    clear_cache()
    section_properties(box(0, 0, 20, 10), nu=0.3)
    assert not list(tmp_path.iterdir())


def test_pipeline_beam_stage_stores_sections_beside_the_models(tmp_path):
    """The study's beam stage writes the section constants to <cache>/sections; a second link
    with the same cut shapes (a longer box: congruent sections) reads them instead of solving."""
    from pathlib import Path

    from linkfea.cache import Cache
    from linkfea.pipeline.links import _beam
    from linkfea.pipeline.studyfile import LinkEntry

    cache = Cache(tmp_path / "c", bundled=())
    clear_cache()
    r = _beam(LinkEntry("bar", ("multibeam",), geometry=Path("geometry/box_300x20x10.toml").resolve()),
              "multibeam", cache)
    assert not r.provenance["cached"]
    stored = list((tmp_path / "c" / SECTION_STORE).iterdir())
    assert len(stored) == 1 and len(list((tmp_path / "c" / "models").iterdir())) == 1
    clear_cache()
    before = secs._cached.cache_info().misses
    from linkfea.spec import spec_from_dict
    from linkfea.tomlio import read_toml

    doc = read_toml("geometry/box_300x20x10.toml")
    doc["link"]["length"] = 400.0
    longer = spec_from_dict(doc, source="geometry/box_300x20x10.toml")
    _beam(LinkEntry("bar2", ("multibeam",), geometry=Path("geometry/box_300x20x10.toml").resolve(), spec=longer),
          "multibeam", cache)
    assert secs._cached.cache_info().misses == before      # its one section shape came from the store
    assert len(list((tmp_path / "c" / SECTION_STORE).iterdir())) == 1
