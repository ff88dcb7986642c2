"""Fit stage: small rigid motions fitted to nodal displacements, and the 6×6 compliance.

A small rigid motion about ``origin`` moves a point ``r`` by
``u = t + ω × (r − origin) = A(r) [t; ω]`` with ``A(r) = [I, −skew(r − origin)]``.
Its least-squares fit to the displacements of a redundant node set (section III.C
of Pashkevich, Chablat & Wenger) is a linear operator ``G`` (6 × 3n) with
``G A = I``: it reproduces every rigid motion exactly, and the nodal forces
``f = Gᵀ w`` are statically equivalent to the wrench ``w`` about ``origin``
(their virtual work in any rigid motion ``t`` is ``wᵀ t``).  Loading with
``Gᵀ w`` and reading with ``G`` therefore gives ``C = G K⁻¹ Gᵀ``, symmetric by
construction.  Units and frames: :mod:`linkfea.conventions`.

>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> r = rng.normal(size=(20, 3))
>>> t = np.array([1e-3, -2e-3, 5e-4, 1e-4, 3e-4, -2e-4])
>>> u = t[:3] + np.cross(t[3:], r)
>>> bool(np.allclose(fit_rigid_motion(r, u).twist[:, 0], t, rtol=1e-12, atol=0))
True
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .conventions import skew
from .errors import FitQualityWarning, GeometryError

logger = logging.getLogger(__name__)

#: Relative singular value below which a node set cannot determine a rigid motion.
RANK_TOL = 1e-9
#: Asymmetry ‖C − Cᵀ‖/‖C‖ above which a warning is raised (block/distributing are symmetric
#: by construction, so anything beyond solver round-off signals a problem).
ASYMMETRY_WARN = 1e-6
#: Relative RMS fit residual of the reference-body nodes above which a warning is raised, per
#: reference model.  ``rigid`` ties the nodes exactly (round-off only); ``block`` moves almost
#: rigidly (residual ≈ deformation of the block, ~1/stiffness_ratio); ``distributing`` leaves the
#: face free to warp (torsion warping of a bar face gives several %), so only a gross misfit warns.
RESIDUAL_WARN = {"rigid": 1e-8, "block": 1e-2, "distributing": 0.3}


@dataclass(frozen=True, eq=False)
class RigidFit:
    """Least-squares small rigid motions.

    Attributes
    ----------
    twist : (6, k)
        Fitted twists ``[dx, dy, dz, rx, ry, rz]`` (mm, rad) about ``origin``, one column per field.
    residual : (k,)
        Relative (weighted) RMS residual ``‖u − A t‖ / ‖u‖`` of each field (0 for a zero field).
    rms : (k,)
        Absolute weighted RMS residual, mm.
    singular_values : (6,)
        Of the scaled, centred design matrix (its condition shows how well the nodes determine a motion).
    origin : (3,)
        Point the twists are about, mm.
    """

    twist: np.ndarray
    residual: np.ndarray
    rms: np.ndarray
    singular_values: np.ndarray
    origin: np.ndarray

    @property
    def condition(self) -> float:
        """Condition number of the scaled design matrix."""
        return float(self.singular_values[0] / self.singular_values[-1])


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


def _shift(c, o, scale: float = 1.0) -> np.ndarray:
    """Maps ``[t_c; ω·scale]`` about point ``c`` to ``[t_o; ω]`` about ``o``."""
    T = np.eye(6)
    T[:3, 3:] = skew(np.asarray(c, float) - np.asarray(o, float)) / scale
    T[3:, 3:] /= scale
    return T


def _design(points, weights, origin):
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
    P, w, sw, c, scale, U, s, Vt = _design(points, weights, origin)
    Gs = (Vt.T / s) @ U.T * np.repeat(sw, 3)[None, :]
    return _shift(c, origin, scale) @ Gs


def fit_rigid_motion(points, displacements, *, weights=None, origin=(0.0, 0.0, 0.0)) -> RigidFit:
    """SVD least-squares fit of ``u = t + ω × (r − origin)`` to nodal displacements.

    Parameters
    ----------
    points : (n, 3) array_like
        Node positions, mm.
    displacements : (n, 3) or (k, n, 3) array_like
        One or ``k`` displacement fields, mm.
    weights : (n,) array_like, optional
        Non-negative node weights (uniform by default).
    origin : (3,) array_like
        Point the twists are expressed about, mm.

    Returns
    -------
    RigidFit

    Raises
    ------
    ValueError
        Bad shapes, or a node set that cannot determine a rigid motion (fewer than 3 points,
        collinear points).
    """
    P, w, sw, c, scale, U, s, Vt = _design(points, weights, origin)
    u = np.asarray(displacements, dtype=float)
    single = u.ndim == 2
    if single:
        u = u[None]
    if u.ndim != 3 or u.shape[1:] != P.shape:
        raise ValueError(f"displacements must have shape {P.shape} or (k, {len(P)}, 3), got {u.shape}")
    b = (u * sw[None, :, None]).reshape(len(u), -1).T  # (3n, k), weighted
    coef = Vt.T @ ((U.T @ b) / s[:, None])  # (6, k) in centred, scaled unknowns
    fitted = U @ (U.T @ b)
    res = np.linalg.norm(b - fitted, axis=0)
    norm = np.linalg.norm(b, axis=0)
    rel = np.divide(res, norm, out=np.zeros_like(res), where=norm > 0)
    rms = res / np.sqrt(w.sum())
    twist = _shift(c, origin, scale) @ coef
    return RigidFit(twist, rel, rms, s, np.asarray(origin, float))


# --- the consistent surface operator (distributing reference) --------------------------------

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
    return ids, _shift(c, origin) @ G


# --- compliance -------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Compliance:
    """The 6×6 compliance of a link about its reference point, link frame.

    Attributes
    ----------
    matrix : (6, 6)
        Symmetrised compliance ``(C + Cᵀ)/2``: mm/N, 1/N, rad/(N·mm) (:data:`linkfea.conventions.UNITS`).
    raw : (6, 6)
        As fitted; column ``k`` is the twist under unit load ``k`` (1 N or 1 N·mm).
    stiffness : (6, 6)
        ``inv(matrix)``: N/mm, N, N·mm/rad.
    quality : mapping
        ``fit_residual`` (max relative RMS residual of the reference-body nodes over the six
        cases), ``residuals`` (six values), ``asymmetry`` ‖C − Cᵀ‖_F/‖C‖_F, ``min_eigenvalue``
        (of ``matrix`` as is, mixed units), ``min_eigenvalue_scaled`` (of ``D C D`` with
        ``D = diag(1,1,1,ℓ,ℓ,ℓ)``, ℓ the link's extent, all in mm/N), ``condition``
        (2-norm condition number of ``D C D``), ``positive_definite``, ``reference``,
        ``fit_nodes`` and, for ``rigid``, ``direct_difference`` (fit vs tie, relative).
    timings : mapping
        ``fit`` seconds.
    """

    matrix: np.ndarray
    raw: np.ndarray
    stiffness: np.ndarray
    quality: Mapping[str, Any]
    timings: Mapping[str, float] = field(default_factory=dict)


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


def compliance_from_cases(mesh, cases) -> Compliance:
    """Fit the reference-body motion of each unit load case; assemble the compliance.

    Column ``k`` of ``raw`` is the twist read by :func:`reference_operator` under unit
    load ``k``; ``matrix`` is its symmetric part.  Warns :class:`FitQualityWarning`
    (with the figure) when the fit residual exceeds :data:`RESIDUAL_WARN`, when the
    asymmetry exceeds :data:`ASYMMETRY_WARN`, or when C is not positive definite.
    """
    t0 = time.perf_counter()
    ref = cases.options.reference
    u = np.asarray(cases.displacements, float)
    X = np.asarray(mesh.nodes, float)
    ids, G = reference_operator(mesh, ref)
    raw = G @ u[:, ids, :].reshape(6, -1).T
    fit = fit_rigid_motion(X[ids], u[:, ids, :])  # residual of a plain point fit, for quality
    C = 0.5 * (raw + raw.T)
    ell = float(np.ptp(X, axis=0).max())
    D = np.diag([1.0, 1, 1, ell, ell, ell])
    ev = np.linalg.eigvalsh(C)
    evs = np.linalg.eigvalsh(D @ C @ D)
    quality = {
        "reference": ref,
        "fit_nodes": int(len(ids)),
        "fit_residual": float(fit.residual.max()),
        "residuals": [float(r) for r in fit.residual],
        "asymmetry": float(np.linalg.norm(raw - raw.T) / np.linalg.norm(raw)),
        "min_eigenvalue": float(ev[0]),
        "min_eigenvalue_scaled": float(evs[0]),
        "condition": float(evs[-1] / evs[0]) if evs[0] > 0 else float("inf"),
        "positive_definite": bool(evs[0] > 0),
        "solver_residual": float(getattr(cases, "residual", float("nan"))),
    }
    if cases.compliance_direct is not None:
        Cd = np.asarray(cases.compliance_direct)
        quality["direct_difference"] = float(np.linalg.norm(raw - Cd) / np.linalg.norm(Cd))
    _warn(quality, ref)
    K = np.linalg.inv(C)
    return Compliance(C, raw, K, quality, {"fit": time.perf_counter() - t0})


def _warn(q, ref) -> None:
    lim = RESIDUAL_WARN.get(ref, 1e-2)
    if q["fit_residual"] > lim:
        warnings.warn(f"rigid-motion fit residual {q['fit_residual']:.3g} of the {ref} reference "
                      f"nodes exceeds {lim:g}", FitQualityWarning, stacklevel=3)
    if q["asymmetry"] > ASYMMETRY_WARN:
        warnings.warn(f"compliance asymmetry {q['asymmetry']:.3g} exceeds {ASYMMETRY_WARN:g}",
                      FitQualityWarning, stacklevel=3)
    if not q["positive_definite"]:
        warnings.warn(f"compliance is not positive definite (smallest scaled eigenvalue "
                      f"{q['min_eigenvalue_scaled']:.3g} mm/N)", FitQualityWarning, stacklevel=3)
