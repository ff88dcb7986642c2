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
it cuts the OpenCASCADE solid itself and meshes only the planar cut faces
(about 0.05 s per cut).  (trimesh's own ``Path2D.polygons_full`` needs
networkx, which linkfea does not depend on; loops are closed here with shapely.)

:func:`link_features` lists where the section can change abruptly: the x extremes
of every face of the solid (a section's topology and shape change only where a
face begins, ends or turns tangent to the cutting plane).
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
    from shapely import MultiLineString, MultiPolygon, Polygon  # lazy: only for cutting sections
    from shapely.ops import linemerge  # lazy: only for cutting sections

    mesh = getattr(surface, "mesh", surface)
    lines = trimesh.intersections.mesh_plane(mesh, plane_normal=[1.0, 0.0, 0.0], plane_origin=[x, 0.0, 0.0])
    if len(lines) == 0:
        raise GeometryError(f"the plane x = {x:g} mm does not cut the link "
                            f"(its x range is {mesh.bounds[0, 0]:g} to {mesh.bounds[1, 0]:g} mm)")
    return _polygon_from_segments(np.asarray(lines)[:, :, 1:], float(np.ptp(mesh.bounds)), x)


def _polygon_from_segments(yz: np.ndarray, scale: float, x: float):
    """Closed loops of (n, 2, 2) segments in the plane → shapely (Multi)Polygon by the even-odd rule."""
    from shapely import MultiLineString, MultiPolygon, Polygon  # lazy: only for cutting sections
    from shapely.ops import linemerge  # lazy: only for cutting sections

    # The same edge cut from its two triangles gives end points equal up to rounding, so snap
    # them to a power-of-two quantum near 1e-12 of the link size before merging (a power of
    # two keeps round coordinates such as 10.0 exact).
    q = 2.0 ** np.round(np.log2(1e-12 * max(scale, 1.0)))
    yz = np.round(yz / q) * q
    merged = linemerge(MultiLineString([seg for seg in yz if np.any(seg[0] != seg[1])]))
    rings = [g for g in getattr(merged, "geoms", [merged]) if g.is_ring]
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

    Each plane is intersected with the OpenCASCADE solid (no volume mesh); the resulting
    planar faces are triangulated by gmsh with ``segments`` elements per full circle on
    curved edges, and the loops of boundary edges become the polygon.  Straight edges are
    exact; circular arcs are inscribed polygons (vertices on the arc).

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
    xs = [float(x) for x in np.atleast_1d(xs)]
    out = []
    with gmsh_session("sections") as gmsh:
        occ = gmsh.model.occ
        try:
            build = fam.build(dict(params), block=None)
            vols = [(3, t) for t in build.link]
            if len(vols) > 1:
                vols, _ = occ.fuse(vols[:1], vols[1:])
            occ.synchronize()
            xmin, ymin, zmin, xmax, ymax, zmax = gmsh.model.getBoundingBox(-1, -1)
            pad = 0.1 * max(ymax - ymin, zmax - zmin) + 1.0
            scale = max(xmax - xmin, ymax - ymin, zmax - zmin)
            faces_at = []
            for x in xs:
                rect = occ.addRectangle(ymin - pad, zmin - pad, 0.0, ymax - ymin + 2 * pad, zmax - zmin + 2 * pad)
                # rectangle in the xy plane → rotate to the yz plane: (u, v, 0) → (0, u, v)
                occ.rotate([(2, rect)], 0, 0, 0, 1, 1, 1, 2 * np.pi / 3)
                occ.translate([(2, rect)], x, 0, 0)
                copy = occ.copy(vols)
                cut, _ = occ.intersect(copy, [(2, rect)], removeObject=True, removeTool=True)
                faces_at.append([t for d, t in cut if d == 2])
            occ.remove(vols, recursive=True)
            occ.synchronize()
            gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", segments)
            gmsh.option.setNumber("Mesh.MeshSizeMax", scale)
            gmsh.model.mesh.generate(2)
            for x, faces in zip(xs, faces_at):
                if not faces:
                    raise GeometryError(f"the plane x = {x:g} mm does not cut the {fam.NAME!r} link "
                                        f"(its x range is {xmin:g} to {xmax:g} mm)")
                # Boundary edges of all the faces' triangles together: an edge shared by two
                # faces of the cut (a fused multi-volume link) is interior and drops out.
                tris = []
                for f in faces:
                    _, _, nodes = gmsh.model.mesh.getElements(2, f)
                    tris.append(np.asarray(nodes[0], dtype=int).reshape(-1, 3))
                edges = _boundary_edges(np.vstack(tris))
                tags, coords, _ = gmsh.model.mesh.getNodes()
                index = np.full(int(np.max(tags)) + 1, -1)
                index[np.asarray(tags, dtype=int)] = np.arange(len(tags))
                yz = np.asarray(coords).reshape(-1, 3)[:, 1:]
                out.append(_polygon_from_segments(yz[index[edges]], scale, x))
        except GeometryError:
            raise
        except Exception as exc:  # gmsh raises plain Exception
            raise GeometryError(f"gmsh could not cut the {fam.NAME!r} link at x = {xs}: {exc}") from exc
    return out


def link_region_sections(fam: ModuleType, params: Mapping[str, Any], xs, *, segments: int = 128) -> list:
    """Cross-sections of ``fam``'s link by the planes ``x = xs[i]``, one polygon per material region.

    As :func:`link_sections`, but each region's volumes (:attr:`linkfea.shapes.ShapeBuild.regions`,
    names from :func:`linkfea.shapes.region_names`) are cut separately, and the cut faces of one
    plane are fragmented together (OpenCASCADE) so that the curve a region shares with another
    (a fitting's surface in a tube's bore) is meshed once: the polygons of two regions meet on
    the same vertices, as a composite section mesh needs.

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
    xs = [float(x) for x in np.atleast_1d(xs)]
    names = region_names(fam, params)
    out = []
    with gmsh_session("region sections") as gmsh:
        occ = gmsh.model.occ
        try:
            build = fam.build(dict(params), block=None)
            regions = dict(build.regions) or {names[0]: tuple(build.link)}
            occ.synchronize()
            xmin, ymin, zmin, xmax, ymax, zmax = gmsh.model.getBoundingBox(-1, -1)
            pad = 0.1 * max(ymax - ymin, zmax - zmin) + 1.0
            scale = max(xmax - xmin, ymax - ymin, zmax - zmin)
            faces_at = []
            for x in xs:
                faces, labels = [], []
                for name in names:
                    tags = regions.get(name, ())
                    if not tags:
                        continue
                    rect = occ.addRectangle(ymin - pad, zmin - pad, 0.0, ymax - ymin + 2 * pad,
                                            zmax - zmin + 2 * pad)
                    occ.rotate([(2, rect)], 0, 0, 0, 1, 1, 1, 2 * np.pi / 3)  # (u, v, 0) → (0, u, v)
                    occ.translate([(2, rect)], x, 0, 0)
                    cut, _ = occ.intersect(occ.copy([(3, t) for t in tags]), [(2, rect)],
                                           removeObject=True, removeTool=True)
                    for d, t in cut:
                        if d == 2:
                            faces.append((2, t))
                            labels.append(name)
                if len(faces) > 1:  # shared curves between the regions' faces
                    _, mp = occ.fragment(faces[:1], faces[1:])
                    per = [[t for d, t in m if d == 2] for m in mp[:len(faces)]]
                else:
                    per = [[t] for _, t in faces]
                faces_at.append((labels, per))
            occ.remove([(3, t) for t in build.link], recursive=True)
            occ.synchronize()
            gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", segments)
            gmsh.option.setNumber("Mesh.MeshSizeMax", scale)
            gmsh.model.mesh.generate(2)
            tags, coords, _ = gmsh.model.mesh.getNodes()
            index = np.full(int(np.max(tags)) + 1, -1)
            index[np.asarray(tags, dtype=int)] = np.arange(len(tags))
            yz = np.asarray(coords).reshape(-1, 3)[:, 1:]
            for x, (labels, per) in zip(xs, faces_at):
                if not labels:
                    raise GeometryError(f"the plane x = {x:g} mm does not cut the {fam.NAME!r} link "
                                        f"(its x range is {xmin:g} to {xmax:g} mm)")
                tris: dict[str, list] = {}
                for name, fs in zip(labels, per):
                    for f in fs:
                        _, _, nodes = gmsh.model.mesh.getElements(2, f)
                        tris.setdefault(name, []).append(np.asarray(nodes[0], dtype=int).reshape(-1, 3))
                out.append({name: _polygon_from_segments(yz[index[_boundary_edges(np.vstack(tris[name]))]],
                                                         scale, x)
                            for name in names if name in tris})
        except GeometryError:
            raise
        except Exception as exc:  # gmsh raises plain Exception
            raise GeometryError(f"gmsh could not cut the {fam.NAME!r} link by region at x = {xs}: {exc}") from exc
    return out


@dataclass(frozen=True)
class LinkFeatures:
    """Where a link's cross-section can change abruptly along x.

    Attributes
    ----------
    xmin, xmax : float
        The solid's extent along x, mm (it may reach beyond ``[-length, 0]``, e.g. an eye).
    xs : tuple of float
        Increasing, distinct x of the faces' extremes (includes ``xmin`` and ``xmax``), mm.
    """

    xmin: float
    xmax: float
    xs: tuple[float, ...]


def link_features(fam: ModuleType, params: Mapping[str, Any]) -> LinkFeatures:
    """The x positions where ``fam``'s section may change abruptly (the faces' x extremes).

    Between two consecutive positions every face of the solid crosses the cutting plane
    with the same topology, so the section varies smoothly there: the beam models
    integrate section properties piece by piece between these positions.  OpenCASCADE's
    face bounding boxes are exact for planes and cylinders (the families' faces) up to its
    tolerance padding, which is removed (values within 1e-6 of the link size are merged).

    Raises
    ------
    GeometryError
        If gmsh cannot build the solid.
    """
    with gmsh_session("features") as gmsh:
        try:
            build = fam.build(dict(params), block=None)
            gmsh.model.occ.synchronize()
            boxes = [gmsh.model.getBoundingBox(3, t) for t in build.link]
            xs = [v for _, t in gmsh.model.getBoundary([(3, t) for t in build.link], combined=False,
                                                       oriented=False)
                  for v in gmsh.model.getBoundingBox(2, abs(t))[0::3]]
        except Exception as exc:  # gmsh raises plain Exception
            raise GeometryError(f"gmsh could not build the {fam.NAME!r} link: {exc}") from exc
    # OpenCASCADE pads every box by the shape tolerance (1e-7 mm here): a face ending at x
    # gives x ± pad from its two sides, so cluster the values and take each cluster's midpoint.
    lo, hi = min(b[0] for b in boxes), max(b[3] for b in boxes)
    tol = 1e-6 * max(hi - lo, 1.0)
    clusters: list[list[float]] = []
    for x in sorted(xs + [lo, hi]):
        if clusters and x - clusters[-1][-1] <= tol:
            clusters[-1].append(x)
        else:
            clusters.append([x])
    out = tuple(float(0.5 * (c[0] + c[-1])) for c in clusters)
    return LinkFeatures(out[0], out[-1], out)


def _boundary_edges(tri: np.ndarray) -> np.ndarray:
    """Edges (node pairs) used by exactly one triangle of ``tri``."""
    e = np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return e[cnt[inv.ravel()] == 1]
