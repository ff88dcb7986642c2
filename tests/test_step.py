"""STEP import (linkfea.shapes.step): a STEP file gmsh writes from a family's solid gives that
family's compliance; placement, the block reference body, and one-line errors.

Reference: the same solid built by the family itself (box, parallelogram_bar), meshed with the
same settings and solved with the same reference model.  The two runs mesh the same CAD but not
the same mesh (the STEP round trip renumbers and re-orients the OCC entities and surfaces, so
gmsh meshes them in another order), so they differ by the FE discretisation noise of the coarse
mesh, not by a modelling difference.  Measured on the 300×20×10 bar at 5 mm (≈ 17 k DOF, P2):
≤ 3e-4 on torsion, ≤ 2e-5 elsewhere.  We compare the compliances scaled to unit diagonal
(``C_ij / √(C_ii C_jj)``, unit-consistent across the force/moment blocks) with
``STEP_RTOL = 1e-3`` (the brief's figure: 3x the measured torsion noise).  A wrong placement
(a rotation error, a swapped axis, a wrong origin) changes entries by orders of magnitude.
"""

from __future__ import annotations

import numpy as np
import pytest

from linkfea.errors import GeometryError, InputError
from linkfea.fit import compliance_from_cases
from linkfea.mesh import MeshOptions, generate, gmsh_session
from linkfea.shapes import BlockOptions, check_params, family
from linkfea.solve import SolveOptions, solve_unit_loads

STEP_RTOL = 1e-3
E, NU = 210000.0, 0.3
L, B, H = 300.0, 20.0, 10.0
BOX = {"length": L, "width": B, "height": H}


def write_step(path, make):
    """Write the solid(s) ``make(occ)`` creates to a STEP file with gmsh."""
    with gmsh_session() as gmsh:
        make(gmsh.model.occ)
        gmsh.model.occ.synchronize()
        gmsh.write(str(path))
    return str(path)


def compliance(fam, params, *, size, reference, block=None):
    mesh = generate(fam, params, MeshOptions(size=size), block=block)
    cases = solve_unit_loads(mesh, E, NU, SolveOptions(reference=reference))
    return compliance_from_cases(mesh, cases).matrix


def assert_same_compliance(A, B_, rtol=STEP_RTOL):
    d = 1.0 / np.sqrt(np.diag(B_))
    diff = np.abs(d[:, None] * (A - B_) * d[None, :])
    assert diff.max() <= rtol, f"max scaled difference {diff.max():.2e}"


def plane(point, normal):
    return {"plane": {"point": list(point), "normal": list(normal)}}


@pytest.fixture(scope="module")
def box_step(tmp_path_factory):
    path = tmp_path_factory.mktemp("step") / "box.step"
    return write_step(path, lambda occ: occ.addBox(-L, -B / 2, -H / 2, L, B, H))


#: CAD pose of the link frame used for the placement test: x -> CAD y, y -> CAD z, z -> CAD x.
R_CAD = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
O_CAD = np.array([100.0, 50.0, 20.0])


@pytest.fixture(scope="module")
def placed_box_step(tmp_path_factory):
    def make(occ):
        t = occ.addBox(-L, -B / 2, -H / 2, L, B, H)
        A = np.hstack([R_CAD, O_CAD[:, None]])  # CAD = R · link + o
        occ.affineTransform([(3, t)], list(A.ravel()))

    return write_step(tmp_path_factory.mktemp("step") / "placed_box.step", make)


@pytest.fixture(scope="module")
def box_rigid():
    return compliance(family("box"), BOX, size=5.0, reference="rigid")


def test_step_box_equals_box_family(box_step, box_rigid):
    fam = family("step")
    p = check_params(fam, {"file": box_step, "clamp": plane((-L, 0, 0), (1, 0, 0)),
                           "reference": plane((0, 0, 0), (-1, 0, 0))})
    assert_same_compliance(compliance(fam, p, size=5.0, reference="rigid"), box_rigid)


def test_step_placement_moves_part_and_selectors(placed_box_step, box_rigid):
    fam = family("step")
    clamp_pt = O_CAD + R_CAD @ [-L, 0, 0]
    p = check_params(fam, {
        "file": placed_box_step,
        "clamp": plane(clamp_pt, R_CAD[:, 0]),
        "reference": plane(O_CAD, R_CAD[:, 0]),
        "placement": {"origin": list(O_CAD), "x_axis": list(R_CAD[:, 0]), "y_axis": list(R_CAD[:, 1])},
    })
    assert_same_compliance(compliance(fam, p, size=5.0, reference="rigid"), box_rigid)


def test_step_block_extrudes_the_reference_face(box_step):
    # The block grown on the far face must equal the box family's own block (same thickness).
    blk = BlockOptions(thickness=5.0)
    ref = compliance(family("box"), BOX, size=5.0, reference="block", block=blk)
    fam = family("step")
    p = check_params(fam, {"file": box_step, "clamp": plane((-L, 0, 0), (1, 0, 0)),
                           "reference": plane((0, 0, 0), (1, 0, 0))})  # normal inwards: flipped
    assert_same_compliance(compliance(fam, p, size=5.0, reference="block", block=blk), ref)


def test_step_block_fills_a_bore(tmp_path):
    # A parallelogram bar exported to STEP: the block is a pin filling the far bore, as the family's.
    bar = family("parallelogram_bar")
    pb = check_params(bar, bar.EXAMPLE)
    path = write_step(tmp_path / "bar.step", lambda occ: bar.build(pb))
    r = pb["eye_bore"] / 2
    fam = family("step")
    p = check_params(fam, {
        "file": path,
        "clamp": {"cylinder": {"point": [-pb["length"], 0, 0], "axis": [0, 1, 0], "radius": r}},
        "reference": {"cylinder": {"point": [0, 0, 0], "axis": [0, 1, 0], "radius": r}},
    })
    blk = BlockOptions(thickness=1.0)
    ref = compliance(bar, pb, size=8.0, reference="block", block=blk)
    assert_same_compliance(compliance(fam, p, size=8.0, reference="block", block=blk), ref)


def test_relative_path_and_checksum_through_the_spec_loader(tmp_path, box_step):
    from linkfea.spec import load_link

    (tmp_path / "link.step").write_bytes(open(box_step, "rb").read())
    toml = tmp_path / "link.toml"
    toml.write_text(
        '[link]\nfamily = "step"\nfile = "link.step"\n'
        "clamp = { plane = { point = [-300, 0, 0], normal = [1, 0, 0] } }\n"
        "reference = { plane = { point = [0, 0, 0], normal = [1, 0, 0] } }\n"
        '[material]\nname = "steel"\n[mesh]\nsize = 5.0\n[reference]\nmodel = "rigid"\n')
    spec = load_link(toml)
    assert spec.params["file"] == str((tmp_path / "link.step").resolve())
    assert len(spec.params["file_sha256"]) == 64
    assert check_params(family("step"), dict(spec.params)) == dict(spec.params)  # idempotent
    # an edited file no longer matches the recorded checksum
    (tmp_path / "link.step").write_bytes(open(box_step, "rb").read() + b"\n")
    with pytest.raises(InputError, match="link.file_sha256.*changed"):
        check_params(family("step"), dict(spec.params))


# -- errors: one line each, naming the file and the field ------------------------------------------

def _raw(path, **kw):
    d = {"file": path, "clamp": plane((-L, 0, 0), (1, 0, 0)), "reference": plane((0, 0, 0), (1, 0, 0))}
    d.update(kw)
    return d


def _one_line(exc):
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_missing_file(tmp_path):
    src = tmp_path / "link.toml"
    src.write_text("")
    with pytest.raises(InputError) as e:
        check_params(family("step"), _raw("nope.step"), source=str(src))
    msg = _one_line(e)
    assert "link.file" in msg and "nope.step" in msg and str(src) in msg


def test_file_without_solid(tmp_path):
    path = write_step(tmp_path / "sheet.step", lambda occ: occ.addRectangle(0, 0, 0, 10, 10))
    fam = family("step")
    p = check_params(fam, _raw(path))
    with pytest.raises(GeometryError) as e:
        generate(fam, p, MeshOptions(size=5.0))
    msg = _one_line(e)
    assert path in msg and "link.file" in msg and "no solid" in msg


def test_file_that_is_not_step(tmp_path):
    path = tmp_path / "junk.step"
    path.write_text("this is not a STEP file\n")
    fam = family("step")
    p = check_params(fam, _raw(str(path)))
    with pytest.raises(GeometryError) as e:
        generate(fam, p, MeshOptions(size=5.0))
    msg = _one_line(e)
    assert str(path) in msg and "link.file" in msg


@pytest.mark.parametrize("field,sel", [
    ("clamp", plane((-299.0, 0, 0), (1, 0, 0))),
    ("reference", {"cylinder": {"point": [0, 0, 0], "axis": [0, 0, 1], "radius": 5.0}}),
], ids=["clamp-plane", "reference-cylinder"])
def test_selector_matching_nothing(box_step, field, sel):
    fam = family("step")
    p = check_params(fam, _raw(box_step, **{field: sel}))
    with pytest.raises(GeometryError) as e:
        generate(fam, p, MeshOptions(size=5.0))
    msg = _one_line(e)
    assert box_step in msg and f"link.{field}" in msg and "matches none" in msg


@pytest.mark.parametrize("sel,field", [
    ({"sphere": {"radius": 1.0}}, "link.clamp"),
    ({"plane": {"point": [0, 0, 0]}}, "link.clamp.plane.normal"),
    ({"plane": {"point": [0, 0, 0], "normal": [0, 0, 0]}}, "link.clamp.plane.normal"),
    ({"plane": {"point": [0, 0], "normal": [1, 0, 0]}}, "link.clamp.plane.point"),
    ({"cylinder": {"point": [0, 0, 0], "axis": [0, 0, 1], "radius": -1.0}}, "link.clamp.cylinder.radius"),
    ({"box": {"lo": [1, 0, 0], "hi": [0, 1, 1]}}, "link.clamp.box"),
    ({"plane": {"point": [0, 0, 0], "normal": [1, 0, 0]}, "box": {}}, "link.clamp"),
    ("x = -300", "link.clamp"),
], ids=["unknown-kind", "missing-key", "zero-normal", "short-vector", "negative-radius", "box-lo-hi",
        "two-kinds", "not-a-table"])
def test_bad_selector_tables(box_step, sel, field):
    with pytest.raises(InputError) as e:
        check_params(family("step"), _raw(box_step, clamp=sel), source="geometry/link.toml")
    msg = _one_line(e)
    assert msg.startswith(f"geometry/link.toml: {field}")


@pytest.mark.parametrize("placement,field", [
    ({"origin": [0, 0, 0]}, "link.placement.x_axis"),
    ({"origin": [0, 0, 0], "x_axis": [1, 0, 0], "y_axis": [2, 0, 0]}, "link.placement.y_axis"),
    ({"origin": [0, 0, 0], "x_axis": [1, 0, 0], "z_axis": [0, 0, 1]}, "link.placement.z_axis"),
    ({"origin": [0, 0], "x_axis": [1, 0, 0]}, "link.placement.origin"),
], ids=["missing-x", "y-parallel-x", "unknown-key", "short-origin"])
def test_bad_placement(box_step, placement, field):
    with pytest.raises(InputError) as e:
        check_params(family("step"), _raw(box_step, placement=placement))
    assert field in _one_line(e)


def test_block_needs_a_plane_or_cylinder_reference(box_step):
    fam = family("step")
    p = check_params(fam, _raw(box_step, reference={"box": {"lo": [-1, -11, -6], "hi": [1, 11, 6]}}))
    with pytest.raises(GeometryError) as e:
        generate(fam, p, MeshOptions(size=5.0), block=BlockOptions(thickness=5.0))
    msg = _one_line(e)
    assert "link.reference" in msg and "rigid" in msg


def test_block_that_would_overlap_the_part_is_refused(tmp_path):
    # A U-shaped part: the reference is the inner face of one prong; extruding it by 10 mm
    # would run into the other prong 4 mm away.
    def make(occ):
        base = occ.addBox(-100, -10, -5, 10, 20, 10)
        a = occ.addBox(-90, -10, -5, 90, 3, 10)
        b = occ.addBox(-90, -3, -5, 90, 3, 10)
        occ.fuse([(3, base)], [(3, a), (3, b)])

    path = write_step(tmp_path / "u.step", make)
    fam = family("step")
    p = check_params(fam, {"file": path, "clamp": plane((-100, 0, 0), (1, 0, 0)),
                           "reference": plane((-45.0, -7.0, 0.0), (0, 1, 0))})
    with pytest.raises(GeometryError) as e:
        generate(fam, p, MeshOptions(size=5.0), block=BlockOptions(thickness=10.0))
    msg = _one_line(e)
    assert "overlap" in msg and "rigid" in msg


#: The foot has 6.6 mm bolt holes and 14 mm lightening holes: at 8 mm elements its mesh-to-mesh
#: noise is larger than the bar's; measured: the family against itself at sizes 8 and 8.16 mm
#: differs by 1.5e-3 (3.6e-4 at 6 mm), the STEP copy against the family by 4.8e-4 (8 mm) and
#: 6.1e-4 (6 mm).  3e-3 keeps a 2x margin over the worst; a misplaced part or a wrong frame
#: changes entries by O(1).
FOOT_RTOL = 3e-3


@pytest.mark.slow
def test_bundled_step_example_equals_its_family():
    # geometry/orthoglide_foot_step.toml: the foot exported upright in a CAD frame, placed back.
    from pathlib import Path

    from linkfea.spec import load_link

    root = Path(__file__).resolve().parents[1] / "geometry"
    spec = load_link(root / "orthoglide_foot_step.toml")
    foot = load_link(root / "orthoglide_foot.toml")
    blk = BlockOptions(thickness=1.0)
    a = compliance(family("step"), spec.params, size=8.0, reference="block", block=blk)
    b = compliance(family("orthoglide_foot"), foot.params, size=8.0, reference="block", block=blk)
    assert_same_compliance(a, b, rtol=FOOT_RTOL)


def test_several_solids_are_made_conformal(tmp_path, box_rigid):
    # Two boxes of 150 mm sharing a face (an assembly of two bodies) act as the one 300 mm bar.
    def make(occ):
        occ.addBox(-L, -B / 2, -H / 2, L / 2, B, H)
        occ.addBox(-L / 2, -B / 2, -H / 2, L / 2, B, H)

    path = write_step(tmp_path / "two.step", make)
    fam = family("step")
    p = check_params(fam, _raw(path))
    assert_same_compliance(compliance(fam, p, size=5.0, reference="rigid"), box_rigid)


def test_any_selector_takes_the_union(box_step):
    fam = family("step")
    p = check_params(fam, _raw(box_step, clamp={"any": [plane((-L, 0, 0), (1, 0, 0)),
                                                        plane((0, -B / 2, 0), (0, 1, 0))]}))
    mesh = generate(fam, p, MeshOptions(size=10.0))
    xyz = mesh.nodes[mesh.clamp_nodes]
    on_end = np.abs(xyz[:, 0] + L) < 1e-6
    on_side = np.abs(xyz[:, 1] + B / 2) < 1e-6
    assert np.all(on_end | on_side)  # nothing else clamped
    assert on_end.sum() > 4 and (on_side & ~on_end).sum() > 4  # both faces clamped


def test_box_selector_with_an_oblique_placement_is_refused(box_step):
    # A box selector cannot be rotated into the link frame exactly: refused, not enlarged.
    c = np.cos(0.3)
    s = np.sin(0.3)
    placement = {"origin": [0, 0, 0], "x_axis": [c, s, 0]}
    with pytest.raises(InputError) as e:
        check_params(family("step"), _raw(box_step, placement=placement,
                                           clamp={"box": {"lo": [-301, -11, -6], "hi": [-299, 11, 6]}}))
    assert "link.clamp" in _one_line(e)


def test_length_defaults_to_the_parts_extent(placed_box_step):
    # The placed box reaches x = -300 in the link frame: the default length is 300 mm (tight bounds).
    fam = family("step")
    p = check_params(fam, {
        "file": placed_box_step,
        "clamp": plane(O_CAD + R_CAD @ [-L, 0, 0], R_CAD[:, 0]),
        "reference": plane(O_CAD, R_CAD[:, 0]),
        "placement": {"origin": list(O_CAD), "x_axis": list(R_CAD[:, 0]), "y_axis": list(R_CAD[:, 1])},
    })
    with gmsh_session():
        sb = fam.build(p)
    assert sb.length == pytest.approx(L, abs=1e-6)
    assert sb.volume == pytest.approx(L * B * H, rel=1e-9)


@pytest.mark.parametrize("table", [
    {"plane": {"point": [1.0, 2.0, 3.0], "normal": [0.0, 1.0, 1.0]}},
    {"cylinder": {"point": [1.0, 2.0, 3.0], "axis": [1.0, 0.0, 1.0], "radius": 4.0, "extent": [-2.0, 5.0]}},
    {"box": {"lo": [-1.0, 0.0, 2.0], "hi": [3.0, 1.0, 4.0]}},
    {"any": [{"plane": {"point": [0.0, 0.0, 0.0], "normal": [1.0, 0.0, 0.0]}},
             {"cylinder": {"point": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0], "radius": 2.0}}]},
], ids=["plane", "cylinder", "box", "any"])
def test_placed_selector_matches_the_placed_points(table):
    # Invariance: a point satisfies a selector in CAD coordinates iff its image satisfies the placed
    # selector in link coordinates (x' = Rᵀ(x − o)).  The rotation permutes axes so that boxes apply.
    from linkfea.shapes.selector_spec import make_selector, parse_selector, transform_selector

    sel = make_selector(parse_selector(table, field="link.clamp"))
    placed = transform_selector(sel, R_CAD, O_CAD)
    rng = np.random.default_rng(1)
    pts = rng.uniform(-6.0, 6.0, size=(4000, 3))
    # add points that do lie on each kind of surface so that both outcomes are exercised
    if "plane" in table:
        n = np.array(table["plane"]["normal"]) / np.linalg.norm(table["plane"]["normal"])
        pts = np.vstack([pts, pts - ((pts - table["plane"]["point"]) @ n)[:, None] * n])
    if "cylinder" in table:
        c = table["cylinder"]
        a = np.array(c["axis"]) / np.linalg.norm(c["axis"])
        d = pts - c["point"]
        radial = d - (d @ a)[:, None] * a
        pts = np.vstack([pts, c["point"] + (d @ a)[:, None] * a
                         + c["radius"] * radial / np.linalg.norm(radial, axis=1)[:, None]])
    if "any" in table:  # on the member plane x = 0
        pts = np.vstack([pts, pts * [0.0, 1.0, 1.0]])
    inside = sel.contains(pts)
    assert 0 < inside.sum() < len(pts)
    np.testing.assert_array_equal(placed.contains((pts - O_CAD) @ R_CAD), inside)


def test_step_in_metres_is_read_in_millimetres(tmp_path):
    # The same bar written in metres (0.3 x 0.02 x 0.01 m, the file's unit relabelled as METRE) is
    # imported in mm: the part's volume is the 300 x 20 x 10 mm bar's.
    path = tmp_path / "bar_m.step"
    write_step(path, lambda occ: occ.addBox(-L / 1000, -B / 2000, -H / 2000, L / 1000, B / 1000, H / 1000))
    text = path.read_text()
    assert "SI_UNIT(.MILLI.,.METRE.)" in text
    path.write_text(text.replace("SI_UNIT(.MILLI.,.METRE.)", "SI_UNIT($,.METRE.)"))
    fam = family("step")
    p = check_params(fam, _raw(str(path)))
    with gmsh_session():
        sb = fam.build(p)
    assert sb.volume == pytest.approx(L * B * H, rel=1e-9)
    assert sb.length == pytest.approx(L, rel=1e-9)
