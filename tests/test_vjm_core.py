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

from linkfea.assemble.chain import Chain, Fixed, Joint, Spring, rotation, translation, universal
from linkfea.assemble.describe import chain_from_dict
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


def generic_chain(P=3, seed=1, singular_spring=True):
    """Every element type, at generic values with end orientation R != I.

    5 passive coordinates (4 joints + the free direction of the singular-stiffness spring), or 4
    with ``singular_spring=False`` (then three such chains make a regular manipulator)."""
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
        Spring(stiffness=K_sing, name="sing") if singular_spring else Spring(compliance=_spd(rng), name="sing"),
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


# --------------------------------------------------------------------------------------------
# chain stiffness (eq 11)
# --------------------------------------------------------------------------------------------
from linkfea.assemble.stiffness import (chain_response, chain_stiffness, deflection,  # noqa: E402
                                        manipulator_stiffness, manipulator_stiffness_eq12,
                                        spring_compliance_at_end)
from linkfea.conventions import principal_compliances  # noqa: E402
from linkfea.conventions import transform_stiffness  # noqa: E402
from linkfea.errors import SingularityWarning  # noqa: E402

LINALG_RTOL = 1e-9


def _bordered_K(jac, p):
    S = spring_compliance_at_end(jac)[p]
    Jq = jac.J_q[p]
    m = Jq.shape[1]
    A = np.block([[S, Jq], [Jq.T, np.zeros((m, m))]])
    return np.linalg.inv(A)[:6, :6], np.linalg.cond(A)


def _rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


def test_chain_stiffness_equals_direct_bordered_inversion():
    ch = generic_chain(3)
    jac = chain_jacobian(ch)
    cs = chain_stiffness(jac)
    assert jac.J_q.shape[2] == 5 and np.all(cs.rank_q == 5)
    for p in range(3):
        Kd, cond = _bordered_K(jac, p)
        # the 11×11 bordered matrix mixes 1e-4 mm/N with lever arms ~ 300 mm: its condition number
        # is ~3e7 here, and the direct inverse carries a forward error up to cond · eps
        assert _rel(cs.K[p], Kd) < max(1e-12, cond * np.finfo(float).eps)


def test_chain_stiffness_annihilates_passive_motions():
    jac = chain_jacobian(generic_chain(3))
    cs = chain_stiffness(jac)
    KJ = cs.K @ jac.J_q                       # wrench from a passive motion: zero (f ⊥ range J_q)
    scale = np.abs(cs.K).max() * np.abs(jac.J_q).max()
    assert np.abs(KJ).max() < 1e-10 * scale
    lam = np.linalg.eigvalsh(cs.K)
    assert np.all(lam[:, :5] / lam[:, -1:] < 1e-12)   # rank 6 - 5 = 1 ...
    assert np.all(lam[:, -1] > 0)


def test_springs_only_chain_is_series_combination():
    """No passive joints: C = Σ Ad_k C_k Ad_kᵀ with Ad_k from each spring frame to the end point."""
    rng = np.random.default_rng(7)
    Cs = [_spd(rng) for _ in range(3)]
    G = [rotation([1, 0, 1], 0.5) @ translation(100, 0, 20), rotation("y", -0.8) @ translation(0, 80, 0),
         rotation([0, 1, 1], 1.2) @ translation(30, -40, 150)]
    tool = rotation("x", 0.3) @ translation(10, 20, 30)
    ch = Chain((Fixed(G[0]), Spring(compliance=Cs[0]), Fixed(G[1]), Spring(compliance=Cs[1]),
                Fixed(G[2]), Spring(compliance=Cs[2]), Fixed(tool)))
    cs = chain_stiffness(chain_jacobian(ch))
    T, ref = np.eye(4), np.zeros((6, 6))
    frames = []
    for g in G:
        T = T @ g
        frames.append(T.copy())
    p_end = (T @ tool)[:3, 3]
    for F, C in zip(frames, Cs):
        ref += transform_compliance(C, F[:3, :3], F[:3, 3] - p_end)
    assert _rel(np.linalg.inv(cs.K[0]), ref) < LINALG_RTOL


def test_serial_singularity_unique_stiffness():
    """A spherical wrist z-y-z at its singularity (middle angle 0): axes 1 and 3 coincide.

    J_q loses rank (3 columns, rank 2) and the bordered matrix is singular; the rank-aware
    stiffness must equal that of the same chain without the redundant third joint.
    """
    rng = np.random.default_rng(11)
    C = _spd(rng)
    head = (Fixed(translation(0, 0, 200)), Spring(compliance=C), Fixed(translation(50, 0, 0)))
    tail = (Fixed(rotation("x", 0.4) @ translation(0, 0, 60)),)
    sing = Chain(head + (Joint("revolute", "z", 0.3), Joint("revolute", "y", 0.0),
                         Joint("revolute", "z", -0.7)) + tail)
    reduced = Chain(head + (Joint("revolute", "z", 0.3), Joint("revolute", "y", 0.0),
                            Fixed(rotation("z", -0.7))) + tail)
    js, jr = chain_jacobian(sing), chain_jacobian(reduced)
    cs, cr = chain_stiffness(js), chain_stiffness(jr)
    assert cs.rank_q[0] == 2 and cr.rank_q[0] == 2
    S = spring_compliance_at_end(js)[0]
    A = np.block([[S, js.J_q[0]], [js.J_q[0].T, np.zeros((3, 3))]])
    assert np.linalg.matrix_rank(A) < 9                  # eq 11 cannot be inverted directly
    assert np.all(np.isfinite(cs.K))
    assert _rel(cs.K[0], cr.K[0]) < LINALG_RTOL


# --------------------------------------------------------------------------------------------
# manipulator
# --------------------------------------------------------------------------------------------
def _closed_chains(P=2, seeds=(1, 2, 3), target=None):
    """Three generic chains extended by a (batched) fixed transform to a common end pose."""
    target = np.eye(4) if target is None else target
    out = []
    for s in seeds:
        ch = generic_chain(P, seed=s, singular_spring=False)
        T = chain_pose(ch)
        out.append(Chain(ch.elements + (Fixed(np.linalg.inv(T) @ target),), name=f"c{s}"))
    return out


def _km(chains, **kw):
    return manipulator_stiffness([chain_stiffness(chain_jacobian(c)) for c in chains], **kw)


def test_manipulator_spd_and_order_invariant():
    chains = _closed_chains(P=2)
    m1 = _km(chains)
    m2 = _km(chains[::-1])
    np.testing.assert_allclose(m2.K, m1.K, rtol=0, atol=1e-12 * np.abs(m1.K).max())
    assert np.all(m1.rank == 6) and not np.any(m1.singular)
    np.testing.assert_allclose(m1.K, np.swapaxes(m1.K, 1, 2), atol=0)
    assert np.all(np.linalg.eigvalsh(m1.K) > 0)
    np.testing.assert_allclose(m1.C @ m1.K, np.broadcast_to(np.eye(6), (2, 6, 6)), atol=1e-9)


def test_manipulator_world_redescription_invariance():
    target = rotation([1, 1, 1], 0.3) @ translation(5, -3, 8)
    chains = _closed_chains(P=2, target=target)
    G = rotation([2, -1, 0.5], 0.9) @ translation(100, -50, 30)
    moved = [Chain((Fixed(G),) + c.elements, name=c.name) for c in chains]
    m0, m1 = _km(chains), _km(moved)
    ref = np.stack([transform_stiffness(K, G[:3, :3], np.zeros(3)) for K in m0.K])
    assert _rel(m1.K, ref) < LINALG_RTOL
    np.testing.assert_allclose(m1.point, (G[:3, :3] @ m0.point.T).T + G[:3, 3], atol=1e-9)


def test_chains_must_share_the_platform_point():
    chains = _closed_chains(P=1)
    bad = Chain(chains[2].elements + (Fixed(translation(1, 0, 0)),), name="bad")
    with pytest.raises(Exception, match="end at different points"):
        _km(chains[:2] + [bad])


def _star(k_soft=None):
    """Three chains ending in a passive revolute about world z through the platform point (origin):
    the platform rotation about z is unresisted (rank 5), or resisted by a soft spring only."""
    rng = np.random.default_rng(5)
    chains = []
    for i, ax in enumerate("xyz"):
        base = rotation("z", 2 * np.pi * i / 3) @ translation(-300, 0, 0)
        if k_soft is None:
            end = (Joint("revolute", "z", 0.0, name=f"rz{i}"),)
        else:
            C = np.diag([1e-12] * 5 + [1.0 / k_soft])
            end = (Spring(compliance=C, name=f"soft{i}"),)
        chains.append(Chain((Fixed(base), Joint("prismatic", "x", 0.0, role="actuated", stiffness=1e4),
                             Spring(compliance=_spd(rng), name=f"leg{i}"), Fixed(translation(300, 0, 0)))
                            + end, name=f"s{i}"))
    return chains


def test_parallel_singularity_rank5_with_warning():
    with pytest.warns(SingularityWarning, match="rank 5"):
        m = _km(_star())
    assert m.rank[0] == 5 and m.singular[0]
    np.testing.assert_allclose(np.abs(m.soft_direction[0]), [0, 0, 0, 0, 0, 1], atol=1e-9)
    assert np.all(np.isfinite(m.C))
    assert np.abs(m.C @ np.array([0, 0, 0, 0, 0, 1.0])).max() < 1e-12 * np.abs(m.C).max()


def test_near_singular_large_finite_compliance_with_warning():
    k_soft = 1.0    # N·mm/rad, each of three chains: C_rz = 1 / (3 k_soft) in parallel
    with pytest.warns(SingularityWarning, match="ill-conditioned"):
        m = _km(_star(k_soft))
    assert m.rank[0] == 6 and np.isfinite(m.cond[0]) and m.cond[0] > 1e6
    # the legs' own rz compliance (~1e-8 rad/(N·mm)) adds in series: relative 1e-7 of 1/(3 k_soft)
    np.testing.assert_allclose(m.C[0, 5, 5], 1.0 / (3 * k_soft), rtol=1e-6)


def test_response_equilibrium_and_compatibility():
    chains = _closed_chains(P=2)
    jacs = [chain_jacobian(c) for c in chains]
    css = [chain_stiffness(j) for j in jacs]
    m = manipulator_stiffness(css)
    w = np.array([10.0, -20.0, 5.0, 300.0, -100.0, 50.0])
    t = deflection(m.C, w)
    total = np.zeros((2, 6))
    for j, cs in zip(jacs, css):
        r = chain_response(j, cs, t)
        total += r.wrench
        assert np.all(r.residual < 1e-9 * (1 + np.abs(t).max()))      # J_θ δθ + J_q δq = δt
        # δθ = K_θ⁻¹ J_θᵀ f: each spring's generalised force is the transported wrench
        np.testing.assert_allclose(np.einsum("pij,pj->pi", j.J_theta, r.dtheta)
                                   + np.einsum("pij,pj->pi", j.J_q, r.dq), t, atol=1e-9)
    np.testing.assert_allclose(total, np.broadcast_to(w, (2, 6)), rtol=1e-8, atol=1e-8 * np.abs(w).max())


def test_principal_compliances_rotation_invariant():
    m = _km(_closed_chains(P=1))
    pc = principal_compliances(m.C)
    R = rotation([0.2, 1, -0.4], 1.3)[:3, :3]
    Rb = np.kron(np.eye(2), R)
    pr = principal_compliances(Rb @ m.C[0] @ Rb.T)
    assert pc.translational.shape == (1, 3) and pr.translational.shape == (3,)   # batched over leading axes
    np.testing.assert_allclose(pr.translational, pc.translational[0], rtol=1e-10)
    np.testing.assert_allclose(pr.rotational, pc.rotational[0], rtol=1e-10)
    v = pc.translational_directions[0][:, 0]
    np.testing.assert_allclose(m.C[0, :3, :3] @ v, pc.translational[0, 0] * v, rtol=1e-9, atol=1e-18)


# --------------------------------------------------------------------------------------------
# eq 12
# --------------------------------------------------------------------------------------------
def _puu_like(P=2):
    """Three chains with 4 passive joints each (two U-joints): 18×18 in eq 12."""
    rng = np.random.default_rng(21)
    out = []
    for i in range(3):
        q = lambda: rng.uniform(-0.4, 0.4, P)  # noqa: E731
        base = rotation([1, 1, 1], 2 * np.pi * i / 3) @ translation(-250, 30, 0)
        ch = Chain((Fixed(base), Joint("prismatic", "x", rng.uniform(-20, 20, P), role="actuated", stiffness=1e4),
                    Fixed(translation(0, 40, 0)), Spring(compliance=_spd(rng)), *universal("y", "z", q(), q()),
                    Fixed(translation(200, 0, 0)), Spring(compliance=_spd(rng)), *universal("z", "y", q(), q())))
        T = chain_pose(ch)
        out.append(Chain(ch.elements + (Fixed(np.linalg.inv(T)),), name=f"leg{i}"))
    return out


def test_eq12_equals_eq11_when_square():
    chains = _puu_like()
    jacs = [chain_jacobian(c) for c in chains]
    K11 = manipulator_stiffness([chain_stiffness(j) for j in jacs]).K
    K12 = manipulator_stiffness_eq12(jacs)
    assert _rel(K12, K11) < 1e-10   # two routes; scaled cond(K_m) ~ 1e2-1e3: round-off ~ 1e-13


def test_eq12_refuses_overconstrained():
    chains = [Chain(tuple(e for e in c.elements if not (isinstance(e, Joint) and e.name == "rv")))
              for c in _closed_chains(P=1)]        # 3 passive coordinates each: 18 × 15
    with pytest.raises(InputError, match=r"18×15.*overconstrained"):
        manipulator_stiffness_eq12([chain_jacobian(c) for c in chains])


# --------------------------------------------------------------------------------------------
# batching: blocks of postures and the two rank-aware routes give the same numbers
# --------------------------------------------------------------------------------------------
def test_chunked_evaluation_equals_single_block():
    chains = _puu_like(P=7)
    for ch in chains:
        a, b = chain_jacobian(ch, chunk=3), chain_jacobian(ch)
        np.testing.assert_array_equal(a.J_theta, b.J_theta)
        np.testing.assert_array_equal(a.J_q, b.J_q)
        ka, kb = chain_stiffness(a, chunk=2), chain_stiffness(b)
        np.testing.assert_allclose(ka.K, kb.K, rtol=0, atol=1e-12 * np.abs(kb.K).max())


@pytest.mark.parametrize("case", ["generic", "wrist-singular", "puu"])
def test_projector_route_equals_svd_route(case):
    if case == "generic":
        jac = chain_jacobian(generic_chain(3))
    elif case == "puu":
        jac = chain_jacobian(_puu_like(P=4)[1])
    else:
        rng = np.random.default_rng(11)
        jac = chain_jacobian(Chain((Fixed(translation(0, 0, 200)), Spring(compliance=_spd(rng)),
                                    Fixed(translation(50, 0, 0)), Joint("revolute", "z", 0.3),
                                    Joint("revolute", "y", 0.0), Joint("revolute", "z", -0.7))))
    a, b = chain_stiffness(jac, method="projector"), chain_stiffness(jac, method="svd")
    np.testing.assert_array_equal(a.rank_q, b.rank_q)
    assert _rel(a.K, b.K) < LINALG_RTOL


def test_slightly_asymmetric_compliance_warns_and_is_symmetrised():
    from linkfea.errors import FitQualityWarning
    C = np.diag([1e-4, 2e-4, 3e-4, 1e-7, 2e-7, 3e-7])
    C[1, 5] = 1e-6
    C[5, 1] = 1e-6 * (1 + 1e-4)         # normalised asymmetry 1e-10/sqrt(6e-11) ~ 1.3e-5
    with pytest.warns(FitQualityWarning, match="asymmetry"):
        s = Spring(compliance=C)
    np.testing.assert_array_equal(s.compliance, s.compliance.T)


def test_batched_stiffness_with_posture_dependent_rank():
    """Posture 0 has a free direction, posture 1 none: J_q gets a column that is zero at
    posture 1, and posture 1's chain stiffness equals the compliance-spring chain."""
    rng = np.random.default_rng(8)
    C = _spd(rng)
    K1 = np.linalg.inv(C)
    K0 = K1.copy()
    K0[2, :] = K0[:, 2] = 0.0
    head = (Fixed(rotation("x", 0.3) @ translation(0, 0, 120)),)
    tail = (Joint("revolute", "y", 0.2), Fixed(translation(80, 10, 0)))
    jac = chain_jacobian(Chain(head + (Spring(stiffness=np.stack([K0, K1])),) + tail))
    assert jac.J_q.shape == (2, 6, 2)
    assert jac.q_labels[0].endswith(":free0")             # chain order: the spring comes first
    assert np.abs(jac.J_q[1, :, 0]).max() == 0.0 and np.abs(jac.J_q[0, :, 0]).max() > 0.1
    cs = chain_stiffness(jac)
    np.testing.assert_array_equal(cs.rank_q, [2, 1])
    ref = chain_stiffness(chain_jacobian(Chain(head + (Spring(compliance=C),) + tail)))
    assert _rel(cs.K[1], ref.K[0]) < LINALG_RTOL


def test_chain_from_dict_parallelogram_element():
    from linkfea.assemble.parallelogram import parallelogram_elements
    C = np.diag([1e-4, 2e-3, 3e-3, 1e-6, 2e-7, 3e-7])
    C[1, 5] = C[5, 1] = 1e-6
    d = {"elements": [{"type": "prismatic", "axis": "x", "role": "actuated", "stiffness": 1e4},
                      {"type": "parallelogram", "bar_compliance": C.tolist(), "length": 300, "width": 80,
                       "q": 0.3, "model": "numeric"}]}
    a = chain_stiffness(chain_jacobian(chain_from_dict(d)))
    b = chain_stiffness(chain_jacobian(Chain((Joint("prismatic", "x", role="actuated", stiffness=1e4),)
                                             + parallelogram_elements(C, 300.0, 80.0, 0.3, model="numeric"))))
    np.testing.assert_array_equal(a.K, b.K)
    with pytest.raises(InputError, match=r"elements\[0\].*needs \['width'\]"):
        chain_from_dict({"elements": [{"type": "parallelogram", "bar_compliance": C.tolist(), "length": 3}]})


def test_manipulator_response_sums_to_the_wrench():
    from linkfea.assemble.stiffness import manipulator_response
    chains = _puu_like(P=2)
    jacs = [chain_jacobian(c) for c in chains]
    css = [chain_stiffness(j) for j in jacs]
    m = manipulator_stiffness(css)
    w = np.array([0.0, 5.0, -3.0, 100.0, 0.0, -40.0])
    rs = manipulator_response(jacs, css, m, w)
    np.testing.assert_allclose(sum(r.wrench for r in rs), np.broadcast_to(w, (2, 6)), atol=1e-8 * 100)


def test_library_fd_checker_agrees():
    """linkfea.assemble.jacobian.finite_difference_jacobian (offered to the manipulator tests)
    against the analytic Jacobians, same tolerance as above."""
    from linkfea.assemble.jacobian import finite_difference_jacobian
    ch = generic_chain(4, seed=9)
    jac = chain_jacobian(ch)
    Jt, Jq = finite_difference_jacobian(ch)
    for J, F in ((jac.J_theta, Jt), (jac.J_q, Jq)):
        assert np.all(np.abs(J - F) <= FD_TOL * (1 + np.abs(F)))


def test_spring_matrix_is_in_the_local_frame():
    """Spring(C) at frame G equals, seen from the base, Spring(Ad_G C Ad_Gᵀ) at the base
    (conventions.transform_compliance): the local-frame convention of chain.py."""
    rng = np.random.default_rng(13)
    C = _spd(rng)
    G = rotation([0.3, -1, 0.2], 0.8) @ translation(40, -25, 60)
    tail = (Joint("revolute", "x", 0.4), Fixed(translation(100, 20, -30)))
    a = chain_stiffness(chain_jacobian(Chain((Fixed(G), Spring(compliance=C), Fixed(np.linalg.inv(G))) + tail)))
    b = chain_stiffness(chain_jacobian(Chain((Spring(compliance=transform_compliance(C, G[:3, :3], G[:3, 3])),)
                                             + tail)))
    assert _rel(a.K, b.K) < LINALG_RTOL
