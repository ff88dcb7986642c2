"""``box``: a solid rectangular bar.

``length`` along x, ``width`` along y, ``height`` along z (mm).  The clamped
face is ``x = -length``; the reference point is the centre of the far face
``x = 0``.  With ``insert_length > 0`` the last ``insert_length`` mm at the reference end
(``-insert_length <= x <= 0``, full section) is a separate material region ``insert`` bonded to
the region ``body`` (e.g. a steel end insert; half and half gives a two-material bar).
"""

from __future__ import annotations

from . import BlockOptions, Param, Plane, ShapeBuild

NAME = "box"
PARAMETERS = {
    "length": Param("length along x, mm"),
    "width": Param("width along y, mm"),
    "height": Param("height along z, mm"),
    "insert_length": Param("length of the end insert (region 'insert') at the reference end, mm; "
                           "0: none, < length", default=0.0, minimum=0.0, exclusive=False),
}


def check(p: dict) -> str | None:
    if p.get("insert_length", 0.0) >= p["length"]:
        return (f"link.insert_length = {p['insert_length']!r}: must be < length = {p['length']!r} "
                "(0 for no insert)")
    return None


def regions(p: dict) -> tuple[str, ...]:
    """``body``, and ``insert`` when ``insert_length > 0``."""
    return ("body", "insert") if p.get("insert_length", 0.0) > 0 else ("body",)


def build(p: dict, *, block: BlockOptions | None = None) -> ShapeBuild:
    import gmsh  # lazy: heavy (OpenCASCADE); only while building a solid

    L, b, h = p["length"], p["width"], p["height"]
    occ = gmsh.model.occ
    li = p.get("insert_length", 0.0)
    link = occ.addBox(-L, -b / 2, -h / 2, L - li, b, h)
    parts = {"body": (link,)}
    if li > 0:
        parts["insert"] = (occ.addBox(-li, -b / 2, -h / 2, li, b, h),)
    blocks = ()
    if block is not None:
        blocks = (occ.addBox(0.0, -b / 2, -h / 2, block.thickness, b, h),)
    return ShapeBuild(
        link=tuple(t for v in parts.values() for t in v),
        regions=parts,
        clamp=Plane((-L, 0.0, 0.0), (1.0, 0.0, 0.0)),
        reference=Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
        length=L,
        block=blocks,
        volume=L * b * h,
    )
