"""The p-multigrid CG solver (linkfea.solve.multigrid) against the direct solvers and its own algebra.

Independent references: scipy's sparse products (the compiled block kernel), exact interpolation
of linear fields (the prolongation), the Galerkin identity PᵀK₂P = K₁ on straight-sided
elements (the coarse level is the P1 stiffness), and a direct factorisation of the same system
(the solution).  Tolerances are stated beside each check.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from linkfea import shapes
from linkfea.errors import InputError, SolverError
from linkfea.fit import compliance_from_cases
from linkfea.mesh import MeshOptions, generate
from linkfea.reference import block_options, reference_operator
from linkfea.solve import SolveOptions, multigrid, solve_unit_loads
from linkfea.solve.elasticity import assemble_blocks, assemble_upper, full_from_upper
from linkfea.spec import load_link

pytestmark = pytest.mark.skipif(not multigrid.AVAILABLE, reason="numba is not importable")

BOX = shapes.family("box")
TUBE = shapes.family("tube")
SMALL = {"length": 40.0, "width": 10.0, "height": 6.0}
PIPE = {"length": 60.0, "outer_diameter": 12.0, "inner_diameter": 8.0}
E, NU = 210000.0, 0.3


@pytest.fixture(scope="module")
def boxb():
    return generate(BOX, SMALL, MeshOptions(3.0), block=block_options(BOX, SMALL, "block"))


def _numbering(mesh):
    nn = len(mesh.nodes)
    free = np.ones(nn, bool)
    free[mesh.clamp_nodes] = False
    order = multigrid.node_order(mesh.elements, nn)
    order = order[free[order]]
    fine = np.full(nn, -1)
    fine[order] = np.arange(len(order))
    return free, order, fine


def _vertex_numbering(mesh):
    """The P1 level's numbering: ``(fine, vert, vfree, coarse, vmap)`` — the fine free-DOF node
    numbering, the vertices, the free vertices, their coarse numbers and every vertex's index."""
    nn = len(mesh.nodes)
    free, _, fine = _numbering(mesh)
    vert = np.unique(mesh.elements[:, :4])
    vfree = vert[free[vert]]
    coarse = np.full(nn, -1)
    coarse[vfree] = np.arange(len(vfree))
    vmap = np.full(nn, -1)
    vmap[vert] = np.arange(len(vert))
    return fine, vert, vfree, coarse, vmap


def test_block_kernel_matches_scipy(boxb):
    """The compiled BSR × (n, 6) product equals scipy's (round-off: 1e-13 of the result's scale)."""
    K = assemble_blocks(boxb.nodes, boxb.elements, E, NU)
    X = np.random.default_rng(0).standard_normal((K.shape[0], 6))
    ref = K.tocsr() @ X
    assert np.abs(multigrid.block_matmul(K, X) - ref).max() < 1e-13 * np.abs(ref).max()


def test_prolongation_kernel_matches_scipy(boxb):
    """The compiled CSR × (n, 6) product (the prolongation P and Pᵀ of the V-cycle) equals scipy's
    to round-off (1e-14 of the result's scale); other widths fall back to scipy itself."""
    fine, vert, vfree, coarse, vmap = _vertex_numbering(boxb)
    P = multigrid.prolongation(boxb.elements, fine, coarse, nodes=boxb.nodes)
    rng = np.random.default_rng(1)
    for A in (P, P.T.tocsr()):
        X = rng.standard_normal((A.shape[1], 6))
        ref = A.toarray() @ X
        assert np.abs(multigrid._sparse_mm(A, X) - ref).max() < 1e-14 * np.abs(ref).max()
    X3 = rng.standard_normal((P.shape[1], 3))
    assert np.array_equal(multigrid._sparse_mm(P, X3), P @ X3)


def test_full_blocks_equal_the_upper_assembly(boxb):
    """assemble_blocks is assemble_upper's matrix, renumbered and with dropped nodes removed."""
    free, order, fine = _numbering(boxb)
    K = assemble_blocks(boxb.nodes, boxb.elements, E, NU, numbering=fine).tocsr()
    d = (3 * order[:, None] + np.arange(3)).ravel()
    ref = full_from_upper(assemble_upper(boxb.nodes, boxb.elements, E, NU))[d][:, d]
    assert abs(K - ref).max() < 1e-12 * abs(ref).max()
    assert abs(K - K.T).max() < 1e-12 * abs(ref).max()


def test_prolongation_interpolates_linear_fields_and_is_galerkin(boxb):
    """P reproduces a linear field at the mid-edge nodes exactly, and PᵀK₂P = K₁ (P1 ⊂ P2 on
    straight edges): both exact up to round-off (1e-12 relative)."""
    el, X = boxb.elements, boxb.nodes
    nn = len(X)
    fine, vert, vfree, coarse, vmap = _vertex_numbering(boxb)
    # interpolation, with every node an unknown (a clamped vertex contributes nothing otherwise)
    every = np.arange(nn)
    A = np.array([[1.0, 2.0, -0.5], [0.3, -1.0, 0.7], [2.0, 0.1, 0.4]])
    u = X @ A.T + [0.2, -3.0, 1.0]
    Pall = multigrid.prolongation(el, every, vmap)
    assert np.abs(Pall @ u[vert].ravel() - u.ravel()).max() < 1e-12 * np.abs(u).max()
    P = multigrid.prolongation(el, fine, coarse)
    K2 = assemble_blocks(X, el, E, NU, numbering=fine).tocsr()
    K1 = full_from_upper(assemble_upper(X[vert], vmap[el[:, :4]], E, NU))
    cd = (3 * vmap[vfree][:, None] + np.arange(3)).ravel()
    K1 = K1[cd][:, cd]
    G = (P.T @ K2 @ P).tocsr()
    assert abs(G - K1).max() < 1e-11 * abs(K1).max()
    # with the coordinates (as the solver builds it): the same matrix on straight edges, exactly
    assert abs(multigrid.prolongation(el, fine, coarse, nodes=X) - P).max() == 0.0


def test_galerkin_coarse_level_is_p1_on_straight_edges(boxb):
    """``coarse="galerkin"``'s matrix (:func:`multigrid.galerkin_upper`, the product PᵀKP of the
    solver's own prolongation) equals the independently assembled P1 stiffness of the vertices on
    straight-sided elements (P1 ⊂ P2; round-off: 1e-11 of the largest entry), upper triangle only."""
    el, X = boxb.elements, boxb.nodes
    fine, vert, vfree, cnum, vmap = _vertex_numbering(boxb)
    Ee, *_ = _block_unit_loads(boxb)
    K2 = assemble_blocks(X, el, Ee, NU, numbering=fine)
    Ug = multigrid.galerkin_upper(K2, multigrid.prolongation(el, fine, cnum, nodes=X))
    cd = (3 * vmap[vfree][:, None] + np.arange(3)).ravel()
    U1 = assemble_upper(X[vert], vmap[el[:, :4]], Ee, NU).tocsr()[cd][:, cd]
    assert sp.tril(Ug, -1).nnz == 0
    assert abs(Ug - sp.triu(U1)).max() < 1e-11 * abs(U1).max()


def test_galerkin_coarse_level_has_the_curved_p2_energy_of_linear_fields():
    """On curved elements (the 60×12×8 tube, mid-edge nodes on the cylinders) the Galerkin coarse
    matrix gives a uniform strain ε (u = A x) the energy of the curved P2 body: cᵀ(PᵀKP)c with c
    the field at the vertices against the closed form ∫σ:ε dV = σ:ε · π(R² − r²)L (measured
    −5.9e-5: the P2 arcs' volume error; bound 5e-4), where the rediscretised P1 matrix
    (``coarse="p1"``, straight-sided tets) has the polygonal cross-section's (measured −2.7e-2;
    checked > 1e-2, which is what makes the two coarse levels differ on eyes and bores)."""
    mesh = generate(TUBE, PIPE, MeshOptions(3.0))
    el, X = mesh.elements, mesh.nodes
    nn = len(X)
    vert = np.unique(el[:, :4])
    vall = np.full(nn, -1)
    vall[vert] = np.arange(len(vert))
    K = assemble_blocks(X, el, E, NU, numbering=np.arange(nn))
    P = multigrid.prolongation(el, np.arange(nn), vall, nodes=X)
    G = full_from_upper(multigrid.galerkin_upper(K, P))
    K1 = full_from_upper(assemble_upper(X[vert], vall[el[:, :4]], E, NU))
    A = 1e-3 * np.array([[1.0, 2.0, -0.5], [0.3, -1.0, 0.7], [2.0, 0.1, 0.4]])
    eps = 0.5 * (A + A.T)
    lam, mu = E * NU / ((1 + NU) * (1 - 2 * NU)), E / (2 * (1 + NU))
    sig = lam * np.trace(eps) * np.eye(3) + 2 * mu * eps
    R, r, L = PIPE["outer_diameter"] / 2, PIPE["inner_diameter"] / 2, PIPE["length"]
    ref = float(np.sum(sig * eps)) * np.pi * (R**2 - r**2) * L
    c = (X[vert] @ A.T).ravel()
    assert abs(c @ (G @ c) / ref - 1.0) < 5e-4
    assert abs(c @ (K1 @ c) / ref - 1.0) > 1e-2


def test_prolongation_reproduces_linear_fields_on_curved_edges(pipeb):
    """On the tube (mid-edge nodes moved onto the cylinders) the prolongation with coordinates
    reproduces a linear field at every node to round-off (measured 6e-13 of its scale, bound 1e-11:
    the barycentric solve's round-off), as it must to carry the rigid-body motions of the stiff
    block; the plain edge mean misses by the sagitta times the gradient (measured 4e-3 of the
    field's scale, bound 1e-4: the check that the curved case is exercised)."""
    el, X = pipeb.elements, pipeb.nodes
    nn = len(X)
    vert = np.unique(el[:, :4])
    vall = np.full(nn, -1)
    vall[vert] = np.arange(len(vert))
    A = np.array([[1.0, 2.0, -0.5], [0.3, -1.0, 0.7], [2.0, 0.1, 0.4]])
    u = X @ A.T + [0.2, -3.0, 1.0]
    scale = np.abs(u).max()
    Pc = multigrid.prolongation(el, np.arange(nn), vall, nodes=X)
    Pm = multigrid.prolongation(el, np.arange(nn), vall)
    assert np.abs(Pc @ u[vert].ravel() - u.ravel()).max() < 1e-11 * scale
    assert np.abs(Pm @ u[vert].ravel() - u.ravel()).max() > 1e-4 * scale


@pytest.mark.parametrize("name", ["boxb", "pipeb"])
def test_stiffness_proxy_separates_the_block_from_the_link(name, request):
    """General materials weight the curved-edge prolongation by
    :func:`multigrid.element_stiffness_proxy` (the smallest diagonal node block of K over an
    element's nodes).  With the 1e4-stiff block every block element must outweigh every link
    element by far, the link elements touching the block included (measured: the weakest block
    element 920× the strongest link element on the box, 3200× on the tube; bound 300×), while the
    link's own elements stay within a mesh-size factor of each other (measured 6.3, 1.6; bound 20)."""
    mesh = request.getfixturevalue(name)
    Ee, *_ = _block_unit_loads(mesh)
    free, order, fine = _numbering(mesh)
    K = assemble_blocks(mesh.nodes, mesh.elements, Ee, NU, numbering=fine)
    w = multigrid.element_stiffness_proxy(K, mesh.elements, fine)
    blk = mesh.region == 1
    assert w[blk].min() > 300 * w[~blk].max()
    assert w[~blk].max() < 20 * w[~blk].min()


def test_node_order_is_a_permutation(boxb):
    p = multigrid.node_order(boxb.elements, len(boxb.nodes))
    assert np.array_equal(np.sort(p), np.arange(len(boxb.nodes)))


def _C(mesh, options):
    cases = solve_unit_loads(mesh, E, NU, options)
    return cases, compliance_from_cases(mesh, cases).raw


def _scaled(A, B):
    """max |A − B| scaled by sqrt(C_ii C_jj): each term relative to its natural size."""
    d = np.sqrt(np.abs(np.diag(B)))
    return float(np.abs((A - B) / np.outer(d, d)).max())


def test_pmg_equals_direct_on_the_block_model(boxb):
    """Same compliance as the direct solver.  The bound, 1e-6 of each term's scale, is the direct
    solve's own round-off on the 1e4-stiff block (its residual is ~1e-5), not the CG tolerance:
    the CG answer itself settles to 1e-9 (next test)."""
    pm, Cp = _C(boxb, SolveOptions(solver="pmg"))
    dr, Cd = _C(boxb, SolveOptions())
    assert pm.solver == "pmg" and 0 < pm.iterations < 40 and dr.iterations == 0
    assert _scaled(Cp, Cd) < 1e-6
    assert pm.dofs == dr.dofs


def test_pmg_equals_direct_on_a_curved_tube():
    """Curved P2 elements (mid-edge nodes on the cylinder): the P1 coarse level is then only close
    to Galerkin, which may cost iterations but not accuracy (bound: 1e-8 of each term, the CG
    tolerance's effect on C; no stiff block here, so the direct solve is accurate to ~1e-12)."""
    mesh = generate(TUBE, PIPE, MeshOptions(3.0))
    pm, Cp = _C(mesh, SolveOptions(reference="distributing", solver="pmg"))
    _, Cd = _C(mesh, SolveOptions(reference="distributing"))
    assert pm.iterations < 60
    assert _scaled(Cp, Cd) < 1e-8


def _block_unit_loads(mesh):
    """The block reference's element moduli (1e4-stiff block), its DOFs ``d``, the wrench-to-load
    operator ``G`` and the six unit loads ``F = Gᵀ`` on those DOFs (one column per wrench)."""
    Ee = np.where(mesh.region == 1, E * 1e4, E)
    ids, G = reference_operator(mesh, "block")
    d = (3 * ids[:, None] + np.arange(3)).ravel()
    F = np.zeros((3 * len(mesh.nodes), 6))
    F[d] = G.T
    return Ee, d, G, F


def test_compliance_settles_long_before_the_default_tolerance(boxb):
    """The default rtol is safe: C at rtol = 1e-4 already agrees with C at 1e-11 to 3e-8 of each
    term, and at the default to 1e-10 (the compliance error is quadratic in the energy-norm error of
    the solution); both far below the 1e-3 discretisation error of a practical mesh."""
    Ee, d, G, F = _block_unit_loads(boxb)
    Cs = {}
    for rtol in (1e-4, multigrid.DEFAULT_RTOL, 1e-11):
        u, info = multigrid.solve(boxb.nodes, boxb.elements, Ee, NU, boxb.clamp_nodes, F,
                                  coarse_solver="scipy", rtol=rtol)
        assert info.history[-1] < rtol and len(info.history) == info.iterations
        Cs[rtol] = G @ u[d]
    assert _scaled(Cs[1e-4], Cs[1e-11]) < 3e-8
    assert _scaled(Cs[multigrid.DEFAULT_RTOL], Cs[1e-11]) < 1e-10
    assert np.all(u[(3 * boxb.clamp_nodes[:, None] + np.arange(3)).ravel()] == 0.0)


def test_single_precision_v_cycle_keeps_the_double_answer(boxb):
    """The float32 V-cycle (dtype=np.float32) preconditions a double CG: its compliance equals the
    direct solve's to 1e-6 of each term (the direct solve's own round-off floor on the 1e4-stiff
    block, as above) and the float64 V-cycle's to 1e-7 (measured 1.6e-8: the single-precision
    cycle is not exactly symmetric, so CG stops with the accuracy of a double CG at rtol ~1e-4,
    whose C error is 3e-8 by the next test); the block product in single precision matches scipy's double product to
    float32 round-off (1e-6 of the result's scale)."""
    Ee, d, G, F = _block_unit_loads(boxb)
    C = {}
    for dt in (np.float64, np.float32):
        u, info = multigrid.solve(boxb.nodes, boxb.elements, Ee, NU, boxb.clamp_nodes, F,
                                  coarse_solver="scipy", dtype=dt)
        assert u.dtype == np.float64 and info.history[-1] < multigrid.DEFAULT_RTOL
        C[dt] = G @ u[d]
    _, Cd = _C(boxb, SolveOptions())
    assert _scaled(C[np.float32], Cd) < 1e-6
    assert _scaled(C[np.float32], C[np.float64]) < 1e-7
    K = assemble_blocks(boxb.nodes, boxb.elements, E, NU)
    K32 = K.astype(np.float32)
    X = np.random.default_rng(1).standard_normal((K.shape[0], 6))
    ref = K.tocsr() @ X
    Y = multigrid.block_matmul(K32, X.astype(np.float32))
    assert Y.dtype == np.float32 and np.abs(Y - ref).max() < 1e-6 * np.abs(ref).max()


@pytest.fixture(scope="module")
def pipeb():
    """The 60×12×8 tube (2 mm wall) at 3 mm with its 1e4-stiff block: 14.7 k DOF, curved elements."""
    return generate(TUBE, PIPE, MeshOptions(3.0), block=block_options(TUBE, PIPE, "block"))


def _scaled_operator(mesh):
    """The fine level of the blocked mesh as the solver builds it, ``D⁻¹`` and λ_max of ``D⁻¹K`` by
    ARPACK (eigsh on the similar ``D^-1/2 K D^-1/2``, tol 1e-10) with its eigenvector of ``D⁻¹K``."""
    import scipy.sparse.linalg as sla

    Ee, *_ = _block_unit_loads(mesh)
    free, order, fine = _numbering(mesh)
    K = assemble_blocks(mesh.nodes, mesh.elements, Ee, NU, numbering=fine)
    dinv = 1.0 / K.diagonal()
    s, Kc = np.sqrt(dinv), K.tocsr()
    op = sla.LinearOperator(K.shape, matvec=lambda v: s * (Kc @ (s * v)), dtype=float)
    lam, y = sla.eigsh(op, k=1, which="LA", tol=1e-10)
    return K, dinv, float(lam[0]), s * y[:, 0]


def test_lanczos_bounds_lambda_max_where_ten_power_steps_fell_short(pipeb):
    """The estimate the smoother is built on, against ARPACK's λ_max of D⁻¹K.  The former estimate
    (10 power steps from a uniform random start, re-done here) is 0.89 of λ_max on this small
    blocked tube (0.85 at 186 k DOF and 0.82 at 1.05 M on the 300×20×16 tube, where the degree-4
    Chebyshev interval's top, then 1.1 × it, fell below λ_max and the V-cycle went indefinite):
    that interval missed the spectrum's top.  The Lanczos bound θ + r must reach λ_max·(1 − 1e-3)
    (measured 1.006 λ_max; the smoother keeps contracting for estimates down to 0.885 λ_max, so
    1e-3 is a tight check that the old estimate fails by 10 %) and not overshoot by more than 5 %
    (a wider interval smooths less); the Ritz value θ itself never exceeds λ_max (interlacing:
    1e-8, ARPACK's accuracy)."""
    K, dinv, lam, _ = _scaled_operator(pipeb)
    v = np.random.default_rng(0).random((K.shape[0], 6))
    for _ in range(10):
        w = dinv[:, None] * multigrid.block_matmul(K, v)
        nw = np.linalg.norm(w, axis=0)
        old = float(np.max(nw / np.linalg.norm(v, axis=0)))
        v = w / nw
    assert 1.1 * old < lam
    theta, bound = multigrid.lambda_max_estimate(K, dinv)
    assert theta <= lam * (1 + 1e-8)
    assert lam * (1 - 1e-3) <= bound <= 1.05 * lam


def test_lanczos_compiled_steps_equal_the_numpy_ones(pipeb, monkeypatch):
    """The fused compiled vector passes of a Lanczos step give the plain numpy and scipy
    recurrence's θ and bound (same arithmetic, another summation order: 1e-10)."""
    K, dinv, _, _ = _scaled_operator(pipeb)
    fused = multigrid.lambda_max_estimate(K, dinv)
    monkeypatch.setattr(multigrid, "AVAILABLE", False)  # numpy vectors, scipy's product
    plain = multigrid.lambda_max_estimate(K, dinv)
    assert np.allclose(fused, plain, rtol=1e-10, atol=0)


def _chebyshev_error(lam, est):
    """Closed form of the Chebyshev smoother's error factor at eigenvalue ``lam`` of D⁻¹K, for the
    interval [a, b] = CHEB_INTERVAL × est: T_k((a + b − 2λ)/(b − a)) / T_k((a + b)/(b − a))."""
    a, b = (f * est for f in multigrid.CHEB_INTERVAL)
    tk = np.polynomial.chebyshev.Chebyshev.basis(multigrid.CHEB_DEGREE)
    return float(tk((a + b - 2 * lam) / (b - a)) / tk((a + b) / (b - a)))


def test_smoother_amplifies_the_top_mode_only_when_the_interval_misses_it(pipeb):
    """The real smoother applied to K v for the top eigenvector v of D⁻¹K leaves the error
    (1 − λ p(λ)) v: its factor equals the closed-form Chebyshev value to 1e-6 (ARPACK's vector,
    tol 1e-10), is below 1 with the Lanczos estimate, and above 1 with the interval built on
    0.8 λ_max (the power estimate's ratio at 1 M DOF was 0.82; with CHEB_INTERVAL the closed form
    crosses 1 at an estimate of 1/1.13 = 0.885 λ_max)."""
    K, dinv, lam, v = _scaled_operator(pipeb)
    V = np.repeat(v[:, None], 6, axis=1)
    theta, bound = multigrid.lambda_max_estimate(K, dinv)
    for est, amplifies in ((bound, False), (0.8 * lam, True)):
        M = multigrid._Preconditioner(K, multigrid.sp.identity(K.shape[0], format="csr"), None,
                                      lambda_max=est)
        x = np.zeros_like(V)
        M._smooth(x, multigrid.block_matmul(K, V), residual=False)
        factor = float(np.linalg.norm(V[:, 0] - x[:, 0]) / np.linalg.norm(v))
        assert abs(factor - abs(_chebyshev_error(lam, est))) < 1e-6
        assert (factor > 1.0) == amplifies


@pytest.mark.slow
def test_pmg_with_the_stiff_block_equals_direct_on_a_thin_tube(pipeb):
    """Curved 2 mm wall, one or two elements through it, 1e4-stiff block: each compliance term within
    1e-6 of its scale of SuperLU's (measured 3e-8; 1e-6 is the direct solve's own round-off floor
    with the block, as on the box above).  Iterations: 22 measured (45 with the edge-mean
    prolongation, which loses the block's rigid motions on curved edges); bound 30."""
    pm, Cp = _C(pipeb, SolveOptions(solver="pmg"))
    _, Cd = _C(pipeb, SolveOptions(solver="scipy"))
    assert pm.solver == "pmg" and 0 < pm.iterations < 30
    assert _scaled(Cp, Cd) < 1e-6


def test_cg_stops_at_once_on_an_indefinite_v_cycle(boxb, monkeypatch):
    """An interval built on 0.5 λ_max (on purpose) makes the smoother, hence the V-cycle,
    indefinite: pcg raises at the first rᵀM r ≤ 0 (measured: iteration 1; at 0.8 λ_max iteration 2)
    naming the solver and the alternatives, long before maxiter; ``auto`` then warns and solves
    directly (the answer: a direct one's, within the block's 1e-6 round-off floor of SuperLU's).  A plain residual threshold would be wrong: the healthy
    run on this mesh passes a relative residual of 31 after its first iteration (the 190 k-DOF bar
    1.7e3–1.1e4), checked here with the Lanczos estimate (> 10)."""
    from linkfea import solve
    from linkfea.solve import SolverWarning

    true = multigrid.lambda_max_estimate
    Ee, d, G, F = _block_unit_loads(boxb)
    _, info = multigrid.solve(boxb.nodes, boxb.elements, Ee, NU, boxb.clamp_nodes, F, coarse_solver="scipy")
    assert max(info.history) > 10 and info.history[-1] < multigrid.DEFAULT_RTOL
    monkeypatch.setattr(multigrid, "lambda_max_estimate",
                        lambda K, dinv, **kw: tuple(0.5 * t for t in true(K, dinv, **kw)))
    with pytest.raises(SolverError, match=r"pmg CG broke down at iteration \d+: r'Mr .* not positive "
                       r"definite.*--solver amg") as ei:
        multigrid.solve(boxb.nodes, boxb.elements, Ee, NU, boxb.clamp_nodes, F, coarse_solver="scipy")
    assert int(str(ei.value).split("iteration ")[1].split(":")[0]) < 10
    monkeypatch.setattr(solve, "PMG_AUTO_DOFS", 0)
    monkeypatch.setattr(solve, "AMG_AUTO_ACROSS", 0.0)
    with pytest.warns(SolverWarning, match="broke down.*solving directly"):
        cases = solve_unit_loads(boxb, E, NU, SolveOptions())
    assert cases.solver not in ("pmg", "amg") and cases.iterations == 0
    _, Cd = _C(boxb, SolveOptions(solver="scipy"))
    assert _scaled(compliance_from_cases(boxb, cases).raw, Cd) < 1e-6  # PARDISO vs SuperLU: the block's floor


def test_non_convergence_is_an_error(boxb):
    nn = len(boxb.nodes)
    F = np.zeros((3 * nn, 6))
    F[3 * boxb.reference_nodes + 2] = 1.0
    with pytest.raises(SolverError, match="did not converge.*after 2 iterations"):
        multigrid.solve(boxb.nodes, boxb.elements, E, NU, boxb.clamp_nodes, F, coarse_solver="scipy",
                        maxiter=2)


def test_auto_takes_pmg_above_the_threshold(boxb, monkeypatch):
    from linkfea import solve

    assert solve_unit_loads(boxb, E, NU, SolveOptions()).solver != "pmg"  # small: direct
    monkeypatch.setattr(solve, "PMG_AUTO_DOFS", 0)
    monkeypatch.setattr(solve, "AMG_AUTO_ACROSS", 0.0)  # never "too thin": pmg
    cases = solve_unit_loads(boxb, E, NU, SolveOptions())
    assert cases.solver == "pmg" and cases.choice["rule"].startswith("pmg: ")
    assert cases.choice["coarse"] == solve.PMG_COARSE == "p1"  # the default coarse level, recorded
    assert solve_unit_loads(boxb, E, NU, SolveOptions(reference="rigid")).solver not in ("pmg", "amg")


def test_auto_falls_back_to_direct_when_cg_stalls(boxb, monkeypatch):
    """A CG that does not converge under ``auto`` warns (with the figure) and solves directly;
    asked for by name, it is an error."""
    from linkfea import solve
    from linkfea.solve import SolverWarning

    monkeypatch.setattr(solve, "PMG_AUTO_DOFS", 0)
    monkeypatch.setattr(solve, "AMG_AUTO_ACROSS", 0.0)
    monkeypatch.setattr(multigrid, "DEFAULT_MAXITER", 2)
    with pytest.warns(SolverWarning, match=r"did not converge: relative residual .* solving directly"):
        cases = solve_unit_loads(boxb, E, NU, SolveOptions())
    assert cases.solver != "pmg" and cases.iterations == 0
    with pytest.raises(SolverError, match="did not converge"):
        solve_unit_loads(boxb, E, NU, SolveOptions(solver="pmg"))


@pytest.mark.parametrize("what", ["rigid", "order1"])
def test_pmg_refuses_what_it_cannot_solve(boxb, what):
    if what == "rigid":
        mesh, opts, match = boxb, SolveOptions(reference="rigid", solver="pmg"), "rigid"
    else:
        mesh = generate(BOX, SMALL, MeshOptions(4.0, order=1), block=block_options(BOX, SMALL, "block"))
        opts, match = SolveOptions(solver="pmg"), "second-order"
    with pytest.raises(InputError, match=match) as ei:
        solve_unit_loads(mesh, E, NU, opts)
    assert ei.value.field == "solve.solver"


def test_characterise_records_the_multigrid_solve(tmp_path):
    """Through the public API: the provenance names the solver and its iterations, and the JSON
    (strict) carries them; the cache key is that of the requested solver."""
    import json

    from linkfea.characterise import characterise
    from linkfea.spec import spec_from_dict

    spec = spec_from_dict({"link": {"family": "box", **SMALL}, "material": {"name": "steel"},
                           "mesh": {"size": 3.0, "order": 2}, "reference": {"model": "block"}},
                          source="small.toml")
    res = characterise(spec, solver="pmg", cache=tmp_path)
    assert res.provenance["solver"] == "pmg" and res.provenance["iterations"] > 0
    assert json.loads(res.to_json())["provenance"]["iterations"] == res.provenance["iterations"]
    again = characterise(spec, solver="pmg", cache=tmp_path)
    assert again.cached and np.array_equal(again.compliance, res.compliance)


@pytest.fixture(scope="module")
def forearm():
    """The bundled Delta forearm bar (geometry/delta_forearm.toml: 500 mm, 10×10 section, eyes with
    8 mm bores, curved elements around them) at its own 4 mm mesh with the 1e4-stiff block in the
    far eye: 37 k DOF."""
    spec = load_link(Path(__file__).resolve().parents[1] / "geometry" / "delta_forearm.toml")
    fam = shapes.family(spec.family)
    return generate(fam, dict(spec.params), spec.mesh,
                    block=block_options(fam, spec.params, "block", spec.reference.block_thickness))


def _refined_direct(mesh, Ee, F, steps=3):
    """A direct solve polished by ``steps`` rounds of iterative refinement with the residual formed
    in extended precision (``np.longdouble``, 64-bit mantissa on x86-64) and the solution kept in
    it (Wilkinson's mixed-precision refinement).  With the 1e4-stiff block a plain double solve's
    compliance is off by up to 2.7e-5 of a term (PARDISO; SuperLU 6.9e-6), and a residual formed
    in double cannot do better (its own round-off, eps·|K||x|, is ~5e-3 of ‖b‖ here); refined this
    way PARDISO and SuperLU agree to 9.5e-9.  Returns the displacements and the extended-precision
    relative residual."""
    from linkfea.solve.direct import factorise, pick_solver

    nn = len(mesh.nodes)
    keep = np.ones(nn, bool)
    keep[mesh.clamp_nodes] = False
    numbering = np.where(keep, np.cumsum(keep) - 1, -1)
    U = assemble_upper(mesh.nodes, mesh.elements, Ee, NU, numbering=numbering).tocsr()
    U.sort_indices()
    K = full_from_upper(U).tocsr()
    K.sort_indices()
    free = (3 * np.flatnonzero(keep)[:, None] + np.arange(3)).ravel()
    b = F[free]
    ld = np.longdouble
    Kd = K.data.astype(ld)

    def residual(x):
        R = np.empty(x.shape, ld)
        for j in range(x.shape[1]):
            R[:, j] = b[:, j].astype(ld) - np.add.reduceat(Kd * x[K.indices, j], K.indptr[:-1])
        return R

    solve = factorise(U, pick_solver("auto"))
    x = np.asarray(solve(b)).reshape(b.shape).astype(ld)
    for _ in range(steps):
        x += np.asarray(solve(residual(x).astype(np.float64))).reshape(b.shape)
    res = float(np.abs(residual(x)).max() / np.abs(b).max())
    if hasattr(solve, "release"):
        solve.release()
    u = np.zeros_like(F)
    u[free] = x.astype(np.float64)
    return u, res


@pytest.mark.slow
@pytest.mark.skipif(np.finfo(np.longdouble).eps > 1e-18, reason="no extended precision here")
def test_pmg_equals_a_refined_direct_solve_on_the_forearm(forearm):
    """The eyed link that needed the most iterations (46 at this size with the former single-tet
    prolongation; 177 k DOF: 41, against the bar's 12).  Reference: the refined direct solve above
    (its extended-precision residual checked < 1e-5 of ‖b‖, measured 1e-6).  pmg's default (P1
    coarse level, stiffness-weighted prolongation) and ``coarse="galerkin"`` both match it to 5e-5
    of each term's scale (measured 7.5e-6 and 9.2e-6; the bound is the double-precision floor
    shared with the direct solvers above, 6.9e-6–2.7e-5, not the CG tolerance: CG's recurrence
    residual keeps falling while the true one stays at that floor, rtol 1e-11 gives the same C).
    Iterations: 17 measured for both (bound 22, +30 %: the smoother's interval comes from a
    random-start Lanczos bound; the bar takes 12–13)."""
    Ee, d, G, F = _block_unit_loads(forearm)
    ur, res = _refined_direct(forearm, Ee, F)
    assert res < 1e-5
    Cr = G @ ur[d]
    for coarse in ("p1", "galerkin"):
        u, info = multigrid.solve(forearm.nodes, forearm.elements, Ee, NU, forearm.clamp_nodes, F,
                                  coarse_solver="scipy", coarse=coarse)
        assert _scaled(G @ u[d], Cr) < 5e-5, coarse
        assert info.iterations <= 22, coarse
