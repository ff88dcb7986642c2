"""Sparse SPD factorisation backends: MKL PARDISO (pypardiso), CHOLMOD (scikit-sparse), SuperLU.

:func:`factorise` factorises once and returns a ``solve(B)`` for many right-hand sides;
:func:`pick_solver` maps ``"auto"`` to the fastest backend importable here.
"""

from __future__ import annotations

import glob
import importlib
import logging
import os
import sys

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from ..errors import InputError, SolverError
from ..spec import DIRECT_BACKENDS
from .elasticity import full_from_upper

logger = logging.getLogger(__name__)

#: Direct solver choices (:data:`linkfea.spec.DIRECT_BACKENDS`): ``"auto"`` takes the first of
#: :func:`available_solvers`.
SOLVERS = ("auto",) + tuple(name for name, _, _ in DIRECT_BACKENDS)

# --- solvers ---------------------------------------------------------------------------------

def available_solvers() -> list[str]:
    """Solver backends importable here, fastest first."""
    out = []
    try:
        _import_pypardiso()
        out.append("pardiso")
    except Exception:  # ImportError, or mkl_rt not found
        pass
    try:
        import sksparse.cholmod  # noqa: F401  # lazy: optional backend (scikit-sparse)
        out.append("cholmod")
    except Exception:
        pass
    out.append("scipy")
    return out


_PARDISO = None
#: PARDISO settings (1-based iparm): 1 = use these, 2 = METIS nested dissection, 24 = two-level
#: parallel factorisation, 37 = −80: detect the 3×3 node blocks (variable BSR), which halves the
#: analysis phase on elasticity matrices (3.6 → 1.5 s at 189 k DOF here).  iparm 8 stays 0: no
#: iterative refinement, so a solve is one forward/back substitution (3× faster than the defaults)
#: and G K⁻¹ Gᵀ stays symmetric to round-off (refinement steps made it asymmetric at ~5e-8).
_PARDISO_IPARM = {1: 1, 2: 2, 24: 1, 37: -80}


def _pardiso_solver(node_blocks: bool = True):
    """A reset :class:`pypardiso.PyPardisoSolver` (SPD, hash instead of a copy of A).

    One instance per process: its constructor searches the whole environment for ``mkl_rt``
    (about 0.5 s each time).  Every factorisation ends with a full release (phase −1), after
    which PARDISO's handle may be zeroed and reused.
    """
    global _PARDISO
    pypardiso = _import_pypardiso()
    if _PARDISO is None:
        _PARDISO = _with_mkl_hint(lambda: pypardiso.PyPardisoSolver(mtype=2, size_limit_storage=0))
    ps = _PARDISO
    ps.pt[:] = 0
    ps.iparm[:] = 0
    ps.set_matrix_type(2)
    ps.size_limit_storage = 0
    ps.remove_stored_factorization()
    for k, v in _PARDISO_IPARM.items():
        if k != 37 or node_blocks:
            ps.set_iparm(k, v)
    return ps


def _with_mkl_hint(make):
    """Call ``make()`` with ``PYPARDISO_MKL_RT`` pointing at the environment's ``libmkl_rt`` when it
    is where the ``mkl`` wheel puts it, sparing pypardiso its recursive search; env restored after."""
    if os.environ.get("PYPARDISO_MKL_RT"):
        return make()
    hits = sorted(glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt.so*")), key=len)
    if not hits:
        return make()
    os.environ["PYPARDISO_MKL_RT"] = hits[0]
    try:
        return make()
    finally:
        os.environ.pop("PYPARDISO_MKL_RT", None)


def _import_pypardiso():
    """``import pypardiso`` (which builds a solver at import time) with the ``mkl_rt`` hint."""
    return _with_mkl_hint(lambda: importlib.import_module("pypardiso"))


def factorise(U: sp.csr_matrix, solver: str, *, node_blocks: bool = True):
    """Factorise the SPD matrix with upper triangle ``U``; return ``solve(B) -> X``.

    ``node_blocks=False`` for a matrix that is not made of 3×3 node blocks (the smoothed-aggregation
    coarse level, six unknowns per aggregate): PARDISO's block detection (iparm 37) then stays off —
    with it, MKL aborted the process ("stack smashing detected") on such a matrix.
    """
    if solver == "pardiso":
        pypardiso = _import_pypardiso()

        # mtype 2: real symmetric positive definite, upper triangle given (about 2× faster and
        # 1.8× leaner than the default unsymmetric mode, measurements.md).  size_limit_storage=0
        # keeps a hash rather than a copy of A; the solves then call phase 33 directly, so the
        # wrapper neither copies nor re-hashes the matrix.
        ps = _pardiso_solver(node_blocks)
        A = U.astype(np.float64)
        A.sort_indices()
        err = pypardiso.pardiso_wrapper.PyPardisoError
        try:
            ps.factorize(A)
        except err as exc:
            raise SolverError(f"PARDISO could not factorise the stiffness matrix: {exc}") from None

        def solve(B):
            B = np.asfortranarray(B, dtype=np.float64)
            try:
                if not hasattr(ps, "_call_pardiso"):  # a future pypardiso: public API only
                    return ps.solve(A, B)
                ps.set_phase(33)
                return ps._call_pardiso(A, B)
            except err as exc:
                raise SolverError(f"PARDISO solve failed: {exc}") from None

        solve.release = lambda: ps.free_memory(everything=True)  # type: ignore[attr-defined]
        return solve
    if solver == "cholmod":
        from sksparse.cholmod import CholmodError, cholesky  # lazy: optional backend (scikit-sparse)

        try:
            f = cholesky(full_from_upper(U).tocsc())
        except CholmodError as exc:
            raise SolverError(f"CHOLMOD could not factorise the stiffness matrix: {exc}") from None
        return lambda B: f(B)

    try:
        lu = sla.splu(full_from_upper(U).tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                      options={"SymmetricMode": True})
    except RuntimeError as exc:
        raise SolverError(f"SuperLU could not factorise the stiffness matrix: {exc}") from None
    return lu.solve


def pick_solver(name: str) -> str:
    avail = available_solvers()
    if name == "auto":
        return avail[0]
    if name not in SOLVERS:
        raise InputError(f"{name!r}: must be one of {', '.join(SOLVERS)}", field="solve.solver")
    if name not in avail:
        raise InputError(f"{name!r} is not available here; available: {', '.join(avail)}",
                         field="solve.solver")
    return name


