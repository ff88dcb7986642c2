"""The Delta 3-RRPaR (Clavel type): revolute actuators at 120°, arms (the feet), parallelogram forearms.

Machine frame: origin at the reference posture of the platform point, z up; the
actuator axes lie in the plane ``z = base_height`` at distance ``base_radius``
from the z axis, chain ``i`` at azimuth ``phi_i = phi0 + 120°·i``.  Chain frame:
``R_z(phi_i)`` (x radial outwards, y along the actuator axis, z up).  Chain ``i``:

    [R_z(phi_i), A_i] · R_y(θ + θ0) · Tx(L_a) · V_s(arm) · R_y(q1) · R_x(-90°)
          · [parallelogram: R_y'(q2) Tx(L_b) · V_s(K_Plg(q2)) · R_y'(-q2)] · R_z'(q4) · [tool]

* ``θ`` (rad) is the actuated arm angle, positive downwards (``R_y(θ) e_x = (cos θ, 0, -sin θ)``);
* the arm (the "foot" link) has its link frame at the elbow, x along the arm, y along the
  actuator axis;
* the elbow revolute ``q1`` has its axis parallel to the actuator axis, along the
  parallelogram's short side; ``R_x(-90°)`` turns the frame so that the parallelogram
  template of :mod:`linkfea.assemble.parallelogram` (bars ``d`` apart along its z, pivots
  about its y) has its z along the actuator axis; ``q2`` is the parallelogram's mobility;
* the platform revolute ``q4 = -(θ + q1)`` (axis parallel to the actuator axis) keeps the
  platform's orientation; the tool transform goes from the forearm's far short-side
  centre to the platform point: ``[R_x(90°) R_z(-phi_i), (-r_p, 0, 0)]``.

Inverse kinematics, chain axes with origin at the actuator axis: ``c = R_z(-phi)(p - A) +
r_p e_x`` is the platform joint centre; the elbow ``b = L_a (cos θ, 0, -sin θ)`` must satisfy
``|c - b| = L_b``, i.e. ``E cos θ + F sin θ = G`` with ``E = c_x``, ``F = -c_z``,
``G = (|c|² + L_a² - L_b²)/(2 L_a)``; the elbow-out branch is
``θ = atan2(F, E) - acos(G / sqrt(E² + F²))``.  ``|G| > sqrt(E² + F²)``: outside the workspace.

Default geometry (assumed, a mid-size Clavel-type Delta): base radius 200 mm, arm 350 mm,
forearm 800 mm, parallelogram width 100 mm, platform radius 50 mm, base height
chosen so that the arms are at 30° below horizontal at the reference posture, K_act = 1e8 N·mm/rad.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from ...conventions import rotation_matrix
from ...errors import InputError
from ..chain import Chain, Fixed, Joint, Spring
from ..parallelogram import DEFAULT_MODEL, Parallelogram, check_model, realise
from ._common import (InverseKinematics, check_compliance, check_placement, check_points, check_positive,
                      fail_outside, homogeneous, rect_bar_compliance)

logger = logging.getLogger(__name__)

_RX_M90 = rotation_matrix("x", -np.pi / 2)
_RX_P90 = rotation_matrix("x", np.pi / 2)


def reference_height(base_radius, arm_length, forearm_length, platform_radius, arm_angle) -> float:
    """Height of the actuator plane above the platform point when the arms are at ``arm_angle`` (rad, down)."""
    bx = base_radius + arm_length * np.cos(arm_angle) - platform_radius
    bz = arm_length * np.sin(arm_angle)
    return float(bz + np.sqrt(forearm_length**2 - bx**2))


@dataclass(frozen=True, eq=False)
class Delta:
    """Delta 3-RRPaR geometry and link data.

    Parameters
    ----------
    foot_compliance : (6, 6)
        Compliance of the arm in its link frame (origin at the elbow, x along the arm from the
        actuator, y along the actuator axis).
    leg_compliance : (6, 6)
        Compliance of ONE forearm bar in its link frame (origin at its far joint, x along the bar).
    actuator_stiffness
        K_act of each rotary actuator, N·mm/rad.
    base_radius, arm_length, forearm_length, parallelogram_width, platform_radius
        mm (see the module docstring).
    base_height
        Height of the actuator plane above the machine origin, mm; ``None``: the arms are at
        ``reference_arm_angle`` below horizontal at the origin.
    reference_arm_angle
        rad, used when ``base_height`` is ``None``.
    phi0
        Azimuth of chain 0's actuator, rad.
    placement
        4×4 pose of the machine frame in the world.
    parallelogram
        ``"numeric"`` (eqs. 15–16) or ``"analytic"`` (eq. 17).
    """

    foot_compliance: np.ndarray
    leg_compliance: np.ndarray
    actuator_stiffness: float = 1.0e8
    base_radius: float = 200.0
    arm_length: float = 350.0
    forearm_length: float = 800.0
    parallelogram_width: float = 100.0
    platform_radius: float = 50.0
    base_height: float | None = None
    reference_arm_angle: float = np.pi / 6
    phi0: float = 0.0
    placement: np.ndarray = field(default_factory=lambda: np.eye(4))
    parallelogram: str = DEFAULT_MODEL

    kind = "delta"
    n_chains = 3
    passive_names = ("q1", "q2", "q4")

    def __post_init__(self):
        k, s = self.kind, object.__setattr__
        s(self, "foot_compliance", check_compliance(self.foot_compliance, f"{k}.foot_compliance"))
        s(self, "leg_compliance", check_compliance(self.leg_compliance, f"{k}.leg_compliance"))
        s(self, "actuator_stiffness", check_positive(self.actuator_stiffness, f"{k}.actuator_stiffness", "N·mm/rad"))
        for name in ("base_radius", "arm_length", "forearm_length", "parallelogram_width", "platform_radius"):
            s(self, name, check_positive(getattr(self, name), f"{k}.geometry.{name}", "mm"))
        s(self, "placement", check_placement(self.placement, f"{k}.geometry.placement"))
        check_model(self.parallelogram, field=f"{k}.parallelogram")
        if self.base_height is None:
            bx = self.base_radius + self.arm_length * np.cos(self.reference_arm_angle) - self.platform_radius
            if abs(bx) >= self.forearm_length:
                raise InputError(f"forearm_length = {self.forearm_length:g} mm is too short for the reference "
                                 f"posture (needs > {abs(bx):.6g} mm)", field=f"{k}.geometry.forearm_length")
            s(self, "base_height", reference_height(self.base_radius, self.arm_length, self.forearm_length,
                                                    self.platform_radius, self.reference_arm_angle))
        else:
            s(self, "base_height", float(self.base_height))

    @property
    def azimuths(self) -> np.ndarray:
        return self.phi0 + 2 * np.pi / 3 * np.arange(3)

    def _actuator_point(self, i: int) -> np.ndarray:
        ph = self.azimuths[i]
        return np.array([self.base_radius * np.cos(ph), self.base_radius * np.sin(ph), self.base_height])

    def _closure(self, pm, i):
        Rz = rotation_matrix("z", self.azimuths[i])
        c = (pm - self._actuator_point(i)) @ Rz
        c[:, 0] += self.platform_radius
        E, F = c[:, 0], -c[:, 2]
        La, Lb = self.arm_length, self.forearm_length
        G = (np.einsum("pi,pi->p", c, c) + La**2 - Lb**2) / (2 * La)
        rho = np.hypot(E, F)
        return Rz, c, E, F, G, rho

    def reachable(self, points) -> np.ndarray:
        """``(P,)`` bool: True where :meth:`inverse_kinematics` has a solution."""
        pw = check_points(points, self.kind)
        pm = (pw - self.placement[:3, 3]) @ self.placement[:3, :3]
        ok = np.ones(len(pw), bool)
        for i in range(3):
            *_, G, rho = self._closure(pm, i)
            ok &= np.abs(G) < rho * (1 - 1e-12)
        return ok

    def inverse_kinematics(self, points) -> InverseKinematics:
        """Arm angles (rad, down positive) and passive angles ``q1, q2, q4`` at world points (P, 3)."""
        pw = check_points(points, self.kind)
        R, p0 = self.placement[:3, :3], self.placement[:3, 3]
        pm = (pw - p0) @ R
        La, Lb = self.arm_length, self.forearm_length
        P = pm.shape[0]
        th = np.empty((P, 3))
        q = np.empty((P, 3, 3))
        u = np.empty((P, 3, 3))
        for i, ph in enumerate(self.azimuths):
            Rz, c, E, F, G, rho = self._closure(pm, i)
            bad = np.abs(G) >= rho * (1 - 1e-12)
            if np.any(bad):
                fail_outside(self.kind, str(i), pw, bad,
                             f"the forearm (length {Lb:g} mm) and arm (length {La:g} mm) cannot close the loop")
            t = np.arctan2(F, E) - np.arccos(G / rho)
            b = La * np.stack([np.cos(t), np.zeros_like(t), -np.sin(t)], -1)
            w = (c - b) / Lb                                   # forearm direction, chain axes
            # in the arm frame: w' = R_y(-θ) w = (cos q1 cos q2, -sin q2, -sin q1 cos q2)
            ct, st = np.cos(t), np.sin(t)
            wx = ct * w[:, 0] - st * w[:, 2]
            wz = st * w[:, 0] + ct * w[:, 2]
            q2 = -np.arcsin(np.clip(w[:, 1], -1.0, 1.0))
            q1 = np.arctan2(-wz, wx)
            th[:, i] = t
            q[:, i] = np.stack([q1, q2, -(t + q1)], -1)
            u[:, i] = w @ Rz.T @ R.T
        return InverseKinematics(points=pw, actuated=th, passive=q, passive_names=self.passive_names,
                                 leg_directions=u)

    def chains(self, points) -> tuple:
        """The three VJM chains, realised for the VJM core (:func:`linkfea.assemble.parallelogram.realise`)."""
        return tuple(realise(c) for c in self.chains_from_ik(self.inverse_kinematics(points)))

    def chains_from_ik(self, ik: InverseKinematics) -> tuple:
        """Chains at the IK's postures; the parallelogram is one :class:`~linkfea.assemble.parallelogram.Parallelogram`
        element, realised by the engine that evaluates the chains."""
        out = []
        for i, ph in enumerate(self.azimuths):
            Rz = rotation_matrix("z", ph)
            q = ik.passive[:, i]
            els = (
                Fixed(self.placement @ homogeneous(Rz, self._actuator_point(i)), name="base"),
                Joint("revolute", "y", ik.actuated[:, i], role="actuated", stiffness=self.actuator_stiffness,
                      name="act"),
                Fixed(homogeneous(None, [self.arm_length, 0.0, 0.0]), name="arm"),
                Spring(compliance=self.foot_compliance, name="foot"),
                Joint("revolute", "y", q[:, 0], name="r1"),
                Fixed(homogeneous(_RX_M90), name="plg_frame"),
                Parallelogram(self.leg_compliance, self.forearm_length, self.parallelogram_width, q[:, 1],
                              model=self.parallelogram),
                Joint("revolute", "z", q[:, 2], name="r2"),
                Fixed(homogeneous(_RX_P90 @ Rz.T, [-self.platform_radius, 0.0, 0.0]), name="tool"),
            )
            out.append(Chain(els, name=f"delta chain {i}"))
        return tuple(out)

    @classmethod
    def example(cls, **kw) -> "Delta":
        """Aluminium links by eq. 13: arm 350 mm, 40×30 mm; forearm bar 800 mm, 16×16 mm."""
        arm = rect_bar_compliance(kw.get("arm_length", 350.0), 30.0, 40.0)
        bar = rect_bar_compliance(kw.get("forearm_length", 800.0), 16.0, 16.0)
        return cls(foot_compliance=kw.pop("foot_compliance", arm), leg_compliance=kw.pop("leg_compliance", bar), **kw)
