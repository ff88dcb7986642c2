"""The fast VJM engines of the workspace maps, behind one interface (private to :mod:`..workspace`).

An engine is a module with

``NAME``
    ``"numpy"`` or ``"numba"``;
``parallelogram_elements(bar_compliance, length, width, q, *, model, name)``
    how the engine realises a :class:`~linkfea.assemble.parallelogram.Parallelogram` element
    (closed-form springs, no per-posture eigen-decomposition);
``manipulator_kc(chains, P, *, cond_max) -> EngineResult``
    ``K_m``, ``C_m``, the condition estimate, the regularity flags and the principal compliances
    of P postures of the realised chains.

:func:`select` is the one place where an engine is chosen; :func:`evaluate_chunk` is the one way to
run it on a machine.  The robust path (:func:`linkfea.assemble.workspace.evaluate`) gives the same
record through :func:`from_robust`, so that :func:`linkfea.assemble.workspace.evaluate_fast` patches
the postures an engine flags with the robust values field by field.

Engines: :mod:`.numpy_kernel` (batched numpy, always available) and :mod:`.numba_kernel`
(compiled, both cores; only when numba is importable).
"""

from __future__ import annotations

import numpy as np

from ...errors import InputError
from ..parallelogram import realise
from . import numpy_kernel
from .result import EngineResult

#: Engine names accepted by :func:`select` (``"auto"``: numba from :data:`AUTO_NUMBA_MIN` postures on).
ENGINES = ("auto", "numba", "numpy")
#: Default postures per kernel call, per engine (measured by ``benchmarks/bench_workspace.py``:
#: numba 8192 -> 32768 gains ~30 % on the Delta and the Orthoglide).
CHUNK = {"numba": 32768, "numpy": 8192}
#: ``engine="auto"`` uses numba from this many postures on (its first call compiles for ~30-60 s,
#: afterwards the compiled kernel is loaded from numba's on-disk cache in about a second).
AUTO_NUMBA_MIN = 20_000
#: Scaled-determinant threshold below which an engine flags a posture for the robust path.
DET_MIN = numpy_kernel.DET_MIN


def concatenate(parts) -> EngineResult:
    """One record of the postures of several chunks, in order."""
    if not parts:
        z = np.zeros((0, 6, 6))
        return EngineResult(z, z.copy(), np.zeros(0), np.zeros(0, int), np.zeros(0, bool), np.zeros((0, 3)),
                            np.zeros((0, 3)))
    return EngineResult(**{f: np.concatenate([getattr(p, f) for p in parts])
                           for f in ("K", "C", "condition", "rank", "ok", "translational", "rotational")})


def from_robust(stiffness, principal) -> EngineResult:
    """The record of the robust path: a :class:`~..stiffness.ManipulatorStiffness` and its principal compliances."""
    return EngineResult(stiffness.K, stiffness.C, stiffness.cond, stiffness.rank,
                        np.ones(len(stiffness.rank), bool), principal.translational, principal.rotational)


def _numba():
    """The compiled engine's module, or None when numba is not importable."""
    from . import numba_kernel  # lazy: imports numba (~1 s), only when a compiled engine is asked for
    return numba_kernel if numba_kernel.AVAILABLE else None


def select(engine: str, P: int):
    """The engine module for ``engine`` (one of :data:`ENGINES`) and P postures."""
    if engine not in ENGINES:
        raise InputError(f"engine = {engine!r}: must be one of {list(ENGINES)}", field="engine")
    if engine == "numpy" or (engine == "auto" and P < AUTO_NUMBA_MIN):
        return numpy_kernel
    nb = _numba()
    if nb is not None:
        return nb
    if engine == "numba":
        raise InputError("engine = 'numba' but numba is not installed (pip install numba)", field="engine")
    return numpy_kernel


def available(name: str) -> bool:
    """Whether the engine ``name`` can run here (numba installed for ``"numba"``)."""
    return name == "numpy" or (name == "numba" and _numba() is not None)


def evaluate_chunk(engine, machine, points, *, cond_max: float) -> EngineResult:
    """Run ``engine`` on ``machine`` at ``points`` (P, 3): inverse kinematics, chains realised the engine's
    way, then the engine's kernel."""
    ik = machine.inverse_kinematics(points)
    chains = [realise(c, engine.parallelogram_elements) for c in machine.chains_from_ik(ik)]
    return engine.manipulator_kc(chains, len(points), cond_max=cond_max)
