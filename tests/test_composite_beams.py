"""Beam models of links of several materials: composite sections (linkfea.models.cuts, sections).

Independent references, each with its tolerance and why:

* the transformed-section method in closed form (EA = Σ E_i A_i, elastic centroid
  Σ E_i A_i c_i / EA, EI = Σ E_i (I_i + A_i d_i²)) for bimetal cross-sections with straight edges
  (a steel core in an aluminium box; a steel and an aluminium half side by side) — 1e-9: the
  sections are exact polygons and sectionproperties integrates polynomials exactly on them, so
  only round-off remains;
* the exact A and I of the regular-polygon rings that approximate circles
  (tests/closed_form.regular_polygon_annulus) for a concentric composite of a CFRP tube and an
  aluminium core — 1e-9, and its torsion ``GJ = G_a J_core + G12 J_tube`` (exact for concentric
  circles: no warping) — 2e-3, the 128-gon's chord error on J, ~(2π/128)²/3 = 8e-4 relative.  G/E
  differs by 3.2× between the parts, so an E-weighted torsion (sectionproperties' default composite
  J) would be 40 % off: the test tells the G-weighted analysis apart;
* the series of cantilever segments in closed form (tests/closed_form.cantilever_compliance, moved
  to the link frame) for a two-material bar along its length and for a CFRP tube with aluminium
  end fittings — 1e-3 on the bar (section FE: J to ~2e-4; Pilkey's vs Cowper's shear coefficient
  changes the shear part of the deflection, < 1e-3 of the term at L/h = 30) and 3e-3 on the tube
  (Euler-Bernoulli: the 128-gon's 4e-4 in A and 8e-4 in I);
* the FEA of the bundled CFRP Delta forearm (slow) — 0.75 % per term: the beam model measured within
  0.35 % of it on every term (axial, bending, shear, torsion, coupling); what the beam cannot see is
  the load transfer at the ends of the bonded fittings and the clamp's local restraint, and the FEA
  at the bundled 3 mm mesh has its own ~0.1-0.2 %.  The first-region model (tube material for the
  whole section) is 1-2 % off on these terms and fails the bound.
"""

from __future__ import annotations

import json

import closed_form as cf
import numpy as np
import pytest
from shapely import Point, box

from linkfea import models, shapes
from linkfea.materials import (
    RegionLaw,
    beam_moduli,
    material_by_name,
    region_beam_moduli,
)
from linkfea.models import sections as secs
from linkfea.models.section_cache import SECTION_STORE, using_store
from linkfea.models.sections import (
    PartModuli,
    _composite_fast,
    _part_key,
    composite_section,
    compound_mesh,
    reference_composite_section,
    section_properties,
)
from linkfea.models.surface import link_features, link_region_sections

BOX = shapes.family("box")
TUBE = shapes.family("tube")
STEEL = material_by_name("steel")
ALU = material_by_name("aluminium")


def _pm(m) -> PartModuli:
    return PartModuli(m.E, m.E / (2 * (1 + m.nu)), m.nu)


S, A = _pm(STEEL), _pm(ALU)


# --- cross-sections -------------------------------------------------------------------------------

def test_steel_core_in_an_aluminium_box_is_the_transformed_section():
    """20×12 box, 8×4 steel core (hole in the aluminium): symmetric, centroid at the centre."""
    outer, core = box(-10, -6, 10, 6), box(-4, -2, 4, 2)
    s = composite_section([(outer.difference(core), A), (core, S)], e_ref=A.E, g_ref=A.G)
    EA = A.E * (outer.area - core.area) + S.E * core.area
    EIy = A.E * (20 * 12**3 - 8 * 4**3) / 12 + S.E * 8 * 4**3 / 12   # ∫ z² dA
    EIz = A.E * (12 * 20**3 - 4 * 8**3) / 12 + S.E * 4 * 8**3 / 12
    assert s.area * A.E == pytest.approx(EA, rel=1e-9)
    assert s.iy * A.E == pytest.approx(EIy, rel=1e-9) and s.iz * A.E == pytest.approx(EIz, rel=1e-9)
    assert abs(s.iyz) < 1e-9 * s.iy and np.allclose(s.centroid, 0.0, atol=1e-9)
    # the transformed section is not the aluminium one: the core adds (E_s/E_a − 1) × its share
    plain = section_properties(outer, nu=ALU.nu)
    assert s.area / plain.area - 1 == pytest.approx((S.E / A.E - 1) * core.area / outer.area, rel=1e-9)


def test_bimetal_halves_shift_the_elastic_centroid():
    """Steel y ∈ [−10, 0], aluminium y ∈ [0, 10], height 10: unsymmetric in y."""
    st, al = box(-10, -5, 0, 5), box(0, -5, 10, 5)
    s = composite_section([(st, S), (al, A)], e_ref=S.E, g_ref=S.G)
    EA = (S.E + A.E) * 100.0
    yc = (S.E * 100 * -5 + A.E * 100 * 5) / EA
    EIz = sum(E * (10 * 10**3 / 12 + 100 * (y - yc) ** 2) for E, y in ((S.E, -5.0), (A.E, 5.0)))
    EIy = (S.E + A.E) * 10 * 10**3 / 12
    assert s.area * S.E == pytest.approx(EA, rel=1e-9)
    assert s.centroid[0] == pytest.approx(yc, rel=1e-9) and abs(s.centroid[1]) < 1e-9
    assert s.iz * S.E == pytest.approx(EIz, rel=1e-9) and s.iy * S.E == pytest.approx(EIy, rel=1e-9)
    # the reference moduli only rescale: the same rigidities with aluminium as reference
    t = composite_section([(st, S), (al, A)], e_ref=A.E, g_ref=A.G)
    assert t.area * A.E == pytest.approx(EA, rel=1e-12) and t.j * A.G == pytest.approx(s.j * S.G, rel=1e-9)


def test_cfrp_tube_on_an_aluminium_core_torsion_is_g_weighted():
    """Ø20/14 CFRP tube (E1, G12 of the wound tube) on a Ø14 aluminium core, 128-gons."""
    wound = material_by_name("cfrp_wound_tube")
    E1, G12, nu = region_beam_moduli({"t": RegionLaw(wound, axes="cylindrical")})["t"]
    c = wound.engineering()
    assert (E1, G12, nu) == pytest.approx((c["E1"], c["G12"], 0.0), rel=1e-12)
    R, r = 10.0, 7.0
    ring = Point(0, 0).buffer(R, quad_segs=32).difference(Point(0, 0).buffer(r, quad_segs=32))
    core = Point(0, 0).buffer(r, quad_segs=32)
    tube, al = PartModuli(E1, G12, 0.0), A
    s = composite_section([(ring, tube), (core, al)], e_ref=E1, g_ref=G12)
    At, It = cf.regular_polygon_annulus(R, r, 128)
    Ac, Ic = cf.regular_polygon_annulus(r, 0.0, 128)
    assert s.area * E1 == pytest.approx(E1 * At + al.E * Ac, rel=1e-9)
    assert s.iy * E1 == pytest.approx(E1 * It + al.E * Ic, rel=1e-9)
    GJ = G12 * np.pi * (2 * R) ** 4 / 32 * (1 - (r / R) ** 4) + al.G * np.pi * (2 * r) ** 4 / 32
    assert s.j * G12 == pytest.approx(GJ, rel=2e-3)
    EJ = (E1 * It + al.E * Ic) * 2 * (G12 / E1)   # what an E-weighted torsion would give, in G12 units
    assert abs(EJ / GJ - 1) > 0.2


# --- along the length ------------------------------------------------------------------------------

def _transport(r):
    Sk = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    G = np.eye(6)
    G[3:, :3] = Sk
    return G


def _series(segments):
    """Cantilever segments ``(length, C_segment)`` from the clamp to the tip, in the link frame:
    each segment's own compliance about its tip, moved to the reference point (tests/test_materials.py)."""
    C = np.zeros((6, 6))
    x_tip = 0.0
    for length, Cs in reversed(segments):
        G = _transport(np.array([-x_tip, 0.0, 0.0]))
        C += G.T @ Cs @ G
        x_tip -= length
    return C


TERMS = {"axial": (0, 0), "dy/Fy": (1, 1), "dz/Fz": (2, 2), "rx/Mx": (3, 3), "ry/My": (4, 4),
         "rz/Mz": (5, 5), "dy/Mz": (1, 5), "dz/My": (2, 4)}


def test_two_material_bar_beam_model_is_the_series_of_two_cantilevers():
    """300×20×10 bar: aluminium body, steel insert on the tip half."""
    L, b, h = 300.0, 20.0, 10.0
    p = shapes.check_params(BOX, {"length": L, "width": b, "height": h, "insert_length": L / 2})
    laws = {"body": RegionLaw(ALU), "insert": RegionLaw(STEEL)}
    E, G, nu, note = beam_moduli(laws)
    assert (E, nu) == (ALU.E, ALU.nu) and "composite" in note
    regions = {k: PartModuli(*v) for k, v in region_beam_moduli(laws).items()}
    bm = models.multibeam(BOX, p, E, nu, G=G, regions=regions)
    assert -150.0 in [round(x, 9) for x in bm.breaks]

    def seg(m, length):
        s = cf.rectangle(b, h, nu=m.nu)
        return length, cf.cantilever_compliance(length, m.E, m.E / (2 * (1 + m.nu)), s.A, s.Iy, s.Iz, s.J,
                                                ky=s.ky, kz=s.kz)

    ref = _series([seg(ALU, L / 2), seg(STEEL, L / 2)])
    for name, (i, j) in TERMS.items():
        assert bm.matrix[i, j] == pytest.approx(ref[i, j], rel=1e-3), name
    # not a one-material answer (the old first-region model): 8 % softer in dy/Fy
    old = models.multibeam(BOX, p, E, nu, G=G)
    assert old.matrix[1, 1] / ref[1, 1] > 1.05
    # the single beam's one cut at mid-length lies on the interface: it takes the clamp side (aluminium)
    sb = models.single_beam(BOX, p, E, nu, G=G, regions=regions, theory="euler")
    assert sb.matrix[0, 0] == pytest.approx(L / (ALU.E * b * h), rel=1e-9)


def test_tube_with_fittings_multibeam_uses_the_composite_through_the_fittings():
    """CFRP tube Ø14/11 with 25 mm aluminium plugs at both ends, 300 mm; Euler-Bernoulli series of
    plug+tube (EA = E1 A_t + E_a A_p, EI alike, GJ = G12 J_t + G_a J_p), tube, plug+tube."""
    wound = material_by_name("cfrp_wound_tube")
    al = material_by_name("aluminium_7075")
    L, D, d, lf = 300.0, 14.0, 11.0, 25.0
    p = shapes.check_params(TUBE, {"length": L, "outer_diameter": D, "inner_diameter": d, "fitting_length": lf})
    laws = {"tube": RegionLaw(wound, axes="cylindrical"), "fittings": RegionLaw(al)}
    E, G, nu, _ = beam_moduli(laws)
    regions = {k: PartModuli(*v) for k, v in region_beam_moduli(laws).items()}
    bm = models.multibeam(TUBE, p, E, nu, G=G, regions=regions, theory="euler", n=3)
    assert np.allclose(sorted(bm.breaks), [-L, -L + lf, -lf, 0.0])
    t, c = cf.tube(D, d), cf.circle(d)
    Ga = al.E / (2 * (1 + al.nu))

    def seg(length, EA, EI, GJ):
        return length, cf.cantilever_compliance(length, 1.0, 1.0, EA, EI, EI, GJ)

    both = (E * t.A + al.E * c.A, E * t.Iy + al.E * c.Iy, G * t.J + Ga * c.J)
    ref = _series([seg(lf, *both), seg(L - 2 * lf, E * t.A, E * t.Iy, G * t.J), seg(lf, *both)])
    for name, (i, j) in TERMS.items():
        assert bm.matrix[i, j] == pytest.approx(ref[i, j], rel=3e-3), name


@pytest.mark.slow
def test_cfrp_forearm_beam_model_vs_fea(tmp_path):
    from linkfea.characterise import characterise
    from linkfea.paths import repo_root
    from linkfea.spec import load_link

    spec = load_link(repo_root() / "geometry" / "delta_forearm_cfrp.toml")
    C = np.asarray(characterise(spec, cache=tmp_path / "cache").compliance)
    laws = spec.region_laws()
    E, G, nu, _ = beam_moduli(laws)
    regions = {k: PartModuli(*v) for k, v in region_beam_moduli(laws).items()}
    bm = models.multibeam(TUBE, dict(spec.params), E, nu, G=G, regions=regions)
    old = models.multibeam(TUBE, dict(spec.params), E, nu, G=G)
    worst_old = 0.0
    for name, (i, j) in TERMS.items():
        assert bm.matrix[i, j] == pytest.approx(C[i, j], rel=0.0075), name
        worst_old = max(worst_old, abs(old.matrix[i, j] / C[i, j] - 1))
    assert worst_old > 0.0075


# --- the fast composite path (beam models fast x composite sections) --------------------------------
#
# References: sectionproperties' own CompoundGeometry mesh and composite Section on the same input
# (the path before the vectorised one) — the mesh arrays exactly, the constants to 1e-9 (the same
# mesh, formulation and Gauss rule: round-off only); the regions' polygons of the route before the
# one-boolean cut (per region and plane a boolean, a fragment, a 2-D mesh) — exactly equal.

SAME = 1e-9


def _composites():
    """(parts, e_ref, g_ref): the bimetal halves, a steel core in aluminium, the CFRP tube on a core,
    an eccentric steel pin in an aluminium bar (unsymmetric: shear centre off the centroid)."""
    wound = material_by_name("cfrp_wound_tube")
    E1, G12, _ = region_beam_moduli({"t": RegionLaw(wound, axes="cylindrical")})["t"]
    tube = PartModuli(E1, G12, 0.0)
    ring = Point(0, 0).buffer(10, quad_segs=32).difference(Point(0, 0).buffer(7, quad_segs=32))
    bar, pin = box(0, 0, 30, 10), Point(8, 6).buffer(2.5, quad_segs=16)
    return [([(box(-10, -5, 0, 5), S), (box(0, -5, 10, 5), A)], S.E, S.G),
            ([(box(-10, -6, 10, 6).difference(box(-4, -2, 4, 2)), A), (box(-4, -2, 4, 2), S)], A.E, A.G),
            ([(ring, tube), (Point(0, 0).buffer(7, quad_segs=32), A)], E1, G12),
            ([(bar.difference(pin), A), (pin, S)], A.E, A.G)]


def _key(parts):
    from shapely.ops import unary_union


    y0, z0, y1, z1 = unary_union([p for p, _ in parts]).bounds
    return tuple((_part_key(p, y0, z0, float(np.hypot(y1 - y0, z1 - z0))), m.E, m.G, m.nu) for p, m in parts)


def test_compound_mesh_equals_sectionproperties_compound_geometry_mesh():
    from sectionproperties.pre.geometry import CompoundGeometry, Geometry
    from shapely import wkb


    for parts, *_ in _composites():
        polys = [wkb.loads(k) for k, *_ in _key(parts)]
        a = 1.5 * sum(p.area for p in polys) / 300
        nodes, tri, part = compound_mesh(polys, a)
        geom = CompoundGeometry([Geometry(p) for p in polys])
        geom.create_mesh(mesh_sizes=[a] * len(polys))
        ref = np.array(geom.mesh["triangles"], dtype=int)
        ref[:, [3, 4, 5]] = ref[:, [5, 3, 4]]
        np.testing.assert_array_equal(nodes, np.asarray(geom.mesh["vertices"], float))
        np.testing.assert_array_equal(tri, ref)
        np.testing.assert_array_equal(part, np.asarray(geom.mesh["triangle_attributes"]).T[0].astype(int))


def test_fast_composite_equals_sectionproperties_composite():
    for parts, e_ref, g_ref in _composites():
        key = _key(parts)
        fast, ref = _composite_fast(key, e_ref, g_ref, 300), reference_composite_section(key, e_ref, g_ref, 300)
        assert fast.elements == ref.elements
        for name in ("area", "iy", "iz", "j", "ky", "kz", "nu"):
            assert getattr(fast, name) == pytest.approx(getattr(ref, name), rel=SAME), name
        size = float(np.sqrt(ref.area))
        assert abs(fast.iyz - ref.iyz) <= SAME * np.sqrt(ref.iy * ref.iz)
        assert fast.centroid == pytest.approx(ref.centroid, abs=SAME * size)
        assert fast.shear_centre == pytest.approx(ref.shear_centre, abs=SAME * size)
    # the eccentric pin moves the shear centre off the elastic centroid: the comparison has teeth
    last = _composite_fast(_key(_composites()[-1][0]), A.E, A.G, 300)
    assert np.hypot(last.shear_centre[0] - last.centroid[0], last.shear_centre[1] - last.centroid[1]) > 0.05


def test_composite_store_is_keyed_by_the_moduli_too(tmp_path, monkeypatch):
    """The sections store never serves a composite cut a one-material entry of the same shapes, nor a
    composite of other moduli; a warm call reads what the cold one stored."""
    outer, core = box(-10, -6, 10, 6), box(-4, -2, 4, 2)
    parts = [(outer.difference(core), A), (core, S)]
    secs.clear_cache()
    with using_store(tmp_path):
        iso = section_properties(outer, nu=A.nu)                   # the same outline, one material
        comp = composite_section(parts, e_ref=A.E, g_ref=A.G)
        other = composite_section([(outer.difference(core), A), (core, PartModuli(2 * S.E, 2 * S.G, S.nu))],
                                  e_ref=A.E, g_ref=A.G)
    kinds = sorted(json.loads((p / "payload.json").read_text())["key_material"]["kind"]
                   for p in (tmp_path / SECTION_STORE).iterdir())
    assert kinds == ["composite-section", "composite-section", "section"]
    assert comp.area / iso.area - 1 == pytest.approx((S.E / A.E - 1) * core.area / outer.area, rel=1e-9)
    assert other.area > comp.area * 1.1 and other.j > comp.j

    def boom(*a, **k):
        raise AssertionError("a warm call solved a composite section")
    secs.clear_cache()
    monkeypatch.setattr(secs, "_composite_fast", boom)
    with using_store(tmp_path):
        warm = composite_section(parts, e_ref=A.E, g_ref=A.G)
    assert warm == comp


def _old_region_sections(fam, params, xs, *, segments=128):
    """The route before the one-boolean cut: per region and plane a boolean, a fragment per plane,
    a 2-D mesh, the triangles' boundary edges."""
    from linkfea.mesh import gmsh_session
    from linkfea.models.surface import _boundary_edges, _polygon_from_segments
    from linkfea.shapes import region_names

    xs = [float(x) for x in np.atleast_1d(xs)]
    names = region_names(fam, params)
    out = []
    with gmsh_session("region sections") as gmsh:
        occ = gmsh.model.occ
        build = fam.build(dict(params), block=None)
        regions = dict(build.regions) or {names[0]: tuple(build.link)}
        occ.synchronize()
        xmin, ymin, zmin, xmax, ymax, zmax = gmsh.model.getBoundingBox(-1, -1)
        pad = 0.1 * max(ymax - ymin, zmax - zmin) + 1.0
        scale = max(xmax - xmin, ymax - ymin, zmax - zmin)
        faces_at = []
        for x in xs:
            faces, labels = [], []
            for name in names:
                if not regions.get(name):
                    continue
                rect = occ.addRectangle(ymin - pad, zmin - pad, 0.0, ymax - ymin + 2 * pad, zmax - zmin + 2 * pad)
                occ.rotate([(2, rect)], 0, 0, 0, 1, 1, 1, 2 * np.pi / 3)
                occ.translate([(2, rect)], x, 0, 0)
                cut, _ = occ.intersect(occ.copy([(3, t) for t in regions[name]]), [(2, rect)],
                                       removeObject=True, removeTool=True)
                for d, t in cut:
                    if d == 2:
                        faces.append((2, t))
                        labels.append(name)
            if len(faces) > 1:
                _, mp = occ.fragment(faces[:1], faces[1:])
                per = [[t for d, t in m if d == 2] for m in mp[:len(faces)]]
            else:
                per = [[t] for _, t in faces]
            faces_at.append((labels, per))
        occ.remove([(3, t) for t in build.link], recursive=True)
        occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", segments)
        gmsh.option.setNumber("Mesh.MeshSizeMax", scale)
        gmsh.model.mesh.generate(2)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        index = np.full(int(np.max(tags)) + 1, -1)
        index[np.asarray(tags, dtype=int)] = np.arange(len(tags))
        yz = np.asarray(coords).reshape(-1, 3)[:, 1:]
        for x, (labels, per) in zip(xs, faces_at):
            tris = {}
            for name, fs in zip(labels, per):
                for f in fs:
                    tris.setdefault(name, []).append(
                        np.asarray(gmsh.model.mesh.getElements(2, f)[2][0], dtype=int).reshape(-1, 3))
            out.append({name: _polygon_from_segments(yz[index[_boundary_edges(np.vstack(tris[name]))]], scale, x)
                        for name in names if name in tris})
    return out


@pytest.mark.parametrize("path", ["geometry/delta_forearm_cfrp.toml", "geometry/box_300x20x10.toml"])
def test_region_cuts_equal_the_old_route(path):
    from linkfea.spec import load_link

    spec = load_link(path)
    fam = shapes.family(spec.family)
    params = dict(spec.params)
    if spec.family == "box":      # a steel insert on the tip half: two regions
        params = dict(shapes.check_params(BOX, {**{k: v for k, v in params.items() if k in
                                                    ("length", "width", "height")}, "insert_length": 120.0}))
    f = link_features(fam, params)
    xs = [a + (b - a) * t for a, b in zip(f.xs[:-1], f.xs[1:]) for t in (0.1, 0.5, 0.9)]
    new, old = link_region_sections(fam, params, xs), _old_region_sections(fam, params, xs)
    assert {k for c in new for k in c} == set(shapes.region_names(fam, params))   # every region cut
    for x, a, b in zip(xs, new, old):
        assert list(a) == list(b), f"{path}: x = {x:g}"
        for k in a:
            assert a[k].normalize().wkb == b[k].normalize().wkb, f"{path}: region {k} at x = {x:g} mm differs"


def test_cfrp_forearm_composite_multibeam_equals_the_old_path(monkeypatch):
    """The merged fast path (one build, vectorised composite, shape/moduli keys) gives the numbers of
    the composite path before it (per-plane region cuts, sectionproperties' Section per section):
    the same polygons and meshes, so round-off only — 1e-9 of sqrt(C_ii C_jj)."""
    from linkfea.models import cuts
    from linkfea.models.sections import _single_sectionproperties
    from linkfea.spec import load_link

    class _Cut:
        def __init__(self, features, xs, polygons):
            self.features, self.xs, self.polygons = features, tuple(xs), tuple(polygons)

    def old_link_cut(fam, params, plan, *, segments=128, by_region=False):
        assert by_region
        f = link_features(fam, params) if callable(plan) else None
        xs = [float(x) for x in np.atleast_1d(plan(f) if callable(plan) else plan)]
        return _Cut(f, xs, _old_region_sections(fam, params, xs, segments=segments))

    spec = load_link("geometry/delta_forearm_cfrp.toml")
    laws = spec.region_laws()
    E, G, nu, _ = beam_moduli(laws)
    regions = {k: PartModuli(*v) for k, v in region_beam_moduli(laws).items()}
    secs.clear_cache()
    new = models.multibeam(TUBE, dict(spec.params), E, nu, G=G, regions=regions)
    with monkeypatch.context() as m:
        m.setattr(cuts, "link_cut", old_link_cut)
        m.setattr(secs, "_composite_fast", reference_composite_section)
        m.setattr(secs, "_single", _single_sectionproperties)
        secs.clear_cache()
        old = models.multibeam(TUBE, dict(spec.params), E, nu, G=G, regions=regions)
    secs.clear_cache()
    assert new.breaks == pytest.approx(old.breaks, abs=1e-9)
    d = np.sqrt(np.outer(np.diag(old.matrix), np.diag(old.matrix)))
    assert float(np.max(np.abs(new.matrix - old.matrix) / d)) <= 1e-9
