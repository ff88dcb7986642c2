"""``box``: a solid rectangular bar.

``length`` along x, ``width`` along y, ``height`` along z (mm).  The clamped
face is ``x = -length``; the reference point is the centre of the far face
``x = 0``.
"""

from __future__ import annotations

from . import BlockOptions, Param, Plane, ShapeBuild

NAME = "box"
PARAMETERS = {
    "length": Param("length along x, mm"),
    "width": Param("width along y, mm"),
    "height": Param("height along z, mm"),
}


def check(p: dict) -> str | None:
    return None


def build(p: dict, *, block: BlockOptions | None = None) -> ShapeBuild:
    import gmsh  # lazy: heavy (OpenCASCADE); only while building a solid

    L, b, h = p["length"], p["width"], p["height"]
    occ = gmsh.model.occ
    link = occ.addBox(-L, -b / 2, -h / 2, L, b, h)
    blocks = ()
    if block is not None:
        blocks = (occ.addBox(0.0, -b / 2, -h / 2, block.thickness, b, h),)
    return ShapeBuild(
        link=(link,),
        clamp=Plane((-L, 0.0, 0.0), (1.0, 0.0, 0.0)),
        reference=Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
        length=L,
        block=blocks,
        volume=L * b * h,
    )
