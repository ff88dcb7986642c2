"""The orthogonal layout shared by the 3-PUU and the Orthoglide 3-PRPaR.

Three prismatic actuators along the machine's x, y and z axes.  Chain ``i``
(0, 1, 2 for x, y, z) works in a *chain frame* whose axes are the machine axes
permuted cyclically, ``R_i = [e_i, e_{i+1}, e_{i+2}]`` (columns), so that the
three chains are images of one another under the 120° rotation about the
diagonal (1, 1, 1), the Orthoglide's symmetry.  In chain coordinates:

* the actuator moves the carriage along local x; its coordinate ``rho`` (mm)
  is measured from its value at the isotropic posture Q0 (the machine origin);
* the foot goes from the carriage to the centre of the leg's first joint
  (``foot_offset``, local); the foot's link frame there has axes
  ``foot_frame`` (columns, local) — by default x along the actuator, towards
  the platform;
* the leg's first joint is ``R_z(q1) R_y(q2)`` (for the parallelogram: the
  revolute ``R_z(q1)``, axis along the parallelogram's short side, then the
  parallelogram's own mobility about y), the leg of length ``L`` runs along
  the local x axis of the frame after that joint, the last joint is
  ``R_y(q3) R_z(q4)`` with ``q3 = -q2``, ``q4 = -q1`` (translational platform);
* the tool offset (local) goes from the centre of the last joint to the
  platform reference point.

At Q0 every leg lies along its actuator axis (mutually perpendicular legs).
The leg direction is ``u = R_z(q1) R_y(q2) e_x =
(cos q1 cos q2, sin q1 cos q2, -sin q2)``; with ``d = R_iᵀ p`` the platform
point in chain axes (machine frame), closure gives ``L u = d - (rho - L) e_x``:

    rho = d_x + L - sqrt(L² - d_y² - d_z²),  q2 = -asin(d_z / L),  q1 = atan2(d_y, L u_x).

A posture with ``d_y² + d_z² >= L²`` (leg perpendicular to its actuator or
beyond) is outside the workspace.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...errors import InputError
from ..chain import Fixed, Joint, Spring
from ..parallelogram import realise
from ._common import (InverseKinematics, rect_bar_compliance, check_compliance, check_placement, check_points, check_positive,
                      check_rotation, check_vector, fail_outside, homogeneous)

#: Chain frames: columns are the chain's local x, y, z axes in machine coordinates.
CHAIN_FRAMES = np.array([np.eye(3)[:, [0, 1, 2]], np.eye(3)[:, [1, 2, 0]], np.eye(3)[:, [2, 0, 1]]])
#: Default foot link frame in chain axes (columns): x along the actuator, y = local z (the first
#: joint's axis), z = -local y, i.e. R_x(+90°).
FOOT_FRAME = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
#: Names of the chains (the direction of their actuator).
CHAIN_NAMES = ("x", "y", "z")


def machine_points(points: np.ndarray, placement: np.ndarray) -> np.ndarray:
    """World points (P, 3) expressed in the machine frame located by ``placement`` (4×4)."""
    R, p = placement[:3, :3], placement[:3, 3]
    return (points - p) @ R


def inverse_kinematics(points_m: np.ndarray, leg_length: float, machine: str, points_w: np.ndarray,
                       stroke=None):
    """Actuated and passive coordinates of the three chains.

    Returns
    -------
    rho : (P, 3)
        Actuated coordinates, mm from their Q0 values.
    q : (P, 3, 2)
        ``q1, q2`` (rad) per chain; the last joint has ``q3 = -q2, q4 = -q1``.
    u : (P, 3, 3)
        Unit leg directions in machine coordinates, per chain.
    """
    L = leg_length
    P = points_m.shape[0]
    rho = np.empty((P, 3))
    q = np.empty((P, 3, 2))
    u = np.empty((P, 3, 3))
    for i in range(3):
        d = points_m @ CHAIN_FRAMES[i]            # R_iᵀ p, row-wise
        perp2 = d[:, 1] ** 2 + d[:, 2] ** 2
        bad = perp2 >= L * L
        if np.any(bad):
            fail_outside(machine, f"{i} ({CHAIN_NAMES[i]})", points_w, bad,
                         f"the leg (length {L:g} mm) cannot reach: its transverse distance "
                         f"sqrt(d_y²+d_z²) = {np.sqrt(perp2[bad][0]):.6g} mm >= L")
        ux_L = np.sqrt(L * L - perp2)
        rho[:, i] = d[:, 0] + L - ux_L
        q[:, i, 1] = -np.arcsin(d[:, 2] / L)
        q[:, i, 0] = np.arctan2(d[:, 1], ux_L)
        u[:, i, :] = np.stack([ux_L, d[:, 1], d[:, 2]], -1) @ CHAIN_FRAMES[i].T / L
        if stroke is not None:
            lo, hi = stroke
            out = (rho[:, i] < lo) | (rho[:, i] > hi)
            if np.any(out):
                fail_outside(machine, f"{i} ({CHAIN_NAMES[i]})", points_w, out,
                             f"actuated coordinate rho = {rho[out, i][0]:.6g} mm outside the stroke "
                             f"[{lo:g}, {hi:g}] mm")
    return rho, q, u


def base_transform(i: int, placement, leg_length, foot_offset, tool_offset) -> np.ndarray:
    """Carriage frame of chain ``i`` at rho = 0 in the world: ``placement · [R_i, -R_i (t + L e_x + f)]``."""
    R = CHAIN_FRAMES[i]
    p = -R @ (np.asarray(tool_offset) + np.array([leg_length, 0.0, 0.0]) + np.asarray(foot_offset))
    return placement @ homogeneous(R, p)


def tool_transform(i: int, tool_offset) -> np.ndarray:
    """From the last joint centre (chain axes) to the platform point, machine-aligned axes."""
    return homogeneous(CHAIN_FRAMES[i].T, tool_offset)


# ---------------------------------------------------------------------------------------------
# the machine dataclass shared by 3-PUU and Orthoglide
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class OrthogonalMachine:
    """Geometry and link data of an orthogonal three-prismatic-actuator machine.

    Parameters
    ----------
    foot_compliance : (6, 6)
        Compliance of the foot (the bracket between carriage and leg) in its link
        frame: origin at the centre of the leg's first joint, axes ``foot_frame``.
    leg_compliance : (6, 6)
        Compliance of the leg link (3-PUU: the equivalent limb; parallelogram
        machines: ONE bar) in its link frame: origin at its far joint centre, x
        along the leg.
    actuator_stiffness
        K_act of each linear actuator, N/mm.
    leg_length
        Joint-centre distance of the leg, mm.
    foot_offset
        From the carriage's reference point to the leg's first joint centre, chain axes, mm.
        (For a prismatic actuator it only shifts the carriage; kept for completeness.)
    foot_frame
        Axes of the foot's link frame as columns in chain axes (3×3 rotation).  Default
        :data:`FOOT_FRAME` (assumed): the foot's x along the actuator towards the platform, its y
        (the axis of its far joint boss, see :mod:`linkfea.shapes.orthoglide_foot`) along the
        leg's first joint axis, local z.
    tool_offset
        From the centre of the leg's last joint to the platform reference point, chain axes, mm.
    placement
        4×4 pose of the machine frame in the world (postures are world points).
    stroke
        Optional ``(min, max)`` of the actuated coordinate (mm, from its Q0 value); ``None`` = unlimited.
    """

    foot_compliance: np.ndarray
    leg_compliance: np.ndarray
    actuator_stiffness: float = 1.0e4
    leg_length: float = 310.25
    foot_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    foot_frame: np.ndarray = field(default_factory=lambda: FOOT_FRAME.copy())
    tool_offset: np.ndarray = field(default_factory=lambda: np.array([40.0, 0.0, 0.0]))
    placement: np.ndarray = field(default_factory=lambda: np.eye(4))
    stroke: tuple | None = None

    #: registry name, set by subclasses
    kind = "orthogonal"

    def __post_init__(self):
        k = self.kind
        s = object.__setattr__
        s(self, "foot_compliance", check_compliance(self.foot_compliance, f"{k}.foot_compliance"))
        s(self, "leg_compliance", check_compliance(self.leg_compliance, f"{k}.leg_compliance"))
        s(self, "actuator_stiffness", check_positive(self.actuator_stiffness, f"{k}.actuator_stiffness", "N/mm"))
        s(self, "leg_length", check_positive(self.leg_length, f"{k}.geometry.leg_length", "mm"))
        s(self, "foot_offset", check_vector(self.foot_offset, f"{k}.geometry.foot_offset"))
        s(self, "foot_frame", check_rotation(self.foot_frame, f"{k}.geometry.foot_frame"))
        s(self, "tool_offset", check_vector(self.tool_offset, f"{k}.geometry.tool_offset"))
        s(self, "placement", check_placement(self.placement, f"{k}.geometry.placement"))
        if self.stroke is not None:
            lo, hi = (float(v) for v in self.stroke)
            if not lo < hi:
                raise InputError(f"stroke = {self.stroke!r}: must be (min, max) with min < max (mm)",
                                 field=f"{k}.geometry.stroke")
            s(self, "stroke", (lo, hi))

    n_chains = 3
    passive_names = ("q1", "q2")
    #: Section ``(b, h)`` (mm) of the example leg or bar of :meth:`example` (eq. 13, aluminium).
    example_leg_section = (20.0, 10.0)

    @classmethod
    def example(cls, **kw):
        """Aluminium links by eq. 13: foot 100×40×20 mm, leg ``leg_length`` (310.25 mm) with the section
        :attr:`example_leg_section`."""
        foot = rect_bar_compliance(100.0, 40.0, 20.0)
        leg = rect_bar_compliance(kw.get("leg_length", 310.25), *cls.example_leg_section)
        return cls(foot_compliance=kw.pop("foot_compliance", foot), leg_compliance=kw.pop("leg_compliance", leg), **kw)

    def inverse_kinematics(self, points) -> InverseKinematics:
        """Rigid inverse kinematics at world points ``(P, 3)`` (or one ``(3,)``), mm.

        Raises :class:`~linkfea.errors.KinematicsError` naming the posture and the chain
        when a posture is outside the workspace.
        """
        pw = check_points(points, self.kind)
        pm = machine_points(pw, self.placement)
        rho, q, u = inverse_kinematics(pm, self.leg_length, self.kind, pw, self.stroke)
        return InverseKinematics(points=pw, actuated=rho, passive=q, passive_names=self.passive_names,
                                 leg_directions=u @ self.placement[:3, :3].T)

    def reachable(self, points) -> np.ndarray:
        """``(P,)`` bool: True where :meth:`inverse_kinematics` has a solution."""
        pw = check_points(points, self.kind)
        pm = machine_points(pw, self.placement)
        L = self.leg_length
        ok = np.ones(len(pw), bool)
        for i in range(3):
            d = pm @ CHAIN_FRAMES[i]
            perp2 = d[:, 1] ** 2 + d[:, 2] ** 2
            ok &= perp2 < L * L
            if self.stroke is not None:
                rho = d[:, 0] + L - np.sqrt(np.maximum(L * L - perp2, 0.0))
                ok &= (rho >= self.stroke[0]) & (rho <= self.stroke[1])
        return ok

    def _head(self, i: int, rho: np.ndarray) -> tuple:
        """Base, actuator, foot and foot spring of chain ``i`` (shared by both machines)."""
        return (
            Fixed(base_transform(i, self.placement, self.leg_length, self.foot_offset, self.tool_offset),
                  name="base"),
            Joint("prismatic", "x", rho, role="actuated", stiffness=self.actuator_stiffness, name="act"),
            Fixed(homogeneous(self.foot_frame, self.foot_offset), name="foot"),
            Spring(compliance=self.foot_compliance, name="foot"),
            Fixed(homogeneous(self.foot_frame.T), name="foot_back"),
        )

    def chains(self, points) -> tuple:
        """The three VJM chains (batched over the postures), ending at the platform point, realised for
        the VJM core (:func:`linkfea.assemble.parallelogram.realise`)."""
        return tuple(realise(c) for c in self.chains_from_ik(self.inverse_kinematics(points)))

    def chains_from_ik(self, ik: InverseKinematics) -> tuple:  # pragma: no cover
        """The chains at the IK's postures as described (a parallelogram as one element)."""
        raise NotImplementedError
