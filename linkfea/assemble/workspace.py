"""Evaluate a manipulator's stiffness at many postures at once, and workspace maps.

:func:`evaluate` is the batched path: inverse kinematics, chains, Jacobians,
chain stiffnesses (eq. 11) and ``K_m = Σ K_i`` for all P postures in one pass of
array operations (no Python loop over postures).  :func:`evaluate_per_posture`
loops over postures (one at a time through the same code) — the reference the
benchmark compares against.

:func:`evaluate_fast` is the path of the maps: K_m, C_m and principal compliances only, through a
closed-form kernel (``engine="numba"``: compiled, :mod:`._jitkernel`; ``"numpy"``: :mod:`._fastkernel`),
falling back to :func:`evaluate` posture by posture where the kernel is not safely regular.  Measured
by ``benchmarks/bench_workspace.py`` on the shared 2-core machine (100 k postures of the 200 mm cube,
wall clock, load average ~1 from other jobs): numba 131-236 k postures/s (3-PUU 180-236 k, Orthoglide
138-151 k numeric / 146-195 k eq. 17, Delta 131-142 k; 78-128 k per CPU second), numpy 30-57 k/s on
1 thread and 44-97 k/s on 2, the robust batched path 8-27 k/s, the per-posture path 51-166 /s; with a
load of 3-4 the numba figure drops to about half (one core left).

Maps: :func:`diagonal_map` (along ``t·(1, 1, 1)``) and :func:`slice_map` (a plane
``axis = value``) return :class:`WorkspaceMap` arrays of principal compliances
ready to plot (:func:`plot_map` draws a quick matplotlib figure); grid points
outside the workspace are reported in ``reachable`` and hold NaN in the maps.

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

from ..errors import InputError
from . import _fastkernel as _fk
from .jacobian import chain_jacobian
from .stiffness import (COND_WARN, RANK_RTOL, ManipulatorStiffness, PrincipalCompliances, chain_response,
                        chain_stiffness, deflection, manipulator_stiffness, principal_compliances)

logger = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class ChainDetails:
    """The designer's information of one chain under the applied wrench (after eq. 9).

    Attributes
    ----------
    name : str
    wrench : (P, 6)
        Wrench the chain carries at the platform point (world; N, N·mm).
    dtheta : (P, n_theta)
        Virtual-spring deflections, in the springs' local frames (mm, rad), labelled ``theta_labels``.
    dq : (P, n_q)
        Passive-joint motions (rad, or mm along a free parallelogram direction), labelled ``q_labels``.
    rank_q : (P,)
        Rank of the chain's J_q.
    """

    name: str
    wrench: np.ndarray
    dtheta: np.ndarray
    dq: np.ndarray
    theta_labels: tuple
    q_labels: tuple
    rank_q: np.ndarray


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
        Principal translational (mm/N) and rotational (rad/(N·mm)) compliances, largest first,
        with their directions.
    wrench : (6,) or None
        The applied wrench (N, N·mm).
    deflection : (P, 6) or None
        Platform twist under ``wrench`` (mm, rad).
    chains : tuple of ChainDetails
        Per chain under ``wrench`` (empty when no wrench is given).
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
    chains = machine.chains_from_ik(ik)
    jacs = [chain_jacobian(c) for c in chains]
    css = [chain_stiffness(j, rtol=rank_rtol) for j in jacs]
    ms = manipulator_stiffness(css, rank_rtol=rank_rtol, cond_warn=cond_warn)
    pc = principal_compliances(ms.C)
    details, dfl = (), None
    if w is not None:
        dfl = deflection(ms.C, w)
        out = []
        for j, cs in zip(jacs, css):
            r = chain_response(j, cs, dfl)
            out.append(ChainDetails(name=j.name, wrench=r.wrench, dtheta=r.dtheta, dq=r.dq,
                                    theta_labels=j.theta_labels, q_labels=j.q_labels, rank_q=cs.rank_q))
        details = tuple(out)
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
        Principal compliances, largest first (mm/N, rad/(N·mm)).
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


#: Engines of :func:`evaluate_fast`.
ENGINES = ("auto", "numba", "numpy")


def _fast_chunk(machine, pts, cond_warn, engine):
    ik = machine.inverse_kinematics(pts)
    if engine == "numba":
        from . import _jitkernel
        chains = machine.chains_from_ik(ik, fast="jit")
        return _jitkernel.manipulator_KC(chains, len(pts), cond_max=cond_warn, det_min=_fk.DET_MIN)
    chains = machine.chains_from_ik(ik, fast=True)
    K, C, cond, ok = _fk.manipulator_KC(chains, len(pts), cond_max=cond_warn)
    return K, C, cond, ok, None, None


#: Default postures per kernel call of :func:`evaluate_fast`, per engine (measured by
#: ``benchmarks/bench_workspace.py``: numba 8192 -> 32768 gains ~30 % on the Delta and the Orthoglide).
CHUNK = {"numba": 32768, "numpy": 8192}

#: ``engine="auto"`` uses numba from this many postures on (its first call compiles for ~30-60 s,
#: afterwards the compiled kernel is loaded from numba's on-disk cache in about a second).
AUTO_NUMBA_MIN = 20_000


def _engine(engine: str, P: int) -> str:
    if engine not in ENGINES:
        raise InputError(f"engine = {engine!r}: must be one of {list(ENGINES)}", field="engine")
    if engine == "numpy" or (engine == "auto" and P < AUTO_NUMBA_MIN):
        return "numpy"
    from . import _jitkernel
    if _jitkernel.AVAILABLE:
        return "numba"
    if engine == "numba":
        raise InputError("engine = 'numba' but numba is not installed (pip install numba)", field="engine")
    return "numpy"


def evaluate_fast(machine, points, *, directions: bool = False, rank_rtol: float = RANK_RTOL,
                  cond_warn: float = COND_WARN, chunk: int | None = None, threads: int | None = None,
                  engine: str = "auto") -> FastResults:
    """K_m, C_m and principal compliances at many postures — the fast batched path for maps.

    Same quantities as :func:`evaluate` (equal to rounding, see ``tests/test_workspace.py``) without the
    per-chain details.  Chunks of ``chunk`` postures go through a closed-form kernel: ``engine="numba"``
    (:mod:`linkfea.assemble._jitkernel`, compiled, parallel over postures on all cores; chosen by
    ``"auto"`` when numba is installed and there are at least :data:`AUTO_NUMBA_MIN` postures — its first
    call compiles for ~30-60 s, then it is cached on disk) or ``"numpy"``
    (:mod:`linkfea.assemble._fastkernel`: batched matmuls and closed-form small inverses instead of
    LAPACK calls per tiny matrix, on ``threads`` threads, default 1).  Postures where the kernel is not
    safely regular are re-evaluated by :func:`evaluate` (rank-aware, with its warnings).  ``chunk``: postures
    per kernel call, default :data:`CHUNK` of the engine (larger chunks amortise the compiled kernel's
    thread start-up; the numpy engine's temporaries stay in cache with smaller ones).  Raises
    :class:`~linkfea.errors.KinematicsError` for postures outside the workspace (filter with
    ``machine.reachable`` first).
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    P = len(pts)
    eng = _engine(engine, P)
    chunk = CHUNK[eng] if chunk is None else max(1, int(chunk))
    if threads is None:
        threads = 1
    threads = max(1, min(int(threads), os.cpu_count() or 1))
    bounds = [(a, min(a + chunk, P)) for a in range(0, P, chunk)]
    if eng == "numpy" and threads > 1 and len(bounds) > 1:
        with ThreadPoolExecutor(max_workers=threads) as ex:
            parts = list(ex.map(lambda b: _fast_chunk(machine, pts[b[0]:b[1]], cond_warn, eng), bounds))
    else:
        parts = [_fast_chunk(machine, pts[a:b], cond_warn, eng) for a, b in bounds]
    if not parts:
        z = np.zeros((0, 6, 6))
        return FastResults(pts, z, z.copy(), np.zeros(0), np.zeros(0, int), np.zeros(0, bool), np.zeros((0, 3)),
                           np.zeros((0, 3)), None, None)
    K = np.concatenate([p[0] for p in parts])
    C = np.concatenate([p[1] for p in parts])
    cond = np.concatenate([p[2] for p in parts])
    ok = np.concatenate([p[3] for p in parts])
    if parts[0][4] is not None:
        tr = np.concatenate([p[4] for p in parts])
        ro = np.concatenate([p[5] for p in parts])
    else:
        tr = _fk.eigvalsh3(C[:, :3, :3])
        ro = _fk.eigvalsh3(C[:, 3:, 3:])
    rank = np.full(P, 6)
    bad = ~ok
    if np.any(bad):
        logger.info("fast path: %d of %d postures re-evaluated on the rank-aware path", int(bad.sum()), P)
        res = evaluate(machine, pts[bad], rank_rtol=rank_rtol, cond_warn=cond_warn)
        K[bad], C[bad] = res.K, res.C
        cond[bad], rank[bad] = res.stiffness.cond, res.stiffness.rank
        tr[bad], ro[bad] = res.principal.translational, res.principal.rotational
    trd = rod = None
    if directions:
        pc = principal_compliances(C)
        tr, ro, trd, rod = pc.translational, pc.rotational, pc.translational_directions, pc.rotational_directions
    return FastResults(points=pts, K=K, C=C, condition=cond, rank=rank, robust=bad, translational=tr,
                       rotational=ro, translational_directions=trd, rotational_directions=rod)


def evaluate_per_posture(machine, points, **kw) -> list[PostureResults]:
    """The same as :func:`evaluate`, one posture at a time (the reference path of the benchmark)."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    return [evaluate(machine, p[None, :], **kw) for p in pts]


# ---------------------------------------------------------------------------------------------
# maps
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class WorkspaceMap:
    """Principal compliances over a set of postures arranged as a line or a grid.

    Attributes
    ----------
    kind : str
        ``"diagonal"`` or ``"slice"``.
    coordinates : tuple of arrays
        ``(t,)`` for the diagonal (points ``t·(1,1,1)`` about ``origin``), ``(u, v)`` for a slice
        (the two in-plane coordinates, mm), with ``axes`` naming them.
    axes : tuple of str
    points : shape + (3,)
        World points, mm.
    reachable : shape bool
        False where the inverse kinematics has no solution (maps hold NaN there).
    translational, rotational : shape + (3,)
        Principal compliances, largest first (mm/N, rad/(N·mm)).
    translational_directions, rotational_directions : shape + (3, 3)
    condition : shape
        Scaled condition number of K_m (see :class:`FastResults`).
    rank : shape
        Rank of K_m (-1 where unreachable).
    compliance : shape + (6, 6)
        C_m.
    """

    kind: str
    coordinates: tuple
    axes: tuple
    points: np.ndarray
    reachable: np.ndarray
    translational: np.ndarray
    rotational: np.ndarray
    translational_directions: np.ndarray
    rotational_directions: np.ndarray
    condition: np.ndarray
    rank: np.ndarray
    compliance: np.ndarray

    def as_dict(self) -> dict:
        """JSON-ready (lists; NaN for unreachable points become ``None``)."""
        def clean(a):
            a = np.asarray(a, dtype=float)
            return np.where(np.isfinite(a), a, np.nan).tolist()

        def nn(x):
            if isinstance(x, list):
                return [nn(v) for v in x]
            return None if (isinstance(x, float) and not np.isfinite(x)) else x

        return {"kind": self.kind, "axes": list(self.axes),
                "coordinates": [np.asarray(c).tolist() for c in self.coordinates],
                "points": nn(clean(self.points)), "reachable": self.reachable.tolist(),
                "translational": nn(clean(self.translational)), "rotational": nn(clean(self.rotational)),
                "condition": nn(clean(self.condition)), "rank": self.rank.tolist()}


def _map(machine, kind, coords, axes, points, **kw) -> WorkspaceMap:
    shape = points.shape[:-1]
    flat = points.reshape(-1, 3)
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
        logger.info("%s map: %d of %d points outside the workspace", kind, int((~ok).sum()), n)
    return WorkspaceMap(kind=kind, coordinates=coords, axes=axes, points=points, reachable=ok.reshape(shape),
                        translational=tr.reshape(shape + (3,)), rotational=rot.reshape(shape + (3,)),
                        translational_directions=trd.reshape(shape + (3, 3)),
                        rotational_directions=rod.reshape(shape + (3, 3)), condition=cond.reshape(shape),
                        rank=rank.reshape(shape), compliance=C.reshape(shape + (6, 6)))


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
    return _map(machine, "diagonal", (t,), ("t",), pts, **kw)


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
    return _map(machine, "slice", (g, g), _IN_PLANE[axis], pts, **kw)


def plot_map(wmap: WorkspaceMap, *, which: str = "translational", ax=None):
    """A quick matplotlib view of a map (largest principal compliance for a slice; all three along a
    diagonal).  Returns the matplotlib axes."""
    import matplotlib
    if ax is None:
        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
        _, ax = plt.subplots()
    vals = getattr(wmap, which)
    unit = "mm/N" if which == "translational" else "rad/(N·mm)"
    if wmap.kind == "diagonal":
        for k in range(3):
            ax.plot(wmap.coordinates[0], vals[:, k], label=f"{which} {k + 1}")
        ax.set_xlabel("t (mm), point t·(1,1,1)")
        ax.set_ylabel(f"compliance ({unit})")
        ax.legend()
    else:
        u, v = wmap.coordinates
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            im = ax.pcolormesh(u, v, vals[..., 0].T, shading="auto")
        ax.figure.colorbar(im, ax=ax, label=f"largest {which} compliance ({unit})")
        ax.set_xlabel(f"{wmap.axes[0]} (mm)")
        ax.set_ylabel(f"{wmap.axes[1]} (mm)")
        ax.set_aspect("equal")
    return ax
