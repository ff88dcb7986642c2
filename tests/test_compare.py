"""Tests of linkfea.compare against independent references.

References used: exact algebra (a model that is a scalar multiple of the reference has
every error equal to that scalar minus one), invariance under frame and unit changes (a
congruence of both matrices), brute-force sampling of load directions for the headline
figure, and a hand-written cantilever (Euler-Bernoulli vs Timoshenko differ only in the
shear terms L/(k G A) of the transverse translations).
"""

from __future__ import annotations

import numpy as np
import pytest

from linkfea.compare import (
    against_reference,
    compare_link,
    rotational_ratio,
)
from linkfea.conventions import principal_compliances, rotation_matrix, transform_compliance
from linkfea.errors import InputError

# Round-off tolerance: the matrices have entries spanning ~1e-8..1e-2 but compare_link
# equilibrates them by sqrt(diag); eigen-solves of 6x6 SPD pairs with condition < 1e8 lose
# at most ~1e-8 relative.
RTOL = 1e-8


def random_spd(rng, cond=1e3):
    """A random SPD 6x6 with mixed-unit-like scaling (diag spanning 1e-7..1e-3)."""
    Q, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    ev = np.logspace(0, np.log10(cond), 6)
    A = Q @ np.diag(ev) @ Q.T
    D = np.diag([1e-2, 1e-2, 1e-2, 1e-4, 1e-4, 1e-4])
    return D @ A @ D


def cantilever(L, E, G, A, Iy, Iz, J, k=None):
    """Tip compliance of a cantilever along x, clamped at x=-L, tip at origin (eq. 13).

    Hand derivation: a tip force Fy gives uy = L^3/(3EIz) (+ L/(kGA) Timoshenko) and
    rz = L^2/(2EIz); a tip moment Mz gives uy = L^2/(2EIz), rz = L/(EIz); about y the
    signs of the couplings flip (a moment My bends the tip towards -z).
    """
    C = np.zeros((6, 6))
    C[0, 0] = L / (E * A)
    C[1, 1] = L**3 / (3 * E * Iz) + (L / (k * G * A) if k else 0.0)
    C[2, 2] = L**3 / (3 * E * Iy) + (L / (k * G * A) if k else 0.0)
    C[3, 3] = L / (G * J)
    C[4, 4] = L / (E * Iy)
    C[5, 5] = L / (E * Iz)
    C[1, 5] = C[5, 1] = L**2 / (2 * E * Iz)
    C[2, 4] = C[4, 2] = -(L**2) / (2 * E * Iy)
    return C


def test_scalar_multiple_gives_that_error_everywhere():
    # exact algebra: C_m = 1.3 C_f -> every relative error, principal error and the
    # headline equal 0.3 (round-off only)
    rng = np.random.default_rng(1)
    Cf = random_spd(rng)
    c = compare_link(1.3 * Cf, Cf)
    assert c.headline == pytest.approx(0.3, rel=RTOL)
    assert np.allclose(c.generalised, 1.3, rtol=RTOL)
    assert np.allclose(np.nan_to_num(c.relative, nan=0.3), 0.3, rtol=RTOL)
    for v in c.principal_error.values():
        assert np.allclose(v, 0.3, rtol=RTOL)


def test_identical_matrices_have_zero_error():
    rng = np.random.default_rng(2)
    Cf = random_spd(rng)
    c = compare_link(Cf, Cf)
    assert c.headline < 1e-10  # round-off of a 6x6 generalised eigen-solve
    assert np.nanmax(np.abs(c.relative)) < 1e-12  # exact subtraction


def test_headline_invariant_under_frame_and_unit_change():
    # a change of frame/reference point is C -> Ad C Ad^T, a change of units (e.g. mm -> m)
    # is C -> D C D: both are congruences of the pair, the generalised eigenvalues cannot change
    rng = np.random.default_rng(3)
    Cf = random_spd(rng)
    Cm = Cf + 0.2 * random_spd(rng)
    h0 = compare_link(Cm, Cf).headline
    R = rotation_matrix([1, 2, 3], 0.7)
    p = np.array([120.0, -40.0, 15.0])
    h1 = compare_link(transform_compliance(Cm, R, p), transform_compliance(Cf, R, p)).headline
    assert h1 == pytest.approx(h0, rel=1e-7)  # frame change with |p| ~ 100 mm amplifies round-off
    # unit change mm -> m: t' = diag(1e-3 x3, 1 x3) t, w = diag(1 x3, 1e3 x3) w', so
    # C' = 1e-3 * S C S with S = diag(1e-3 x3, 1 x3); a common scalar does not change the ratios
    S = np.diag([1e-3, 1e-3, 1e-3, 1.0, 1.0, 1.0])
    h3 = compare_link(S @ Cm @ S, S @ Cf @ S).headline
    assert h3 == pytest.approx(h0, rel=RTOL)


def test_headline_bounds_diagonal_and_principal_errors_and_sampling():
    # Courant-Fischer: every Rayleigh quotient, every diagonal entry and every principal
    # compliance of a 3x3 block has a relative error inside [lambda_min-1, lambda_max-1]
    rng = np.random.default_rng(4)
    for _ in range(20):
        Cf = random_spd(rng)
        Cm = Cf + 0.5 * (random_spd(rng) - random_spd(rng) * 0.5)
        if np.any(np.linalg.eigvalsh(Cm) <= 0):
            continue
        c = compare_link(Cm, Cf)
        lo, hi = c.generalised[0] - 1, c.generalised[-1] - 1
        tol = 1e-9
        assert np.all(np.diag(c.relative) >= lo - tol) and np.all(np.diag(c.relative) <= hi + tol)
        for v in c.principal_error.values():
            assert np.all(v >= lo - tol) and np.all(v <= hi + tol)
        # brute force: random loads never exceed the headline
        W = rng.standard_normal((5000, 6)) / np.sqrt(np.diag(Cf))
        q = np.abs(np.einsum("ni,ij,nj->n", W, Cm - Cf, W) / np.einsum("ni,ij,nj->n", W, Cf, W))
        assert q.max() <= c.headline * (1 + 1e-9)
        # and the reported worst load achieves it
        w = c.worst_load / np.sqrt(np.diag(Cf))
        qw = abs(w @ (Cm - Cf) @ w) / (w @ Cf @ w)
        assert qw == pytest.approx(c.headline, rel=1e-8)


def test_cantilever_euler_vs_timoshenko_is_local():
    # Euler vs Timoshenko: only C[uy,uy] and C[uz,uz] differ, by L/(kGA): the element map must
    # be exactly zero elsewhere and the structural zeros must be NaN in `relative`
    L, E, nu = 300.0, 70e3, 0.33
    G = E / (2 * (1 + nu))
    b, h = 20.0, 10.0
    A, Iz, Iy = b * h, h * b**3 / 12, b * h**3 / 12
    J = 0.229 * b * h**3  # any positive value: torsion is identical in both models
    k = 10 * (1 + nu) / (12 + 11 * nu)
    Ct = cantilever(L, E, G, A, Iy, Iz, J, k)
    Ce = cantilever(L, E, G, A, Iy, Iz, J)
    c = compare_link(Ce, Ct, link="bar", model_name="beam_euler")
    expect_y = -(L / (k * G * A)) / Ct[1, 1]
    expect_z = -(L / (k * G * A)) / Ct[2, 2]
    assert c.relative[1, 1] == pytest.approx(expect_y, rel=1e-12)
    assert c.relative[2, 2] == pytest.approx(expect_z, rel=1e-12)
    mask = np.ones((6, 6), bool)
    mask[1, 1] = mask[2, 2] = False
    assert np.all(np.nan_to_num(c.relative[mask]) == 0.0)
    assert np.isnan(c.relative[0, 1]) and np.isnan(c.relative[3, 4])
    assert np.all(np.isfinite(c.normalised))
    # the headline is at least the worst diagonal error (w = e_i is one load direction)
    assert c.headline >= max(abs(expect_y), abs(expect_z)) - 1e-12
    # the Euler beam is stiffer: all generalised eigenvalues <= 1
    assert c.generalised[-1] <= 1 + 1e-12


def test_principal_compliances_rotation_invariant():
    # a rotation of the frame (p = 0) does not change the eigenvalues of the 3x3 blocks
    rng = np.random.default_rng(5)
    C = random_spd(rng)
    R = rotation_matrix([0.3, -1, 2], 1.1)
    p0, p1 = principal_compliances(C), principal_compliances(transform_compliance(C, R, np.zeros(3)))
    assert np.allclose(p0.translational, p1.translational, rtol=1e-10)
    assert np.allclose(p0.rotational, p1.rotational, rtol=1e-10)
    # directions are eigenvectors
    Ct = 0.5 * (C + C.T)[:3, :3]
    assert np.allclose(Ct @ p0.translational_directions, p0.translational_directions * p0.translational, rtol=1e-9, atol=1e-18)


def test_rotational_ratio_and_reference_rows():
    Ca = np.diag([1e-4] * 3 + [2e-6] * 3)
    Cb = np.diag([1e-4] * 3 + [2e-7] * 3)
    assert rotational_ratio(Ca, Cb) == pytest.approx(10.0, rel=1e-12)
    table = {"values": {"puu": {"Q0": {"translational": 2e-4, "rotational": 2e-6}}}}
    rows = against_reference("m", "puu", "fea", "Q0", Ca, table)
    assert [r.quantity for r in rows] == ["translational", "rotational"]
    assert rows[0].ratio == pytest.approx(0.5) and rows[1].ratio == pytest.approx(1.0)
    assert against_reference("m", "delta", "fea", "Q0", Ca, table) == []


@pytest.mark.parametrize(
    "model, reference",
    [(np.eye(5), np.eye(6)), (np.eye(6), np.full((6, 6), np.nan)), (np.eye(6), -np.eye(6))],
    ids=["shape", "nan", "non-positive"],
)
def test_bad_input(model, reference):
    with pytest.raises(InputError):
        compare_link(model, reference)
