"""The link stage: a link definition to its 6×6 compliance, cached.

``characterise`` chains the stages ``spec → mesh (gmsh) → solve (six unit
loads) → fit (rigid motion of the reference body) → cache``; every stage is a
function of :mod:`linkfea.mesh`, :mod:`linkfea.solve` and :mod:`linkfea.fit`.
A cache hit (same key, see :mod:`linkfea.cache`) imports none of them (nor gmsh, scipy's
sparse solvers, the solver backends or numba): :func:`_compute` imports the stages.

Compliance ``C`` is in the link frame about the reference point (see
:mod:`linkfea.conventions`): rows twist ``[dx, dy, dz, rx, ry, rz]``, columns
wrench ``[Fx, Fy, Fz, Mx, My, Mz]``; units mm/N, 1/N, rad/(N·mm).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import platform
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from .cache import (SCHEMA_VERSION, Cache, cache_key, default_cache, is_key_prefix, key_material, key_of,
                    library_versions, solver_backend)
from .conventions import TWIST, UNITS, WRENCH
from .errors import CacheError, InputError, SolverError, nonfinite
from .jsonio import jsonable, write_text_atomic
from .linksurface import LinkSurface, link_surface
from .reference import block_options
from .shapes import family
from .spec import ITERATIVE_SOLVERS, LinkSpec, check_solver, load_link, with_overrides

logger = logging.getLogger(__name__)

#: ``progress(stage, fraction)``: stage name, fraction done in [0, 1] or ``None`` if unknown.
Progress = Callable[[str, "float | None"], None]

FRAME_DESCRIPTION = ("link frame: origin at the reference point (far joint centre), x along the link "
                     "from the clamped end; twist [dx,dy,dz,rx,ry,rz] = C [Fx,Fy,Fz,Mx,My,Mz]")


@dataclass(frozen=True, eq=False)
class FeaFields:
    """What only a fresh computation has: the mesh, the six displacement fields, the fit object."""

    mesh: Any        # linkfea.mesh.LinkMesh
    cases: Any       # linkfea.solve.LoadCases
    fit: Any         # linkfea.fit.Compliance


@dataclass(frozen=True, eq=False)
class LinkResult:
    """A characterised link.

    Attributes
    ----------
    spec
        The link definition (after overrides).
    compliance : (6, 6) ndarray
        Symmetrised compliance ``C`` (mm/N, 1/N, rad/(N·mm)), link frame.
    stiffness : (6, 6) ndarray
        ``inv(C)``.
    raw : (6, 6) ndarray
        ``C`` as fitted, before symmetrisation.
    quality
        ``fit_residual`` (max relative RMS), ``asymmetry`` (‖C−Cᵀ‖/‖C‖), ``min_eigenvalue``, ...
    mesh
        Mesh figures: ``nodes``, ``elements``, ``dofs``, ``size``, ``order``, ...
    timings
        Seconds per stage of this call (``mesh``, ``assemble``, ``constrain``,
        ``factorise``, ``solve``, ``fit``, ``total``; a hit has ``cache`` and ``total``).
    key
        The cache key.
    cached
        ``True`` if served from the cache.
    provenance
        Library versions, solver, host, date, and the timings of the original computation.
    frame
        Where the link frame sits (origin, axes, length, description).
    fields
        :class:`FeaFields` when computed in this call, else ``None``.
    surface
        :class:`linkfea.linksurface.LinkSurface` (outer surface and the six unit-load fields, for the
        report's pictures): computed, or read from the entry's ``surface.npz`` artifact on a hit;
        ``None`` for an entry written without one.
    """

    spec: LinkSpec
    compliance: np.ndarray
    stiffness: np.ndarray
    raw: np.ndarray
    quality: Mapping[str, Any]
    mesh: Mapping[str, Any]
    timings: Mapping[str, float]
    key: str
    cached: bool
    provenance: Mapping[str, Any]
    frame: Mapping[str, Any]
    fields: FeaFields | None = None
    surface: Any = None

    @classmethod
    def from_payload(cls, p: Mapping[str, Any], *, spec: LinkSpec | None = None,
                     timings: Mapping[str, float] | None = None) -> "LinkResult":
        """The result stored in a cache payload (:meth:`to_dict`); ``spec`` defaults to the recorded
        one (:meth:`linkfea.spec.LinkSpec.from_dict`)."""
        return cls(spec=LinkSpec.from_dict(p["spec"]) if spec is None else spec,
                   compliance=np.asarray(p["compliance"], dtype=float),
                   stiffness=np.asarray(p["stiffness"], dtype=float),
                   raw=np.asarray(p.get("compliance_raw", p["compliance"]), dtype=float),
                   quality=p.get("quality", {}), mesh=p.get("mesh", {}), timings=dict(timings or {}),
                   key=p["key"], cached=True, provenance=p.get("provenance", {}), frame=p.get("frame", {}))

    def to_dict(self) -> dict[str, Any]:
        """JSON-able result: ``compliance``, ``stiffness`` (6×6 lists), ``frame``, ``quality``, ``mesh``,
        ``timings``, ``spec``, ``provenance``, ``key``, ``cache``, ``schema``, ``units``."""
        return jsonable({
            "schema": SCHEMA_VERSION,
            "key": self.key,
            "cache": {"key": self.key, "hit": self.cached},
            "spec": self.spec.to_dict(),
            "compliance": self.compliance.tolist(),
            "stiffness": self.stiffness.tolist(),
            "compliance_raw": self.raw.tolist(),
            "units": {"rows": list(TWIST), "columns": list(WRENCH), "compliance": [list(r) for r in UNITS]},
            "frame": dict(self.frame),
            "quality": dict(self.quality),
            "mesh": dict(self.mesh),
            "timings": dict(self.timings),
            "provenance": dict(self.provenance),
        })

    def to_json(self, *, indent: int = 1) -> str:
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    def write_json(self, path: str | Path) -> None:
        """Write :meth:`to_json` to ``path`` (``"-"`` is not handled here: the CLI prints)."""
        write_text_atomic(Path(path), self.to_json() + "\n")

    def write_vtu(self, path: str | Path) -> None:
        """Write the mesh and the six unit-load displacement fields (``u_Fx`` ... ``u_Mz``, mm) for ParaView.

        Raises
        ------
        InputError
            The result came from the cache (no fields): characterise with ``keep_fields=True``.
        """
        if self.fields is None:
            raise InputError("no displacement fields in a cached result; characterise with keep_fields=True",
                             field="vtu")
        from .mesh import to_meshio  # lazy: the mesh stage (and meshio) only for a computed result

        u = np.asarray(self.fields.cases.displacements)
        data = {f"u_{name}": u[i] for i, name in enumerate(WRENCH)}
        m = to_meshio(self.fields.mesh, point_data=data)
        path = Path(path)
        tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
        m.write(tmp)
        tmp.replace(path)


def characterise(spec: LinkSpec | str | Path, *, size: float | None = None, order: int | None = None,
                 reference: str | None = None, stiffness_ratio: float | None = None,
                 block_thickness: float | None = None, max_dofs: int | None = None,
                 force: bool = False, solver: str = "auto", cache: Cache | str | Path | bool | None = None,
                 keep_fields: bool = False, progress: Progress | None = None) -> LinkResult:
    """The 6×6 compliance of a link, from the cache or by FEA (:meth:`Cache.get_or_compute`).

    Parameters
    ----------
    spec
        A :class:`LinkSpec` or the path of a link definition (``geometry/*.toml``).
    size, order, reference, stiffness_ratio, block_thickness, max_dofs
        Overrides of the file's ``[mesh]`` and ``[reference]`` settings (see
        :func:`linkfea.spec.with_overrides`).
    force
        Mesh even above the DOF limit.
    solver
        One of :data:`linkfea.spec.SOLVERS`.
    cache
        ``None``: the default cache (``$LINKFEA_CACHE`` or the per-user folder);
        a :class:`Cache` or a folder; ``False``: neither read nor write.
    keep_fields
        Always compute (the cache is written but not read), keeping the mesh and
        displacement fields in ``result.fields`` (for :meth:`LinkResult.write_vtu`).
    progress
        ``progress(stage, fraction)`` called as stages start and finish.

    Raises
    ------
    InputError, GeometryError, SolverError
        Bad input, unbuildable geometry, failed solve; nothing is cached then.

    Examples
    --------
    >>> res = characterise("geometry/box_300x20x10.toml", size=6.0, reference="rigid")  # doctest: +SKIP
    >>> res.compliance.shape  # doctest: +SKIP
    (6, 6)
    """
    t0 = time.perf_counter()
    spec, material, key = _keyed(spec, solver, size=size, order=order, reference=reference,
                                 stiffness_ratio=stiffness_ratio, block_thickness=block_thickness, max_dofs=max_dofs)
    store = _resolve_cache(cache)
    computed: list[LinkResult] = []

    def compute() -> dict[str, Any]:
        res = _compute(spec, key=key, force=force, solver=solver, progress=progress)
        bad = nonfinite({"compliance": res.compliance, "stiffness": res.stiffness, "quality": dict(res.quality)})
        if bad:  # never cached: raised before the cache writes (the bounds of linkfea.bounds make it unexpected)
            raise SolverError(f"{spec.source or spec.family}: the FEA gave a non-finite {bad}; not cached "
                              "(check the material, mesh and reference settings)")
        computed.append(dataclasses.replace(res, provenance={**res.provenance, "key_material": material}))
        return computed[0].to_dict()

    if store is None:
        compute()
    else:
        payload, hit = store.get_or_compute(key, compute, refresh=keep_fields, artifacts=lambda: _artifacts(computed[0]))
        if hit and nonfinite({k: payload.get(k) for k in ("compliance", "stiffness", "quality")}):
            raise CacheError(f"{spec.source or spec.family}: cache entry {key[:12]} holds a non-finite "
                             f"{nonfinite({k: payload.get(k) for k in ('compliance', 'stiffness', 'quality')})}: "
                             "corrupt; `linkfea cache verify` names it, `linkfea cache clear` removes it")
        if hit:
            logger.info("%s: served from the cache (%s)", spec.name, key[:12])
            elapsed = time.perf_counter() - t0
            res = LinkResult.from_payload(payload, spec=spec, timings={"cache": elapsed})
            res = dataclasses.replace(res, surface=_cached_surface(store, key))
            return dataclasses.replace(res, timings=dict(res.timings, total=time.perf_counter() - t0))
    result = computed[0]
    timings = dict(result.timings, total=time.perf_counter() - t0)
    return dataclasses.replace(result, timings=timings)


#: Name of the cache-entry artifact holding the :class:`~linkfea.linksurface.LinkSurface`.
SURFACE_ARTIFACT = "surface.npz"


def _artifacts(result: LinkResult) -> dict[str, bytes]:
    """The cache entry's extra files for a computed result: its surface, when it has one."""
    return {} if result.surface is None else {SURFACE_ARTIFACT: result.surface.to_bytes()}


def _cached_surface(store: Cache, key: str):
    """The entry's surface artifact, or ``None`` (an entry written before surfaces were stored)."""
    blob = store.artifact(key, SURFACE_ARTIFACT)
    if blob is None:
        return None
    try:
        return LinkSurface.from_bytes(blob)
    except (ValueError, KeyError, OSError) as exc:  # an unknown layout: no picture, not an error
        logger.warning("%s: surface artifact unreadable (%s)", key[:12], exc)
        return None


def _keyed(spec, solver: str, **overrides) -> tuple[LinkSpec, dict[str, Any], str]:
    """``(spec with overrides, key material, cache key)`` of :func:`characterise`'s result."""
    if not isinstance(spec, LinkSpec):
        spec = load_link(spec)
    spec = with_overrides(spec, **overrides)
    check_solver(solver)
    material = key_material(spec, solver=solver)
    return spec, material, key_of(material)


def is_cached(spec: LinkSpec | str | Path, *, solver: str = "auto", cache: Cache | str | Path | bool | None = None,
              **overrides) -> bool:
    """Whether :func:`characterise` with these arguments would be served from the cache (nothing is
    meshed or solved; ``overrides`` as there: ``size``, ``order``, ``reference``...)."""
    store = _resolve_cache(cache)
    return store is not None and store.get(_keyed(spec, solver, **overrides)[2]) is not None


def _resolve_cache(cache) -> Cache | None:
    if cache is False:
        return None
    if cache is None or cache is True:
        return default_cache()
    if isinstance(cache, Cache):
        return cache
    return default_cache(cache)


def _frame(spec: LinkSpec) -> dict[str, Any]:
    length = spec.params.get("length")
    return {"origin": [0.0, 0.0, 0.0], "axes": np.eye(3).tolist(), "length": length,
            "about": "reference point", "description": FRAME_DESCRIPTION}


def _compute(spec: LinkSpec, *, key: str, force: bool, solver: str, progress: Progress | None) -> LinkResult:
    # lazy: the FEA stages (gmsh, scipy.sparse, the solver backends); a cache hit imports none of them
    from .fit import compliance_from_cases
    from .mesh import generate
    from .solve import SolveOptions, check_memory, solve_unit_loads

    note = progress or (lambda stage, fraction: None)
    fam = family(spec.family, source=spec.source)
    block = block_options(fam, spec.params, spec.reference.model, spec.reference.block_thickness)
    opts = dataclasses.replace(spec.mesh, force=force)
    note("mesh", None)
    t = time.perf_counter()
    sopts = SolveOptions(reference=spec.reference.model, stiffness_ratio=spec.reference.stiffness_ratio,
                         solver=solver)
    mesh = generate(fam, dict(spec.params), opts, block=block, source=spec.source,
                    check_estimate=lambda dofs: check_memory(dofs, sopts, spec.mesh.order, source=spec.source))
    t_mesh = time.perf_counter() - t
    note("mesh", 1.0)
    logger.info("%s: %d nodes, %d elements, %d DOFs", spec.name, mesh.stats.get("nodes", len(mesh.nodes)),
                mesh.stats.get("elements", len(mesh.elements)), mesh.dofs)

    # linkfea.solve reports ``progress(stage)``; our contract is ``progress(stage, fraction)``.
    cases = solve_unit_loads(mesh, spec.material.E, spec.material.nu, sopts,
                             progress=lambda stage, fraction=None: note(stage, fraction),
                             laws=spec.region_laws() if spec.regions else None)
    note("fit", None)
    t = time.perf_counter()
    comp = compliance_from_cases(mesh, cases)
    t_fit = time.perf_counter() - t
    note("fit", 1.0)

    predicted = solver_backend(solver)
    if getattr(cases, "solver", predicted) not in (predicted, *ITERATIVE_SOLVERS):
        logger.warning("solver %s ran, the cache key assumed %s", cases.solver, predicted)
    timings = {"mesh": float(mesh.stats.get("seconds", t_mesh))}
    timings.update({k: float(v) for k, v in dict(cases.timings).items()})
    timings["fit"] = t_fit
    stats = dict(mesh.stats)
    stats.setdefault("nodes", len(mesh.nodes))
    stats.setdefault("elements", len(mesh.elements))
    stats.setdefault("dofs", mesh.dofs)
    stats["free_dofs"] = int(cases.dofs)
    prov = _provenance(solver, getattr(cases, "solver", predicted), timings)
    prov["iterations"] = int(getattr(cases, "iterations", 0))
    if getattr(cases, "choice", None):
        prov["solver_choice"] = jsonable(dict(cases.choice))
    residual = float(getattr(cases, "residual", float("nan")))
    if np.isfinite(residual):
        prov["solve_residual"] = residual
    C = np.asarray(comp.matrix, dtype=float)
    surface = link_surface(mesh, cases.displacements)
    return LinkResult(surface=surface, spec=spec, compliance=C, stiffness=np.asarray(comp.stiffness, dtype=float),
                      raw=np.asarray(comp.raw, dtype=float), quality=jsonable(dict(comp.quality)),
                      mesh=jsonable(stats), timings=timings, key=key, cached=False, provenance=prov,
                      frame=_frame(spec), fields=FeaFields(mesh=mesh, cases=cases, fit=comp))


def _provenance(requested: str, ran: str, timings: Mapping[str, float]) -> dict[str, Any]:
    return {
        "versions": library_versions(requested),
        "solver": ran,
        "host": platform.node(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "timings": dict(timings),
    }


def load_compliance(key_or_spec, *, cache: Cache | None = None, compute: bool = True):
    """``(C, frame, provenance)`` of a link, for the assembler.

    Parameters
    ----------
    key_or_spec
        A cache key (or a unique prefix of one), a :class:`linkfea.spec.LinkSpec`,
        or the path of a link definition file.
    cache
        The store (default :func:`default_cache`).
    compute
        For a spec or a path: characterise (and cache) it when it is not stored.

    Returns
    -------
    C : (6, 6) ndarray
        Symmetrised compliance in the link frame (mm/N, 1/N, rad/(N·mm)).
    frame : dict
        ``origin``, ``axes`` and the description of the link frame.
    provenance : dict
        Versions, host, date, key, mesh figures and quality.
    """
    cache = cache or default_cache()
    if isinstance(key_or_spec, str) and is_key_prefix(key_or_spec) and not Path(key_or_spec).exists():
        key = cache.find(key_or_spec)
        payload = cache.get(key)
        if payload is None:
            raise CacheError(f"cache entry {key[:12]} is corrupt and was removed; characterise the link again")
    else:
        spec = key_or_spec if isinstance(key_or_spec, LinkSpec) else load_link(key_or_spec)
        if compute:
            payload = characterise(spec, cache=cache).to_dict()
        else:
            payload = cache.get(cache_key(spec))
            if payload is None:
                raise CacheError(f"{spec.source or spec.family}: not in the cache {cache.root}")
    prov = dict(payload.get("provenance", {}))
    prov.update(key=payload["key"], mesh=payload.get("mesh"), quality=payload.get("quality"))
    return np.asarray(payload["compliance"], dtype=float), dict(payload["frame"]), prov
