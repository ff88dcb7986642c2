"""Serial kinematic chains of the virtual joint method, as data (eq. 1 of the paper).

A chain is a tuple of elements multiplied from the base to the end point::

    T = E_1 · E_2 · … · E_n

with four element types

:class:`Fixed`
    a constant homogeneous transform (a rigid link, a frame offset);
:class:`Joint`
    a 1-dof revolute or prismatic joint about/along a local axis; ``role``
    ``"passive"`` (free, a column of ``J_q``), ``"actuated"`` (a 1-dof
    virtual spring of stiffness ``K_act`` > 0, a column of ``J_θ``) or
    ``"locked"`` (rigid at its value);
:class:`Spring`
    a 6-dof virtual spring ``V_s(θ1..θ6) = Tx Ty Tz Rx Ry Rz``, i.e. to first
    order the local twist ``[dx, dy, dz, rx, ry, rz]`` of the frame at that
    point, about its origin, in its axes.  Its 6×6 compliance (or stiffness)
    is expressed in that LOCAL frame: a link's compliance in its link frame
    (:mod:`linkfea.conventions`) goes right after the rigid transform that
    brings the local frame to the link's reference point with x along the link.

Everything is batched over postures: a joint value may be an array of shape
``(P,)``, a fixed transform ``(P, 4, 4)``, a spring matrix ``(P, 6, 6)``;
scalars and unbatched matrices broadcast.

Singular stiffness
    A compliance must be symmetric positive definite.  A stiffness may be
    positive SEMI-definite (the analytic parallelogram stiffness of eq. 17 has
    rank 5): its null vectors ``v`` are free mobilities.  They are treated as
    extra passive coordinates (``J_θ v`` becomes a column of ``J_q``) and the
    rest as a spring whose compliance is the pseudo-inverse on the range.
    This is how linkfea resolves the claim of section II.D that ``K_θ`` is
    non-singular: it need not be.

>>> import numpy as np
>>> ch = Chain((Joint("prismatic", "x", 10.0, role="actuated", stiffness=1e4),
...             Fixed(translation(0, 0, 100)), *universal("x", "y", 0.1, -0.2),
...             Spring(compliance=np.eye(6) * 1e-5)))
>>> [type(e).__name__ for e in ch.elements]
['Joint', 'Fixed', 'Joint', 'Joint', 'Spring']
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ..conventions import axis_vector, rotation_matrix
from ..errors import FitQualityWarning, InputError

logger = logging.getLogger(__name__)

#: Joint kinds.
JOINT_KINDS = ("revolute", "prismatic")
#: Joint roles.
JOINT_ROLES = ("passive", "actuated", "locked")
#: Names of the six coordinates of a 6-dof spring.
SPRING_COORDS = ("dx", "dy", "dz", "rx", "ry", "rz")

#: Normalised asymmetry ``|A_ij - A_ji| / sqrt(A_ii A_jj)`` of a spring matrix above which a
#: FitQualityWarning is issued (the matrix is then symmetrised) ...
ASYMMETRY_WARN = 1e-6
#: ... and above which it is refused (InputError).
ASYMMETRY_TOL = 1e-2
#: Relative eigenvalue below which a (length-scaled) stiffness direction counts as free.
NULL_RTOL = 1e-9


# ---------------------------------------------------------------------------------------------
# elementary transforms (batched)
# ---------------------------------------------------------------------------------------------
def rotation(axis, angle) -> np.ndarray:
    """Homogeneous active rotation by ``angle`` (rad, scalar or (P,)) about the unit ``axis``.

    Returns (4, 4) for a scalar angle, (P, 4, 4) otherwise (:func:`linkfea.conventions.rotation_matrix`).

    >>> bool(np.allclose(rotation("z", np.pi / 2)[:3, :3] @ [1, 0, 0], [0, 1, 0]))
    True
    """
    R = rotation_matrix(axis, angle)
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., 3, 3] = 1.0
    return T


def translation(x, y, z) -> np.ndarray:
    """Homogeneous translation (mm); (4, 4) for scalars, (P, 4, 4) if any argument is (P,)."""
    x, y, z = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x, y, z)))
    T = np.zeros(x.shape + (4, 4))
    T[..., 0, 0] = T[..., 1, 1] = T[..., 2, 2] = T[..., 3, 3] = 1.0
    T[..., 0, 3], T[..., 1, 3], T[..., 2, 3] = x, y, z
    return T


# ---------------------------------------------------------------------------------------------
# elements
# ---------------------------------------------------------------------------------------------
def _check_batched(arr, tail: tuple, what: str) -> np.ndarray:
    a = np.asarray(arr, dtype=float)
    if a.shape != tail and not (a.ndim == len(tail) + 1 and a.shape[1:] == tail):
        raise InputError(f"{what} has shape {a.shape}: must be {tail} or (P, {', '.join(map(str, tail))})")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{what} contains non-finite values")
    return a


@dataclass(frozen=True, eq=False)
class Fixed:
    """A constant homogeneous transform ``T``, (4, 4) or (P, 4, 4), mm."""

    T: np.ndarray
    name: str = ""

    def __post_init__(self):
        T = _check_batched(self.T, (4, 4), f"Fixed {self.name!r}: T")
        R = T[..., :3, :3]
        err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max()
        if err > 1e-9 or np.abs(T[..., 3, :] - [0, 0, 0, 1]).max() > 0:
            raise InputError(f"Fixed {self.name!r}: T is not a rigid homogeneous transform "
                             f"(|RᵀR - I| = {err:.3g}, last row must be 0 0 0 1)")
        object.__setattr__(self, "T", T)


@dataclass(frozen=True, eq=False)
class Joint:
    """A 1-dof joint.

    Parameters
    ----------
    kind
        ``"revolute"`` (rotation about ``axis``, value in rad) or ``"prismatic"``
        (translation along ``axis``, value in mm).
    axis
        ``"x"``, ``"y"``, ``"z"`` (optionally with a leading ``-``) or a 3-vector, in the
        local frame.
    value
        Nominal joint value (rigid inverse kinematics), scalar or (P,).
    role
        ``"passive"``, ``"actuated"`` (needs ``stiffness`` > 0: N/mm or N·mm/rad) or ``"locked"``.
    """

    kind: str
    axis: Any = "z"
    value: Any = 0.0
    role: str = "passive"
    stiffness: float | None = None
    name: str = ""

    def __post_init__(self):
        who = f"joint {self.name!r}" if self.name else "joint"
        if self.kind not in JOINT_KINDS:
            raise InputError(f"{who}: kind = {self.kind!r}: must be one of {list(JOINT_KINDS)}")
        if self.role not in JOINT_ROLES:
            raise InputError(f"{who}: role = {self.role!r}: must be one of {list(JOINT_ROLES)}")
        object.__setattr__(self, "axis", axis_vector(self.axis))
        v = np.asarray(self.value, dtype=float)
        if v.ndim > 1 or not np.all(np.isfinite(v)):
            raise InputError(f"{who}: value must be a finite scalar or a (P,) array, got shape {v.shape}")
        object.__setattr__(self, "value", v)
        if self.role == "actuated":
            k = self.stiffness
            if k is None or not np.isfinite(k) or k <= 0:
                raise InputError(f"{who}: stiffness K_act = {k!r}: an actuated joint needs a finite "
                                 f"stiffness > 0 (N/mm or N·mm/rad)")
            object.__setattr__(self, "stiffness", float(k))
        elif self.stiffness is not None:
            raise InputError(f"{who}: stiffness given for a {self.role} joint: only actuated joints have one")

    def transform(self, dv=0.0) -> np.ndarray:
        """Homogeneous transform at ``value + dv``: (4, 4) or (P, 4, 4)."""
        v = self.value + np.asarray(dv, dtype=float)
        if self.kind == "revolute":
            return rotation(self.axis, v)
        return translation(*(self.axis[i] * v for i in range(3)))

    @property
    def twist(self) -> np.ndarray:
        """Local unit twist ``(v, ω)`` of the joint coordinate, (6,)."""
        z = np.zeros(3)
        return np.concatenate([z, self.axis] if self.kind == "revolute" else [self.axis, z])


def universal(axis1, axis2, q1, q2, name: str = "") -> tuple[Joint, Joint]:
    """A universal joint as two successive passive revolutes (``axis2`` in the frame after the first)."""
    return (Joint("revolute", axis1, q1, name=f"{name}a" if name else ""),
            Joint("revolute", axis2, q2, name=f"{name}b" if name else ""))


def trace_ratio_length(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """``sqrt(tr num / tr den)`` over the leading axes of two (..., 3, 3) blocks (mm), 1 where undefined.

    The length ℓ that gives every entry of a 6×6 stiffness or compliance one unit: ``(K_rr, K_tt)``
    of a stiffness, ``(S_tt, S_rr)`` of a compliance (:mod:`.stiffness`)."""
    n, d = np.trace(num, axis1=-2, axis2=-1), np.trace(den, axis1=-2, axis2=-1)
    ok = (n > 0) & (d > 0)
    return np.where(ok, np.sqrt(np.where(ok, n, 1.0) / np.where(ok, d, 1.0)), 1.0)


def _asymmetry(A: np.ndarray) -> float:
    d = np.sqrt(np.abs(np.diagonal(A, axis1=-2, axis2=-1)))
    den = d[..., :, None] * d[..., None, :]
    den = np.where(den > 0, den, np.abs(A).max() + 1e-300)
    return float((np.abs(A - np.swapaxes(A, -1, -2)) / den).max())


@dataclass(frozen=True, eq=False)
class Spring:
    """A 6-dof virtual spring; its matrix in the LOCAL frame at this point of the chain.

    Give exactly one of ``compliance`` (symmetric positive definite; wrench → twist, see
    :mod:`linkfea.conventions` for units) or ``stiffness`` (symmetric positive semi-definite;
    its null directions become free mobilities).  Shapes (6, 6) or (P, 6, 6).

    After construction the attributes ``compliance_range`` ((…, 6, 6), the compliance acting on
    the range, = pinv for a singular stiffness) and ``null`` ((…, 6, m) null directions as local
    unit twists, zero columns where a posture has fewer than m) are available.
    """

    compliance: Any = None
    stiffness: Any = None
    name: str = ""
    compliance_range: np.ndarray = field(init=False, repr=False)
    null: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        who = f"spring {self.name!r}" if self.name else "spring"
        if (self.compliance is None) == (self.stiffness is None):
            raise InputError(f"{who}: give exactly one of compliance or stiffness")
        is_c = self.compliance is not None
        what = "compliance" if is_c else "stiffness"
        A = _check_batched(self.compliance if is_c else self.stiffness, (6, 6), f"{who}: {what}")
        asym = _asymmetry(A)
        if asym > ASYMMETRY_TOL:
            raise InputError(f"{who}: {what} is not symmetric: normalised asymmetry "
                             f"max|A_ij - A_ji|/sqrt(A_ii A_jj) = {asym:.3g} > {ASYMMETRY_TOL:g}")
        if asym > ASYMMETRY_WARN:
            warnings.warn(f"{who}: {what} asymmetry {asym:.3g} > {ASYMMETRY_WARN:g}; using (A + Aᵀ)/2",
                          FitQualityWarning, stacklevel=3)
        A = 0.5 * (A + np.swapaxes(A, -1, -2))
        if is_c:
            # Jacobi scaling: definiteness is invariant, units drop out
            dg = np.diagonal(A, axis1=-2, axis2=-1)
            if np.any(dg <= 0):
                raise InputError(f"{who}: compliance is not positive definite: diagonal entry "
                                 f"{dg.min():.3g} <= 0")
            s = 1.0 / np.sqrt(dg)
            rel = np.linalg.eigvalsh(s[..., :, None] * A * s[..., None, :])
            if np.any(rel <= NULL_RTOL):
                raise InputError(f"{who}: compliance is not positive definite: min eigenvalue of "
                                 f"C_ij/sqrt(C_ii C_jj) = {rel.min():.3g}")
            Cr = A
            null = np.zeros(A.shape[:-1] + (0,))
        else:
            # scale rotations by a length so that all entries share units (N/mm)
            ell = trace_ratio_length(A[..., 3:, 3:], A[..., :3, :3])
            D = np.ones(ell.shape + (6,))
            D[..., 3:] = 1.0 / ell[..., None]
            As = D[..., :, None] * A * D[..., None, :]          # D K D, twist t = D t_s
            lam, vec = np.linalg.eigh(As)
            lmax = lam[..., -1:]
            if np.any(lmax <= 0):
                raise InputError(f"{who}: stiffness is zero or negative semi-definite")
            rel = lam / lmax
            if np.any(rel < -1e3 * NULL_RTOL):
                raise InputError(f"{who}: stiffness is not positive semi-definite: min eigenvalue "
                                 f"(length-scaled, relative) = {rel.min():.3g}")
            is_null = rel <= NULL_RTOL                       # (…, 6), eigh sorts ascending
            inv = np.where(is_null, 0.0, 1.0 / np.where(is_null, 1.0, lam))
            Cs = (vec * inv[..., None, :]) @ np.swapaxes(vec, -1, -2)
            Cr = D[..., :, None] * Cs * D[..., None, :]     # D K_s⁺ D: compliance on the range
            m = int(is_null.sum(-1).max()) if is_null.size else 0
            null = D[..., :, None] * vec[..., :, :m] * is_null[..., None, :m]
            nrm = np.linalg.norm(null, axis=-2, keepdims=True)
            null = null / np.where(nrm > 0, nrm, 1.0)
            if m:
                logger.debug("%s: stiffness has %d free direction(s)", who, m)
        object.__setattr__(self, "compliance" if is_c else "stiffness", A)
        object.__setattr__(self, "compliance_range", Cr)
        object.__setattr__(self, "null", null)

    def transform(self, theta=None) -> np.ndarray:
        """``V_s(θ) = Tx(θ1) Ty(θ2) Tz(θ3) Rx(θ4) Ry(θ5) Rz(θ6)``; θ (6,) or (P, 6)."""
        if theta is None:
            return np.eye(4)
        th = np.asarray(theta, dtype=float)
        T = translation(th[..., 0], th[..., 1], th[..., 2])
        for i, ax in enumerate("xyz"):
            T = T @ rotation(ax, th[..., 3 + i])
        return T


class Composite:
    """Base of the elements that stand for a sequence of :class:`Fixed`, :class:`Joint` and
    :class:`Spring` and are realised by the engine that evaluates the chain (e.g.
    :class:`linkfea.assemble.parallelogram.Parallelogram`, realised by
    :func:`linkfea.assemble.parallelogram.realise`).  Subclasses give ``batch`` (int)."""

    batch = 1


@dataclass(frozen=True, eq=False)
class Chain:
    """A serial chain: ``elements`` multiplied from the base (world) to the end point."""

    elements: tuple
    name: str = ""

    def __post_init__(self):
        els = tuple(self.elements)
        for i, e in enumerate(els):
            if not isinstance(e, (Fixed, Joint, Spring, Composite)):
                raise InputError(f"chain {self.name!r}: element {i} is a {type(e).__name__}: "
                                 f"must be Fixed, Joint, Spring or a Composite (e.g. Parallelogram)")
        object.__setattr__(self, "elements", els)

    @property
    def realised(self) -> bool:
        """True when every element is a Fixed, Joint or Spring (no :class:`Composite` left)."""
        return not any(isinstance(e, Composite) for e in self.elements)

    @property
    def batch(self) -> int:
        """The batch size P (1 when nothing is batched); InputError on inconsistent sizes."""
        sizes = set()
        for e in self.elements:
            if isinstance(e, Fixed) and e.T.ndim == 3:
                sizes.add(e.T.shape[0])
            elif isinstance(e, Joint) and e.value.ndim == 1:
                sizes.add(e.value.shape[0])
            elif isinstance(e, Spring) and e.compliance_range.ndim == 3:
                sizes.add(e.compliance_range.shape[0])
            elif isinstance(e, Composite):
                sizes.add(e.batch)
        sizes.discard(1)
        if len(sizes) > 1:
            raise InputError(f"chain {self.name!r}: inconsistent batch sizes {sorted(sizes)}")
        return sizes.pop() if sizes else 1
