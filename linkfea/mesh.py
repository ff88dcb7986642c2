"""Mesh stage: a :class:`linkfea.shapes.ShapeBuild` meshed by gmsh into a :class:`LinkMesh`.

(The generator is being written; the data contract below is fixed.)
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from typing import Any, Iterator, Mapping

import numpy as np

#: Node order of second-order tetrahedra in :attr:`LinkMesh.elements`: gmsh's and
#: meshio's ``tetra10``: vertices 0-3, then mid-edge nodes of edges
#: (0,1), (1,2), (0,2), (0,3), (2,3), (1,3).
TET10_EDGES = ((0, 1), (1, 2), (0, 2), (0, 3), (2, 3), (1, 3))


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
        Triangles of the reference surfaces (same order as ``elements``'s faces), for area weights.
    order : int
        1 or 2.
    stats : mapping
        Figures of the mesher: ``nodes``, ``elements``, ``seconds``, ``size`` (mm), ...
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
