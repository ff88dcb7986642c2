"""Link definitions: a ``geometry/*.toml`` file read into a frozen :class:`LinkSpec`.

File format (one table per section; every key outside these is refused)::

    [link]                 # required
    family = "box"         # a registered family (linkfea.shapes), then its parameters, mm
    length = 300.0
    width = 20.0
    height = 10.0

    [material]             # required: a name from data/materials.toml ...
    name = "steel"         # ... or E = 210000.0 and nu = 0.3 (MPa), or model = "orthotropic" and
                           # its constants (linkfea.materials); axes = "link" (default),
                           # "cylindrical" or [[a1], [a2]] (material axes 1, 2 in the link frame)
    [material.fittings]    # optional, per material region of the family (linkfea.shapes.region_names):
    name = "aluminium_7075"  # the same keys; regions without a table take [material]

    [mesh]                 # required
    size = 3.0             # target element size, mm, > 0
    order = 2              # 1 or 2 (default 2)
    max_dofs = 1500000     # optional: refuse larger meshes unless forced
    tolerance = 0.005      # optional: refine until the estimated FEA error is below it
                           # (relative, or "0.5%"; linkfea.convergence); not part of the key

    [reference]            # optional
    model = "block"        # "block" (default), "rigid" or "distributing"
    stiffness_ratio = 1e4  # block modulus / link modulus (block model only)
    block_thickness = 10.0 # mm (block model only; default from the family)

:meth:`LinkSpec.canonical` is the part of a spec that changes the computed
compliance (family, parameters, E and nu or every region's material and axes, mesh size/order/algorithm, the reference
model and, for ``block``, its ratio and thickness); it is what the cache hashes.
Command-line overrides go through :func:`with_overrides`, validated like the file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

from .bounds import LENGTH_MAX, LENGTH_MIN, MAX_DOFS_LIMIT
from .errors import InputError, check_number
from .materials import (MODELS, Material, RegionLaw, axes_matrix, load_materials,
                        material_by_name, material_from_table)
from .reference import (DEFAULT_REFERENCE, DEFAULT_STIFFNESS_RATIO, FALLBACK_BLOCK_THICKNESS,
                        check_block_thickness, check_model, check_stiffness_ratio, default_block_thickness)
from .shapes import check_params, families, family as get_family, region_names
from .tomlio import read_toml

logger = logging.getLogger(__name__)

#: Default DOF limit of a mesh (refused above unless forced).
DEFAULT_MAX_DOFS = 1_500_000
#: Element orders: 1 (tet4) or 2 (tet10, the default; P1 is far too stiff for this use).
ORDERS = (1, 2)
DEFAULT_ORDER = 2
#: gmsh 3-D mesh algorithms by name (value: gmsh's ``Mesh.Algorithm3D`` number); HXT is the default.
ALGORITHMS = {"hxt": 10, "delaunay": 1, "frontal": 4, "mmg3d": 7}
DEFAULT_ALGORITHM = "hxt"
#: Most uniform refinements of a mesh (each multiplies the elements by 8).
MAX_REFINE = 4
#: Elements per full circle on curved edges of a plain mesh (fewest 3).
DEFAULT_CURVATURE = 12
#: Direct sparse backends of the solve stage, fastest first: (name, the module it imports, the
#: distribution whose version enters the cache key).  Defined here, with the other choices, so that
#: the cache can check and key a solver without importing the solve stage.
DIRECT_BACKENDS = (("pardiso", "pypardiso", "pypardiso"), ("cholmod", "sksparse", "scikit-sparse"),
                   ("scipy", "scipy", "scipy"))
#: Iterative solvers (block CG, :mod:`linkfea.solve.multigrid`): ``"pmg"`` (P1 coarse level) and
#: ``"amg"`` (smoothed-aggregation coarse level with the rigid-body modes, pyamg).
ITERATIVE_SOLVERS = ("pmg", "amg")
#: Solver choices: ``"auto"``, the direct backends, and the iterative solvers.
SOLVERS = ("auto",) + tuple(name for name, _, _ in DIRECT_BACKENDS) + ITERATIVE_SOLVERS
#: The distribution behind each solver (its version enters the cache key).
SOLVER_DISTRIBUTIONS = {name: dist for name, _, dist in DIRECT_BACKENDS} | {"pmg": "numba", "amg": "pyamg"}

_SECTIONS = ("link", "material", "mesh", "reference")
_MATERIAL_KEYS = ("name", "E", "nu", "model", "E1", "E2", "E3", "nu12", "nu13", "nu23", "G12", "G13", "G23",
                  "ply", "winding_angle", "density", "axes")
_MESH_KEYS = ("size", "order", "max_dofs", "algorithm", "tolerance")
_REFERENCE_KEYS = ("model", "stiffness_ratio", "block_thickness")


@dataclass(frozen=True)
class MeshOptions:
    """How to mesh a link (the ``[mesh]`` section; checked by :func:`check_mesh_options`).

    Parameters
    ----------
    size
        Target element size, mm (gmsh ``Mesh.MeshSizeMax``), > 0.
    order
        Element order, one of :data:`ORDERS`.
    max_dofs
        Refuse a mesh with more displacement DOFs than this unless ``force``.
    force
        Mesh even beyond ``max_dofs`` (a run-time choice: not part of a file or the cache key).
    algorithm
        gmsh 3-D algorithm, a key of :data:`ALGORITHMS`.
    tolerance
        Relative tolerance on the estimated discretisation error (:func:`check_tolerance`), or
        ``None``: mesh at ``size`` only (see :mod:`linkfea.convergence`); not part of the cache key.
    refine
        Uniform refinements of the mesh made at ``size`` (each splits every tetrahedron into 8,
        new boundary nodes on the CAD surfaces): the nested levels of :mod:`linkfea.convergence`;
        0 to :data:`MAX_REFINE`.  Part of the cache key when > 0.
    curvature
        Elements per full circle on curved edges (gmsh ``Mesh.MeshSizeFromCurvature``), 3 to
        :data:`DEFAULT_CURVATURE`; a nested ladder's coarse base mesh uses fewer (its refinements
        restore them).  Part of the cache key when not the default.
    """

    size: float
    order: int = DEFAULT_ORDER
    max_dofs: int = DEFAULT_MAX_DOFS
    force: bool = False
    algorithm: str = DEFAULT_ALGORITHM
    tolerance: float | None = None
    refine: int = 0
    curvature: int = 12


@dataclass(frozen=True)
class ReferenceSpec:
    """The reference body: model, and for ``block`` its modulus ratio and thickness (mm)."""

    model: str = DEFAULT_REFERENCE
    stiffness_ratio: float = DEFAULT_STIFFNESS_RATIO
    block_thickness: float = FALLBACK_BLOCK_THICKNESS


@dataclass(frozen=True)
class LinkSpec:
    """A validated link definition.

    Attributes
    ----------
    family
        Family name (:mod:`linkfea.shapes`).
    params
        The family's parameters with defaults filled in (read-only mapping), mm.
    material
        The link's material (with ``regions``: that of its first region), E (MPa) and nu.
    mesh
        Mesh options.
    reference
        Reference-body model and its settings.
    source
        The file it came from (``None`` if built in code); not part of equality or the key.
    regions
        Empty for one isotropic material everywhere; else every material region of the family
        (:func:`linkfea.shapes.region_names`) -> its :class:`linkfea.materials.RegionLaw`.
    """

    family: str
    params: Mapping[str, Any]
    material: Material
    mesh: MeshOptions
    reference: ReferenceSpec = ReferenceSpec()
    source: str | None = field(default=None, compare=False)
    regions: Mapping[str, RegionLaw] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))
        object.__setattr__(self, "regions", MappingProxyType(dict(self.regions)))

    def region_laws(self) -> dict[str, RegionLaw]:
        """Every material region -> its law (one ``RegionLaw(material)`` per region without ``regions``)."""
        if self.regions:
            return dict(self.regions)
        return {n: RegionLaw(self.material) for n in region_names(get_family(self.family), self.params)}

    def __hash__(self) -> int:
        return hash(self.canonical_json())

    @property
    def name(self) -> str:
        """A short name: the file's stem, else the family."""
        return Path(self.source).stem if self.source else self.family

    def canonical(self) -> dict[str, Any]:
        """The result-determining content, as plain JSON-able data (what the cache hashes)."""
        ref: dict[str, Any] = {"model": self.reference.model}
        if self.reference.model == "block":
            ref["stiffness_ratio"] = float(self.reference.stiffness_ratio)
            ref["block_thickness"] = float(self.reference.block_thickness)
        return {
            "family": self.family,
            "params": _canonical_params(self.family, self.params),
            "material": ({"E": float(self.material.E), "nu": float(self.material.nu)} if not self.regions
                         else {"regions": {k: v.canonical() for k, v in sorted(self.regions.items())}}),
            "mesh": {"size": float(self.mesh.size), "order": int(self.mesh.order),
                     "algorithm": self.mesh.algorithm,
                     **({"refine": int(self.mesh.refine)} if self.mesh.refine else {}),
                     **({"curvature": int(self.mesh.curvature)}
                        if self.mesh.curvature != DEFAULT_CURVATURE else {})},
            "reference": ref,
        }

    def canonical_json(self) -> str:
        """:meth:`canonical` as compact JSON with sorted keys (floats in round-trip repr)."""
        return canonical_json(self.canonical())

    def to_dict(self) -> dict[str, Any]:
        """Everything, for reports: :meth:`canonical` plus material name, DOF limit and source."""
        d = self.canonical()
        d["params"] = {k: self.params[k] for k in sorted(self.params)}  # as given (paths absolute)
        if self.regions:
            d["material"] = {"regions": {k: v.to_dict() for k, v in self.regions.items()}}  # family order
        else:
            d["material"]["name"] = self.material.name
            if self.material.density is not None:  # t/mm³; for masses, not a compliance input
                d["material"]["density"] = self.material.density
        d["mesh"]["max_dofs"] = self.mesh.max_dofs
        if self.mesh.tolerance is not None:
            d["mesh"]["tolerance"] = self.mesh.tolerance
        d["reference"] = dataclasses.asdict(self.reference)
        d["source"] = self.source
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "LinkSpec":
        """The spec recorded by :meth:`to_dict` (e.g. in a cache payload), as stored: not
        re-validated, since its files may live elsewhere now (for display and provenance)."""
        mesh_keys = {f.name for f in dataclasses.fields(MeshOptions)} - {"force"}
        ref_keys = {f.name for f in dataclasses.fields(ReferenceSpec)}
        m = d["material"]
        regions = {k: RegionLaw.from_dict(v) for k, v in m.get("regions", {}).items()}
        material = next(iter(regions.values())).material if regions else Material(m["E"], m["nu"], m.get("name"), m.get("density"))
        return cls(family=d["family"], params=d.get("params", {}), material=material, regions=regions,
                   mesh=MeshOptions(**{k: v for k, v in d["mesh"].items() if k in mesh_keys}),
                   reference=ReferenceSpec(**{k: v for k, v in d.get("reference", {}).items() if k in ref_keys}),
                   source=d.get("source"))


def _canonical_params(family: str, params: Mapping[str, Any]) -> dict[str, Any]:
    """Parameters as hashed: a ``"path"`` parameter by its file name and content sha256 (not its
    absolute location, so the key is the same on every machine and changes with the file)."""
    kinds = {k: getattr(p, "kind", "float") for k, p in get_family(family).PARAMETERS.items()}
    out = {}
    for k in sorted(params):
        v = params[k]
        if kinds.get(k) == "path" and isinstance(v, str):
            v = {"name": Path(v).name, "sha256": _file_sha256(v)}
        out[k] = v
    return out


def _file_sha256(path: str) -> str | None:
    try:
        with open(path, "rb") as fh:
            return hashlib.sha256(fh.read()).hexdigest()
    except OSError:
        return None


def canonical_json(obj: Any) -> str:
    """Deterministic JSON: sorted keys, no whitespace, non-finite numbers refused."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False, ensure_ascii=True)


def load_link(path: str | Path, **overrides) -> LinkSpec:
    """Read and validate a link definition file; apply :func:`with_overrides`.

    Raises
    ------
    InputError
        Missing file, malformed TOML (with line), unknown section/key/family/material,
        bad values: one line naming the file, the field, the value and what is allowed.
    """
    src = str(path)
    data = read_toml(path)
    spec = spec_from_dict(data, source=src)
    return with_overrides(spec, **overrides)


def spec_from_dict(data: Mapping[str, Any], *, source: str | None = None) -> LinkSpec:
    """Validate parsed TOML content (the sections of the file format) into a :class:`LinkSpec`."""
    _check_keys(data, _SECTIONS, "", source, what="section")
    for sec in ("link", "material", "mesh"):
        if sec not in data:
            raise InputError(f"missing section [{sec}]", source=source, field=sec)
    for sec in _SECTIONS:
        if sec in data and not isinstance(data[sec], Mapping):
            raise InputError(f"{data[sec]!r}: must be a table [{sec}]", source=source, field=sec)

    link = dict(data["link"])
    fam_name = link.pop("family", None)
    if fam_name is None:
        raise InputError(f"missing; valid families: {', '.join(sorted(families()))}",
                         source=source, field="link.family")
    if not isinstance(fam_name, str):
        raise InputError(f"{fam_name!r}: must be a family name (string)", source=source, field="link.family")
    fam = get_family(fam_name, source=source)
    params = check_params(fam, link, source=source)

    material, regions = _materials(data["material"], region_names(fam, params), source)
    mesh = _mesh(data["mesh"], source)
    reference = _reference(data.get("reference", {}), fam, params, source)
    return LinkSpec(family=fam_name, params=params, material=material, mesh=mesh,
                    reference=reference, source=source, regions=regions)


def with_overrides(spec: LinkSpec, *, size: float | None = None, order: int | None = None,
                   reference: str | None = None, stiffness_ratio: float | None = None,
                   block_thickness: float | None = None, max_dofs: int | None = None,
                   algorithm: str | None = None, tolerance: float | str | None = None,
                   refine: int | None = None, curvature: int | None = None,
                   source: str = "command line") -> LinkSpec:
    """A copy of ``spec`` with the given settings replaced (``None`` keeps the file's value).

    Values are validated exactly as in the file; the error names the option, e.g.
    ``command line: mesh.size: -1.0: must be a number > 0 (mm)``.
    """
    mesh = {"size": spec.mesh.size, "order": spec.mesh.order, "max_dofs": spec.mesh.max_dofs,
            "algorithm": spec.mesh.algorithm, "tolerance": spec.mesh.tolerance, "refine": spec.mesh.refine,
            "curvature": spec.mesh.curvature}
    for k, v in (("size", size), ("order", order), ("max_dofs", max_dofs), ("algorithm", algorithm),
                 ("tolerance", tolerance), ("refine", refine), ("curvature", curvature)):
        if v is not None:
            mesh[k] = v
    ref = dataclasses.asdict(spec.reference)
    for k, v in (("model", reference), ("stiffness_ratio", stiffness_ratio),
                 ("block_thickness", block_thickness)):
        if v is not None:
            ref[k] = v
    if mesh == {"size": spec.mesh.size, "order": spec.mesh.order, "max_dofs": spec.mesh.max_dofs,
                "algorithm": spec.mesh.algorithm, "tolerance": spec.mesh.tolerance,
                "refine": spec.mesh.refine, "curvature": spec.mesh.curvature} and ref == dataclasses.asdict(spec.reference):
        return spec
    fam = get_family(spec.family)
    nested = {"refine": mesh.pop("refine"), "curvature": mesh.pop("curvature")}  # not file keys: the ladder's
    return dataclasses.replace(spec, mesh=check_mesh_options(dataclasses.replace(_mesh(mesh, source), **nested),
                                                             source=source),
                               reference=_reference(ref, fam, spec.params, source))


# -- sections -------------------------------------------------------------------------------------

def _check_keys(table: Mapping, allowed, prefix: str, source, *, what: str = "key") -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        where = f"{prefix}.{unknown[0]}" if prefix else unknown[0]
        raise InputError(f"unknown {what} {unknown[0]!r}; valid {what}s: {', '.join(allowed)}",
                         source=source, field=where)


def _materials(sec: Mapping, names: tuple[str, ...], source) -> tuple[Material, dict[str, RegionLaw]]:
    """The ``[material]`` section: the default material and, unless it is one isotropic material
    everywhere, every region's :class:`RegionLaw`."""
    tables = {k: v for k, v in sec.items() if isinstance(v, Mapping)}
    top = {k: v for k, v in sec.items() if k not in tables}
    for k in tables:
        if k not in names:
            raise InputError(f"unknown region {k!r}; valid regions of this link: {', '.join(names)}",
                             source=source, field=f"material.{k}")
    default = _law(top, source, "material") if top or not tables else None
    laws = {}
    for n in names:
        if n in tables:
            laws[n] = _law(tables[n], source, f"material.{n}")
        elif default is not None:
            laws[n] = default
        else:
            raise InputError(f"missing; region {n!r} has no material: give [material.{n}] or a [material] "
                             "default", source=source, field=f"material.{n}")
    first = laws[names[0]]
    if not tables and first.isotropic:
        return first.material, {}
    return first.material, laws


def _law(sec: Mapping, source, prefix: str) -> RegionLaw:
    _check_keys(sec, _MATERIAL_KEYS, prefix, source)
    axes = axes_matrix(sec.get("axes", "link"), source=source, field=f"{prefix}.axes")
    mat = _material({k: v for k, v in sec.items() if k != "axes"}, source, prefix)
    return RegionLaw(mat, axes if isinstance(axes, str) else tuple(tuple(float(x) for x in r) for r in axes))


def _material(sec: Mapping, source, prefix: str = "material") -> Material:
    if "name" in sec:
        if set(sec) - {"name", "density"}:
            other = sorted(set(sec) - {"name", "density"})[0]
            raise InputError(f"give either name or the constants ({other}), not both", source=source,
                             field=f"{prefix}.{other}")
        m = material_by_name(sec["name"], source=source, field=f"{prefix}.name")
        return m
    if sec.get("model", "isotropic") == "isotropic" and ("E" not in sec or "nu" not in sec):
        missing = "E" if "E" not in sec else "nu"
        raise InputError(f"missing; give name (one of {', '.join(sorted(load_materials()))}) "
                         f"or both E (MPa) and nu, or model = one of {', '.join(MODELS)} and its constants",
                         source=source, field=f"{prefix}.{missing}")
    return material_from_table(sec, source=source, prefix=prefix)


def _mesh(sec: Mapping, source) -> MeshOptions:
    _check_keys(sec, _MESH_KEYS, "mesh", source)
    if "size" not in sec:
        raise InputError("missing; target element size, mm (> 0)", source=source, field="mesh.size")
    return check_mesh_options(MeshOptions(size=sec["size"], order=sec.get("order", DEFAULT_ORDER),
                                          max_dofs=sec.get("max_dofs", DEFAULT_MAX_DOFS),
                                          algorithm=sec.get("algorithm", DEFAULT_ALGORITHM),
                                          tolerance=sec.get("tolerance")), source=source)


def check_size(v, *, source: str | None = None, field: str = "mesh.size") -> float:
    """The target element size (mm) as a float in [``LENGTH_MIN``, ``LENGTH_MAX``], else :class:`InputError`.

    The bound keeps the DOF estimate finite (:func:`linkfea.mesh.estimate_dofs`, ``V / size³``); the
    estimate then refuses a mesh above ``max_dofs`` before gmsh meshes."""
    return check_number(v, source=source, field=field, unit=" (mm)", minimum=LENGTH_MIN, exclusive=False,
                        maximum=LENGTH_MAX)


def check_order(v, *, source: str | None = None, field: str = "mesh.order") -> int:
    """The element order, one of :data:`ORDERS`, else :class:`InputError`."""
    if isinstance(v, bool) or v not in ORDERS:
        raise InputError(f"{v!r}: must be {' or '.join(map(str, ORDERS))}", source=source, field=field)
    return int(v)


def check_max_dofs(v, *, source: str | None = None, field: str = "mesh.max_dofs") -> int:
    """The DOF limit as a whole number in 1 .. ``MAX_DOFS_LIMIT``, else :class:`InputError`."""
    return check_number(v, source=source, field=field, integer=True, maximum=MAX_DOFS_LIMIT)


def check_algorithm(v, *, source: str | None = None, field: str = "mesh.algorithm") -> str:
    """A key of :data:`ALGORITHMS`, else :class:`InputError`."""
    if not isinstance(v, str) or v not in ALGORITHMS:
        raise InputError(f"{v!r}: must be one of {', '.join(ALGORITHMS)}", source=source, field=field)
    return v


def check_solver(v, *, source: str | None = None, field: str = "solver") -> str:
    """One of :data:`SOLVERS`, else :class:`InputError`."""
    if not isinstance(v, str) or v not in SOLVERS:
        raise InputError(f"{v!r}: must be one of {', '.join(SOLVERS)}", source=source, field=field)
    return v


def check_tolerance(value: Any, *, source: str | None = None, field: str = "mesh.tolerance") -> float:
    """A relative tolerance on the estimated discretisation error, from ``0.005``, ``"0.005"`` or
    ``"0.5%"``: a float in (0, 1), else :class:`InputError`.

    >>> check_tolerance("0.5%"), check_tolerance(0.005), check_tolerance("1e-3")
    (0.005, 0.005, 0.001)
    """
    allowed = "a relative tolerance > 0 and < 1, e.g. 0.005 or 0.5%"
    raw = value
    if isinstance(value, bool):
        raise InputError(f"{raw!r}: must be {allowed}", source=source, field=field)
    if isinstance(value, str):
        text = value.strip()[:64]
        pct = text.endswith("%")
        try:
            value = float(text[:-1] if pct else text)
        except ValueError:
            raise InputError(f"{raw!r}: must be {allowed}", source=source, field=field) from None
        if pct:
            value = value / 100.0
    if (not isinstance(value, (int, float)) or isinstance(value, int) and abs(value) > 1
            or not math.isfinite(value) or not 0.0 < value < 1.0):
        raise InputError(f"{raw!r}: must be {allowed}", source=source, field=field)
    return float(value)


def check_mesh_options(options: MeshOptions, *, source: str | None = None) -> MeshOptions:
    """``options`` with every field checked (and numbers normalised), else :class:`InputError`."""
    tol = options.tolerance
    return dataclasses.replace(options, size=check_size(options.size, source=source),
                               order=check_order(options.order, source=source),
                               max_dofs=check_max_dofs(options.max_dofs, source=source),
                               algorithm=check_algorithm(options.algorithm, source=source),
                               tolerance=None if tol is None else check_tolerance(tol, source=source),
                               refine=check_refine(options.refine, source=source),
                               curvature=check_number(options.curvature, source=source, field="mesh.curvature",
                                                      integer=True, minimum=3, exclusive=False,
                                                      maximum=DEFAULT_CURVATURE))


def check_refine(v, *, source: str | None = None, field: str = "mesh.refine") -> int:
    """The number of uniform refinements, an integer 0 to :data:`MAX_REFINE`, else :class:`InputError`."""
    return check_number(v, source=source, field=field, integer=True, minimum=0, exclusive=False,
                        maximum=MAX_REFINE)


def _reference(sec: Mapping, fam, params: Mapping, source) -> ReferenceSpec:
    _check_keys(sec, _REFERENCE_KEYS, "reference", source)
    model = check_model(sec.get("model", DEFAULT_REFERENCE), source=source)
    ratio = check_stiffness_ratio(sec.get("stiffness_ratio", DEFAULT_STIFFNESS_RATIO), source=source)
    if "block_thickness" in sec:
        thick = check_block_thickness(sec["block_thickness"], source=source)
    else:
        thick = default_block_thickness(fam, params)
    return ReferenceSpec(model=model, stiffness_ratio=ratio, block_thickness=thick)
