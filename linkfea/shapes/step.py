"""``step``: a user's own link from a STEP file, with geometric selectors.

Definition file (``geometry/*.toml``; paths relative to that file)::

    [link]
    family = "step"
    file = "my_link.step"
    clamp = { plane = { point = [-300, 0, 0], normal = [1, 0, 0] } }
    reference = { cylinder = { point = [0, 0, 0], axis = [0, 0, 1], radius = 5 } }
    # optional: where the link frame sits in the CAD (else the CAD is in the link frame)
    placement = { origin = [120, 40, 0], x_axis = [0, 1, 0], y_axis = [0, 0, 1] }
    # optional: distance clamped end -> reference point along x, mm (default: -x_min of the part)
    length = 300.0

The solids of the file are read with gmsh's OpenCASCADE importer (lengths in
mm: ``Geometry.OCCTargetUnit = "MM"``); several solids are kept and made
conformal by the mesh stage.  Selectors (see
:mod:`linkfea.shapes.selector_spec`: ``plane``, ``box``, ``cylinder``, ``any``)
are written in the **CAD's coordinates**; with a ``placement`` they are moved
into the link frame together with the part.  ``placement`` gives the link
frame in CAD coordinates: ``origin`` (the reference point, the far joint
centre), ``x_axis`` (along the link, from the clamped end towards the
reference point) and optionally ``y_axis`` (made orthogonal to ``x_axis``;
default: the CAD's y axis, or its z axis when ``x_axis`` is along y).

The ``block`` reference model needs a body to add: a ``cylinder`` reference
selector gets a pin filling the matched bore (over the bore's axial extent);
a ``plane`` selector gets the matched planar faces extruded outwards by the
block thickness.  Other selectors cannot carry a block: use
``reference = "rigid"`` or ``"distributing"`` in ``[reference]``.

The file's SHA-256 is recorded in the validated parameters (``file_sha256``),
so that an edited STEP file changes the cache key.

Errors (one line each): missing file (:class:`~linkfea.errors.InputError`,
field ``link.file``), a file without any solid or that cannot be read, a
selector that matches no boundary surface
(:class:`~linkfea.errors.GeometryError` naming the STEP file and the field
``link.clamp`` / ``link.reference``).
"""

from __future__ import annotations

import hashlib
import logging
import math

import numpy as np

from ..bounds import COORD_MAX
from ..errors import GeometryError, InputError, check_array
from . import BlockOptions, Param, ShapeBuild
from .selector_spec import make_selector, transform_selector
from .selectors import Cylinder, Plane, select_surfaces, surface_samples

logger = logging.getLogger(__name__)

NAME = "step"
PARAMETERS = {
    "file": Param("STEP file of the link (relative to the definition file)", kind="path"),
    "clamp": Param("selector of the clamped surfaces, CAD coordinates (plane, box, cylinder or any)",
                   kind="selector"),
    "reference": Param("selector of the reference surfaces, CAD coordinates", kind="selector"),
    "placement": Param("the link frame in CAD coordinates: origin, x_axis [, y_axis]", kind="table",
                       optional=True),
    "length": Param("clamped end to the reference point along x, mm (default: -x_min of the part)",
                    optional=True),
    "file_sha256": Param("SHA-256 of the file (filled in when the file is read)", default="", kind="str"),
}
_PLACEMENT_KEYS = ("origin", "x_axis", "y_axis")
#: Selector kinds by class name, for messages.
_KIND = {"Plane": "plane", "Box": "box", "Cylinder": "cylinder", "AnyOf": "union (any)"}


def sha256(path: str) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def normalise(p: dict, *, source: str | None = None) -> dict:
    """Check ``placement``; record the file's checksum (refuse a stale recorded one)."""
    out = dict(p)
    digest = sha256(p["file"])
    if p["file_sha256"] and p["file_sha256"] != digest:
        raise InputError(f"{p['file_sha256']!r}: the file {p['file']} has changed (its SHA-256 is now "
                         f"{digest})", source=source, field="link.file_sha256")
    out["file_sha256"] = digest
    if p["placement"] is not None:
        out["placement"] = _check_placement(p["placement"], source)
        R, o = frame(out["placement"])
        for name in ("clamp", "reference"):
            try:
                transform_selector(make_selector(out[name]), R, o)
            except ValueError as exc:
                raise InputError(f"{exc}; use a plane or cylinder selector, or a placement whose axes "
                                 "are CAD axes", source=source, field=f"link.{name}") from None
    return out


def _check_placement(pl: dict, source) -> dict:
    unknown = sorted(set(pl) - set(_PLACEMENT_KEYS))
    if unknown:
        raise InputError(f"unknown key {unknown[0]!r}; valid keys: {', '.join(_PLACEMENT_KEYS)}",
                         source=source, field=f"link.placement.{unknown[0]}")
    out = {}
    for k in _PLACEMENT_KEYS:
        f = f"link.placement.{k}"
        if k not in pl:
            if k == "y_axis":
                continue
            raise InputError("missing", source=source, field=f)
        v = pl[k]
        out[k] = check_array(v, (3,), source=source, field=f, what="a list of three numbers", unit=" (mm)",
                             minimum=-COORD_MAX, maximum=COORD_MAX).tolist()
        if k != "origin" and math.hypot(*out[k]) == 0.0:
            raise InputError(f"{v!r}: must not be the zero vector", source=source, field=f)
    try:
        frame(out)
    except ValueError as exc:
        raise InputError(str(exc), source=source, field="link.placement.y_axis") from None
    return out


def frame(placement: dict | None) -> tuple[np.ndarray, np.ndarray]:
    """``(R, origin)``: the link frame in CAD coordinates (columns of ``R`` = link axes)."""
    if placement is None:
        return np.eye(3), np.zeros(3)
    x = np.asarray(placement["x_axis"], float)
    x /= np.linalg.norm(x)
    if "y_axis" in placement:
        ref = np.asarray(placement["y_axis"], float)
    else:
        ref = np.array([0.0, 1.0, 0.0]) if abs(x[1]) < 0.9 else np.array([0.0, 0.0, 1.0])
    y = ref - (ref @ x) * x
    if np.linalg.norm(y) < 1e-9 * np.linalg.norm(ref):
        raise ValueError(f"{list(ref)}: must not be parallel to x_axis {list(x)}")
    y /= np.linalg.norm(y)
    return np.column_stack([x, y, np.cross(x, y)]), np.asarray(placement["origin"], float)


def check(p: dict) -> str | None:
    return None


def _import(gmsh, path: str) -> list[int]:
    occ = gmsh.model.occ
    try:
        gmsh.option.setString("Geometry.OCCTargetUnit", "MM")
    except Exception:  # older gmsh: no unit conversion option
        logger.debug("gmsh has no Geometry.OCCTargetUnit option")
    try:
        ents = occ.importShapes(path, highestDimOnly=True)
    except Exception as exc:
        raise GeometryError(f"{path}: link.file: cannot read it as STEP: {' '.join(str(exc).split())}") from None
    vols = [t for d, t in ents if d == 3]
    if not vols:
        dims = sorted({d for d, _ in ents})
        raise GeometryError(f"{path}: link.file: holds no solid (entities of dimension "
                            f"{dims or 'none'} only); export the part as a solid body")
    return vols


def build(p: dict, *, block: BlockOptions | None = None) -> ShapeBuild:
    import gmsh  # lazy: heavy (OpenCASCADE); only while building a solid

    occ = gmsh.model.occ
    path = p["file"]
    vols = _import(gmsh, path)
    R, o = frame(p["placement"])
    if p["placement"] is not None:
        A = np.hstack([R.T, (-R.T @ o)[:, None]])
        occ.affineTransform([(3, t) for t in vols], list(A.ravel()))
    clamp = transform_selector(make_selector(p["clamp"]), R, o)
    ref = transform_selector(make_selector(p["reference"]), R, o)
    occ.synchronize()
    bnd = gmsh.model.getBoundary([(3, t) for t in vols], combined=True, oriented=False)
    cands = sorted({abs(t) for d, t in bnd if d == 2})
    matched = {}
    for name, sel in (("clamp", clamp), ("reference", ref)):
        matched[name] = select_surfaces(sel, cands)
        if not matched[name]:
            raise GeometryError(f"{path}: link.{name}: the selector {p[name]} matches none of the "
                                f"part's {len(cands)} boundary surfaces")
    gmsh.option.setNumber("Geometry.OCCBoundsUseStl", 1)  # tight boxes (OCC's own are padded)
    xmin = min(gmsh.model.getBoundingBox(3, t)[0] for t in vols)
    length = p["length"] if p["length"] is not None else -xmin
    if length <= 0:
        raise GeometryError(f"{path}: link.length: {length:g} mm: the part must extend to x < 0 in the "
                            "link frame (clamped end at x = -length); check the placement")
    volume = float(sum(occ.getMass(3, t) for t in vols))
    blocks = _block(gmsh, ref, matched["reference"], vols, block, path) if block is not None else ()
    return ShapeBuild(
        link=tuple(vols),
        clamp=clamp,
        reference=ref,
        length=float(length),
        block=blocks,
        volume=volume,
        extra={"volume_source": "cad", "reference_point": (0.0, 0.0, 0.0), "file": path},
    )


def _block(gmsh, sel, faces: list[int], vols: list[int], block: BlockOptions, path: str) -> tuple[int, ...]:
    if isinstance(sel, Cylinder):
        tag, probes = _pin(gmsh, sel, faces)
        out = (tag,)
    elif isinstance(sel, Plane):
        made = [_extrude(gmsh, f, sel, vols, block.thickness) for f in faces]
        out = tuple(t for t, _ in made)
        probes = [p for _, p in made]
    else:
        raise GeometryError(f"{path}: link.reference: a {_KIND.get(type(sel).__name__, '')} selector cannot "
                            "carry the block reference body; use a plane or cylinder selector, or "
                            'set [reference] model = "rigid" (or "distributing")')
    # The block must touch the part, not overlap it (a half bore, a face with material beyond it):
    # probe points inside the block with isInside (no boolean, so the model is left as it was).
    inside = [q for q in probes if any(gmsh.model.isInside(3, v, list(q)) for v in vols)]
    if inside:
        gmsh.model.occ.remove([(3, t) for t in out], recursive=True)
        raise GeometryError(f"{path}: link.reference: the block body would overlap the part (e.g. at "
                            f"{np.round(inside[0], 3).tolist()} mm): the reference surfaces are not a full "
                            'bore or a free planar face; set [reference] model = "rigid" (or "distributing")')
    return out


def _pin(gmsh, sel: Cylinder, faces: list[int]) -> tuple[int, list[np.ndarray]]:
    """A cylinder filling the bore over the axial extent of the matched faces, and probe points in it."""
    a = np.asarray(sel.axis, float)
    a /= np.linalg.norm(a)
    pts = np.vstack([surface_samples(f, 9) for f in faces])
    s = (pts - np.asarray(sel.point)) @ a
    lo, hi = float(s.min()), float(s.max())
    if sel.extent is not None:
        lo, hi = max(lo, sel.extent[0]), min(hi, sel.extent[1])
    base = np.asarray(sel.point, float) + lo * a
    d = (hi - lo) * a
    u = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    probes = [base + f * d + 0.5 * sel.radius * (np.cos(k * np.pi / 4) * u + np.sin(k * np.pi / 4) * v)
              for f in (0.1, 0.5, 0.9) for k in range(8)]
    return gmsh.model.occ.addCylinder(*base, *d, sel.radius), probes


def _extrude(gmsh, face: int, sel: Plane, vols: list[int], thickness: float) -> tuple[int, np.ndarray]:
    """The planar ``face`` extruded by ``thickness`` along its outward normal, and a probe point in it."""
    n = np.asarray(sel.normal, float)
    n /= np.linalg.norm(n)
    c = np.asarray(gmsh.model.occ.getCenterOfMass(2, face))
    bb = np.asarray(gmsh.model.getBoundingBox(2, face)).reshape(2, 3)
    eps = 1e-3 * max(1.0, float(np.ptp(bb, axis=0).max()))
    if any(gmsh.model.isInside(3, v, list(c + eps * n)) for v in vols):
        n = -n
    out = gmsh.model.occ.extrude([(2, face)], *(thickness * n))
    return next(t for d, t in out if d == 3), c + 0.5 * thickness * n
