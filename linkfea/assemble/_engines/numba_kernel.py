"""The compiled (numba) engine of the workspace maps: :mod:`.numpy_kernel`'s algorithm in one loop.

Same algorithm, one compiled loop over postures (``prange``, both cores) instead of numpy calls
on tiny matrices: per posture and chain the prefix frames, ``S = Σ A C Aᵀ``, the ``J_q`` columns,
``K_i = S⁻¹ − S⁻¹J_q (J_qᵀS⁻¹J_q)⁻¹J_qᵀS⁻¹`` (Jacobi-scaled Cholesky inverses), then per posture
``C_m = K_m⁻¹``, a Frobenius condition estimate, the residual check and the principal
compliances.  A chain is packed into plain arrays by :func:`pack_chain` (any chain of
:mod:`linkfea.assemble.chain` elements: fixed transforms, joints, springs with an SPD compliance,
and singular-stiffness springs whose null direction is a local coordinate axis, as the
parallelogram's).  Used only when numba is importable (:data:`AVAILABLE`).
"""

from __future__ import annotations

import numpy as np

try:  # pragma: no cover - depends on the environment
    from numba import njit, prange
    AVAILABLE = True
except Exception:  # noqa: BLE001
    AVAILABLE = False

from ..chain import Fixed, Joint
from .elements import closed_form_parallelogram, coordinate_axis
from .numpy_kernel import DET_MIN
from .result import EngineResult

#: Engine name.
NAME = "numba"

#: LLVM fast-math flags: reassociation and contraction (vectorised sums, FMA) but NOT no-NaN/no-inf,
#: so that the kernel's "not a positive pivot" tests still see NaN.
_FM = {"reassoc", "contract", "nsz", "arcp"}

#: Element kinds in a packed chain.
K_TRANSFORM, K_ACTUATED, K_PASSIVE, K_COMPLIANCE, K_SINGULAR = 0, 1, 2, 3, 4
MAX_Q = 12


def pack_chain(chain, P: int):
    """Plain arrays describing ``chain`` for the compiled kernel (see module docstring).

    Runs of constant fixed transforms are multiplied here and merged into the next element's own
    transform (the kernel records each element's frame after multiplying by it, as the VJM core does).
    """
    rows = []               # (kind, T (4,4)|(P,4,4), twist, kact, M, null_axis)
    pending = None

    def merged(T):
        if pending is None:
            return T
        return pending @ T

    for e in chain.elements:
        if isinstance(e, Fixed):
            if e.T.ndim == 2 or e.T.shape[0] == 1:
                T = e.T.reshape(4, 4)
                pending = T if pending is None else pending @ T
            else:
                rows.append((K_TRANSFORM, merged(e.T), None, 0.0, None, -1, None))
                pending = None
            continue
        if isinstance(e, Joint):
            ax = coordinate_axis(e.axis)
            jinfo = None
            if ax is not None and e.value.ndim == 1 and e.value.shape[0] > 1:
                T = np.eye(4) if pending is None else pending      # the motion is applied in the kernel
                jinfo = (ax[0] + (3 if e.kind == "prismatic" else 0), ax[1], e.value)
            else:
                T = merged(e.transform())
            pending = None
            if e.role == "locked":
                rows.append((K_TRANSFORM, T, None, 0.0, None, -1, jinfo))
            else:
                kind = K_ACTUATED if e.role == "actuated" else K_PASSIVE
                rows.append((kind, T, e.twist, 1.0 / e.stiffness if e.role == "actuated" else 0.0, None, -1,
                             jinfo))
            continue
        T = np.eye(4) if pending is None else pending
        pending = None
        if e.null.shape[-1] == 0:
            rows.append((K_COMPLIANCE, T, None, 0.0, e.compliance_range, -1, None))
        else:
            nl = e.null.reshape(-1, 6, e.null.shape[-1])
            if e.null.shape[-1] != 1 or not np.all(np.abs(nl[:, :, 0]) == np.abs(nl[0, :, 0])) \
                    or np.count_nonzero(nl[0, :, 0]) != 1:
                raise ValueError("compiled kernel: singular spring without a coordinate-axis null direction")
            rows.append((K_SINGULAR, T, None, 0.0, e.stiffness, int(np.argmax(np.abs(nl[0, :, 0]))), None))
    if pending is not None:
        rows.append((K_TRANSFORM, pending, None, 0.0, None, -1, None))
    n = len(rows)
    kinds = np.array([r[0] for r in rows], np.int64)
    t_idx = -np.ones(n, np.int64)
    Tc = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    twists = np.zeros((n, 6))
    kact = np.array([r[3] for r in rows], float)
    m_idx = -np.ones(n, np.int64)
    m_bat = np.zeros(n, np.bool_)
    null_axis = np.array([r[5] for r in rows], np.int64)
    jax = -np.ones(n, np.int64)
    jsg = np.ones(n)
    jvi = -np.ones(n, np.int64)
    jv = []
    Tb, mats_c, mats_b = [], [], []
    for i, (kind, T, tw, _, M, _, jinfo) in enumerate(rows):
        if jinfo is not None:
            jax[i], jsg[i], jvi[i] = jinfo[0], jinfo[1], len(jv)
            jv.append(np.broadcast_to(jinfo[2], (P,)))
        if T.ndim == 3 and T.shape[0] > 1:
            t_idx[i] = len(Tb)
            Tb.append(T)
        else:
            Tc[i] = T.reshape(4, 4)
            if np.array_equal(Tc[i], np.eye(4)):
                t_idx[i] = -2                                   # identity: the kernel skips the product
        if tw is not None:
            twists[i] = tw
        if M is not None:
            if M.ndim == 3 and M.shape[0] > 1:
                m_bat[i] = True
                m_idx[i] = len(mats_b)
                mats_b.append(M)
            else:
                m_idx[i] = len(mats_c)
                mats_c.append(M.reshape(6, 6))
    Tb = _stack(Tb, (0, P, 4, 4))
    mats_b = _stack(mats_b, (0, P, 6, 6))
    mats_c = _stack(mats_c, (0, 6, 6))
    jv = np.stack(jv) if jv else np.zeros((0, P))
    return kinds, t_idx, Tc, Tb, twists, kact, m_idx, m_bat, mats_c, mats_b, null_axis, jax, jsg, jvi, jv


def _stack(arrs, empty_shape):
    """``np.stack(arrs)`` as a C-contiguous float array; a single array becomes a view (no copy)."""
    if not arrs:
        return np.zeros(empty_shape)
    if len(arrs) == 1 and arrs[0].flags.writeable:     # (read-only views would compile a new signature)
        return np.ascontiguousarray(arrs[0], dtype=float)[None]
    return np.stack(arrs)


if AVAILABLE:  # pragma: no branch

    @njit(cache=True, error_model="numpy", fastmath=_FM)
    def _spd_inv(A, out, n, d, L, Li):
        """Inverse of the leading n×n block of an SPD matrix by Jacobi-scaled Cholesky.

        ``d`` (≥ n), ``L``, ``Li`` (≥ n×n) are work buffers.  Returns the determinant of the scaled
        matrix (in (0, 1] when SPD; 0 when a pivot is not positive).
        """
        for i in range(n):
            if not A[i, i] > 0.0:
                return 0.0
            d[i] = 1.0 / np.sqrt(A[i, i])
        det = 1.0
        for j in range(n):
            s = A[j, j] * d[j] * d[j]
            for k in range(j):
                s -= L[j, k] * L[j, k]
            if not s > 0.0:
                return 0.0
            det *= s
            L[j, j] = np.sqrt(s)
            for i in range(j + 1, n):
                t = A[i, j] * d[i] * d[j]
                for k in range(j):
                    t -= L[i, k] * L[j, k]
                L[i, j] = t / L[j, j]
        for i in range(n):
            Li[i, i] = 1.0 / L[i, i]
            for j in range(i):
                t = 0.0
                for k in range(j, i):
                    t -= L[i, k] * Li[k, j]
                Li[i, j] = t / L[i, i]
        for i in range(n):
            for j in range(i, n):
                t = 0.0
                for k in range(j, n):
                    t += Li[k, i] * Li[k, j]
                out[i, j] = t * d[i] * d[j]
                out[j, i] = out[i, j]
        return det

    @njit(cache=True, error_model="numpy", fastmath=_FM, inline="always")
    def _adjoint(R, r0, r1, r2, A):
        """``A = [[R, skew(r) R], [0, R]]`` (:func:`linkfea.conventions.adjoint`, hand-written for numba)."""
        for i in range(6):
            for j in range(6):
                A[i, j] = 0.0
        for i in range(3):
            for j in range(3):
                A[i, j] = R[i, j]
                A[3 + i, 3 + j] = R[i, j]
        for j in range(3):
            A[0, 3 + j] = r1 * R[2, j] - r2 * R[1, j]
            A[1, 3 + j] = r2 * R[0, j] - r0 * R[2, j]
            A[2, 3 + j] = r0 * R[1, j] - r1 * R[0, j]

    @njit(cache=True, parallel=True, error_model="numpy", fastmath=_FM)
    def chain_kernel(kinds, t_idx, Tc, Tb, twists, kact, m_idx, m_bat, mats_c, mats_b, null_axis, jax, jsg,
                     jvi, jv, K_out, det_out):
        P = K_out.shape[0]
        n = kinds.shape[0]
        nch = min(P, 64)
        for c in prange(nch):
            # work buffers, once per block of postures (numba would otherwise allocate per posture)
            T = np.empty((4, 4))
            Tn = np.empty((4, 4))
            Rs = np.empty((n, 3, 3))
            ps = np.empty((n, 3))
            pe = np.empty(3)
            S = np.empty((6, 6))
            J = np.empty((6, MAX_Q))
            A = np.empty((6, 6))
            AC = np.empty((6, 6))
            Cr = np.empty((6, 6))
            col = np.empty(6)
            Ms = np.empty((5, 5))
            Mi = np.empty((5, 5))
            Si = np.empty((6, 6))
            G = np.empty((6, MAX_Q))
            GH = np.empty((6, MAX_Q))
            H = np.empty((MAX_Q, MAX_Q))
            Hi = np.empty((MAX_Q, MAX_Q))
            wd = np.empty(MAX_Q)
            wL = np.zeros((MAX_Q, MAX_Q))
            wLi = np.zeros((MAX_Q, MAX_Q))
            _chain_block(c * P // nch, (c + 1) * P // nch, kinds, t_idx, Tc, Tb, twists, kact, m_idx, m_bat, mats_c, mats_b, null_axis,
                           jax, jsg, jvi, jv, K_out, det_out, T, Tn, Rs, ps, pe, S, J, A, AC, Cr, col, Ms, Mi, Si, G, GH, H, Hi,
                           wd, wL, wLi)

    @njit(cache=True, error_model="numpy", fastmath=_FM)
    def _chain_block(p0, p1, kinds, t_idx, Tc, Tb, twists, kact, m_idx, m_bat, mats_c, mats_b, null_axis, jax, jsg,
                   jvi, jv, K_out,
                   det_out, T, Tn, Rs, ps, pe, S, J, A, AC, Cr, col, Ms, Mi, Si, G, GH, H, Hi, wd, wL, wLi):
        for p in range(p0, p1):
            n = kinds.shape[0]
            for i in range(4):
                for j in range(4):
                    T[i, j] = 1.0 if i == j else 0.0
            for e in range(n):
                if t_idx[e] != -2:                               # rigid (last rows 0 0 0 1): 3×4 product
                    E = Tc[e] if t_idx[e] < 0 else Tb[t_idx[e], p]
                    for i in range(3):
                        for j in range(4):
                            Tn[i, j] = T[i, 0] * E[0, j] + T[i, 1] * E[1, j] + T[i, 2] * E[2, j]
                        Tn[i, 3] += T[i, 3]
                    for i in range(3):
                        for j in range(4):
                            T[i, j] = Tn[i, j]
                ja = jax[e]
                if ja >= 3:                                      # prismatic along ±e_k
                    v = jsg[e] * jv[jvi[e], p]
                    for i in range(3):
                        T[i, 3] += v * T[i, ja - 3]
                elif ja >= 0:                                    # revolute about ±e_k: mix two columns
                    v = jv[jvi[e], p]
                    cs, sn = np.cos(v), jsg[e] * np.sin(v)
                    ci, cj = (ja + 1) % 3, (ja + 2) % 3
                    for i in range(3):
                        a_, b_ = T[i, ci], T[i, cj]
                        T[i, ci] = cs * a_ + sn * b_
                        T[i, cj] = cs * b_ - sn * a_
                for i in range(3):
                    ps[e, i] = T[i, 3]
                    for j in range(3):
                        Rs[e, i, j] = T[i, j]
            for i in range(3):
                pe[i] = T[i, 3]
            for i in range(6):
                for j in range(6):
                    S[i, j] = 0.0
            m = 0
            for e in range(n):
                k = kinds[e]
                if k == K_TRANSFORM:
                    continue
                R = Rs[e]
                r0 = ps[e, 0] - pe[0]
                r1 = ps[e, 1] - pe[1]
                r2 = ps[e, 2] - pe[2]
                if k == K_ACTUATED or k == K_PASSIVE:
                    for i in range(3):
                        col[i] = R[i, 0] * twists[e, 0] + R[i, 1] * twists[e, 1] + R[i, 2] * twists[e, 2]
                        col[3 + i] = R[i, 0] * twists[e, 3] + R[i, 1] * twists[e, 4] + R[i, 2] * twists[e, 5]
                    w0, w1, w2 = col[3], col[4], col[5]          # v + w × (p_end − p) = v − w × r
                    col[0] -= w1 * r2 - w2 * r1
                    col[1] -= w2 * r0 - w0 * r2
                    col[2] -= w0 * r1 - w1 * r0
                    if k == K_ACTUATED:
                        cc = kact[e]
                        for i in range(6):
                            for j in range(6):
                                S[i, j] += cc * col[i] * col[j]
                    else:
                        for i in range(6):
                            J[i, m] = col[i]
                        m += 1
                    continue
                _adjoint(R, r0, r1, r2, A)                       # A = [[R, skew(r) R], [0, R]]
                M = mats_b[m_idx[e], p] if m_bat[e] else mats_c[m_idx[e]]
                if k == K_COMPLIANCE:
                    for i in range(6):
                        for j in range(6):
                            Cr[i, j] = M[i, j]
                else:
                    a = null_axis[e]
                    ii = 0
                    for i in range(6):
                        if i == a:
                            continue
                        jj = 0
                        for j in range(6):
                            if j == a:
                                continue
                            Ms[ii, jj] = M[i, j]
                            jj += 1
                        ii += 1
                    if _spd_inv(Ms, Mi, 5, wd, wL, wLi) <= 0.0:
                        det_out[p] = 0.0
                    for i in range(6):
                        for j in range(6):
                            Cr[i, j] = 0.0
                    ii = 0
                    for i in range(6):
                        if i == a:
                            continue
                        jj = 0
                        for j in range(6):
                            if j == a:
                                continue
                            Cr[i, j] = Mi[ii, jj]
                            jj += 1
                        ii += 1
                    for i in range(6):
                        J[i, m] = A[i, a]
                    m += 1
                for i in range(6):                               # A C Aᵀ; A[3:, :3] = 0 is skipped
                    l0 = 0 if i < 3 else 3
                    for j in range(6):
                        t = 0.0
                        for l in range(l0, 6):
                            t += A[i, l] * Cr[l, j]
                        AC[i, j] = t
                for i in range(6):
                    for j in range(i, 6):
                        l0 = 0 if j < 3 else 3
                        t = 0.0
                        for l in range(l0, 6):
                            t += AC[i, l] * A[j, l]
                        S[i, j] += t
                        if j != i:
                            S[j, i] += t
            dS = _spd_inv(S, Si, 6, wd, wL, wLi)
            if m == 0:
                for i in range(6):
                    for j in range(6):
                        K_out[p, i, j] = Si[i, j]
                det_out[p] = min(det_out[p], dS)
                continue
            for i in range(6):
                for j in range(m):
                    t = 0.0
                    for l in range(6):
                        t += Si[i, l] * J[l, j]
                    G[i, j] = t
            for i in range(m):
                for j in range(m):
                    t = 0.0
                    for l in range(6):
                        t += J[l, i] * G[l, j]
                    H[i, j] = t
            dH = _spd_inv(H, Hi, m, wd, wL, wLi)
            for i in range(6):
                for j in range(m):
                    t = 0.0
                    for l in range(m):
                        t += G[i, l] * Hi[l, j]
                    GH[i, j] = t
            for i in range(6):
                for j in range(i, 6):
                    t = Si[i, j]
                    for l in range(m):
                        t -= GH[i, l] * G[j, l]
                    K_out[p, i, j] = t
                    K_out[p, j, i] = t
            det_out[p] = min(det_out[p], min(dS, dH))

    @njit(cache=True, error_model="numpy", fastmath=_FM)
    def _eig3(A, out):
        """Eigenvalues of a symmetric 3×3 matrix into ``out``, ascending (closed form, as
        :func:`linkfea.assemble.smalllinalg.sym3_eigvals`)."""
        a00, a11, a22 = A[0, 0], A[1, 1], A[2, 2]
        a01, a02, a12 = A[0, 1], A[0, 2], A[1, 2]
        q = (a00 + a11 + a22) / 3.0
        p1 = a01 * a01 + a02 * a02 + a12 * a12
        b00, b11, b22 = a00 - q, a11 - q, a22 - q
        p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1
        pp = np.sqrt(p2 / 6.0)
        if pp == 0.0:
            out[0] = out[1] = out[2] = q
            return
        det = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02)
        r = det / (2.0 * pp ** 3)
        r = min(1.0, max(-1.0, r))
        phi = np.arccos(r) / 3.0
        out[2] = q + 2.0 * pp * np.cos(phi)                     # ascending, as sym3_eigvals
        out[0] = q + 2.0 * pp * np.cos(phi + 2.0 * np.pi / 3.0)
        out[1] = 3.0 * q - out[0] - out[2]

    @njit(cache=True, parallel=True, error_model="numpy", fastmath=_FM)
    def manipulator_kernel(K, C_out, cond_out, res_out, det_out, tr_out, rot_out):
        P = K.shape[0]
        nch = min(P, 64)
        for c in prange(nch):                 # blocks of postures: work buffers once per block
            Cp = np.empty((6, 6))
            wd = np.empty(6)
            wL = np.zeros((6, 6))
            wLi = np.zeros((6, 6))
            D = np.ones(6)
            Ks = np.empty((6, 6))
            Cs = np.empty((6, 6))
            for p in range(c * P // nch, (c + 1) * P // nch):
                Kp = K[p]
                for i in range(6):
                    for j in range(i + 1, 6):
                        s = 0.5 * (Kp[i, j] + Kp[j, i])
                        Kp[i, j] = s
                        Kp[j, i] = s
                det_out[p] = _spd_inv(Kp, Cp, 6, wd, wL, wLi)
                C_out[p] = Cp
                trt = Kp[0, 0] + Kp[1, 1] + Kp[2, 2]
                trr = Kp[3, 3] + Kp[4, 4] + Kp[5, 5]
                ell = np.sqrt(abs(trr / trt)) if trt != 0.0 else 1.0
                if not ell > 0.0:
                    ell = 1.0
                for i in range(3, 6):
                    D[i] = 1.0 / ell
                fk = 0.0
                fc = 0.0
                for i in range(6):
                    for j in range(6):
                        Ks[i, j] = Kp[i, j] * D[i] * D[j]
                        Cs[i, j] = Cp[i, j] / (D[i] * D[j])
                        fk += Ks[i, j] * Ks[i, j]
                        fc += Cs[i, j] * Cs[i, j]
                cond_out[p] = np.sqrt(fk * fc)
                res = 0.0
                for i in range(6):
                    for j in range(6):
                        t = -1.0 if i == j else 0.0
                        for l in range(6):
                            t += Cs[i, l] * Ks[l, j]
                        res = max(res, abs(t))
                res_out[p] = res
                _eig3(Cp[:3, :3], tr_out[p])
                _eig3(Cp[3:, 3:], rot_out[p])


def manipulator_kc(chains, P: int, *, cond_max: float, det_min: float = DET_MIN) -> EngineResult:
    """Compiled equivalent of :func:`.numpy_kernel.manipulator_kc` (the same record)."""
    K = np.zeros((P, 6, 6))
    ok = np.ones(P, bool)
    for ch in chains:
        Ki = np.empty((P, 6, 6))
        det = np.ones(P)
        chain_kernel(*pack_chain(ch, P), Ki, det)
        K += Ki
        ok &= np.isfinite(det) & (det > det_min)
    C = np.empty((P, 6, 6))
    cond, res, det = np.empty(P), np.empty(P), np.empty(P)
    tr, rot = np.empty((P, 3)), np.empty((P, 3))
    manipulator_kernel(K, C, cond, res, det, tr, rot)
    ok &= np.isfinite(det) & (det > det_min) & np.isfinite(cond) & (cond < cond_max) & (res < 1e-6)
    return EngineResult(K=K, C=C, condition=cond, rank=np.full(P, 6), ok=ok, translational=tr, rotational=rot)


def parallelogram_elements(bar_compliance, length, width, q, *, model: str, name: str = "plg") -> tuple:
    """This engine's realisation of a parallelogram: closed-form springs without the range compliance,
    the two rotations as locked joints (see :func:`.elements.closed_form_parallelogram`)."""
    return closed_form_parallelogram(bar_compliance, length, width, q, model=model, name=name, with_range=False)
