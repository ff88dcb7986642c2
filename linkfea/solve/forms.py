"""scikit-fem path of the solve stage: general (anisotropic, per-region, user-defined) materials.

The mesh, element and basis are scikit-fem's: the gmsh mesh goes through :mod:`meshio` into
``MeshTet2`` (curved second-order elements, isoparametric) or ``MeshTet`` (straight-sided ones:
an affine map, exact with the degree-2 rule), the element is ``ElementVector(ElementTetP2())``
(or P1) and :func:`basis` a :class:`skfem.Basis` over the elements of one region.  The stiffness
of a linear elastic material is the scikit-fem ``BilinearForm`` :data:`anisotropic_elasticity`,
``a(u, v) = ∫ ε(v) : C(x) : ε(u) dV`` with the 6×6 elasticity matrix ``C`` (Voigt 11, 22, 33, 23,
13, 12, engineering shear strains) given per quadrature point in the link frame
(:func:`stiffness_field`: the material's constants rotated from its axes, fixed or cylindrical).

:func:`assemble_regions` builds the upper triangle of the global matrix in linkfea's DOF numbering
(``3 p + i``), region by region: isotropic regions by the fast kernel
(:func:`linkfea.solve.elasticity.assemble_upper`), anisotropic ones by
:func:`compiled_region_matrix` (the same form on scikit-fem's scalar basis: its quadrature, mapping
and gradients, evaluated and gathered by compiled kernels of :mod:`linkfea.solve.assembly`; without
numba by the batched numpy :func:`upper_in_linkfea_numbering`; tests check both equal to
``skfem.asm(anisotropic_elasticity, ...)``), and a user's own scikit-fem ``BilinearForm`` by
``skfem.asm``.  Curved elements get :class:`CachedIsoparametric`, scikit-fem's isoparametric mapping
with its Jacobian evaluated once.  The direct solvers take the result as they take the fast kernel's.

Units: mm, MPa; the matrix is N/mm.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import scipy.sparse as sp
from skfem import Basis, BilinearForm, ElementTetP1, ElementTetP2, ElementVector, MeshTet2, asm
from skfem.generic_utils import hash_args
from skfem.helpers import sym_grad
from skfem.io.meshio import from_meshio
from skfem.mapping import MappingIsoparametric

from ..errors import InputError, SolverError
from ..materials import RegionLaw, rotate_stiffness
from .elasticity import _compiled, affine_elements, assemble_upper

#: Quadrature degree of the scikit-fem basis: 2 is exact for P2 (and P1) stiffness on straight-sided
#: elements; curved P2 elements get 5 (like the fast kernel's 14-point rule; their integrand is rational).
INTORDER_AFFINE = 2
INTORDER_CURVED = 5
#: Elements per chunk of :func:`assemble_elasticity` (bounds its temporary arrays to ~100 MB).
CHUNK = 2048
# --- mesh and basis ---------------------------------------------------------------------------

def skfem_mesh(nodes, elements):
    """The scikit-fem mesh of linkfea's ``nodes``/``elements`` (gmsh tet10 or tet4 order), via meshio.

    Returns ``(mesh, order)``: ``MeshTet2`` when some P2 element is curved, else ``MeshTet`` on the
    vertices (P2 DOFs on its edges).
    """
    import meshio  # lazy: only on the scikit-fem path

    from ..mesh import GMSH_TO_VTK_TET10  # lazy: linkfea.mesh imports this package

    X = np.asarray(nodes, float)
    el = np.asarray(elements, np.int64)
    order = 2 if el.shape[1] == 10 else 1
    if order == 2 and not affine_elements(X, el).all():
        used = np.unique(el)
        new = np.full(len(X), -1, np.int64)
        new[used] = np.arange(len(used))
        m = meshio.Mesh(X[used], [("tetra10", new[el][:, GMSH_TO_VTK_TET10])])
        return from_meshio(m), order
    verts = np.unique(el[:, :4])
    vid = np.full(len(X), -1, np.int64)
    vid[verts] = np.arange(len(verts))
    m = meshio.Mesh(X[verts], [("tetra", vid[el[:, :4]])])
    return from_meshio(m), order


class CachedIsoparametric(MappingIsoparametric):
    """scikit-fem's isoparametric mapping, its Jacobian evaluated once per set of quadrature points.

    :class:`skfem.mapping.MappingIsoparametric` computes each of the nine Jacobian entries by a loop
    over the element's basis functions and recomputes ``invDF`` (nine products, a determinant) for
    every basis function a :class:`~skfem.Basis` evaluates: 30 times for a vector P2 basis, ~85 % of
    the basis' construction on a curved tube.  Here the 3×3 Jacobian is one ``einsum`` and ``J``,
    ``detDF`` and ``invDF`` are kept for the reference points ``X`` of shape (3, points) and the
    elements ``tind``; other calls (per-element points, as in ``invF``) are scikit-fem's own.  The
    numbers are scikit-fem's to round-off (``tests/test_materials.py``: 1e-12).
    """

    def _kept(self, what: str, X, tind, compute):
        store = self.__dict__.setdefault("_kept_arrays", {})
        key = (what,) + hash_args(X, tind)
        if key not in store:
            store[key] = compute()
        return store[key]

    def _jacobian(self, X, tind) -> np.ndarray:
        t = self.mesh.dofs.element_dofs if tind is None else self.mesh.dofs.element_dofs[:, tind]
        dphi = np.array([self.elem.lbasis(X, k)[1] for k in range(t.shape[0])])  # (basis, 3, points)
        return np.einsum("ike,kjq->ijeq", self.mesh.doflocs[:, t], dphi, optimize=True)  # (3, 3, e, q)

    def J(self, i, j, X, tind=None):
        if np.ndim(X) != 2:
            return super().J(i, j, X, tind)
        return self._kept("J", X, tind, lambda: self._jacobian(X, tind))[i, j]

    def detDF(self, X, tind=None, J=None):
        if J is not None or np.ndim(X) != 2:
            return super().detDF(X, tind, J)
        return self._kept("detDF", X, tind, lambda: super(CachedIsoparametric, self).detDF(X, tind))

    def invDF(self, X, tind=None):
        if np.ndim(X) != 2:
            return super().invDF(X, tind)
        return self._kept("invDF", X, tind, lambda: super(CachedIsoparametric, self).invDF(X, tind))


def basis(nodes, elements, *, subset=None, mesh_and_order=None, vector: bool = True) -> tuple[Basis, np.ndarray]:
    """A vector P2 (or P1) :class:`skfem.Basis` of the mesh over the elements ``subset`` (default all)
    and the map ``dof[k]`` from its DOF ``k`` to linkfea's DOF ``3 p + i``; with ``vector=False`` the
    scalar basis and the map from its DOF to linkfea's node ``p``.

    The DOFs are matched to linkfea's nodes by position (the basis' DOF locations; a curved
    ``MeshTet2`` keeps gmsh's mid-edge nodes), so the map does not depend on scikit-fem's numbering.
    """
    from scipy.spatial import cKDTree  # lazy: only here

    m, order = mesh_and_order or skfem_mesh(nodes, elements)
    elem = ElementTetP2() if order == 2 else ElementTetP1()
    elem = ElementVector(elem) if vector else elem
    intorder = INTORDER_CURVED if isinstance(m, MeshTet2) else INTORDER_AFFINE
    kw = {} if subset is None else {"elements": np.asarray(subset, np.int64)}
    if isinstance(m, MeshTet2):  # curved: the isoparametric map, evaluated once (CachedIsoparametric)
        kw["mapping"] = CachedIsoparametric(m, m.elem(), m.bndelem)
    b = Basis(m, elem, intorder=intorder, **kw)
    X = np.asarray(nodes, float)
    tree = cKDTree(X)
    dof = np.empty(b.N, np.int64)
    scale = np.abs(X).max() + 1.0
    for i in range(3 if vector else 1):
        ks = np.concatenate([b.nodal_dofs[i], b.edge_dofs[i]] if order == 2 else [b.nodal_dofs[i]])
        dist, node = tree.query(b.doflocs[:, ks].T)
        if dist.max() > 1e-9 * scale:
            raise SolverError("the scikit-fem DOF locations do not match the mesh nodes")
        dof[ks] = 3 * node + i if vector else node
    return b, dof


# --- the form ---------------------------------------------------------------------------------

def voigt_strain(u) -> list:
    """Engineering strains [ε11, ε22, ε33, γ23, γ13, γ12] of a vector field (scikit-fem ``u``)."""
    e = sym_grad(u)
    return [e[0, 0], e[1, 1], e[2, 2], 2 * e[1, 2], 2 * e[0, 2], 2 * e[0, 1]]


@BilinearForm
def anisotropic_elasticity(u, v, w):
    """``ε(v) : C : ε(u)`` with ``w.C`` the (6, 6, elements, points) elasticity matrix in the global
    frame (Voigt, engineering shear strains), MPa."""
    C = np.asarray(w.C)
    eu, ev = voigt_strain(u), voigt_strain(v)
    out = 0.0
    for I in range(6):
        s = C[I, 0] * eu[0]
        for J in range(1, 6):
            s = s + C[I, J] * eu[J]
        out = out + s * ev[I]
    return out


def stiffness_field(b: Basis, law: RegionLaw) -> np.ndarray:
    """The region's elasticity matrix at the quadrature points of ``b``: (6, 6, elements, points) for
    cylindrical axes, else (6, 6, 1, 1) (constant), MPa, link frame."""
    C = law.material.stiffness()
    axes = law.axes
    if isinstance(axes, str) and axes == "link":
        return C[:, :, None, None]
    if not isinstance(axes, str):
        return rotate_stiffness(C, np.asarray(axes, float))[:, :, None, None]
    x = b.mapping.F(b.X, tind=b.tind)  # (3, elements, points), mm: the basis' own elements
    r = np.hypot(x[1], x[2])
    if np.any(r < 1e-9 * (np.abs(x).max() + 1.0)):
        raise InputError("cylindrical material axes need the region off the link's x axis (r > 0); "
                         "use axes = \"link\" for a solid rod", field="material.axes")
    return cylindrical_stiffness(C, np.arctan2(x[2], x[1]))


def cylindrical_axes(phi) -> np.ndarray:
    """Material axes (..., 3 link, 3 material) at angles ``phi`` (rad) about the link's x axis: 1 = x,
    3 = radial ``(0, cos φ, sin φ)``, 2 = hoop ``3 × 1``, so that ``1 × 2 = 3``."""
    c, s = np.cos(phi), np.sin(phi)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, s, -c], -1), np.stack([z, c, s], -1)], -1)


def cylindrical_stiffness(C, phi) -> np.ndarray:
    """``C`` (material axes) rotated to the cylindrical axes at angles ``phi``: (6, 6) + phi.shape, MPa.

    The Bond matrix is quadratic in the rotation, whose entries are 0, 1, cos φ or sin φ, so every
    entry of the rotated matrix is a trigonometric polynomial of degree 4 in φ: nine rotations at
    equally spaced angles determine it exactly (to round-off; ``tests/test_materials.py`` holds it to
    the point-by-point rotation at 1e-13), and its value at every quadrature point is then one matrix
    product instead of a 6×6 rotation per point.
    """
    phi = np.asarray(phi, float)
    k = np.arange(1, 5)
    s = 2 * np.pi * np.arange(9) / 9

    def harmonics(a):
        a = np.asarray(a, float)[..., None] * k
        return np.concatenate([np.ones(a.shape[:-1] + (1,)), np.cos(a), np.sin(a)], -1)  # (..., 9)

    samples = rotate_stiffness(C, cylindrical_axes(s)).reshape(9, 36)
    coef = np.linalg.solve(harmonics(s), samples)  # (9 harmonics, 36 entries)
    out = harmonics(phi.ravel()) @ coef  # (points, 36)
    return np.moveaxis(out.reshape(phi.shape + (6, 6)), (-2, -1), (0, 1))


def _strain_matrices(b: Basis, sl: slice) -> np.ndarray:
    """Voigt strains of the local basis functions on the elements ``sl``: (elements, points, 6, local DOFs)."""
    n = len(b.basis)
    B = np.empty((n, 6) + b.dx[sl].shape)
    for k, phi in enumerate(b.basis):
        g = phi[0].grad[:, :, sl]  # (3, 3, e, q): ∂u_i/∂x_j
        B[k, 0], B[k, 1], B[k, 2] = g[0, 0], g[1, 1], g[2, 2]
        B[k, 3] = g[1, 2] + g[2, 1]
        B[k, 4] = g[0, 2] + g[2, 0]
        B[k, 5] = g[0, 1] + g[1, 0]
    return B.transpose(2, 3, 1, 0)


def element_matrices(b: Basis, C: np.ndarray, *, chunk: int = CHUNK):
    """Yield ``(elements slice, Ke (e, n, n))``: the form's element matrices, chunk by chunk
    (per quadrature point ``Bᵀ C B`` by batched matrix products), N/mm."""
    nel, nq = b.nelems, b.X.shape[1]
    n = len(b.basis)
    for s in range(0, nel, chunk):
        sl = slice(s, min(s + chunk, nel))
        B = _strain_matrices(b, sl)  # (e, q, 6, n)
        e = B.shape[0]
        Cs = C[:, :, sl] if C.shape[2] > 1 else C
        Cq = np.broadcast_to(np.moveaxis(Cs, (0, 1), (-2, -1)), (e, nq, 6, 6))
        CB = np.matmul(Cq, B) * b.dx[sl][:, :, None, None]
        yield sl, np.matmul(B.reshape(e, nq * 6, n).transpose(0, 2, 1), CB.reshape(e, nq * 6, n))


def assemble_elasticity(b: Basis, C: np.ndarray, *, chunk: int = CHUNK) -> sp.csr_matrix:
    """``asm(anisotropic_elasticity, b, C=C)`` by :func:`element_matrices`: the same matrix, in
    scikit-fem's numbering (tests check it against ``asm``)."""
    n = len(b.basis)
    rows, cols, vals = [], [], []
    for sl, Ke in element_matrices(b, C, chunk=chunk):
        ed = b.element_dofs[:, sl].T  # (e, n)
        rows.append(np.repeat(ed, n, axis=1).ravel())
        cols.append(np.tile(ed, (1, n)).ravel())
        vals.append(Ke.ravel())
    K = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(b.N, b.N))
    return K.tocsr()


def upper_in_linkfea_numbering(b: Basis, C: np.ndarray, dof: np.ndarray, n_dofs: int, *,
                               chunk: int = CHUNK) -> sp.csr_matrix:
    """Upper triangle (CSR) of the form's matrix directly in linkfea's numbering: each element's
    pairs with ``dof[row] <= dof[col]`` only, one COO → CSR (duplicates summed)."""
    idx = np.int32 if n_dofs < 2**31 - 1 else np.int64
    rows, cols, vals = [], [], []
    for sl, Ke in element_matrices(b, C, chunk=chunk):
        ed = dof[b.element_dofs[:, sl].T].astype(idx)  # (e, n) linkfea DOFs
        r = np.broadcast_to(ed[:, :, None], Ke.shape)
        c = np.broadcast_to(ed[:, None, :], Ke.shape)
        keep = r <= c
        rows.append(r[keep])
        cols.append(c[keep])
        vals.append(Ke[keep])
    K = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n_dofs, n_dofs))
    return K.tocsr()


def _to_linkfea_upper(K, dof, n_dofs: int) -> sp.csr_matrix:
    """Upper triangle of ``K`` (scikit-fem numbering) in linkfea's numbering (``n_dofs`` rows)."""
    K = sp.csr_matrix(K)
    K.sum_duplicates()
    r = np.repeat(dof, np.diff(K.indptr))
    c = dof[K.indices]
    keep = r <= c
    return sp.csr_matrix((K.data[keep], (r[keep], c[keep])), shape=(n_dofs, n_dofs))


def region_matrix(nodes, elements, law: RegionLaw, *, mesh_and_order=None, subset=None) -> sp.csr_matrix:
    """Upper triangle (CSR, linkfea numbering) of the stiffness of the elements ``subset`` with ``law``.

    A user's form is assembled by ``skfem.asm``; a material law by :func:`compiled_region_matrix`
    (the same form on the scalar basis' gradients, compiled), or, without numba, by the batched
    numpy evaluation :func:`upper_in_linkfea_numbering`.
    """
    n = 3 * len(nodes)
    if law.form is not None:
        b, dof = basis(nodes, elements, subset=subset, mesh_and_order=mesh_and_order)
        return _to_linkfea_upper(asm(law.form, b, **dict(law.form_kwargs or {})), dof, n)
    if _compiled() is None:  # numba missing or broken: the numpy evaluation
        b, dof = basis(nodes, elements, subset=subset, mesh_and_order=mesh_and_order)
        return upper_in_linkfea_numbering(b, stiffness_field(b, law), dof, n)
    return compiled_region_matrix(nodes, elements, law, mesh_and_order=mesh_and_order, subset=subset)


def compiled_region_matrix(nodes, elements, law: RegionLaw, *, mesh_and_order=None, subset=None) -> sp.csr_matrix:
    """:data:`anisotropic_elasticity` on the elements ``subset`` by the compiled kernel: scikit-fem's
    scalar P2 (or P1) basis gives the gradients and weights at its quadrature points,
    :func:`linkfea.solve.assembly.general_blocks` the element blocks (both cores), and the
    isotropic kernel's node-block pattern gathers them (no global sort).  Equal to
    ``skfem.asm(anisotropic_elasticity, ...)`` on the vector basis to 1e-12 (``tests/test_materials.py``)."""
    from . import assembly  # lazy: imports numba (kernels cached on disk)

    b, node = basis(nodes, elements, subset=subset, mesh_and_order=mesh_and_order, vector=False)
    C = stiffness_field(b, law)  # (6, 6, elements or 1, points or 1)
    G = np.empty((b.nelems, b.X.shape[1], len(b.basis), 3))
    for k, phi in enumerate(b.basis):
        G[:, :, k, :] = np.moveaxis(phi[0].grad, 0, -1)
    blocks = assembly.general_blocks(G, b.dx, np.moveaxis(C, (0, 1), (-2, -1)))
    del G
    K = assembly.blocks_bsr(node[b.element_dofs.T], blocks, len(nodes))
    return assembly.upper_csr(K)


def assemble_regions(nodes, elements, element_law: np.ndarray, laws: Sequence[RegionLaw]) -> sp.csr_matrix:
    """Upper triangle (CSR, diagonal included, DOF ``3 p + i``) of the global stiffness, N/mm.

    Parameters
    ----------
    nodes : (N, 3), elements : (M, 10) or (M, 4)
        The mesh (gmsh node order).
    element_law : (M,) int
        Index into ``laws`` of each element (−1: not assembled).
    laws
        One :class:`RegionLaw` per index: isotropic ones go to the fast kernel, others to scikit-fem.
    """
    X = np.asarray(nodes, float)
    el = np.asarray(elements, np.int64)
    element_law = np.asarray(element_law)
    n = 3 * len(X)
    U = sp.csr_matrix((n, n))
    mo = None
    for k, law in enumerate(laws):
        idx = np.flatnonzero(element_law == k)
        if not len(idx):
            continue
        if law.isotropic:
            U = U + assemble_upper(X, el[idx], law.material.E, law.material.nu)
        else:
            mo = mo or skfem_mesh(X, el)
            U = U + region_matrix(X, el, law, mesh_and_order=mo, subset=idx)
    U = U.tocsr()
    U.sum_duplicates()
    U.eliminate_zeros()
    return U
