"""A link's outer surface and its six unit-load displacement fields, compact enough to cache.

The report draws every FEA link (shaded surface, clamp and reference body in their own colours)
and its deformed shape under each of the six unit loads.  A study usually serves its links from
the cache, which stores matrices; re-solving to draw would cost the whole FEA again.  So the link
stage keeps, next to the compliance, a :class:`LinkSurface`:

* the boundary triangles of the tetrahedral mesh on its *corner* nodes (a P2 mesh's mid-edge nodes
  add nothing a picture needs), each labelled ``link``, ``clamp`` (all three corners clamped) or
  ``reference`` (a face of the pseudo-rigid block, or, for the ``rigid``/``distributing`` models, a
  triangle of the reference surface);
* the six displacement fields ``u[j]`` (unit load ``j`` = Fx … Mz, mm per N or per N·mm) at those
  nodes;
* above :data:`MAX_TRIANGLES` triangles, a vertex-clustering decimation (vertices snapped to a grid,
  each cluster replaced by its mean position and mean displacements, collapsed triangles dropped).

Serialised by :meth:`LinkSurface.to_bytes` as a compressed ``.npz`` (float32; a few hundred kB at
most), stored as the ``surface.npz`` artifact of the link's cache entry
(:meth:`linkfea.cache.Cache.put`), covered by the entry's checksum.
"""

from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np

#: Triangle labels.
LABELS = ("link", "clamp", "reference")
#: Above this many boundary triangles the surface is decimated (the pictures are ~500 px wide).
MAX_TRIANGLES = 6000
#: Version of the ``.npz`` layout.
FORMAT = 1

_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])


@dataclass(frozen=True, eq=False)
class LinkSurface:
    """Boundary triangles of a link mesh with the six unit-load displacement fields.

    Attributes
    ----------
    points : (n, 3) float
        Vertex coordinates, mm, link frame.
    triangles : (m, 3) int
        Vertex indices, outward oriented.
    labels : (m,) int
        Index into :data:`LABELS` (0 link, 1 clamp, 2 reference body).
    displacements : (6, n, 3) float
        Displacement of each vertex under the unit loads Fx, Fy, Fz (1 N), Mx, My, Mz (1 N·mm), mm.
    source_triangles : int
        Boundary triangles before decimation.
    """

    points: np.ndarray
    triangles: np.ndarray
    labels: np.ndarray
    displacements: np.ndarray
    source_triangles: int

    @property
    def decimated(self) -> bool:
        return len(self.triangles) < self.source_triangles

    def vertices_of(self, label: str) -> np.ndarray:
        """Indices of the vertices of the triangles labelled ``label`` (one of :data:`LABELS`)."""
        return np.unique(self.triangles[self.labels == LABELS.index(label)])

    def to_bytes(self) -> bytes:
        buf = io.BytesIO()
        np.savez_compressed(buf, format=np.array(FORMAT), points=self.points.astype(np.float32),
                            triangles=self.triangles.astype(np.int32), labels=self.labels.astype(np.int8),
                            displacements=self.displacements.astype(np.float32),
                            source_triangles=np.array(self.source_triangles))
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> "LinkSurface":
        """Inverse of :meth:`to_bytes`; ``ValueError`` for an unknown layout."""
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            if int(z["format"]) != FORMAT:
                raise ValueError(f"surface format {int(z['format'])}: this linkfea reads {FORMAT}")
            return cls(z["points"].astype(float), z["triangles"].astype(np.int64), z["labels"].astype(np.int64),
                       z["displacements"].astype(float), int(z["source_triangles"]))


def boundary_triangles(mesh) -> tuple[np.ndarray, np.ndarray]:
    """Outward-oriented boundary triangles (corner nodes) of a :class:`linkfea.mesh.LinkMesh` and their labels."""
    tets = np.asarray(mesh.elements)[:, :4].astype(np.int64)
    faces = tets[:, _FACES].reshape(-1, 3)                       # (4M, 3), outward for a positive tet
    owner = np.repeat(np.arange(len(tets)), 4)
    key = np.sort(faces, axis=1)
    if len(mesh.nodes) < 2**21:          # one int64 per face: a 1-D unique, ~10x faster than axis=0
        key = (key[:, 0] << 42) | (key[:, 1] << 21) | key[:, 2]
    _, first, counts = np.unique(key, axis=0, return_index=True, return_counts=True)
    once = first[counts == 1]
    tri, own = faces[once], owner[once]
    # orient outward whatever the tet's sign: the normal must point away from the opposite vertex
    X = np.asarray(mesh.nodes, float)
    T4 = tets[own]
    in_face = (T4[:, :, None] == tri[:, None, :]).any(-1)        # (m, 4): which tet corners are on the face
    opp = T4[np.arange(len(own)), np.argmin(in_face, axis=1)]
    a, b, c = X[tri[:, 0]], X[tri[:, 1]], X[tri[:, 2]]
    n = np.cross(b - a, c - a)
    inward = np.einsum("ij,ij->i", n, X[opp] - a) > 0
    tri[inward] = tri[inward][:, ::-1]
    labels = np.zeros(len(tri), np.int64)
    region = np.asarray(mesh.region)[own]
    labels[region == 1] = 2
    if not mesh.has_block:
        ref = np.isin(tri, np.asarray(mesh.reference_nodes)).all(axis=1)
        labels[ref] = 2
    clamp = np.isin(tri, np.asarray(mesh.clamp_nodes)).all(axis=1)
    labels[clamp & (labels == 0)] = 1
    return tri, labels


def _cluster(points, triangles, labels, fields, cell):
    ijk = np.floor((points - points.min(0)) / cell).astype(np.int64)
    _, inv = np.unique(ijk, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    k = inv.max() + 1
    cnt = np.bincount(inv, minlength=k).astype(float)
    P = np.stack([np.bincount(inv, points[:, d], k) for d in range(3)], 1) / cnt[:, None]
    U = np.stack([np.stack([np.bincount(inv, fields[j, :, d], k) for d in range(3)], 1) for j in range(6)])
    U /= cnt[None, :, None]
    T = inv[triangles]
    keep = (T[:, 0] != T[:, 1]) & (T[:, 1] != T[:, 2]) & (T[:, 0] != T[:, 2])
    T, L = T[keep], labels[keep]
    _, uniq = np.unique(np.sort(T, axis=1), axis=0, return_index=True)
    uniq = np.sort(uniq)
    return P, T[uniq], L[uniq], U


def link_surface(mesh, displacements, *, max_triangles: int = MAX_TRIANGLES) -> LinkSurface:
    """The :class:`LinkSurface` of a mesh and its ``(6, N, 3)`` unit-load displacements (mm).

    Parameters
    ----------
    mesh
        A :class:`linkfea.mesh.LinkMesh`.
    displacements
        ``LoadCases.displacements`` of :func:`linkfea.solve.solve_unit_loads`.
    max_triangles
        Decimate (vertex clustering on a grid) above this many triangles.
    """
    tri, labels = boundary_triangles(mesh)
    used = np.unique(tri)
    remap = np.full(len(mesh.nodes), -1, np.int64)
    remap[used] = np.arange(len(used))
    P = np.asarray(mesh.nodes, float)[used]
    U = np.asarray(displacements, float)[:, used, :]
    T = remap[tri]
    n0 = len(T)
    if n0 > max_triangles:
        a, b, c = P[T[:, 0]], P[T[:, 1]], P[T[:, 2]]
        area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum()
        cell = np.sqrt(2.0 * area / max_triangles)   # ~2 triangles per cell face on a smooth surface
        for _ in range(30):
            P2, T2, L2, U2 = _cluster(P, T, labels, U, cell)
            if len(T2) <= max_triangles:
                break
            cell *= 1.25
        P, T, labels, U = P2, T2, L2, U2
        used = np.unique(T)
        remap = np.full(len(P), -1, np.int64)
        remap[used] = np.arange(len(used))
        P, U, T = P[used], U[:, used, :], remap[T]
    # the precision of the stored artifact, so that a fresh and a cached run draw the same numbers
    P, U = P.astype(np.float32).astype(float), U.astype(np.float32).astype(float)
    return LinkSurface(P, T, labels, U, n0)
