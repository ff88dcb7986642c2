"""Surface triangulation of a link family's solid, and its planar cross-sections.

:func:`link_surface` builds a family's link solid with gmsh (in its own
:func:`linkfea.mesh.gmsh_session`), meshes its boundary surfaces in 2-D and
returns a :class:`trimesh.Trimesh` in the link frame (see
:mod:`linkfea.conventions`).  :func:`slice_section` cuts it by the plane
``x = const`` and returns the cross-section as a shapely polygon in the
section's ``(y, z)`` coordinates.

Curved faces are triangulated with vertices on the true surface, so a sliced
section is an inscribed polygon of the true one: its area and moments are
smaller by about ``θ²/6`` and ``θ²/3`` (relative), ``θ = 2π/segments`` the
angle a mesh edge subtends (see ``segments``).  gmsh's curvature sizing is
isotropic, so a long curved link needs many triangles (a 300 mm Ø20 tube at
128 segments: 444 k triangles, 28 s).

:func:`link_sections` is the faster and exact route used by the beam models:
it cuts the OpenCASCADE solid itself and meshes only the boundaries of the
planar cut faces (one boolean for all planes); a one-volume solid with B-spline
or Bezier faces (a STEP part), where that boolean is a general surface-surface
intersection per face and plane, is cut instead from its triangulation with the
points put back on the CAD (:mod:`.planecut`), falling back on the boolean if
any check fails.  (trimesh's own ``Path2D.polygons_full`` needs
networkx, which linkfea does not depend on; loops are closed here with shapely.)

:func:`link_features` lists where the section can change abruptly: the x extremes
of every face of the solid (a section's topology and shape change only where a
face begins, ends or turns tangent to the cutting plane), and which faces are
x-extruded, so that the beam models cut a prismatic piece once
(:meth:`LinkFeatures.prismatic`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any, Mapping

import numpy as np

from ..errors import GeometryError
from ..mesh import gmsh_session
from ..shapes import region_names
from .planecut import NotExact, free_form, plane_sections

logger = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class LinkSurface:
    """A closed triangulated surface of a link, in the link frame.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        The boundary triangles (mm).
    length : float
        The family's link length (clamp at ``x = -length``), mm.
    volume : float or None
        The family's analytic volume, mm³, for checks.
    stats : mapping
        ``triangles``, ``vertices``, ``watertight``.
    """

    mesh: Any
    length: float
    volume: float | None
    stats: Mapping[str, Any] = field(default_factory=dict)


def link_surface(fam: ModuleType, params: Mapping[str, Any], *, segments: int = 64,
                 size: float | None = None) -> LinkSurface:
    """Triangulate the boundary of ``fam``'s link solid built from ``params``.

    Parameters
    ----------
    fam
        A family module (``linkfea.shapes.family(name)``).
    params
        Its validated parameters (``linkfea.shapes.check_params``).
    segments
        Mesh elements per full circle on curved faces (gmsh ``MeshSizeFromCurvature``).
    size
        Largest triangle edge, mm; default: the link length (flat faces need no refinement
        for slicing).

    Raises
    ------
    GeometryError
        If gmsh fails or the surface is not closed.
    """
    import trimesh  # lazy: heavy, only for cutting sections

    with gmsh_session("surface") as gmsh:
        try:
            build = fam.build(dict(params), block=None)
            occ = gmsh.model.occ
            vols = [(3, t) for t in build.link]
            if len(vols) > 1:
                vols, _ = occ.fuse(vols[:1], vols[1:])
            occ.synchronize()
            gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", segments)
            gmsh.option.setNumber("Mesh.MeshSizeMax", size or build.length)
            gmsh.option.setNumber("Mesh.MeshSizeMin", 0.0)
            gmsh.model.mesh.generate(2)
            faces = gmsh.model.getBoundary(vols, combined=True, oriented=False, recursive=False)
            tags, coords, _ = gmsh.model.mesh.getNodes()
            xyz = np.asarray(coords).reshape(-1, 3)
            index = np.full(int(np.max(tags)) + 1, -1)
            index[np.asarray(tags, dtype=int)] = np.arange(len(tags))
            tris = []
            for dim, tag in faces:
                types, _, nodes = gmsh.model.mesh.getElements(dim, abs(tag))
                for t, n in zip(types, nodes):
                    if t == 2:  # 3-node triangle
                        tris.append(index[np.asarray(n, dtype=int)].reshape(-1, 3))
        except Exception as exc:  # gmsh raises plain Exception
            raise GeometryError(f"gmsh could not triangulate the {fam.NAME!r} link surface: {exc}") from exc
    mesh = trimesh.Trimesh(vertices=xyz, faces=np.vstack(tris), process=True)
    if not mesh.is_watertight:
        raise GeometryError(f"the {fam.NAME!r} link surface is not closed ({len(mesh.faces)} triangles)")
    stats = {"triangles": int(len(mesh.faces)), "vertices": int(len(mesh.vertices)), "watertight": True}
    logger.debug("link surface of %s: %s", fam.NAME, stats)
    return LinkSurface(mesh=mesh, length=float(build.length), volume=build.volume, stats=stats)


def slice_section(surface, x: float):
    """The cross-section of a closed surface by the plane ``x = const``.

    Parameters
    ----------
    surface : LinkSurface or trimesh.Trimesh
        The link surface, in the link frame.
    x : float
        Position of the cutting plane along the link axis, mm.

    Returns
    -------
    shapely.Polygon or shapely.MultiPolygon
        The section in the plane's ``(y, z)`` coordinates (mm), holes included.

    Raises
    ------
    GeometryError
        If the plane misses the solid.
    """
    import trimesh  # lazy: heavy, only for cutting sections

    mesh = getattr(surface, "mesh", surface)
    lines = trimesh.intersections.mesh_plane(mesh, plane_normal=[1.0, 0.0, 0.0], plane_origin=[x, 0.0, 0.0])
    if len(lines) == 0:
        raise GeometryError(f"the plane x = {x:g} mm does not cut the link "
                            f"(its x range is {mesh.bounds[0, 0]:g} to {mesh.bounds[1, 0]:g} mm)")
    return _polygon_from_segments(np.asarray(lines)[:, :, 1:], float(np.ptp(mesh.bounds)), x)


def _polygon_from_segments(yz: np.ndarray, scale: float, x: float, *, strict: bool = False):
    """Closed loops of (n, 2, 2) segments in the plane → shapely (Multi)Polygon by the even-odd rule
    (``strict``: :class:`~linkfea.models.planecut.NotExact` if any chain is left open)."""
    # lazy: only for cutting sections
    from shapely import MultiPolygon, Polygon, linestrings, multilinestrings
    from shapely.ops import linemerge  # lazy: only for cutting sections

    # The same edge cut from its two triangles gives end points equal up to rounding, so snap
    # them to a power-of-two quantum near 1e-12 of the link size before merging (a power of
    # two keeps round coordinates such as 10.0 exact).
    q = 2.0 ** np.round(np.log2(1e-12 * max(scale, 1.0)))
    yz = np.round(yz / q) * q
    keep = np.any(yz[:, 0] != yz[:, 1], axis=1)   # drop degenerate segments
    merged = linemerge(multilinestrings(linestrings(yz[keep])))
    rings = [g for g in getattr(merged, "geoms", [merged]) if g.is_ring]
    if strict and len(rings) != len(getattr(merged, "geoms", [merged])):
        raise NotExact(f"the section x = {x:g} mm has an open chain")
    if not rings:
        raise GeometryError(f"the section x = {x:g} mm of the link has no closed loop")
    # Even-odd rule: nested loops alternate between material and hole.
    shape = Polygon()
    for ring in rings:
        shape = shape.symmetric_difference(Polygon(ring))
    if isinstance(shape, MultiPolygon) and len(shape.geoms) == 1:
        shape = shape.geoms[0]
    return shape


def link_sections(fam: ModuleType, params: Mapping[str, Any], xs, *, segments: int = 128) -> list:
    """Cross-sections of ``fam``'s link solid by the planes ``x = xs[i]``, cut from the exact CAD shape.

    All planes are intersected with the OpenCASCADE solid in one boolean operation (no volume
    mesh); the boundary curves of the resulting planar faces are meshed by gmsh in 1-D with
    ``segments`` elements per full circle on curved edges, and their loops become the polygon.
    Straight edges are exact; circular arcs are inscribed polygons (vertices on the arc).  A
    one-volume solid with B-spline or Bezier faces is cut by :func:`.planecut.plane_sections`
    instead (the same kind of polygon: vertices on the exact curves, ``segments`` per circle;
    tests/test_planecut.py compares it with the boolean), unless one of its checks fails.  (The
    polygons are those of the earlier route, which meshed each cut face in 2-D after its own
    boolean and took the triangles' boundary edges: gmsh's 2-D mesh keeps the 1-D boundary
    nodes, tests/test_fast_sections.py compares the two on every bundled link; the one boolean and
    the 1-D mesh cost 2-30x less.)

    Parameters
    ----------
    fam, params
        Family module and its validated parameters.
    xs : sequence of float
        Plane positions along the link axis, mm.
    segments
        Polygon edges per full circle on curved section edges.

    Returns
    -------
    list of shapely.Polygon or shapely.MultiPolygon
        One per plane, in the plane's ``(y, z)`` coordinates (mm).

    Raises
    ------
    GeometryError
        If gmsh fails or a plane misses the solid.
    """
    return list(link_cut(fam, params, xs, segments=segments).polygons)


@dataclass(frozen=True, eq=False)
class LinkCut:
    """A link's features and its sections at the planned planes, from one build of its solid.

    Attributes
    ----------
    features : LinkFeatures or None
        See :func:`link_features`; ``None`` when the planes were given (not planned from them).
    xs : tuple of float
        The cutting planes, mm.
    polygons : tuple
        One per plane: a shapely (Multi)Polygon, or with ``by_region`` a dict region name →
        (Multi)Polygon of the regions the plane cuts (in :func:`linkfea.shapes.region_names` order).
    """

    features: "LinkFeatures | None"
    xs: tuple[float, ...]
    polygons: tuple


def link_cut(fam: ModuleType, params: Mapping[str, Any], plan, *, segments: int = 128,
             by_region: bool = False) -> LinkCut:
    """Build ``fam``'s solid once, read its features, and cut it at ``plan(features)`` (or at ``plan``).

    The multi-beam model places its cuts between the features; doing both in one gmsh session
    builds the solid (for a STEP part: reads and matches it) once instead of twice.  The planes
    are cut by one boolean, or for a one-volume solid with B-spline or Bezier faces (not
    ``by_region``) from its triangulation (:func:`_sliced`, :mod:`.planecut`).

    Parameters
    ----------
    fam, params
        Family module and its validated parameters.
    plan : callable or sequence of float
        ``plan(features) -> xs``, the plane positions along x, mm; or those positions themselves
        (then the features are not read: a STEP part's exact face extremes cost ~0.05 s).
    segments
        Polygon edges per full circle on curved section edges.
    by_region
        Cut each material region (:attr:`linkfea.shapes.ShapeBuild.regions`) on its own: the
        regions' volumes are not fused but go into the one boolean together with all the planes,
        which shares what the arguments have in common, so the curve two regions' faces share on
        a plane (a fitting's surface in a tube's bore) is one curve, meshed once — the regions'
        polygons meet on the same vertices, as a composite section mesh needs.

    Raises
    ------
    GeometryError
        If gmsh fails or a plane misses the solid.
    """
    with gmsh_session("sections") as gmsh:
        occ = gmsh.model.occ
        try:
            build = fam.build(dict(params), block=None)
            occ.synchronize()
            feats = _features(gmsh, build.link) if callable(plan) else None
            xs = [float(x) for x in np.atleast_1d(plan(feats) if callable(plan) else plan)]
            groups: list[tuple[str | None, list]] = []   # (region, its volumes)
            if by_region:
                names = region_names(fam, params)
                regions = dict(build.regions) or {names[0]: tuple(build.link)}
                groups = [(name, [(3, t) for t in regions[name]]) for name in names if regions.get(name)]
            else:
                vols = [(3, t) for t in build.link]
                if len(vols) > 1:
                    vols, _ = occ.fuse(vols[:1], vols[1:])
                groups = [(None, vols)]
            occ.synchronize()
            xmin, ymin, zmin, xmax, ymax, zmax = gmsh.model.getBoundingBox(-1, -1)
            pad = 0.1 * max(ymax - ymin, zmax - zmin) + 1.0
            scale = max(xmax - xmin, ymax - ymin, zmax - zmin)
            if not by_region and len(groups[0][1]) == 1 and xs:
                sliced = _sliced(gmsh, fam, groups[0][1], xs, segments, scale, (xmin, xmax))
                if sliced is not None:
                    return LinkCut(features=feats, xs=tuple(xs), polygons=tuple(sliced))
            rects = []
            for x in xs:
                rect = occ.addRectangle(ymin - pad, zmin - pad, 0.0, ymax - ymin + 2 * pad, zmax - zmin + 2 * pad)
                # rectangle in the xy plane → rotate to the yz plane: (u, v, 0) → (0, u, v)
                occ.rotate([(2, rect)], 0, 0, 0, 1, 1, 1, 2 * np.pi / 3)
                occ.translate([(2, rect)], x, 0, 0)
                rects.append((2, rect))
            # faces[g][k]: the faces group g gives on plane k (one boolean per group, all planes)
            faces: list[list[list[int]]] = []
            for g, (_, vols) in enumerate(groups):
                if not rects:
                    faces.append([])
                    continue
                tools = rects if g == len(groups) - 1 else occ.copy(rects)
                _, parts = occ.intersect(vols, tools, removeObject=True, removeTool=True)
                faces.append([[t for d, t in m if d == 2] for m in parts[len(vols):]])  # per tool, in order
            flat = [(g, k, f) for g, fg in enumerate(faces) for k, fk in enumerate(fg) for f in fk]
            if len(groups) > 1 and len(flat) > 1:
                # one fragment of all the regions' faces: a curve two regions share becomes one
                dts = [(2, f) for _, _, f in flat]
                _, parts = occ.fragment(dts[:1], dts[1:])
                faces = [[[] for _ in xs] for _ in groups]
                for (g, k, _), m in zip(flat, parts[:len(flat)]):
                    faces[g][k].extend(t for d, t in m if d == 2)
            occ.synchronize()
            gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", segments)
            gmsh.option.setNumber("Mesh.MeshSizeMax", scale)
            gmsh.model.mesh.generate(1)
            tags, coords, _ = gmsh.model.mesh.getNodes()
            if len(tags):
                index = np.full(int(np.max(tags)) + 1, -1)
                index[np.asarray(tags, dtype=int)] = np.arange(len(tags))
                yz = np.asarray(coords).reshape(-1, 3)[:, 1:]

            def polygon(faces, x):
                # The combined boundary of the faces: a curve shared by two of them (a fused
                # multi-volume link; two volumes of one region) is interior and drops out.
                edges = []
                for _, c in gmsh.model.getBoundary([(2, f) for f in faces], combined=True, oriented=False):
                    _, _, nodes = gmsh.model.mesh.getElements(1, abs(c))
                    edges.append(np.asarray(nodes[0], dtype=int).reshape(-1, 2))
                return _polygon_from_segments(yz[index[np.vstack(edges)]], scale, x)

            out = []
            for k, x in enumerate(xs):
                if not any(fg[k] for fg in faces):
                    raise GeometryError(f"the plane x = {x:g} mm does not cut the {fam.NAME!r} link "
                                        f"(its x range is {xmin:g} to {xmax:g} mm)")
                if not by_region:
                    out.append(polygon(faces[0][k], x))
                else:
                    out.append({name: polygon(sorted(set(fg[k])), x)
                                for (name, _), fg in zip(groups, faces) if fg[k]})
        except GeometryError:
            raise
        except Exception as exc:  # gmsh raises plain Exception
            raise GeometryError(f"gmsh could not cut the {fam.NAME!r} link: {exc}") from exc
    return LinkCut(features=feats, xs=tuple(xs), polygons=tuple(out))


def _sliced(gmsh, fam, vols, xs, segments: int, scale: float, xrange) -> list | None:
    """The sections of a one-volume solid with free-form faces by :func:`.planecut.plane_sections`
    (its triangulation sliced, the points put on the CAD) instead of the boolean; ``None`` when its
    faces are all analytic (the boolean is fast) or that route fails a check (logged)."""
    faces = sorted({abs(t) for _, t in gmsh.model.getBoundary(vols, combined=True, oriented=False)})
    if not free_form(gmsh, faces):
        return None
    try:
        segs = plane_sections(gmsh, faces, xs, segments=segments, scale=scale)
        out = []
        for x, yz in zip(xs, segs):
            if yz is None:
                raise GeometryError(f"the plane x = {x:g} mm does not cut the {fam.NAME!r} link "
                                    f"(its x range is {xrange[0]:g} to {xrange[1]:g} mm)")
            out.append(_polygon_from_segments(yz, scale, x, strict=True))
        return out
    except NotExact as exc:
        logger.info("%s: the sliced triangulation is not exact (%s); cut by the boolean", fam.NAME, exc)
    except GeometryError:
        raise
    except Exception as exc:  # gmsh raises plain Exception; the boolean still gives the cuts
        logger.warning("%s: the triangulation route failed (%s: %s); cut by the boolean", fam.NAME,
                       type(exc).__name__, exc)
    gmsh.model.mesh.clear()
    return None


def link_region_sections(fam: ModuleType, params: Mapping[str, Any], xs, *, segments: int = 128) -> list:
    """Cross-sections of ``fam``'s link by the planes ``x = xs[i]``, one polygon per material region.

    As :func:`link_sections`, but each region's volumes (:attr:`linkfea.shapes.ShapeBuild.regions`,
    names from :func:`linkfea.shapes.region_names`) are cut on their own, in the same one boolean
    with all the planes (:func:`link_cut` with ``by_region``), so that the curve a region shares
    with another (a fitting's surface in a tube's bore) is meshed once: the polygons of two
    regions meet on the same vertices, as a composite section mesh needs.  (The earlier route cut
    each region and plane in a boolean of its own, fragmented each plane's faces and meshed them
    in 2-D; tests/test_composite_beams.py compares the two.)

    Returns
    -------
    list of dict
        One per plane: region name → shapely (Multi)Polygon, for the regions the plane cuts (in
        :func:`linkfea.shapes.region_names` order).

    Raises
    ------
    GeometryError
        If gmsh fails or a plane misses the solid.
    """
    return list(link_cut(fam, params, xs, segments=segments, by_region=True).polygons)


@dataclass(frozen=True)
class LinkFeatures:
    """Where a link's cross-section can change abruptly along x.

    Attributes
    ----------
    xmin, xmax : float
        The solid's extent along x, mm (it may reach beyond ``[-length, 0]``, e.g. an eye).
    xs : tuple of float
        Increasing, distinct x of the faces' extremes (includes ``xmin`` and ``xmax``), mm.
    faces : tuple of (float, float, bool)
        Every boundary face: its x range (each end one of ``xs``), mm, and whether it is
        *x-extruded* (its normal is normal to x at every sample point, :data:`EXTRUDED_NX`: a
        plane parallel to x, a cylinder along x, any surface made of lines along x).  Empty when
        unknown (then :meth:`prismatic` is ``False``).
    """

    xmin: float
    xmax: float
    xs: tuple[float, ...]
    faces: tuple[tuple[float, float, bool], ...] = ()

    def prismatic(self, x0: float, x1: float) -> bool:
        """Whether the section is the same at every ``x`` in ``(x0, x1)`` (mm).

        True when every face that meets the open slab is x-extruded: no face begins or ends
        inside a feature piece, so within it the boundary is a set of lines along x over one
        fixed planar curve set, and every cut of the slab is the same polygon.  ``(x0, x1)``
        must lie between two consecutive features (a piece of :attr:`xs`).
        """
        tol = 1e-7 * max(self.xmax - self.xmin, 1.0)
        meets = [e for lo, hi, e in self.faces if lo < x1 - tol and hi > x0 + tol]
        return bool(meets) and all(meets)


#: Largest ``|n_x|`` (of a unit normal) at which a face counts as x-extruded: a tilt that moves the
#: boundary by 1e-9 of a piece's length, far below the section mesh error.
EXTRUDED_NX = 1e-9
#: Samples per parameter direction of a face's normals (the x-extrusion test) and per curve of its
#: x values (the coarse search before the exact extremes).
_FACE_SAMPLES = 7
_CURVE_SAMPLES = 33
_ZOOMS = 4


def link_features(fam: ModuleType, params: Mapping[str, Any]) -> LinkFeatures:
    """The x positions where ``fam``'s section may change abruptly (the faces' x extremes).

    Between two consecutive positions every face of the solid crosses the cutting plane
    with the same topology, so the section varies smoothly there: the beam models
    integrate section properties piece by piece between these positions.  OpenCASCADE's
    face bounding boxes are exact for planes and cylinders (the families' faces) up to its
    tolerance padding, which is removed (values within 1e-6 of the link size are merged).
    Boxes from a triangulation (a STEP part's B-spline faces, ``Geometry.OCCBoundsUseStl``) fall
    short of the true extremes by the triangulation's chord error (1.6e-3 mm on the bundled STEP
    foot's Ø36 boss); each face's range is therefore widened to the exact x extremes of its
    boundary curves (found on the curves' parametrisation), both being inner bounds of the face's
    true range.

    Raises
    ------
    GeometryError
        If gmsh cannot build the solid.
    """
    with gmsh_session("features") as gmsh:
        try:
            build = fam.build(dict(params), block=None)
            gmsh.model.occ.synchronize()
            return _features(gmsh, build.link)
        except GeometryError:
            raise
        except Exception as exc:  # gmsh raises plain Exception
            raise GeometryError(f"gmsh could not build the {fam.NAME!r} link: {exc}") from exc


def _curve_x_range(gmsh, c: int) -> tuple[float, float]:
    """Exact ``(min x, max x)`` of curve ``c`` on its parametrisation: a coarse sampling, then
    :data:`_ZOOMS` rounds of sampling the brackets around the best points (each shrinks them
    16×, to ~1e-6 of the range: ~1e-10 of the curve's size in x at a smooth extreme)."""
    (t0,), (t1,) = gmsh.model.getParametrizationBounds(1, c)
    m = _CURVE_SAMPLES
    s = np.linspace(0.0, 1.0, m)
    lo = np.array([t0, t0])          # brackets of the min and of the max
    hi = np.array([t1, t1])
    best = np.array([np.inf, np.inf])
    sign = np.array([1.0, -1.0])
    for _ in range(_ZOOMS + 1):
        t = (lo[:, None] + (hi - lo)[:, None] * s).ravel()
        x = sign[:, None] * np.asarray(gmsh.model.getValue(1, c, list(t)), float).reshape(2, m, 3)[:, :, 0]
        k = np.argmin(x, axis=1)
        best = np.minimum(best, x[[0, 1], k])
        tt = t.reshape(2, m)
        lo, hi = tt[[0, 1], np.maximum(k - 1, 0)], tt[[0, 1], np.minimum(k + 1, m - 1)]
    return float(best[0]), float(-best[1])


def _extruded(gmsh, f: int) -> bool:
    """Whether face ``f``'s normal is normal to x (:data:`EXTRUDED_NX`) on a grid over its parameters."""
    lo, hi = gmsh.model.getParametrizationBounds(2, f)
    u, v = np.linspace(lo[0], hi[0], _FACE_SAMPLES), np.linspace(lo[1], hi[1], _FACE_SAMPLES)
    uv = np.column_stack([np.repeat(u, len(v)), np.tile(v, len(u))]).ravel()
    n = np.asarray(gmsh.model.getNormal(f, list(uv)), float).reshape(-1, 3)
    size = np.linalg.norm(n, axis=1)
    return bool(np.all(size > 0.5) and np.all(np.abs(n[:, 0]) <= EXTRUDED_NX * size))


def _features(gmsh, link) -> LinkFeatures:
    """:class:`LinkFeatures` of the volumes ``link`` of the current (synchronised) gmsh model."""
    boxes = [gmsh.model.getBoundingBox(3, t) for t in link]
    faces = sorted({abs(t) for _, t in gmsh.model.getBoundary([(3, t) for t in link], combined=False,
                                                               oriented=False)})
    # Boxes from a triangulation are inner bounds (the triangles' nodes lie on the surface), so
    # widen them to the exact extremes of the face's curves; OpenCASCADE's own boxes are outer
    # bounds (padded), which the curves cannot widen.
    stl = gmsh.option.getNumber("Geometry.OCCBoundsUseStl") == 1
    curves: dict[int, tuple[float, float]] = {}
    ranges = []
    for f in faces:
        b = gmsh.model.getBoundingBox(2, f)
        lo, hi = b[0], b[3]
        for _, c in gmsh.model.getBoundary([(2, f)], combined=False, oriented=False) if stl else ():
            if abs(c) not in curves:
                try:
                    curves[abs(c)] = _curve_x_range(gmsh, abs(c))
                except Exception:  # gmsh raises plain Exception: keep the box for this curve
                    logger.debug("curve %d: no parametric x range, its face's box is kept", abs(c))
                    curves[abs(c)] = (np.inf, -np.inf)
            clo, chi = curves[abs(c)]
            lo, hi = min(lo, clo), max(hi, chi)
        ranges.append((lo, hi, _extruded(gmsh, f)))
    # OpenCASCADE pads every box by the shape tolerance (1e-7 mm here): a face ending at x
    # gives x ± pad from its two sides, so cluster the values and take each cluster's midpoint.
    lo = min([b[0] for b in boxes] + [r[0] for r in ranges])
    hi = max([b[3] for b in boxes] + [r[1] for r in ranges])
    tol = 1e-6 * max(hi - lo, 1.0)
    clusters: list[list[float]] = []
    for x in sorted([v for r in ranges for v in r[:2]] + [lo, hi]):
        if clusters and x - clusters[-1][-1] <= tol:
            clusters[-1].append(x)
        else:
            clusters.append([x])
    out = tuple(float(0.5 * (c[0] + c[-1])) for c in clusters)
    starts = np.array([c[0] for c in clusters])

    def snap(x: float) -> float:   # the feature of x's cluster
        return out[int(np.searchsorted(starts, x, side="right")) - 1]
    return LinkFeatures(out[0], out[-1], out, tuple((snap(a), snap(b), e) for a, b, e in ranges))


def _boundary_edges(tri: np.ndarray) -> np.ndarray:
    """Edges (node pairs) used by exactly one triangle of ``tri``."""
    e = np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return e[cnt[inv.ravel()] == 1]
