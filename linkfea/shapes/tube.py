"""``tube``: a hollow circular bar (``inner_diameter = 0`` gives a solid rod).

``length`` along x, ``outer_diameter`` and ``inner_diameter`` (mm), axis on the
x axis.  The clamped face is the annulus (or disk) ``x = -length``; the
reference point is the centre of the far face ``x = 0``.  The optional
pseudo-rigid block is a ring (or disk) of the same section on ``0 <= x <= t``.

Plausible dimensions: a 300 mm long Ø20/16 mm steel tube, or a Ø20 mm rod.
"""

from __future__ import annotations

import math

from . import BlockOptions, Param, Plane, ShapeBuild

NAME = "tube"
PARAMETERS = {
    "length": Param("length along x, mm"),
    "outer_diameter": Param("outer diameter, mm"),
    "inner_diameter": Param("inner diameter, mm (0 for a solid rod), < outer_diameter",
                            default=0.0, minimum=0.0, exclusive=False),
}


def check(p: dict) -> str | None:
    """``inner_diameter`` must be smaller than ``outer_diameter``."""
    if p["inner_diameter"] >= p["outer_diameter"]:
        return (f"link.inner_diameter = {p['inner_diameter']!r}: must be < outer_diameter "
                f"= {p['outer_diameter']!r} (0 for a solid rod)")
    return None


def default_block_thickness(p: dict) -> float:
    """Half the outer diameter, mm: thick enough to stay rigid at the default modulus ratio."""
    return 0.5 * p["outer_diameter"]


def _ring(occ, x0: float, dx: float, ro: float, ri: float) -> int:
    outer = occ.addCylinder(x0, 0.0, 0.0, dx, 0.0, 0.0, ro)
    if ri <= 0.0:
        return outer
    inner = occ.addCylinder(x0, 0.0, 0.0, dx, 0.0, 0.0, ri)
    out, _ = occ.cut([(3, outer)], [(3, inner)])
    vols = [t for d, t in out if d == 3]
    if len(vols) != 1:
        raise RuntimeError(f"cutting the bore left {len(vols)} solids (link.inner_diameter = {2 * ri!r} "
                           f"too close to outer_diameter = {2 * ro!r}?)")
    return vols[0]


def build(p: dict, *, block: BlockOptions | None = None) -> ShapeBuild:
    import gmsh  # lazy: heavy (OpenCASCADE); only while building a solid

    L, do, di = p["length"], p["outer_diameter"], p["inner_diameter"]
    occ = gmsh.model.occ
    link = _ring(occ, -L, L, do / 2, di / 2)
    blocks = ()
    if block is not None:
        blocks = (_ring(occ, 0.0, block.thickness, do / 2, di / 2),)
    return ShapeBuild(
        link=(link,),
        clamp=Plane((-L, 0.0, 0.0), (1.0, 0.0, 0.0)),
        reference=Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
        length=L,
        block=blocks,
        volume=math.pi / 4 * (do**2 - di**2) * L,
    )
