"""The reference body: the pseudo-rigid end of a link that carries its six unit loads.

The compliance of a link is read at its reference point (the far joint centre) through a
body attached to the ``reference`` surfaces of the family.  Three models
(:data:`REFERENCE_MODELS`):

``block``
    the paper's pseudo-rigid body: an auxiliary block of thickness :func:`default_block_thickness`
    meshed conformally with the link, its elements ``stiffness_ratio`` times stiffer
    (:func:`element_moduli`).  Loaded by ``f = Gᵀ w`` and read by ``G``, the least-squares
    rigid-fit operator of all block nodes (:func:`reference_operator`), so ``C = G K⁻¹ Gᵀ``.
``rigid``
    exact kinematic tie ``u_i = A(x_i) u_r`` of the reference (and block) nodes to a 6-dof
    reference point (:func:`rigid_tie`); the unit wrench acts on ``u_r``.
``distributing``
    RBE3-like: ``f = Gᵀ w`` with ``G`` the L2 rigid projection of the reference faces
    (:func:`surface_operator`), no added stiffness; read by the same ``G``.

A small rigid motion about ``origin`` moves a point ``r`` by ``u = t + ω × (r − origin) =
A(r) [t; ω]`` with ``A(r) = [I, −skew(r − origin)]`` (:func:`rigid_basis`).  Its least-squares
fit to a redundant node set (section III.C of Pashkevich, Chablat & Wenger) is a linear
operator ``G`` (6 × 3n, :func:`fit_operator`) with ``G A = I``; the nodal forces ``Gᵀ w`` are
statically equivalent to the wrench ``w`` about ``origin``.  This module holds every choice,
default and check of the reference body; the spec, the study files, the mesh and the solve
stage import them from here.  Units and frames: :mod:`linkfea.conventions`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .conventions import skew
from .bounds import LENGTH_MAX, LENGTH_MIN, RATIO_MAX, RATIO_MIN
from .errors import GeometryError, InputError, check_number

#: Reference-body models.
REFERENCE_MODELS = ("block", "rigid", "distributing")
#: The model a link gets unless it says otherwise.
DEFAULT_REFERENCE = "block"
#: Default modulus ratio block/link.  tests/test_fea_validation.py shows block → rigid as the ratio
#: grows (relative difference ~ 1/ratio down to ~1e-5) while conditioning limits it from ~1e6 on
#: (measurements.md: 1e6 → 1.5e-4, 1e8 → 3.7 %); 1e4 sits in the safe window 1e3–1e4.
DEFAULT_STIFFNESS_RATIO = 1.0e4
#: Block thickness when the family gives no ``default_block_thickness(params)`` and has none of
#: ``width``, ``height``, ``outer_diameter``, mm.
FALLBACK_BLOCK_THICKNESS = 10.0
#: Relative singular value below which a node set cannot determine a rigid motion.
RANK_TOL = 1e-9


@dataclass(frozen=True)
class BlockOptions:
    """The auxiliary pseudo-rigid body: its thickness away from the reference surface, mm."""

    thickness: float


# --- choices and checks ------------------------------------------------------------------------

def check_model(model: Any, *, source: str | None = None, field: str = "reference.model") -> str:
    """``model`` if it is one of :data:`REFERENCE_MODELS`, else :class:`InputError`."""
    if not isinstance(model, str) or model not in REFERENCE_MODELS:
        raise InputError(f"{model!r}: must be one of {', '.join(REFERENCE_MODELS)}", source=source, field=field)
    return model


def check_stiffness_ratio(ratio: Any, *, source: str | None = None,
                          field: str = "reference.stiffness_ratio") -> float:
    """The block modulus / link modulus as a float in [``RATIO_MIN``, ``RATIO_MAX``] (the block is
    stiffer than the link; a larger ratio makes the stiffness matrix singular to rounding), else
    :class:`InputError`."""
    return check_number(ratio, source=source, field=field, unit=" (block modulus / link modulus)",
                        minimum=RATIO_MIN, exclusive=False, maximum=RATIO_MAX)


def check_block_thickness(thickness: Any, *, source: str | None = None,
                          field: str = "reference.block_thickness") -> float:
    """The block thickness (mm) as a float in (``LENGTH_MIN``, ``LENGTH_MAX``], else :class:`InputError`."""
    return check_number(thickness, source=source, field=field, unit=" (mm)", minimum=LENGTH_MIN,
                        maximum=LENGTH_MAX)


def default_block_thickness(fam, params: Mapping[str, Any]) -> float:
    """Block thickness, mm: the family's ``default_block_thickness(params)`` if it has one, else half
    the smallest of ``width``, ``height``, ``outer_diameter`` among the parameters, else
    :data:`FALLBACK_BLOCK_THICKNESS`."""
    fn = getattr(fam, "default_block_thickness", None)
    if fn is not None:
        return float(fn(params))
    dims = [float(params[k]) for k in ("width", "height", "outer_diameter") if k in params]
    return 0.5 * min(dims) if dims else FALLBACK_BLOCK_THICKNESS


def block_options(fam, params: Mapping[str, Any], model: str,
                  thickness: float | None = None) -> BlockOptions | None:
    """The :class:`BlockOptions` the mesher needs for ``model``: ``None`` unless ``model == "block"``;
    ``thickness`` (mm) or :func:`default_block_thickness`."""
    if check_model(model) != "block":
        return None
    return BlockOptions(default_block_thickness(fam, params) if thickness is None else float(thickness))


def check_mesh(mesh, model: str) -> None:
    """:class:`InputError` unless ``mesh`` fits ``model`` (a block for ``block``, none for
    ``distributing``)."""
    if model == "block" and not mesh.has_block:
        raise InputError("'block' needs a mesh generated with a pseudo-rigid block "
                         "(linkfea.reference.block_options)", field="reference.model")
    if model == "distributing" and mesh.has_block:
        raise InputError("'distributing' needs a mesh without the pseudo-rigid block",
                         field="reference.model")


# --- rigid motions -----------------------------------------------------------------------------

def rigid_basis(points, origin=(0.0, 0.0, 0.0)) -> np.ndarray:
    """``A(r)`` for each point: (n, 3, 6) with ``u = A @ [t; ω]``."""
    d = np.asarray(points, float) - np.asarray(origin, float)
    n = len(d)
    A = np.zeros((n, 3, 6))
    A[:, [0, 1, 2], [0, 1, 2]] = 1.0
    # -skew(d) = skew(-d): rows [0, dz, -dy], [-dz, 0, dx], [dy, -dx, 0]
    A[:, 0, 4], A[:, 0, 5] = d[:, 2], -d[:, 1]
    A[:, 1, 3], A[:, 1, 5] = -d[:, 2], d[:, 0]
    A[:, 2, 3], A[:, 2, 4] = d[:, 1], -d[:, 0]
    return A


def shift(c, o, scale: float = 1.0) -> np.ndarray:
    """Maps ``[t_c; ω·scale]`` about point ``c`` to ``[t_o; ω]`` about ``o``."""
    T = np.eye(6)
    T[:3, 3:] = skew(np.asarray(c, float) - np.asarray(o, float)) / scale
    T[3:, 3:] /= scale
    return T


def rigid_design(points, weights=None):
    """The scaled, centred, weighted design matrix of rigid motions of ``points`` and its SVD.

    Returns ``(P, w, sw, c, scale, U, s, Vt)``: points, weights, their square roots, weighted
    centroid, RMS radius and the thin SVD of ``A`` (unknowns ``[t_c; ω·scale]``).  ValueError for
    bad shapes or a rank-deficient node set (fewer than 3 points, collinear points).
    """
    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3), got {P.shape}")
    n = len(P)
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (n,) or np.any(w < 0) or not np.any(w > 0):
        raise ValueError(f"weights must have shape ({n},), be >= 0 and not all zero")
    c = (w @ P) / w.sum()
    scale = float(np.sqrt((w @ ((P - c) ** 2).sum(1)) / w.sum())) or 1.0
    A = rigid_basis((P - c) / scale)  # unknowns [t_c; ω·scale]
    sw = np.sqrt(w)
    Aw = (A * sw[:, None, None]).reshape(3 * n, 6)
    U, s, Vt = np.linalg.svd(Aw, full_matrices=False)
    if n < 3 or s[-1] <= RANK_TOL * s[0]:
        raise ValueError(
            f"{n} points cannot determine a rigid motion (rank-deficient: singular values "
            f"{s[-1]:.3g}/{s[0]:.3g}; are they collinear?)")
    return P, w, sw, c, scale, U, s, Vt


def fit_operator(points, *, weights=None, origin=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The (6, 3n) least-squares operator ``G``: ``twist = G @ u.ravel()`` for ``u`` of shape (n, 3).

    ``G A = I`` (rigid motions are reproduced exactly); ``Gᵀ w`` are nodal forces
    statically equivalent to the wrench ``w`` about ``origin``.
    """
    P, w, sw, c, scale, U, s, Vt = rigid_design(points, weights)
    Gs = (Vt.T / s) @ U.T * np.repeat(sw, 3)[None, :]
    return shift(c, origin, scale) @ Gs



# --- the distributing operator ---------------------------------------------------------------

#: Dunavant degree-4 rule on the reference triangle (6 points; weights sum to 1/2).
_TRI_Q = np.array([
    [0.445948490915965, 0.445948490915965, 0.111690794839005],
    [0.445948490915965, 0.108103018168070, 0.111690794839005],
    [0.108103018168070, 0.445948490915965, 0.111690794839005],
    [0.091576213509771, 0.091576213509771, 0.054975871827661],
    [0.091576213509771, 0.816847572980459, 0.054975871827661],
    [0.816847572980459, 0.091576213509771, 0.054975871827661],
])


def _tri_shape(order: int):
    xi, eta, wq = _TRI_Q[:, 0], _TRI_Q[:, 1], _TRI_Q[:, 2] / 2.0
    L = np.stack([1 - xi - eta, xi, eta], 1)  # (Q, 3)
    dL = np.array([[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]])  # (3, 2)
    if order == 1:
        return L, np.broadcast_to(dL, (len(wq), 3, 2)), wq
    N = np.empty((len(wq), 6))
    dN = np.empty((len(wq), 6, 2))
    for a in range(3):
        N[:, a] = L[:, a] * (2 * L[:, a] - 1)
        dN[:, a] = (4 * L[:, a] - 1)[:, None] * dL[a]
    for k, (a, b) in enumerate(((0, 1), (1, 2), (2, 0))):
        N[:, 3 + k] = 4 * L[:, a] * L[:, b]
        dN[:, 3 + k] = 4 * (L[:, b][:, None] * dL[a] + L[:, a][:, None] * dL[b])
    return N, dN, wq


def surface_operator(nodes, faces, *, origin=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """L2 projection of a displacement field on a surface onto rigid motions.

    ``twist = G @ u[ids].ravel()`` minimises ``∫ |u − A t|² dA`` over the triangles
    ``faces`` (3- or 6-node, gmsh order, isoparametric).  ``Gᵀ w`` is the consistent
    nodal load of the linear traction statically equivalent to ``w`` (an RBE3-like
    distributing coupling that adds no stiffness).

    Returns
    -------
    ids : (n,) int
        Nodes of the surface.
    G : (6, 3n)
    """
    X = np.asarray(nodes, float)
    F = np.asarray(faces)
    order = 2 if F.shape[1] == 6 else 1
    N, dN, wq = _tri_shape(order)
    xf = X[F]  # (nf, k, 3)
    xq = np.einsum("qa,fai->fqi", N, xf)
    tang = np.einsum("qad,fai->fqid", dN, xf)
    dA = np.linalg.norm(np.cross(tang[..., 0], tang[..., 1]), axis=-1) * wq  # (nf, Q)
    area = dA.sum()
    c = np.einsum("fq,fqi->i", dA, xq) / area
    d = xq - c
    m2 = np.einsum("fq,fqi,fqj->ij", dA, d, d)
    M = np.zeros((6, 6))
    M[:3, :3] = area * np.eye(3)
    M[3:, 3:] = np.trace(m2) * np.eye(3) - m2
    ids, inv = np.unique(F, return_inverse=True)
    inv = inv.reshape(F.shape)
    a = np.zeros(len(ids))
    s = np.zeros((len(ids), 3))
    np.add.at(a, inv, np.einsum("qa,fq->fa", N, dA))
    np.add.at(s, inv, np.einsum("qa,fq,fqi->fai", N, dA, d))
    Bt = np.zeros((len(ids), 6, 3))  # B_iᵀ = ∫ N_i Aᵀ dA = [a_i I; skew(s_i)]
    Bt[:, [0, 1, 2], [0, 1, 2]] = a[:, None]
    Bt[:, 3:, :] = np.stack([np.stack([np.zeros(len(ids)), -s[:, 2], s[:, 1]], 1),
                             np.stack([s[:, 2], np.zeros(len(ids)), -s[:, 0]], 1),
                             np.stack([-s[:, 1], s[:, 0], np.zeros(len(ids))], 1)], 1)
    G = np.linalg.solve(M, Bt.transpose(1, 0, 2).reshape(6, -1))
    return ids, shift(c, origin) @ G


# --- load, readout and tie ---------------------------------------------------------------------

def reference_operator(mesh, reference: str) -> tuple[np.ndarray, np.ndarray]:
    """Node ids and fit operator ``G`` (6 × 3n) of a reference model, about the link origin.

    ``block``: uniform least squares over all block nodes; ``rigid``: uniform least squares
    over the reference-surface nodes; ``distributing``: :func:`surface_operator` of the
    reference faces.
    """
    if reference == "block":
        ids = mesh.block_nodes
    elif reference == "rigid":
        ids = np.asarray(mesh.reference_nodes)
    elif reference == "distributing":
        return surface_operator(mesh.nodes, mesh.reference_faces)
    else:
        raise ValueError(f"unknown reference model {reference!r}")
    try:
        return ids, fit_operator(np.asarray(mesh.nodes)[ids])
    except ValueError as exc:
        raise GeometryError(f"the {reference} reference nodes: {exc}") from None


def unit_wrench_loads(mesh, reference: str) -> np.ndarray:
    """(3N, 6) nodal forces ``f = Gᵀ w`` of the six unit wrenches ``w = e_k`` (``block`` and
    ``distributing``: ``G`` from :func:`reference_operator`)."""
    ids, G = reference_operator(mesh, reference)
    F = np.zeros((3 * len(mesh.nodes), 6))
    F[(3 * ids[:, None] + np.arange(3)).ravel()] = G.T
    return F


def element_moduli(mesh, E: float, reference: str, stiffness_ratio: float):
    """Elements to assemble and their moduli (MPa): ``block`` stiffens region 1 by the ratio; for the
    other models the block, if any, is tied rigidly (``rigid``) and adds no stiffness."""
    region = np.asarray(mesh.region)
    if reference == "block":
        return mesh.elements, np.where(region == 1, E * stiffness_ratio, E)
    return np.asarray(mesh.elements)[region == 0], E


def rigid_tie(mesh) -> tuple[np.ndarray, np.ndarray]:
    """The ``rigid`` tie: the DOFs slaved to the reference point and ``A`` (3n × 6) with
    ``u_s = A u_r`` (reference surface nodes, and the block's if the mesh has one).

    Raises
    ------
    InputError
        The tied nodes touch the clamp.
    """
    slave = np.union1d(mesh.reference_nodes, mesh.block_nodes)
    if np.intersect1d(slave, mesh.clamp_nodes).size:
        raise InputError("the reference surface touches the clamp; cannot tie it rigidly",
                         field="reference.model")
    dofs = (3 * slave[:, None] + np.arange(3)).ravel()
    return dofs, rigid_basis(np.asarray(mesh.nodes, float)[slave]).reshape(-1, 6)
