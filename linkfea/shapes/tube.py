"""``tube``: a hollow circular bar (``inner_diameter = 0`` gives a solid rod).

``length`` along x, ``outer_diameter`` and ``inner_diameter`` (mm), axis on the
x axis.  The clamped face is the annulus (or disk) ``x = -length``; the
reference point is the centre of the far face ``x = 0``.  The optional
pseudo-rigid block is a ring (or disk) of the same section on ``0 <= x <= t``.

With ``fitting_length > 0`` (a hollow tube only) each end has a bonded end fitting: a solid plug
of the bore's diameter and ``fitting_length`` long, flush with the end face (region ``fittings``,
the tube wall region ``tube``), e.g. aluminium fittings in a CFRP tube.  Bonded: the plug shares
its cylindrical interface with the wall (no adhesive layer, no slip).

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
    "fitting_length": Param("length of each bonded end fitting (a plug in the bore, region 'fittings'), "
                            "mm; 0: none, < length / 2", default=0.0, minimum=0.0, exclusive=False),
}


def check(p: dict) -> str | None:
    """``inner_diameter`` must be smaller than ``outer_diameter``."""
    if p["inner_diameter"] >= p["outer_diameter"]:
        return (f"link.inner_diameter = {p['inner_diameter']!r}: must be < outer_diameter "
                f"= {p['outer_diameter']!r} (0 for a solid rod)")
    if p.get("fitting_length", 0.0) > 0 and p["inner_diameter"] <= 0:
        return (f"link.fitting_length = {p['fitting_length']!r}: end fittings need a hollow tube "
                "(inner_diameter > 0)")
    if p.get("fitting_length", 0.0) >= p["length"] / 2:
        return (f"link.fitting_length = {p['fitting_length']!r}: must be < length / 2 = {p['length'] / 2!r}")
    return None


def regions(p: dict) -> tuple[str, ...]:
    """``tube``, and ``fittings`` when ``fitting_length > 0``."""
    return ("tube", "fittings") if p.get("fitting_length", 0.0) > 0 else ("tube",)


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
    lf = p.get("fitting_length", 0.0)
    parts = {"tube": (link,)}
    if lf > 0:
        parts["fittings"] = (occ.addCylinder(-L, 0.0, 0.0, lf, 0.0, 0.0, di / 2),
                             occ.addCylinder(-lf, 0.0, 0.0, lf, 0.0, 0.0, di / 2))
    blocks = ()
    if block is not None:
        # with end fittings the block covers the plug's end face too (a disk)
        blocks = (_ring(occ, 0.0, block.thickness, do / 2, 0.0 if lf > 0 else di / 2),)
    return ShapeBuild(
        link=tuple(t for v in parts.values() for t in v),
        regions=parts,
        clamp=Plane((-L, 0.0, 0.0), (1.0, 0.0, 0.0)),
        reference=Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
        length=L,
        block=blocks,
        volume=math.pi / 4 * ((do**2 - di**2) * L + 2 * di**2 * lf),
    )
