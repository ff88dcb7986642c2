"""Plane sections of a solid with free-form faces: its triangulation sliced, the points put back on the CAD.

OpenCASCADE's boolean of a solid whose faces are all B-spline surfaces (a STEP part written
through ``convertToNURBS``, as the bundled ``geometry/cad/orthoglide_foot.step``) with the cutting
planes is a general surface-surface intersection per face and plane: ~17 ms a plane on the bundled
STEP foot against ~3 ms with its analytic faces, most of its multi-beam time.  :func:`plane_sections`
finds the same section curves without a boolean:

1. the triangulation OpenCASCADE already made of each face (``gmsh.model.mesh.importStl``; the
   ``step`` family computes it for its tight bounding boxes) is sliced by each plane, face by face
   (the faces' triangulations need not be conforming): each triangle edge that crosses the plane
   gives one point, each crossed triangle one segment;
2. each point is moved onto the exact curve: a point inside a face onto the face's surface in the
   plane (Newton on the surface parameters ``(u, v)``: ``x(u, v) = x_plane`` and no move along the
   curve), a point on the face's boundary onto the boundary curve of the B-rep it lies on (Newton on
   the curve's parameter: ``x(t) = x_plane``), shared by the two faces meeting there;
3. a segment whose ends' in-plane normals turn by more than ``2π/segments`` is split into as many
   pieces, their points also moved onto the surface — the polygon of :func:`linkfea.models.surface.link_cut`'s
   1-D mesh of the boolean's cut curves: vertices on the exact curves, ``segments`` per full circle.

The loops are closed by :func:`linkfea.models.surface._polygon_from_segments` (even-odd rule), as
for the boolean's curves.  Every step is checked (Newton converged to 1e-12 of the part's size, a
point moved by less than :data:`MAX_MOVE` of it, every loop closed, no plane within twice the
triangulation's chord error bound of a face's x extreme, where the triangles could miss or invent
a sliver of the section: by default 2e-3 of the face's size, e.g. 0.07 mm on the bundled foot's
Ø36 boss, whose triangles fall 1.6e-3 mm short of its extremes); a failed check raises
:class:`NotExact` and the caller falls back on the boolean.
"""

from __future__ import annotations

import logging

import numpy as np

logger = logging.getLogger(__name__)

#: Largest move of a sliced point onto the CAD, fraction of the part's size (the triangulation's
#: chord error is ~1e-3 of it: a larger move means a wrong curve or a lost Newton).
MAX_MOVE = 1e-2
_NEWTON = 16
_GRID = 16
_FINE_GRID = 64
_CURVE_GRID = 129


class NotExact(Exception):
    """The triangulation route could not give the exact section (the caller cuts by the boolean)."""


#: gmsh's names (``gmsh.model.getType``) of the surfaces whose plane intersections make the boolean dear.
FREE_FORM = frozenset({"BSpline surface", "Bezier surface"})


def free_form(gmsh, faces) -> bool:
    """Whether any of ``faces`` (surface tags) is a B-spline or Bezier surface (:data:`FREE_FORM`)."""
    return any(gmsh.model.getType(2, f) in FREE_FORM for f in faces)


class _Face:
    """One face's triangulation: vertices ``V`` (n, 3), its distinct edges ``(a, b)``, whether each
    is on the triangulation's boundary (used by one triangle), and each triangle's three edges."""

    def __init__(self, V: np.ndarray, T: np.ndarray):
        self.V = V
        e = np.sort(np.stack([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]], axis=1), axis=2)   # (m, 3, 2)
        key = e[:, :, 0].astype(np.int64) * len(V) + e[:, :, 1]
        uniq, inv, cnt = np.unique(key.ravel(), return_inverse=True, return_counts=True)
        self.a, self.b = uniq // len(V), uniq % len(V)
        self.boundary = cnt == 1
        self.tri_edges = inv.reshape(-1, 3)

    def slice(self, c: float):
        """``(P, seg, on_bnd)`` at ``x = c``: one point per crossed edge, the segments (pairs of point
        indices, one per crossed triangle), whether each point is on a boundary edge."""
        up = self.V[:, 0] >= c                   # a vertex on the plane counts as above it
        cross = up[self.a] != up[self.b]
        crossed = cross[self.tri_edges]          # (m, 3)
        hit = crossed.sum(axis=1) == 2
        if not np.any(hit):
            return np.empty((0, 3)), np.empty((0, 2), int), np.empty(0, bool)
        ids = np.nonzero(cross)[0]
        number = np.full(len(cross), -1)
        number[ids] = np.arange(len(ids))
        a, b = self.a[ids], self.b[ids]
        s = (c - self.V[a, 0]) / (self.V[b, 0] - self.V[a, 0])
        P = self.V[a] + s[:, None] * (self.V[b] - self.V[a])
        P[:, 0] = c
        te = self.tri_edges[hit][crossed[hit]].reshape(-1, 2)
        return P, number[te], self.boundary[ids]


class _Seeds:
    """Start parameters for Newton: the nearest of a grid of ``n × n`` points over each surface's
    parameters (:data:`_GRID`; :data:`_FINE_GRID` for the points Newton did not converge from it)
    and of :data:`_CURVE_GRID` points on each curve, by brute force (gmsh's own projection,
    ``getParametrization``, costs ~0.1 ms a point on a B-spline surface; scipy.spatial's tree would
    add 0.13 s of imports)."""

    def __init__(self, gmsh):
        self.gmsh = gmsh
        self.grids: dict = {}

    def _grid(self, dim: int, tag: int, n: int):
        if (dim, tag, n) not in self.grids:
            lo, hi = self.gmsh.model.getParametrizationBounds(dim, tag)
            if dim == 1:
                par = np.linspace(lo[0], hi[0], n)[:, None]
            else:
                u, v = np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n)
                par = np.column_stack([np.repeat(u, len(v)), np.tile(v, len(u))])
            xyz = np.asarray(self.gmsh.model.getValue(dim, tag, par.ravel().tolist()), float).reshape(-1, 3)
            self.grids[dim, tag, n] = (xyz, par)
        return self.grids[dim, tag, n]

    def near(self, dim: int, tag: int, q: np.ndarray, *, fine: bool = False) -> np.ndarray:
        """The parameters of the grid points nearest to ``q`` (k, 3)."""
        n = _CURVE_GRID if dim == 1 else _FINE_GRID if fine else _GRID
        xyz, par = self._grid(dim, tag, n)
        g2 = np.einsum("ij,ij->i", xyz, xyz)
        # (einsum, not the BLAS product: one thread, on a machine shared by several jobs)
        best = np.concatenate([np.argmin(g2[None, :] - 2.0 * np.einsum("ij,kj->ik", q[i:i + 256], xyz), axis=1)
                               for i in range(0, len(q), 256)]) if len(q) else np.empty(0, int)
        return par[best].copy()


def _newton_surface(gmsh, f: int, q: np.ndarray, c: np.ndarray, tol: float, uv: np.ndarray):
    """Newton on surface ``f``'s parameters from ``uv``: ``(S, w, uv, converged)`` (see :func:`_on_surface`)."""
    ok = np.zeros(len(q), bool)
    for it in range(_NEWTON):
        S = np.asarray(gmsh.model.getValue(2, f, uv.ravel().tolist()), float).reshape(-1, 3)
        D = np.asarray(gmsh.model.getDerivative(2, f, uv.ravel().tolist()), float).reshape(-1, 2, 3)
        n = np.cross(D[:, 0], D[:, 1])[:, 1:]
        size = np.linalg.norm(n, axis=1)
        w = n / np.where(size > 0, size, 1.0)[:, None]
        tang = np.column_stack([-w[:, 1], w[:, 0]])
        g = np.column_stack([S[:, 0] - c, np.einsum("ij,ij->i", S[:, 1:] - q[:, 1:], tang)])
        ok = (size > 0) & np.all(np.abs(g) <= tol, axis=1)
        if it and np.all(ok):
            break
        J = np.stack([D[:, :, 0], np.einsum("ikj,ij->ik", D[:, :, 1:], tang)], axis=1)
        det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
        det = np.where(det == 0, np.inf, det)      # a degenerate point stays (and fails)
        du = (J[:, 1, 1] * g[:, 0] - J[:, 0, 1] * g[:, 1]) / det
        dv = (J[:, 0, 0] * g[:, 1] - J[:, 1, 0] * g[:, 0]) / det
        uv = uv - np.column_stack([du, dv])
    return S, w, uv, ok & np.isfinite(S).all(axis=1)


def _on_surface(gmsh, seeds: _Seeds, f: int, q: np.ndarray, c: np.ndarray, tol: float, uv=None):
    """Points ``q`` (k, 3) onto surface ``f`` in the planes ``x = c`` (k,), along the section curve's
    in-plane normal (``x(u, v) = c`` and no move along the curve's tangent), Newton from ``uv``
    (k, 2) or the grid's nearest points, again from the fine grid's where it did not converge;
    returns the points, the unit in-plane normals (k, 2) and the parameters there."""
    S, w, uv, ok = _newton_surface(gmsh, f, q, c, tol, seeds.near(2, f, q) if uv is None else uv)
    if not np.all(ok):
        bad = ~ok
        S[bad], w[bad], uv[bad], ok[bad] = _newton_surface(gmsh, f, q[bad], c[bad], tol,
                                                           seeds.near(2, f, q[bad], fine=True))
        if not np.all(ok):
            raise NotExact(f"surface {f}: Newton did not converge at {int(np.sum(~ok))} point(s)")
    return S, w, uv


def _on_curve(gmsh, cv: int, q: np.ndarray, c: np.ndarray, t: np.ndarray, tol: float,
              closest: np.ndarray) -> np.ndarray:
    """Points near ``q`` on curve ``cv`` (start parameters ``t``) with ``x = c``; a point whose curve
    lies in its plane there (a seam line in a cylinder's mid plane) is the curve's point
    ``closest`` to it (OpenCASCADE's projection) instead."""
    d = np.asarray(gmsh.model.getDerivative(1, cv, t.tolist()), float).reshape(-1, 3)
    flat = (np.abs(closest[:, 0] - c) <= tol) & (np.abs(d[:, 0]) <= 1e-9 * np.linalg.norm(d, axis=1))
    out = closest.copy()
    if np.all(flat):
        return out
    t, c = t[~flat], c[~flat]
    for it in range(_NEWTON):
        S = np.asarray(gmsh.model.getValue(1, cv, t.tolist()), float).reshape(-1, 3)
        r = S[:, 0] - c
        if it and np.all(np.abs(r) <= tol):
            out[~flat] = S
            return out
        dx = np.asarray(gmsh.model.getDerivative(1, cv, t.tolist()), float).reshape(-1, 3)[:, 0]
        if np.any(dx == 0):
            raise NotExact(f"curve {cv}: it runs in a cutting plane near a crossing")
        t = t - r / dx
    raise NotExact(f"curve {cv}: Newton did not converge (residual {np.abs(r).max():.3g} mm)")


def _boundary_curves(gmsh, f: int) -> list:
    """The B-rep curves bounding surface ``f`` (tags, sorted)."""
    return sorted({abs(c) for _, c in gmsh.model.getBoundary([(2, f)], combined=False, oriented=False)})


def _end_error(gmsh, f: int, V: np.ndarray, T: np.ndarray, face: _Face, end: int, reach: float) -> float:
    """How far face ``f``'s triangles near its x end (``end`` 0: min, 1: max; within ``reach``) are from
    the CAD: the largest distance of their centroids and edge midpoints from the surface, and of its
    boundary edges' midpoints from the face's boundary curves, mm."""
    x = V[:, 0]
    near = np.abs(x - (x.min() if end == 0 else x.max())) <= reach
    tri = T[np.any(near[T], axis=1)]
    e = np.sort(np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    pts = np.vstack([V[tri].mean(axis=1), 0.5 * (V[e[:, 0]] + V[e[:, 1]])])
    cp = np.asarray(gmsh.model.getClosestPoint(2, f, pts.ravel().tolist())[0], float).reshape(-1, 3)
    err = float(np.max(np.linalg.norm(cp - pts, axis=1)))
    bnd = np.stack([face.a[face.boundary], face.b[face.boundary]], axis=1)
    bnd = bnd[np.any(near[bnd], axis=1)]
    if len(bnd):
        mid = 0.5 * (V[bnd[:, 0]] + V[bnd[:, 1]])
        curves = _boundary_curves(gmsh, f)
        d = np.min([np.linalg.norm(np.asarray(gmsh.model.getClosestPoint(1, cv, mid.ravel().tolist())[0],
                                              float).reshape(-1, 3) - mid, axis=1) for cv in curves], axis=0)
        err = max(err, float(d.max()))
    return err


def plane_sections(gmsh, faces, xs, *, segments: int, scale: float):
    """The sections of the closed surface ``faces`` (current gmsh model, OpenCASCADE) by ``x = xs[k]``.

    Parameters
    ----------
    gmsh
        The gmsh module, its model synchronised, with the faces' STL triangulation available.
    faces : sequence of int
        The boundary surfaces of the solid.
    xs : sequence of float
        Plane positions, mm.
    segments
        Polygon edges per full circle on curved section edges.
    scale
        The part's size, mm (tolerances).

    Returns
    -------
    list
        Per plane the (n, 2, 2) segments of the exact section curves in ``(y, z)`` (mm), ``None``
        for a plane missing the part.

    Raises
    ------
    NotExact
        If the triangulation is missing or a point cannot be put on the CAD within the checks.
    """
    xs = np.asarray(xs, float)
    tol = 1e-12 * scale
    # the triangulation's chord error bound: OpenCASCADE's linear deflection (relative to each edge's
    # and face's size with Mesh.StlLinearDeflectionRelative, the default), twice over
    lin = gmsh.option.getNumber("Mesh.StlLinearDeflection")
    relative = gmsh.option.getNumber("Mesh.StlLinearDeflectionRelative") != 0
    gmsh.model.mesh.importStl()
    tags, coords, _ = gmsh.model.mesh.getNodes()
    if len(tags) == 0:
        raise NotExact("no STL triangulation of the part")
    index = np.full(int(np.max(tags)) + 1, -1)
    index[np.asarray(tags, dtype=int)] = np.arange(len(tags))
    xyz = np.asarray(coords, float).reshape(-1, 3)
    # per face: its points at every plane; segments refer to (face, point)
    per_face = []
    for f in faces:
        types, _, nodes = gmsh.model.mesh.getElements(2, f)
        tri = [np.asarray(n, dtype=int).reshape(-1, 3) for t, n in zip(types, nodes) if t == 2]
        if not tri:
            raise NotExact(f"surface {f} has no STL triangles")
        T = index[np.vstack(tri)]
        used, T = np.unique(T, return_inverse=True)
        V, T = xyz[used], T.reshape(-1, 3)
        pts, plane, bnd, segs = [], [], [], []
        n0 = 0
        face = _Face(V, T)
        lo, hi = float(V[:, 0].min()), float(V[:, 0].max())
        reach = 2.0 * lin * (float(np.ptp(V, axis=0).max()) if relative else 1.0)
        local: dict[int, float] = {}
        for k, c in enumerate(xs):
            end = 0 if abs(c - lo) <= abs(c - hi) else 1
            if lo < hi and abs(c - (lo, hi)[end]) <= reach:
                # the face's true extreme lies within the chord error beyond its triangles': the
                # triangulation may miss (or invent) a sliver of the section there; the bound from
                # the deflection is loose on a long face, so measure the triangles' error there
                if end not in local:
                    local[end] = 2.0 * _end_error(gmsh, f, V, T, face, end, reach)
                if abs(c - (lo, hi)[end]) <= local[end]:
                    raise NotExact(f"the plane x = {c:g} mm is within {local[end]:.3g} mm of surface {f}'s end")
            if not (lo < c < hi):
                continue
            P, seg, on_bnd = face.slice(c)
            pts.append(P)
            plane.append(np.full(len(P), k))
            bnd.append(on_bnd)
            segs.append(np.column_stack([np.full(len(seg), k), seg + n0]))
            n0 += len(P)
        if n0:
            per_face.append((f, np.vstack(pts), np.concatenate(plane), np.concatenate(bnd), np.vstack(segs)))
    seeds = _Seeds(gmsh)
    # boundary points onto the B-rep curves (the nearest of the face's boundary curves)
    exact = [P.copy() for _, P, _, _, _ in per_face]
    corner = [np.zeros(len(P), bool) for _, P, _, _, _ in per_face]
    curves_hits: dict[int, list] = {}    # curve -> [(face slot, point indices, start parameters, closest points)]
    for slot, (f, P, k, bnd, _) in enumerate(per_face):
        if not np.any(bnd):
            continue
        ib = np.nonzero(bnd)[0]
        curves = _boundary_curves(gmsh, f)
        if not curves:
            raise NotExact(f"surface {f}: no boundary curves")
        # the nearest curve by OpenCASCADE's exact distance; Newton starts from its grid point
        # nearest the closest point (gmsh returns no parameter with it)
        closest = [np.asarray(gmsh.model.getClosestPoint(1, cv, P[ib].ravel().tolist())[0], float).reshape(-1, 3)
                   for cv in curves]
        best = np.argmin(np.array([np.linalg.norm(cp - P[ib], axis=1) for cp in closest]), axis=0)
        for j, cv in enumerate(curves):
            sel = best == j
            if np.any(sel):
                t0 = seeds.near(1, cv, closest[j][sel])
                curves_hits.setdefault(cv, []).append((slot, ib[sel], t0[:, 0], closest[j][sel]))
        corner[slot][ib] = True
    for cv, hits in curves_hits.items():
        q = np.vstack([per_face[s][1][i] for s, i, _, _ in hits])
        c = np.concatenate([xs[per_face[s][2][i]] for s, i, _, _ in hits])
        t = np.concatenate([p for _, _, p, _ in hits])
        S = _on_curve(gmsh, cv, q, c, t, tol, np.vstack([cp for *_, cp in hits]))
        # the same crossing seen from the two faces of the curve: one point (the first found)
        order = np.lexsort((S[:, 2], S[:, 1], c))
        for a, b in zip(order[:-1], order[1:]):
            if c[a] == c[b] and np.linalg.norm(S[a] - S[b]) <= 1e-8 * scale:
                S[b] = S[a]
        o = 0
        for s, i, _, _ in hits:
            exact[s][i] = S[o:o + len(i)]
            o += len(i)
    out_segs: list[list] = [[] for _ in xs]
    for slot, (f, P, k, bnd, segs) in enumerate(per_face):
        # every point onto the face (a boundary point, already on its curve, stays: its normal here)
        E, w, uv = _on_surface(gmsh, seeds, f, exact[slot], xs[k], tol)
        E[corner[slot]] = exact[slot][corner[slot]]
        moved = np.linalg.norm(E - P, axis=1)
        if np.any(moved > MAX_MOVE * scale):
            raise NotExact(f"surface {f}: a sliced point moved by {moved.max():.3g} mm onto the CAD")
        kk, a, b = segs[:, 0], segs[:, 1], segs[:, 2]
        cosang = np.clip(np.einsum("ij,ij->i", w[a], w[b]), -1.0, 1.0)
        m = np.maximum(1, np.ceil(np.arccos(cosang) / (2 * np.pi / segments) - 1e-9).astype(int))
        one = m == 1
        if np.any(one):
            yz = np.stack([E[a[one], 1:], E[b[one], 1:]], axis=1)
            for kp in np.unique(kk[one]):
                out_segs[kp].append(yz[kk[one] == kp])
        split = np.nonzero(~one)[0]
        if len(split):
            s = [np.linspace(0.0, 1.0, m[j] + 1)[1:-1, None] for j in split]
            line = np.vstack([E[a[j]] + sj * (E[b[j]] - E[a[j]]) for j, sj in zip(split, s)])
            # Newton from the ends' parameters interpolated (the grid's where a segment crosses a
            # periodic surface's seam: its ends' parameters a quarter of the range or more apart)
            plo, phi = gmsh.model.getParametrizationBounds(2, f)
            span = np.maximum(np.subtract(phi, plo), 1e-300)
            uv0 = np.vstack([uv[a[j]] + sj * (uv[b[j]] - uv[a[j]]) for j, sj in zip(split, s)])
            jump = np.concatenate([np.full(m[j] - 1, np.any(np.abs(uv[b[j]] - uv[a[j]]) > 0.25 * span))
                                   for j in split])
            if np.any(jump):
                uv0[jump] = seeds.near(2, f, line[jump])
            cm = np.concatenate([np.full(m[j] - 1, xs[kk[j]]) for j in split])
            line[:, 0] = cm
            mid, _, _ = _on_surface(gmsh, seeds, f, line, cm, tol, uv=uv0)
            if np.any(np.linalg.norm(mid - line, axis=1) > MAX_MOVE * scale):
                raise NotExact(f"surface {f}: a split point moved off its chord onto the CAD")
            o = 0
            for j in split:
                chain = np.vstack([E[a[j]], mid[o:o + m[j] - 1], E[b[j]]])[:, 1:]
                o += m[j] - 1
                out_segs[kk[j]].append(np.stack([chain[:-1], chain[1:]], axis=1))
    return [np.vstack(o) if o else None for o in out_segs]
