"""Solve stage: linear elasticity of a clamped link under six unit loads on its reference body.

The stiffness matrix is assembled by a vectorised isoparametric P1/P2 tetrahedron
kernel (batched element matrices, one COO build of the upper triangle, no Python
loop over elements); scikit-fem's ``linear_elasticity`` form validates it in the
tests.  The clamp DOFs are eliminated, the matrix is factorised once (MKL PARDISO,
symmetric positive definite, when :mod:`pypardiso` imports; else CHOLMOD from
scikit-sparse; else SuperLU) and six right-hand sides are solved.

The reference body (:mod:`linkfea.reference`: ``block``, ``rigid`` or ``distributing``) gives the
element moduli, the six unit-wrench loads ``f = Gᵀ w`` and, for ``rigid``, the tie ``u_s = A u_r``,
eliminated by explicit reduction ``Pᵀ K P`` with the unit wrench acting on ``u_r`` (its twists are
returned as ``compliance_direct``).

Accuracy (tests/test_fea_validation.py; 300×20×10 mm steel bar, P2): axial, bending and
coupling terms are 0.995–0.998 of Timoshenko with Cowper's shear factor at every mesh size
tried (h = 6…2 mm): the clamp stops Poisson contraction and warping at the root.  Torsion
converges as ~h³; with ``distributing`` it tends to 0.998 of Saint-Venant (root warping
restraint only); ``rigid`` and ``block`` also restrain the warping of the tip face, which
makes the bar 1.4 % stiffer in torsion (a boundary condition, not an error; it does not close
with refinement, and it vanishes for circular sections).  ``block`` differs from ``rigid`` by
~1/stiffness_ratio (7e-6 at the default 1e4, on the same mesh).

Solvers: MKL PARDISO (pypardiso; SPD mode on the upper triangle, METIS ordering on 3×3 node
blocks) is the fast path; CHOLMOD (scikit-sparse, if importable) and SuperLU (scipy, minimum
degree on AᵀA + A, symmetric mode: 5× slower at 64 k DOF, 13× and 4.7 GiB at 181 k) are the
fallbacks.  For large P2 meshes of ``block`` and ``distributing`` links, ``"pmg"`` (:mod:`linkfea.solve.multigrid`:
conjugate gradients preconditioned by a P1 coarse level and Chebyshev smoothing) needs no fine
factorisation: 1 M DOF in a fraction of PARDISO's time and memory.  ``SolveOptions(solver="auto")``
takes ``"pmg"`` from :data:`PMG_AUTO_DOFS` free DOFs on (when numba imports), else the first
available direct backend; ``LoadCases.solver`` says which ran.

General materials (``laws``: anisotropic, several per link, or a user's scikit-fem form) are
assembled by :func:`linkfea.solve.forms.assemble_regions` (isotropic regions still by the fast
kernel) and solved by every backend: the direct ones factorise that matrix; ``pmg`` and ``amg``
take it as their fine operator (``pmg``'s coarse level is the same laws on the P1 mesh of the
vertices, ``amg``'s smoothed aggregation of the matrix), under the same ``auto`` rule.
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import scipy.sparse as sp

from ..errors import InputError, LinkfeaWarning, SolverError
from ..materials import Material, RegionLaw, check_material
from ..reference import (
    DEFAULT_REFERENCE,
    DEFAULT_STIFFNESS_RATIO,
    check_mesh,
    check_model,
    check_stiffness_ratio,
    element_moduli,
    rigid_tie,
    unit_wrench_loads,
)
from ..spec import ITERATIVE_SOLVERS, check_solver
from . import memory
from .direct import SOLVERS as DIRECT_SOLVERS
from .direct import factorise, pick_solver
from .elasticity import assemble_upper, full_from_upper

#: ``"auto"`` takes an iterative solver from this many free DOFs on (block/distributing, P2).  The
#: crossover with PARDISO measured here: ~70 k DOF on the 300×20×10 bar (pmg 1.5–1.9× faster at 187 k),
#: ~190 k on the thin-walled tube 300×20×16 (equal at 187 k); below ~100 k a direct solve wins on
#: every bundled link (benchmarks/bench_link.py prints both).
PMG_AUTO_DOFS = 150_000
#: ``"auto"`` takes ``"amg"`` rather than ``"pmg"`` for a ``block`` link fewer than this many elements
#: thick (:func:`elements_across`); 0 (since session 6): never, pmg from PMG_AUTO_DOFS on.  Until
#: session 6 it was 1.7, for pmg's 49 / 106 iterations on the thin tube / forearm against amg's
#: 28 / 26.  The cause was pmg's prolongation on curved edges (the stiff block's rigid motions not
#: in its coarse space; :func:`linkfea.solve.multigrid.prolongation`), not the thickness.  Measured
#: after that fix at ~160–193 k DOF (benchmarks/bench_link.py, load 1–3), CG iterations and CPU s,
#: pmg / amg: tube 300×20×16 (0.95 across) 19 / 29 and 8.6 / 12.3 s; its CFRP wound version 17 / 29,
#: 17.9 / 23.9 s; bar 300×20×10 (2.73) 13 / 21, 7.1 / 13.9 s; L bracket (3.67) 11 / 19, 7.6 / 13.5 s;
#: rod 300×20 (3.53) 11 / 19, 8.0 / 14.1 s; parallelogram bar (2.64) 32 / 22, 12.6 / 14.4 s; but
#: Delta forearm (2.09) 40 / 23, 12.8 / 10.9 s; Delta arm (2.82) 49 / 23, 19.4 / 11.9 s; 3-PUU limb
#: (2.91) 38 / 25, 18.1 / 16.3 s; Orthoglide foot (150 k) 34 / 20, 15.5 / 12.8 s.  No thickness
#: separates the links where amg wins (by 1.1–1.6×) from those where pmg does (1.4–1.8×), and at
#: 1.08 M DOF the tube takes pmg 12 iterations (42 CPU s, 2.1 GiB) against amg's 26 (92 CPU s,
#: 3.7 GiB): pmg for all; ``--solver amg`` remains.  Since the stiffness-weighted curved-edge
#: prolongation (the block's curved faces on the eyes' bores; :func:`linkfea.solve.multigrid.prolongation`)
#: pmg wins on the eyed links too, measured at 168–184 k DOF (load 4–6): Delta forearm 14 iterations,
#: 7.7 CPU s (41, 17.5 s before); Delta arm 13, 8.1 s (49); 3-PUU limb 12, 7.7 s (38, 17.1 s);
#: Orthoglide foot 12, 7.5 s (32, 12.8 s), against amg's 20–25 iterations and 10.9–16.3 s above.
AMG_AUTO_ACROSS = 0.0
#: Coarse level of ``pmg`` (:data:`linkfea.solve.multigrid.COARSE_LEVELS`): ``"p1"``, the P1 stiffness
#: of the vertices rediscretised, or ``"galerkin"``, ``PᵀKP`` of the prolongation
#: (:func:`linkfea.solve.multigrid.galerkin_upper`).  Measured at 168–221 k DOF (session 6, load
#: 4–6, with the weighted prolongation), iterations p1 / galerkin: bar 12 / 12, tube 15 / 15, Delta
#: forearm 14 / 14, Delta arm 13 / 13, 3-PUU limb 12 / 12, Orthoglide foot 12 / 12; the product
#: costs 0.5–1.5 s and 0.03–0.08 GiB more, so "p1" stays.  Before that prolongation galerkin had
#: helped (forearm 41 → 29, foot 32 → 25) without reaching the bar's count.
PMG_COARSE = "p1"

logger = logging.getLogger(__name__)


class SolverWarning(LinkfeaWarning):
    """The solver ``"auto"`` chose could not finish; another one ran (the message says which)."""



@dataclass(frozen=True)
class SolveOptions:
    """How to constrain, load and solve.

    Parameters
    ----------
    reference
        One of :data:`linkfea.reference.REFERENCE_MODELS`.
    stiffness_ratio
        Block modulus / link modulus (``block`` only), > 0
        (default :data:`linkfea.reference.DEFAULT_STIFFNESS_RATIO`).
    solver
        One of :data:`linkfea.spec.SOLVERS`: ``"auto"`` (fastest available), ``"pardiso"``, ``"cholmod"``,
        ``"scipy"`` or ``"pmg"``.
    """

    reference: str = DEFAULT_REFERENCE
    stiffness_ratio: float = DEFAULT_STIFFNESS_RATIO
    solver: str = "auto"


@dataclass(frozen=True, eq=False)
class LoadCases:
    """Displacements of the six unit load cases.

    Attributes
    ----------
    displacements : (6, N, 3)
        mm, one field per unit load Fx, Fy, Fz (1 N), Mx, My, Mz (1 N·mm) about the reference point.
    compliance_direct : (6, 6) or None
        ``rigid``: the reference point's twist columns (exact); else ``None``.
    options : SolveOptions
    dofs : int
        Free unknowns solved.
    solver : str
        Backend that ran: ``"pardiso"``, ``"cholmod"``, ``"scipy"``, ``"pmg"`` or ``"amg"``.
    timings : dict
        Seconds of ``assemble``, ``constrain``, ``factorise``, ``solve``.
    residual : float
        Max relative residual ``‖K x − f‖/‖f‖`` of the six solves (of the constrained system).
        Round-off makes it ~1e-9 for ``rigid``/``distributing`` and ~1e-5 for ``block``, whose
        stiff elements dominate ‖K‖; the compliance is still accurate to ~1e-6 there
        (block → rigid test).  ``pmg`` stops on the CG recurrence residual
        (:data:`linkfea.solve.multigrid.DEFAULT_RTOL`); this recomputed one has the same round-off floor.
    iterations : int
        CG iterations of ``pmg``/``amg``; 0 for a direct solve.
    choice : dict
        Why this solver ran: ``requested``, ``rule`` (one line), and the figures it used
        (``free_dofs``, ``elements_across``, ``memory_estimate_gib``, ``memory_available_gib``).
    """

    displacements: np.ndarray
    compliance_direct: np.ndarray | None
    options: SolveOptions
    dofs: int
    solver: str
    timings: dict = field(default_factory=dict)
    residual: float = float("nan")
    iterations: int = 0
    choice: dict = field(default_factory=dict)


# --- the stage -------------------------------------------------------------------------------

def _check(mesh, E, nu, options: SolveOptions, general: bool = False) -> None:
    check_model(options.reference)
    if not general:
        check_material(E, nu)
    check_stiffness_ratio(options.stiffness_ratio)
    check_mesh(mesh, options.reference)


def solve_unit_loads(mesh, E: float, nu: float, options: SolveOptions = SolveOptions(), *,
                     progress: Callable[[str], None] | None = None, laws=None) -> LoadCases:
    """Displacements of the clamped link under the six unit loads on its reference body.

    Parameters
    ----------
    mesh : linkfea.mesh.LinkMesh
    E, nu
        Young's modulus of the link (MPa) and Poisson's ratio.
    options
        Reference model, block stiffness ratio, solver.
    progress
        Called with the name of each stage as it starts (``"assemble"``, ``"constrain"``,
        ``"factorise"``, ``"solve"``).
    laws
        Optional material of each region: a mapping ``mesh.region_names`` → :class:`linkfea.materials.RegionLaw`
        (or a sequence in that order).  Unless it is one isotropic material (then the same as ``E``,
        ``nu``), the matrix comes from :func:`linkfea.solve.forms.assemble_regions` and ``E``, ``nu``
        are ignored; a ``block`` reference body is isotropic with ``stiffness_ratio`` × the largest
        Young's modulus of the laws.

    Returns
    -------
    LoadCases

    Raises
    ------
    InputError
        Bad material, options, or a mesh that does not fit the reference model.
    SolverError
        The factorisation failed (e.g. the matrix is not positive definite).
    """
    laws = _region_laws(mesh, laws)
    if laws is not None and len({(lw.material.E, lw.material.nu) for lw in laws}) == 1 and all(
            lw.isotropic for lw in laws):
        E, nu, laws = laws[0].material.E, laws[0].material.nu, None  # one isotropic material: the fast path
    _check(mesh, E, nu, options, laws is not None)
    solver, choice = choose_solver(mesh, options, general=laws is not None)
    say = progress or (lambda stage: None)
    timings: dict[str, float] = {}
    X = np.asarray(mesh.nodes, float)
    nn = len(X)
    ref = options.reference

    if solver in ITERATIVE_SOLVERS:
        try:
            return _solve_iterative(mesh, E, nu, options, say, solver, choice, laws)
        except SolverError as exc:
            if options.solver == solver:
                raise
            solver = pick_solver("auto")
            choice = dict(choice, fallback=f"{exc}; solved directly with {solver}")
            warnings.warn(f"{exc}; solving directly with {solver} instead", SolverWarning, stacklevel=2)

    say("assemble")
    t = time.perf_counter()
    els, Ee = element_moduli(mesh, E, ref, options.stiffness_ratio)
    fixed = np.zeros(3 * nn, bool)
    fixed[(3 * np.asarray(mesh.clamp_nodes)[:, None] + np.arange(3)).ravel()] = True
    if laws is not None:  # per-region laws through scikit-fem forms (:mod:`linkfea.solve.forms`)
        U = _assemble_general(mesh, laws, ref, options.stiffness_ratio)
        if ref != "rigid":
            kept = np.flatnonzero(~fixed)
            Kr = U.tocsr()[kept][:, kept]
    elif ref == "rigid":
        U = assemble_upper(X, els, Ee, nu)
    else:  # the clamped nodes dropped while assembling (all three of their DOFs are fixed)
        keep = ~fixed[::3]
        numbering = np.where(keep, np.cumsum(keep) - 1, -1)
        Kr = assemble_upper(X, els, Ee, nu, numbering=numbering)
    timings["assemble"] = time.perf_counter() - t

    say("constrain")
    t = time.perf_counter()
    direct = None
    if ref == "rigid":
        sdofs, Amat = rigid_tie(mesh)  # u_s = Amat u_r
        free_mask = ~fixed
        free_mask[sdofs] = False
        free = np.flatnonzero(free_mask)
        Uff = U[free][:, free]
        Kfs = (U[free][:, sdofs] + U[sdofs][:, free].T).tocsr()
        Uss = U[sdofs][:, sdofs]
        Kss = full_from_upper(Uss.tocsr())
        KfsA = sp.csr_matrix(Kfs @ Amat)
        Krr = Amat.T @ (Kss @ Amat)
        Kr = sp.bmat([[Uff, KfsA], [None, sp.csr_matrix(np.triu(Krr))]], format="csr")
        del U
        rhs = np.zeros((len(free) + 6, 6))
        rhs[-6:] = np.eye(6)
    else:
        free = np.flatnonzero(~fixed)
        F = unit_wrench_loads(mesh, ref)
        rhs = F[free]
    Kr = Kr.tocsr()
    Kr.sort_indices()
    timings["constrain"] = time.perf_counter() - t
    if np.any(np.diff(Kr.indptr) == 0):
        raise SolverError("the stiffness matrix has empty rows (nodes attached to no element)")

    say("factorise")
    t = time.perf_counter()
    solve = factorise(Kr, solver)
    timings["factorise"] = time.perf_counter() - t

    say("solve")
    t = time.perf_counter()
    try:
        Xs = np.asarray(solve(rhs)).reshape(rhs.shape)
    finally:
        if hasattr(solve, "release"):
            solve.release()
    timings["solve"] = time.perf_counter() - t
    res = _residual(Kr, Xs, rhs)
    if not np.all(np.isfinite(Xs)):
        raise SolverError("the solution is not finite (singular stiffness matrix?)")

    u = np.zeros((6, 3 * nn))
    if ref == "rigid":
        ur = Xs[-6:]  # (6 dofs, 6 cases)
        u[:, free] = Xs[:-6].T
        u[:, sdofs] = (Amat @ ur).T
        direct = ur
    else:
        u[:, free] = Xs.T
    logger.info("solved %d DOFs with %s (%s)", len(rhs), solver,
                ", ".join(f"{k} {v:.2f} s" for k, v in timings.items()))
    return LoadCases(u.reshape(6, nn, 3), direct, options, int(len(rhs)), solver, timings, res,
                     choice=choice)


def _free_dofs(mesh) -> int:
    """Unknowns left once the clamped nodes' three DOFs are removed (block/distributing)."""
    return 3 * (len(mesh.nodes) - len(np.unique(mesh.clamp_nodes)))


def _region_laws(mesh, laws):
    """``laws`` as a list in ``mesh.region_names`` order (``None`` stays ``None``)."""
    if laws is None:
        return None
    names = tuple(getattr(mesh, "region_names", ("link",)))
    if isinstance(laws, dict) or hasattr(laws, "keys"):
        unknown = sorted(set(laws) - set(names))
        if unknown:
            raise InputError(f"unknown region {unknown[0]!r}; valid regions of this mesh: {', '.join(names)}",
                             field=f"material.{unknown[0]}")
        missing = [n for n in names if n not in laws]
        if missing:
            raise InputError(f"missing; region {missing[0]!r} has no material", field=f"material.{missing[0]}")
        return [laws[n] for n in names]
    laws = list(laws)
    if len(laws) != len(names):
        raise InputError(f"{len(laws)} laws for the {len(names)} regions {', '.join(names)}", field="material")
    return laws


def _element_laws(mesh, laws, ref: str, ratio: float) -> tuple[np.ndarray, list]:
    """``(law index of each element, laws)``: the regions' laws and, for a ``block`` reference
    body, an isotropic block law (``ratio`` × the largest Young's modulus) for its elements."""
    which = np.array(mesh.element_regions(), dtype=np.int64)
    laws = list(laws)
    if ref == "block" and np.any(np.asarray(mesh.region) == 1):
        e_max = max(max(lw.material.engineering()[k] for k in ("E1", "E2", "E3")) for lw in laws)
        nu_b = next((lw.material.nu for lw in laws if lw.isotropic), 0.3)
        which[np.asarray(mesh.region) == 1] = len(laws)
        laws.append(RegionLaw(Material(e_max * ratio, nu_b, "block")))
    return which, laws


def _assemble_general(mesh, laws, ref: str, ratio: float):
    """Upper triangle of K for per-region laws (:mod:`linkfea.solve.forms`) and the block, if any."""
    from . import forms  # lazy: imports scikit-fem and meshio

    which, laws = _element_laws(mesh, laws, ref, ratio)
    return forms.assemble_regions(mesh.nodes, mesh.elements, which, laws)


def elements_across(mesh) -> float:
    """How many elements thick the link is: ``2 V / (A h)``.

    ``2 V / A`` (volume, boundary area of the link's tetrahedra) is the thickness of a plate or a
    tube wall and half the side of a square bar; ``h`` is the mean edge length of a regular
    tetrahedron of the mean element volume.  300×20×10 bar at 3 mm: 2.2; tube 300×20×16 at 2 mm: 1.0.
    """
    X = np.asarray(mesh.nodes, float)
    el = np.asarray(mesh.elements)[:, :4]
    v = X[el[:, 1:]] - X[el[:, :1]]
    vol = np.abs(np.einsum("ij,ij->i", np.cross(v[:, 0], v[:, 1]), v[:, 2])) / 6.0
    faces = np.sort(el[:, [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]].reshape(-1, 3), axis=1)
    bnd = _boundary_faces(faces, len(X))
    area = 0.5 * np.linalg.norm(np.cross(X[bnd[:, 1]] - X[bnd[:, 0]], X[bnd[:, 2]] - X[bnd[:, 0]]),
                                axis=1).sum()
    h = (6.0 * np.sqrt(2.0) * vol.mean()) ** (1.0 / 3.0)
    return float(2.0 * vol.sum() / (area * h))


def _boundary_faces(faces, n_nodes: int):
    """The rows of ``faces`` (sorted node triples) that occur once: one 1-D sort of packed int64
    keys where the node numbers fit in 21 bits (0.1 s against np.unique's row sort, 0.9 s, at
    1 M DOF), else the row sort."""
    if n_nodes < 2**21:
        f = faces.astype(np.int64)
        key = (f[:, 0] << 42) | (f[:, 1] << 21) | f[:, 2]
        uk, count = np.unique(key, return_counts=True)
        u = uk[count == 1]
        return np.column_stack([u >> 42, (u >> 21) & (2**21 - 1), u & (2**21 - 1)])
    uniq, count = np.unique(faces, axis=0, return_counts=True)
    return uniq[count == 1]


def choose_solver(mesh, options: SolveOptions, general: bool = False) -> tuple[str, dict]:
    """The backend that runs and why: ``options.solver``, with ``"auto"`` resolved.

    ``"auto"``: a direct backend (the first available) below :data:`PMG_AUTO_DOFS` free DOFs, for
    ``rigid`` links and P1 meshes; else ``"amg"`` for a ``block`` link fewer than
    :data:`AMG_AUTO_ACROSS` elements thick (:func:`elements_across`; 0 now: never), else ``"pmg"``.  A direct
    solve whose memory estimate (:mod:`linkfea.solve.memory`) exceeds the memory available
    switches to the iterative solver; one that does not fit either raises :class:`InputError`.
    ``general``: anisotropic or several materials (:mod:`linkfea.solve.forms`); the same rule (the
    iterative solvers take the assembled matrix, :func:`_solve_iterative`), noted in the rule.
    """
    check_solver(options.solver, field="solve.solver")
    gen = " (general material: the assembled matrix as fine operator)" if general else ""
    free = _free_dofs(mesh) if options.reference != "rigid" else 3 * len(mesh.nodes)
    choice: dict = {"requested": options.solver, "free_dofs": int(free)}
    if options.solver in ITERATIVE_SOLVERS:
        _check_iterative(mesh, options)
        solver = options.solver
        choice["rule"] = "requested"
    else:
        solver = pick_solver(options.solver)
        iterative_ok = (options.solver == "auto" and _iterative_available()
                        and options.reference != "rigid" and mesh.order == 2)
        if not iterative_ok:
            choice["rule"] = ("requested" if options.solver != "auto" else
                              "direct: rigid tie or P1 mesh (the iterative solvers need block/"
                              "distributing and P2)")
        else:
            across = elements_across(mesh)
            choice["elements_across"] = round(across, 3)
            if free < PMG_AUTO_DOFS:
                choice["rule"] = f"direct: {free} free DOFs < {PMG_AUTO_DOFS}"
            elif options.reference == "block" and across < AMG_AUTO_ACROSS:
                solver = "amg"
                choice["rule"] = (f"amg: {free} free DOFs >= {PMG_AUTO_DOFS}, stiff block and "
                                  f"{across:.2f} elements across < {AMG_AUTO_ACROSS}{gen}")
            else:
                solver = "pmg"
                why = ("no stiff block" if options.reference != "block" else
                       f"{across:.2f} elements across >= {AMG_AUTO_ACROSS}" if AMG_AUTO_ACROSS > 0 else
                       "the measured better iterative solver on every bundled link")
                choice["rule"] = f"pmg: {free} free DOFs >= {PMG_AUTO_DOFS}, {why}{gen}"
    est = memory.estimate_gib(free, solver)
    avail = memory.available_gib()
    choice["memory_estimate_gib"] = round(est, 3)
    choice["memory_available_gib"] = round(avail, 3)
    if est > avail:
        alt = "pmg" if solver not in ITERATIVE_SOLVERS else None
        if alt and options.solver == "auto" and options.reference != "rigid" and mesh.order == 2 \
                and _iterative_available() and memory.estimate_gib(free, alt) <= avail:
            choice["rule"] = (f"{alt}: the direct solve needs ~{est:.1f} GiB, {avail:.1f} GiB available")
            solver = alt
            choice["memory_estimate_gib"] = round(memory.estimate_gib(free, alt), 3)
        else:
            raise InputError(memory.refusal(free, solver, est, avail, options.reference, mesh.order),
                             field="solve.solver")
    choice["solver"] = solver
    return solver, choice


def check_memory(dofs: int, options: SolveOptions, order: int, *, source: str | None = None) -> None:
    """Before meshing: refuse (:class:`InputError`, one line) a mesh of ``dofs`` estimated DOFs that
    no solver ``options.solver`` may run would fit in memory (:mod:`linkfea.solve.memory`).

    ``"auto"`` may switch to the iterative solver (block/distributing, P2), so it is refused only
    when that does not fit either.
    """
    avail = memory.available_gib()
    iterative = options.reference != "rigid" and order == 2 and _iterative_available()
    if options.solver == "auto":
        names = [pick_solver("auto")] + (["pmg"] if iterative else [])
    elif options.solver in ITERATIVE_SOLVERS:
        names = [options.solver]
    else:
        names = [pick_solver(options.solver)]
    best = min(names, key=lambda n: memory.estimate_gib(dofs, n))
    est = memory.estimate_gib(dofs, best)
    if est > avail:
        raise InputError(memory.refusal(dofs, best, est, avail, options.reference, order),
                         source=source, field="mesh.size")


def _iterative_available() -> bool:
    from . import multigrid  # lazy: imports numba (and compiles its kernels)

    return multigrid.AVAILABLE


def _check_iterative(mesh, options: SolveOptions) -> None:
    name = options.solver
    if options.reference == "rigid":
        raise InputError(f"{name!r} solves 'block' and 'distributing' links; use a direct solver "
                         f"({', '.join(DIRECT_SOLVERS[1:])}) with 'rigid'", field="solve.solver")
    if mesh.order != 2:
        raise InputError(f"{name!r} needs second-order elements (mesh.order = 2); use a direct solver "
                         f"({', '.join(DIRECT_SOLVERS[1:])}) with order 1", field="solve.solver")
    if not _iterative_available():
        raise InputError(f"{name!r} needs numba, which does not import here (pip install numba)",
                         field="solve.solver")


def _solve_iterative(mesh, E, nu, options: SolveOptions, say, solver: str, choice: dict,
                     laws=None) -> LoadCases:
    """:func:`solve_unit_loads` by :mod:`linkfea.solve.multigrid` (``block`` or ``distributing``).

    General ``laws``: the fine operator is the assembled matrix (:func:`_assemble_general`: the
    scikit-fem form, or the fast kernel for isotropic regions); ``pmg``'s coarse level is the same
    laws on the P1 mesh of the vertices (:func:`linkfea.solve.forms.assemble_regions` with 4-node
    elements), ``amg``'s is smoothed aggregation of the matrix itself.
    """
    from . import multigrid  # lazy: imports numba (and compiles its kernels)

    nn = len(mesh.nodes)
    X = np.asarray(mesh.nodes, float)
    kw: dict = {}
    if laws is None:
        els, Ee = element_moduli(mesh, E, options.reference, options.stiffness_ratio)
    else:
        from . import forms  # lazy: imports scikit-fem and meshio

        say("assemble")
        t0 = time.perf_counter()
        which, all_laws = _element_laws(mesh, laws, options.reference, options.stiffness_ratio)
        used = which >= 0
        els, Ee, nu = np.asarray(mesh.elements)[used], 1.0, 0.0
        kw["matrix"] = forms.assemble_regions(X, els, which[used], all_laws)
        if solver == "pmg" and PMG_COARSE == "p1":
            kw["coarse_matrix"] = lambda Xv, ev: forms.assemble_regions(Xv, ev, which[used], all_laws)
        t_general = time.perf_counter() - t0
    u, info = multigrid.solve(X, els, Ee, nu, mesh.clamp_nodes,
                              unit_wrench_loads(mesh, options.reference),
                              coarse_solver=pick_solver("auto"), maxiter=multigrid.DEFAULT_MAXITER,
                              coarse="sa" if solver == "amg" else PMG_COARSE, progress=say, **kw)
    timings = dict(info.timings)
    if laws is not None:
        timings["assemble"] = timings.get("assemble", 0.0) + t_general
    logger.info("solved with %s in %d iterations (%s)", solver, info.iterations,
                ", ".join(f"{k} {v:.2f} s" for k, v in info.timings.items()))
    return LoadCases(u.T.reshape(6, nn, 3), None, options, _free_dofs(mesh), solver,
                     timings, info.residual, info.iterations,
                     choice=dict(choice, coarse_dofs=info.coarse_dofs,
                                 coarse="sa" if solver == "amg" else PMG_COARSE))


def _residual(U, X, B) -> float:
    KX = U @ X + U.T @ X - U.diagonal()[:, None] * X
    nb = np.linalg.norm(B, axis=0)
    return float(np.max(np.linalg.norm(KX - B, axis=0) / np.where(nb > 0, nb, 1.0)))
