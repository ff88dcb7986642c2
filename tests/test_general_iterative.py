"""``pmg`` and ``amg`` on general materials (anisotropic, several regions) against a direct solve.

Reference: a direct factorisation (SuperLU) of the same assembled matrix (the scikit-fem form per
anisotropic region, the fast kernel per isotropic one, :func:`linkfea.solve.forms.assemble_regions`).
Tolerance: each compliance term within 1e-6 of its scale ``sqrt(C_ii C_jj)``.  Why 1e-6: the CG
stops at a relative residual of 1e-6 (:data:`linkfea.solve.multigrid.DEFAULT_RTOL`), which leaves the
compliance within ~1e-10 of its converged value (tests/test_multigrid.py), so the bound is the
direct solve's own round-off on the 1e4-stiff ``block`` (residual ~1e-5; it is ~1e-12 with
``distributing``, where the bound is 1e-8).  The ``auto`` rule is checked for recording its reason.
"""

from __future__ import annotations

import numpy as np
import pytest

from linkfea import shapes
from linkfea.fit import compliance_from_cases
from linkfea.materials import RegionLaw, material_by_name, material_from_table
from linkfea.mesh import MeshOptions, generate
from linkfea.reference import block_options
from linkfea.solve import SolveOptions, choose_solver, multigrid, solve_unit_loads

pytestmark = pytest.mark.skipif(not multigrid.AVAILABLE, reason="numba is not importable")

TUBE = shapes.family("tube")
BOX = shapes.family("box")
ALU = material_by_name("aluminium_7075")
STEEL = material_by_name("steel")
#: G12 ≠ G13, E2 ≠ E3: a genuinely orthotropic law (as in tests/test_materials.py).
ORTHO = material_from_table({"model": "orthotropic", "E1": 140000.0, "E2": 12000.0, "E3": 9000.0,
                             "nu12": 0.3, "nu13": 0.28, "nu23": 0.45, "G12": 6000.0, "G13": 3500.0,
                             "G23": 3000.0})


def _scaled(A, B):
    d = np.sqrt(np.abs(np.diag(B)))
    return float(np.abs((A - B) / np.outer(d, d)).max())


def _C(mesh, laws, **opts):
    cases = solve_unit_loads(mesh, 0.0, 0.0, SolveOptions(**opts), laws=laws)
    return cases, compliance_from_cases(mesh, cases).matrix


@pytest.fixture(scope="module")
def cfrp_tube():
    """An orthotropic tube (cylindrical axes: curved P2 elements, MeshTet2) with aluminium end
    fittings: two regions, one anisotropic, one isotropic."""
    p = shapes.check_params(TUBE, {"length": 60.0, "outer_diameter": 14.0, "inner_diameter": 10.0,
                                   "fitting_length": 10.0})
    return generate(TUBE, p, MeshOptions(3.0), block=block_options(TUBE, p, "block"))


TUBE_LAWS = {"tube": RegionLaw(ORTHO, axes="cylindrical"), "fittings": RegionLaw(ALU)}


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["pmg", "amg"])
@pytest.mark.parametrize("reference, tol", [("block", 1e-6), ("distributing", 1e-8)])
def test_iterative_equals_direct_on_an_orthotropic_tube_with_fittings(cfrp_tube, solver, reference, tol):
    mesh = cfrp_tube
    if reference == "distributing":
        p = shapes.check_params(TUBE, {"length": 60.0, "outer_diameter": 14.0, "inner_diameter": 10.0,
                                       "fitting_length": 10.0})
        mesh = generate(TUBE, p, MeshOptions(3.0))
    it, Ci = _C(mesh, TUBE_LAWS, reference=reference, solver=solver)
    dr, Cd = _C(mesh, TUBE_LAWS, reference=reference, solver="scipy")
    assert it.solver == solver and 0 < it.iterations < 150 and dr.iterations == 0
    assert it.dofs == dr.dofs and it.choice["coarse_dofs"] > 0
    assert _scaled(Ci, Cd) < tol


@pytest.fixture(scope="module")
def bar2():
    p = shapes.check_params(BOX, {"length": 40.0, "width": 10.0, "height": 6.0, "insert_length": 15.0})
    return generate(BOX, p, MeshOptions(3.0), block=block_options(BOX, p, "block"))


BAR_LAWS = {"body": RegionLaw(ALU), "insert": RegionLaw(STEEL)}


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["pmg", "amg"])
def test_iterative_equals_direct_on_an_orthotropic_bar_and_a_two_region_bar(bar2, solver):
    """A box in ORTHO with rotated axes (fixed, non-trivial: full 6×6 C in the link frame), and a
    box with an aluminium body and a steel insert (two isotropic regions of different E)."""
    m = bar2
    c, s = np.cos(0.4), np.sin(0.4)
    axes = ((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0))
    for laws in ({"body": RegionLaw(ORTHO, axes=axes), "insert": RegionLaw(ORTHO, axes=axes)},
                 BAR_LAWS):
        it, Ci = _C(m, laws, reference="block", solver=solver)
        _, Cd = _C(m, laws, reference="block", solver="scipy")
        assert it.solver == solver and it.iterations > 0
        assert _scaled(Ci, Cd) < 1e-6


def test_auto_takes_an_iterative_solver_for_a_large_general_mesh(bar2, monkeypatch):
    """The threshold lowered to this small mesh stands in for a large one: ``auto`` picks the
    iterative solver by the isotropic rule and says why, the general material named in the rule."""
    from linkfea import solve

    opts = SolveOptions(reference="block")
    small, why = choose_solver(bar2, opts, general=True)
    assert small not in ("pmg", "amg") and why["rule"].startswith("direct:")
    monkeypatch.setattr(solve, "PMG_AUTO_DOFS", 0)
    name, why = choose_solver(bar2, opts, general=True)
    assert name in ("pmg", "amg") and "general material" in why["rule"] and why["solver"] == name


@pytest.mark.slow
def test_auto_solves_a_large_general_mesh_iteratively(bar2, monkeypatch):
    """... and the solve runs it, records the rule, and equals the direct solve (1e-6, block)."""
    from linkfea import solve

    monkeypatch.setattr(solve, "PMG_AUTO_DOFS", 0)
    name, _ = choose_solver(bar2, SolveOptions(reference="block"), general=True)
    cases, C = _C(bar2, BAR_LAWS, reference="block")
    assert cases.solver == name and cases.iterations > 0 and "general material" in cases.choice["rule"]
    _, Cd = _C(bar2, BAR_LAWS, reference="block", solver="scipy")
    assert _scaled(C, Cd) < 1e-6


def test_general_coarse_level_is_the_galerkin_product_on_straight_elements(bar2):
    """pmg's coarse level for a general law (the law assembled on P1 by scikit-fem) is exactly
    PᵀK₂P of the fine matrix (P1 ⊂ P2 on straight edges): round-off, 1e-11 of the matrix.  An
    orthotropic body with rotated axes and an isotropic insert (the fast kernel for it on both levels)."""
    from linkfea.solve import forms
    from linkfea.solve.elasticity import full_from_upper

    m = bar2
    el, X = np.asarray(m.elements), np.asarray(m.nodes)
    keep = np.asarray(m.region) == 0   # the link only (no block), so every element is straight-sided
    el, which = el[keep], np.asarray(m.element_regions())[keep]
    c, s = np.cos(0.4), np.sin(0.4)
    laws = [RegionLaw(ORTHO, axes=((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0))), RegionLaw(STEEL)]
    nn = len(X)
    free = np.ones(nn, bool)
    free[m.clamp_nodes] = False
    free &= np.isin(np.arange(nn), el)
    order = multigrid.node_order(el, nn)
    order = order[free[order]]
    fine = np.full(nn, -1)
    fine[order] = np.arange(len(order))
    K2 = multigrid.blocks_from_matrix(forms.assemble_regions(X, el, which, laws), order).tocsr()
    vert = np.unique(el[:, :4])
    vmap = np.full(nn, -1)
    vmap[vert] = np.arange(len(vert))
    vfree = vert[free[vert]]
    coarse = np.full(nn, -1)
    coarse[vfree] = np.arange(len(vfree))
    P = multigrid.prolongation(el, fine, coarse)
    K1 = full_from_upper(forms.assemble_regions(X[vert], vmap[el[:, :4]], which, laws))
    cd = (3 * vmap[vfree][:, None] + np.arange(3)).ravel()
    K1 = K1[cd][:, cd]
    G = (P.T @ K2 @ P).tocsr()
    assert abs(G - K1).max() < 1e-11 * abs(K1).max()
    assert abs(K2 - K2.T).max() < 1e-12 * abs(K2).max()
