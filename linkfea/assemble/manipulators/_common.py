"""Shared helpers of the manipulator modules: homogeneous matrices and input checks.

All transforms are 4×4 homogeneous matrices; the batched ones have shape ``(P, 4, 4)``
for ``P`` postures.  Rotations come from :func:`linkfea.conventions.rotation_matrix`
(active, right-handed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...bounds import ACTUATOR_MAX, COORD_MAX
from ...errors import InputError, KinematicsError, check_array, check_number

def homogeneous(R=None, p=None, *, batch: tuple = ()) -> np.ndarray:
    """Homogeneous matrix from a rotation ``R`` (``(..., 3, 3)``) and a translation ``p`` (``(..., 3)``), mm."""
    shapes = [batch]
    if R is not None:
        R = np.asarray(R, dtype=float)
        shapes.append(R.shape[:-2])
    if p is not None:
        p = np.asarray(p, dtype=float)
        shapes.append(p.shape[:-1])
    shape = np.broadcast_shapes(*shapes)
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3] = np.eye(3) if R is None else R
    if p is not None:
        T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def check_points(points, name: str) -> np.ndarray:
    """Postures as a float array ``(P, 3)`` (one point ``(3,)`` is promoted)."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim == 1:
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"postures must have shape (P, 3) or (3,), got {pts.shape}", field=f"{name}.points")
    if not np.all(np.isfinite(pts)):
        raise InputError("postures contain NaN or infinite values", field=f"{name}.points")
    return pts


def fail_outside(machine: str, chain: int, points: np.ndarray, bad: np.ndarray, why: str):
    """Raise :class:`KinematicsError` naming the first bad posture and the chain."""
    idx = np.flatnonzero(bad)
    p = points[idx[0]]
    more = f" (and {idx.size - 1} more postures)" if idx.size > 1 else ""
    raise KinematicsError(
        f"{machine}: posture #{idx[0]} ({p[0]:.6g}, {p[1]:.6g}, {p[2]:.6g}) mm is outside the workspace: "
        f"chain {chain}: {why}{more}"
    )


def check_compliance(C, field: str, source: str | None = None) -> np.ndarray:
    """A link compliance: 6×6, finite, symmetric, positive definite (else :class:`InputError`)."""
    try:
        C = np.asarray(C, dtype=float)
    except (TypeError, ValueError):
        raise InputError("compliance must be a 6x6 matrix of numbers", source=source, field=field) from None
    if C.shape != (6, 6):
        raise InputError(f"compliance must be 6x6, got shape {C.shape}", source=source, field=field)
    if not np.all(np.isfinite(C)):
        raise InputError("compliance contains NaN or infinite values", source=source, field=field)
    scale = np.max(np.abs(C))
    asym = np.max(np.abs(C - C.T)) / scale if scale > 0 else 0.0
    if asym > 1e-6:
        raise InputError(f"compliance is not symmetric (relative asymmetry {asym:.3g} > 1e-6)",
                         source=source, field=field)
    Cs = 0.5 * (C + C.T)
    # scale rows/cols so the test is unit-independent (mm/N vs rad/(N·mm))
    dg = np.sqrt(np.abs(np.diag(Cs)))
    dg[dg == 0] = 1.0
    ev = np.linalg.eigvalsh(Cs / np.outer(dg, dg))
    if ev[0] <= 1e-12 * max(ev[-1], 0.0) or ev[0] <= 0:
        raise InputError(f"compliance is not positive definite (min eigenvalue of the diagonally scaled "
                         f"matrix {ev[0]:.3g})", source=source, field=field)
    return Cs


def check_positive(value, field: str, unit: str, source: str | None = None) -> float:
    """A finite number > 0 within the bounds of :mod:`linkfea.bounds` (else :class:`InputError`)."""
    return check_number(value, source=source, field=field, minimum=0.0, maximum=ACTUATOR_MAX, unit=f" ({unit})")


def check_vector(value, field: str, source: str | None = None) -> np.ndarray:
    """Three numbers within +-``COORD_MAX`` mm (else :class:`InputError`)."""
    return check_array(value, (3,), source=source, field=field, what="3 numbers", unit=" (mm)",
                       minimum=-COORD_MAX, maximum=COORD_MAX)


def check_rotation(value, field: str, source: str | None = None) -> np.ndarray:
    """A 3x3 proper rotation matrix (a nested list of numbers; else :class:`InputError`)."""
    R = check_array(value, (3, 3), source=source, field=field,
                    what="a 3x3 proper rotation matrix [[...], [...], [...]] (orthonormal columns, det +1)")
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise InputError("must be a 3x3 proper rotation matrix (orthonormal columns, det +1)",
                         source=source, field=field)
    return R


def check_placement(value, field: str, source: str | None = None) -> np.ndarray:
    """A 4x4 homogeneous matrix: proper rotation, translation within +-``COORD_MAX`` mm."""
    T = check_array(value, (4, 4), source=source, field=field, what="a 4x4 homogeneous matrix",
                    minimum=-COORD_MAX, maximum=COORD_MAX)
    if not np.allclose(T[3], [0, 0, 0, 1]):
        raise InputError("placement must be a 4x4 homogeneous matrix", source=source, field=field)
    check_rotation(T[:3, :3], field, source)
    return T


def cantilever_compliance(length: float, *, E: float, G: float, A: float, Iy: float, Iz: float,
                          J: float) -> np.ndarray:
    """Euler–Bernoulli cantilever compliance of eq. 13 in the link frame (mm, N, MPa).

    Used for the example machines only; the link stage provides the real matrices.
    """
    L = float(length)
    C = np.diag([L / (E * A), L**3 / (3 * E * Iz), L**3 / (3 * E * Iy), L / (G * J), L / (E * Iy), L / (E * Iz)])
    C[1, 5] = C[5, 1] = L**2 / (2 * E * Iz)
    C[2, 4] = C[4, 2] = -(L**2) / (2 * E * Iy)
    return C


def rect_bar_compliance(length: float, b: float, h: float, *, E: float = 70e3, nu: float = 0.33) -> np.ndarray:
    """Eq. 13 for a solid rectangular bar ``b`` (along y) × ``h`` (along z), mm; aluminium by default."""
    G = E / (2 * (1 + nu))
    a, c = max(b, h) / 2, min(b, h) / 2
    J = a * c**3 * (16 / 3 - 3.36 * c / a * (1 - c**4 / (12 * a**4)))   # Roark, rectangle torsion
    return cantilever_compliance(length, E=E, G=G, A=b * h, Iy=b * h**3 / 12, Iz=h * b**3 / 12, J=J)


@dataclass(frozen=True, eq=False)
class InverseKinematics:
    """Rigid inverse kinematics of a three-chain machine at ``P`` postures.

    Attributes
    ----------
    points : (P, 3)
        Platform reference points, world frame, mm.
    actuated : (P, 3)
        Actuated coordinates per chain (mm for prismatic, rad for revolute actuators).
    passive : (P, 3, k)
        Independent passive joint angles per chain, rad, named by ``passive_names``.
    passive_names : tuple of str
    leg_directions : (P, 3, 3)
        Unit vectors along each chain's leg (world), from the foot to the platform.
    """

    points: np.ndarray
    actuated: np.ndarray
    passive: np.ndarray
    passive_names: tuple
    leg_directions: np.ndarray
