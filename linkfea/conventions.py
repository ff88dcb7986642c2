"""The conventions of linkfea, stated once.

Units
    length mm, force N, stress and moduli MPa (N/mm²), angle rad.
    Compliance entries are therefore mm/N (force→translation), 1/N
    (moment→translation and force→rotation) and rad/(N·mm) (moment→rotation).

Wrench and twist
    A wrench is ``w = [Fx, Fy, Fz, Mx, My, Mz]`` (N, N·mm), a small twist is
    ``t = [dx, dy, dz, rx, ry, rz]`` (mm, rad); both are expressed in the same
    frame and about the same point.  A compliance ``C`` maps wrench to twist,
    ``t = C @ w``; the stiffness is ``K = inv(C)``.

Link frame
    The origin sits at the link's reference point (its far joint centre), the
    x axis runs along the link from the clamped end towards the reference
    point.  The clamped end of a straight link of length ``L`` is at
    ``x = -L``.  For a cantilever this frame gives eq. 13 of Pashkevich,
    Chablat & Wenger with ``C[uy, Mz] = +L²/(2 E Iz)`` and
    ``C[uz, My] = -L²/(2 E Iy)``.

Frame change
    If a frame B is located in frame A by rotation ``R`` (columns: B's axes in
    A) and origin ``p`` (B's origin in A), a twist about B's origin in B
    coordinates maps to A's origin in A coordinates by ``t_A = Ad @ t_B`` with
    ``Ad = [[R, skew(p) R], [0, R]]``, and a wrench by
    ``w_A = Ad^{-T} w_B``.  Hence ``C_A = Ad C_B Ad^T`` (see
    :func:`transform_compliance`).

>>> import numpy as np
>>> C = np.diag([1.0, 2, 3, 4, 5, 6])
>>> R = rotation_matrix([0, 0, 1], np.pi / 2)
>>> Ca = transform_compliance(C, R, np.zeros(3))
>>> bool(np.allclose(np.diag(Ca), [2, 1, 3, 5, 4, 6]))
True
"""

from __future__ import annotations

import numpy as np

#: Names of the six wrench components, in order.
WRENCH = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
#: Names of the six twist components, in order.
TWIST = ("dx", "dy", "dz", "rx", "ry", "rz")
#: Units of the twist components per unit of the wrench components (rows: twist, cols: wrench).
UNITS = (("mm/N",) * 3 + ("1/N",) * 3,) * 3 + (("1/N",) * 3 + ("rad/(N·mm)",) * 3,) * 3


def skew(v) -> np.ndarray:
    """Cross-product matrix: ``skew(a) @ b == np.cross(a, b)``.

    >>> bool(np.allclose(skew([1, 2, 3]) @ [4, 5, 6], np.cross([1, 2, 3], [4, 5, 6])))
    True
    """
    x, y, z = np.asarray(v, dtype=float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rotation_matrix(axis, angle: float) -> np.ndarray:
    """Rotation by ``angle`` (rad) about the unit vector ``axis`` (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    K = skew(a)
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def adjoint(R, p) -> np.ndarray:
    """6×6 twist transformation ``[[R, skew(p) R], [0, R]]`` from frame B to frame A.

    Parameters
    ----------
    R : (3, 3) array_like
        Orientation of B in A (columns are B's axes in A coordinates).
    p : (3,) array_like
        Origin of B in A coordinates, mm.
    """
    R = np.asarray(R, dtype=float)
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = R
    Ad[3:, 3:] = R
    Ad[:3, 3:] = skew(p) @ R
    return Ad


def transform_compliance(C, R, p) -> np.ndarray:
    """Express a compliance given in frame B in frame A: ``Ad C Adᵀ``.

    Parameters
    ----------
    C : (6, 6) array_like
        Compliance in frame B, about B's origin.
    R, p
        Pose of B in A, see :func:`adjoint`.
    """
    Ad = adjoint(R, p)
    return Ad @ np.asarray(C, dtype=float) @ Ad.T


def transform_stiffness(K, R, p) -> np.ndarray:
    """Express a stiffness given in frame B in frame A: ``Ad⁻ᵀ K Ad⁻¹``."""
    Adi = np.linalg.inv(adjoint(R, p))
    return Adi.T @ np.asarray(K, dtype=float) @ Adi
