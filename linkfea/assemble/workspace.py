"""Evaluate a manipulator's stiffness at many postures at once, and workspace maps.

:func:`evaluate` is the batched path: inverse kinematics, chains, Jacobians,
chain stiffnesses (eq. 11) and ``K_m = Σ K_i`` for all P postures in one pass of
array operations (no Python loop over postures).  :func:`evaluate_per_posture`
loops over postures (one at a time through the same code) — the reference the
benchmark compares against.

:func:`evaluate_fast` is the path of the maps: K_m, C_m and principal compliances only, through a
closed-form engine (:mod:`._engines`: ``"numba"`` compiled, ``"numpy"`` batched numpy; one record, chosen
by :func:`._engines.select`), falling back to :func:`evaluate` posture by posture where the kernel is not safely regular.  Measured
by ``benchmarks/bench_workspace.py`` on the shared 2-core machine (100 k postures of the 200 mm cube,
wall clock, load average ~1 from other jobs): numba 131-236 k postures/s (3-PUU 180-236 k, Orthoglide
138-151 k numeric / 146-195 k eq. 17, Delta 131-142 k; 78-128 k per CPU second), numpy 30-57 k/s on
1 thread and 44-97 k/s on 2, the robust batched path 8-27 k/s, the per-posture path 51-166 /s; with a
load of 3-4 the numba figure drops to about half (one core left).

Maps: :func:`diagonal_map` (along ``t·(1, 1, 1)``) and :func:`slice_map` (a plane
``axis = value``) return :class:`WorkspaceMap` arrays of principal compliances
ready to plot (:func:`plot_map` draws a quick matplotlib figure); grid points
outside the workspace are flagged in ``valid`` and hold NaN in the maps.  The study
results (:mod:`linkfea.pipeline`) hold the same record.

>>> from linkfea.assemble.manipulators import Orthoglide
>>> res = evaluate(Orthoglide.example(), [[0.0, 0.0, 0.0]])
>>> bool(res.stiffness.rank[0] == 6)
True
"""

from __future__ import annotations

import logging
import os
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..conventions import PrincipalCompliances, principal_compliances
from ..errors import InputError
from . import _engines
from .jacobian import chain_jacobian
from .parallelogram import realise
from .stiffness import (COND_WARN, RANK_RTOL, ManipulatorStiffness, chain_response, chain_stiffness, deflection,
                        manipulator_stiffness, principal_of)

logger = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class PostureResults:
    """Stiffness of a manipulator at P postures (world frame, about the platform point).

    Attributes
    ----------
    points : (P, 3)
        Platform points, mm.
    stiffness : ManipulatorStiffness
        ``K``, ``C`` (P, 6, 6), rank, condition number, soft direction, ... (see
        :class:`linkfea.assemble.stiffness.ManipulatorStiffness`).
    principal : PrincipalCompliances
        Principal translational (mm/N) and rotational (rad/(N·mm)) compliances, ascending, with their
        directions (:func:`linkfea.conventions.principal_compliances`).
    wrench : (6,) or None
        The applied wrench (N, N·mm).
    deflection : (P, 6) or None
        Platform twist under ``wrench`` (mm, rad).
    chains : tuple of ChainResponse
        Per chain under ``wrench`` (:class:`linkfea.assemble.stiffness.ChainResponse`; empty when no
        wrench is given).
    actuated, passive : (P, 3), (P, 3, k)
        Rigid inverse kinematics.
    """

    points: np.ndarray
    stiffness: ManipulatorStiffness
    principal: PrincipalCompliances
    wrench: np.ndarray | None
    deflection: np.ndarray | None
    chains: tuple
    actuated: np.ndarray
    passive: np.ndarray

    @property
    def K(self) -> np.ndarray:
        return self.stiffness.K

    @property
    def C(self) -> np.ndarray:
        return self.stiffness.C


def _check_wrench(wrench):
    if wrench is None:
        return None
    w = np.asarray(wrench, dtype=float)
    if w.shape != (6,) or not np.all(np.isfinite(w)):
        raise InputError(f"wrench must be 6 finite numbers [Fx, Fy, Fz, Mx, My, Mz] (N, N·mm), got {wrench!r}",
                         field="wrench")
    return w


def evaluate(machine, points, *, wrench=None, rank_rtol: float = RANK_RTOL,
             cond_warn: float = COND_WARN) -> PostureResults:
    """Batched stiffness of ``machine`` at world points ``(P, 3)`` (or ``(3,)``), mm.

    Parameters
    ----------
    machine
        A manipulator of :mod:`linkfea.assemble.manipulators`.
    points
        Platform reference points, world frame, mm.
    wrench
        Optional ``[Fx, Fy, Fz, Mx, My, Mz]`` (N, N·mm) at the platform point: gives the
        deflection and per-chain spring deflections and passive motions.
    rank_rtol, cond_warn
        Rank tolerance and warning threshold of
        :func:`linkfea.assemble.stiffness.manipulator_stiffness`.

    Raises
    ------
    KinematicsError
        A posture outside the workspace (naming the posture and the chain).

    Warns
    -----
    SingularityWarning
        At singular or ill-conditioned postures (with the figure).
    """
    w = _check_wrench(wrench)
    ik = machine.inverse_kinematics(points)
    chains = [realise(c) for c in machine.chains_from_ik(ik)]
    jacs = [chain_jacobian(c) for c in chains]
    css = [chain_stiffness(j, rtol=rank_rtol) for j in jacs]
    ms = manipulator_stiffness(css, rank_rtol=rank_rtol, cond_warn=cond_warn)
    pc = principal_of(ms)  # +inf along unresisted directions at singular postures
    details, dfl = (), None
    if w is not None:
        dfl = deflection(ms.C, w)
        details = tuple(chain_response(j, cs, dfl) for j, cs in zip(jacs, css))
    return PostureResults(points=ik.points, stiffness=ms, principal=pc, wrench=w, deflection=dfl,
                          chains=details, actuated=ik.actuated, passive=ik.passive)


@dataclass(frozen=True, eq=False)
class FastResults:
    """K_m, C_m and principal compliances at P postures from :func:`evaluate_fast`.

    Attributes
    ----------
    points : (P, 3)
    K, C : (P, 6, 6)
    condition : (P,)
        Scaled condition number of K_m: the Frobenius-norm estimate ``|K_s|_F |C_s|_F`` (between 1 and 6
        times the 2-norm one) on the fast path, the 2-norm one (``inf`` if singular) where the posture
        was re-evaluated on the robust path.
    rank : (P,)
        6 on the fast path; the numerical rank where re-evaluated.
    robust : (P,) bool
        Postures re-evaluated on the rank-aware path (singular, near-singular or not safely regular).
    translational, rotational : (P, 3)
        Principal compliances, ascending (mm/N, rad/(N·mm)).
    translational_directions, rotational_directions : (P, 3, 3) or None
        Unit eigenvectors as columns (only with ``directions=True``).
    """

    points: np.ndarray
    K: np.ndarray
    C: np.ndarray
    condition: np.ndarray
    rank: np.ndarray
    robust: np.ndarray
    translational: np.ndarray
    rotational: np.ndarray
    translational_directions: np.ndarray | None
    rotational_directions: np.ndarray | None


#: Engines of :func:`evaluate_fast` (:mod:`._engines`).
ENGINES = _engines.ENGINES


def evaluate_fast(machine, points, *, directions: bool = False, rank_rtol: float = RANK_RTOL,
                  cond_warn: float = COND_WARN, chunk: int | None = None, threads: int | None = None,
                  engine: str = "auto") -> FastResults:
    """K_m, C_m and principal compliances at many postures — the fast batched path for maps.

    Same quantities as :func:`evaluate` (equal to rounding, see ``tests/test_workspace.py``) without the
    per-chain details.  Chunks of ``chunk`` postures go through a closed-form kernel: ``engine="numba"``
    (:mod:`linkfea.assemble._engines.numba_kernel`, compiled, parallel over postures on all cores; chosen by
    ``"auto"`` when numba is installed and there are at least ``AUTO_NUMBA_MIN`` postures — its first
    call compiles for ~30-60 s, then it is cached on disk) or ``"numpy"``
    (:mod:`linkfea.assemble._engines.numpy_kernel`: batched matmuls and closed-form small inverses instead of
    LAPACK calls per tiny matrix, on ``threads`` threads, default 1).  Postures where the kernel is not
    safely regular are re-evaluated by :func:`evaluate` (rank-aware, with its warnings).  ``chunk``: postures
    per kernel call, default ``CHUNK`` of the engine (:mod:`._engines`) (larger chunks amortise the compiled kernel's
    thread start-up; the numpy engine's temporaries stay in cache with smaller ones).  Raises
    :class:`~linkfea.errors.KinematicsError` for postures outside the workspace (filter with
    ``machine.reachable`` first).
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    P = len(pts)
    eng = _engines.select(engine, P)
    chunk = _engines.CHUNK[eng.NAME] if chunk is None else max(1, int(chunk))
    threads = max(1, min(int(threads or 1), os.cpu_count() or 1))
    bounds = [(a, min(a + chunk, P)) for a in range(0, P, chunk)]

    def run(b):
        return _engines.evaluate_chunk(eng, machine, pts[b[0]:b[1]], cond_max=cond_warn)

    if eng.NAME == "numpy" and threads > 1 and len(bounds) > 1:
        with ThreadPoolExecutor(max_workers=threads) as ex:
            res = _engines.concatenate(list(ex.map(run, bounds)))
    else:
        res = _engines.concatenate([run(b) for b in bounds])
    bad = ~res.ok
    if np.any(bad):
        logger.info("fast path: %d of %d postures re-evaluated on the rank-aware path", int(bad.sum()), P)
        rob = evaluate(machine, pts[bad], rank_rtol=rank_rtol, cond_warn=cond_warn)
        res = res.patched(bad, _engines.from_robust(rob.stiffness, rob.principal))
    tr, ro, trd, rod = res.translational, res.rotational, None, None
    if directions:
        pc = principal_compliances(res.C)
        tr, ro, trd, rod = pc.translational, pc.rotational, pc.translational_directions, pc.rotational_directions
        if np.any(bad):  # the rank-aware path's values (+inf along unresisted directions) and directions
            tr, ro = tr.copy(), ro.copy()
            tr[bad], ro[bad] = rob.principal.translational, rob.principal.rotational
            trd[bad], rod[bad] = rob.principal.translational_directions, rob.principal.rotational_directions
    return FastResults(points=pts, K=res.K, C=res.C, condition=res.condition, rank=res.rank, robust=bad,
                       translational=tr, rotational=ro, translational_directions=trd, rotational_directions=rod)


def evaluate_per_posture(machine, points, **kw) -> list[PostureResults]:
    """The same as :func:`evaluate`, one posture at a time (the reference path of the benchmark)."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    return [evaluate(machine, p[None, :], **kw) for p in pts]


# ---------------------------------------------------------------------------------------------
# maps
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class WorkspaceMap:
    """Principal compliances over a set of postures arranged as a line or a grid (flat arrays over n points).

    Attributes
    ----------
    kind : str
        ``"diagonal"`` or ``"slice"``.
    points : (n, 3)
        World points, mm.
    translational, rotational : (n, 3)
        Principal compliances, ascending (mm/N, rad/(N·mm)); NaN where the posture is outside the workspace.
    valid : (n,) bool
        False where the inverse kinematics has no solution.
    coordinate : (n,) or None
        Diagonal: ``t`` of each point ``origin + t·(1, 1, 1)``, mm.
    u, v : (n,) or None
        Slice: the two in-plane coordinates of each point (mm), ``axes`` naming them.
    axis, value : str, float or None
        Slice: the plane ``axis = value``.
    shape : tuple or None
        Slice: the grid's shape (``u.reshape(shape)``).
    translational_directions, rotational_directions : (n, 3, 3) or None
        Unit eigenvectors as columns (NaN outside the workspace).
    condition : (n,) or None
        Scaled condition number of K_m (see :class:`FastResults`).
    rank : (n,) or None
        Rank of K_m (-1 outside the workspace).
    compliance : (n, 6, 6) or None
        C_m.
    """

    kind: str
    points: np.ndarray
    translational: np.ndarray
    rotational: np.ndarray
    valid: np.ndarray
    coordinate: np.ndarray | None = None
    u: np.ndarray | None = None
    v: np.ndarray | None = None
    axis: str | None = None
    value: float | None = None
    shape: tuple | None = None
    translational_directions: np.ndarray | None = None
    rotational_directions: np.ndarray | None = None
    condition: np.ndarray | None = None
    rank: np.ndarray | None = None
    compliance: np.ndarray | None = None

    @property
    def unbounded(self) -> np.ndarray:
        """(n,) bool: reachable points with an unbounded (+inf) principal compliance (a singular posture)."""
        with np.errstate(invalid="ignore"):
            return (np.asarray(self.valid, bool) & (np.isposinf(self.translational).any(axis=1)
                                                    | np.isposinf(self.rotational).any(axis=1)))

    @property
    def masked(self) -> np.ndarray:
        """(n,) bool: reachable points at or near a singularity: rank < 6, scaled condition number above
        :data:`~linkfea.assemble.stiffness.COND_WARN`, or an unbounded principal compliance.  Plots draw
        them blank (the figure there is infinite or dominated by the nearness of the singularity) and the
        report's summary counts them."""
        m = self.unbounded.copy()
        ok = np.asarray(self.valid, bool)
        if self.rank is not None:
            m |= ok & (np.asarray(self.rank) >= 0) & (np.asarray(self.rank) < 6)
        if self.condition is not None:
            with np.errstate(invalid="ignore"):
                m |= ok & ~(np.asarray(self.condition, float) <= COND_WARN)
        return m

    def plotted(self, attr: str) -> np.ndarray:
        """(n,) the largest ``attr`` (``"translational"``/``"rotational"``) compliance as plotted: NaN outside
        the workspace and at :attr:`masked` points."""
        v = np.asarray(getattr(self, attr), float)[:, -1].copy()
        v[~np.asarray(self.valid, bool) | self.masked] = np.nan
        return v

    @property
    def axes(self) -> tuple:
        """Names of the map's coordinates: ``("t",)`` or the slice's two in-plane axes."""
        return ("t",) if self.kind == "diagonal" else _IN_PLANE[self.axis]

    def as_dict(self) -> dict:
        """JSON-ready (lists; NaN for unreachable points become ``None``)."""
        def clean(a):
            if a is None:
                return None
            a = np.asarray(a, dtype=float)
            return [None if not np.isfinite(x) else x for x in a.ravel().tolist()] if a.ndim == 1 else \
                [clean(r) for r in a]

        d = {"kind": self.kind, "axes": list(self.axes), "points": clean(self.points),
             "valid": np.asarray(self.valid, bool).tolist(), "translational": clean(self.translational),
             "rotational": clean(self.rotational), "condition": clean(self.condition),
             "rank": None if self.rank is None else np.asarray(self.rank).tolist(),
             "unbounded": self.unbounded.tolist(), "masked": self.masked.tolist()}
        if self.kind == "diagonal":
            d["coordinate"] = clean(self.coordinate)
        else:
            d.update(axis=self.axis, value=self.value, u=clean(self.u), v=clean(self.v), shape=list(self.shape))
        return d


def _map(machine, flat, **kw) -> dict:
    """The map's value arrays over the points ``flat`` (n, 3) (NaN / -1 outside the workspace)."""
    ok = machine.reachable(flat)
    n = flat.shape[0]
    tr = np.full((n, 3), np.nan)
    rot = np.full((n, 3), np.nan)
    trd = np.full((n, 3, 3), np.nan)
    rod = np.full((n, 3, 3), np.nan)
    cond = np.full(n, np.nan)
    rank = np.full(n, -1)
    C = np.full((n, 6, 6), np.nan)
    if np.any(ok):
        res = evaluate_fast(machine, flat[ok], directions=True, **kw)
        tr[ok], rot[ok] = res.translational, res.rotational
        trd[ok], rod[ok] = res.translational_directions, res.rotational_directions
        cond[ok], rank[ok], C[ok] = res.condition, res.rank, res.C
    if not np.all(ok):
        logger.info("map: %d of %d points outside the workspace", int((~ok).sum()), n)
    return dict(points=flat, translational=tr, rotational=rot, valid=ok, translational_directions=trd,
                rotational_directions=rod, condition=cond, rank=rank, compliance=C)


def _count(points, field) -> int:
    try:
        n = int(points)
    except (TypeError, ValueError):
        n = -1
    if n < 2 or n != points:
        raise InputError(f"points = {points!r}: must be an integer >= 2", field=field)
    return n


def diagonal_map(machine, start: float, stop: float, points: int, *, origin=(0.0, 0.0, 0.0),
                 **kw) -> WorkspaceMap:
    """Principal compliances at ``origin + t·(1, 1, 1)`` for ``points`` values of t in [start, stop] (mm)."""
    n = _count(points, "workspace.diagonal.points")
    t = np.linspace(float(start), float(stop), n)
    pts = np.asarray(origin, dtype=float) + t[:, None] * np.ones(3)
    return WorkspaceMap("diagonal", coordinate=t, **_map(machine, pts, **kw))


_IN_PLANE = {"x": ("y", "z"), "y": ("z", "x"), "z": ("x", "y")}


def slice_map(machine, axis: str, value: float, range_, points: int, **kw) -> WorkspaceMap:
    """Principal compliances over the square ``range_ × range_`` (mm) of the plane ``axis = value``.

    ``points`` per side; in-plane coordinates ``(u, v)`` are (y, z), (z, x) or (x, y) for a
    normal along x, y or z.
    """
    if axis not in _IN_PLANE:
        raise InputError(f"axis = {axis!r}: must be one of ['x', 'y', 'z']", field="workspace.slice.axis")
    try:
        lo, hi = (float(v) for v in range_)
    except (TypeError, ValueError):
        raise InputError(f"range = {range_!r}: must be [min, max] (mm)", field="workspace.slice.range") from None
    if not lo < hi:
        raise InputError(f"range = {range_!r}: must be [min, max] with min < max (mm)",
                         field="workspace.slice.range")
    n = _count(points, "workspace.slice.points")
    g = np.linspace(lo, hi, n)
    U, V = np.meshgrid(g, g, indexing="ij")
    iu, iv = ("xyz".index(a) for a in _IN_PLANE[axis])
    pts = np.zeros(U.shape + (3,))
    pts[..., "xyz".index(axis)] = float(value)
    pts[..., iu], pts[..., iv] = U, V
    return WorkspaceMap("slice", u=U.ravel(), v=V.ravel(), axis=axis, value=float(value), shape=U.shape,
                        **_map(machine, pts.reshape(-1, 3), **kw))


def plot_map(wmap: WorkspaceMap, *, which: str = "translational", ax=None):
    """A quick matplotlib view of a map (largest principal compliance for a slice; all three along a
    diagonal).  Returns the matplotlib axes."""
    import matplotlib  # lazy: optional and heavy, only for plotting
    if ax is None:
        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt  # lazy: as above
        _, ax = plt.subplots()
    vals = getattr(wmap, which)
    unit = "mm/N" if which == "translational" else "rad/(N·mm)"
    if wmap.kind == "diagonal":
        for k in range(3):
            ax.plot(wmap.coordinate, vals[:, k], label=f"{which} {k + 1}")
        ax.set_xlabel("t (mm), point t·(1,1,1)")
        ax.set_ylabel(f"compliance ({unit})")
        ax.legend()
    else:
        u, v = wmap.u.reshape(wmap.shape), wmap.v.reshape(wmap.shape)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            im = ax.pcolormesh(u, v, vals[:, -1].reshape(wmap.shape), shading="auto")
        ax.figure.colorbar(im, ax=ax, label=f"largest {which} compliance ({unit})")
        ax.set_xlabel(f"{wmap.axes[0]} (mm)")
        ax.set_ylabel(f"{wmap.axes[1]} (mm)")
        ax.set_aspect("equal")
    return ax
