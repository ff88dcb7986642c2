"""Tests of the manipulators (3-PUU, Orthoglide 3-PRPaR, Delta 3-RRPaR): kinematics and stiffness.

References are independent of the code under test: forward models written out here from the
documented chain formulas (closure), exact geometric facts (perpendicular legs at Q0, the
diagonal symmetry), finite differences, hand derivations and invariances.

Tolerances
    CLOSE = 1e-9 mm (relative to ~300 mm lengths: a few hundred ulps of the chained 4×4 products).
"""

from __future__ import annotations

import numpy as np
import pytest

from linkfea.errors import InputError, KinematicsError
from linkfea.assemble.manipulators import MANIPULATORS, Delta, Orthoglide, PUU, build

#: closure tolerance, mm: 4×4 products of ~10 factors with entries up to ~1e3 mm, double precision.
CLOSE = 1e-9

Q0 = np.zeros(3)
Q1 = -73.65 * np.ones(3)
Q2 = 126.35 * np.ones(3)


def _R(axis, a):
    c, s = np.cos(a), np.sin(a)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def _H(R=np.eye(3), p=np.zeros(3)):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def _Tx(a):
    return _H(p=[a, 0, 0])


def _generic_points(rng, n=7, half=90.0):
    return rng.uniform(-half, half, size=(n, 3))


# ---------------------------------------------------------------------------------------------
# independent forward models, written from the documented chain formulas
# ---------------------------------------------------------------------------------------------
_PERM = [np.eye(3)[:, [0, 1, 2]], np.eye(3)[:, [1, 2, 0]], np.eye(3)[:, [2, 0, 1]]]


def _forward_orthogonal(m, i, rho, q1, q2, q3=None, q4=None, parallelogram=False):
    Ri = _PERM[i]
    K0 = -Ri @ (m.tool_offset + [m.leg_length, 0, 0] + m.foot_offset)
    T = m.placement @ _H(Ri, K0) @ _Tx(rho) @ _H(m.foot_frame, m.foot_offset) @ _H(m.foot_frame.T)
    if parallelogram:   # eq 14: R_y(q2) Tx(L) R_y(-q2), then R_z(-q1)
        T = T @ _H(_R("z", q1)) @ _H(_R("y", q2)) @ _Tx(m.leg_length) @ _H(_R("y", -q2)) @ _H(_R("z", -q1))
    else:
        T = T @ _H(_R("z", q1) @ _R("y", q2)) @ _Tx(m.leg_length) @ _H(_R("y", q3) @ _R("z", q4))
    return T @ _H(Ri.T, m.tool_offset)


def _forward_delta(m, i, th, q1, q2, q4):
    ph = m.azimuths[i]
    A = [m.base_radius * np.cos(ph), m.base_radius * np.sin(ph), m.base_height]
    T = m.placement @ _H(_R("z", ph), A) @ _H(_R("y", th)) @ _Tx(m.arm_length) @ _H(_R("y", q1))
    T = T @ _H(_R("x", -np.pi / 2)) @ _H(_R("y", q2)) @ _Tx(m.forearm_length) @ _H(_R("y", -q2))
    return T @ _H(_R("z", q4)) @ _H(_R("x", np.pi / 2) @ _R("z", -ph), [-m.platform_radius, 0, 0])


def _placement(rng):
    a = rng.normal(size=3)
    ang = np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]]) / ang
    R = np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K
    return _H(R, rng.uniform(-500, 500, 3))


def _machines():
    """Each type with generic offsets (foot offset/frame, tool offset, placement) to expose frame slips."""
    rng = np.random.default_rng(3)
    Rf = _R("z", 0.3) @ _R("x", -0.4)
    return {
        "puu": PUU.example(foot_offset=[5.0, -12.0, 30.0], foot_frame=Rf, tool_offset=[35.0, 8.0, -6.0],
                           placement=_placement(rng)),
        "orthoglide": Orthoglide.example(foot_offset=[5.0, -12.0, 30.0], foot_frame=Rf,
                                         tool_offset=[35.0, 8.0, -6.0], placement=_placement(rng)),
        "delta": Delta.example(placement=_placement(rng), phi0=0.2),
    }


# ---------------------------------------------------------------------------------------------
# inverse kinematics
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["puu", "orthoglide", "delta"])
def test_ik_closure_independent_forward_model(kind):
    """The forward model of every chain, at the IK's joint values, reaches the posture with the platform
    orientation of the machine frame (translational platform)."""
    m = _machines()[kind]
    rng = np.random.default_rng(11)
    pm = _generic_points(rng, 9)
    pw = pm @ m.placement[:3, :3].T + m.placement[:3, 3]
    ik = m.inverse_kinematics(pw)
    for i in range(3):
        for k in range(len(pw)):
            q = ik.passive[k, i]
            if kind == "puu":
                T = _forward_orthogonal(m, i, ik.actuated[k, i], *q)
            elif kind == "orthoglide":
                T = _forward_orthogonal(m, i, ik.actuated[k, i], *q, parallelogram=True)
            else:
                T = _forward_delta(m, i, ik.actuated[k, i], *q)
            assert np.abs(T[:3, 3] - pw[k]).max() < CLOSE
            assert np.abs(T[:3, :3] - m.placement[:3, :3]).max() < 1e-12   # unit entries: ~ulps
            # the leg direction reported by the IK is the unit vector along the leg
            assert np.isclose(np.linalg.norm(ik.leg_directions[k, i]), 1.0, atol=1e-12)


def test_puu_rigid_constraints_q3_q4():
    """Section IV.A: q3 = -q2 and q4 = -q1 in the rigid case."""
    m = PUU.example()
    ik = m.inverse_kinematics(_generic_points(np.random.default_rng(2)))
    assert np.array_equal(ik.passive[..., 2], -ik.passive[..., 1])
    assert np.array_equal(ik.passive[..., 3], -ik.passive[..., 0])


@pytest.mark.parametrize("cls", [PUU, Orthoglide])
def test_q0_legs_perpendicular_and_parallel_to_actuators(cls):
    """At the isotropic posture Q0 the legs are mutually perpendicular and along their actuators x, y, z."""
    m = cls.example()
    ik = m.inverse_kinematics(Q0)
    u = ik.leg_directions[0]
    assert np.abs(u @ u.T - np.eye(3)).max() < 1e-15     # exact zeros and ones
    assert np.abs(u - np.eye(3)).max() < 1e-15
    assert np.abs(ik.actuated).max() < 1e-12             # rho is measured from Q0
    assert np.abs(ik.passive).max() < 1e-15


@pytest.mark.parametrize("cls", [PUU, Orthoglide])
@pytest.mark.parametrize("point", [Q1, Q2], ids=["Q1", "Q2"])
def test_diagonal_postures_symmetric(cls, point):
    """On the diagonal the three chains are images of each other under the 120° rotation about (1,1,1):
    equal actuated coordinates, equal leg angle to the actuator, leg directions cyclic permutations."""
    m = cls.example()
    ik = m.inverse_kinematics(point)
    a = ik.actuated[0]
    assert np.ptp(a) < 1e-12
    # hand value: d = t(1,1,1), rho = t + L - sqrt(L² - 2t²)
    t, L = point[0], m.leg_length
    assert np.isclose(a[0], t + L - np.sqrt(L * L - 2 * t * t), rtol=0, atol=1e-12)
    u = ik.leg_directions[0]
    assert np.allclose(u[1], np.roll(u[0], 1), atol=1e-15)
    assert np.allclose(u[2], np.roll(u[0], 2), atol=1e-15)


def test_delta_reference_posture_arm_angle():
    """At the machine origin the arms are at reference_arm_angle below horizontal (by construction of
    base_height), all three alike, and the forearm length closes the loop."""
    m = Delta.example()
    ik = m.inverse_kinematics(Q0)
    assert np.allclose(ik.actuated[0], np.pi / 6, atol=1e-12)
    # elbow-out branch: the elbow is farther from the axis than the actuator
    bx = m.base_radius + m.arm_length * np.cos(ik.actuated[0, 0])
    assert bx > m.base_radius


@pytest.mark.parametrize("kind", ["puu", "orthoglide", "delta"])
def test_ik_outside_workspace_names_posture_and_chain(kind):
    m = MANIPULATORS[kind].example()
    far = np.array([[0.0, 0.0, 0.0], [0.0, 2000.0, 0.0]])
    with pytest.raises(KinematicsError) as ei:
        m.inverse_kinematics(far)
    msg = str(ei.value)
    assert "posture #1" in msg and "2000" in msg and "chain" in msg


def test_ik_stroke_limit():
    m = Orthoglide.example(stroke=(-50.0, 50.0))
    m.inverse_kinematics([[40.0, 0, 0]])
    with pytest.raises(KinematicsError, match=r"chain 0 \(x\).*stroke"):
        m.inverse_kinematics([[60.0, 0, 0]])


# ---------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------
def test_unknown_manipulator_lists_valid_names():
    with pytest.raises(InputError, match=r"'hexapod'.*\['delta', 'orthoglide', 'puu'\]"):
        build("hexapod", foot_compliance=None, leg_compliance=None)


@pytest.mark.parametrize("bad, match", [
    (np.eye(5), r"6x6"),
    (np.diag([1.0, 1, 1, 1, 1, -1]), r"positive definite"),
    (np.eye(6) + np.triu(np.ones((6, 6)), 1) * 0.1, r"not symmetric"),
], ids=["shape", "not-pd", "asymmetric"])
def test_bad_link_compliance(bad, match):
    with pytest.raises(InputError, match=match) as ei:
        build("puu", foot_compliance=bad, leg_compliance=None, field="manipulators.m")
    assert "\n" not in str(ei.value)
    assert "manipulators.m.foot_compliance" in str(ei.value)


@pytest.mark.parametrize("k", [-1.0, 0.0, float("nan")])
def test_bad_actuator_stiffness(k):
    with pytest.raises(InputError, match=r"actuator_stiffness.*> 0"):
        build("orthoglide", foot_compliance=None, leg_compliance=None, actuator_stiffness=k)


def test_unknown_geometry_parameter():
    with pytest.raises(InputError, match=r"unknown geometry parameter 'leg_lenght'.*leg_length"):
        build("orthoglide", foot_compliance=None, leg_compliance=None, geometry={"leg_lenght": 300})


def test_unknown_parallelogram_model():
    with pytest.raises(InputError, match=r"'exact'.*\['numeric', 'analytic', 'closed-form'\]"):
        build("orthoglide", foot_compliance=None, leg_compliance=None, parallelogram="exact")
