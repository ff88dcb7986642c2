"""The numpy engine of the workspace maps (:mod:`linkfea.assemble._engines`).

The robust path (:mod:`.jacobian`, :mod:`.stiffness`) calls LAPACK through numpy's
batched ``linalg`` functions (SVD, eigh, solve), which cost several µs per tiny
matrix.  This kernel evaluates the same quantities with batched ``matmul`` and
closed-form small inverses (adjugates of 2×2 and 3×3 blocks, Schur complements
above), which are about two orders of magnitude cheaper per posture:

* prefix frames of the chain's elements; ``S = Σ_k A_k C_k A_kᵀ + Σ_act c j jᵀ``
  with ``A_k = [[R, skew(p - p_end) R], [0, R]]`` the spring's frame moved to the
  end point (the same ``J_θ C_θ J_θᵀ`` as :func:`~.stiffness.spring_compliance_at_end`);
* ``J_q`` columns from the joint axes and the null vectors of singular springs;
* ``K_i = S⁻¹ − S⁻¹ J_q (J_qᵀ S⁻¹ J_q)⁻¹ J_qᵀ S⁻¹`` — eq. 11's Schur form, valid
  where ``S`` is regular and ``J_q`` has full column rank (the 10×10 bordered matrix
  is then regular and this is its 6×6 block);
* ``K_m = Σ K_i``, ``C_m = K_m⁻¹``.

Every posture where one of these steps is not safely regular (scaled determinants
of ``S`` or ``J_qᵀ S⁻¹ J_q`` below a threshold, an estimated condition number of
``K_m`` above the warning threshold, or a residual ``C_m K_m ≠ I``) is flagged;
the caller re-evaluates the flagged postures on the robust, rank-aware path
(which also issues the warnings).
"""

from __future__ import annotations

import numpy as np

from ...conventions import adjoint
from ..chain import Fixed, Joint
from ..smalllinalg import spd_inverse, sym3_eigvals
from .elements import closed_form_parallelogram, coordinate_axis
from .result import EngineResult

#: Engine name.
NAME = "numpy"

#: Scaled-determinant threshold below which a posture is sent to the robust path.
DET_MIN = 1e-12


def _mT(a):
    """Contiguous transpose of the last two axes (numpy's matmul is ~10× slower on strided operands)."""
    return np.ascontiguousarray(np.swapaxes(a, -1, -2))


def inv_spd(A):
    """Inverse of SPD matrices (P, n, n) and ``det`` of the Jacobi-scaled matrix (in (0, 1] for SPD input,
    small when ill-conditioned): :func:`linkfea.assemble.smalllinalg.spd_inverse`."""
    Ai, _, det = spd_inverse(A)
    return Ai, det


# ---------------------------------------------------------------------------------------------
# chain quantities
# ---------------------------------------------------------------------------------------------
def _apply(R, p, e: Joint, P: int):
    """(R, p) · V(value) for a joint: column mixing for coordinate axes (no matmul)."""
    ca = coordinate_axis(e.axis)
    v = np.broadcast_to(e.value, (P,))
    if ca is None:
        T = np.broadcast_to(e.transform(), (P, 4, 4))
        return R @ T[:, :3, :3], p + np.einsum("pij,pj->pi", R, T[:, :3, 3])
    k, sg = ca
    if e.kind == "prismatic":
        return R, p + (sg * v)[:, None] * R[:, :, k]
    i, j = (k + 1) % 3, (k + 2) % 3
    c, s = np.cos(v)[:, None], (sg * np.sin(v))[:, None]
    Rn = np.empty_like(R) if R.shape[0] == P else np.empty((P, 3, 3))
    Ri, Rj = R[:, :, i], R[:, :, j]
    Rn[:, :, i] = c * Ri + s * Rj
    Rn[:, :, j] = c * Rj - s * Ri
    Rn[:, :, k] = R[:, :, k]
    return Rn, p


def chain_S_Jq(chain, P: int):
    """``S`` (P, 6, 6) and ``J_q`` (P, 6, m) of one chain, world frame, about its end point."""
    # prefix frames (R, p); consecutive constant factors are merged
    frames = []             # (element, R, p after it)
    R = None                # identity until the first factor
    p = None
    pending = None

    def flush(R, p, T):
        Rt, pt = np.ascontiguousarray(T[..., :3, :3]), np.ascontiguousarray(T[..., :3, 3])
        if R is None:
            return np.broadcast_to(Rt, (P, 3, 3)).copy(), np.broadcast_to(pt, (P, 3)).copy()
        return R @ Rt, p + (R @ pt[..., None])[..., 0]

    for e in chain.elements:
        if isinstance(e, Fixed) and e.T.ndim == 2:
            pending = e.T if pending is None else pending @ e.T
            continue
        if pending is not None:
            R, p = flush(R, p, pending)
            pending = None
        if isinstance(e, Fixed):
            R, p = flush(R, p, e.T)
        elif isinstance(e, Joint):
            if R is None:
                R, p = np.broadcast_to(np.eye(3), (P, 3, 3)).copy(), np.zeros((P, 3))
            R, p = _apply(R, p, e, P)
            if e.role != "locked":
                frames.append((e, R, p))
        else:
            if R is None:
                R, p = np.broadcast_to(np.eye(3), (P, 3, 3)).copy(), np.zeros((P, 3))
            frames.append((e, R, p))
    if pending is not None:
        R, p = flush(R, p, pending)
    if R is None:
        R, p = np.broadcast_to(np.eye(3), (P, 3, 3)).copy(), np.zeros((P, 3))
    p_end = np.broadcast_to(p, (P, 3))
    S = np.zeros((P, 6, 6))
    cols = []
    for e, R, p in frames:
        R = np.broadcast_to(R, (P, 3, 3))
        p = np.broadcast_to(p, (P, 3))
        if isinstance(e, Joint):
            a = R @ e.axis                                    # (P, 3)
            if e.kind == "revolute":
                col = np.concatenate([np.cross(a, p_end - p), a], 1)
            else:
                col = np.concatenate([a, np.zeros_like(a)], 1)
            if e.role == "actuated":
                S += (1.0 / e.stiffness) * col[:, :, None] * col[:, None, :]
            else:
                cols.append(col[:, :, None])
            continue
        A = adjoint(R, p - p_end)                      # the spring's frame moved to the end point
        S += (A @ e.compliance_range) @ _mT(A)
        if e.null.shape[-1]:
            cols.append(A @ e.null)
    Jq = np.concatenate(cols, axis=2) if cols else np.zeros((P, 6, 0))
    return 0.5 * (S + _mT(S)), Jq, p_end


def chain_K(chain, P: int):
    """Chain stiffness by the Schur form of eq. 11; returns ``(K (P,6,6), ok (P,), p_end)``."""
    S, Jq, p_end = chain_S_Jq(chain, P)
    Si, dS = inv_spd(S)
    ok = np.isfinite(dS) & (dS > DET_MIN)
    if Jq.shape[2] == 0:
        return Si, ok, p_end
    G = Si @ Jq
    H = _mT(Jq) @ G
    Hi, dH = inv_spd(H)
    ok &= np.isfinite(dH) & (dH > DET_MIN)
    K = Si - (G @ Hi) @ _mT(G)
    return 0.5 * (K + _mT(K)), ok, p_end


def manipulator_kc(chains, P: int, *, cond_max: float) -> EngineResult:
    """``K_m``, ``C_m`` (P, 6, 6), Frobenius condition estimate (scaled), the ok flags and the principal
    compliances (closed-form 3×3 eigenvalues, ascending) of the realised ``chains``."""
    K = np.zeros((P, 6, 6))
    ok = np.ones(P, bool)
    for ch in chains:
        Ki, oki, _ = chain_K(ch, P)
        K += Ki
        ok &= oki
    C, dK = inv_spd(K)
    ok &= np.isfinite(dK) & (dK > DET_MIN)
    # length scale sqrt(tr K_rr / tr K_tt) and the scaled Frobenius condition number (>= cond_2, <= 6 cond_2)
    trt = np.einsum("pii->p", K[:, :3, :3])
    trr = np.einsum("pii->p", K[:, 3:, 3:])
    ell = np.sqrt(np.abs(trr / np.where(trt != 0, trt, 1.0)))
    D = np.ones((P, 6))
    D[:, 3:] = 1.0 / np.where(ell > 0, ell, 1.0)[:, None]
    DD = D[:, :, None] * D[:, None, :]
    Ks, Cs = K * DD, C / DD
    cond = np.sqrt((Ks * Ks).sum((1, 2)) * (Cs * Cs).sum((1, 2)))
    res = np.abs(Cs @ Ks - np.eye(6)).max((1, 2))
    ok &= np.isfinite(cond) & (cond < cond_max) & (res < 1e-6)
    C = 0.5 * (C + _mT(C))
    return EngineResult(K=K, C=C, condition=cond, rank=np.full(P, 6), ok=ok,
                        translational=sym3_eigvals(C[:, :3, :3]), rotational=sym3_eigvals(C[:, 3:, 3:]))


def parallelogram_elements(bar_compliance, length, width, q, *, model: str, name: str = "plg") -> tuple:
    """This engine's realisation of a parallelogram: closed-form springs with their range compliance."""
    return closed_form_parallelogram(bar_compliance, length, width, q, model=model, name=name, with_range=True)
