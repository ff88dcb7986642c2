"""Fast batched VJM kernel for workspace maps (private to :mod:`linkfea.assemble.workspace`).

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

from .chain import Fixed, Joint, Spring

#: Scaled-determinant threshold below which a posture is sent to the robust path.
DET_MIN = 1e-12


def _mT(a):
    """Contiguous transpose of the last two axes (numpy's matmul is ~10× slower on strided operands)."""
    return np.ascontiguousarray(np.swapaxes(a, -1, -2))


# ---------------------------------------------------------------------------------------------
# small batched inverses (P, n, n), closed form
# ---------------------------------------------------------------------------------------------
def _inv2(A):
    a, b, c, d = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
    det = a * d - b * c
    out = np.empty_like(A)
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = d, -b, -c, a
    return out / det[:, None, None], det


def _inv3(A):
    a = A
    c00 = a[:, 1, 1] * a[:, 2, 2] - a[:, 1, 2] * a[:, 2, 1]
    c01 = a[:, 1, 2] * a[:, 2, 0] - a[:, 1, 0] * a[:, 2, 2]
    c02 = a[:, 1, 0] * a[:, 2, 1] - a[:, 1, 1] * a[:, 2, 0]
    det = a[:, 0, 0] * c00 + a[:, 0, 1] * c01 + a[:, 0, 2] * c02
    out = np.empty_like(A)
    out[:, 0, 0] = c00
    out[:, 1, 0] = c01
    out[:, 2, 0] = c02
    out[:, 0, 1] = a[:, 0, 2] * a[:, 2, 1] - a[:, 0, 1] * a[:, 2, 2]
    out[:, 1, 1] = a[:, 0, 0] * a[:, 2, 2] - a[:, 0, 2] * a[:, 2, 0]
    out[:, 2, 1] = a[:, 0, 1] * a[:, 2, 0] - a[:, 0, 0] * a[:, 2, 1]
    out[:, 0, 2] = a[:, 0, 1] * a[:, 1, 2] - a[:, 0, 2] * a[:, 1, 1]
    out[:, 1, 2] = a[:, 0, 2] * a[:, 1, 0] - a[:, 0, 0] * a[:, 1, 2]
    out[:, 2, 2] = a[:, 0, 0] * a[:, 1, 1] - a[:, 0, 1] * a[:, 1, 0]
    return out / det[:, None, None], det


def inv_spd(A):
    """Inverse of symmetric positive definite matrices (P, n, n), n <= 8, and a regularity measure.

    Jacobi-scaled first (``A_s = D A D``, unit diagonal) so that mixed units do not matter;
    returns ``(A⁻¹, det(A_s))`` with ``det(A_s)`` in (0, 1] for SPD input (small: ill-conditioned).
    """
    dg = np.diagonal(A, axis1=1, axis2=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = 1.0 / np.sqrt(np.where(dg > 0, dg, np.nan))
    DD = d[:, :, None] * d[:, None, :]
    Ai, det = _inv_rec(A * DD)
    return Ai * DD, det


def _inv_rec(A):
    """Symmetric block inverse (Schur complement on halves, adjugates for n <= 3)."""
    n = A.shape[-1]
    if n == 1:
        return 1.0 / A, A[:, 0, 0].copy()
    if n == 2:
        return _inv2(A)
    if n == 3:
        return _inv3(A)
    k = n // 2
    A11, A12, A22 = A[:, :k, :k], A[:, :k, k:], A[:, k:, k:]
    B11, d1 = _inv_rec(A11)
    X = B11 @ A12                                  # A11⁻¹ A12, (P, k, n-k)
    Xt = _mT(X)
    B22, d2 = _inv_rec(A22 - _mT(A12) @ X)         # inverse of the Schur complement
    Y = X @ B22
    out = np.empty_like(A)
    out[:, :k, :k] = B11 + Y @ Xt
    out[:, :k, k:] = -Y
    out[:, k:, :k] = -_mT(Y)
    out[:, k:, k:] = B22
    return out, d1 * d2


def eigvalsh3(A):
    """Eigenvalues of symmetric 3×3 matrices (P, 3, 3), largest first (:func:`.smalllinalg.sym3_eigvals`)."""
    from .smalllinalg import sym3_eigvals

    return sym3_eigvals(A)[:, ::-1]


# ---------------------------------------------------------------------------------------------
# chain quantities
# ---------------------------------------------------------------------------------------------
def _joint_T(e: Joint, P: int) -> np.ndarray:
    return np.broadcast_to(e.transform(), (P, 4, 4)) if e.value.ndim else e.transform()


def _adjoint_to_end(R, p, p_end):
    """A = [[R, skew(p - p_end) R], [0, R]] (P, 6, 6)."""
    P = R.shape[0]
    r = p - p_end
    A = np.zeros((P, 6, 6))
    A[:, :3, :3] = R
    A[:, 3:, 3:] = R
    # skew(r) @ R row-wise: (r × R[:, :, j]) for each column j
    A[:, :3, 3:] = np.cross(r[:, :, None], R, axis=1)
    return A


def _coord_axis(axis):
    """(k, sign) if ``axis`` is ±e_k, else None."""
    k = int(np.argmax(np.abs(axis)))
    if abs(abs(axis[k]) - 1.0) < 1e-15 and np.count_nonzero(axis) == 1:
        return k, float(np.sign(axis[k]))
    return None


def _apply(R, p, e: Joint, P: int):
    """(R, p) · V(value) for a joint: column mixing for coordinate axes (no matmul)."""
    ca = _coord_axis(e.axis)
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
        A = _adjoint_to_end(R, p, p_end)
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


def manipulator_KC(chains, P: int, *, cond_max: float):
    """``K_m``, ``C_m`` (P, 6, 6), Frobenius condition estimate (scaled) and the ok flags."""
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
    return K, 0.5 * (C + _mT(C)), cond, ok


# ---------------------------------------------------------------------------------------------
# parallelogram springs without per-posture eigen-decompositions
# ---------------------------------------------------------------------------------------------
from dataclasses import dataclass  # noqa: E402

_KEPT = [0, 1, 3, 5]          # ux, uy, rx, rz: what the bar keeps between two revolutes about y
_RANGE = [0, 1, 3, 4, 5]      # K_Plg's range: everything but the bar-frame z translation


@dataclass(frozen=True, eq=False)
class TrustedSpring(Spring):
    """A singular-stiffness spring whose null direction and range compliance are known in closed form.

    Built only by :func:`parallelogram_elements` (no per-posture eigen-decomposition); the VJM core
    treats it as any :class:`~linkfea.assemble.chain.Spring`.
    """

    def __post_init__(self):
        pass


def _plg_terms(bar_compliance, width):
    """Constant parts of the closed form: ``K(q) = K0 + sin²q·Kss + sin q cos q·Ksc + cos²q·Kcc``.

    With ``r = d/2 (-sin q, 0, cos q)`` the skew matrix ``X = skew(r) = sin q Xs + cos q Xc`` is linear
    in ``(sin q, cos q)``, so ``Xᵀ K_b X`` (the bars' translational stiffness seen at the rotation)
    is a quadratic form in them with constant symmetric 3×3 coefficients (computed once per call).
    """
    C = np.asarray(bar_compliance, dtype=float)
    C = 0.5 * (C + C.T)
    d = float(width)
    Kb = np.zeros((6, 6))
    Kb[np.ix_(_KEPT, _KEPT)] = np.linalg.inv(C[np.ix_(_KEPT, _KEPT)])
    Kb = 0.5 * (Kb + Kb.T)
    M = Kb[:3, :3]
    Xs = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.5 * d], [0.0, -0.5 * d, 0.0]])     # skew(d/2 (-1, 0, 0))
    Xc = np.array([[0.0, -0.5 * d, 0.0], [0.5 * d, 0.0, 0.0], [0.0, 0.0, 0.0]])     # skew(d/2 (0, 0, 1))
    Kss = Xs.T @ M @ Xs
    Kcc = Xc.T @ M @ Xc
    Ksc = Xs.T @ M @ Xc
    Ksc = Ksc + Ksc.T
    sym = [0.5 * (A + A.T) for A in (Kss, Ksc, Kcc)]
    return Kb, sym


def parallelogram_stiffness_bar(bar_compliance, length, width, q, model: str) -> np.ndarray:
    """K_Plg (P, 6, 6) in the bar frame: the exact closed form (``"numeric"``, ``"closed-form"``; it equals
    the two-chain model of eqs. 15–16 for any bar compliance) or eq. 17 literally (``"analytic"``).

    Symmetric by construction (every term is a symmetric constant times a scalar of q)."""
    q = np.atleast_1d(np.asarray(q, dtype=float))
    P = q.size
    if model == "analytic":
        from .parallelogram import analytic_stiffness
        C = np.asarray(bar_compliance, dtype=float)
        return analytic_stiffness(0.5 * (C + C.T), length, width, q)
    Kb, terms = _plg_terms(bar_compliance, width)
    M = np.zeros((4, 6, 6))                     # K = 2 [1, s², sc, c²] · [Kb, Kss, Ksc, Kcc]
    M[0] = 2.0 * Kb
    for i, T in enumerate(terms):
        M[1 + i, 3:, 3:] = 2.0 * T
    s, c = np.sin(q), np.cos(q)
    W = np.empty((P, 4))
    W[:, 0] = 1.0
    W[:, 1] = s * s
    W[:, 2] = s * c
    W[:, 3] = c * c
    # c_einsum, not matmul: a BLAS gemm would wake BLAS threads that spin against the kernel's own
    return np.einsum("pk,kj->pj", W, M.reshape(4, 36)).reshape(P, 6, 6)


def parallelogram_elements(bar_compliance, length, width, q, *, model: str, name: str = "plg",
                           with_range: bool = True) -> tuple:
    """Fast equivalent of :func:`linkfea.assemble.parallelogram.parallelogram_elements` (batched q).

    ``with_range=False`` (for the compiled kernel) skips the range compliance (``compliance_range`` is
    then ``None``: the kernel inverts the 5×5 range block itself), gives the null direction once
    (``(6, 1)``) and expresses the two rotations ``R_y(±q)`` as locked revolute joints about y (the
    kernel applies them by mixing two columns; no batched 4×4 transforms are built):
    ``R_y(q) · Tx(L) · spring · R_y(-q)``, the same frames as ``[R_y(q) Tx(L)] · spring · [R_y(-q)]``.
    """
    q = np.atleast_1d(np.asarray(q, dtype=float))
    K = parallelogram_stiffness_bar(bar_compliance, length, width, q, model)
    if not with_range:
        null = np.zeros((6, 1))
        null[2, 0] = 1.0
        sp = TrustedSpring(stiffness=K, name=name)
        object.__setattr__(sp, "compliance_range", None)
        object.__setattr__(sp, "null", null)
        Tx = np.eye(4)
        Tx[0, 3] = float(length)
        return (Joint("revolute", "y", q, role="locked", name=f"{name}_bar"),
                _trusted_fixed(Tx, f"{name}_length"), sp,
                Joint("revolute", "y", -q, role="locked", name=f"{name}_back"))
    Kr = np.ascontiguousarray(K[:, _RANGE][:, :, _RANGE])
    Cr5, _ = inv_spd(Kr)
    Cr = np.zeros_like(K)
    Cr[:, np.array(_RANGE)[:, None], np.array(_RANGE)[None, :]] = Cr5
    null = np.zeros((q.size, 6, 1))
    null[:, 2, 0] = 1.0
    sp = TrustedSpring(stiffness=K, name=name)
    object.__setattr__(sp, "compliance_range", Cr)
    object.__setattr__(sp, "null", null)
    c, s = np.cos(q), np.sin(q)
    Ry = np.zeros((q.size, 4, 4))
    Ry[:, 0, 0] = Ry[:, 2, 2] = c
    Ry[:, 0, 2], Ry[:, 2, 0] = s, -s
    Ry[:, 1, 1] = Ry[:, 3, 3] = 1.0
    RyL = Ry.copy()
    RyL[:, :3, 3] = float(length) * Ry[:, :3, 0]
    back = Ry.copy()
    back[:, 0, 2], back[:, 2, 0] = -s, s
    return (_trusted_fixed(RyL, f"{name}_bar"), sp, _trusted_fixed(back, f"{name}_back"))


@dataclass(frozen=True, eq=False)
class TrustedFixed(Fixed):
    """A batched rigid transform built in closed form here (skips the per-posture rigidity check)."""

    def __post_init__(self):
        pass


def _trusted_fixed(T, name):
    return TrustedFixed(T, name=name)
