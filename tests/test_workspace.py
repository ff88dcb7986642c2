"""Tests of the batched evaluation and the workspace maps (linkfea.assemble.workspace).

The fast path (closed-form small inverses, closed-form parallelogram springs) is checked against the
robust rank-aware path of the VJM core (SVD null spaces, the numeric two-chain parallelogram of eqs.
15-16), which shares no linear algebra with it; maps against symmetry and the inverse kinematics.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from linkfea.assemble.manipulators import MANIPULATORS, Orthoglide, PUU
from linkfea.assemble.workspace import (diagonal_map, evaluate, evaluate_fast, evaluate_per_posture,
                                        plot_map, slice_map)
from linkfea.errors import InputError, KinematicsError, SingularityWarning

#: length used to scale rotations so that K entries share units (mm): the legs' size
ELL = 300.0
_D = np.array([1, 1, 1, 1 / ELL, 1 / ELL, 1 / ELL])


def _rel(a, b):
    """Max relative difference of stiffness matrices on the length-scaled entries."""
    A, B = a * _D * _D[:, None], b * _D * _D[:, None]
    return np.abs(A - B).max() / np.abs(B).max()


CASES = [("puu", None), ("orthoglide", "numeric"), ("orthoglide", "analytic"), ("delta", "numeric"),
         ("delta", "analytic")]


def _machine(kind, model, **kw):
    cls = MANIPULATORS[kind]
    return cls.example(**kw) if model is None else cls.example(parallelogram=model, **kw)


@pytest.mark.parametrize("kind, model", CASES, ids=[f"{k}-{m}" for k, m in CASES])
def test_fast_path_equals_robust_path(kind, model):
    """Same K_m, C_m and principal compliances to 1e-10 relative (scaled): different algorithms (Schur
    form with adjugate inverses vs SVD null space and LAPACK), both exact up to rounding at regular
    postures with scaled condition numbers ~1e2-1e4; for "numeric" the fast path uses the exact closed
    form of the parallelogram and the robust path the two-chain model itself."""
    m = _machine(kind, model)
    pts = np.random.default_rng(1).uniform(-90, 90, (300, 3))
    ref = evaluate(m, pts)
    f = evaluate_fast(m, pts, directions=True, chunk=64, engine="numpy")
    assert not f.robust.any()
    assert _rel(f.K, ref.K) < 1e-10
    Cs = lambda C: C / _D / _D[:, None]  # noqa: E731
    assert np.abs(Cs(f.C) - Cs(ref.C)).max() / np.abs(Cs(ref.C)).max() < 1e-10
    assert np.allclose(f.translational, ref.principal.translational, rtol=1e-10, atol=0)
    assert np.allclose(f.rotational, ref.principal.rotational, rtol=1e-10, atol=0)
    # Frobenius condition estimate brackets the 2-norm condition number: cond_2 <= est <= 6 cond_2
    assert np.all(f.condition >= ref.stiffness.cond * (1 - 1e-9))
    assert np.all(f.condition <= 6 * ref.stiffness.cond * (1 + 1e-9))


def test_fast_path_threads_and_chunks_do_not_change_results():
    m = Orthoglide.example()
    pts = np.random.default_rng(2).uniform(-90, 90, (1000, 3))
    a = evaluate_fast(m, pts, chunk=128, threads=2, engine="numpy")
    b = evaluate_fast(m, pts, chunk=1000, threads=1, engine="numpy")
    assert np.array_equal(a.K, b.K) or _rel(a.K, b.K) < 1e-15


def test_batched_equals_per_posture():
    """The batched robust path and the one-posture-at-a-time path give the same K_m (rounding)."""
    m = PUU.example()
    pts = np.random.default_rng(3).uniform(-80, 80, (5, 3))
    a = evaluate(m, pts).K
    b = np.concatenate([r.K for r in evaluate_per_posture(m, pts)])
    assert _rel(a, b) < 1e-12


@pytest.mark.parametrize("kind", ["puu", "orthoglide"])
def test_fast_path_falls_back_at_a_parallel_singularity(kind):
    """At the coplanar-legs posture t = -L/sqrt(6) on the diagonal (see test_manipulators) the fast kernel
    cannot invert K_m: that posture is re-evaluated on the rank-aware path (rank 5, finite pseudo-inverse,
    SingularityWarning); its neighbours stay on the fast path."""
    m = MANIPULATORS[kind].example()
    t = -m.leg_length / np.sqrt(6)
    pts = np.array([[0.0, 0, 0], [t, t, t], [10.0, -20, 30]])
    with pytest.warns(SingularityWarning):
        f = evaluate_fast(m, pts)
    assert f.robust.tolist() == [False, True, False]
    assert f.rank.tolist() == [6, 5, 6]
    assert np.all(np.isfinite(f.C)) and np.isinf(f.condition[1])


def test_fast_path_outside_workspace_raises():
    with pytest.raises(KinematicsError, match="posture #1"):
        evaluate_fast(Orthoglide.example(), [[0.0, 0, 0], [0, 0, 900.0]])


@pytest.mark.parametrize("kind", ["puu", "orthoglide"])
def test_diagonal_map_symmetry(kind):
    """On the diagonal the machine is symmetric under the 120° rotation about (1,1,1) (it permutes the
    chains), so C_tt commutes with it: (1,1,1)/sqrt(3) is a principal direction and the two other
    principal compliances are equal (1e-9 relative: rounding).  The map's points are t(1,1,1)."""
    m = MANIPULATORS[kind].example()
    wm = diagonal_map(m, -73.65, 126.35, 9)
    assert np.allclose(wm.points, wm.coordinate[:, None] * np.ones(3))
    assert wm.valid.all() and np.all(wm.rank == 6)
    n = np.ones(3) / np.sqrt(3)
    for k in range(9):
        lam, V = wm.translational[k], wm.translational_directions[k]
        j = int(np.argmax(np.abs(V.T @ n)))
        assert abs(abs(V[:, j] @ n) - 1) < 1e-9
        others = np.delete(lam, j)
        assert abs(others[0] - others[1]) < 1e-9 * lam.max()
    # the platform gets softer towards Q2 (legs tilting away from their actuators): Table I's trend
    # (principal compliances ascending: the largest is the last)
    assert np.all(np.diff(wm.translational, axis=1) >= 0)
    assert wm.translational[-1, -1] > wm.translational[4, -1]


def test_slice_map_reachability_and_values():
    """A slice wider than the legs' reach: unreachable points flagged (the IK's own criterion) with NaN
    values, reachable ones equal to a direct evaluation."""
    m = Orthoglide.example()
    wm = slice_map(m, "z", 20.0, [-400.0, 400.0], 9)
    assert wm.points.shape == (81, 3) and wm.shape == (9, 9) and np.all(wm.points[..., 2] == 20.0)
    assert np.allclose(wm.u.reshape(wm.shape)[:, 0], np.linspace(-400, 400, 9)) and wm.axes == ("x", "y")
    assert np.array_equal(wm.valid, m.reachable(wm.points))
    assert (~wm.valid).any() and wm.valid.any()
    assert np.all(np.isnan(wm.translational[~wm.valid]))
    assert np.all(wm.rank[~wm.valid] == -1)
    ok = wm.valid
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SingularityWarning)
        ref = evaluate(m, wm.points[ok])
    assert np.allclose(wm.translational[ok], ref.principal.translational, rtol=1e-9, atol=0)
    d = wm.as_dict()
    s = json.dumps(d, allow_nan=False)          # NaN -> null: strict JSON
    assert '"valid"' in s and d["translational"][0][0] is None


def test_map_input_errors():
    m = PUU.example()
    with pytest.raises(InputError, match="axis"):
        slice_map(m, "w", 0.0, [-1, 1], 3)
    with pytest.raises(InputError, match="range"):
        slice_map(m, "x", 0.0, [1, -1], 3)
    with pytest.raises(InputError, match="points"):
        diagonal_map(m, 0, 1, 1)


def test_plot_map_draws(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    m = PUU.example()
    ax = plot_map(diagonal_map(m, -50, 50, 5))
    ax.figure.savefig(tmp_path / "d.png")
    ax = plot_map(slice_map(m, "x", 0.0, [-50, 50], 5), which="rotational")
    ax.figure.savefig(tmp_path / "s.png")
    assert (tmp_path / "d.png").stat().st_size > 0 and (tmp_path / "s.png").stat().st_size > 0


@pytest.mark.slow
@pytest.mark.parametrize("kind, model", CASES, ids=[f"{k}-{m}" for k, m in CASES])
def test_numba_engine_equals_robust_path(kind, model):
    """The compiled kernel (same algorithm, Cholesky inverses, its own closed-form eigenvalues) against the
    robust path: 1e-10 relative, as the numpy fast path.  Slow: numba compiles once (~30-60 s) unless its
    on-disk cache is warm."""
    pytest.importorskip("numba")
    m = _machine(kind, model)
    pts = np.random.default_rng(7).uniform(-90, 90, (200, 3))
    ref = evaluate(m, pts)
    f = evaluate_fast(m, pts, engine="numba")
    assert not f.robust.any()
    assert _rel(f.K, ref.K) < 1e-10
    assert np.allclose(f.translational, ref.principal.translational, rtol=1e-10, atol=0)
    assert np.allclose(f.rotational, ref.principal.rotational, rtol=1e-10, atol=0)


@pytest.mark.slow
def test_numba_engine_falls_back_at_singularity():
    pytest.importorskip("numba")
    m = PUU.example()
    t = -m.leg_length / np.sqrt(6)
    with pytest.warns(SingularityWarning):
        f = evaluate_fast(m, [[0.0, 0, 0], [t, t, t]], engine="numba")
    assert f.robust.tolist() == [False, True] and f.rank.tolist() == [6, 5]


def test_engine_choice():
    with pytest.raises(InputError, match="engine"):
        evaluate_fast(PUU.example(), [[0.0, 0, 0]], engine="gpu")


@pytest.mark.parametrize("engine", ["numpy", pytest.param("numba", marks=pytest.mark.slow)])
def test_fast_path_with_fea_like_coupled_bar(engine):
    """An FEA-like bar compliance (all couplings present): the fast paths' closed-form parallelogram must
    still equal the robust path's two-chain model (1e-10, rounding) — the closed form is exact for any
    bar compliance, eq. 17 is not (checked in test_manipulators)."""
    if engine == "numba":
        pytest.importorskip("numba")
    rng = np.random.default_rng(13)
    bar = Orthoglide.example().leg_compliance.copy()
    s = np.sqrt(np.diag(bar))
    G = rng.normal(size=(6, 3)) * s[:, None]
    bar = bar + 0.1 * G @ G.T                      # + a PSD term: SPD, every entry coupled
    m = Orthoglide.example(leg_compliance=bar)
    pts = rng.uniform(-90, 90, (100, 3))
    ref = evaluate(m, pts)
    f = evaluate_fast(m, pts, engine=engine)
    assert not f.robust.any()
    assert _rel(f.K, ref.K) < 1e-10


# --------------------------------------------------------------------------------------------
# the engines behind one interface; their hand-written small maths equal to linkfea.conventions
# --------------------------------------------------------------------------------------------
from linkfea.assemble import _engines  # noqa: E402
from linkfea.assemble.smalllinalg import spd_inverse, sym3_eigvals  # noqa: E402
from linkfea.conventions import adjoint, principal_compliances, rotation_matrix  # noqa: E402


def _spd_batch(rng, P, n):
    A = rng.standard_normal((P, n, n))
    scale = 10.0 ** rng.uniform(-6, 3, (P, n))          # mixed units, as K with N/mm and N·mm/rad
    return scale[:, :, None] * (A @ np.swapaxes(A, 1, 2) + n * np.eye(n)) * scale[:, None, :]


@pytest.mark.parametrize("engine", ["numpy", pytest.param("numba", marks=pytest.mark.slow)])
def test_engines_return_the_same_record(engine):
    """Every engine returns an EngineResult with the same fields and shapes; its principal compliances
    are ascending and equal conventions.principal_compliances of its own C_m (1e-10 relative: the
    closed-form 3x3 eigenvalues against LAPACK's eigh on well separated eigenvalues)."""
    if engine == "numba" and not _engines.available("numba"):
        pytest.skip("numba not installed")
    eng = _engines.select(engine, 10)
    assert eng.NAME == engine
    m = Orthoglide.example()
    pts = np.random.default_rng(3).uniform(-60, 60, (50, 3))
    r = _engines.evaluate_chunk(eng, m, pts, cond_max=1e6)
    assert isinstance(r, _engines.EngineResult)
    assert r.K.shape == r.C.shape == (50, 6, 6) and r.condition.shape == r.rank.shape == r.ok.shape == (50,)
    pc = principal_compliances(r.C)
    assert np.all(np.diff(r.translational, axis=1) >= 0) and np.all(np.diff(r.rotational, axis=1) >= 0)
    assert np.allclose(r.translational, pc.translational, rtol=1e-10, atol=0)
    assert np.allclose(r.rotational, pc.rotational, rtol=1e-10, atol=0)


def test_engine_selection_in_one_place():
    assert _engines.select("numpy", 10**6).NAME == "numpy"
    assert _engines.select("auto", _engines.AUTO_NUMBA_MIN - 1).NAME == "numpy"
    with pytest.raises(InputError, match=r"engine = 'gpu'.*\['auto', 'numba', 'numpy'\]"):
        _engines.select("gpu", 1)


def test_spd_inverse_and_its_measures():
    """The one SPD inverse: M M⁻¹ = I to 1e-10 (Jacobi-scaled residual; conditions up to ~1e4 after
    scaling); the scaled determinant equals det(D M D) by LAPACK; a non-SPD matrix gives 0 measures."""
    rng = np.random.default_rng(11)
    for n in (1, 2, 5, 6):
        M = _spd_batch(rng, 40, n)
        inv, ratio, det = spd_inverse(M)
        d = 1 / np.sqrt(np.diagonal(M, axis1=1, axis2=2))
        res = (d[:, :, None] * (M @ inv)) / d[:, None, :] - np.eye(n)
        assert np.abs(res).max() < 1e-10
        assert np.allclose(det, np.linalg.det(d[:, :, None] * M * d[:, None, :]), rtol=1e-10)
        assert np.all((ratio > 0) & (ratio <= 1))
    bad = np.array([[[1.0, 2.0], [2.0, 1.0]]])
    _, ratio, det = spd_inverse(bad)
    assert ratio[0] == 0.0 and det[0] == 0.0


def test_sym3_eigvals_equal_principal_compliances():
    rng = np.random.default_rng(2)
    A = rng.standard_normal((100, 3, 3))
    A = A + np.swapaxes(A, 1, 2)
    assert np.allclose(sym3_eigvals(A), np.linalg.eigvalsh(A), rtol=0, atol=1e-12 * np.abs(A).max())


@pytest.mark.slow
def test_numba_hand_written_maths_equal_conventions():
    """The compiled engine's unrolled adjoint, Cholesky inverse and 3x3 eigenvalues against
    conventions.adjoint (1e-12 of |r|), smalllinalg.spd_inverse (1e-10 relative: the same Cholesky in
    another order, fast-math reassociation) and conventions.principal_compliances (1e-12 of the block's
    norm on blocks whose eigenvalues span 3 decades: the closed form's accuracy)."""
    pytest.importorskip("numba")
    from linkfea.assemble._engines import numba_kernel as nk

    rng = np.random.default_rng(5)
    for _ in range(20):
        R = rotation_matrix(rng.standard_normal(3), rng.uniform(-3, 3))
        r = rng.uniform(-500, 500, 3)
        A = np.empty((6, 6))
        nk._adjoint(R, r[0], r[1], r[2], A)
        assert np.allclose(A, adjoint(R, r), rtol=0, atol=1e-12 * 500)
    for n in (2, 5, 6):
        M = _spd_batch(rng, 10, n)
        ref, _, ref_det = spd_inverse(M)
        for p in range(10):
            out = np.empty((n, n))
            det = nk._spd_inv(M[p], out, n, np.empty(n), np.zeros((n, n)), np.zeros((n, n)))
            assert np.allclose(out, ref[p], rtol=1e-10, atol=0) and det == pytest.approx(ref_det[p], rel=1e-10)
    for _ in range(20):
        # a machine's translational compliance block: eigenvalues within 3 decades (mm/N), any axes
        Q = rotation_matrix(rng.standard_normal(3), rng.uniform(-3, 3))
        C = np.zeros((6, 6))
        C[:3, :3] = Q @ np.diag(10.0 ** rng.uniform(-6, -3, 3)) @ Q.T
        C[3:, 3:] = np.eye(3)
        out = np.empty(3)
        nk._eig3(C[:3, :3], out)
        ref = principal_compliances(C).translational
        # the closed form is accurate relative to the block's norm (Smith 1961; smalllinalg.sym3_eigvals)
        assert np.allclose(out, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
