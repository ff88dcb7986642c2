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

from dataclasses import dataclass

import numpy as np

from .errors import InputError

#: Names of the six wrench components, in order.
WRENCH = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
#: Names of the six twist components, in order.
TWIST = ("dx", "dy", "dz", "rx", "ry", "rz")
#: Units of the twist components per unit of the wrench components (rows: twist, cols: wrench).
UNITS = (("mm/N",) * 3 + ("1/N",) * 3,) * 3 + (("1/N",) * 3 + ("rad/(N·mm)",) * 3,) * 3


#: Named coordinate axes accepted wherever an axis is given.
AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0),
        "-x": (-1.0, 0.0, 0.0), "-y": (0.0, -1.0, 0.0), "-z": (0.0, 0.0, -1.0)}


def axis_vector(axis) -> np.ndarray:
    """An axis as a unit 3-vector: ``"x"``, ``"-y"``, … (:data:`AXES`) or any non-zero finite 3-vector.

    Raises :class:`~linkfea.errors.InputError` naming the valid choices otherwise.
    """
    if isinstance(axis, str):
        if axis not in AXES:
            raise InputError(f"axis = {axis!r}: must be one of {sorted(AXES)} or a 3-vector")
        return np.array(AXES[axis])
    a = np.asarray(axis, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) == 0.0:
        raise InputError(f"axis = {axis!r}: must be a non-zero finite 3-vector or one of {sorted(AXES)}")
    return a / np.linalg.norm(a)


def skew(v) -> np.ndarray:
    """Cross-product matrices: ``skew(a) @ b == np.cross(a, b)``; ``(..., 3) -> (..., 3, 3)``.

    >>> bool(np.allclose(skew([1, 2, 3]) @ [4, 5, 6], np.cross([1, 2, 3], [4, 5, 6])))
    True
    >>> skew(np.ones((4, 3))).shape
    (4, 3, 3)
    """
    a = np.asarray(v, dtype=float)
    if a.shape[-1:] != (3,):
        raise ValueError(f"skew needs (..., 3) vectors, got shape {a.shape}")
    z = np.zeros(a.shape[:-1])
    x, y, w = a[..., 0], a[..., 1], a[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2)


def rotation_matrix(axis, angle) -> np.ndarray:
    """Active right-handed rotation by ``angle`` (rad) about ``axis`` (see :func:`axis_vector`).

    ``angle`` scalar or any shape; returns ``angle.shape + (3, 3)``.  About a coordinate axis the
    plane rotation is filled directly (exact zeros and ones); otherwise Rodrigues'
    ``c I + s skew(a) + (1 − c) a aᵀ``.

    >>> bool(np.allclose(rotation_matrix("z", np.pi / 2) @ [1, 0, 0], [0, 1, 0]))
    True
    >>> rotation_matrix([0, 0, 1], np.zeros(5)).shape
    (5, 3, 3)
    """
    a = axis_vector(axis)
    ang = np.asarray(angle, dtype=float)
    s, c = np.sin(ang), np.cos(ang)
    k = np.flatnonzero(np.abs(a) == 1.0)
    if k.size == 1:                                   # ±x, ±y, ±z: fill the plane rotation
        i = int(k[0])
        j, l = (i + 1) % 3, (i + 2) % 3
        sg = a[i]
        R = np.zeros(ang.shape + (3, 3))
        R[..., i, i] = 1.0
        R[..., j, j] = R[..., l, l] = c
        R[..., j, l] = -sg * s
        R[..., l, j] = sg * s
        return R
    return (c[..., None, None] * np.eye(3) + s[..., None, None] * skew(a)
            + (1.0 - c)[..., None, None] * np.outer(a, a))


def adjoint(R, p) -> np.ndarray:
    """6×6 twist transformations ``[[R, skew(p) R], [0, R]]`` from frame B to frame A, batched.

    Parameters
    ----------
    R : (..., 3, 3) array_like
        Orientation of B in A (columns are B's axes in A coordinates).
    p : (..., 3) array_like
        Origin of B in A coordinates, mm.

    Returns
    -------
    (..., 6, 6)
        Leading dimensions broadcast between ``R`` and ``p``.
    """
    R = np.asarray(R, dtype=float)
    p = np.asarray(p, dtype=float)
    shape = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    R = np.broadcast_to(R, shape + (3, 3))
    Ad = np.zeros(shape + (6, 6))
    Ad[..., :3, :3] = R
    Ad[..., 3:, 3:] = R
    Ad[..., :3, 3:] = np.cross(np.broadcast_to(p, shape + (3,))[..., :, None], R, axis=-2)   # skew(p) @ R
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
    return Ad @ np.asarray(C, dtype=float) @ np.swapaxes(Ad, -1, -2)


def transform_stiffness(K, R, p) -> np.ndarray:
    """Express a stiffness given in frame B in frame A: ``Ad⁻ᵀ K Ad⁻¹``."""
    Adi = np.linalg.inv(adjoint(R, p))
    return np.swapaxes(Adi, -1, -2) @ np.asarray(K, dtype=float) @ Adi


@dataclass(frozen=True, eq=False)
class PrincipalCompliances:
    """Principal compliances: eigen-decomposition of the symmetric parts of the two 3×3 diagonal
    blocks of compliance matrices, batched over leading dimensions ``...``.

    Sort order: **ascending** — the largest (the headline figure) is the last, ``[..., -1]``
    (:attr:`largest_translational`, :attr:`largest_rotational`).  Ascending is numpy's ``eigh``
    order and the order the results schema (``docs/results-schema.md``, version 1) publishes.

    Attributes
    ----------
    translational : (..., 3)
        Eigenvalues of ``sym(C[:3, :3])``, mm/N, ascending.
    rotational : (..., 3)
        Eigenvalues of ``sym(C[3:, 3:])``, rad/(N·mm), ascending.
    translational_directions, rotational_directions : (..., 3, 3)
        Unit eigenvectors as COLUMNS, in the order of the eigenvalues, in the matrix's frame.
    """

    translational: np.ndarray
    rotational: np.ndarray
    translational_directions: np.ndarray
    rotational_directions: np.ndarray

    @property
    def largest_translational(self) -> np.ndarray:
        """The largest principal translational compliance, (...), mm/N."""
        return self.translational[..., -1]

    @property
    def largest_rotational(self) -> np.ndarray:
        """The largest principal rotational compliance, (...), rad/(N·mm)."""
        return self.rotational[..., -1]

    def as_dict(self) -> dict[str, np.ndarray]:
        """``{"translational": values, "rotational": values}``."""
        return {"translational": self.translational, "rotational": self.rotational}


def principal_compliances(C) -> PrincipalCompliances:
    """Principal translational and rotational compliances of ``C`` (..., 6, 6), ascending.

    Parameters
    ----------
    C : (..., 6, 6) array_like
        Compliances (mm/N, 1/N, rad/(N·mm)); only the symmetric parts of the diagonal 3×3 blocks enter.

    Raises
    ------
    InputError
        If ``C`` is not (..., 6, 6) or has non-finite entries.

    >>> p = principal_compliances(np.diag([3.0, 1, 2, 6, 5, 4]))
    >>> p.translational.tolist(), p.rotational.tolist(), float(p.largest_rotational)
    ([1.0, 2.0, 3.0], [4.0, 5.0, 6.0], 6.0)
    >>> principal_compliances(np.broadcast_to(np.eye(6), (7, 2, 6, 6))).translational.shape
    (7, 2, 3)
    """
    C = np.asarray(C, dtype=float)
    if C.shape[-2:] != (6, 6):
        raise InputError(f"compliance has shape {C.shape}: must be (..., 6, 6)")
    if not np.all(np.isfinite(C)):
        raise InputError("compliance has non-finite entries")
    sym = 0.5 * (C + np.swapaxes(C, -1, -2))
    lt, vt = np.linalg.eigh(sym[..., :3, :3])
    lr, vr = np.linalg.eigh(sym[..., 3:, 3:])
    return PrincipalCompliances(lt, lr, vt, vr)
