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


# ---------------------------------------------------------------------------------------------
# Jacobians vs finite differences
# ---------------------------------------------------------------------------------------------
from linkfea.assemble.jacobian import chain_jacobian, chain_pose  # noqa: E402
from linkfea.assemble.stiffness import chain_stiffness, manipulator_stiffness_eq12  # noqa: E402
from linkfea.assemble.workspace import evaluate  # noqa: E402
from linkfea.conventions import transform_stiffness  # noqa: E402
from linkfea.errors import SingularityWarning  # noqa: E402


def _vee_log_small(R):
    """Rotation vector of a near-identity rotation (the antisymmetric part is enough at O(h³))."""
    A = 0.5 * (R - np.swapaxes(R, -1, -2))
    return np.stack([A[..., 2, 1], A[..., 0, 2], A[..., 1, 0]], -1)


def _fd_columns(chain, n, which, h):
    """Central FD of the end twist (world: dp, dphi) per coordinate; (P, 6, n)."""
    P = chain.batch
    cols = []
    for j in range(n):
        e = np.zeros((P, n))
        e[:, j] = h
        kw_p, kw_m = {which: e}, {which: -e}
        Tp, Tm = chain_pose(chain, **kw_p), chain_pose(chain, **kw_m)
        dp = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
        dphi = _vee_log_small(Tp[:, :3, :3] @ np.swapaxes(Tm[:, :3, :3], 1, 2)) / (2 * h)
        cols.append(np.concatenate([dp, dphi], 1))
    return np.stack(cols, -1)


@pytest.mark.parametrize("kind", ["puu", "orthoglide", "delta"])
def test_jacobians_match_finite_differences(kind):
    """J_θ and J_q of every chain at generic postures (non-trivial orientations, offsets and placement)
    against central differences of the chain pose.  h = 1e-5 (mm or rad): truncation O(h²·L) ~ 1e-7
    and rounding ~ eps·|p|/h ~ 1e-8 (|p| ~ 1e3 mm); tolerance 1e-6 absolute on columns of size up to
    ~1e3 mm/rad, i.e. ~1e-9 relative — a sign slip in a coupling block is O(1)."""
    m = _machines()[kind]
    pm = _generic_points(np.random.default_rng(5), 4, 70.0)
    pw = pm @ m.placement[:3, :3].T + m.placement[:3, 3]
    for ch in m.chains(pw):
        jac = chain_jacobian(ch)
        for which, J in (("dtheta", jac.J_theta), ("dq", jac.J_q)):
            fd = _fd_columns(ch, J.shape[2], which, 1e-5)
            assert np.abs(fd - J).max() < 1e-6, (ch.name, which, np.abs(fd - J).max())
        # the rotation-translation coupling is really exercised: translation columns of the rotational
        # coordinates are large (moment arms of hundreds of mm)
        assert np.abs(jac.J_theta[:, :3, -3:]).max() > 10.0


# ---------------------------------------------------------------------------------------------
# eq 11 vs eq 12; overconstrained machines refuse eq 12
# ---------------------------------------------------------------------------------------------
def test_puu_eq11_equals_eq12():
    """The 3-PUU is not overconstrained (18×18 in eq 12): the Gosselin-type elimination and the bordered
    system give the same K_m.  Tolerance 1e-8 relative on the length-scaled matrix: two different
    factorisations of matrices with scaled condition numbers ~1e3–1e4."""
    m = _machines()["puu"]
    pm = _generic_points(np.random.default_rng(8), 6, 80.0)
    pw = pm @ m.placement[:3, :3].T + m.placement[:3, 3]
    res = evaluate(m, pw)
    K12 = manipulator_stiffness_eq12([chain_jacobian(c) for c in m.chains(pw)])
    ell = 300.0
    D = np.array([1, 1, 1, ell, ell, ell]) ** -1.0
    a, b = D * res.K * D[:, None], D * K12 * D[:, None]
    assert np.abs(a - b).max() / np.abs(a).max() < 1e-8


@pytest.mark.parametrize("kind", ["orthoglide", "delta"])
def test_eq12_refuses_overconstrained(kind):
    """18×15: the parallelogram machines are overconstrained; eq 12 is not square."""
    m = MANIPULATORS[kind].example()
    with pytest.raises(InputError, match="overconstrained"):
        manipulator_stiffness_eq12([chain_jacobian(c) for c in m.chains(np.zeros(3))])


# ---------------------------------------------------------------------------------------------
# hand derivation at Q0
# ---------------------------------------------------------------------------------------------
def _diag_links():
    foot = np.diag([2e-5, 7e-5, 3e-5, 4e-7, 9e-7, 6e-7])
    leg = np.diag([5e-5, 4e-3, 6e-3, 2e-6, 8e-7, 3e-7])
    return foot, leg


@pytest.mark.parametrize("kind, model", [("puu", None), ("orthoglide", "numeric"), ("orthoglide", "analytic")])
def test_q0_force_along_x_hand_derivation(kind, model):
    """At Q0 a force F along x goes axially through chain x alone: every leg is along its actuator and
    the passive joints of chains y and z let the platform translate along x freely (their U/R axes are
    perpendicular to x and to their own leg), so chain x carries F through the actuator (1/K_act), the
    foot (the x-x entry of its translational compliance turned into chain axes, R_f C_tt R_fᵀ) and the
    leg axially (3-PUU: the limb's C11; parallelogram: two bars in parallel, C11/2).  With diagonal link
    compliances (no coupling) and the platform point on every leg's axis (tool offset along the leg; a
    transverse tool offset would make chain x carry a couple) nothing rotates and the platform moves
    along x only:
    C_m[:, 0] = (c, 0, 0, 0, 0, 0).  By the cyclic symmetry C_yy = C_zz = c.
    Tolerance 1e-10 relative: exact linear algebra, rounding only."""
    foot, leg = _diag_links()
    Rf = _R("z", 0.3) @ _R("x", -0.4)        # foot frame not aligned with the chain axes
    kw = dict(foot_compliance=foot, leg_compliance=leg, foot_frame=Rf, actuator_stiffness=8e3,
              tool_offset=[30.0, 0.0, 0.0], foot_offset=[10.0, 20.0, -5.0])
    m = PUU(**kw) if kind == "puu" else Orthoglide(parallelogram=model, **kw)
    c_foot = (Rf @ foot[:3, :3] @ Rf.T)[0, 0]
    c_leg = leg[0, 0] if kind == "puu" else leg[0, 0] / 2
    c = 1 / 8e3 + c_foot + c_leg
    res = evaluate(m, Q0, wrench=[1.0, 0, 0, 0, 0, 0])
    C = res.C[0]
    assert abs(C[0, 0] - c) < 1e-10 * c
    assert np.abs(C[1:3, 0]).max() < 1e-10 * c
    assert np.abs(C[3:, 0]).max() * 300.0 < 1e-10 * c      # rotations, times a 300 mm arm
    assert np.allclose(np.diag(C)[:3], c, rtol=1e-10, atol=0)
    # per chain (the designer's information): chain x carries the whole force, its actuator spring
    # deflects F/K_act; chains y and z carry nothing
    ch = res.chains
    assert np.allclose(ch[0].wrench[0], [1, 0, 0, 0, 0, 0], atol=1e-10)
    assert np.abs(ch[1].wrench[0]).max() < 1e-10 and np.abs(ch[2].wrench[0]).max() < 1e-10
    i_act = ch[0].theta_labels.index("act:q")
    assert np.isclose(ch[0].dtheta[0, i_act], 1 / 8e3, rtol=1e-10)


def test_q0_translational_compliance_equal_puu_orthoglide():
    """With the limb = two bars side by side (doubled section), the Q0 translational compliances of the
    3-PUU and of the 3-PRPaR are equal (Table I: 2.78e-4 for both): the same axial path."""
    foot, bar = _diag_links()
    limb = bar.copy()
    limb[0, 0] /= 2
    a = evaluate(PUU(foot_compliance=foot, leg_compliance=limb), Q0).principal.translational
    b = evaluate(Orthoglide(foot_compliance=foot, leg_compliance=bar), Q0).principal.translational
    assert np.allclose(a, b, rtol=1e-10)


# ---------------------------------------------------------------------------------------------
# SPD, singularities
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["puu", "orthoglide", "delta"])
def test_km_spd_away_from_singularities(kind):
    """K_m symmetric positive definite at generic postures (rank 6, positive scaled eigenvalues, C K = I).
    Tolerances: asymmetry 1e-12 relative; C K = I to 1e-8 on the length-scaled matrices (cond ≲ 1e5)."""
    m = _machines()[kind]
    pm = _generic_points(np.random.default_rng(21), 12, 90.0)
    pw = pm @ m.placement[:3, :3].T + m.placement[:3, 3]
    res = evaluate(m, pw)
    K = res.K
    assert np.abs(K - np.swapaxes(K, 1, 2)).max() <= 1e-12 * np.abs(K).max()
    assert np.all(res.stiffness.rank == 6)
    assert np.all(res.stiffness.eigenvalues[:, 0] > 0)
    ell = res.stiffness.length_scale
    D = np.ones((len(pw), 6))
    D[:, 3:] = ell[:, None]
    DD = D[:, :, None] * D[:, None, :]
    I = (res.C / DD) @ (res.K * DD)                          # D⁻¹ C K D: dimensionless entries
    assert np.abs(I - np.eye(6)).max() < 1e-8


@pytest.mark.parametrize("kind", ["puu", "orthoglide"])
def test_parallel_singularity_legs_coplanar(kind):
    """On the diagonal p = t(1,1,1) the leg directions are cyclic permutations of (s, t, t)/L with
    s = sqrt(L² - 2t²), so det[u1 u2 u3] = (s - t)² (s + 2t)/L³.  s + 2t = 0 at t = -L/sqrt(6): the legs
    are coplanar, all perpendicular to n = (1,1,1)/sqrt(3); the platform can translate along n with no
    actuator or link deformation (each leg end moves perpendicular to its leg, which the passive joints
    allow).  Expected: rank 5, null twist ±(n, 0), SingularityWarning; C_m finite (pseudo-inverse)."""
    m = MANIPULATORS[kind].example()
    t = -m.leg_length / np.sqrt(6)
    ik = m.inverse_kinematics(t * np.ones(3))
    assert abs(np.linalg.det(ik.leg_directions[0])) < 1e-14          # coplanar legs (independent check)
    with pytest.warns(SingularityWarning, match="rank-deficient"):
        res = evaluate(m, t * np.ones(3))
    st = res.stiffness
    assert st.rank[0] == 5 and st.singular[0]
    null = st.null_space(0)
    assert null.shape == (6, 1)
    n = np.r_[np.ones(3) / np.sqrt(3), np.zeros(3)]
    assert abs(abs(null[:, 0] @ n) - 1) < 1e-8        # unit twists; direction exact up to rounding
    assert np.all(np.isfinite(res.C))
    assert np.abs(res.K[0] @ n).max() < 1e-8 * np.abs(res.K[0]).max()


@pytest.mark.parametrize("kind", ["puu", "orthoglide"])
def test_near_singular_posture_large_finite_compliance_and_warning(kind):
    """0.05 mm from the coplanar-legs posture: the compliance along n = (1,1,1)/sqrt(3) is finite but
    orders of magnitude above its value at Q0 (the actuators' stiffness along n vanishes as the square of
    the legs' component along n, ~ (δ/L)²), with a SingularityWarning (scaled condition number > 1e6)."""
    m = MANIPULATORS[kind].example()
    t = -m.leg_length / np.sqrt(6) + 0.05
    with pytest.warns(SingularityWarning, match="ill-conditioned"):
        res = evaluate(m, t * np.ones(3))
    assert res.stiffness.rank[0] == 6
    n = np.ones(3) / np.sqrt(3)
    c_n = n @ res.C[0, :3, :3] @ n
    c0 = n @ evaluate(m, Q0).C[0, :3, :3] @ n
    assert np.isfinite(c_n) and c_n > 1e3 * c0


# ---------------------------------------------------------------------------------------------
# invariances
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["puu", "orthoglide", "delta"])
def test_km_invariant_to_chain_order(kind):
    """K_m = Σ K_i does not depend on the order of the chains (exact up to the sum's rounding, 1e-13)."""
    from linkfea.assemble.stiffness import manipulator_stiffness
    m = MANIPULATORS[kind].example()
    pts = _generic_points(np.random.default_rng(4), 5, 60.0)
    cs = [chain_stiffness(chain_jacobian(c)) for c in m.chains(pts)]
    a = manipulator_stiffness(cs).K
    b = manipulator_stiffness(cs[::-1]).K
    c = manipulator_stiffness([cs[1], cs[2], cs[0]]).K
    assert np.abs(a - b).max() <= 1e-13 * np.abs(a).max()
    assert np.abs(a - c).max() <= 1e-13 * np.abs(a).max()


@pytest.mark.parametrize("kind", ["puu", "orthoglide", "delta"])
def test_km_invariant_to_rigid_redescription_of_world(kind):
    """Placing the machine in another world frame (R, p) and evaluating at the image points gives the
    same stiffness re-expressed: K_w = Ad⁻ᵀ K Ad⁻¹ with Ad = blkdiag(R, R) (both about the platform
    point).  Tolerance 1e-9 relative on the length-scaled matrices: rounding of the longer products."""
    cls = MANIPULATORS[kind]
    m0 = cls.example()
    rng = np.random.default_rng(9)
    T = _placement(rng)
    m1 = cls.example(placement=T)
    pm = _generic_points(rng, 5, 60.0)
    K0 = evaluate(m0, pm).K
    K1 = evaluate(m1, pm @ T[:3, :3].T + T[:3, 3]).K
    D = np.array([1, 1, 1, 1 / 300, 1 / 300, 1 / 300])
    for k in range(len(pm)):
        Kt = transform_stiffness(K0[k], T[:3, :3], np.zeros(3))
        a, b = D * Kt * D[:, None], D * K1[k] * D[:, None]
        assert np.abs(a - b).max() < 1e-9 * np.abs(a).max()


# ---------------------------------------------------------------------------------------------
# parallelogram models inside the Orthoglide
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["orthoglide", "delta"])
def test_eq17_equals_numeric_parallelogram_for_beam_bars(kind):
    """Eq. 17 (in the bar frame, as H3a found) equals the numeric two-chain parallelogram for a
    beam-like bar compliance (eq. 13: only the C26/C35 couplings) at several postures: K_m agrees to
    1e-9 relative (rounding; H3a's finding is exactness for this class of bars)."""
    cls = MANIPULATORS[kind]
    pts = np.vstack([Q0, Q1, Q2, _generic_points(np.random.default_rng(6), 4, 80.0)])
    a = evaluate(cls.example(parallelogram="numeric"), pts).K
    b = evaluate(cls.example(parallelogram="analytic"), pts).K
    D = np.array([1, 1, 1, 1 / 300, 1 / 300, 1 / 300])
    a, b = D * a * D[:, None], D * b * D[:, None]
    assert np.abs(a - b).max() < 1e-9 * np.abs(a).max()


def test_eq17_differs_for_coupled_bar_but_closed_form_matches():
    """For an FEA-like bar compliance with an extra coupling (axial-bending C15 and torsion-bending C46),
    eq. 17 literally is no longer exact (it ignores those terms) while the closed form equals the
    numeric model (rounding, 1e-9).  The eq-17 difference must be far above rounding (> 1e-6)."""
    bar = Orthoglide.example().leg_compliance.copy()
    bar[0, 4] = bar[4, 0] = 0.3 * np.sqrt(bar[0, 0] * bar[4, 4])
    bar[3, 5] = bar[5, 3] = 0.2 * np.sqrt(bar[3, 3] * bar[5, 5])
    pts = np.vstack([Q1, Q2, [20.0, -35.0, 50.0]])
    K = {mod: evaluate(Orthoglide.example(leg_compliance=bar, parallelogram=mod), pts).K
         for mod in ("numeric", "analytic", "closed-form")}
    D = np.array([1, 1, 1, 1 / 300, 1 / 300, 1 / 300])
    s = {k: D * v * D[:, None] for k, v in K.items()}
    ref = np.abs(s["numeric"]).max()
    assert np.abs(s["closed-form"] - s["numeric"]).max() < 1e-9 * ref
    assert np.abs(s["analytic"] - s["numeric"]).max() > 1e-6 * ref


# ---------------------------------------------------------------------------------------------
# outputs: deflection and per-chain details
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["puu", "orthoglide", "delta"])
def test_chain_wrenches_balance_the_load(kind):
    """Equilibrium: the wrenches the chains carry add up to the applied wrench (Σ K_i C_m w = w), and every
    chain's spring deflections and passive motions reproduce the platform twist (J_θ δθ + J_q δq = δt).
    Tolerance 1e-9 relative: rounding."""
    m = MANIPULATORS[kind].example()
    w = np.array([30.0, -20.0, 50.0, 1e3, -2e3, 500.0])
    pts = _generic_points(np.random.default_rng(12), 4, 60.0)
    res = evaluate(m, pts, wrench=w)
    tot = sum(c.wrench for c in res.chains)
    assert np.abs(tot - w).max() < 1e-9 * np.abs(w).max()
    assert np.allclose(res.deflection, np.einsum("pij,j->pi", res.C, w), rtol=1e-12, atol=0)
    jacs = [chain_jacobian(c) for c in m.chains(pts)]
    for j, c in zip(jacs, res.chains):
        t = np.einsum("pij,pj->pi", j.J_theta, c.dtheta) + np.einsum("pij,pj->pi", j.J_q, c.dq)
        D = np.array([1, 1, 1, 300, 300, 300])
        assert np.abs((t - res.deflection) * D).max() < 1e-9 * np.abs(res.deflection * D).max()
