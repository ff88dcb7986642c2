"""Mesh stage: gmsh generation, node ordering, groups, limits and errors.

References: analytic volumes (straight-sided box: exact up to round-off; curved tube: the
P2 isoparametric geometry error, h⁴-small), edge midpoints computed from the vertices, and
the planes the groups must lie on.  Meshes are coarse (seconds).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import meshio
import numpy as np
import pytest

from linkfea import shapes
from linkfea.errors import GeometryError, InputError
from linkfea.mesh import TET10_EDGES, MeshOptions, generate, to_meshio
from linkfea.reference import block_options
from linkfea.shapes import BlockOptions, Plane, ShapeBuild

BOX = shapes.family("box")
TUBE = shapes.family("tube")
BAR = {"length": 300.0, "width": 20.0, "height": 10.0}


@pytest.fixture(scope="module")
def box_mesh():
    return generate(BOX, BAR, MeshOptions(6.0), block=BlockOptions(thickness=5.0))


def test_box_volume_groups_and_stats(box_mesh):
    m = box_mesh
    assert m.order == 2 and m.elements.shape[1] == 10
    assert set(np.unique(m.region)) == {0, 1}
    # straight-sided box: the mesh volume equals L·b·h up to round-off
    assert m.stats["volume"] == pytest.approx(300 * 20 * 10, rel=1e-10)
    blk = np.abs(np.linalg.det(np.stack([m.nodes[e[1:4]] - m.nodes[e[0]] for e in m.elements[m.region == 1]]))).sum() / 6
    assert blk == pytest.approx(5.0 * 20 * 10, rel=1e-10)  # the block's vertex volume, same reason
    np.testing.assert_allclose(m.nodes[m.clamp_nodes, 0], -300.0, atol=1e-9)
    np.testing.assert_allclose(m.nodes[m.reference_nodes, 0], 0.0, atol=1e-9)
    # the clamp face holds all nodes with x = -L, the reference face all link nodes with x = 0
    assert len(m.clamp_nodes) == np.count_nonzero(np.isclose(m.nodes[:, 0], -300.0))
    assert len(m.reference_nodes) == np.count_nonzero(np.isclose(m.nodes[:, 0], 0.0))
    for k in ("nodes", "elements", "dofs", "seconds", "size", "order", "volume"):
        assert k in m.stats
    assert m.stats["dofs"] == 3 * len(m.nodes) == m.dofs
    assert m.reference_faces.shape[1] == 6


def test_block_is_conformal(box_mesh):
    m = box_mesh
    link_nodes = np.unique(m.elements[m.region == 0])
    shared = np.intersect1d(link_nodes, m.block_nodes)
    # the only nodes shared by link and block are the interface nodes (conformal, no duplicates)
    np.testing.assert_array_equal(shared, m.reference_nodes)
    assert len(np.unique(np.round(m.nodes, 9), axis=0)) == len(m.nodes)


def test_tet10_node_order_midside_nodes(box_mesh):
    """gmsh's tetra10 order: node 4+k is the midpoint of edge TET10_EDGES[k] (straight edges)."""
    X = box_mesh.nodes[box_mesh.elements]
    for k, (a, b) in enumerate(TET10_EDGES):
        np.testing.assert_allclose(X[:, 4 + k], 0.5 * (X[:, a] + X[:, b]), atol=1e-9)
    F = box_mesh.nodes[box_mesh.reference_faces]
    for k, (a, b) in enumerate(((0, 1), (1, 2), (2, 0))):
        np.testing.assert_allclose(F[:, 3 + k], 0.5 * (F[:, a] + F[:, b]), atol=1e-9)


def test_first_order_and_deterministic():
    a = generate(BOX, BAR, MeshOptions(8.0, order=1))
    b = generate(BOX, BAR, MeshOptions(8.0, order=1))
    assert a.elements.shape[1] == 4 and a.reference_faces.shape[1] == 3
    np.testing.assert_array_equal(a.elements, b.elements)  # same input, same mesh (cache-friendly)
    np.testing.assert_array_equal(a.nodes, b.nodes)
    assert a.stats["volume"] == pytest.approx(60000.0, rel=1e-10)
    assert not a.has_block and len(a.block_nodes) == 0


@pytest.mark.parametrize("params", [
    {"length": 100.0, "outer_diameter": 20.0, "inner_diameter": 16.0},
    {"length": 100.0, "outer_diameter": 20.0},
], ids=["tube", "rod"])
def test_tube_volume(params):
    p = shapes.check_params(TUBE, params)
    m = generate(TUBE, p, MeshOptions(4.0), block=block_options(TUBE, p, "block"))
    exact = math.pi / 4 * (p["outer_diameter"] ** 2 - p["inner_diameter"] ** 2) * p["length"]
    # curved boundary: P2 isoparametric volume error ~ (h/R)^4 ≈ 4e-3 bound; measured ~1e-5
    assert m.stats["volume"] == pytest.approx(exact, rel=1e-3)
    assert m.has_block
    np.testing.assert_allclose(m.nodes[m.reference_nodes, 0], 0.0, atol=1e-9)
    # mid-edge nodes of boundary edges are projected onto the cylinder, not left on the chord
    # (a chord midpoint of a 12-per-circle edge sits at R cos(15°) ≈ 0.966 R)
    # (checked on the 2 mm tube wall, where every node near the outer radius is a surface node)
    if p["inner_diameter"] > 0:
        R = p["outer_diameter"] / 2
        r = np.hypot(m.nodes[:, 1], m.nodes[:, 2])
        near = r > 0.95 * R
        assert near.sum() > 100
        np.testing.assert_allclose(r[near], R, rtol=1e-9)


def test_block_options():
    assert block_options(BOX, BAR, "rigid") is None
    assert block_options(BOX, BAR, "block").thickness == pytest.approx(5.0)  # half the 10 mm height
    p = shapes.check_params(TUBE, {"length": 100.0, "outer_diameter": 20.0})
    assert block_options(TUBE, p, "block").thickness == pytest.approx(TUBE.default_block_thickness(p))


def test_dof_limit_refused_before_meshing_and_forced(monkeypatch):
    with pytest.raises(InputError) as ei:
        generate(BOX, BAR, MeshOptions(0.2, max_dofs=1_000_000), source="bar.toml")
    msg = str(ei.value)
    assert ei.value.field == "mesh.size" and "bar.toml" in msg and "1,000,000" in msg and "0.2" in msg
    m = generate(BOX, BAR, MeshOptions(8.0, max_dofs=1000, force=True))
    assert m.dofs > 1000
    import linkfea.mesh

    monkeypatch.setattr(linkfea.mesh, "estimate_dofs", lambda *a: 0)  # an estimate that misses
    with pytest.raises(InputError, match="meshed DOFs"):  # the check after meshing still refuses
        generate(BOX, BAR, MeshOptions(8.0, max_dofs=1000))


@pytest.mark.parametrize("opts,field", [
    (MeshOptions(0.0), "mesh.size"), (MeshOptions(-1.0), "mesh.size"),
    (MeshOptions(float("nan")), "mesh.size"), (MeshOptions(3.0, order=3), "mesh.order"),
    (MeshOptions(3.0, algorithm="magic"), "mesh.algorithm"),
])
def test_bad_options(opts, field):
    with pytest.raises(InputError) as ei:
        generate(BOX, BAR, opts)
    assert ei.value.field == field


def _fake_family(clamp_x=-10.0, fail=False):
    def build(p, *, block=None):
        import gmsh
        if fail:
            gmsh.model.occ.addBox(0, 0, 0, 0, 1, 1)  # zero-size box: OCC refuses it
        t = gmsh.model.occ.addBox(-10, -1, -1, 10, 2, 2)
        return ShapeBuild(link=(t,), clamp=Plane((clamp_x, 0, 0), (1, 0, 0)),
                          reference=Plane((0, 0, 0), (1, 0, 0)), length=10.0)
    return SimpleNamespace(NAME="fake", build=build)


def test_selector_matching_nothing_is_a_geometry_error():
    with pytest.raises(GeometryError, match="clamp selector"):
        generate(_fake_family(clamp_x=55.0), {}, MeshOptions(2.0), source="x.toml")
    generate(_fake_family(), {}, MeshOptions(2.0))  # the same family with a valid clamp meshes


def test_gmsh_failure_is_a_geometry_error():
    with pytest.raises(GeometryError) as ei:
        generate(_fake_family(fail=True), {}, MeshOptions(2.0))
    assert "\n" not in str(ei.value)


def test_to_meshio_roundtrip(box_mesh, tmp_path):
    u = np.arange(3 * len(box_mesh.nodes), dtype=float).reshape(-1, 3)
    path = tmp_path / "m.vtu"
    to_meshio(box_mesh, {"u_Fx": u}).write(path)
    back = meshio.read(path)
    np.testing.assert_allclose(back.points, box_mesh.nodes)
    np.testing.assert_allclose(back.point_data["u_Fx"], u)
    cells = back.cells_dict["tetra10"]
    # VTK's quadratic tetra order: edges (0,1),(1,2),(0,2),(0,3),(1,3),(2,3)
    X = back.points[cells]
    for k, (a, b) in enumerate(((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))):
        np.testing.assert_allclose(X[:, 4 + k], 0.5 * (X[:, a] + X[:, b]), atol=1e-9)
    np.testing.assert_array_equal(back.cell_data["region"][0], box_mesh.region)


def test_gmsh_tet10_order_is_tet10_edges():
    """gmsh's own second-order tetrahedra use the TET10_EDGES order that LinkMesh documents
    (linkfea builds its mid-edge nodes itself, in the same order, so files from gmsh agree)."""
    from linkfea.mesh import gmsh_session

    with gmsh_session() as gmsh:
        gmsh.model.occ.addBox(0, 0, 0, 3, 2, 1)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 1.0)
        gmsh.model.mesh.generate(3)
        gmsh.model.mesh.setOrder(2)
        tags, xyz, _ = gmsh.model.mesh.getNodes()
        el = np.asarray(gmsh.model.mesh.getElementsByType(11)[1], dtype=np.int64).reshape(-1, 10)
    pos = np.zeros((int(max(tags)) + 1, 3))
    pos[np.asarray(tags, dtype=np.int64)] = np.asarray(xyz).reshape(-1, 3)
    X = pos[el]
    assert len(X) > 10
    for k, (a, b) in enumerate(TET10_EDGES):
        np.testing.assert_allclose(X[:, 4 + k], 0.5 * (X[:, a] + X[:, b]), atol=1e-12)


def test_family_errors_pass_through():
    """A family's own InputError (e.g. a parameter it validates while building) is not rewrapped."""
    def build(p, *, block=None):
        raise InputError("bad bore", field="link.inner_diameter")

    with pytest.raises(InputError) as ei:
        generate(SimpleNamespace(NAME="fake", build=build), {}, MeshOptions(2.0))
    assert ei.value.field == "link.inner_diameter"
