"""Solve stage: linear elasticity of a clamped link under six unit loads on its reference body.

The stiffness matrix is assembled by a vectorised isoparametric P1/P2 tetrahedron
kernel (batched element matrices, one COO build of the upper triangle, no Python
loop over elements); scikit-fem's ``linear_elasticity`` form validates it in the
tests.  The clamp DOFs are eliminated, the matrix is factorised once (MKL PARDISO,
symmetric positive definite, when :mod:`pypardiso` imports; else CHOLMOD from
scikit-sparse; else SuperLU) and six right-hand sides are solved.

Reference models (:data:`REFERENCE_MODELS`):

``block``
    the paper's pseudo-rigid body: elements of region 1 get ``stiffness_ratio * E``; the
    load is ``f = Gᵀ w`` with ``G`` the least-squares rigid-fit operator of all block
    nodes (:func:`linkfea.fit.reference_operator`), statically equivalent to the unit
    wrench ``w`` about the reference point.  Reading with the same ``G`` gives
    ``C = G K⁻¹ Gᵀ``: symmetric by construction.
``rigid``
    exact kinematic tie ``u_i = A(x_i) u_r`` of the reference nodes (and of a block, if the
    mesh has one, which then adds no stiffness) to a 6-dof reference point, by explicit
    reduction ``u = P u_red``, ``Pᵀ K P``; the unit wrench acts on ``u_r`` and the tip twists
    are returned as ``compliance_direct``.
``distributing``
    RBE3-like: ``f = Gᵀ w`` with ``G`` the L2 rigid projection of the reference face
    (:func:`linkfea.fit.surface_operator`), no added stiffness; read by the same ``G``.

Accuracy (tests/test_fea_validation.py; 300×20×10 mm steel bar, P2): axial, bending and
coupling terms are 0.995–0.998 of Timoshenko with Cowper's shear factor at every mesh size
tried (h = 6…2 mm): the clamp stops Poisson contraction and warping at the root.  Torsion
converges as ~h³; with ``distributing`` it tends to 0.998 of Saint-Venant (root warping
restraint only); ``rigid`` and ``block`` also restrain the warping of the tip face, which
makes the bar 1.4 % stiffer in torsion (a boundary condition, not an error; it does not close
with refinement, and it vanishes for circular sections).  ``block`` differs from ``rigid`` by
~1/stiffness_ratio (7e-6 at the default 1e4, on the same mesh).

Solvers: MKL PARDISO (pypardiso; SPD mode on the upper triangle, METIS ordering on 3×3 node
blocks) is the fast path; CHOLMOD (scikit-sparse, if importable) and SuperLU (scipy, minimum
degree on AᵀA + A, symmetric mode: 5× slower at 64 k DOF, 13× and 4.7 GiB at 181 k) are the
fallbacks.  ``SolveOptions(solver="auto")`` takes the first available; ``LoadCases.solver``
says which ran.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import scipy.sparse as sp

from .errors import InputError, SolverError

logger = logging.getLogger(__name__)

REFERENCE_MODELS = ("block", "rigid", "distributing")
SOLVERS = ("auto", "pardiso", "cholmod", "scipy")

#: Default modulus ratio block/link.  tests/test_fea_validation.py shows block → rigid as the ratio
#: grows (relative difference ~ 1/ratio down to ~1e-5) while conditioning limits it from ~1e6 on
#: (measurements.md: 1e6 → 1.5e-4, 1e8 → 3.7 %); 1e4 sits in the safe window 1e3–1e4.
DEFAULT_STIFFNESS_RATIO = 1e4


@dataclass(frozen=True)
class SolveOptions:
    """How to constrain, load and solve.

    Parameters
    ----------
    reference
        One of :data:`REFERENCE_MODELS`.
    stiffness_ratio
        Block modulus / link modulus (``block`` only), > 1.
    solver
        ``"auto"`` (fastest available), ``"pardiso"``, ``"cholmod"`` or ``"scipy"``.
    """

    reference: str = "block"
    stiffness_ratio: float = DEFAULT_STIFFNESS_RATIO
    solver: str = "auto"


@dataclass(frozen=True, eq=False)
class LoadCases:
    """Displacements of the six unit load cases.

    Attributes
    ----------
    displacements : (6, N, 3)
        mm, one field per unit load Fx, Fy, Fz (1 N), Mx, My, Mz (1 N·mm) about the reference point.
    compliance_direct : (6, 6) or None
        ``rigid``: the reference point's twist columns (exact); else ``None``.
    options : SolveOptions
    dofs : int
        Free unknowns solved.
    solver : str
        Backend that ran: ``"pardiso"``, ``"cholmod"`` or ``"scipy"``.
    timings : dict
        Seconds of ``assemble``, ``constrain``, ``factorise``, ``solve``.
    residual : float
        Max relative residual ``‖K x − f‖/‖f‖`` of the six solves (of the constrained system).
        Round-off makes it ~1e-9 for ``rigid``/``distributing`` and ~1e-5 for ``block``, whose
        stiff elements dominate ‖K‖; the compliance is still accurate to ~1e-6 there
        (block → rigid test).
    """

    displacements: np.ndarray
    compliance_direct: np.ndarray | None
    options: SolveOptions
    dofs: int
    solver: str
    timings: dict = field(default_factory=dict)
    residual: float = float("nan")


# --- element kernel ---------------------------------------------------------------------------

_A, _B = 0.5854101966249685, 0.1381966011250105
#: 4-point degree-2 tetrahedron rule (exact for the P2 stiffness of straight-sided elements).
_TET_Q4 = (np.array([[_B, _B, _B], [_A, _B, _B], [_B, _A, _B], [_B, _B, _A]]), np.full(4, 1.0 / 24.0))
_TET_Q1 = (np.array([[0.25, 0.25, 0.25]]), np.array([1.0 / 6.0]))


def _tet_q14():
    """14-point degree-5 rule with positive weights (Walkington), for curved P2 elements: it
    integrates ∫∇N dV exactly on them (integrand degree 3), so the patch test holds."""
    pts, wts = [], []
    for a, w in ((0.0927352503108912, 0.01224884051939366), (0.3108859192633006, 0.01878132095300264)):
        for k in range(4):
            bary = np.full(4, a)
            bary[k] = 1.0 - 3.0 * a
            pts.append(bary[1:])
            wts.append(w)
    b = 0.0455037041256496
    for i, j in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)):
        bary = np.full(4, 0.5 - b)
        bary[[i, j]] = b
        pts.append(bary[1:])
        wts.append(0.007091003462846911)
    return np.array(pts), np.array(wts)


_TET_Q14 = _tet_q14()
_EDGES = ((0, 1), (1, 2), (0, 2), (0, 3), (2, 3), (1, 3))  # = linkfea.mesh.TET10_EDGES


def _shape_derivatives(order: int, rule):
    """Reference gradients (Q, n, 3) of the tet shape functions at the points of ``rule``."""
    pts, w = rule
    L = np.column_stack([1.0 - pts.sum(1), pts])  # (Q, 4)
    dL = np.array([[-1.0, -1, -1], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    if order == 1:
        return np.broadcast_to(dL, (len(w), 4, 3)).copy(), w
    d = np.empty((len(w), 10, 3))
    for a in range(4):
        d[:, a] = (4.0 * L[:, a] - 1.0)[:, None] * dL[a]
    for k, (a, b) in enumerate(_EDGES):
        d[:, 4 + k] = 4.0 * (L[:, b][:, None] * dL[a] + L[:, a][:, None] * dL[b])
    return d, w


def tet_gradients(nodes, elements, *, rule=None) -> tuple[np.ndarray, np.ndarray]:
    """Isoparametric shape-function gradients and weights at quadrature points.

    ``rule`` defaults to 1 point for tet4 and the 14-point degree-5 rule for tet10 (exact
    volumes of curved P2 elements, whose Jacobian determinant is cubic).

    Returns
    -------
    grad : (M, Q, n, 3)
        ∂N_a/∂x_i, 1/mm.
    wdet : (M, Q)
        Quadrature weight × |det J|, mm³ (their sum over Q is the element volume).
    """
    E = np.asarray(elements)
    order = 2 if E.shape[1] == 10 else 1
    dN, w = _shape_derivatives(order, rule or (_TET_Q14 if order == 2 else _TET_Q1))
    Xt = np.asarray(nodes, float)[E].transpose(0, 2, 1)  # (M, 3, n)
    J = np.matmul(Xt[:, None], dN[None])  # (M, Q, 3, 3), J[i, j] = ∂x_i/∂ξ_j
    det = np.linalg.det(J)
    if np.any(det == 0):
        raise SolverError("degenerate tetrahedron (zero Jacobian) in the mesh")
    grad = np.matmul(dN[None], np.linalg.inv(J))  # ∂N/∂x_i = Σ_j ∂N/∂ξ_j ∂ξ_j/∂x_i
    return grad, np.abs(det) * w


def affine_elements(nodes, elements, *, rtol: float = 1e-9) -> np.ndarray:
    """(M,) bool: straight-sided elements (tet4, or tet10 with every mid-edge node at its midpoint)."""
    E = np.asarray(elements)
    if E.shape[1] == 4:
        return np.ones(len(E), bool)
    X = np.asarray(nodes, float)
    a, b = np.array(_EDGES).T
    mid = 0.5 * (X[E[:, a]] + X[E[:, b]])
    dev = np.abs(X[E[:, 4:]] - mid).max(axis=(1, 2))
    h = np.abs(X[E[:, 1:4]] - X[E[:, :1]]).max(axis=(1, 2))
    return dev <= rtol * h


def _reference_products(order: int, pairs) -> np.ndarray:
    """``R[k l, p] = ∫_ref ∂_k N_a ∂_l N_b`` over the reference tet for the node pairs p = (a, b)."""
    dN, w = _shape_derivatives(order, _TET_Q4 if order == 2 else _TET_Q1)
    ia, ib = pairs
    return np.einsum("q,qpk,qpl->klp", w, dN[:, ia], dN[:, ib]).reshape(9, len(ia))


def element_blocks(nodes, elements, lam, mu, pairs) -> np.ndarray:
    """3×3 blocks ``K[a·, b·]`` (M, P, 3, 3) of the element stiffness for node pairs ``pairs = (ia, ib)``.

    ``K[ai, bj] = ∫ λ ∂_i N_a ∂_j N_b + μ (δ_ij ∇N_a·∇N_b + ∂_j N_a ∂_i N_b)`` (N/mm), ``lam``
    and ``mu`` (MPa) scalars or (M,) arrays.  Straight-sided elements use the exact closed
    form ``∫ ∂_i N_a ∂_j N_b = det J · Σ_kl J⁻¹_ki J⁻¹_lj R_kl[a, b]`` with constant reference
    products ``R`` (one GEMM for all elements); curved P2 elements are integrated with the
    14-point rule.
    """
    E = np.asarray(elements)
    M, n = E.shape
    order = 2 if n == 10 else 1
    lam = np.broadcast_to(np.asarray(lam, float), (M,))
    mu = np.broadcast_to(np.asarray(mu, float), (M,))
    ia, ib = pairs
    out = np.empty((M, len(ia), 3, 3))
    aff = affine_elements(nodes, E)
    X = np.asarray(nodes, float)
    if aff.any():
        idx = np.flatnonzero(aff) if not aff.all() else slice(None)
        Ev = E[idx, :4]
        J = np.stack([X[Ev[:, k]] - X[Ev[:, 0]] for k in (1, 2, 3)], axis=2)  # columns ∂x/∂ξ_k
        det = np.linalg.det(J)
        if np.any(det == 0):
            raise SolverError("degenerate tetrahedron (zero Jacobian) in the mesh")
        Ji = np.linalg.inv(J) * np.sqrt(np.abs(det))[:, None, None]
        C = np.einsum("mki,mlj->mijkl", Ji, Ji)  # (m, i, j, k, l): |det| J⁻¹_ki J⁻¹_lj
        tr = np.einsum("miikl->mkl", C)
        la, m_ = lam[idx][:, None, None, None, None], mu[idx][:, None, None, None, None]
        W = la * C + m_ * C.transpose(0, 2, 1, 3, 4)
        W += (m_[..., 0] * tr[:, None, :, :])[:, :, None] * np.eye(3)[None, :, :, None, None]
        R = _reference_products(order, pairs)
        out[idx] = (W.reshape(-1, 9) @ R).reshape(-1, 3, 3, len(ia)).transpose(0, 3, 1, 2)
    if not aff.all():
        idx = np.flatnonzero(~aff)
        grad, wdet = tet_gradients(X, E[idx])
        g = grad * np.sqrt(wdet)[:, :, None, None]
        O = np.einsum("mqpi,mqpj->mpij", g[:, :, ia], g[:, :, ib])
        tr = np.einsum("mpii->mp", O)
        la, m_ = lam[idx][:, None, None, None], mu[idx][:, None, None, None]
        out[idx] = la * O + m_ * O.transpose(0, 1, 3, 2) + m_ * tr[:, :, None, None] * np.eye(3)
    return out


def element_stiffness(nodes, elements, lam, mu) -> np.ndarray:
    """Full element matrices (M, 3n, 3n), DOFs interleaved (3a + i); see :func:`element_blocks`."""
    n = np.asarray(elements).shape[1]
    ia, ib = np.divmod(np.arange(n * n), n)
    B = element_blocks(nodes, elements, lam, mu, (ia, ib)).reshape(-1, n, n, 3, 3)
    return B.transpose(0, 1, 3, 2, 4).reshape(-1, 3 * n, 3 * n)


def lame(E, nu: float):
    """Lamé constants ``(λ, μ)`` (MPa) of Young's modulus ``E`` (MPa) and Poisson's ratio ``nu``."""
    return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))


def assemble_upper(nodes, elements, E, nu, *, chunk: int = 16384) -> sp.csr_matrix:
    """Upper triangle (CSR, diagonal included) of the global stiffness matrix, N/mm.

    ``E`` is a scalar or an (M,) array of element moduli (MPa).  DOF ``3 p + i`` is
    component ``i`` of node ``p``.  Assembled by 3×3 node blocks: the element blocks of
    the node pairs ``p <= q`` are summed by one sort of their keys and converted to CSR.
    """
    el = np.asarray(elements, dtype=np.int64)
    M, n = el.shape
    nn = len(nodes)
    Ee = np.broadcast_to(np.asarray(E, float), (M,))
    ia, ib = np.triu_indices(n)
    npair = len(ia)
    blocks = np.empty((M, npair, 3, 3))
    for s in range(0, M, chunk):
        e = slice(s, s + chunk)
        lam, mu = lame(Ee[e], nu)
        blocks[e] = element_blocks(nodes, el[e], lam, mu, (ia, ib))
    p, q = el[:, ia], el[:, ib]
    swap = p > q
    blocks[swap] = blocks[swap].transpose(0, 2, 1)  # block (q, p) = block (p, q)ᵀ
    lo = np.where(swap, q, p).ravel()
    hi = np.where(swap, p, q).ravel()
    del p, q, swap
    key = lo * nn + hi
    del lo, hi
    order = np.argsort(key)  # deterministic for a given mesh
    ks = key[order]
    del key
    new = np.r_[True, ks[1:] != ks[:-1]]
    inv = np.empty(len(ks), np.int64)
    inv[order] = np.cumsum(new) - 1  # entry -> its distinct (p, q) block
    uk = ks[new]
    del order, ks, new
    b9 = blocks.reshape(-1, 9)
    data = np.stack([np.bincount(inv, weights=b9[:, c], minlength=len(uk)) for c in range(9)], 1)
    data = data.reshape(-1, 3, 3)
    del blocks, b9, inv
    rows, cols = uk // nn, uk % nn
    diag = rows == cols
    data[diag] = np.triu(data[diag])
    indptr = np.zeros(nn + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=nn), out=indptr[1:])
    idx = np.int32 if 3 * nn < 2**31 - 1 else np.int64
    K = sp.bsr_matrix((data, cols.astype(idx), indptr.astype(idx)), shape=(3 * nn, 3 * nn)).tocsr()
    K.eliminate_zeros()
    return K


def full_from_upper(U: sp.csr_matrix) -> sp.csr_matrix:
    """The symmetric matrix whose upper triangle is ``U``."""
    return (U + sp.triu(U, 1, format="csr").T).tocsr()


# --- solvers ---------------------------------------------------------------------------------

def available_solvers() -> list[str]:
    """Solver backends importable here, fastest first."""
    out = []
    try:
        _import_pypardiso()
        out.append("pardiso")
    except Exception:  # ImportError, or mkl_rt not found
        pass
    try:
        import sksparse.cholmod  # noqa: F401
        out.append("cholmod")
    except Exception:
        pass
    out.append("scipy")
    return out


_PARDISO = None
#: PARDISO settings (1-based iparm): 1 = use these, 2 = METIS nested dissection, 24 = two-level
#: parallel factorisation, 37 = −80: detect the 3×3 node blocks (variable BSR), which halves the
#: analysis phase on elasticity matrices (3.6 → 1.5 s at 189 k DOF here).  iparm 8 stays 0: no
#: iterative refinement, so a solve is one forward/back substitution (3× faster than the defaults)
#: and G K⁻¹ Gᵀ stays symmetric to round-off (refinement steps made it asymmetric at ~5e-8).
_PARDISO_IPARM = {1: 1, 2: 2, 24: 1, 37: -80}


def _pardiso_solver():
    """A reset :class:`pypardiso.PyPardisoSolver` (SPD, hash instead of a copy of A).

    One instance per process: its constructor searches the whole environment for ``mkl_rt``
    (about 0.5 s each time).  Every factorisation ends with a full release (phase −1), after
    which PARDISO's handle may be zeroed and reused.
    """
    global _PARDISO
    pypardiso = _import_pypardiso()
    if _PARDISO is None:
        _PARDISO = _with_mkl_hint(lambda: pypardiso.PyPardisoSolver(mtype=2, size_limit_storage=0))
    ps = _PARDISO
    ps.pt[:] = 0
    ps.iparm[:] = 0
    ps.set_matrix_type(2)
    ps.size_limit_storage = 0
    ps.remove_stored_factorization()
    for k, v in _PARDISO_IPARM.items():
        ps.set_iparm(k, v)
    return ps


def _with_mkl_hint(make):
    """Call ``make()`` with ``PYPARDISO_MKL_RT`` pointing at the environment's ``libmkl_rt`` when it
    is where the ``mkl`` wheel puts it, sparing pypardiso its recursive search; env restored after."""
    import glob
    import os
    import sys

    if os.environ.get("PYPARDISO_MKL_RT"):
        return make()
    hits = sorted(glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt.so*")), key=len)
    if not hits:
        return make()
    os.environ["PYPARDISO_MKL_RT"] = hits[0]
    try:
        return make()
    finally:
        os.environ.pop("PYPARDISO_MKL_RT", None)


def _import_pypardiso():
    """``import pypardiso`` (which builds a solver at import time) with the ``mkl_rt`` hint."""
    import importlib

    return _with_mkl_hint(lambda: importlib.import_module("pypardiso"))


def _factorise(U: sp.csr_matrix, solver: str):
    """Factorise the SPD matrix with upper triangle ``U``; return ``solve(B) -> X``."""
    if solver == "pardiso":
        pypardiso = _import_pypardiso()

        # mtype 2: real symmetric positive definite, upper triangle given (about 2× faster and
        # 1.8× leaner than the default unsymmetric mode, measurements.md).  size_limit_storage=0
        # keeps a hash rather than a copy of A; the solves then call phase 33 directly, so the
        # wrapper neither copies nor re-hashes the matrix.
        ps = _pardiso_solver()
        A = U.astype(np.float64)
        A.sort_indices()
        err = pypardiso.pardiso_wrapper.PyPardisoError
        try:
            ps.factorize(A)
        except err as exc:
            raise SolverError(f"PARDISO could not factorise the stiffness matrix: {exc}") from None

        def solve(B):
            B = np.asfortranarray(B, dtype=np.float64)
            try:
                if not hasattr(ps, "_call_pardiso"):  # a future pypardiso: public API only
                    return ps.solve(A, B)
                ps.set_phase(33)
                return ps._call_pardiso(A, B)
            except err as exc:
                raise SolverError(f"PARDISO solve failed: {exc}") from None

        solve.release = lambda: ps.free_memory(everything=True)  # type: ignore[attr-defined]
        return solve
    if solver == "cholmod":
        from sksparse.cholmod import CholmodError, cholesky

        try:
            f = cholesky(full_from_upper(U).tocsc())
        except CholmodError as exc:
            raise SolverError(f"CHOLMOD could not factorise the stiffness matrix: {exc}") from None
        return lambda B: f(B)
    import scipy.sparse.linalg as sla

    try:
        lu = sla.splu(full_from_upper(U).tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                      options={"SymmetricMode": True})
    except RuntimeError as exc:
        raise SolverError(f"SuperLU could not factorise the stiffness matrix: {exc}") from None
    return lu.solve


def _pick_solver(name: str) -> str:
    avail = available_solvers()
    if name == "auto":
        return avail[0]
    if name not in SOLVERS:
        raise InputError(f"{name!r}: must be one of {', '.join(SOLVERS)}", field="solve.solver")
    if name not in avail:
        raise InputError(f"{name!r} is not available here; available: {', '.join(avail)}",
                         field="solve.solver")
    return name


# --- the stage -------------------------------------------------------------------------------

def _check(mesh, E, nu, options: SolveOptions) -> None:
    if options.reference not in REFERENCE_MODELS:
        raise InputError(f"{options.reference!r}: must be one of {', '.join(REFERENCE_MODELS)}",
                         field="reference.model")
    if not (isinstance(E, (int, float)) and math.isfinite(E) and E > 0):
        raise InputError(f"{E!r}: must be a number > 0 (MPa)", field="material.E")
    if not (isinstance(nu, (int, float)) and -1.0 < nu < 0.5):
        raise InputError(f"{nu!r}: must be in (-1, 0.5)", field="material.nu")
    r = options.stiffness_ratio
    if not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
        raise InputError(f"{r!r}: must be a number > 0", field="reference.stiffness_ratio")
    if options.reference == "block" and not mesh.has_block:
        raise InputError("'block' needs a mesh generated with a pseudo-rigid block "
                         "(linkfea.mesh.block_for)", field="reference.model")
    if options.reference == "distributing" and mesh.has_block:
        raise InputError("'distributing' needs a mesh without the pseudo-rigid block",
                         field="reference.model")


def solve_unit_loads(mesh, E: float, nu: float, options: SolveOptions = SolveOptions(), *,
                     progress: Callable[[str], None] | None = None) -> LoadCases:
    """Displacements of the clamped link under the six unit loads on its reference body.

    Parameters
    ----------
    mesh : linkfea.mesh.LinkMesh
    E, nu
        Young's modulus of the link (MPa) and Poisson's ratio.
    options
        Reference model, block stiffness ratio, solver.
    progress
        Called with the name of each stage as it starts (``"assemble"``, ``"constrain"``,
        ``"factorise"``, ``"solve"``).

    Returns
    -------
    LoadCases

    Raises
    ------
    InputError
        Bad material, options, or a mesh that does not fit the reference model.
    SolverError
        The factorisation failed (e.g. the matrix is not positive definite).
    """
    from .fit import reference_operator, rigid_basis

    _check(mesh, E, nu, options)
    solver = _pick_solver(options.solver)
    say = progress or (lambda stage: None)
    timings: dict[str, float] = {}
    X = np.asarray(mesh.nodes, float)
    nn = len(X)
    ref = options.reference

    say("assemble")
    t = time.perf_counter()
    region = np.asarray(mesh.region)
    if ref == "block":
        els, Ee = mesh.elements, np.where(region == 1, E * options.stiffness_ratio, E)
    else:  # the block, if any, is tied rigidly by 'rigid' and adds no stiffness
        els, Ee = np.asarray(mesh.elements)[region == 0], E
    U = assemble_upper(X, els, Ee, nu)
    timings["assemble"] = time.perf_counter() - t

    say("constrain")
    t = time.perf_counter()
    fixed = np.zeros(3 * nn, bool)
    fixed[(3 * np.asarray(mesh.clamp_nodes)[:, None] + np.arange(3)).ravel()] = True
    direct = None
    if ref == "rigid":
        slave_nodes = np.union1d(mesh.reference_nodes, mesh.block_nodes)
        if np.intersect1d(slave_nodes, mesh.clamp_nodes).size:
            raise InputError("the reference surface touches the clamp; cannot tie it rigidly",
                             field="reference.model")
        sdofs = (3 * slave_nodes[:, None] + np.arange(3)).ravel()
        free_mask = ~fixed
        free_mask[sdofs] = False
        free = np.flatnonzero(free_mask)
        Amat = rigid_basis(X[slave_nodes]).reshape(-1, 6)  # u_s = Amat u_r
        Uff = U[free][:, free]
        Kfs = (U[free][:, sdofs] + U[sdofs][:, free].T).tocsr()
        Uss = U[sdofs][:, sdofs]
        Kss = full_from_upper(Uss.tocsr())
        KfsA = sp.csr_matrix(Kfs @ Amat)
        Krr = Amat.T @ (Kss @ Amat)
        Kr = sp.bmat([[Uff, KfsA], [None, sp.csr_matrix(np.triu(Krr))]], format="csr")
        rhs = np.zeros((len(free) + 6, 6))
        rhs[-6:] = np.eye(6)
    else:
        free = np.flatnonzero(~fixed)
        ids, G = reference_operator(mesh, ref)
        F = np.zeros((3 * nn, 6))
        F[(3 * ids[:, None] + np.arange(3)).ravel()] = G.T  # f = Gᵀ w for w = e_k
        Kr = U[free][:, free]
        rhs = F[free]
    Kr = Kr.tocsr()
    Kr.sort_indices()
    del U
    timings["constrain"] = time.perf_counter() - t
    if np.any(np.diff(Kr.indptr) == 0):
        raise SolverError("the stiffness matrix has empty rows (nodes attached to no element)")

    say("factorise")
    t = time.perf_counter()
    solve = _factorise(Kr, solver)
    timings["factorise"] = time.perf_counter() - t

    say("solve")
    t = time.perf_counter()
    try:
        Xs = np.asarray(solve(rhs)).reshape(rhs.shape)
    finally:
        if hasattr(solve, "release"):
            solve.release()
    timings["solve"] = time.perf_counter() - t
    res = _residual(Kr, Xs, rhs)
    if not np.all(np.isfinite(Xs)):
        raise SolverError("the solution is not finite (singular stiffness matrix?)")

    u = np.zeros((6, 3 * nn))
    if ref == "rigid":
        ur = Xs[-6:]  # (6 dofs, 6 cases)
        u[:, free] = Xs[:-6].T
        u[:, sdofs] = (Amat @ ur).T
        direct = ur
    else:
        u[:, free] = Xs.T
    logger.info("solved %d DOFs with %s (%s)", len(rhs), solver,
                ", ".join(f"{k} {v:.2f} s" for k, v in timings.items()))
    return LoadCases(u.reshape(6, nn, 3), direct, options, int(len(rhs)), solver, timings, res)


def _residual(U, X, B) -> float:
    KX = U @ X + U.T @ X - U.diagonal()[:, None] * X
    nb = np.linalg.norm(B, axis=0)
    return float(np.max(np.linalg.norm(KX - B, axis=0) / np.where(nb > 0, nb, 1.0)))
