"""Geometric selectors: which boundary surfaces of a solid are clamped, and
which carry the reference body.

A selector is a small frozen description (a plane, a box, a cylinder) that
is tested against points.  :func:`select_surfaces` samples every boundary
surface of the current gmsh model on a parametric grid and keeps those whose
samples all satisfy the selector.  Coordinates are in the link frame, mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Plane:
    """Surfaces lying in the plane through ``point`` with normal ``normal``."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    tol: float = 1e-6

    def contains(self, xyz: np.ndarray) -> np.ndarray:
        n = np.asarray(self.normal, float)
        n = n / np.linalg.norm(n)
        return np.abs((np.asarray(xyz) - np.asarray(self.point)) @ n) <= self.tol * _scale(xyz)


@dataclass(frozen=True)
class Box:
    """Surfaces lying entirely inside an axis-aligned box ``[lo, hi]``."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    tol: float = 1e-6

    def contains(self, xyz: np.ndarray) -> np.ndarray:
        t = self.tol * _scale(xyz)
        xyz = np.asarray(xyz)
        return np.all((xyz >= np.asarray(self.lo) - t) & (xyz <= np.asarray(self.hi) + t), axis=-1)


@dataclass(frozen=True)
class Cylinder:
    """Surfaces lying on the cylinder of ``radius`` about the axis through ``point`` along ``axis``.

    ``extent`` optionally bounds the axial coordinate (relative to ``point``).
    """

    point: tuple[float, float, float]
    axis: tuple[float, float, float]
    radius: float
    extent: tuple[float, float] | None = None
    tol: float = 1e-6

    def contains(self, xyz: np.ndarray) -> np.ndarray:
        a = np.asarray(self.axis, float)
        a = a / np.linalg.norm(a)
        d = np.asarray(xyz) - np.asarray(self.point)
        s = d @ a
        r = np.linalg.norm(d - np.outer(s, a).reshape(d.shape), axis=-1)
        t = self.tol * _scale(xyz)
        ok = np.abs(r - self.radius) <= max(t, self.tol * self.radius)
        if self.extent is not None:
            ok &= (s >= self.extent[0] - t) & (s <= self.extent[1] + t)
        return ok


Selector = Plane | Box | Cylinder


def _scale(xyz) -> float:
    xyz = np.asarray(xyz)
    return max(1.0, float(np.abs(xyz).max(initial=0.0)))


def surface_samples(tag: int, n: int = 7) -> np.ndarray:
    """Points (k, 3) on gmsh surface ``tag`` from an ``n × n`` parametric grid.

    The grid covers the parametric box of the underlying surface, so for a
    trimmed face some points lie outside the face but still on its carrier
    surface (the same plane or cylinder); a :class:`Box` selector is tested on
    the surface's bounding box corners as well.
    """
    import gmsh  # lazy: heavy (OpenCASCADE); only while building a solid

    lo, hi = gmsh.model.getParametrizationBounds(2, tag)
    u, v = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
    uv = np.column_stack([u.ravel(), v.ravel()]).ravel()
    pts = np.asarray(gmsh.model.getValue(2, tag, uv)).reshape(-1, 3)
    return pts


def select_surfaces(selector: Selector, candidates) -> list[int]:
    """Tags of the surfaces among ``candidates`` that the selector matches."""
    import gmsh  # lazy: heavy (OpenCASCADE); only while building a solid

    chosen = []
    for tag in candidates:
        if isinstance(selector, Box):
            x0, y0, z0, x1, y1, z1 = gmsh.model.getBoundingBox(2, tag)
            pts = np.array([[x0, y0, z0], [x1, y1, z1]])
        else:
            pts = surface_samples(tag)
        if bool(np.all(selector.contains(pts))):
            chosen.append(tag)
    return chosen
