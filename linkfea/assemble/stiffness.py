"""Chain stiffness from the bordered system (eq. 11), aggregation K_m = Σ K_i, and eq. 12.

Chain stiffness (rank-aware)
    Eq. 11 reads ``[[S, J_q], [J_qᵀ, 0]] [f; δq] = [δt; 0]`` with
    ``S = J_θ K_θ⁻¹ J_θᵀ``.  Its second row says ``f ⊥ range(J_q)``.  With ``U`` an
    orthonormal basis of ``null(J_qᵀ)`` write ``f = U a``; the first row projected on
    ``U`` gives ``Uᵀ S U a = Uᵀ δt``, hence::

        K_i = U (Uᵀ S U)⁻¹ Uᵀ .

    This is the 6×6 block of the inverse of the bordered matrix wherever that is
    regular, and it stays unique when ``J_q`` loses rank (a serial singularity of
    the chain: ``U`` gains a column, the chain becomes stiffer in that direction),
    where the bordered matrix is singular.  The default route never forms ``U``: with
    ``Q`` an orthonormal basis of range(J_q) (Gram-Schmidt of the length-scaled,
    column-normalised ``J_q``, rank by a relative tolerance) and ``Π = I − QQᵀ``,
    ``K_i = (Π S Π + α QQᵀ)⁻¹ − QQᵀ/α`` for any α > 0 (the matrix is block-diagonal in
    the basis ``[U, Q]``), one batched Cholesky per posture.  The reference route
    (``method="svd"``) takes ``U`` from the SVD of ``J_q``.  At a posture where ``J_q``
    loses rank the result is the stiffness AT that posture; it is not the limit from
    neighbouring postures.

Length scale
    Twists mix mm and rad, wrenches N and N·mm.  Ranks, condition numbers and
    "soft directions" are computed on matrices whose rotational parts are scaled
    by a length ℓ (mm) so that every entry has one unit: for K_m,
    ``ℓ = sqrt(tr K_rr / tr K_tt)`` unless given, i.e. ``K_s = D K D`` with
    ``D = diag(1, 1, 1, 1/ℓ, 1/ℓ, 1/ℓ)``; directions are reported back in twist
    units (mm, rad), normalised.

Manipulator
    ``K_m = Σ K_i`` requires every chain's end point to be the same platform point,
    in the same world frame (checked).  At a parallel singularity K_m is rank
    deficient: the rank, the null twist directions and a :class:`SingularityWarning`
    are reported, ``C_m`` is the pseudo-inverse and ``null_mask`` flags the infinite
    directions.  A scaled condition number above ``cond_warn`` (default 1e6) also
    warns: the compliance is finite but large.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..conventions import PrincipalCompliances, principal_compliances
from ..errors import InputError, KinematicsError, SingularityWarning, SolverError
from .chain import trace_ratio_length
from .jacobian import CHUNK, ChainJacobian
from .smalllinalg import spd_inverse

logger = logging.getLogger(__name__)

#: Default relative singular-value tolerance for the rank of J_q.
RANK_RTOL = 1e-9
#: Default scaled condition number of K_m above which a SingularityWarning is issued.
COND_WARN = 1e6


def _T(a: np.ndarray) -> np.ndarray:
    return np.swapaxes(a, -1, -2)


def _sym(a: np.ndarray) -> np.ndarray:
    return 0.5 * (a + _T(a))


def _scale_vec(ell: np.ndarray) -> np.ndarray:
    D = np.ones(ell.shape + (6,))
    D[..., 3:] = 1.0 / ell[..., None]
    return D


def _length_from_compliance(S: np.ndarray) -> np.ndarray:
    """ℓ = sqrt(tr S_tt / tr S_rr), mm."""
    return trace_ratio_length(S[:, :3, :3], S[:, 3:, 3:])


def _length_from_stiffness(K: np.ndarray) -> np.ndarray:
    """ℓ = sqrt(tr K_rr / tr K_tt), mm."""
    return trace_ratio_length(K[:, 3:, 3:], K[:, :3, :3])


# ---------------------------------------------------------------------------------------------
# one chain
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ChainStiffness:
    """Stiffness of one chain at P postures (world frame, about the chain's end point).

    Attributes
    ----------
    K : (P, 6, 6)
        Chain stiffness, ``f = K δt`` (N/mm, N, N·mm/rad blocks); rank ``6 - rank_q`` normally.
    S : (P, 6, 6)
        Spring compliance seen at the end point, ``J_θ K_θ⁻¹ J_θᵀ``.
    rank_q : (P,) int
        Rank of ``J_q`` (length-scaled, relative tolerance).
    point : (P, 3)
        End point, mm.
    name : str
    """

    K: np.ndarray
    S: np.ndarray
    rank_q: np.ndarray
    point: np.ndarray
    name: str = ""


def spring_compliance_at_end(jac: ChainJacobian, sl: slice | None = None) -> np.ndarray:
    """``S = J_θ C_θ J_θᵀ`` (P, 6, 6) (for the postures ``sl`` if given)."""
    Jt = jac.J_theta if sl is None else jac.J_theta[sl]
    S = np.zeros((Jt.shape[0], 6, 6))
    for (_, cs), C in zip(jac.theta_blocks, jac.C_blocks):
        J = Jt[:, :, cs]
        if sl is not None and C.shape[0] > 1:
            C = C[sl]
        if cs.stop - cs.start == 1:
            S += C * (J * _T(J))                               # 1-dof spring: c J Jᵀ
        else:
            S += (J @ C) @ _T(J)
    return _sym(S)


def _null_basis_of_JqT(J_q: np.ndarray, ell: np.ndarray, rtol: float):
    """Orthonormal-in-scaled-metric basis of null(J_qᵀ) as masked columns.

    Returns (N (P, 6, 6) with zero columns where masked, mask (P, 6) bool, rank (P,)).
    The columns are wrench directions f (N, N·mm).
    """
    P, _, m = J_q.shape
    D = _scale_vec(ell)                                       # twist t = D t_s
    if m == 0:
        return np.broadcast_to(np.eye(6), (P, 6, 6)).copy(), np.ones((P, 6), bool), np.zeros(P, int)
    Js = J_q / D[:, :, None]                                  # t_s = D⁻¹ t
    nrm = np.linalg.norm(Js, axis=1, keepdims=True)
    Js = Js / np.where(nrm > 0, nrm, 1.0)
    U, s, _ = np.linalg.svd(Js, full_matrices=True)           # U (P, 6, 6), s (P, min(6, m))
    smax = s[:, :1]
    rank = (s > rtol * np.where(smax > 0, smax, 1.0)).sum(axis=1) * (smax[:, 0] > 0)
    mask = np.arange(6)[None, :] >= rank[:, None]
    # a wrench f pairs with a twist t as f·t = f_s·t_s with f_s = D f: f = D⁻¹ f_s
    N = (U / D[:, :, None]) * mask[:, None, :]
    return N, mask, rank


def _gram_schmidt(Js: np.ndarray, rtol: float):
    """Orthonormal basis of range(Js) (P, 6, m) as masked columns, twice-iterated Gram-Schmidt.

    Columns are normalised first; a column whose residual norm is <= rtol is dependent (zero)."""
    P, _, m = Js.shape
    Q = np.zeros((P, 6, m))
    rank = np.zeros(P, int)
    for j in range(m):
        v = Js[:, :, j].copy()
        n0 = np.linalg.norm(v, axis=1)
        v /= np.where(n0 > 0, n0, 1.0)[:, None]
        if j:
            for _ in range(2):
                v -= (Q[:, :, :j] @ (_T(Q[:, :, :j]) @ v[:, :, None]))[:, :, 0]
        n = np.linalg.norm(v, axis=1)
        keep = (n > rtol) & (n0 > 0)
        Q[:, :, j] = np.where(keep[:, None], v / np.where(keep, n, 1.0)[:, None], 0.0)
        rank += keep
    return Q, rank


def chain_stiffness(jac: ChainJacobian, *, rtol: float = RANK_RTOL, method: str = "projector",
                    chunk: int = CHUNK) -> ChainStiffness:
    """Rank-aware chain stiffness ``K_i = U (Uᵀ S U)⁻¹ Uᵀ`` (eq. 11).

    Parameters
    ----------
    jac
        The chain's Jacobians (:func:`~linkfea.assemble.jacobian.chain_jacobian`).
    rtol
        Relative tolerance for the rank of ``J_q`` (length-scaled, column-normalised).
    method
        ``"projector"`` (default, fast): Gram-Schmidt basis ``Q`` of range(J_q), projector
        ``Π = I − QQᵀ`` onto null(J_qᵀ), ``K = Π (Π S Π + α QQᵀ)⁻¹ Π`` (equal to
        ``U (UᵀSU)⁻¹ Uᵀ`` for any α > 0), batched Cholesky.  ``"svd"``: ``U`` from the SVD of
        J_q, rank by relative singular values (the reference route).
    chunk
        Postures per block (cache-sized; a speed setting only).

    Raises
    ------
    SolverError
        If the springs leave a constrained direction rigid (``Uᵀ S U`` singular): the chain
        would be infinitely stiff there — add a 6-dof spring to the chain.
    """
    if method not in ("projector", "svd"):
        raise InputError(f"method = {method!r}: must be 'projector' or 'svd'")
    P = jac.batch
    K, S, rank = np.empty((P, 6, 6)), np.empty((P, 6, 6)), np.empty(P, int)
    for start in range(0, P, chunk):
        sl = slice(start, min(P, start + chunk))
        K[sl], S[sl], rank[sl] = _chain_stiffness_block(jac, sl, rtol, method, start)
    return ChainStiffness(K=K, S=S, rank_q=rank, point=jac.point.copy(), name=jac.name)


def _chain_stiffness_block(jac: ChainJacobian, sl: slice, rtol: float, method: str, offset: int):
    S = spring_compliance_at_end(jac, sl)
    J_q = jac.J_q[sl]
    ell = _length_from_compliance(S)
    D = _scale_vec(ell)                                       # t = D t_s, f = D⁻¹ f_s
    if method == "projector":
        Di = 1.0 / D
        F = Di[:, :, None] * Di[:, None, :]
        Ss = S * F                                            # D⁻¹ S D⁻¹
        Q, rank = _gram_schmidt(J_q * Di[:, :, None], rtol)
        QQ = Q @ _T(Q)
        Pi = np.eye(6) - QQ
        alpha = np.trace(Ss, axis1=1, axis2=2) / 6.0
        M = Pi @ Ss @ Pi + alpha[:, None, None] * QQ
        Minv, piv, _ = spd_inverse(M)
        if np.all(piv > 1e-14):
            # M⁻¹ = U (UᵀS_sU)⁻¹ Uᵀ + QQᵀ/α (block-diagonal in the basis [U, Q])
            Ks = Minv - QQ / alpha[:, None, None]
            return _sym(Ks * F), S, rank
        logger.debug("chain %r: Cholesky route failed, falling back to SVD", jac.name)
    N, mask, rank = _null_basis_of_JqT(J_q, ell, rtol)
    M = _T(N) @ S @ N                                         # = Uᵀ S_s U, mm/N throughout
    # fill the masked (range-of-J_q) diagonal so that one batched solve serves every rank
    free = mask.sum(axis=1)
    scale = np.trace(M, axis1=1, axis2=2) / np.maximum(free, 1)
    scale = np.where(scale > 0, scale, 1.0)
    Mf = M + (np.where(mask, 0.0, 1.0) * scale[:, None])[:, :, None] * np.eye(6)[None]
    lam = np.linalg.eigvalsh(Mf)
    if np.any(lam[:, 0] <= 1e-12 * lam[:, -1]):
        bad = int(np.argmin(lam[:, 0] / lam[:, -1]))
        raise SolverError(f"chain {jac.name!r}: the virtual springs leave a constrained direction rigid "
                          f"at posture {offset + bad} (relative eigenvalue {lam[bad, 0] / lam[bad, -1]:.3g}): "
                          f"the chain stiffness is infinite there; add a 6-dof spring to the chain")
    K = N @ np.linalg.solve(Mf, _T(N))
    return _sym(K), S, rank


@dataclass(frozen=True, eq=False)
class ChainResponse:
    """One chain under a platform twist: the designer's information after eq. 9.

    Batched over P postures (leading axis), or one posture (:meth:`at`, no leading axis).

    Attributes
    ----------
    name : str
        The chain's name.
    wrench : (P, 6)
        Wrench the chain carries at the end point, ``f_i = K_i δt`` (world; N, N·mm).
    dtheta : (P, n_theta)
        Virtual-spring deflections ``K_θ⁻¹ J_θᵀ f`` (local frames; mm, rad), labelled ``theta_labels``.
    dq : (P, n_q)
        Passive-joint motions solving ``J_q δq = δt − J_θ δθ`` (minimum norm if not unique), labelled
        ``q_labels``.
    theta_labels, q_labels, theta_units, q_units : tuple of str
        As :class:`~.jacobian.ChainJacobian`.
    rank_q : (P,) int
        Rank of the chain's J_q.
    residual : (P,) or None
        ``|J_θ δθ + J_q δq − δt|`` (mm-scaled): ~0 when ``δt`` is compatible with the chain.
    """

    name: str
    wrench: np.ndarray
    dtheta: np.ndarray
    dq: np.ndarray
    theta_labels: tuple
    q_labels: tuple
    theta_units: tuple
    q_units: tuple
    rank_q: np.ndarray
    residual: np.ndarray | None = None

    def at(self, p: int) -> "ChainResponse":
        """The response at posture ``p`` (arrays without the leading axis)."""
        return ChainResponse(self.name, np.asarray(self.wrench[p], float), np.asarray(self.dtheta[p], float),
                             np.asarray(self.dq[p], float), self.theta_labels, self.q_labels, self.theta_units,
                             self.q_units, int(np.asarray(self.rank_q)[p]),
                             None if self.residual is None else float(self.residual[p]))

    @property
    def spring_deflections(self) -> dict[str, tuple]:
        """``{label: (value, unit)}`` of the virtual springs (one posture: see :meth:`at`)."""
        return {lab: (float(v), u) for lab, v, u in zip(self.theta_labels, self.dtheta, self.theta_units)}

    @property
    def passive_motions(self) -> dict[str, tuple]:
        """``{label: (value, unit)}`` of the passive coordinates (one posture: see :meth:`at`)."""
        return {lab: (float(v), u) for lab, v, u in zip(self.q_labels, self.dq, self.q_units)}

    def spring_groups(self) -> dict[str, dict[str, tuple]]:
        """``{"foot": {"dx": (value, unit), ...}, "act": {"q": ...}}``: :attr:`spring_deflections` by spring."""
        out: dict[str, dict[str, tuple]] = {}
        for lab, vu in self.spring_deflections.items():
            pre, _, comp = lab.rpartition(":")
            out.setdefault(pre or lab, {})[comp] = vu
        return out

    @classmethod
    def from_labelled(cls, name: str, wrench, spring_deflections, passive_motions, rank_q: int) -> "ChainResponse":
        """One posture's response from ``{label: (value, unit)}`` tables (the inverse of the two properties)."""
        sd, pm = dict(spring_deflections), dict(passive_motions)
        return cls(name, np.asarray(wrench, float), np.array([v for v, _ in sd.values()], float),
                   np.array([v for v, _ in pm.values()], float), tuple(sd), tuple(pm),
                   tuple(u for _, u in sd.values()), tuple(u for _, u in pm.values()), int(rank_q))


def chain_response(jac: ChainJacobian, cs: ChainStiffness, twist) -> ChainResponse:
    """Spring deflections and passive-joint motions of one chain for a platform twist (P, 6) or (6,)."""
    t = np.broadcast_to(np.asarray(twist, dtype=float), (jac.batch, 6))
    f = np.einsum("pij,pj->pi", cs.K, t)
    tau = np.einsum("pji,pj->pi", jac.J_theta, f)
    dth = np.zeros_like(tau)
    for (_, sl), C in zip(jac.theta_blocks, jac.C_blocks):
        dth[:, sl] = (C @ tau[:, sl, None])[:, :, 0]
    rest = t - np.einsum("pij,pj->pi", jac.J_theta, dth)
    if jac.J_q.shape[2]:
        dq = np.einsum("pij,pj->pi", np.linalg.pinv(jac.J_q, rcond=1e-12), rest)
        rest = rest - np.einsum("pij,pj->pi", jac.J_q, dq)
    else:
        dq = np.zeros((jac.batch, 0))
    return ChainResponse(name=jac.name, wrench=f, dtheta=dth, dq=dq, theta_labels=jac.theta_labels,
                         q_labels=jac.q_labels, theta_units=jac.theta_units, q_units=jac.q_units,
                         rank_q=cs.rank_q, residual=np.linalg.norm(rest, axis=1))


def manipulator_response(jacobians: Sequence[ChainJacobian], chains: Sequence[ChainStiffness],
                         manip: "ManipulatorStiffness", wrench) -> list[ChainResponse]:
    """Per-chain responses to a platform wrench (6,) or (P, 6): ``δt = C_m w``, then
    :func:`chain_response` for every chain (the wrenches of the chains sum to ``w``)."""
    t = deflection(manip.C, wrench)
    return [chain_response(j, c, t) for j, c in zip(jacobians, chains)]


# ---------------------------------------------------------------------------------------------
# manipulator
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ManipulatorStiffness:
    """Cartesian stiffness of the platform at P postures (world frame, about the platform point).

    Attributes
    ----------
    K, C : (P, 6, 6)
        ``K_m = Σ K_i`` and ``C_m = K_m⁻¹`` (pseudo-inverse at singular postures).
    rank : (P,) int
        Numerical rank of K_m (length-scaled, relative tolerance).
    cond : (P,)
        Scaled condition number (``inf`` when singular).
    soft_direction : (P, 6)
        Unit twist (mm, rad) of the smallest scaled eigenvalue: the softest direction, and the
        null direction at a singular posture.
    eigenvalues : (P, 6)
        Scaled eigenvalues of K_m (N/mm), ascending.
    eigenvectors : (P, 6, 6)
        Their directions as normalised twists (columns).
    null_mask : (P, 6) bool
        True for eigen-directions that are infinite-compliance (not resisted).
    singular : (P,) bool
        ``rank < 6``.
    length_scale : (P,)
        ℓ used for the scaling, mm.
    point : (P, 3)
        Platform point, mm.
    """

    K: np.ndarray
    C: np.ndarray
    rank: np.ndarray
    cond: np.ndarray
    soft_direction: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    null_mask: np.ndarray
    singular: np.ndarray
    length_scale: np.ndarray
    point: np.ndarray

    def null_space(self, p: int) -> np.ndarray:
        """Unresisted twist directions at posture ``p`` as columns (6, k)."""
        return self.eigenvectors[p][:, self.null_mask[p]]


def stiffness_report(K, *, point=None, rank_rtol: float = RANK_RTOL, cond_warn: float = COND_WARN,
                     length_scale=None, stacklevel: int = 2) -> ManipulatorStiffness:
    """Rank-aware inverse and diagnostics of a platform stiffness ``K`` (P, 6, 6) or (6, 6)."""
    K = np.asarray(K, dtype=float)
    if K.ndim == 2:
        K = K[None]
    if K.shape[1:] != (6, 6):
        raise InputError(f"stiffness has shape {K.shape}: must be (6, 6) or (P, 6, 6)")
    K = _sym(K)
    P = K.shape[0]
    ell = (_length_from_stiffness(K) if length_scale is None
           else np.broadcast_to(np.asarray(length_scale, dtype=float), (P,)))
    D = _scale_vec(ell)
    Ks = D[:, :, None] * K * D[:, None, :]
    lam, V = np.linalg.eigh(Ks)
    lmax = lam[:, -1]
    null = lam <= rank_rtol * np.where(lmax > 0, lmax, 1.0)[:, None]
    rank = 6 - null.sum(axis=1)
    inv = np.where(null, 0.0, 1.0 / np.where(null, 1.0, lam))
    Cs = (V * inv[:, None, :]) @ _T(V)
    C = _sym(D[:, :, None] * Cs * D[:, None, :])
    with np.errstate(divide="ignore"):
        cond = np.where(null[:, 0], np.inf, lmax / np.where(null[:, 0], 1.0, lam[:, 0]))
    vec = D[:, :, None] * V
    vec = vec / np.linalg.norm(vec, axis=1, keepdims=True)
    singular = rank < 6
    if np.any(singular):
        p = int(np.argmax(singular))
        warnings.warn(f"K_m is rank-deficient at {int(singular.sum())} of {P} posture(s): e.g. posture {p} "
                      f"has rank {rank[p]} with unresisted twist {np.round(vec[p][:, 0], 4).tolist()}; "
                      f"C_m is the pseudo-inverse there (see null_mask)", SingularityWarning,
                      stacklevel=stacklevel)
    near = ~singular & (cond > cond_warn)
    if np.any(near):
        p = int(np.argmax(np.where(near, cond, 0)))
        warnings.warn(f"K_m is ill-conditioned at {int(near.sum())} of {P} posture(s): scaled condition "
                      f"number up to {cond[p]:.3g} > {cond_warn:.3g} (posture {p}); the compliance is large "
                      f"along {np.round(vec[p][:, 0], 4).tolist()}", SingularityWarning, stacklevel=stacklevel)
    pt = np.zeros((P, 3)) if point is None else np.asarray(point, dtype=float)
    return ManipulatorStiffness(K=K, C=C, rank=rank, cond=cond, soft_direction=vec[:, :, 0].copy(),
                                eigenvalues=lam, eigenvectors=vec, null_mask=null, singular=singular,
                                length_scale=ell, point=pt)


def manipulator_stiffness(chains: Sequence[ChainStiffness], *, rank_rtol: float = RANK_RTOL,
                          cond_warn: float = COND_WARN, length_scale=None,
                          point_atol: float = 1e-6) -> ManipulatorStiffness:
    """``K_m = Σ K_i`` with rank-aware inverse and diagnostics.

    Parameters
    ----------
    chains
        Chain stiffnesses at the same P postures, all about the same platform point.
    rank_rtol
        Relative (scaled) eigenvalue tolerance for the rank of K_m.
    cond_warn
        Scaled condition number above which a :class:`SingularityWarning` is issued.
    length_scale
        ℓ (mm) for the scaling; default ``sqrt(tr K_rr / tr K_tt)`` per posture.
    point_atol
        Allowed distance between the chains' end points, mm (relative to 1 + |p|).

    Raises
    ------
    KinematicsError
        If the chains do not end at the same point.
    """
    if not chains:
        raise InputError("manipulator_stiffness needs at least one chain")
    p0 = chains[0].point
    for c in chains[1:]:
        gap = np.linalg.norm(c.point - p0, axis=1)
        if np.any(gap > point_atol * (1 + np.linalg.norm(p0, axis=1))):
            p = int(np.argmax(gap))
            raise KinematicsError(f"chains {chains[0].name!r} and {c.name!r} end at different points at "
                                  f"posture {p}: {p0[p].tolist()} vs {c.point[p].tolist()} (gap {gap[p]:.3g} mm)")
    K = sum(c.K for c in chains)
    return stiffness_report(K, point=p0, rank_rtol=rank_rtol, cond_warn=cond_warn,
                            length_scale=length_scale, stacklevel=3)


# ---------------------------------------------------------------------------------------------
# outputs
# ---------------------------------------------------------------------------------------------
def deflection(C, wrench) -> np.ndarray:
    """Platform twist ``C w`` (P, 6) for a wrench (6,) or (P, 6) (N, N·mm) -> (mm, rad)."""
    C = np.asarray(C, dtype=float)
    C = C[None] if C.ndim == 2 else C
    w = np.broadcast_to(np.asarray(wrench, dtype=float), (C.shape[0], 6))
    return np.einsum("pij,pj->pi", C, w)


# ---------------------------------------------------------------------------------------------
# eq. 12
# ---------------------------------------------------------------------------------------------
def manipulator_stiffness_eq12(jacobians: Sequence[ChainJacobian], *, cond_max: float = 1e12) -> np.ndarray:
    """K_m by the Gosselin-type elimination of eq. 12 (non-overconstrained machines only).

    Solves ``[I −J_q^1 ..; I .. −J_q^2; ..] [δt; δq_1; ..] = blkdiag(J_θ^i) δθ`` for
    ``δt = G δθ`` and returns ``K_m = (G K_θ⁻¹ Gᵀ)⁻¹`` (P, 6, 6).

    Raises
    ------
    InputError
        If the left matrix is not square (overconstrained: e.g. 18×15 with parallelogram legs).
    SolverError
        If it is singular (condition number above ``cond_max``) or ``G K_θ⁻¹ Gᵀ`` is.
    """
    n = len(jacobians)
    P = jacobians[0].batch
    m = [j.J_q.shape[2] for j in jacobians]
    nt = [j.J_theta.shape[2] for j in jacobians]
    rows, cols = 6 * n, 6 + sum(m)
    if rows != cols:
        raise InputError(f"eq 12 needs a square matrix but it is {rows}×{cols} ({n} chains, passive "
                         f"coordinates {m}): the mechanism is {'over' if rows > cols else 'under'}constrained; "
                         f"use the bordered system (eq 11, manipulator_stiffness)")
    A = np.zeros((P, rows, cols))
    B = np.zeros((P, rows, sum(nt)))
    Ct = np.zeros((P, sum(nt), sum(nt)))
    c, t = 6, 0
    for i, j in enumerate(jacobians):
        A[:, 6 * i:6 * i + 6, :6] = np.eye(6)
        A[:, 6 * i:6 * i + 6, c:c + m[i]] = -j.J_q
        B[:, 6 * i:6 * i + 6, t:t + nt[i]] = j.J_theta
        Ct[:, t:t + nt[i], t:t + nt[i]] = j.C_theta
        c += m[i]
        t += nt[i]
    cond = np.linalg.cond(A)
    if np.any(~np.isfinite(cond) | (cond > cond_max)):
        p = int(np.argmax(np.where(np.isfinite(cond), cond, np.inf)))
        raise SolverError(f"eq 12: the left matrix is singular at posture {p} (condition number "
                          f"{cond[p]:.3g}); use the rank-aware eq 11 route")
    G = np.linalg.solve(A, B)[:, :6, :]
    Cm = _sym(G @ Ct @ _T(G))
    return _sym(np.linalg.inv(Cm))


#: A null twist of K_m (unit in the length-scaled metric) whose translational (rotational) part is
#: longer than this makes the translational (rotational) compliance unbounded along that part.
UNBOUNDED_RTOL = 1e-6


def principal_of(ms: ManipulatorStiffness) -> PrincipalCompliances:
    """Principal compliances of ``ms.C``, honest at singular postures: +inf along unresisted directions.

    At a rank-deficient K_m, ``C_m`` is the pseudo-inverse: finite, and ZERO along the null twists of
    K_m, i.e. "infinitely stiff" exactly where the machine does not resist at all.  The true compliance
    near the singularity is ``C_m + n nᵀ / λ`` with ``λ → 0`` for each null twist ``n``: within a 3×3
    block (translational or rotational) with ``B = Σ n_b n_bᵀ`` (the block's parts of the null twists)
    the eigenvalues along range(B) go to +inf, and the others tend to those of the block compressed to
    null(B) (``Qᵀ C_bb Q``, Q an orthonormal basis of null(B); standard perturbation of ``A + B/λ``).
    Those are returned: ascending, so the +inf values are last (``largest_translational`` is inf),
    their directions the orthonormal basis of range(B).  Regular postures: :func:`principal_compliances`.
    """
    pc = principal_compliances(ms.C)
    idx = np.flatnonzero(np.asarray(ms.singular, bool))
    if idx.size == 0:
        return pc
    vals = [pc.translational.copy(), pc.rotational.copy()]
    dirs = [pc.translational_directions.copy(), pc.rotational_directions.copy()]
    D = _scale_vec(np.asarray(ms.length_scale, dtype=float))
    for p in idx:
        N = ms.eigenvectors[p][:, ms.null_mask[p]] / D[p][:, None]  # scaled metric
        N = N / np.linalg.norm(N, axis=0, keepdims=True)
        C = _sym(ms.C[p])
        for b, sl in enumerate((slice(0, 3), slice(3, 6))):
            U, s, _ = np.linalg.svd(N[sl], full_matrices=True)
            m = int((s > UNBOUNDED_RTOL).sum())
            if m == 0:
                continue
            Q = U[:, m:]
            lam, W = np.linalg.eigh(Q.T @ C[sl, sl] @ Q) if m < 3 else (np.empty(0), np.empty((0, 0)))
            vals[b][p] = np.r_[lam, np.full(m, np.inf)]
            dirs[b][p] = np.column_stack([Q @ W, U[:, :m]]) if m < 3 else U[:, :m]
    return PrincipalCompliances(vals[0], vals[1], dirs[0], dirs[1])


def unbounded(values) -> np.ndarray:
    """Mask of principal values that are unbounded (+inf): the flag every output carries with them."""
    return np.isposinf(np.asarray(values, dtype=float))
