"""FEA against closed form, convergence, block → rigid, invariances.

References (``tests/closed_form.py``, independent of linkfea): Timoshenko cantilever with
Cowper's shear coefficients [C66] and the exact Saint-Venant torsion constant (rectangle
series [TG] §109, tube πD⁴/32 form).

Tolerances and why:

* 1 % on axial, bending and coupling terms (issue 2): a clamped 3-D solid differs from a
  beam by the root effects (the clamp stops Poisson contraction and warping at the root,
  making the solid ~0.3–0.5 % stiffer at L/h = 30); the P2 discretisation adds < 0.1 %.
* torsion, ``distributing``: 1 % — the face is free to warp at the tip; only the clamp
  restrains warping (+0.16 % stiffness, extrapolated) and discretisation (~h³) remain.
* torsion, ``rigid`` / ``block``: the tie also restrains warping at the tip, a boundary
  condition rather than an error: for the 300×20×10 bar the extrapolated excess stiffness is
  1.4 % (C/C_SV → 0.986 as h → 0, measured h = 6…2 mm).  Tested: stiffer than Saint-Venant by
  0.5–3 %, and stiffer than ``distributing`` on the same mesh (a constraint can only stiffen).
* circular tube: no warping, so torsion within 1 % for every model.
"""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest

import closed_form as cf
from linkfea import shapes
from linkfea.conventions import rotation_matrix, transform_compliance
from linkfea.errors import FitQualityWarning
from linkfea.fit import compliance_from_cases
from linkfea.mesh import MeshOptions, generate
from linkfea.reference import DEFAULT_STIFFNESS_RATIO, block_options
from linkfea.solve import SolveOptions, solve_unit_loads

E, NU = 210000.0, 0.3
G = E / (2 * (1 + NU))
BOX = shapes.family("box")
TUBE = shapes.family("tube")
BAR = {"length": 300.0, "width": 20.0, "height": 10.0}
#: entries checked against Timoshenko, by (row, col): axial, bending, coupling (signs included)
BEAM_TERMS = [(0, 0), (1, 1), (2, 2), (4, 4), (5, 5), (1, 5), (5, 1), (2, 4), (4, 2)]
D6 = np.diag([1.0, 1, 1, 300, 300, 300])  # rotations × lever arm: comparable units (mm/N)


def _timoshenko_box(L, b, h):
    s = cf.rectangle(b, h, NU)
    k = cf.cowper_rectangle(NU)
    return cf.cantilever_compliance(L, E, G, s.A, s.Iy, s.Iz, s.J, ky=k, kz=k)


def _timoshenko_tube(L, do, di):
    s = cf.tube(do, di, NU)
    k = cf.cowper_tube(NU, di / do) if di > 0 else cf.cowper_circle(NU)
    return cf.cantilever_compliance(L, E, G, s.A, s.Iy, s.Iz, s.J, ky=k, kz=k)


def _compliance(fam, params, size, reference, **solve):
    p = shapes.check_params(fam, params)
    mesh = generate(fam, p, MeshOptions(size), block=block_options(fam, p, reference))
    cases = solve_unit_loads(mesh, E, NU, SolveOptions(reference=reference, **solve))
    return compliance_from_cases(mesh, cases), mesh


def _check_beam_terms(C, Ct, tol):
    for i, j in BEAM_TERMS:
        assert np.sign(C[i, j]) == np.sign(Ct[i, j]), (i, j)
        assert C[i, j] / Ct[i, j] == pytest.approx(1.0, abs=tol), (i, j, C[i, j] / Ct[i, j])
    # the remaining entries vanish by symmetry of the section (relative to the diagonal scale)
    mask = np.ones((6, 6), bool)
    for i, j in BEAM_TERMS + [(3, 3)]:
        mask[i, j] = False
    Cs = D6 @ C @ D6
    assert np.abs(Cs[mask]).max() < 1e-3 * np.abs(np.diag(Cs)).max()


def test_box_coarse_beam_terms_and_signs():
    """Fast: a coarse P2 mesh (~18 k DOF) already meets 1 % on the beam terms (measured ≤ 0.55 %)."""
    comp, _ = _compliance(BOX, BAR, 5.0, "rigid")
    Ct = _timoshenko_box(300, 20, 10)
    _check_beam_terms(comp.matrix, Ct, 0.01)
    assert comp.matrix[1, 5] > 0 and comp.matrix[2, 4] < 0  # +L²/2EIz, −L²/2EIy
    assert comp.quality["positive_definite"]


@pytest.mark.slow
@pytest.mark.parametrize("reference", ["distributing", "rigid", "block"])
def test_box_vs_timoshenko(reference):
    comp, mesh = _compliance(BOX, BAR, 3.0, reference)
    Ct = _timoshenko_box(300, 20, 10)
    _check_beam_terms(comp.matrix, Ct, 0.01)
    tors = comp.matrix[3, 3] / Ct[3, 3]
    if reference == "distributing":
        assert tors == pytest.approx(1.0, abs=0.01)
    else:
        assert 0.97 < tors < 0.995  # restrained tip warping: 0.5–3 % stiffer (1.4 % extrapolated)


@pytest.mark.slow
@pytest.mark.parametrize("params", [
    {"length": 300.0, "outer_diameter": 20.0, "inner_diameter": 16.0},
    {"length": 300.0, "outer_diameter": 20.0},
], ids=["tube", "rod"])
@pytest.mark.parametrize("reference", ["distributing", "rigid"])
def test_tube_vs_timoshenko(params, reference):
    comp, _ = _compliance(TUBE, params, 3.5, reference)
    p = shapes.check_params(TUBE, params)
    Ct = _timoshenko_tube(300, p["outer_diameter"], p["inner_diameter"])
    _check_beam_terms(comp.matrix, Ct, 0.01)
    assert comp.matrix[3, 3] / Ct[3, 3] == pytest.approx(1.0, abs=0.01)  # no warping: πD⁴/32 exact


def test_constraints_only_stiffen():
    """Same mesh: C_rigid ≤ C_block (Loewner order); a bare mesh: C_rigid ≤ C_distributing.

    Minimum potential energy: a rigid tie restricts the admissible displacements (and makes the
    block's strain energy zero), so wᵀCw can only decrease.  Tolerance: solver round-off, 1e-7 of
    the largest scaled eigenvalue.
    """
    p = {"length": 100.0, "width": 20.0, "height": 10.0}
    for ref in ("block", "distributing"):
        comp, mesh = _compliance(BOX, p, 5.0, ref)
        Cr = compliance_from_cases(mesh, solve_unit_loads(mesh, E, NU, SolveOptions(reference="rigid"))).matrix
        diff = np.linalg.eigvalsh(D6 @ (comp.matrix - Cr) @ D6)
        assert diff.min() > -1e-7 * np.abs(np.linalg.eigvalsh(D6 @ Cr @ D6)).max(), ref


def test_block_tends_to_rigid():
    """The block's compliance approaches the exact tie's as ~1/ratio, down to < 1e-4 at the default.

    Same mesh for both (the rigid model ties every block node).  The ratio window: 1e3–1e4 is
    below the conditioning floor (~1e-5, reached near 1e5; 1e8 gives percent errors).
    """
    p = {"length": 100.0, "width": 20.0, "height": 10.0}
    mesh = generate(BOX, p, MeshOptions(5.0), block=block_options(BOX, p, "block"))
    Cr = compliance_from_cases(mesh, solve_unit_loads(mesh, E, NU, SolveOptions(reference="rigid"))).matrix
    ratios = [1e1, 1e2, 1e3, DEFAULT_STIFFNESS_RATIO]
    errs = []
    for r in ratios:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FitQualityWarning)  # a soft block may misfit (warned)
            Cb = compliance_from_cases(
                mesh, solve_unit_loads(mesh, E, NU, SolveOptions(reference="block", stiffness_ratio=r))).matrix
        errs.append(np.abs(np.diag(Cb) / np.diag(Cr) - 1).max())
    slope = np.polyfit(np.log(ratios[:3]), np.log(errs[:3]), 1)[0]
    assert -1.3 < slope < -0.6  # ~1/ratio (measured −0.9 … −1.0)
    assert errs[-1] < 1e-4
    assert all(a > b for a, b in zip(errs, errs[1:]))


def structured_bar(L, b, h, n, order=2):
    """A structured mesh of [-L, 0] × [-b/2, b/2] × [-h/2, h/2]: n = (nx, ny, nz) bricks, each split
    into 6 Kuhn tetrahedra (conforming), P2 nodes on a grid of half spacing, in gmsh's tet10 order.

    Built without gmsh so that a refinement ladder is exactly self-similar (h halves cleanly), which
    unstructured meshes are not: their errors jump with the number of layers through the section.
    """
    from linkfea.mesh import TET10_EDGES, LinkMesh

    nx, ny, nz = n
    N = (2 * nx + 1, 2 * ny + 1, 2 * nz + 1)
    grid = np.stack(np.meshgrid(*[np.arange(k) for k in N], indexing="ij"), -1).reshape(-1, 3)
    nodes = grid / (np.array(N) - 1) * [L, b, h] + [-L, -b / 2, -h / 2]
    corner = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3) * 2
    tets = []
    for perm in itertools.permutations(range(3)):
        path = [np.zeros(3, int)]
        for ax in perm:
            path.append(path[-1] + 2 * np.eye(3, dtype=int)[ax])
        v = np.stack([corner + p for p in path], 1)
        tets.append(np.concatenate([v, np.stack([(v[:, a] + v[:, c]) // 2 for a, c in TET10_EDGES], 1)], 1))
    g = np.concatenate(tets)
    el = (g[..., 0] * N[1] + g[..., 1]) * N[2] + g[..., 2]
    edge = {frozenset(e): 4 + k for k, e in enumerate(TET10_EDGES)}
    on_ref = np.isclose(nodes[el[:, :4], 0], 0.0)
    faces = []
    for a, c, d in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)):
        cols = [a, c, d, edge[frozenset((a, c))], edge[frozenset((c, d))], edge[frozenset((d, a))]]
        faces.append(el[on_ref[:, [a, c, d]].all(1)][:, cols])
    faces = np.concatenate(faces)
    if order == 1:
        el, faces = el[:, :4], faces[:, :3]
    used = np.unique(el)
    ren = np.full(len(nodes), -1)
    ren[used] = np.arange(len(used))
    nodes = nodes[used]
    x = nodes[:, 0]
    return LinkMesh(nodes, ren[el], np.zeros(len(el), np.int8), np.flatnonzero(np.isclose(x, -L)),
                    np.flatnonzero(np.isclose(x, 0.0)), ren[faces], order, {"size": L / nx})


def _rate(order, ks=(1, 2, 3, 4, 5)):
    """Observed rate of the torsion compliance (``distributing``) on self-similar refinements."""
    tors = []
    for k in ks:
        mesh = structured_bar(100.0, 20.0, 10.0, (10 * k, 2 * k, k), order)
        cases = solve_unit_loads(mesh, E, NU, SolveOptions(reference="distributing"))
        tors.append(compliance_from_cases(mesh, cases).matrix[3, 3])
    hs = 10.0 / np.array(ks)
    assert np.all(np.diff(tors) > 0)  # monotone: a conforming displacement model is too stiff
    return np.polyfit(np.log(hs[:-1]), np.log(np.abs(np.diff(tors))), 1)[0]


@pytest.mark.slow
def test_p2_convergence_rate():
    """Observed convergence rate of the slowest term (torsion) under refinement, P2 vs P1.

    ``|C(h_k) − C(h_{k+1})|`` on a self-similar ladder (h = 10/k mm, k = 1…5, 100×20×10 bar)
    behaves like ``h^p``; ``np.polyfit`` of the logs gives p.  Measured: P2 3.15 (local rates
    2.8 → 3.6), P1 1.1 (shear-locking, pre-asymptotic).  Asymptotically the clamp-edge stress
    singularity bounds every energy rate, so the bands are for this range of h: P2 in 2.5–4.5,
    P1 below 2.  (Bending and axial terms, measured 2.25 and 2.0 for P2, converge from a smaller
    error: already 0.1 % at k = 3.)
    """
    p2 = _rate(2)
    assert 2.5 < p2 < 4.5, p2
    p1 = _rate(1)
    assert p1 < 2.0, p1


@pytest.mark.parametrize("reference", ["rigid", "block", "distributing"])
def test_rotated_link_gives_adjoint_transformed_compliance(reference):
    """A link placed at (R, p) in space: C about the new origin is Ad C Adᵀ (same mesh, moved).

    Only round-off and the solver's accuracy separate the two: 1e-8 relative (scaled units), 1e-6
    for ``block``, whose 1e4 modulus contrast costs about four digits (its asymmetry is ~1e-7).
    """
    params = {"length": 40.0, "width": 10.0, "height": 6.0}
    mesh = generate(BOX, params, MeshOptions(4.0), block=block_options(BOX, params, reference))
    C = compliance_from_cases(mesh, solve_unit_loads(mesh, E, NU, SolveOptions(reference=reference))).matrix
    R = rotation_matrix([1.0, 2.0, -0.5], 0.7)
    pos = np.array([120.0, -35.0, 60.0])
    moved = mesh.transformed(R, pos)
    Cm = compliance_from_cases(moved, solve_unit_loads(moved, E, NU, SolveOptions(reference=reference))).matrix
    expect = transform_compliance(C, R, pos)
    Ds = np.diag([1.0, 1, 1, 150, 150, 150])
    err = np.linalg.norm(Ds @ (Cm - expect) @ Ds) / np.linalg.norm(Ds @ expect @ Ds)
    assert err < (1e-6 if reference == "block" else 1e-8)
