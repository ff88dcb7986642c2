"""``taper``: a solid rectangular bar whose width and height vary linearly along x.

``length`` along x; ``width_root`` × ``height_root`` (y × z, mm) at the clamped
face ``x = -length``, ``width_tip`` × ``height_tip`` at the far face ``x = 0``,
the reference point at its centre.  The section is centred on the x axis.  The
optional pseudo-rigid block is a box of the tip section on ``0 <= x <= t``.

A test bar for the multi-beam model (its exact beam compliance is a simple
integral, see ``tests/closed_form.py``): e.g. 200 mm long, 30×12 mm at the
root tapering to 15×8 mm.
"""

from __future__ import annotations

from . import BlockOptions, Param, Plane, ShapeBuild

NAME = "taper"
PARAMETERS = {
    "length": Param("length along x, mm"),
    "width_root": Param("width along y at the clamp x = -length, mm"),
    "height_root": Param("height along z at the clamp x = -length, mm"),
    "width_tip": Param("width along y at the tip x = 0, mm"),
    "height_tip": Param("height along z at the tip x = 0, mm"),
}


def check(p: dict) -> str | None:
    return None


def default_block_thickness(p: dict) -> float:
    """The larger tip dimension, mm."""
    return max(p["width_tip"], p["height_tip"])


def volume(p: dict) -> float:
    """``∫ b(x) h(x) dx`` for linear ``b`` and ``h``, mm³."""
    b0, h0, b1, h1 = p["width_root"], p["height_root"], p["width_tip"], p["height_tip"]
    db, dh = b1 - b0, h1 - h0
    return p["length"] * (b0 * h0 + (b0 * dh + h0 * db) / 2.0 + db * dh / 3.0)


def _rect_wire(occ, x: float, b: float, h: float) -> int:
    pts = [occ.addPoint(x, sy * b / 2, sz * h / 2) for sy, sz in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    lines = [occ.addLine(pts[i], pts[(i + 1) % 4]) for i in range(4)]
    return occ.addWire(lines)


def build(p: dict, *, block: BlockOptions | None = None) -> ShapeBuild:
    import gmsh  # lazy: heavy (OpenCASCADE); only while building a solid

    L = p["length"]
    occ = gmsh.model.occ
    root = _rect_wire(occ, -L, p["width_root"], p["height_root"])
    tip = _rect_wire(occ, 0.0, p["width_tip"], p["height_tip"])
    out = occ.addThruSections([root, tip], makeSolid=True, makeRuled=True)
    link = tuple(t for d, t in out if d == 3)
    blocks = ()
    if block is not None:
        b, h = p["width_tip"], p["height_tip"]
        blocks = (occ.addBox(0.0, -b / 2, -h / 2, block.thickness, b, h),)
    return ShapeBuild(
        link=link,
        clamp=Plane((-L, 0.0, 0.0), (1.0, 0.0, 0.0)),
        reference=Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
        length=L,
        block=blocks,
        volume=volume(p),
    )
