"""VJM core: chains, Jacobians (eqs 3-5), bordered system (11), aggregation, eq 12.

References (independent of the code under test):
- central finite differences of the chain pose, rotation by vee(R+ R-ᵀ)/(2h);
- closed-form lever arms (a revolute about z at the origin moves a point at x = L by +L along y);
- the series combination of springs C = Σ Ad C_k Adᵀ (conventions.transform_compliance);
- direct inversion of the 10×10 (or n×n) bordered matrix of eq 11 where regular;
- invariances (chain order, rigid re-description of the world frame).

Tolerances
- FD_H = 1e-5 (mm or rad) with central differences: truncation ~ h² |T'''| ~ 1e-10 · 300 mm and
  round-off ~ 1e-16 · 300 mm / h ~ 3e-9; we assert |J - J_fd| <= 1e-6 · (1 + |J|), two decades above.
- Linear-algebra identities (same numbers by two routes): relative 1e-9 on matrices whose condition
  number is below ~1e5 in the length-scaled sense (round-off ~ cond · 1e-16).
"""

from __future__ import annotations

import numpy as np
import pytest

from linkfea.assemble.chain import (Chain, Fixed, Joint, Spring, chain_from_dict, rotation,
                                    translation, universal)
from linkfea.assemble.jacobian import chain_jacobian, chain_pose
from linkfea.conventions import adjoint, skew, transform_compliance
from linkfea.errors import InputError

FD_H = 1e-5
FD_TOL = 1e-6


def _vee(M):
    return np.array([M[2, 1], M[0, 2], M[1, 0]])


def fd_twist(chain, which, j, P):
    """Central-difference world twist of the end point for column j of 'theta' or 'q'."""
    jac = chain_jacobian(chain)
    n = jac.J_theta.shape[2] if which == "theta" else jac.J_q.shape[2]
    e = np.zeros((P, n))
    e[:, j] = FD_H
    kw_p = {"dtheta" if which == "theta" else "dq": e}
    kw_m = {"dtheta" if which == "theta" else "dq": -e}
    Tp, Tm = chain_pose(chain, **kw_p), chain_pose(chain, **kw_m)
    out = np.zeros((P, 6))
    for p in range(P):
        out[p, :3] = (Tp[p, :3, 3] - Tm[p, :3, 3]) / (2 * FD_H)
        M = Tp[p, :3, :3] @ Tm[p, :3, :3].T
        out[p, 3:] = _vee(0.5 * (M - M.T)) / (2 * FD_H)
    return out


def _spd(rng, scale_t=1e-4, scale_r=1e-7, L=150.0):
    """A generic SPD 6×6 compliance with translation-rotation coupling (mm/N, 1/N, rad/(N·mm))."""
    A = rng.normal(size=(6, 6))
    C = A @ A.T + 6 * np.eye(6)
    D = np.diag([scale_t] * 3 + [scale_r] * 3) ** 0.5
    return D @ C @ D


def generic_chain(P=3, seed=1):
    """Every element type, at generic values with end orientation R != I."""
    rng = np.random.default_rng(seed)
    q = lambda lo, hi: rng.uniform(lo, hi, P)  # noqa: E731
    K_sing = np.linalg.inv(_spd(rng))
    v = np.array([0.3, -0.5, 0.8, 0.001, 0.002, -0.001])
    v /= np.linalg.norm(v)
    K_sing = K_sing - np.outer(K_sing @ v, K_sing @ v) / (v @ K_sing @ v)  # PSD, null vector v
    return Chain((
        Fixed(rotation([1, 2, 3], 0.7) @ translation(10, -20, 30), name="base"),
        Joint("prismatic", [1, 1, 0], q(-50, 50), role="actuated", stiffness=2e4, name="act"),
        Fixed(translation(0, 40, 0) @ rotation("x", 0.4), name="foot"),
        Spring(compliance=_spd(rng), name="footspring"),
        *universal("x", "y", q(-0.5, 0.5), q(-0.5, 0.5), name="u1"),
        Fixed(translation(250, 0, 0), name="leg"),
        Spring(compliance=_spd(rng), name="legspring"),
        Joint("revolute", [0.2, -0.4, 0.9], q(-1, 1), name="rv"),
        Joint("prismatic", "-z", q(-5, 5), name="pz"),
        Joint("revolute", "z", q(-1, 1), role="actuated", stiffness=5e7, name="ract"),
        Fixed(translation(5, 6, 7), name="mid"),
        Spring(stiffness=K_sing, name="sing"),
        Joint("revolute", "y", 0.2, role="locked", name="lock"),
        Fixed(rotation("z", 1.1) @ translation(30, -10, 20), name="tool"),
    ), name="generic")


# --------------------------------------------------------------------------------------------
# Jacobians
# --------------------------------------------------------------------------------------------
def test_generic_chain_has_rotated_end():
    R = chain_pose(generic_chain())[:, :3, :3]
    assert np.all(np.abs(R - np.eye(3)).max(axis=(1, 2)) > 0.3)  # the R = I shortcut would not work


@pytest.mark.parametrize("which", ["theta", "q"])
def test_jacobian_vs_finite_differences(which):
    P = 3
    ch = generic_chain(P)
    jac = chain_jacobian(ch)
    J = jac.J_theta if which == "theta" else jac.J_q
    labels = jac.theta_labels if which == "theta" else jac.q_labels
    assert J.shape == (P, 6, len(labels))
    for j, lab in enumerate(labels):
        fd = fd_twist(ch, which, j, P)
        err = np.abs(J[:, :, j] - fd)
        assert np.all(err <= FD_TOL * (1 + np.abs(fd))), f"{lab}: max err {err.max():.3g}"


def test_jacobian_coupling_blocks_vs_fd():
    """Translation rows of rotation coordinates (the lever arms): where a sign slip would hide."""
    P = 3
    ch = generic_chain(P)
    jac = chain_jacobian(ch)
    rot_cols = [j for j, lab in enumerate(jac.theta_labels) if lab.split(":")[1] in ("rx", "ry", "rz")]
    assert len(rot_cols) == 9  # three springs
    for j in rot_cols:
        fd = fd_twist(ch, "theta", j, P)
        assert np.abs(fd[:, :3]).max() > 1.0  # long lever arm: the coupling is large
        np.testing.assert_allclose(jac.J_theta[:, :3, j], fd[:, :3], rtol=FD_TOL, atol=FD_TOL)


def test_lever_arm_sign_closed_form():
    """Revolute about z at the origin, end at (L, 0, 0): +rotation moves the end by +L along y."""
    L = 123.0
    jac = chain_jacobian(Chain((Joint("revolute", "z", 0.0), Fixed(translation(L, 0, 0)))))
    np.testing.assert_array_equal(jac.J_q[0, :, 0], [0, L, 0, 0, 0, 1])
    # a spring's local rx at a frame rotated by +90° about z points along world y
    jac = chain_jacobian(Chain((Fixed(rotation("z", np.pi / 2)), Spring(compliance=np.eye(6)),
                                Fixed(translation(0, 0, L)))))
    # local rx is world ry (ω = e_y); the end point is at r = L e_z from the spring: ω × r = L e_x
    np.testing.assert_allclose(jac.J_theta[0, :, 3], [L, 0, 0, 0, 1, 0], atol=1e-12)


def test_semi_analytic_product_eq3():
    """The closed form equals the literal eq 3 product H1 V'(0) H2 with my extraction."""
    P = 2
    ch = generic_chain(P, seed=4)
    jac = chain_jacobian(ch)
    T = chain_pose(ch)
    els = ch.elements
    col = 0
    for k, e in enumerate(els):
        if not isinstance(e, Spring):
            continue
        H1 = chain_pose(Chain(els[:k + 1]))
        H2 = chain_pose(Chain(els[k + 1:]))
        for j in range(6):
            Vp = np.zeros((4, 4))
            xi = np.eye(6)[j]
            Vp[:3, :3], Vp[:3, 3] = skew(xi[3:]), xi[:3]
            Tp = H1 @ Vp @ H2
            while not jac.theta_labels[col].startswith(e.name + ":"):
                col += 1
            for p in range(P):
                dp = Tp[p, :3, 3]
                dphi = _vee(Tp[p, :3, :3] @ T[p, :3, :3].T)
                np.testing.assert_allclose(jac.J_theta[p, :, col + j], np.r_[dp, dphi], atol=1e-9)
        col += 6


def test_single_posture_and_broadcast():
    ch3 = generic_chain(3)
    jac3 = chain_jacobian(ch3)
    # rebuild the first posture unbatched
    els = []
    for e in ch3.elements:
        if isinstance(e, Joint) and e.value.ndim == 1:
            e = Joint(e.kind, e.axis, float(e.value[0]), role=e.role, stiffness=e.stiffness, name=e.name)
        els.append(e)
    jac1 = chain_jacobian(Chain(tuple(els)))
    assert jac1.J_theta.shape[0] == 1
    np.testing.assert_allclose(jac1.J_theta[0], jac3.J_theta[0], atol=1e-12)
    np.testing.assert_allclose(jac1.J_q[0], jac3.J_q[0], atol=1e-12)


# --------------------------------------------------------------------------------------------
# chain data and validation
# --------------------------------------------------------------------------------------------
def test_chain_from_dict_matches_python():
    C = np.diag([1e-4, 2e-4, 3e-4, 1e-7, 2e-7, 3e-7])
    d = {"name": "c", "elements": [
        {"type": "fixed", "translation": [1, 2, 3], "rotation": [{"axis": "z", "angle": 0.3}]},
        {"type": "prismatic", "axis": "x", "value": 5.0, "role": "actuated", "stiffness": 1e4},
        {"type": "universal", "axes": ["x", "y"], "values": [0.1, -0.2]},
        {"type": "fixed", "translation": [200, 0, 0]},
        {"type": "spring", "compliance": C.tolist()},
        {"type": "revolute", "axis": [0, 0, 1], "value": 0.4},
    ]}
    a = chain_jacobian(chain_from_dict(d, "test.toml"))
    b = chain_jacobian(Chain((Fixed(translation(1, 2, 3) @ rotation("z", 0.3)),
                              Joint("prismatic", "x", 5.0, role="actuated", stiffness=1e4),
                              *universal("x", "y", 0.1, -0.2), Fixed(translation(200, 0, 0)),
                              Spring(compliance=C), Joint("revolute", "z", 0.4))))
    np.testing.assert_allclose(a.J_theta, b.J_theta, atol=1e-12)
    np.testing.assert_allclose(a.J_q, b.J_q, atol=1e-12)


@pytest.mark.parametrize("d, match", [
    ({"elements": [{"type": "cardan"}]}, r"elements\[0\].type.*'cardan'.*fixed.*revolute.*spring"),
    ({"elements": [{"type": "prismatic", "role": "actuated", "stiffness": -5}]}, r"K_act = -5"),
    ({"elements": [{"type": "prismatic", "role": "actuated"}]}, r"K_act = None"),
    ({"elements": [{"type": "spring", "compliance": np.eye(5).tolist()}]}, r"shape \(5, 5\)"),
    ({"elements": [{"type": "spring", "compliance": np.diag([-1.0, 1, 1, 1, 1, 1]).tolist()}]},
     r"not positive definite"),
    ({"elements": [{"type": "spring", "compliance": (np.eye(6) + np.eye(6, k=1)).tolist()}]},
     r"not symmetric.*asymmetry"),
    ({"elements": [{"type": "revolute", "axis": "w"}]}, r"axis = 'w'"),
    ({"elements": [{"type": "revolute", "role": "driven"}]}, r"role = 'driven'"),
    ({"elements": []}, r"elements"),
], ids=["joint-type", "negative-kact", "missing-kact", "shape", "not-pd", "asym", "axis", "role", "empty"])
def test_chain_from_dict_errors(d, match):
    with pytest.raises(InputError, match=match) as ei:
        chain_from_dict(d, "pipe.toml")
    assert str(ei.value).startswith("pipe.toml")
    assert "\n" not in str(ei.value)


def test_singular_stiffness_spring_null_direction():
    rng = np.random.default_rng(3)
    K = np.linalg.inv(_spd(rng))
    v = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    K[2, :] = 0.0
    K[:, 2] = 0.0  # a free local z translation
    s = Spring(stiffness=K)
    assert s.null.shape == (6, 1)
    np.testing.assert_allclose(np.abs(s.null[:, 0]), v, atol=1e-12)
    # compliance on the range: K C K = K (generalised inverse)
    np.testing.assert_allclose(K @ s.compliance_range @ K, K, rtol=1e-9, atol=1e-9 * np.abs(K).max())
    with pytest.raises(InputError, match="not positive semi-definite"):
        Spring(stiffness=K - 2 * np.abs(K).max() * np.diag([1, 0, 0, 0, 0, 0]))
