"""Cross-section constants of a shapely polygon, by sectionproperties (FE warping solution).

The polygon lies in the section plane of a link, in its ``(y, z)`` coordinates
(see :mod:`linkfea.conventions`); sectionproperties' ``(x, y)`` are these
``(y, z)``.  Hence its ``ixx_c = ∫ z² dA`` is our ``Iy`` and its ``iyy_c =
∫ y² dA`` our ``Iz``; its shear area ``a_sx`` (shear force along its x) gives
our ``ky = a_sx / A`` and ``a_sy`` our ``kz``.

The shear areas depend on Poisson's ratio; sectionproperties computes them from
the Saint-Venant flexure solution by the energy method of Pilkey (*Analysis and
Design of Elastic Beams*, 2002).  At ν = 0 they equal Cowper's coefficients
(5/6 for a rectangle, 6/7 for a circle); at ν = 0.3 they are a few per cent
below Cowper's (a 2:1 rectangle: 0.833/0.784 vs 0.850; a circle: 0.851 vs
0.886) because the two definitions differ.  The material is applied with
``E = 1`` so that modulus-weighted results equal the geometric ones.

A disconnected section (a :class:`shapely.MultiPolygon`, e.g. the two bars of
a parallelogram) is computed part by part and combined: areas and shear areas
add, second moments add by the parallel-axis theorem about the common
centroid, torsion constants add (each part's Saint-Venant warping is
independent; the bending of the parts about the common axis is not torsion
and is not included), the shear centre is taken as the area-weighted mean of
the parts' shear centres.

The mesh is sectionproperties' (``Geometry.create_mesh``: Triangle, 6-node elements, largest
area ``1.5 A / elements``; made by :func:`triangle_mesh` with the same input and switches); the
analysis on it is :func:`linkfea.models.warping.warping_analysis`, sectionproperties' own
formulation evaluated with numpy over all elements (~50× faster than its ``Section``, which
:func:`reference_section_properties` still runs for tests and benchmarks).

Results are kept in memory by the normalised polygon (:func:`shape_key`), ν and the mesh setting,
and inside :func:`linkfea.models.section_cache.using_store` also on disk, content-addressed.

Section-mesh error of the default 300 triangles, measured on every distinct cut of the bundled
links' beam models against 1200 triangles (worst case): J 5.6e-3, shear coefficients 2.6e-3,
shear centre 1.1e-4 of the section size; A, I, Iyz and the centroid are exact integrals over the
polygon (1e-14).  At 150 triangles the worst J error is 1.1e-2, at 80 2.4e-2: a coarser default
would not keep this error, so 300 stays (the fast analysis makes it cheap).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import logging
import warnings
from dataclasses import dataclass

import numpy as np

from ..errors import CacheError, GeometryError, InputError
from . import section_cache
from .warping import warping_analysis

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class SectionProperties:
    """Constants of a cross-section in the link's ``(y, z)`` plane.

    Attributes
    ----------
    area : float
        mm².
    iy, iz, iyz : float
        ``∫ z² dA``, ``∫ y² dA`` and ``∫ y z dA`` about the centroid, mm⁴.
    j : float
        Saint-Venant torsion constant (from the warping solution), mm⁴.
    ky, kz : float
        Shear coefficients (shear area / area) for shear along y and along z.
    centroid : (float, float)
        ``(y, z)`` of the centroid, mm.
    shear_centre : (float, float)
        ``(y, z)`` of the shear centre (elasticity approach), mm.
    nu : float
        Poisson's ratio the shear coefficients were computed with.
    elements : int
        Number of 6-node triangles of the section mesh (sum over parts).
    """

    area: float
    iy: float
    iz: float
    iyz: float
    j: float
    ky: float
    kz: float
    centroid: tuple[float, float]
    shear_centre: tuple[float, float]
    nu: float
    elements: int

    @property
    def shear_areas(self) -> tuple[float, float]:
        """``(ky A, kz A)``, mm²."""
        return self.ky * self.area, self.kz * self.area


def section_properties(polygon, *, nu: float = 0.3, elements: int = 300) -> SectionProperties:
    """Section constants of ``polygon`` (mm, in the link's ``(y, z)`` plane).

    Parameters
    ----------
    polygon : shapely.Polygon or shapely.MultiPolygon
        The cross-section, holes included.
    nu : float
        Poisson's ratio, for the shear coefficients.
    elements : int
        Target number of section mesh triangles (all parts together): the largest triangle
        area is ``1.5 A / elements`` (the mesher's quality constraint adds more near small
        features).
        300 gives the torsion constant of a rectangle within about 2e-4 (600: 3e-5).

    Raises
    ------
    InputError
        If ``nu`` or ``elements`` is out of range.
    GeometryError
        If the polygon is empty or invalid.
    """
    if not -1.0 < nu < 0.5:
        raise InputError(f"nu = {nu!r}: must be in (-1, 0.5)", field="material.nu")
    if int(elements) != elements or elements < 10:
        raise InputError(f"elements = {elements!r}: must be a whole number >= 10", field="section.elements")
    if polygon.is_empty or not polygon.is_valid or polygon.area <= 0:
        raise GeometryError(f"the section polygon is empty or invalid (area {polygon.area:g} mm²)")
    key, (dy, dz) = shape_key(polygon)
    out = _stored(key, float(nu), int(elements))
    if dy == 0.0 and dz == 0.0:
        return out
    return dataclasses.replace(out, centroid=(out.centroid[0] + dy, out.centroid[1] + dz),
                               shear_centre=(out.shear_centre[0] + dy, out.shear_centre[1] + dz))


#: Coordinates of a normalised section are rounded to this fraction of its size (bounding-box
#: diagonal), after removing vertices within 100× that of the line through their neighbours: far less
#: than the section mesh resolves (its error is ~2e-4 on J at the default 300 triangles).
KEY_ROUND = 1e-12


def shape_key(polygon) -> tuple[bytes, tuple[float, float]]:
    """A key equal for congruent-by-translation sections cut at different x, and the translation.

    The polygon is moved so that its bounding box starts at the origin, collinear and repeated
    vertices are removed (a slice of a triangulated prismatic surface has extra vertices where it
    crosses the triangles' diagonals, at positions that move with x), coordinates are rounded to
    :data:`KEY_ROUND` of its size and the rings put in shapely's canonical order; the key is the
    WKB of that.  Section constants about the centroid do not depend on the translation; the
    centroid and shear centre move with it (:func:`section_properties` adds it back).
    """
    import shapely  # lazy: only for section analysis
    import shapely.affinity  # lazy: only for section analysis

    y0, z0, y1, z1 = polygon.bounds
    size = float(np.hypot(y1 - y0, z1 - z0)) or 1.0
    q = shapely.affinity.translate(polygon, -y0, -z0)
    q = q.simplify(KEY_ROUND * size * 100, preserve_topology=True)
    q = shapely.transform(q, lambda c: np.round(c / (KEY_ROUND * size)) * (KEY_ROUND * size))
    q = shapely.normalize(q)
    if q.is_empty or not q.is_valid:
        return polygon.wkb, (0.0, 0.0)
    return q.wkb, (float(y0), float(z0))


@functools.lru_cache(maxsize=4096)
def _stored(wkb: bytes, nu: float, elements: int) -> SectionProperties:
    """Memory first, then the on-disk store of :mod:`.section_cache` (when enabled), then computed."""
    return section_cache.get_or_compute(wkb, nu, elements, lambda: _cached(wkb, nu, elements), decode_record)


def decode_record(d) -> SectionProperties:
    """A :class:`SectionProperties` from its stored record; :class:`CacheError` unless valid (finite;
    positive area, second moments, torsion constant and shear coefficients)."""
    try:
        s = SectionProperties(**{**d, "centroid": tuple(map(float, d["centroid"])),
                                 "shear_centre": tuple(map(float, d["shear_centre"]))})
    except (TypeError, KeyError, ValueError) as exc:
        raise CacheError(f"not a section record ({exc})") from None
    nums = [s.area, s.iy, s.iz, s.iyz, s.j, s.ky, s.kz, *s.centroid, *s.shear_centre, s.nu]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in nums):
        raise CacheError("non-finite section constants")
    if min(s.area, s.iy, s.iz, s.j, s.ky, s.kz) <= 0 or s.iy * s.iz - s.iyz**2 <= 0:
        raise CacheError("section constants are not positive")
    return s


@functools.lru_cache(maxsize=512)
def _cached(wkb: bytes, nu: float, elements: int) -> SectionProperties:
    from shapely import wkb as shapely_wkb  # lazy: only for section analysis

    shape = shapely_wkb.loads(wkb)
    parts = list(getattr(shape, "geoms", [shape]))
    max_area = 1.5 * shape.area / elements
    props = [_single(p, nu, max_area) for p in parts]
    return props[0] if len(props) == 1 else _combine(props, nu)


def _material(nu: float):
    from sectionproperties.pre.pre import Material  # lazy: heavy (sectionproperties)

    return Material("linkfea", elastic_modulus=1.0, poissons_ratio=nu, yield_strength=1.0,
                    density=1.0, color="w")


def _mesh(poly, nu: float, max_area: float):
    """sectionproperties' ``Geometry`` of ``poly`` with its 6-node triangle mesh (``max_area`` mm²)."""
    # lazy: heavy (sectionproperties.pre.geometry imports matplotlib and numba: ~3 s CPU)
    from sectionproperties.pre.geometry import Geometry

    geom = Geometry(poly, material=_material(nu))
    geom.create_mesh(mesh_sizes=max_area)
    return geom


#: sectionproperties' rounding of vertex coordinates (``Geometry(tol=12)``, decimal places).
_SP_TOL = 12
#: sectionproperties' default minimum angle of the quality mesh (``Geometry.create_mesh(min_angle=30)``).
_SP_MIN_ANGLE = 30.0


def triangle_mesh(poly, max_area: float) -> tuple[np.ndarray, np.ndarray]:
    """``(nodes, tri6)``: the mesh sectionproperties' ``Geometry(poly).create_mesh(max_area)`` makes.

    The same input to the same mesher (CyTriangle, Shewchuk's Triangle; switches ``pq30.0Aao2``):
    vertices rounded to 12 decimals, one facet loop per ring, a hole point per interior ring, one
    region at the polygon's representative point with the area bound — without importing
    ``sectionproperties.pre.geometry`` (matplotlib, numba), which costs ~3 s CPU in a fresh process.
    tests/test_fast_sections.py checks the arrays equal Geometry's.  ``tri6`` is in the ``Tri6``
    order (mid-nodes of edges 0-1, 1-2, 2-0).
    """
    import cytriangle  # lazy: only for section meshes
    from shapely.geometry import Polygon  # lazy: only for section analysis

    ext = np.round(np.asarray(poly.exterior.coords), _SP_TOL)
    ints = [np.round(np.asarray(r.coords), _SP_TOL) for r in poly.interiors]
    g = Polygon(ext, ints)
    points: list[tuple[float, float]] = []
    facets: list[tuple[int, int]] = []
    holes: list[tuple[float, float]] = []
    for k, ring in enumerate([g.exterior] + list(g.interiors)):
        pts = [(round(x, _SP_TOL), round(y, _SP_TOL)) for x, y in list(ring.coords)[:-1]]
        o = len(points)
        facets += [(o + i, o + (i + 1) % len(pts)) for i in range(len(pts))]
        points += pts
        if k:
            holes += list(Polygon(ring).representative_point().coords)
    cp = g.representative_point().coords[0]
    tri = {"vertices": points, "segments": facets, "regions": [[cp[0], cp[1], 0, max_area]]}
    if holes:
        tri["holes"] = holes
    mesh = cytriangle.triangulate(tri, f"pq{_SP_MIN_ANGLE:.1f}Aao2")
    t6 = np.array(mesh["triangles"], dtype=int)
    t6[:, [3, 4, 5]] = t6[:, [5, 3, 4]]     # the mesher's mid-node order -> Tri6's (as sectionproperties' Section)
    return np.asarray(mesh["vertices"], dtype=float), t6


def _failed(poly, exc) -> GeometryError:
    b = ", ".join(f"{v:.6g}" for v in poly.bounds)
    return GeometryError(f"sectionproperties failed on a section part of area {poly.area:.6g} mm² "
                         f"(bounds y, z: {b} mm): {exc}")


def _single(poly, nu: float, max_area: float) -> SectionProperties:
    """One connected part: sectionproperties' mesh, the vectorised warping analysis (:mod:`.warping`)."""
    try:
        r = warping_analysis(*triangle_mesh(poly, max_area), nu)
    except Exception as exc:  # triangle / sectionproperties raise plain exceptions
        raise _failed(poly, exc) from exc
    out = SectionProperties(
        area=r.area, iy=r.ixx, iz=r.iyy, iyz=r.ixy, j=r.j, ky=r.asx / r.area, kz=r.asy / r.area,
        centroid=(r.cx, r.cy), shear_centre=(r.scx, r.scy), nu=nu, elements=r.elements,
    )
    logger.debug("section A=%.6g Iy=%.6g Iz=%.6g J=%.6g (%d elements)", out.area, out.iy, out.iz, out.j, out.elements)
    return out


def reference_section_properties(polygon, *, nu: float = 0.3, elements: int = 300) -> SectionProperties:
    """The same constants by sectionproperties' own ``Section`` (the path before :mod:`.warping`).

    About 50× slower (one Python call per element and Gauss point); for tests and benchmarks,
    which check :func:`section_properties` against it.  No reuse, no cache, no key normalisation:
    the polygon as given.
    """
    parts = list(getattr(polygon, "geoms", [polygon]))
    max_area = 1.5 * polygon.area / elements
    props = [_single_sectionproperties(p, nu, max_area) for p in parts]
    return props[0] if len(props) == 1 else _combine(props, nu)


def _single_sectionproperties(poly, nu: float, max_area: float) -> SectionProperties:
    # lazy: heavy (sectionproperties)
    from sectionproperties.analysis.section import Section

    try:
        sec = Section(_mesh(poly, nu, max_area))
        with warnings.catch_warnings(), _superlu():
            warnings.simplefilter("ignore", RuntimeWarning)
            sec.calculate_geometric_properties()
            sec.calculate_warping_properties()
    except Exception as exc:  # triangle / sectionproperties raise plain exceptions
        raise _failed(poly, exc) from exc
    area = sec.get_ea()
    ixx, iyy, ixy = sec.get_eic()
    asx, asy = sec.get_eas()
    return SectionProperties(
        area=float(area), iy=float(ixx), iz=float(iyy), iyz=float(ixy), j=float(sec.get_ej()),
        ky=float(asx / area), kz=float(asy / area),
        centroid=tuple(float(c) for c in sec.get_c()),
        shear_centre=tuple(float(c) for c in sec.get_sc()),
        nu=nu, elements=len(sec.elements),
    )


@contextlib.contextmanager
def _superlu():
    """Let sectionproperties solve with scipy's SuperLU instead of pypardiso.

    sectionproperties picks pypardiso whenever it is installed; on section-sized systems
    (a few thousand unknowns) PARDISO's per-call set-up dominates (measured 0.23 s vs 0.09 s
    for a 60-triangle section) and its MKL threads compete with other work.
    """
    # lazy: heavy (sectionproperties); scipy's spsolve only with this patch
    import sectionproperties.analysis.solver as solver
    from scipy.sparse.linalg import spsolve

    old = solver.sp_solve
    solver.sp_solve = spsolve
    try:
        yield
    finally:
        solver.sp_solve = old


def _combine(props: list[SectionProperties], nu: float) -> SectionProperties:
    a = np.array([p.area for p in props])
    c = np.array([p.centroid for p in props])
    cg = (a[:, None] * c).sum(0) / a.sum()
    d = c - cg
    iy = sum(p.iy for p in props) + float(np.sum(a * d[:, 1] ** 2))
    iz = sum(p.iz for p in props) + float(np.sum(a * d[:, 0] ** 2))
    iyz = sum(p.iyz for p in props) + float(np.sum(a * d[:, 0] * d[:, 1]))
    sc = (a[:, None] * np.array([p.shear_centre for p in props])).sum(0) / a.sum()
    return SectionProperties(
        area=float(a.sum()), iy=iy, iz=iz, iyz=iyz, j=sum(p.j for p in props),
        ky=float(sum(p.ky * p.area for p in props) / a.sum()),
        kz=float(sum(p.kz * p.area for p in props) / a.sum()),
        centroid=(float(cg[0]), float(cg[1])), shear_centre=(float(sc[0]), float(sc[1])),
        nu=nu, elements=sum(p.elements for p in props),
    )


def clear_cache() -> None:
    """Forget the in-memory section results (for tests and benchmarks; the disk store stays)."""
    _stored.cache_clear()
    _cached.cache_clear()
