"""Fit stage: rigid-motion least squares and the compliance assembly (no FEA here).

References are independent of the code under test: synthetic rigid motions built with
``np.cross``, statics of nodal forces summed directly, and closed-form L2 projections
on a rectangle.  Tolerances: 1e-12 relative where only round-off separates the two sides
(a well-conditioned 6-unknown least-squares problem on O(1) data loses at most a few
digits), looser ones are explained where they appear.
"""

from __future__ import annotations

import warnings
from types import SimpleNamespace

import numpy as np
import pytest

from linkfea.errors import FitQualityWarning
from linkfea.fit import Compliance, compliance_from_cases, fit_rigid_motion
from linkfea.reference import fit_operator, rigid_basis, surface_operator

RNG = np.random.default_rng(12345)


def _rigid(points, twist, origin):
    """Displacements of a small rigid motion, written independently of linkfea.fit."""
    return twist[:3] + np.cross(twist[3:], np.asarray(points) - origin)


@pytest.mark.parametrize("origin", [(100.0, 0, 0), (-300.0, 5.0, -2.0)], ids=["centred", "offset"])
@pytest.mark.parametrize("weighted", [False, True], ids=["uniform", "weighted"])
def test_recovers_synthetic_rigid_motion(origin, weighted):
    rng = np.random.default_rng(7)
    origin = np.asarray(origin, float)
    pts = rng.uniform(-10, 10, size=(40, 3)) + [100.0, 0, 0]  # a cloud around (100, 0, 0)
    twists = rng.normal(size=(6, 3))
    twists[:3] *= 1e-3
    twists[3:] *= 1e-4
    u = np.stack([_rigid(pts, twists[:, k], origin) for k in range(3)])
    w = rng.uniform(0.1, 2.0, size=len(pts)) if weighted else None
    fit = fit_rigid_motion(pts, u, weights=w, origin=origin)
    assert np.all(fit.residual < 1e-12)  # exact data: the residual is round-off
    # Compare twists in a consistent scale (translations and lever arm × rotations, mm): about an
    # origin 400 mm from the cloud a translation is a difference of terms ~40× larger, so round-off
    # (1e-16) is amplified by that ratio and the conditioning of the 6-unknown problem (~1e2):
    # 1e-12 at the cloud, 1e-11 with the lever arm (worst of 300 random trials measured: 6e-13).
    lever = np.abs(pts - origin).max()
    D = np.r_[1, 1, 1, lever, lever, lever][:, None]
    err = np.linalg.norm((fit.twist - twists) * D, axis=0) / np.linalg.norm(twists * D, axis=0)
    assert np.all(err < (1e-12 if lever < 50 else 1e-11))
    single = fit_rigid_motion(pts, u[0], weights=w, origin=origin)
    e1 = np.linalg.norm((single.twist[:, 0] - twists[:, 0]) * D[:, 0]) / np.linalg.norm(twists[:, 0] * D[:, 0])
    assert e1 < (1e-12 if lever < 50 else 1e-11)  # one field at a time: same problem, same bound


def test_flags_non_rigid_field_by_residual():
    pts = RNG.uniform(-10, 10, size=(200, 3))
    t = np.array([1e-3, 2e-3, -1e-3, 1e-4, -2e-4, 3e-4])
    bend = np.zeros_like(pts)
    bend[:, 1] = 1e-5 * pts[:, 0] ** 2  # a curvature: not a rigid motion
    ref = fit_rigid_motion(pts, bend).residual[0]
    assert ref > 0.1  # the bending field is far from rigid on its own
    res = [fit_rigid_motion(pts, _rigid(pts, t, 0) + e * bend).residual[0] for e in (0.0, 1e-3, 1e-2)]
    assert res[0] < 1e-13
    # the residual is ‖P⊥ e·bend‖ / ‖u‖ and ‖u‖ is dominated by the rigid part: linear in e
    assert res[2] / res[1] == pytest.approx(10.0, rel=1e-2)


@pytest.mark.parametrize("pts", [
    np.column_stack([np.linspace(0, 1, 10), np.zeros(10), np.zeros(10)]),
    np.array([[0.0, 0, 0], [1, 0, 0]]),
], ids=["collinear", "two-points"])
def test_rank_deficient_points_raise(pts):
    with pytest.raises(ValueError, match="rigid motion"):
        fit_rigid_motion(pts, np.zeros_like(pts))


def test_operator_reproduces_rigid_motions_and_is_statically_equivalent():
    pts = RNG.uniform(-5, 5, size=(30, 3)) + [0, 0, 50.0]
    w = RNG.uniform(0.5, 1.5, size=30)
    origin = np.array([1.0, -2.0, 3.0])
    G = fit_operator(pts, weights=w, origin=origin)
    A = rigid_basis(pts, origin).reshape(-1, 6)
    # G A = I, compared dimensionless (rotations scaled by the 50 mm lever arm): round-off only
    D = np.diag([1.0, 1, 1, 50, 50, 50])
    np.testing.assert_allclose(D @ G @ A @ np.linalg.inv(D), np.eye(6), atol=1e-12)
    wrench = np.array([3.0, -1.0, 2.0, 40.0, -7.0, 11.0])
    f = (G.T @ wrench).reshape(-1, 3)
    np.testing.assert_allclose(f.sum(0), wrench[:3], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.cross(pts - origin, f).sum(0), wrench[3:], rtol=1e-12, atol=1e-11)


def _rectangle_faces(a, b, nx, ny, order, jitter=0.0):
    """A structured triangulation of [-a, a] × [-b, b] in the plane x = 0 (P1 or P2, gmsh order)."""
    ys, zs = np.linspace(-a, a, 2 * nx + 1), np.linspace(-b, b, 2 * ny + 1)
    Y, Z = np.meshgrid(ys, zs, indexing="ij")
    Y[1:-1, 1:-1] += jitter * RNG.uniform(-1, 1, Y[1:-1, 1:-1].shape) * (ys[1] - ys[0])
    pts = np.column_stack([np.zeros(Y.size), Y.ravel(), Z.ravel()])
    idx = np.arange(Y.size).reshape(Y.shape)
    faces = []
    for i in range(0, 2 * nx, 2):
        for j in range(0, 2 * ny, 2):
            v = idx[i:i + 3, j:j + 3]
            for tri in ((v[0, 0], v[2, 0], v[2, 2], v[1, 0], v[2, 1], v[1, 1]),
                        (v[0, 0], v[2, 2], v[0, 2], v[1, 1], v[1, 2], v[0, 1])):
                faces.append(tri if order == 2 else tri[:3])
    return pts, np.array(faces)


@pytest.mark.parametrize("order", [1, 2])
def test_surface_operator_rigid_and_l2_projection(order):
    a, b = 10.0, 5.0
    pts, faces = _rectangle_faces(a, b, 6, 3, order)
    ids, G = surface_operator(pts, faces, origin=(2.0, 1.0, -1.0))
    A = rigid_basis(pts[ids], (2.0, 1.0, -1.0)).reshape(-1, 6)
    np.testing.assert_allclose(G @ A, np.eye(6), atol=1e-12)
    if order == 2:
        # u_x = y² lies in the P2 space: its L2 rigid projection is the translation mean(y²) = a²/3
        # (closed form over the rectangle) plus no rotation (symmetry); exact up to round-off.
        u = np.zeros((len(ids), 3))
        u[:, 0] = pts[ids, 1] ** 2
        ids0, G0 = surface_operator(pts, faces)
        t = G0 @ u.ravel()
        np.testing.assert_allclose(t, [a**2 / 3, 0, 0, 0, 0, 0], atol=1e-12 * a**2)


def test_surface_operator_load_is_statically_equivalent():
    pts, faces = _rectangle_faces(10.0, 5.0, 5, 4, 2, jitter=0.3)
    ids, G = surface_operator(pts, faces)
    w = np.array([1.0, 2.0, -3.0, 5.0, -4.0, 6.0])
    f = (G.T @ w).reshape(-1, 3)
    np.testing.assert_allclose(f.sum(0), w[:3], atol=1e-12)
    np.testing.assert_allclose(np.cross(pts[ids], f).sum(0), w[3:], atol=1e-11)


# --- compliance_from_cases on synthetic cases ------------------------------------------------

def _fake(C, reference="rigid", noise=0.0):
    """A mesh-like and a cases-like object whose reference nodes move rigidly by C's columns."""
    pts = RNG.uniform(-5, 5, size=(25, 3))
    pts[:, 0] = 0.0  # a face at x = 0
    u = np.stack([_rigid(pts, C[:, k], 0.0) for k in range(6)])
    if noise:
        u += noise * np.abs(u).max() * RNG.normal(size=u.shape)
    mesh = SimpleNamespace(nodes=pts, reference_nodes=np.arange(len(pts)), block_nodes=np.arange(len(pts)))
    cases = SimpleNamespace(displacements=u, options=SimpleNamespace(reference=reference),
                            compliance_direct=None, residual=0.0)
    return mesh, cases


def _spd(scale=1e-3):
    Q = RNG.normal(size=(6, 6))
    return scale * (Q @ Q.T + 6 * np.eye(6))


def test_compliance_recovers_spd_matrix():
    C = _spd()
    mesh, cases = _fake(C)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        comp = compliance_from_cases(mesh, cases)
    assert isinstance(comp, Compliance)
    np.testing.assert_allclose(comp.matrix, C, rtol=1e-10, atol=1e-12 * np.abs(C).max())
    np.testing.assert_allclose(comp.stiffness @ comp.matrix, np.eye(6), atol=1e-9)
    assert comp.quality["asymmetry"] < 1e-12
    assert comp.quality["positive_definite"]
    assert comp.quality["min_eigenvalue"] == pytest.approx(np.linalg.eigvalsh(C)[0], rel=1e-9)


def test_compliance_warns_on_asymmetry_and_residual():
    C = _spd()
    Ca = C.copy()
    Ca[0, 1] *= 1.01
    mesh, cases = _fake(Ca)
    with pytest.warns(FitQualityWarning, match="asymmetry"):
        comp = compliance_from_cases(mesh, cases)
    np.testing.assert_allclose(comp.matrix, comp.matrix.T)
    mesh, cases = _fake(C, noise=1e-3)
    with pytest.warns(FitQualityWarning) as rec:  # noise also makes C asymmetric: two warnings
        compliance_from_cases(mesh, cases)
    assert any("residual" in str(r.message) for r in rec)
