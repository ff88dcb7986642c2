"""Batched linear algebra on many small symmetric matrices (n ≤ 6), vectorised over the batch.

numpy's LAPACK-backed ``eigh``/``inv`` loop over the batch in C but pay a per-matrix
overhead that dominates for 6×6 matrices (eigh: ~13 µs each).  These kernels work on
whole batches with elementwise numpy operations instead (the Python loop is over the
n² entries, not over the postures), which is several times faster for P ≳ 1000.

:func:`spd_inverse`
    THE inverse of symmetric positive definite matrices of the VJM code (the robust chain
    stiffness and the numpy engine): Cholesky factorisation, with two regularity measures
    returned so that the caller can tell a (numerically) singular matrix.  The compiled engine
    has the same algorithm hand-written for numba (tested equal to this one).
:func:`sym3_eigvals`
    Closed-form (trigonometric) eigenvalues of symmetric 3×3 matrices (the numpy engine's
    principal compliances; tested equal to :func:`linkfea.conventions.principal_compliances`).

(A vectorised cyclic Jacobi eigen-solver was tried and was slower than LAPACK's eigh.)

>>> import numpy as np
>>> A = np.array([[[4.0, 1, 0], [1, 3, 0], [0, 0, 1]]])
>>> inv, ratio, det = spd_inverse(A)
>>> bool(np.allclose(inv[0] @ A[0], np.eye(3)))
True
>>> bool(np.allclose(sym3_eigvals(A), np.linalg.eigvalsh(A)))
True
"""

from __future__ import annotations

import numpy as np


def spd_inverse(M: np.ndarray):
    """Inverse of SPD matrices ``M`` (P, n, n) by an elementwise Cholesky factorisation.

    Returns
    -------
    inv : (P, n, n)
        ``M⁻¹`` (garbage where a measure is 0).
    pivot_ratio : (P,)
        ``(min_i L_ii / max_i L_ii)²`` — ~ 1/cond; 0 where the factorisation broke down.
    scaled_det : (P,)
        ``det(D M D)`` with ``D = diag(M)^(-1/2)`` (Jacobi scaling: units drop out), in (0, 1] for SPD
        input, small when ill-conditioned; 0 where the factorisation broke down.  Cholesky needs no
        equilibration (van der Sluis), so this is ``Π L_ii² / Π M_ii`` of the unscaled factor.
    """
    M = np.asarray(M, dtype=float)
    P, n, _ = M.shape
    A = np.moveaxis(M, 0, -1)                       # (n, n, P) views: A[i][j] is a (P,) vector
    L = [[None] * n for _ in range(n)]
    d = np.empty((n, P))
    bad = np.zeros(P, bool)
    for j in range(n):
        s = A[j, j].copy()
        for k in range(j):
            s -= L[j][k] * L[j][k]
        bad |= ~(s > 0)
        dj = np.sqrt(np.where(s > 0, s, 1.0))
        d[j] = np.where(s > 0, dj, 0.0)
        inv_dj = 1.0 / dj
        L[j][j] = dj
        for i in range(j + 1, n):
            s = A[i, j].copy()
            for k in range(j):
                s -= L[i][k] * L[j][k]
            L[i][j] = s * inv_dj
    # inverse of L (lower triangular): Li[i][j], j <= i
    Li = [[None] * n for _ in range(n)]
    for i in range(n):
        Li[i][i] = 1.0 / L[i][i]
        for j in range(i):
            s = L[i][j] * Li[j][j]
            for k in range(j + 1, i):
                s = s + L[i][k] * Li[k][j]
            Li[i][j] = -s * Li[i][i]
    # M⁻¹ = Liᵀ Li: (M⁻¹)_{jk} = Σ_{i ≥ max(j,k)} Li[i][j] Li[i][k]
    out = np.empty((n, n, P))
    for j in range(n):
        for k in range(j, n):
            s = Li[k][j] * Li[k][k]
            for i in range(k + 1, n):
                s = s + Li[i][j] * Li[i][k]
            out[j, k] = s
            out[k, j] = s
    ratio = np.where(bad, 0.0, (d.min(axis=0) / np.where(bad, 1.0, d.max(axis=0))) ** 2)
    dg = np.stack([A[j, j] for j in range(n)])
    with np.errstate(invalid="ignore", divide="ignore"):
        det = np.where(bad, 0.0, np.prod(d * d / np.where(dg > 0, dg, np.inf), axis=0))
    return np.moveaxis(out, -1, 0), ratio, np.where(np.isfinite(det), det, 0.0)


def sym3_eigvals(A: np.ndarray) -> np.ndarray:
    """Eigenvalues (ascending) of symmetric 3×3 matrices (P, 3, 3), closed form (Smith, 1961).

    Accurate to ~1e-15 relative for well separated eigenvalues and to ~1e-8 relative of the
    norm when two nearly coincide (the arccos is flat there).
    """
    A = np.asarray(A, dtype=float)
    a00, a11, a22 = A[:, 0, 0], A[:, 1, 1], A[:, 2, 2]
    a01, a02, a12 = 0.5 * (A[:, 0, 1] + A[:, 1, 0]), 0.5 * (A[:, 0, 2] + A[:, 2, 0]), 0.5 * (A[:, 1, 2] + A[:, 2, 1])
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = (b00 ** 2 + b11 ** 2 + b22 ** 2 + 2.0 * (a01 ** 2 + a02 ** 2 + a12 ** 2)) / 6.0
    p = np.sqrt(p2)
    ps = np.where(p > 0, p, 1.0)
    det = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02))
    r = np.clip(det / (2.0 * ps ** 3), -1.0, 1.0)
    phi = np.arccos(r) / 3.0
    e3 = q + 2.0 * p * np.cos(phi)
    e1 = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    e2 = 3.0 * q - e1 - e3
    return np.sort(np.stack([e1, e2, e3], axis=1), axis=1)
