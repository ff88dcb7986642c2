"""Mesh stage: a :class:`linkfea.shapes.ShapeBuild` meshed by gmsh into a :class:`LinkMesh`.

:func:`generate` builds a family's OpenCASCADE solids inside a gmsh session,
fragments link and pseudo-rigid block so that they share their interface
(conformal mesh), names the physical groups ``link``, ``block``, ``clamp`` and
``reference``, meshes with second-order tetrahedra (HXT) and returns plain
arrays in the link frame (see :mod:`linkfea.conventions`).
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Iterator, Mapping

import numpy as np

from .errors import GeometryError, InputError

logger = logging.getLogger(__name__)

#: Node order of second-order tetrahedra in :attr:`LinkMesh.elements`: gmsh's and
#: meshio's ``tetra10``: vertices 0-3, then mid-edge nodes of edges
#: (0,1), (1,2), (0,2), (0,3), (2,3), (1,3).
TET10_EDGES = ((0, 1), (1, 2), (0, 2), (0, 3), (2, 3), (1, 3))
#: Node order of second-order triangles in :attr:`LinkMesh.reference_faces` (gmsh ``triangle6``):
#: vertices 0-2, then mid-edge nodes of edges (0,1), (1,2), (2,0).
TRI6_EDGES = ((0, 1), (1, 2), (2, 0))
#: Column permutation from gmsh's tetra10 order to VTK's (used by meshio's VTU writer).
GMSH_TO_VTK_TET10 = (0, 1, 2, 3, 4, 5, 6, 7, 9, 8)

#: Empirical P2 node count ≈ a·V/h³ + b·S/h² (V volume, S boundary area, h size), fitted to gmsh
#: HXT meshes of the 300×20×10 box at h = 2…6 mm (within 4 %); P1 has about 1/7 of the nodes.
_NODES_VOLUME_P2 = 4.9
_NODES_AREA_P2 = 4.5
_P1_FRACTION = 1.0 / 7.0

_ALGORITHMS = {"hxt": 10, "delaunay": 1, "frontal": 4, "mmg3d": 7}


@dataclass(frozen=True, eq=False)
class LinkMesh:
    """A tetrahedral mesh of a link (and of its pseudo-rigid block), in the link frame.

    Attributes
    ----------
    nodes : (N, 3) float
        Node coordinates, mm, link frame (origin at the reference point).
    elements : (M, 4) or (M, 10) int
        Tetrahedra, node indices into ``nodes``; order 2 uses :data:`TET10_EDGES`.
    region : (M,) int
        0 for elements of the link, 1 for elements of the pseudo-rigid block.
    clamp_nodes : (nc,) int
        Nodes on the clamped surfaces (all their displacements are zero).
    reference_nodes : (nr,) int
        Nodes on the reference surfaces (the link side of the link/reference-body interface).
    reference_faces : (F, 3) or (F, 6) int
        Triangles of the reference surfaces (gmsh order, :data:`TRI6_EDGES`), for area weights.
    order : int
        1 or 2.
    stats : mapping
        Figures of the mesher: ``nodes``, ``elements``, ``dofs``, ``seconds``, ``size`` (mm),
        ``order``, ``volume`` (mesh volume of region 0, mm³), ``block_elements``,
        ``estimated_dofs``.
    """

    nodes: np.ndarray
    elements: np.ndarray
    region: np.ndarray
    clamp_nodes: np.ndarray
    reference_nodes: np.ndarray
    reference_faces: np.ndarray
    order: int
    stats: Mapping[str, Any] = field(default_factory=dict)

    @property
    def block_nodes(self) -> np.ndarray:
        """Nodes of the pseudo-rigid block (empty if there is none), including the interface."""
        return np.unique(self.elements[self.region == 1])

    @property
    def dofs(self) -> int:
        """Number of displacement degrees of freedom before constraints (3 per node)."""
        return 3 * len(self.nodes)

    @property
    def has_block(self) -> bool:
        """Whether the mesh contains pseudo-rigid block elements (region 1)."""
        return bool(np.any(self.region == 1))

    def transformed(self, R, p) -> "LinkMesh":
        """The same mesh with nodes ``x' = R x + p`` (a rigid placement; used by invariance tests)."""
        R = np.asarray(R, float)
        nodes = self.nodes @ R.T + np.asarray(p, float)
        return LinkMesh(nodes, self.elements, self.region, self.clamp_nodes, self.reference_nodes,
                        self.reference_faces, self.order, dict(self.stats))


@dataclass(frozen=True)
class MeshOptions:
    """How to mesh a link.

    Parameters
    ----------
    size
        Target element size, mm (gmsh ``Mesh.MeshSizeMax``), > 0.
    order
        Element order, 1 (tet4) or 2 (tet10, default; P1 is far too stiff for this use).
    max_dofs
        Refuse a mesh with more displacement DOFs than this unless ``force``.
    force
        Mesh even beyond ``max_dofs``.
    algorithm
        gmsh 3-D algorithm: ``"hxt"`` (default, fast), ``"delaunay"``, ``"frontal"``, ``"mmg3d"``.
    """

    size: float
    order: int = 2
    max_dofs: int = 1_500_000
    force: bool = False
    algorithm: str = "hxt"


def check_options(options: MeshOptions, *, source: str | None = None) -> None:
    """Raise :class:`InputError` for an invalid :class:`MeshOptions`."""
    s = options.size
    if isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(s) or s <= 0:
        raise InputError(f"{s!r}: must be a number > 0 (mm)", source=source, field="mesh.size")
    if options.order not in (1, 2) or isinstance(options.order, bool):
        raise InputError(f"{options.order!r}: must be 1 or 2", source=source, field="mesh.order")
    if options.algorithm not in _ALGORITHMS:
        raise InputError(f"{options.algorithm!r}: must be one of {', '.join(_ALGORITHMS)}",
                         source=source, field="mesh.algorithm")


def estimate_dofs(volume: float, area: float, size: float, order: int) -> int:
    """Rough number of displacement DOFs gmsh produces for a solid of ``volume`` (mm³) and
    boundary ``area`` (mm²) at element ``size`` (mm)."""
    nodes = _NODES_VOLUME_P2 * volume / size**3 + _NODES_AREA_P2 * area / size**2
    return int(3 * nodes * (1.0 if order == 2 else _P1_FRACTION))


def block_for(family_module, params: Mapping[str, Any], reference: str):
    """The :class:`~linkfea.shapes.BlockOptions` that reference model ``reference`` needs.

    ``None`` unless ``reference == "block"``.  The thickness is the family's
    ``default_block_thickness(params)`` if it has one, else half the smallest
    cross-section dimension found among ``params`` (``width``, ``height``,
    ``outer_diameter``), else 10 mm.
    """
    from .shapes import BlockOptions

    if reference != "block":
        return None
    fn = getattr(family_module, "default_block_thickness", None)
    if fn is not None:
        return BlockOptions(thickness=float(fn(params)))
    dims = [float(params[k]) for k in ("width", "height", "outer_diameter") if k in params]
    return BlockOptions(thickness=0.5 * min(dims) if dims else 10.0)


def generate(family_module, params: Mapping[str, Any], options: MeshOptions, *, block=None,
             source: str | None = None) -> LinkMesh:
    """Mesh one link (and its pseudo-rigid block) with gmsh.

    Parameters
    ----------
    family_module
        A family of :mod:`linkfea.shapes` (has ``build``).
    params
        Validated family parameters (mm).
    options
        Mesh size, order, DOF limit.
    block
        :class:`~linkfea.shapes.BlockOptions` to add the pseudo-rigid block, or ``None``.
    source
        File the spec came from, for error messages.

    Returns
    -------
    LinkMesh

    Raises
    ------
    InputError
        Invalid options, or a mesh beyond ``options.max_dofs`` (estimated before meshing
        from the volume and the size, checked again after) without ``options.force``.
    GeometryError
        gmsh failed, or the clamp or reference selector matched no surface.
    """
    check_options(options, source=source)
    t0 = time.perf_counter()
    with gmsh_session(getattr(family_module, "NAME", "link")) as gmsh:
        try:
            build = family_module.build(dict(params), block=block)
            link_vols, block_vols = _fragment(gmsh, build)
        except GeometryError:
            raise
        except Exception as exc:  # gmsh raises plain Exception
            raise GeometryError(f"gmsh could not build the geometry of {source or 'the link'}: "
                                f"{_one_line(exc)}") from None
        occ = gmsh.model.occ
        volume = sum(occ.getMass(3, t) for t in link_vols)
        vol_all = volume + sum(occ.getMass(3, t) for t in block_vols)
        skin = gmsh.model.getBoundary([(3, t) for t in link_vols + block_vols], combined=False)
        area = sum(occ.getMass(2, abs(t)) for _, t in skin)
        est = estimate_dofs(vol_all, area, float(options.size), options.order)
        _check_limit(est, options, source, "estimated")
        clamp_s, ref_s = _select(gmsh, build, link_vols, source)
        _groups(gmsh, link_vols, block_vols, clamp_s, ref_s)
        _mesh(gmsh, options, source)
        out = _extract(gmsh, link_vols, block_vols, clamp_s, ref_s, options.order)
    nodes, elements, region, clamp, ref, faces = out
    mesh_volume = float(element_volumes(nodes, elements[region == 0]).sum())
    stats = {
        "nodes": int(len(nodes)),
        "elements": int(len(elements)),
        "block_elements": int(np.count_nonzero(region == 1)),
        "dofs": int(3 * len(nodes)),
        "estimated_dofs": int(est),
        "seconds": time.perf_counter() - t0,
        "size": float(options.size),
        "order": int(options.order),
        "volume": mesh_volume,
        "geometry_volume": float(volume),
    }
    _check_limit(stats["dofs"], options, source, "meshed")
    logger.info("meshed %d nodes, %d elements, %d DOFs in %.2f s", stats["nodes"], stats["elements"],
                stats["dofs"], stats["seconds"])
    return LinkMesh(nodes, elements, region, clamp, ref, faces, options.order, stats)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _check_limit(dofs: int, options: MeshOptions, source, what: str) -> None:
    if dofs > options.max_dofs and not options.force:
        raise InputError(
            f"{options.size!r} mm gives {dofs:,} {what} DOFs, above the limit of {options.max_dofs:,}; "
            "use a larger mesh size, raise the limit or force",
            source=source, field="mesh.size")


def _fragment(gmsh, build) -> tuple[list[int], list[int]]:
    occ = gmsh.model.occ
    link = [(3, t) for t in build.link]
    blk = [(3, t) for t in build.block]
    if blk or len(link) > 1:
        _, mapping = occ.fragment(link, blk)
        occ.synchronize()
        link_vols = sorted({t for m in mapping[: len(link)] for d, t in m if d == 3})
        block_vols = sorted({t for m in mapping[len(link):] for d, t in m if d == 3} - set(link_vols))
    else:
        occ.synchronize()
        link_vols, block_vols = [t for _, t in link], []
    if not link_vols:
        raise GeometryError("the family built no link volume")
    return link_vols, block_vols


def _select(gmsh, build, link_vols, source) -> tuple[list[int], list[int]]:
    from .shapes.selectors import select_surfaces

    bnd = gmsh.model.getBoundary([(3, t) for t in link_vols], combined=True, oriented=False)
    cands = sorted({abs(t) for d, t in bnd if d == 2})
    clamp = select_surfaces(build.clamp, cands)
    ref = select_surfaces(build.reference, cands)
    where = f"{source}: " if source else ""
    if not clamp:
        raise GeometryError(f"{where}the clamp selector {build.clamp} matched none of the link's "
                            f"{len(cands)} boundary surfaces")
    if not ref:
        raise GeometryError(f"{where}the reference selector {build.reference} matched none of the "
                            f"link's {len(cands)} boundary surfaces")
    if set(clamp) & set(ref):
        raise GeometryError(f"{where}surfaces {sorted(set(clamp) & set(ref))} are both clamped and reference")
    return clamp, ref


def _groups(gmsh, link_vols, block_vols, clamp, ref) -> None:
    m = gmsh.model
    m.setPhysicalName(3, m.addPhysicalGroup(3, link_vols), "link")
    if block_vols:
        m.setPhysicalName(3, m.addPhysicalGroup(3, block_vols), "block")
    m.setPhysicalName(2, m.addPhysicalGroup(2, clamp), "clamp")
    m.setPhysicalName(2, m.addPhysicalGroup(2, ref), "reference")


def _mesh(gmsh, options: MeshOptions, source) -> None:
    opt = gmsh.option
    opt.setNumber("Mesh.MeshSizeMax", float(options.size))
    opt.setNumber("Mesh.MeshSizeMin", 0.0)
    opt.setNumber("Mesh.MeshSizeFromCurvature", 12)  # at least 12 elements around a full circle
    opt.setNumber("Mesh.Algorithm3D", _ALGORITHMS[options.algorithm])
    opt.setNumber("Mesh.ElementOrder", int(options.order))
    opt.setNumber("Mesh.HighOrderOptimize", 0)
    opt.setNumber("General.NumThreads", 1)  # HXT with more threads is not deterministic
    try:
        gmsh.model.mesh.generate(3)
    except Exception as exc:
        raise GeometryError(f"gmsh could not mesh {source or 'the link'} at size {options.size!r} mm: "
                            f"{_one_line(exc)}") from None


def _extract(gmsh, link_vols, block_vols, clamp_s, ref_s, order):
    mesh = gmsh.model.mesh
    tags, coords, _ = mesh.getNodes()
    tags = np.asarray(tags, dtype=np.int64)
    coords = np.asarray(coords, dtype=float).reshape(-1, 3)
    etype = 11 if order == 2 else 4
    ftype = 9 if order == 2 else 2
    nper = 10 if order == 2 else 4

    def elems(dim, ents, typ, n):
        blocks = []
        for t in ents:
            e = mesh.getElementsByType(typ, t)[1]
            blocks.append(np.asarray(e, dtype=np.int64).reshape(-1, n))
        return np.concatenate(blocks) if blocks else np.zeros((0, n), np.int64)

    el_link = elems(3, link_vols, etype, nper)
    el_block = elems(3, block_vols, etype, nper)
    if len(el_link) == 0:
        raise GeometryError("gmsh produced no tetrahedra for the link")
    faces = elems(2, ref_s, ftype, 6 if order == 2 else 3)
    clamp_tags = np.unique(np.concatenate([np.asarray(mesh.getNodes(2, s, includeBoundary=True)[0],
                                                      dtype=np.int64) for s in clamp_s]))
    allel = np.concatenate([el_link, el_block])
    used = np.unique(allel)
    lookup = np.full(int(max(tags.max(), used.max())) + 1, -1, dtype=np.int64)
    lookup[tags] = np.arange(len(tags))
    pos = lookup[used]
    if np.any(pos < 0):
        raise GeometryError("gmsh returned elements referring to unknown nodes")
    renum = np.full(len(lookup), -1, dtype=np.int64)
    renum[used] = np.arange(len(used))
    nodes = coords[pos]
    elements = renum[allel]
    region = np.concatenate([np.zeros(len(el_link), np.int8), np.ones(len(el_block), np.int8)])
    ref_faces = renum[faces]
    clamp = renum[clamp_tags]
    clamp = np.unique(clamp[clamp >= 0])
    ref = np.unique(ref_faces)
    if np.any(ref < 0) or len(clamp) == 0:
        raise GeometryError("the clamp or reference surface has no mesh nodes")
    return nodes, elements, region, clamp, ref, ref_faces


def element_volumes(nodes: np.ndarray, elements: np.ndarray) -> np.ndarray:
    """Volumes of tetrahedra (mm³): straight-sided for tet4, isoparametric (exact for P2) for tet10."""
    from .solve import tet_gradients  # the isoparametric kernel lives with the assembly

    _, wdet = tet_gradients(nodes, elements)
    return wdet.sum(axis=1)


def to_meshio(mesh: LinkMesh, point_data: dict | None = None):
    """The mesh as a :class:`meshio.Mesh` (VTK node order), for ParaView.

    ``point_data`` maps names to (N,) or (N, k) arrays; ``cell_data["region"]`` is 0/1.
    """
    import meshio

    if mesh.order == 2:
        cells = [("tetra10", np.asarray(mesh.elements)[:, GMSH_TO_VTK_TET10])]
    else:
        cells = [("tetra", np.asarray(mesh.elements))]
    return meshio.Mesh(np.asarray(mesh.nodes), cells, point_data=dict(point_data or {}),
                       cell_data={"region": [np.asarray(mesh.region, dtype=np.int32)]})


@contextlib.contextmanager
def gmsh_session(name: str = "link", *, verbosity: int = 0) -> Iterator[Any]:
    """Open gmsh (a process-wide singleton) for one model and always close it.

    >>> with gmsh_session() as gmsh:
    ...     _ = gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
    ...     gmsh.model.occ.synchronize()
    ...     len(gmsh.model.getEntities(3))
    1
    """
    import gmsh

    if gmsh.isInitialized():
        gmsh.finalize()
    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 1 if verbosity > 0 else 0)
        gmsh.option.setNumber("General.Verbosity", verbosity)
        gmsh.model.add(name)
        yield gmsh
    finally:
        gmsh.finalize()
