"""Link families (linkfea.shapes): every bundled family builds, meshes to its volume, has its
clamp and reference where its docstring says, and rejects bad parameters naming the field.

References are independent of the code under test:

* closed-form volumes written here from the drawings of each family's docstring (rectangles,
  cylinders, and the half-disc strip area ``a√(R²−a²) + R² asin(a/R)`` where a bar enters an eye;
  for the Orthoglide foot the tapered web inside the round boss by 1-D quadrature with scipy);
* the OCC geometry's own volume (``occ.getMass``), compared with those closed forms to 1e-9
  relative: both are exact for the same solid, the figure leaves room for OCC's rounding
  (measured ≤ 1e-15 on the eye bars);
* the mesh volume (``LinkMesh.stats["volume"]``, isoparametric P2) compared with the closed form to
  the issue's 1 %: a coarse P2 mesh replaces each circular arc by quadratic segments (gmsh puts ≥ 12
  per full circle), whose area error is O(θ⁴) ≈ 1e-4 of the curved parts at θ = 30°, well inside
  1 %; a family that lost a lightening hole (1.6 % of the foot) or an eye fails it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from linkfea.errors import InputError
from linkfea.mesh import MeshOptions, generate, gmsh_session
from linkfea.shapes import BlockOptions, check_params, families, family

#: Relative tolerance of mesh volume vs closed form (see the module docstring).
MESH_VOLUME_RTOL = 1e-2
#: Relative tolerance of the CAD volume vs closed form (same solid, exact arithmetic both ways).
CAD_VOLUME_RTOL = 1e-9


# -- closed-form volumes, written from the drawings (not from linkfea) -----------------------------

def strip(R, a):
    """Area of {x > 0, |z| < a} in the disc of radius R."""
    return a * math.sqrt(R * R - a * a) + R * R * math.asin(a / R)


def eyebar_volume(L, b, h, eyes):
    v = L * b * h
    for D, d, t in eyes:
        v += math.pi * ((D / 2) ** 2 - (d / 2) ** 2) * t - b * strip(D / 2, h / 2)
    return v


def v_box(p):
    return p["length"] * p["width"] * p["height"]


def v_tube(p):
    return math.pi / 4 * (p["outer_diameter"] ** 2 - p["inner_diameter"] ** 2) * p["length"]


def v_taper(p):
    # prismatoid (Simpson) rule, exact for a section area quadratic in x
    a0 = p["width_root"] * p["height_root"]
    a1 = p["width_tip"] * p["height_tip"]
    am = (p["width_root"] + p["width_tip"]) / 2 * (p["height_root"] + p["height_tip"]) / 2
    return p["length"] / 6 * (a0 + 4 * am + a1)


def v_bar(p):
    e = (p["eye_diameter"], p["eye_bore"], p["eye_length"])
    return eyebar_volume(p["length"], p["bar_width"], p["bar_height"], [e, e])


def v_limb(p):
    f = p["area_factor"]
    e = (p["eye_diameter"], p["eye_bore"], f * p["eye_length"])
    return eyebar_volume(p["length"], f * p["bar_width"], p["bar_height"], [e, e])


def v_arm(p):
    return eyebar_volume(p["length"], p["bar_width"], p["bar_height"],
                         [(p["hub_diameter"], p["hub_bore"], p["hub_length"]),
                          (p["end_diameter"], p["end_bore"], p["end_length"])])


def v_foot(p):
    L, tf = p["length"], p["base_thickness"]
    flange = p["base_width"] * p["base_height"] * tf - 4 * math.pi * (p["bolt_diameter"] / 2) ** 2 * tf
    xa = -L + tf
    h0, h1 = p["web_root_height"], p["web_tip_height"]

    def h(x):
        return h0 + (h1 - h0) * (x - xa) / (-xa)

    R, r = p["boss_diameter"] / 2, p["boss_bore"] / 2
    trapezoid = 0.5 * (h0 + h1) * (L - tf)
    inside_boss, _ = quad(lambda x: 2 * min(h(x) / 2, math.sqrt(max(R * R - x * x, 0.0))), -R, 0.0,
                          points=[-math.sqrt(R * R - (h1 / 2) ** 2)], epsabs=1e-12, epsrel=1e-13)
    holes = p["holes"] * math.pi * (p["hole_diameter"] / 2) ** 2
    web = p["web_thickness"] * (trapezoid - holes - inside_boss)
    boss = math.pi * (R * R - r * r) * p["boss_length"]
    return flange + web + boss


# -- the case table: every family, its plausible dimensions, a coarse mesh size -------------------

BOX = {"length": 300.0, "width": 20.0, "height": 10.0}
TUBE = {"length": 300.0, "outer_diameter": 20.0, "inner_diameter": 16.0}
TAPER = {"length": 200.0, "width_root": 30.0, "height_root": 12.0, "width_tip": 15.0, "height_tip": 8.0}


def _example(name):
    return dict(family(name).EXAMPLE)


#: family -> (parameters, closed-form volume, coarse mesh size mm, bad parameter cases)
#: each bad case: (changes, field named in the message)
CASES = {
    "box": (BOX, v_box, 8.0, [({"width": -1.0}, "link.width"), ({"height": "10"}, "link.height")]),
    "tube": (TUBE, v_tube, 4.0, [({"inner_diameter": 20.0}, "link.inner_diameter")]),
    "taper": (TAPER, v_taper, 6.0, [({"width_tip": -1.0}, "link.width_tip")]),
    "parallelogram_bar": (_example("parallelogram_bar"), v_bar, 8.0, [
        ({"eye_bore": 28.0}, "link.eye_bore"),
        ({"bar_height": 30.0}, "link.bar_height"),
        ({"bar_width": 20.0}, "link.bar_width"),
        ({"length": 20.0}, "link.length"),
        ({"eye_length": 0.0}, "link.eye_length"),
    ]),
    "puu_limb": (_example("puu_limb"), v_limb, 8.0, [
        ({"area_factor": 0.0}, "link.area_factor"),
        ({"eye_bore": 30.0}, "link.eye_bore"),
    ]),
    "delta_arm": (_example("delta_arm"), v_arm, 10.0, [
        ({"hub_bore": 50.0}, "link.hub_bore"),
        ({"end_bore": 26.0}, "link.end_bore"),
        ({"bar_height": 26.0}, "link.bar_height"),
        ({"bar_width": 40.0}, "link.bar_width"),
    ]),
    "orthoglide_foot": (_example("orthoglide_foot"), v_foot, 8.0, [
        ({"holes": 6}, "link.holes"),
        ({"holes": 1, "hole_diameter": 34.0}, "link.hole_diameter"),
        ({"holes": 1.5}, "link.holes"),
        ({"boss_bore": 36.0}, "link.boss_bore"),
        ({"web_tip_height": 37.0}, "link.web_tip_height"),
        ({"bolt_spacing_y": 76.0}, "link.bolt_spacing_y"),
        ({"bolt_spacing_y": 12.0}, "link.bolt_spacing_y"),
        ({"clamp": "glue"}, "link.clamp"),
        ({"web_thickness": 32.0}, "link.web_thickness"),
    ]),
}
#: Families whose cases are built elsewhere: tests/test_step.py (they need a file), and
#: tests/test_convergence.py (l_bracket: its reference face is y = 0, not the x = 0 of this file's checks).
ELSEWHERE = {"step", "l_bracket"}
NAMES = sorted(CASES)


def test_every_registered_family_has_a_case():
    # A new family must come with its volume reference here (or in test_step.py).
    missing = sorted(set(families()) - set(CASES) - ELSEWHERE)
    assert not missing, f"add test cases for families {missing}"


@pytest.mark.parametrize("name", NAMES, ids=NAMES)
def test_cad_volume_equals_closed_form(name):
    raw, vol, _, _ = CASES[name]
    fam = family(name)
    p = check_params(fam, raw)
    ref = vol(p)
    with gmsh_session() as gmsh:
        sb = fam.build(p, block=None)
        cad = sum(gmsh.model.occ.getMass(3, t) for t in sb.link)
    assert cad == pytest.approx(ref, rel=CAD_VOLUME_RTOL)
    if sb.volume is not None:  # what the family reports (analytic or CAD) is the same solid's volume
        assert sb.volume == pytest.approx(ref, rel=CAD_VOLUME_RTOL)


@pytest.fixture(scope="module", params=NAMES, ids=NAMES)
def meshed(request):
    """(name, params, closed-form volume, LinkMesh with block) on a coarse P2 mesh."""
    name = request.param
    raw, vol, size, _ = CASES[name]
    fam = family(name)
    p = check_params(fam, raw)
    mesh = generate(fam, p, MeshOptions(size=size), block=BlockOptions(thickness=5.0))
    return name, p, vol(p), mesh


def test_mesh_volume(meshed):
    name, p, ref, mesh = meshed
    assert mesh.stats["volume"] == pytest.approx(ref, rel=MESH_VOLUME_RTOL)


def test_groups_and_block_present(meshed):
    name, p, ref, mesh = meshed
    assert len(mesh.clamp_nodes) > 0
    assert len(mesh.reference_nodes) > 0
    assert np.count_nonzero(mesh.region == 1) > 0  # the block was meshed
    assert not set(mesh.clamp_nodes) & set(mesh.reference_nodes)


#: Area-weighted centroid of the reference triangles vs the origin, mm (see the test's docstring).
CENTROID_ATOL = 0.02


def surface_centroid(mesh):
    """Area-weighted centroid of the reference surface's triangles (corner nodes), mm."""
    tri = mesh.nodes[mesh.reference_faces[:, :3]]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    return (area[:, None] * tri.mean(axis=1)).sum(axis=0) / area.sum()


def _bore_radius(p, name, which):
    """Documented bore radius of the clamp ('near') or reference ('far') for bore families."""
    if name in ("parallelogram_bar", "puu_limb"):
        return p["eye_bore"] / 2
    if name == "delta_arm":
        return (p["hub_bore"] if which == "near" else p["end_bore"]) / 2
    if name == "orthoglide_foot":
        return p["boss_bore"] / 2 if which == "far" else None
    return None


def test_reference_point_and_clamp_where_documented(meshed):
    """Reference surfaces about the origin (far joint centre), clamp at x = -length.

    Bore families: the reference nodes lie on the documented bore (radius r about the y axis
    through the origin) and are centred on the origin; the clamp nodes on the near bore about
    (-length, 0, 0) or on the bolted face x = -length.  Face families: the reference nodes on x = 0,
    centred on the section's centre (0, 0).  Tolerances: 1e-6 mm on positions of nodes gmsh puts
    on the CAD surfaces (P2 mid-edge nodes are projected onto them); CENTROID_ATOL = 0.02 mm on
    the area-weighted centroid of the reference triangles: an unstructured triangulation of a
    symmetric bore is not exactly symmetric (measured ≤ 0.01 mm at 8-10 mm elements on 5-6 mm
    bores); a bore misplaced by 0.1 mm fails.
    """
    name, p, ref, mesh = meshed
    L = p["length"]
    X = mesh.nodes
    ref_xyz, clamp_xyz = X[mesh.reference_nodes], X[mesh.clamp_nodes]
    r_far = _bore_radius(p, name, "far")
    if r_far is not None:
        dist = np.hypot(ref_xyz[:, 0], ref_xyz[:, 2])
        np.testing.assert_allclose(dist, r_far, atol=1e-6)
    else:
        np.testing.assert_allclose(ref_xyz[:, 0], 0.0, atol=1e-6)
    np.testing.assert_allclose(surface_centroid(mesh), 0.0, atol=CENTROID_ATOL)
    r_near = _bore_radius(p, name, "near")
    if r_near is not None:
        dist = np.hypot(clamp_xyz[:, 0] + L, clamp_xyz[:, 2])
        np.testing.assert_allclose(dist, r_near, atol=1e-6)
    else:
        np.testing.assert_allclose(clamp_xyz[:, 0], -L, atol=1e-6)


@pytest.mark.parametrize(
    "name,changes,field",
    [(n, c, f) for n in NAMES for c, f in CASES[n][3]],
    ids=[f"{n}-{f.split('.')[-1]}-{i}" for n in NAMES for i, (c, f) in enumerate(CASES[n][3])],
)
def test_bad_parameters_name_the_field(name, changes, field):
    raw = dict(CASES[name][0], **changes)
    with pytest.raises(InputError) as e:
        check_params(family(name), raw, source="geometry/x.toml")
    msg = str(e.value)
    assert msg.startswith("geometry/x.toml: ")
    assert field in msg
    assert "\n" not in msg


@pytest.mark.parametrize("name", NAMES, ids=NAMES)
def test_unknown_and_missing_keys(name):
    fam = family(name)
    raw = dict(CASES[name][0])
    with pytest.raises(InputError, match="link.colour"):
        check_params(fam, dict(raw, colour=1.0))
    required = [k for k, p in fam.PARAMETERS.items() if p.default is None and not p.optional]
    with pytest.raises(InputError, match=f"link.{required[0]}: missing"):
        check_params(fam, {k: v for k, v in raw.items() if k != required[0]})


@pytest.mark.parametrize("name", NAMES, ids=NAMES)
def test_validation_is_idempotent(name):
    fam = family(name)
    p = check_params(fam, CASES[name][0])
    assert check_params(fam, p) == p


def test_foot_bolt_clamp_selects_the_four_bores():
    fam = family("orthoglide_foot")
    p = check_params(fam, dict(fam.EXAMPLE, clamp="bolts"))
    mesh = generate(fam, p, MeshOptions(size=8.0))
    xyz = mesh.nodes[mesh.clamp_nodes]
    # every clamp node on one of the bolt bores (radius r about an x-parallel axis), each bore used
    r = p["bolt_diameter"] / 2
    centres = [(sy * p["bolt_spacing_y"] / 2, sz * p["bolt_spacing_z"] / 2) for sy in (-1, 1) for sz in (-1, 1)]
    d = np.stack([np.hypot(xyz[:, 1] - y, xyz[:, 2] - z) for y, z in centres])
    assert np.all(np.min(np.abs(d - r), axis=0) < 1e-6)
    assert np.all(np.sum(np.abs(d - r) < 1e-6, axis=1) > 4)
    assert xyz[:, 0].min() >= -p["length"] - 1e-6 and xyz[:, 0].max() <= -p["length"] + p["base_thickness"] + 1e-6


def test_unknown_family_lists_valid_names():
    with pytest.raises(InputError) as e:
        family("gear")
    for n in ("orthoglide_foot", "parallelogram_bar", "puu_limb", "delta_arm", "step"):
        assert n in str(e.value)


@pytest.mark.slow
def test_foot_is_visibly_non_prismatic_for_beam_models():
    """The foot is designed so that beam models are visibly approximate (the paper: ~50 % for one
    beam on its foot), while the near-prismatic parallelogram bar is not.

    Reference: the FEA compliance (coarse P2, block reference).  Measured (5 mm): the single beam
    misses the foot's diagonal compliances by up to ~50 %, the bar's by ≤ 10 % (its eyes make it
    shorter than eye-to-eye).  Thresholds: foot > 25 %, bar < 15 % — far from both figures, and
    far above the coarse mesh's own error (≤ 1 %)."""
    from linkfea.fit import compliance_from_cases
    from linkfea.models.multibeam import single_beam
    from linkfea.solve import SolveOptions, solve_unit_loads

    worst = {}
    for name, size in (("orthoglide_foot", 8.0), ("parallelogram_bar", 8.0)):
        fam = family(name)
        p = check_params(fam, fam.EXAMPLE)
        E, nu = 70000.0, 0.33
        mesh = generate(fam, p, MeshOptions(size=size), block=BlockOptions(thickness=1.0))
        C = compliance_from_cases(mesh, solve_unit_loads(mesh, E, nu, SolveOptions(reference="block"))).matrix
        beam = single_beam(fam, p, E, nu).matrix
        worst[name] = float(np.max(np.abs(np.diag(beam) / np.diag(C) - 1.0)))
    assert worst["orthoglide_foot"] > 0.25, worst
    assert worst["parallelogram_bar"] < 0.15, worst
