"""Link definitions: a ``geometry/*.toml`` file read into a frozen :class:`LinkSpec`.

File format (one table per section; every key outside these is refused)::

    [link]                 # required
    family = "box"         # a registered family (linkfea.shapes), then its parameters, mm
    length = 300.0
    width = 20.0
    height = 10.0

    [material]             # required: a name from data/materials.toml ...
    name = "steel"         # ... or E = 210000.0 and nu = 0.3 (MPa)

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
compliance (family, parameters, E and nu, mesh size/order/algorithm, the reference
model and, for ``block``, its ratio and thickness); it is what the cache hashes.
Command-line overrides go through :func:`with_overrides`, validated like the file.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

from .errors import InputError
from .materials import Material, check_material, material_by_name

logger = logging.getLogger(__name__)

#: Reference-body models (the same names as :data:`linkfea.solve.REFERENCE_MODELS`).
REFERENCE_MODELS = ("block", "rigid", "distributing")
#: Default modulus ratio of the pseudo-rigid block to the link: the value of
#: :data:`linkfea.solve.DEFAULT_STIFFNESS_RATIO` (justified there by the block → rigid test;
#: the safe window is 1e3–1e4, conditioning spoils 1e6 and above), repeated here so that
#: reading a spec does not import the solver (tests/test_spec.py checks they agree).
DEFAULT_STIFFNESS_RATIO = 1.0e4
#: Block thickness when the family gives no ``default_block_thickness(params)``, mm.
FALLBACK_BLOCK_THICKNESS = 10.0
#: Solver choices (the same names as :data:`linkfea.solve.SOLVERS`, repeated so that reading a
#: spec does not import the solver; tests/test_spec.py checks they agree).
SOLVERS = ("auto", "pardiso", "cholmod", "scipy", "pmg")
#: Default DOF limit of a mesh (refused above unless forced).
DEFAULT_MAX_DOFS = 1_500_000
#: Default 3-D mesh algorithm (gmsh's HXT), and the allowed ones (as :class:`linkfea.mesh.MeshOptions`).
DEFAULT_ALGORITHM = "hxt"
ALGORITHMS = ("hxt", "delaunay", "frontal", "mmg3d")

_SECTIONS = ("link", "material", "mesh", "reference")
_MATERIAL_KEYS = ("name", "E", "nu")
_MESH_KEYS = ("size", "order", "max_dofs", "algorithm", "tolerance")
_REFERENCE_KEYS = ("model", "stiffness_ratio", "block_thickness")


@dataclass(frozen=True)
class MeshSpec:
    """Mesh options of a link: target size (mm), element order, DOF limit, 3-D algorithm, and the
    relative tolerance on the estimated discretisation error (``None``: mesh at ``size`` only;
    see :mod:`linkfea.convergence`)."""

    size: float
    order: int = 2
    max_dofs: int = DEFAULT_MAX_DOFS
    algorithm: str = DEFAULT_ALGORITHM
    tolerance: float | None = None


@dataclass(frozen=True)
class ReferenceSpec:
    """The reference body: model, and for ``block`` its modulus ratio and thickness (mm)."""

    model: str = "block"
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
        E (MPa) and nu.
    mesh
        Mesh options.
    reference
        Reference-body model and its settings.
    source
        The file it came from (``None`` if built in code); not part of equality or the key.
    """

    family: str
    params: Mapping[str, Any]
    material: Material
    mesh: MeshSpec
    reference: ReferenceSpec = ReferenceSpec()
    source: str | None = field(default=None, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))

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
            "material": {"E": float(self.material.E), "nu": float(self.material.nu)},
            "mesh": {"size": float(self.mesh.size), "order": int(self.mesh.order),
                     "algorithm": self.mesh.algorithm},
            "reference": ref,
        }

    def canonical_json(self) -> str:
        """:meth:`canonical` as compact JSON with sorted keys (floats in round-trip repr)."""
        return canonical_json(self.canonical())

    def to_dict(self) -> dict[str, Any]:
        """Everything, for reports: :meth:`canonical` plus material name, DOF limit and source."""
        d = self.canonical()
        d["params"] = {k: self.params[k] for k in sorted(self.params)}  # as given (paths absolute)
        d["material"]["name"] = self.material.name
        d["mesh"]["max_dofs"] = self.mesh.max_dofs
        if self.mesh.tolerance is not None:
            d["mesh"]["tolerance"] = self.mesh.tolerance
        d["reference"] = dataclasses.asdict(self.reference)
        d["source"] = self.source
        return d


def _canonical_params(family: str, params: Mapping[str, Any]) -> dict[str, Any]:
    """Parameters as hashed: a ``"path"`` parameter by its file name and content sha256 (not its
    absolute location, so the key is the same on every machine and changes with the file)."""
    from .shapes import family as get_family

    kinds = {k: getattr(p, "kind", "float") for k, p in get_family(family).PARAMETERS.items()}
    out = {}
    for k in sorted(params):
        v = params[k]
        if kinds.get(k) == "path" and isinstance(v, str):
            v = {"name": Path(v).name, "sha256": _file_sha256(v)}
        out[k] = v
    return out


def _file_sha256(path: str) -> str | None:
    import hashlib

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
    from .tomlio import read_toml

    src = str(path)
    data = read_toml(path)
    spec = spec_from_dict(data, source=src)
    return with_overrides(spec, **overrides)


def spec_from_dict(data: Mapping[str, Any], *, source: str | None = None) -> LinkSpec:
    """Validate parsed TOML content (the sections of the file format) into a :class:`LinkSpec`."""
    from .shapes import check_params, family as get_family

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
        from .shapes import families

        raise InputError(f"missing; valid families: {', '.join(sorted(families()))}",
                         source=source, field="link.family")
    if not isinstance(fam_name, str):
        raise InputError(f"{fam_name!r}: must be a family name (string)", source=source, field="link.family")
    fam = get_family(fam_name, source=source)
    params = check_params(fam, link, source=source)

    material = _material(data["material"], source)
    mesh = _mesh(data["mesh"], source)
    reference = _reference(data.get("reference", {}), fam, params, source)
    return LinkSpec(family=fam_name, params=params, material=material, mesh=mesh,
                    reference=reference, source=source)


def with_overrides(spec: LinkSpec, *, size: float | None = None, order: int | None = None,
                   reference: str | None = None, stiffness_ratio: float | None = None,
                   block_thickness: float | None = None, max_dofs: int | None = None,
                   algorithm: str | None = None, tolerance: float | str | None = None,
                   source: str = "command line") -> LinkSpec:
    """A copy of ``spec`` with the given settings replaced (``None`` keeps the file's value).

    Values are validated exactly as in the file; the error names the option, e.g.
    ``command line: mesh.size: -1.0: must be a number > 0 (mm)``.
    """
    mesh = {"size": spec.mesh.size, "order": spec.mesh.order, "max_dofs": spec.mesh.max_dofs,
            "algorithm": spec.mesh.algorithm, "tolerance": spec.mesh.tolerance}
    for k, v in (("size", size), ("order", order), ("max_dofs", max_dofs), ("algorithm", algorithm),
                 ("tolerance", tolerance)):
        if v is not None:
            mesh[k] = v
    ref = dataclasses.asdict(spec.reference)
    for k, v in (("model", reference), ("stiffness_ratio", stiffness_ratio),
                 ("block_thickness", block_thickness)):
        if v is not None:
            ref[k] = v
    if mesh == {"size": spec.mesh.size, "order": spec.mesh.order, "max_dofs": spec.mesh.max_dofs,
                "algorithm": spec.mesh.algorithm, "tolerance": spec.mesh.tolerance} and ref == dataclasses.asdict(spec.reference):
        return spec
    from .shapes import family as get_family

    fam = get_family(spec.family)
    return dataclasses.replace(spec, mesh=_mesh(mesh, source), reference=_reference(ref, fam, spec.params, source))


# -- sections -------------------------------------------------------------------------------------

def _check_keys(table: Mapping, allowed, prefix: str, source, *, what: str = "key") -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        where = f"{prefix}.{unknown[0]}" if prefix else unknown[0]
        raise InputError(f"unknown {what} {unknown[0]!r}; valid {what}s: {', '.join(allowed)}",
                         source=source, field=where)


def _number(v, where: str, source, *, minimum: float = 0.0, unit: str = "", integer: bool = False):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"{v!r}: must be a number > {minimum:g}{unit}", source=source, field=where)
    if not math.isfinite(v):
        raise InputError(f"{v!r}: must be a finite number > {minimum:g}{unit}", source=source, field=where)
    if integer and int(v) != v:
        raise InputError(f"{v!r}: must be a whole number", source=source, field=where)
    if v <= minimum:
        raise InputError(f"{v!r}: must be > {minimum:g}{unit}", source=source, field=where)
    return int(v) if integer else float(v)


def _material(sec: Mapping, source) -> Material:
    _check_keys(sec, _MATERIAL_KEYS, "material", source)
    if "name" in sec:
        if "E" in sec or "nu" in sec:
            raise InputError("give either name or E and nu, not both", source=source, field="material")
        return material_by_name(sec["name"], source=source)
    if "E" not in sec or "nu" not in sec:
        from .materials import load_materials

        missing = "E" if "E" not in sec else "nu"
        raise InputError(f"missing; give name (one of {', '.join(sorted(load_materials()))}) "
                         "or both E (MPa) and nu", source=source, field=f"material.{missing}")
    return check_material(sec["E"], sec["nu"], source=source)


def _mesh(sec: Mapping, source) -> MeshSpec:
    _check_keys(sec, _MESH_KEYS, "mesh", source)
    if "size" not in sec:
        raise InputError("missing; target element size, mm (> 0)", source=source, field="mesh.size")
    size = _number(sec["size"], "mesh.size", source, unit=" (mm)")
    order = sec.get("order", 2)
    if isinstance(order, bool) or order not in (1, 2):
        raise InputError(f"{order!r}: must be 1 or 2", source=source, field="mesh.order")
    max_dofs = _number(sec.get("max_dofs", DEFAULT_MAX_DOFS), "mesh.max_dofs", source, integer=True)
    algorithm = sec.get("algorithm", DEFAULT_ALGORITHM)
    allowed = ALGORITHMS
    if algorithm not in allowed:
        raise InputError(f"{algorithm!r}: must be one of {', '.join(allowed)}", source=source,
                         field="mesh.algorithm")
    tolerance = sec.get("tolerance")
    if tolerance is not None:
        from .convergence import parse_tolerance

        tolerance = parse_tolerance(tolerance, field="mesh.tolerance", source=source)
    return MeshSpec(size=size, order=int(order), max_dofs=max_dofs, algorithm=algorithm, tolerance=tolerance)


def _reference(sec: Mapping, fam, params: Mapping, source) -> ReferenceSpec:
    _check_keys(sec, _REFERENCE_KEYS, "reference", source)
    model = sec.get("model", "block")
    if model not in REFERENCE_MODELS:
        raise InputError(f"{model!r}: must be one of {', '.join(REFERENCE_MODELS)}", source=source,
                         field="reference.model")
    ratio = _number(sec.get("stiffness_ratio", DEFAULT_STIFFNESS_RATIO), "reference.stiffness_ratio",
                    source, unit=" (block modulus / link modulus)")
    if "block_thickness" in sec:
        thick = _number(sec["block_thickness"], "reference.block_thickness", source, unit=" (mm)")
    else:
        thick = default_block_thickness(fam, params)
    return ReferenceSpec(model=model, stiffness_ratio=ratio, block_thickness=thick)


def default_block_thickness(fam, params: Mapping) -> float:
    """Block thickness, mm: the family's ``default_block_thickness(params)`` if it has one, else half
    the smallest of ``width``, ``height``, ``outer_diameter`` among the parameters, else
    :data:`FALLBACK_BLOCK_THICKNESS` (the rule of :func:`linkfea.mesh.block_for`)."""
    fn = getattr(fam, "default_block_thickness", None)
    if fn is not None:
        return float(fn(params))
    dims = [float(params[k]) for k in ("width", "height", "outer_diameter") if k in params]
    return 0.5 * min(dims) if dims else FALLBACK_BLOCK_THICKNESS
