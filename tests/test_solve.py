"""Solve stage: the vectorised elasticity kernel, the constraints, the solver backends.

Independent references: scikit-fem's own ``asm(linear_elasticity)`` (another code's
quadrature and DOF bookkeeping), rigid-body modes and the patch test (linear fields are
reproduced exactly by P1/P2), the closed-form strain energy of a uniform strain, and the
global equilibrium of the clamp reactions with the applied unit wrench.  Tolerances are
round-off bounds (1e-10 relative to the matrix scale) unless said otherwise.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import scipy.sparse as sp

from linkfea import shapes
from linkfea.errors import InputError
from linkfea.fit import compliance_from_cases
from linkfea.mesh import TET10_EDGES, MeshOptions, generate
from linkfea.reference import REFERENCE_MODELS, block_options
from linkfea.solve import LoadCases, SolveOptions, solve_unit_loads
from linkfea.solve.direct import available_solvers
from linkfea.solve.elasticity import assemble_upper, full_from_upper, lame

BOX = shapes.family("box")
SMALL = {"length": 40.0, "width": 10.0, "height": 6.0}
E, NU = 210000.0, 0.3


@pytest.fixture(scope="module", params=[1, 2], ids=["P1", "P2"])
def small(request):
    # P1 needs a finer size to have interior nodes for the patch test
    return generate(BOX, SMALL, MeshOptions(4.0 if request.param == 2 else 2.0, order=request.param))


@pytest.fixture(scope="module")
def small_block():
    return generate(BOX, SMALL, MeshOptions(4.0), block=block_options(BOX, SMALL, "block"))


def _skfem_matrix(mesh):
    """K by scikit-fem on the same mesh, permuted to linkfea's DOF numbering (3 p + i)."""
    from skfem import Basis, ElementTetP1, ElementTetP2, ElementVector, MeshTet, asm
    from skfem.models.elasticity import linear_elasticity

    el = mesh.elements
    verts = np.unique(el[:, :4])
    vid = np.full(len(mesh.nodes), -1)
    vid[verts] = np.arange(len(verts))
    m = MeshTet(mesh.nodes[verts].T.copy(), vid[el[:, :4]].T.copy())
    elem = ElementTetP2() if mesh.order == 2 else ElementTetP1()
    basis = Basis(m, ElementVector(elem))
    K = asm(linear_elasticity(*lame(E, NU)), basis)
    perm = np.empty(basis.N, dtype=np.int64)  # perm[skfem dof] = linkfea dof
    for i in range(3):
        perm[basis.nodal_dofs[i]] = 3 * verts + i
    if mesh.order == 2:
        mid = {}
        for k, (a, b) in enumerate(TET10_EDGES):
            for va, vb, node in zip(vid[el[:, a]], vid[el[:, b]], el[:, 4 + k]):
                mid[(min(va, vb), max(va, vb))] = node
        edges = np.array([mid[(min(a, b), max(a, b))] for a, b in m.edges.T])
        for i in range(3):
            perm[basis.edge_dofs[i]] = 3 * edges + i
    P = sp.csr_matrix((np.ones(basis.N), (perm, np.arange(basis.N))), shape=(mesh.dofs, basis.N))
    return (P @ K @ P.T).tocsr()


def test_kernel_equals_scikit_fem(small):
    K = full_from_upper(assemble_upper(small.nodes, small.elements, E, NU))
    Ks = _skfem_matrix(small)
    scale = abs(Ks).max()
    # same bilinear form; both quadratures are exact on straight-sided elements: round-off only
    assert abs(K - Ks).max() <= 1e-10 * scale
    assert abs(K - K.T).max() <= 1e-12 * scale


def _linear_field(nodes, H, c=None, w=None):
    u = nodes @ H.T
    if c is not None:
        u += c + np.cross(w, nodes)
    return u.ravel()


def test_rigid_modes_patch_test_and_energy(small):
    X = small.nodes
    K = full_from_upper(assemble_upper(X, small.elements, E, NU))
    scale = abs(K).max() * np.abs(X).max()
    rng = np.random.default_rng(3)
    for _ in range(3):  # rigid motions: no force anywhere
        r = _linear_field(X, np.zeros((3, 3)), rng.normal(size=3), rng.normal(size=3) * 0.05)
        assert np.abs(K @ r).max() <= 1e-10 * scale
    H = rng.normal(size=(3, 3)) * 1e-3
    f = (K @ _linear_field(X, H)).reshape(-1, 3)
    lo, hi = X.min(0), X.max(0)
    interior = np.all((X > lo + 1e-9) & (X < hi - 1e-9), axis=1)
    assert interior.sum() > 10
    # patch test: a linear field is exact, so interior nodes carry no force
    assert np.abs(f[interior]).max() <= 1e-10 * abs(K).max() * np.abs(H).max() * np.abs(X).max()
    eps = 0.5 * (H + H.T)
    lam, mu = lame(E, NU)
    u = _linear_field(X, eps)
    energy = u @ (K @ u)
    exact = small.stats["volume"] * (lam * np.trace(eps) ** 2 + 2 * mu * np.sum(eps * eps))
    assert energy == pytest.approx(exact, rel=1e-10)


def _reactions_balance(mesh, cases):
    """Clamp reactions of each case, summed as a wrench about the origin (should be -e_k)."""
    region = mesh.region
    ratio = cases.options.stiffness_ratio if cases.options.reference == "block" else None
    els = mesh.elements if ratio else mesh.elements[region == 0]
    Ee = np.where(region == 1, E * ratio, E) if ratio else E
    K = full_from_upper(assemble_upper(mesh.nodes, els, Ee, NU))
    out = np.zeros((6, 6))
    cl = mesh.clamp_nodes
    for k in range(6):
        R = (K @ cases.displacements[k].ravel()).reshape(-1, 3)[cl]
        out[:3, k] = R.sum(0)
        out[3:, k] = np.cross(mesh.nodes[cl], R).sum(0)
    return out


@pytest.mark.parametrize("reference", REFERENCE_MODELS)
def test_equilibrium_and_spd(reference, small_block):
    mesh = small_block if reference in ("block", "rigid") else generate(BOX, SMALL, MeshOptions(4.0))
    cases = solve_unit_loads(mesh, E, NU, SolveOptions(reference=reference))
    assert isinstance(cases, LoadCases) and cases.displacements.shape == (6, len(mesh.nodes), 3)
    assert set(cases.timings) >= {"assemble", "constrain", "factorise", "solve"}
    np.testing.assert_allclose(cases.displacements[:, mesh.clamp_nodes], 0.0)
    # the clamp holds the unit wrench: reactions = -I.  Forces and moments (lever ≤ 40 mm) are
    # compared in N and N·mm; 1e-6 covers the solver's relative residual (~1e-9, ~1e-5 for the
    # stiff block, whose reactions are still exact to ~1e-7 of the load)
    np.testing.assert_allclose(_reactions_balance(mesh, cases), -np.eye(6), atol=1e-6)
    comp = compliance_from_cases(mesh, cases)
    assert np.all(np.linalg.eigvalsh(comp.matrix) > 0)
    assert comp.quality["asymmetry"] < 1e-6


def test_rigid_direct_equals_fit(small_block):
    cases = solve_unit_loads(small_block, E, NU, SolveOptions(reference="rigid"))
    comp = compliance_from_cases(small_block, cases)
    assert comp.quality["fit_residual"] < 1e-10  # the tie makes the nodes move exactly rigidly
    assert comp.quality["direct_difference"] < 1e-10
    # Maxwell-Betti: the exact tie's twist columns are symmetric up to the solver's accuracy
    Cd = cases.compliance_direct
    assert np.linalg.norm(Cd - Cd.T) / np.linalg.norm(Cd) < 1e-8


def test_solvers_agree_and_fallback(small_block, monkeypatch):
    ref = solve_unit_loads(small_block, E, NU, SolveOptions(reference="rigid", solver="scipy"))
    assert ref.solver == "scipy"
    Cs = ref.compliance_direct
    if "pardiso" in available_solvers():
        fast = solve_unit_loads(small_block, E, NU, SolveOptions(reference="rigid"))
        assert fast.solver == "pardiso"
        # two direct solvers on a matrix of condition ~1e8: agreement to ~1e-8 relative
        assert np.linalg.norm(fast.compliance_direct - Cs) / np.linalg.norm(Cs) < 1e-8
    monkeypatch.setitem(sys.modules, "pypardiso", None)  # as if it could not be installed
    monkeypatch.setitem(sys.modules, "sksparse", None)
    monkeypatch.setitem(sys.modules, "sksparse.cholmod", None)
    assert available_solvers() == ["scipy"]
    fb = solve_unit_loads(small_block, E, NU, SolveOptions(reference="rigid"))
    assert fb.solver == "scipy"
    np.testing.assert_allclose(fb.compliance_direct, Cs, rtol=1e-12)
    with pytest.raises(InputError, match="not available"):
        solve_unit_loads(small_block, E, NU, SolveOptions(solver="pardiso"))


@pytest.mark.parametrize("kwargs,field", [
    ({"E": -1.0}, "material.E"), ({"E": 0.0}, "material.E"), ({"nu": 0.5}, "material.nu"),
    ({"nu": -1.0}, "material.nu"), ({"options": SolveOptions(reference="glue")}, "reference.model"),
    ({"options": SolveOptions(solver="magic")}, "solve.solver"),
    ({"options": SolveOptions(stiffness_ratio=-3.0)}, "reference.stiffness_ratio"),
], ids=["E<0", "E=0", "nu=0.5", "nu=-1", "model", "solver", "ratio"])
def test_bad_input(kwargs, field, small_block):
    args = {"E": E, "nu": NU, "options": SolveOptions()} | kwargs
    with pytest.raises(InputError) as ei:
        solve_unit_loads(small_block, args["E"], args["nu"], args["options"])
    assert ei.value.field == field


def test_model_needs_matching_mesh(small_block):
    bare = generate(BOX, SMALL, MeshOptions(6.0))
    with pytest.raises(InputError, match="block"):
        solve_unit_loads(bare, E, NU, SolveOptions(reference="block"))
    with pytest.raises(InputError, match="without"):
        solve_unit_loads(small_block, E, NU, SolveOptions(reference="distributing"))


def test_progress_reports_stages(small_block):
    seen = []
    solve_unit_loads(small_block, E, NU, SolveOptions(reference="rigid"), progress=seen.append)
    assert seen == ["assemble", "constrain", "factorise", "solve"]


def test_curved_rule_is_degree_five():
    """The 14-point rule integrates every monomial of degree ≤ 5 exactly: a!b!c!/(a+b+c+3)!."""
    from math import factorial

    from linkfea.solve.elasticity import _TET_Q14

    pts, w = _TET_Q14
    for a in range(6):
        for b in range(6 - a):
            for c in range(6 - a - b):
                exact = factorial(a) * factorial(b) * factorial(c) / factorial(a + b + c + 3)
                got = w @ (pts[:, 0] ** a * pts[:, 1] ** b * pts[:, 2] ** c)
                assert got == pytest.approx(exact, rel=1e-13, abs=1e-16), (a, b, c)


def test_curved_path_matches_closed_form_on_nearly_straight_elements():
    """Mid-edge nodes moved by 1e-7 × h make elements 'curved' (general quadrature path); the
    matrix then differs from the straight-sided closed form (checked against scikit-fem above)
    only by O(1e-7)."""
    from linkfea.solve.elasticity import affine_elements, element_stiffness

    m = generate(BOX, SMALL, MeshOptions(4.0))
    el = m.elements[:200]
    X = m.nodes.copy()
    rng = np.random.default_rng(5)
    mids = np.unique(el[:, 4:])
    X2 = X.copy()
    X2[mids] += 1e-7 * 4.0 * rng.uniform(-1, 1, (len(mids), 3))
    assert affine_elements(X, el).all() and not affine_elements(X2, el).any()
    K1 = element_stiffness(X, el, *lame(E, NU))
    K2 = element_stiffness(X2, el, *lame(E, NU))
    assert np.abs(K1 - K2).max() <= 1e-5 * np.abs(K1).max()


def test_patch_test_on_curved_tube_elements():
    """Isoparametric curved P2 (tube): linear fields still exact with the degree-5 rule."""
    p = shapes.check_params(shapes.family("tube"), {"length": 30.0, "outer_diameter": 20.0,
                                                    "inner_diameter": 12.0})
    m = generate(shapes.family("tube"), p, MeshOptions(3.0))
    from linkfea.solve.elasticity import affine_elements

    assert not affine_elements(m.nodes, m.elements).all()  # some elements are curved
    X = m.nodes
    K = full_from_upper(assemble_upper(X, m.elements, E, NU))
    H = np.random.default_rng(2).normal(size=(3, 3)) * 1e-3
    f = (K @ _linear_field(X, H)).reshape(-1, 3)
    r = np.hypot(X[:, 1], X[:, 2])
    interior = (X[:, 0] > -30 + 1e-6) & (X[:, 0] < -1e-6) & (r > 6 + 1e-3) & (r < 10 - 1e-3)
    assert interior.sum() > 10
    scale = abs(K).max() * np.abs(H).max() * np.abs(X).max()
    assert np.abs(f[interior]).max() <= 1e-10 * scale
    eps = 0.5 * (H + H.T)
    lam, mu = lame(E, NU)
    u = _linear_field(X, eps)
    exact = m.stats["volume"] * (lam * np.trace(eps) ** 2 + 2 * mu * np.sum(eps * eps))
    # curved elements: the energy integrand is constant but the stiffness rule (14 points) and the
    # volume rule are the same, so equality holds to round-off
    assert u @ (K @ u) == pytest.approx(exact, rel=1e-10)
