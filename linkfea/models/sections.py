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

Composite sections (:func:`composite_section`: a cut through several material regions, e.g. a
steel insert in an aluminium box or a fitting in a tube's bore) are given in *transformed* form:
the :class:`SectionProperties` of the homogeneous section of reference moduli ``(E_ref, G_ref)``
that has the same rigidities, ``area = EA/E_ref``, ``iy, iz, iyz = EI/E_ref``, ``j = GJ/G_ref``,
shear areas ``= G A_s / G_ref``, the centroid the modulus-weighted (elastic) centroid.  Every beam
formula that takes ``(section, E_ref, G_ref)`` then uses the composite rigidities unchanged.  Each
part enters by its beam moduli ``(E, G)``: for an isotropic material ``E`` and ``E/2(1+ν)``; for an
anisotropic one the axial modulus along the link x axis ``E = 1/S'11`` and the x–y shear modulus
``G = 1/S'66`` of its compliance in the link frame (E1 and G12 for axes ``link`` or
``cylindrical``; :func:`linkfea.materials.region_beam_moduli`).  sectionproperties' composite
formulation (every integral, the warping ones too, weighted by one modulus per material), on its
compound mesh (:func:`compound_mesh`), evaluated by :mod:`.warping` (:func:`reference_composite_section`
runs sectionproperties itself, for tests), is used twice: EA, EI and the elastic centroid from an analysis weighted by ``E`` (exact: the
transformed-section method); GJ, the shear areas and the shear centre from a second one weighted
by ``G`` (the Saint-Venant torsion of a composite section is exactly the ``G``-weighted warping
problem; the flexure problem behind the shear areas and the shear centre mixes ``E`` and ``G``, so
those two are exact when ``G/E`` is the same in every part — isotropic parts of one ν — and an
approximation otherwise; for sections symmetric about both axes the shear centre is the centroid
either way).  Anisotropic parts take their shear coefficients at ν = 0 (Cowper's k at ν = 0), as a
homogeneous anisotropic section does.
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
from .warping import element_areas, warping_analysis, weighted_geometry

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
    nodes, t6, _ = compound_mesh([poly], max_area)
    return nodes, t6


def _part_input(poly):
    """sectionproperties' ``Geometry(poly)`` input: rounded polygon, points, facets, control point, holes."""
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
    return g, points, facets, g.representative_point().coords[0], holes


def compound_mesh(polys, max_area: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(nodes, tri6, part)``: the mesh sectionproperties' ``CompoundGeometry`` of ``polys`` makes.

    One polygon: ``Geometry(poly).create_mesh(max_area)``; several (the parts of a composite
    section, meeting on common vertices): ``CompoundGeometry([...]).create_mesh([max_area] * n)``
    — the parts' points merged where equal, their facets renumbered, one region per part at its
    representative point (its index is each triangle's ``part``), holes at the representative
    points of the union's interiors.  The same input to the same mesher (CyTriangle, switches
    ``pq30.0Aao2``) without importing ``sectionproperties.pre.geometry`` (matplotlib, numba: ~3 s
    CPU in a fresh process); tests/test_fast_sections.py and tests/test_composite_beams.py check
    the arrays equal sectionproperties'.  ``tri6`` is in the ``Tri6`` order (mid-nodes of edges
    0-1, 1-2, 2-0).
    """
    import cytriangle  # lazy: only for section meshes
    from shapely.geometry import (  # lazy: only for section analysis
        MultiPolygon,
        Polygon,
    )
    from shapely.ops import unary_union  # lazy: only for section analysis

    inputs = [_part_input(p) for p in polys]
    if len(inputs) == 1:
        _, points, facets, cp, holes = inputs[0]
        cps = [cp]
    else:
        points, facets, cps, seen = [], [], [], {}
        for _, pts, fcs, cp, _ in inputs:
            for q in pts:
                if q not in seen:
                    seen[q] = len(points)
                    points.append(q)
            facets += [(seen[pts[i]], seen[pts[j]]) for i, j in fcs]
            cps.append(cp)
        whole = unary_union([g for g, *_ in inputs])
        whole = whole.buffer(whole.area * 1e-9)   # sectionproperties' SCALE_CONSTANT
        comps = whole.geoms if isinstance(whole, MultiPolygon) else [whole]
        holes = [Polygon(r).representative_point().coords[0] for c in comps for r in c.interiors]
    tri = {"vertices": points, "segments": facets,
           "regions": [[cp[0], cp[1], i, max_area] for i, cp in enumerate(cps)]}
    if holes:
        tri["holes"] = holes
    mesh = cytriangle.triangulate(tri, f"pq{_SP_MIN_ANGLE:.1f}Aao2")
    t6 = np.array(mesh["triangles"], dtype=int)
    t6[:, [3, 4, 5]] = t6[:, [5, 3, 4]]     # the mesher's mid-node order -> Tri6's (as sectionproperties' Section)
    part = np.asarray(mesh["triangle_attributes"], dtype=float).reshape(len(t6), -1)[:, 0].astype(int)
    return np.asarray(mesh["vertices"], dtype=float), t6, part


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


@dataclass(frozen=True)
class PartModuli:
    """The beam moduli of one part of a composite section.

    Attributes
    ----------
    E : float
        Axial (Young's) modulus along the link x axis, MPa.
    G : float
        Shear modulus for the x–y and x–z (and torsional) shear, MPa.
    nu : float
        Poisson's ratio for the shear coefficients (0 for an anisotropic part).
    """

    E: float
    G: float
    nu: float


def scaled_section(s: SectionProperties, m: PartModuli, e_ref: float, g_ref: float) -> SectionProperties:
    """The transformed form (reference ``e_ref``, ``g_ref``, MPa) of a homogeneous section ``s`` of moduli ``m``."""
    fe, fg = m.E / e_ref, m.G / g_ref
    if fe == 1.0 and fg == 1.0:
        return s
    return dataclasses.replace(s, area=s.area * fe, iy=s.iy * fe, iz=s.iz * fe, iyz=s.iyz * fe, j=s.j * fg,
                               ky=s.ky * fg / fe, kz=s.kz * fg / fe)


def composite_section(parts, *, e_ref: float, g_ref: float, elements: int = 300) -> SectionProperties:
    """Transformed constants (see the module docstring) of a section made of several materials.

    Parameters
    ----------
    parts : sequence of (shapely polygon, PartModuli)
        The regions of the cut (in the link's ``(y, z)`` plane, mm) and their beam moduli.  Parts
        that touch must meet on common vertices (:func:`linkfea.models.surface.link_region_sections`
        cuts them so).
    e_ref, g_ref : float
        Reference moduli, MPa: the beam formulas are then used with ``E = e_ref``, ``G = g_ref``.
    elements : int
        Target number of section mesh triangles, all parts together.

    Returns
    -------
    SectionProperties
        ``area = EA/e_ref``, ``iy, iz, iyz = EI/e_ref`` about the elastic centroid, ``j = GJ/g_ref``,
        ``ky A, kz A = G A_s/g_ref``, ``centroid`` the elastic centroid, ``shear_centre`` from the
        ``G``-weighted analysis.  A single material is :func:`section_properties` scaled exactly.

    >>> from shapely import box
    >>> steel, alu = PartModuli(210e3, 80e3, 0.3), PartModuli(70e3, 26e3, 0.33)
    >>> s = composite_section([(box(-10, -5, 0, 5), steel), (box(0, -5, 10, 5), alu)], e_ref=70e3, g_ref=26e3)
    >>> round(s.area, 6), round(s.centroid[0], 6)   # (3 + 1) × 100 mm²; (−5·3 + 5·1)/4 mm
    (400.0, -2.5)
    """
    from shapely.ops import unary_union  # lazy: only for section analysis

    parts = [(p, m) for p, m in parts if not p.is_empty and p.area > 0]
    if not parts:
        raise GeometryError("the composite section has no part of positive area")
    if not (e_ref > 0 and g_ref > 0):
        raise InputError(f"reference moduli {e_ref!r}, {g_ref!r}: must be > 0 (MPa)")
    mods = {m for _, m in parts}
    if len(mods) == 1:
        m = parts[0][1]
        shape = unary_union([p for p, _ in parts]) if len(parts) > 1 else parts[0][0]
        return scaled_section(section_properties(shape, nu=m.nu, elements=elements), m, e_ref, g_ref)
    whole = unary_union([p for p, _ in parts])
    comps = list(getattr(whole, "geoms", [whole]))
    total = whole.area
    out = []
    for comp in comps:  # each connected piece on its own (their warping is independent), then combined
        mine = [(p.intersection(comp), m) for p, m in parts]
        mine = [(p, m) for p, m in mine if p.area > 1e-12 * total]
        n = max(10, int(round(elements * comp.area / total)))
        if len({m for _, m in mine}) == 1:
            out.append(composite_section(mine, e_ref=e_ref, g_ref=g_ref, elements=n))
            continue
        y0, z0, y1, z1 = comp.bounds
        key = tuple((_part_key(p, y0, z0, float(np.hypot(y1 - y0, z1 - z0)) or 1.0), m.E, m.G, m.nu)
                    for p, m in mine)
        c = _composite_cached(key, float(e_ref), float(g_ref), n)
        out.append(dataclasses.replace(c, centroid=(c.centroid[0] + y0, c.centroid[1] + z0),
                                       shear_centre=(c.shear_centre[0] + y0, c.shear_centre[1] + z0)))
    return out[0] if len(out) == 1 else _combine(out, out[0].nu)


def _part_key(poly, y0: float, z0: float, size: float) -> bytes:
    """WKB of ``poly`` moved by ``(−y0, −z0)``, coordinates rounded to :data:`KEY_ROUND` of ``size``
    (no simplification: the parts must keep their common vertices)."""
    import shapely  # lazy: only for section analysis
    import shapely.affinity  # lazy: only for section analysis

    q = shapely.affinity.translate(poly, -y0, -z0)
    q = shapely.transform(q, lambda c: np.round(c / (KEY_ROUND * size)) * (KEY_ROUND * size))
    return shapely.normalize(q).wkb


@functools.lru_cache(maxsize=1024)
def _composite_cached(key, e_ref: float, g_ref: float, elements: int) -> SectionProperties:
    """Memory first, then the on-disk store (keyed by every part's shape AND moduli, the reference
    moduli and the mesh setting: :func:`linkfea.models.section_cache.composite_key_material`),
    then computed by :func:`_composite_fast`."""
    material = section_cache.composite_key_material(
        [(k, E, G, nu) for k, E, G, nu in key], e_ref, g_ref, elements)
    return section_cache.get_or_compute_material(material, lambda: _composite_fast(key, e_ref, g_ref, elements),
                                                 decode_record)


def _composite_parts(key):
    """The key's parts as (polygon, (E, G, nu)), MultiPolygons split (one Geometry per polygon)."""
    from shapely import wkb as shapely_wkb  # lazy: only for section analysis

    out = []
    for k, E, G, nu in key:
        p = shapely_wkb.loads(k)
        out += [(q, (E, G, nu)) for q in getattr(p, "geoms", [p])]
    return out


def _composite_fast(key, e_ref: float, g_ref: float, elements: int) -> SectionProperties:
    """One connected composite section: sectionproperties' compound mesh and composite formulation,
    evaluated by :mod:`.warping` (an ``E``-weighted geometric analysis; a ``G``-weighted warping one
    with sectionproperties' effective ν)."""
    parts = _composite_parts(key)
    area = sum(p.area for p, _ in parts)
    try:
        nodes, t6, part = compound_mesh([p for p, _ in parts], 1.5 * area / elements)
        mods = np.array([m for _, m in parts], dtype=float)[part]          # (E, 3): E, G, nu per element
        ea, cx, cy, eixx, eiyy, eixy = weighted_geometry(nodes, t6, mods[:, 0])
        # sectionproperties' G-weighted run: Material(elastic_modulus=G, poissons_ratio=nu), whose
        # own shear modulus G/2(1+nu) gives nu_eff = Σ G A / (2 Σ G A / 2(1+nu)) − 1
        a_el = element_areas(nodes, t6)
        ga = float(np.sum(a_el * mods[:, 1]))
        gga = float(np.sum(a_el * mods[:, 1] / (2 * (1 + mods[:, 2]))))
        nu_eff = ga / (2 * gga) - 1
        r = warping_analysis(nodes, t6, nu_eff, weights=mods[:, 1])
    except Exception as exc:  # triangle raises plain exceptions
        raise GeometryError(f"the composite section analysis failed on {len(parts)} parts, area "
                            f"{area:.6g} mm²: {exc}") from exc
    a = float(ea / e_ref)
    out = SectionProperties(
        area=a, iy=float(eixx / e_ref), iz=float(eiyy / e_ref), iyz=float(eixy / e_ref),
        j=float(r.j / g_ref), ky=float(r.asx / g_ref / a), kz=float(r.asy / g_ref / a),
        centroid=(float(cx), float(cy)), shear_centre=(float(r.scx), float(r.scy)),
        nu=float(nu_eff), elements=int(r.elements),
    )
    logger.debug("composite section EA=%.6g EIy=%.6g EIz=%.6g GJ=%.6g", ea, eixx, eiyy, r.j)
    return out


def reference_composite_section(key, e_ref: float, g_ref: float, elements: int) -> SectionProperties:
    """The same constants by sectionproperties' own ``CompoundGeometry`` and ``Section`` (the path
    before the vectorised one; for tests and benchmarks, ~100× slower).  ``key`` as
    :func:`composite_section` builds it: ((part WKB, E, G, nu), ...)."""
    # lazy: heavy (sectionproperties)
    from sectionproperties.analysis.section import Section
    from sectionproperties.pre.geometry import CompoundGeometry, Geometry
    from sectionproperties.pre.pre import Material

    parts = _composite_parts(key)
    area = sum(p.area for p, _ in parts)
    max_area = 1.5 * area / elements

    def analysed(weights, warping: bool):
        geoms = []
        for i, (p, (w, nu)) in enumerate(zip([p for p, _ in parts], weights)):
            mat = Material(f"part{i}", elastic_modulus=float(w), poissons_ratio=float(nu), yield_strength=1.0,
                           density=1.0, color="w")
            geoms.append(Geometry(p, material=mat))
        geom = CompoundGeometry(geoms)
        geom.create_mesh(mesh_sizes=[max_area] * len(geoms))
        sec = Section(geom)
        with warnings.catch_warnings(), _superlu():
            warnings.simplefilter("ignore", RuntimeWarning)
            sec.calculate_geometric_properties()
            if warping:
                sec.calculate_warping_properties()
        return sec

    se = analysed([(E, nu) for _, (E, _, nu) in parts], warping=False)
    sg = analysed([(G, nu) for _, (_, G, nu) in parts], warping=True)
    ea = se.get_ea()
    ixx, iyy, ixy = se.get_eic()
    gsx, gsy = sg.get_eas()
    a = float(ea / e_ref)
    return SectionProperties(
        area=a, iy=float(ixx / e_ref), iz=float(iyy / e_ref), iyz=float(ixy / e_ref),
        j=float(sg.get_ej() / g_ref), ky=float(gsx / g_ref / a), kz=float(gsy / g_ref / a),
        centroid=tuple(float(c) for c in se.get_c()), shear_centre=tuple(float(c) for c in sg.get_sc()),
        nu=float(sg.get_nu_eff()), elements=len(sg.elements),
    )


def clear_cache() -> None:
    """Forget the in-memory section results (for tests and benchmarks; the disk store stays)."""
    _stored.cache_clear()
    _cached.cache_clear()
    _composite_cached.cache_clear()
