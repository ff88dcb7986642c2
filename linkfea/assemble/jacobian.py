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

from .chain import SPRING_COORDS, Chain, Fixed, Joint, Spring

logger = logging.getLogger(__name__)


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
    C_theta : (P, n_theta, n_theta)
        Block-diagonal compliance of the virtual springs (``K_θ⁻¹``; the pseudo-inverse
        on the range for singular stiffness springs), local frames.
    theta_labels, q_labels : tuple of str
        ``"<element name>:<coordinate>"`` per column.
    theta_blocks : tuple of (element index, slice)
        Which columns of ``J_theta`` belong to which element.
    name : str
        The chain's name.
    """

    pose: np.ndarray
    J_theta: np.ndarray
    J_q: np.ndarray
    C_theta: np.ndarray
    theta_labels: tuple
    q_labels: tuple
    theta_blocks: tuple
    name: str = ""

    @property
    def point(self) -> np.ndarray:
        """End point (P, 3), mm."""
        return self.pose[:, :3, 3]

    @property
    def batch(self) -> int:
        return self.pose.shape[0]


def _label(e, i: int) -> str:
    return e.name or f"{type(e).__name__.lower()}{i}"


def _bcast(a: np.ndarray, P: int, tail: tuple) -> np.ndarray:
    return np.broadcast_to(a, (P,) + tail)


def _element_transforms(chain: Chain, P: int, dtheta=None, dq=None):
    """Per-element transforms (P, 4, 4), with optional perturbations of the coordinates."""
    it, iq = 0, 0
    out = []
    for i, e in enumerate(chain.elements):
        if isinstance(e, Fixed):
            T = e.T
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
            T = e.transform(dv)
        else:
            m = e.null.shape[-1]
            th = None
            if dtheta is not None:
                th = dtheta[:, it:it + 6]
            if dq is not None and m:
                extra = np.einsum("...ij,pj->pi", e.null, dq[:, iq:iq + m])
                th = extra if th is None else th + extra
            it += 6
            iq += m
            T = e.transform(th)
        out.append(_bcast(T, P, (4, 4)))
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
    return T


def chain_jacobian(chain: Chain) -> ChainJacobian:
    """J_θ, J_q and the spring compliances of ``chain`` at its (batched) nominal values.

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
    P = chain.batch
    Ts = _element_transforms(chain, P)
    # prefix products: A[k] = E_1 ... E_k (frame after element k at its nominal value)
    A = []
    T = np.broadcast_to(np.eye(4), (P, 4, 4))
    for E in Ts:
        T = T @ E
        A.append(T)
    p_end = T[:, :3, 3]

    th_cols, q_cols, th_labels, q_labels, blocks, comps = [], [], [], [], [], []
    it = 0
    for i, e in enumerate(chain.elements):
        lab = _label(e, i)
        if isinstance(e, Fixed) or (isinstance(e, Joint) and e.role == "locked"):
            continue
        R1, p1 = A[i][:, :3, :3], A[i][:, :3, 3]
        if isinstance(e, Joint):
            cols = _world_columns(R1, p1, p_end, e.twist[None, :, None])
            if e.role == "actuated":
                th_cols.append(cols)
                th_labels.append(f"{lab}:q")
                comps.append(np.full((P, 1, 1), 1.0 / e.stiffness))
                blocks.append((i, slice(it, it + 1)))
                it += 1
            else:
                q_cols.append(cols)
                q_labels.append(f"{lab}:q")
            continue
        th_cols.append(_world_columns(R1, p1, p_end, np.eye(6)[None]))
        th_labels.extend(f"{lab}:{c}" for c in SPRING_COORDS)
        comps.append(_bcast(e.compliance_range, P, (6, 6)))
        blocks.append((i, slice(it, it + 6)))
        it += 6
        m = e.null.shape[-1]
        if m:
            N = e.null if e.null.ndim == 3 else e.null[None]
            q_cols.append(_world_columns(R1, p1, p_end, N))
            q_labels.extend(f"{lab}:free{j}" for j in range(m))

    J_theta = np.concatenate(th_cols, axis=2) if th_cols else np.zeros((P, 6, 0))
    J_q = np.concatenate(q_cols, axis=2) if q_cols else np.zeros((P, 6, 0))
    n = J_theta.shape[2]
    C = np.zeros((P, n, n))
    for (_, sl), c in zip(blocks, comps):
        C[:, sl, sl] = c
    return ChainJacobian(pose=np.ascontiguousarray(T), J_theta=J_theta, J_q=J_q, C_theta=C,
                         theta_labels=tuple(th_labels), q_labels=tuple(q_labels),
                         theta_blocks=tuple(blocks), name=chain.name)


def _world_columns(R1, p1, p_end, B) -> np.ndarray:
    """Local unit twists ``B`` (·, 6, m) at frame (R1, p1) -> world twists of the end point (P, 6, m)."""
    v = np.einsum("pij,qjm->pim", R1, B[:, :3, :]) if B.shape[0] == 1 else R1 @ B[:, :3, :]
    w = np.einsum("pij,qjm->pim", R1, B[:, 3:, :]) if B.shape[0] == 1 else R1 @ B[:, 3:, :]
    r = (p_end - p1)[:, :, None]                                        # (P, 3, 1)
    cross = np.cross(w, r, axis=1)
    return np.concatenate([v + cross, w], axis=1)
