"""Memory guard: the peak memory of a solve, estimated from its DOF count, against what is free.

The model is ``GiB = a · (DOF / 10⁶)^p + BASE`` per solver, fitted to peak resident memory
(``ru_maxrss``) measured on the 300×20×10 mm P2 bar on this 24 GiB machine
(/work/shared/reference/measurements.md and benchmarks/bench_link.py):

=========  ======  =====  ==========================================================
solver     a       p      measured (DOF: GiB)
=========  ======  =====  ==========================================================
pardiso    11.1    1.09   100 k: 1.0, 181 k: 1.5, 592 k: 6.1, 954 k: 11.2
cholmod    9.3     0.89   181 k: 2.1, 592 k: 5.1, 954 k: 9.8
scipy      36.8    1.20   100 k: 2.3, 181 k: 4.7 (SuperLU, MMD on AᵀA + A)
pmg        2.4     1.0    1 M: 2.4; 161 k: 0.46, 699 k: 1.44; tube 189 k: 0.50
amg        3.0     1.0    161 k: 0.66, 699 k: 2.40; tube 189 k: 0.62
=========  ======  =====  ==========================================================

Direct factors fill more on compact parts than on the slender bar, so the guard keeps
:data:`HEADROOM` of the available memory free.  ``LINKFEA_MEMORY_GIB`` (environment) sets the
memory the guard assumes available (tests; a shared machine); else ``MemAvailable`` of
``/proc/meminfo`` (else the physical memory).
"""

from __future__ import annotations

import os

#: (a GiB, p) of ``a · (DOF/1e6)^p`` per solver (module docstring).
MODEL = {"pardiso": (11.1, 1.09), "cholmod": (9.3, 0.89), "scipy": (36.8, 1.20),
         "pmg": (2.4, 1.0), "amg": (3.0, 1.0)}
#: Interpreter, gmsh and the mesh arrays (GiB), added to every estimate.
BASE_GIB = 0.4
#: Fraction of the available memory the guard lets a solve use.
HEADROOM = 0.85
ENV = "LINKFEA_MEMORY_GIB"


def estimate_gib(dofs: int, solver: str) -> float:
    """Estimated peak memory (GiB) of solving ``dofs`` unknowns with ``solver``."""
    a, p = MODEL.get(solver, MODEL["pardiso"])
    return a * (max(int(dofs), 0) / 1e6) ** p + BASE_GIB


def available_gib() -> float:
    """Memory a solve may use (GiB): ``LINKFEA_MEMORY_GIB`` if set, else ``HEADROOM`` × MemAvailable."""
    env = os.environ.get(ENV)
    if env:
        return float(env)
    try:
        with open("/proc/meminfo") as f:
            info = {line.split(":")[0]: line.split()[1] for line in f}
        kib = float(info.get("MemAvailable", info["MemTotal"]))
        return HEADROOM * kib / 2**20
    except (OSError, KeyError, ValueError):
        try:
            return HEADROOM * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
        except (ValueError, OSError, AttributeError):
            return float("inf")


def fitting_solver(dofs: int, avail: float, *, iterative: bool) -> str | None:
    """The solver of lowest estimate that fits ``avail`` GiB, or ``None``."""
    names = [n for n in MODEL if iterative or n not in ("pmg", "amg")]
    best = min(names, key=lambda n: estimate_gib(dofs, n))
    return best if estimate_gib(dofs, best) <= avail else None


def refusal(dofs: int, solver: str, est: float, avail: float, reference: str, order: int) -> str:
    """The one-line message of a solve that does not fit."""
    iterative = reference != "rigid" and order == 2
    alt = fitting_solver(dofs, avail, iterative=iterative)
    hint = (f"--solver {alt} would need ~{estimate_gib(dofs, alt):.1f} GiB" if alt and alt != solver else
            "use a coarser mesh (mesh.size) or a machine with more memory")
    return (f"{dofs} DOFs with {solver} need ~{est:.1f} GiB, {avail:.1f} GiB available "
            f"({ENV} or free memory); {hint}")
