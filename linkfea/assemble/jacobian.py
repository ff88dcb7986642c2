"""Jacobians J_θ and J_q of a serial chain by the semi-analytic method (eqs. 3–5), batched.

Convention (derived here, not copied from the paper)
----------------------------------------------------
Rotations are active and right-handed: ``R_x(a) = [[1,0,0],[0,c,-s],[0,s,c]]``.
The chain pose ``T = [[R, p], [0, 1]]`` is in the chain's base frame, which is
the WORLD frame.  The twist of the chain's end is ``t = (δp, δφ)`` in WORLD
coordinates: ``δp`` the displacement of the end point (the origin of ``T``) and
``δφ`` the small rotation vector, so that ``δT = [[skew(δφ) R, δp], [0, 0]]``,
i.e. ``δp = T'[:3, 3]`` and ``skew(δφ) = T'[:3, :3] Rᵀ``.

For a coordinate ``x`` of element ``k`` write ``T = H1 · V(x) · H2`` with
``H1`` the product of the elements before it (and of its own nominal value:
``V(q_nom + δq) = V(q_nom) V(δq)``).  Then ``T' = H1 · V'(0) · H2`` with
``V'(0) = [[skew(ω), v], [0, 0]]`` and ``(v, ω)`` the coordinate's local unit
twist (revolute: ``(0, a)``, prismatic: ``(a, 0)``, spring coordinate ``j``:
``e_j``).  Working out ``H1 V' H1⁻¹ T`` with ``H1 = [[R1, p1], [0, 1]]`` gives
the Jacobian column in closed form::

    δφ = R1 ω,        δp = R1 v + (R1 ω) × (p − p1),

which is what :func:`chain_jacobian` evaluates (the same numbers as forming
``T'`` and extracting, at a fraction of the cost).

Errata in the paper: its ``V'_Rotx`` (eq. 4) has ``+1`` at (2, 3) and ``−1`` at
(3, 2), i.e. the derivative of the transposed (passive) rotation, and eq. 5
reads ``φ'`` from the entries of ``T'`` directly, which is the rotation only
when the end orientation ``R = I``; for ``R ≠ I`` one must use ``T'[:3,:3] Rᵀ``
(world components) or ``Rᵀ T'[:3,:3]`` (end-frame components).  Eq. 3 says
"for the particular virtual joint variable θ_0", meaning θ_j.

Columns
    ``J_θ``: for every actuated joint one column (its 1-dof virtual spring), for
    every :class:`~linkfea.assemble.chain.Spring` six columns (``dx..rz`` of its
    local frame), in chain order.  ``J_q``: every passive joint one column, and
    for every spring with a singular stiffness one column per null direction
    (its free mobility ``J_θ v``), in chain order.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .chain import SPRING_COORDS, Chain, Fixed, Joint, Spring, rotation, translation

logger = logging.getLogger(__name__)

#: Postures per block in the batched kernels (cache-sized; a speed setting only).
CHUNK = 2048
#: Unit of a joint coordinate, by joint kind.
_JOINT_UNIT = {"prismatic": "mm", "revolute": "rad"}
#: Unit of the coordinate along a singular spring's free direction (a unit twist).
FREE_UNIT = "free-direction coordinate"


@dataclass(frozen=True, eq=False)
class ChainJacobian:
    """Differential model (eq. 2) of one chain at P postures.

    Attributes
    ----------
    pose : (P, 4, 4)
        Nominal end pose in world, mm.
    J_theta : (P, 6, n_theta)
        Twist of the end point per virtual-spring coordinate (world, see module docstring).
    J_q : (P, 6, n_q)
        Twist per passive coordinate.
    C_blocks : tuple of (1 or P, k, k) arrays
        The compliance blocks of ``K_θ⁻¹`` (k = 1 for an actuator, 6 for a spring; the
        pseudo-inverse on the range for singular stiffness springs), local frames;
        ``C_theta`` assembles the full (P, n_theta, n_theta) block-diagonal matrix.
    theta_labels, q_labels : tuple of str
        ``"<element name>:<coordinate>"`` per column.
    theta_units, q_units : tuple of str
        Unit of each coordinate: ``"mm"`` or ``"rad"`` (a prismatic or revolute joint, a spring's
        translations or rotations), ``"free-direction coordinate"`` for the free direction of a
        singular spring (a unit-twist coordinate).
    theta_blocks : tuple of (element index, slice)
        Which columns of ``J_theta`` belong to which element (same order as ``C_blocks``).
    name : str
        The chain's name.
    """

    pose: np.ndarray
    J_theta: np.ndarray
    J_q: np.ndarray
    C_blocks: tuple
    theta_labels: tuple
    q_labels: tuple
    theta_blocks: tuple
    name: str = ""
    theta_units: tuple = ()
    q_units: tuple = ()

    @property
    def point(self) -> np.ndarray:
        """End point (P, 3), mm."""
        return self.pose[:, :3, 3]

    @property
    def batch(self) -> int:
        return self.pose.shape[0]

    @property
    def C_theta(self) -> np.ndarray:
        """Full block-diagonal ``K_θ⁻¹`` (P, n_theta, n_theta) (memory: P n² floats)."""
        n = self.J_theta.shape[2]
        C = np.zeros((self.batch, n, n))
        for (_, sl), c in zip(self.theta_blocks, self.C_blocks):
            C[:, sl, sl] = c
        return C


def _check_realised(chain: Chain) -> None:
    if not chain.realised:
        raise InputError(f"chain {chain.name!r} holds composite elements (a Parallelogram): realise it first "
                         f"(linkfea.assemble.parallelogram.realise)")


def _label(e, i: int) -> str:
    return e.name or f"{type(e).__name__.lower()}{i}"


def _sl(a: np.ndarray, sl, batched_ndim: int) -> np.ndarray:
    """Slice a possibly batched element array."""
    return a[sl] if (sl is not None and a.ndim == batched_ndim) else a


def _element_transforms(chain: Chain, P: int, dtheta=None, dq=None, sl=None):
    """Per-element transforms ((P|1), 4, 4) for postures ``sl``, optionally perturbed."""
    it, iq = 0, 0
    out = []
    for i, e in enumerate(chain.elements):
        if isinstance(e, Fixed):
            T = _sl(e.T, sl, 3)
        elif isinstance(e, Joint):
            dv = 0.0
            if e.role == "actuated":
                if dtheta is not None:
                    dv = dtheta[:, it]
                it += 1
            elif e.role == "passive":
                if dq is not None:
                    dv = dq[:, iq]
                iq += 1
            v = _sl(e.value, sl, 1) + dv
            T = rotation(e.axis, v) if e.kind == "revolute" else translation(*(e.axis[k] * v for k in range(3)))
        else:
            m = e.null.shape[-1]
            th = None
            if dtheta is not None:
                th = dtheta[:, it:it + 6]
            if dq is not None and m:
                N = _sl(e.null, sl, 3)
                extra = np.einsum("ij,pj->pi" if N.ndim == 2 else "pij,pj->pi", N, dq[:, iq:iq + m])
                th = extra if th is None else th + extra
            it += 6
            iq += m
            T = e.transform(th)
        out.append(T)
    return out


def chain_pose(chain: Chain, *, dtheta=None, dq=None) -> np.ndarray:
    """End pose (P, 4, 4) of ``chain``, optionally with the coordinates perturbed.

    Parameters
    ----------
    dtheta : (P, n_theta) or (n_theta,), optional
        Virtual-spring coordinates in the column order of ``J_theta`` (mm, rad).
    dq : (P, n_q) or (n_q,), optional
        Passive coordinates in the column order of ``J_q``.

    Used for finite-difference checks of the Jacobians.
    """
    _check_realised(chain)
    P = chain.batch
    dtheta = None if dtheta is None else np.atleast_2d(np.asarray(dtheta, dtype=float))
    dq = None if dq is None else np.atleast_2d(np.asarray(dq, dtype=float))
    for a in (dtheta, dq):
        if a is not None and a.shape[0] not in (1, P):
            raise ValueError(f"perturbation batch {a.shape[0]} != chain batch {P}")
        if a is not None:
            P = max(P, a.shape[0])
    if dtheta is not None:
        dtheta = np.broadcast_to(dtheta, (P, dtheta.shape[1]))
    if dq is not None:
        dq = np.broadcast_to(dq, (P, dq.shape[1]))
    T = np.broadcast_to(np.eye(4), (P, 4, 4))
    for E in _element_transforms(chain, P, dtheta, dq):
        T = T @ E
    return np.ascontiguousarray(T)


def chain_jacobian(chain: Chain, *, chunk: int = CHUNK) -> ChainJacobian:
    """J_θ, J_q and the spring compliances of ``chain`` at its (batched) nominal values.

    Parameters
    ----------
    chain
        The chain (batched or not).
    chunk
        Postures per block: the work is done in cache-sized blocks (a speed setting only).

    Returns
    -------
    ChainJacobian
        Every array keeps the batch axis P (P = 1 when nothing is batched).

    Examples
    --------
    A prismatic actuator along x followed by a revolute about z at 100 mm along y:
    rotating the revolute moves the end point (at the joint) not at all.

    >>> from linkfea.assemble.chain import Chain, Fixed, Joint, translation
    >>> ch = Chain((Joint("prismatic", "x", 5.0, role="actuated", stiffness=1e3),
    ...             Fixed(translation(0, 100, 0)), Joint("revolute", "z", 0.3)))
    >>> jac = chain_jacobian(ch)
    >>> jac.J_theta[0, :, 0].tolist(), jac.J_q[0, :, 0].tolist()
    ([1.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    """
    _check_realised(chain)
    P = chain.batch
    n_th = n_q = 0
    th_labels, q_labels, blocks, comps, th_units, q_units = [], [], [], [], [], []
    for i, e in enumerate(chain.elements):
        lab = _label(e, i)
        if isinstance(e, Joint) and e.role == "actuated":
            th_labels.append(f"{lab}:q")
            th_units.append(_JOINT_UNIT[e.kind])
            comps.append(np.full((1, 1, 1), 1.0 / e.stiffness))
            blocks.append((i, slice(n_th, n_th + 1)))
            n_th += 1
        elif isinstance(e, Joint) and e.role == "passive":
            q_labels.append(f"{lab}:q")
            q_units.append(_JOINT_UNIT[e.kind])
            n_q += 1
        elif isinstance(e, Spring):
            th_labels.extend(f"{lab}:{c}" for c in SPRING_COORDS)
            th_units.extend(("mm",) * 3 + ("rad",) * 3)
            Cr = e.compliance_range
            comps.append(Cr if Cr.ndim == 3 else Cr[None])
            blocks.append((i, slice(n_th, n_th + 6)))
            n_th += 6
            m = e.null.shape[-1]
            q_labels.extend(f"{lab}:free{j}" for j in range(m))
            q_units.extend((FREE_UNIT,) * m)
            n_q += m
    pose = np.empty((P, 4, 4))
    J_theta, J_q = np.empty((P, 6, n_th)), np.empty((P, 6, n_q))
    for start in range(0, P, chunk):
        sl = slice(start, min(P, start + chunk))
        _fill(chain, sl, pose[sl], J_theta[sl], J_q[sl])
    return ChainJacobian(pose=pose, J_theta=J_theta, J_q=J_q, C_blocks=tuple(comps),
                         theta_labels=tuple(th_labels), q_labels=tuple(q_labels),
                         theta_blocks=tuple(blocks), name=chain.name, theta_units=tuple(th_units),
                         q_units=tuple(q_units))


def _fill(chain: Chain, sl: slice, pose, J_theta, J_q) -> None:
    """Jacobian columns for the postures ``sl`` (written into the given views)."""
    Pc = pose.shape[0]
    T = None
    A = []
    for E in _element_transforms(chain, Pc, sl=sl if chain.batch > 1 else None):
        T = E if T is None else T @ E
        A.append(T)
    T = np.eye(4) if T is None else T
    pose[...] = T
    p_end = pose[:, :3, 3]
    it = iq = 0
    for i, e in enumerate(chain.elements):
        if isinstance(e, Fixed) or (isinstance(e, Joint) and e.role == "locked"):
            continue
        R1, p1 = A[i][..., :3, :3], A[i][..., :3, 3]
        if isinstance(e, Joint):
            B = e.twist[:, None]
            if e.role == "actuated":
                _world_columns(R1, p1, p_end, B, J_theta[:, :, it:it + 1])
                it += 1
            else:
                _world_columns(R1, p1, p_end, B, J_q[:, :, iq:iq + 1])
                iq += 1
            continue
        _world_columns(R1, p1, p_end, np.eye(6), J_theta[:, :, it:it + 6])
        it += 6
        m = e.null.shape[-1]
        if m:
            _world_columns(R1, p1, p_end, _sl(e.null, sl if chain.batch > 1 else None, 3), J_q[:, :, iq:iq + m])
            iq += m


def _world_columns(R1, p1, p_end, B, out) -> None:
    """Local unit twists ``B`` at frame (R1, p1) -> world twists of the end point, into ``out``.

    ``B`` is ``np.eye(6)`` (a spring), a (6, 1) joint twist, or (P, 6, m) / (6, m) null directions.
    ``out`` is a (P, 6, m) view.
    """
    R1 = np.broadcast_to(R1, (out.shape[0], 3, 3))
    r = p_end - p1                                                      # (P, 3)
    rx, ry, rz = r[:, 0, None], r[:, 1, None], r[:, 2, None]
    if B.ndim == 2 and B.shape == (6, 6) and np.array_equal(B, np.eye(6)):
        out[:, :3, :3] = R1
        out[:, 3:, :3] = 0.0
        w = R1
        out[:, 3:, 3:] = w
        out[:, :3, 3:] = 0.0
        dst = out[:, :3, 3:]
    elif B.ndim == 2 and B.shape[1] == 1:
        v, a = B[:3, 0], B[3:, 0]
        out[:, :3, :] = (R1 @ v)[:, :, None] if np.any(v) else 0.0
        if not np.any(a):
            out[:, 3:, :] = 0.0
            return
        w = (R1 @ a)[:, :, None]
        out[:, 3:, :] = w
        dst = out[:, :3, :]
    else:
        w = R1 @ B[..., 3:, :]
        out[:, :3, :] = R1 @ B[..., :3, :]
        out[:, 3:, :] = w
        dst = out[:, :3, :]
    wx, wy, wz = w[:, 0, :], w[:, 1, :], w[:, 2, :]
    dst[:, 0, :] += wy * rz - wz * ry                                   # ω × r
    dst[:, 1, :] += wz * rx - wx * rz
    dst[:, 2, :] += wx * ry - wy * rx


def finite_difference_jacobian(chain: Chain, *, h: float = 1e-5):
    """Central-difference J_θ and J_q of ``chain`` (P, 6, n) from :func:`chain_pose`.

    The twist convention of this module: ``δp`` from the end point, ``δφ`` from
    ``vee(skew part of R(+h) R(-h)ᵀ) / 2h``.  Truncation error ~ h² |T‴|, round-off
    ~ eps |p| / h: with h = 1e-5 and |p| ~ 1e3 mm both are below 1e-7.  For tests.
    """
    P = chain.batch
    jac = chain_jacobian(chain)
    out = []
    for key, n in (("dtheta", jac.J_theta.shape[2]), ("dq", jac.J_q.shape[2])):
        J = np.zeros((P, 6, n))
        for j in range(n):
            e = np.zeros((P, n))
            e[:, j] = h
            Tp, Tm = chain_pose(chain, **{key: e}), chain_pose(chain, **{key: -e})
            J[:, :3, j] = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
            M = Tp[:, :3, :3] @ np.swapaxes(Tm[:, :3, :3], 1, 2)
            J[:, 3, j] = (M[:, 2, 1] - M[:, 1, 2]) / (4 * h)
            J[:, 4, j] = (M[:, 0, 2] - M[:, 2, 0]) / (4 * h)
            J[:, 5, j] = (M[:, 1, 0] - M[:, 0, 1]) / (4 * h)
        out.append(J)
    return tuple(out)
