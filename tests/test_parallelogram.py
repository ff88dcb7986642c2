"""Parallelogram leg: eq 17 (analytic) vs the two-chain model of eqs 15-16, and the frame of eq 17.

References
- the numeric two-chain model (rank-aware eq 11 on each bar, sum) — independent of eq 17's algebra;
- a hand derivation at q = 0 for a beam bar (two bars axially in parallel: K_xx = 2 EA/L; the
  axial couple resists rotation about y: K_ry = 2 (EA/L) (d/2)²);
- the rigid parallelogram's motion p(q) = L (cos q, 0, -sin q): the null direction is dp/dq.

Tolerances: all comparisons are identities between two exact linear-algebra routes: relative 1e-9
of the largest entry of each 3×3 block (round-off ~ cond · eps with scaled cond ~ 1e4-1e6).
"""

from __future__ import annotations

import numpy as np
import pytest

from linkfea.assemble.chain import Chain
from linkfea.assemble.jacobian import chain_jacobian, chain_pose
from linkfea.assemble.parallelogram import (analytic_stiffness, numeric_stiffness,
                                            parallelogram_chains, parallelogram_elements,
                                            parallelogram_stiffness)
from linkfea.assemble.stiffness import chain_stiffness
from linkfea.errors import InputError

L, D = 310.0, 80.0
QS = np.array([-0.7, -0.2, 0.0, 0.35, 1.0])
RTOL = 1e-9


def beam_compliance(L=L, E=2.1e5, G=8.1e4, b=20.0, h=10.0):
    """Eq 13 of the paper for a rectangular bar (b along y, h along z), link frame."""
    A, Iy, Iz = b * h, b * h ** 3 / 12, h * b ** 3 / 12
    J = b * h ** 3 * (1 / 3 - 0.21 * h / b * (1 - h ** 4 / (12 * b ** 4)))
    C = np.diag([L / (E * A), L ** 3 / (3 * E * Iz), L ** 3 / (3 * E * Iy), L / (G * J), L / (E * Iy), L / (E * Iz)])
    C[1, 5] = C[5, 1] = L ** 2 / (2 * E * Iz)
    C[2, 4] = C[4, 2] = -L ** 2 / (2 * E * Iy)
    return C


def coupled_compliance(seed=3):
    """A generic SPD compliance with every coupling (as from an FEA fit)."""
    rng = np.random.default_rng(seed)
    C0 = beam_compliance()
    s = np.sqrt(np.diag(C0))
    A = rng.normal(size=(6, 6)) * 0.25
    Corr = np.eye(6) + A @ A.T
    Corr = Corr / np.sqrt(np.outer(np.diag(Corr), np.diag(Corr)))
    return Corr * np.outer(s, s) + C0 * 0.5


def _blockrel(A, B):
    """Max relative difference per 3×3 block (blocks have different units)."""
    out = 0.0
    for i in (slice(0, 3), slice(3, 6)):
        for j in (slice(0, 3), slice(3, 6)):
            ref = np.abs(B[..., i, j]).max()
            if ref > 0:
                out = max(out, np.abs(A[..., i, j] - B[..., i, j]).max() / ref)
    return out


def test_eq17_equals_numeric_in_bar_frame_for_beam_bars():
    C = beam_compliance()
    Kn = parallelogram_stiffness(C, L, D, QS, model="numeric", frame="bar")
    Ka = parallelogram_stiffness(C, L, D, QS, model="analytic", frame="bar")
    assert _blockrel(Ka, Kn) < RTOL


def test_eq17_does_not_hold_in_base_frame():
    """Eq 14 puts V_s after R_y(-q2), i.e. in the base frame: there eq 17 is wrong for q != 0."""
    C = beam_compliance()
    Kn_base = numeric_stiffness(C, L, D, QS)
    Ka = analytic_stiffness(C, L, D, QS)                     # eq 17 read as a base-frame matrix
    for p, q in enumerate(QS):
        err = _blockrel(Ka[p], Kn_base[p])
        if q == 0.0:
            assert err < RTOL                                 # the frames coincide at q = 0
        else:
            assert err > 1e-2                                 # O(sin q) difference, far above round-off


def test_closed_form_equals_numeric_for_any_bar():
    C = coupled_compliance()
    Kn = parallelogram_stiffness(C, L, D, QS, model="numeric")
    Kc = parallelogram_stiffness(C, L, D, QS, model="closed-form")
    assert _blockrel(Kc, Kn) < RTOL


def test_eq17_misses_couplings_for_a_coupled_bar():
    """With a fully coupled bar compliance eq 17 (entries of inv(C)) is not exact: the entries
    should be those of inv(C[kept]) and extra couplings appear. Its error is O(coupling)."""
    C = coupled_compliance()
    Kn = parallelogram_stiffness(C, L, D, QS, model="numeric")
    Ka = parallelogram_stiffness(C, L, D, QS, model="analytic")
    assert _blockrel(Ka, Kn) > 1e-2
    # zeroing the couplings between kept (ux, uy, rx, rz) and released (uz, ry) components and
    # inside the kept set except C26 restores exactness
    Cb = np.diag(np.diag(C))
    Cb[1, 5] = Cb[5, 1] = C[1, 5]
    Cb[2, 4] = Cb[4, 2] = C[2, 4]
    assert _blockrel(parallelogram_stiffness(Cb, L, D, QS, model="analytic"),
                     parallelogram_stiffness(Cb, L, D, QS, model="numeric")) < RTOL


def test_hand_derivation_at_q0():
    C = beam_compliance()
    K = parallelogram_stiffness(C, L, D, 0.0)[0]
    ka = 1.0 / C[0, 0]                                        # EA/L of one bar
    np.testing.assert_allclose(K[0, 0], 2 * ka, rtol=1e-12)
    np.testing.assert_allclose(K[4, 4], 2 * ka * (D / 2) ** 2, rtol=1e-9)
    assert abs(K[2, 2]) < 1e-9 * K[0, 0]                      # the circular translation is free


def test_rank5_null_is_the_circular_translation():
    C = coupled_compliance()
    for q in QS:
        Kb = parallelogram_stiffness(C, L, D, q, model="numeric", frame="base")[0]
        dp = L * np.array([-np.sin(q), 0.0, -np.cos(q)])      # d/dq of L (cos q, 0, -sin q)
        t = np.r_[dp / np.linalg.norm(dp), 0, 0, 0]
        Dsc = np.diag([1, 1, 1, 1 / L, 1 / L, 1 / L])          # scale rotations to mm for the rank
        lam = np.linalg.eigvalsh(Dsc @ Kb @ Dsc)
        assert lam[0] < 1e-12 * lam[-1] and lam[1] > 1e-8 * lam[-1]
        assert np.abs(Kb @ t).max() < 1e-10 * np.abs(Kb).max()


def test_elements_in_a_chain_reproduce_two_chain_model():
    """A chain of parallelogram_elements has the two-chain stiffness in the base frame, and its
    J_q column (the spring's free direction) is the circular translation."""
    C = coupled_compliance()
    for model in ("numeric", "closed-form"):
        cs = chain_stiffness(chain_jacobian(Chain(parallelogram_elements(C, L, D, QS, model=model))))
        Kn = numeric_stiffness(C, L, D, QS)
        assert _blockrel(cs.K, Kn) < 1e-8   # one more rank-aware step: cond ~1e6 → ~1e-10
    jac = chain_jacobian(Chain(parallelogram_elements(beam_compliance(), L, D, QS)))
    assert jac.q_labels == ("plg:free0",)
    v = jac.J_q[:, :, 0]
    ref = np.stack([np.sin(QS), 0 * QS, np.cos(QS)], 1)
    np.testing.assert_allclose(np.abs(np.einsum("pi,pi->p", v[:, :3], ref)), 1.0, atol=1e-9)
    np.testing.assert_allclose(v[:, 3:], 0, atol=1e-12)


def test_two_chain_ends_coincide():
    up, dn = parallelogram_chains(beam_compliance(), L, D, QS)
    Tu, Td = chain_pose(up), chain_pose(dn)
    np.testing.assert_allclose(Tu, Td, atol=1e-10)
    np.testing.assert_allclose(Tu[:, :3, 3], np.stack([L * np.cos(QS), 0 * QS, -L * np.sin(QS)], 1),
                               atol=1e-10)
    np.testing.assert_allclose(Tu[:, :3, :3], np.broadcast_to(np.eye(3), (QS.size, 3, 3)), atol=1e-12)


@pytest.mark.parametrize("kw, match", [
    ({"model": "exact"}, "model = 'exact'"), ({"frame": "world"}, "frame = 'world'")])
def test_bad_options(kw, match):
    with pytest.raises(InputError, match=match):
        parallelogram_stiffness(beam_compliance(), L, D, 0.1, **kw)


def test_bad_geometry():
    with pytest.raises(InputError, match="width = -1"):
        parallelogram_stiffness(beam_compliance(), L, -1.0, 0.1)
    with pytest.raises(InputError, match="shape"):
        parallelogram_stiffness(np.eye(5), L, D, 0.1)


def test_batched_parallelogram_chain_jacobian_vs_fd():
    """A leg with the batched analytic K_Plg (singular stiffness, null (P,6,1)): J_q and J_θ vs
    central differences of chain_pose (tolerances as in test_vjm_core: h = 1e-5, 1e-6)."""
    from linkfea.assemble.chain import Fixed, Joint, Spring, rotation, translation

    ch = Chain((Fixed(rotation([1, 2, 0.5], 0.4)), Joint("prismatic", "x", 10 + QS, role="actuated", stiffness=1e4),
                Spring(compliance=beam_compliance(100.0)), Joint("revolute", "z", 0.3 * QS),
                *parallelogram_elements(beam_compliance(), L, D, QS), Joint("revolute", "z", -0.3 * QS),
                Fixed(translation(20, 30, -10))))
    jac = chain_jacobian(ch)
    h = 1e-5
    for which, J in (("dq", jac.J_q), ("dtheta", jac.J_theta)):
        for j in range(J.shape[2]):
            e = np.zeros((QS.size, J.shape[2]))
            e[:, j] = h
            Tp, Tm = chain_pose(ch, **{which: e}), chain_pose(ch, **{which: -e})
            dp = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
            M = Tp[:, :3, :3] @ np.swapaxes(Tm[:, :3, :3], 1, 2)
            A = 0.5 * (M - np.swapaxes(M, 1, 2))
            dphi = np.stack([A[:, 2, 1], A[:, 0, 2], A[:, 1, 0]], 1) / (2 * h)
            fd = np.concatenate([dp, dphi], 1)
            assert np.all(np.abs(J[:, :, j] - fd) <= 1e-6 * (1 + np.abs(fd))), (which, j)
