"""``l_bracket``: an L-shaped bracket (two rectangular legs at a right angle), extruded along z.

A test part with a re-entrant edge (the inner corner, along z), where the elastic solution
is singular (stresses ~ r^-0.46 near a 270° corner), so that FEA compliances converge
more slowly under refinement than on a prismatic bar (see ``docs/error-estimates.md``).

Geometry (link frame, mm): the *arm* runs along x from the clamped face ``x = -length``
to the corner; the *upright* runs along y from the corner up to the reference face
``y = 0``, whose centre is the reference point (the origin).  Both legs have the in-plane
thickness ``thickness`` and the depth ``depth`` (along z, centred on z = 0).  The upright
occupies ``-thickness/2 <= x <= thickness/2``, ``-rise <= y <= 0``; the arm
``-length <= x <= thickness/2``, ``-rise <= y <= -rise + thickness``.  The re-entrant edge is
the line ``x = -thickness/2, y = -rise + thickness``.  The optional pseudo-rigid block is a
box of the upright's section on ``0 <= y <= t``.
"""

from __future__ import annotations

from . import BlockOptions, Param, Plane, ShapeBuild

NAME = "l_bracket"
PARAMETERS = {
    "length": Param("clamped face to the reference point along x, mm"),
    "rise": Param("corner (outer face of the arm) to the reference face along y, mm"),
    "thickness": Param("in-plane thickness of both legs, mm"),
    "depth": Param("depth along z (extrusion), mm"),
}


def check(p: dict) -> str | None:
    t = p["thickness"]
    if p["rise"] <= 1.5 * t:
        return f"link.rise: {p['rise']!r}: must be > 1.5 * thickness ({1.5 * t:g} mm)"
    if p["length"] <= 1.5 * t:
        return f"link.length: {p['length']!r}: must be > 1.5 * thickness ({1.5 * t:g} mm)"
    return None


def default_block_thickness(p: dict) -> float:
    """Half the smaller section dimension, mm."""
    return 0.5 * min(p["thickness"], p["depth"])


def volume(p: dict) -> float:
    """Arm plus the part of the upright above it, mm³."""
    L, H, t, d = p["length"], p["rise"], p["thickness"], p["depth"]
    return ((L + t / 2) * t + (H - t) * t) * d


def build(p: dict, *, block: BlockOptions | None = None) -> ShapeBuild:
    import gmsh  # lazy: gmsh is heavy; the family's parameters are checked without it

    L, H, t, d = p["length"], p["rise"], p["thickness"], p["depth"]
    occ = gmsh.model.occ
    arm = occ.addBox(-L, -H, -d / 2, L + t / 2, t, d)
    upright = occ.addBox(-t / 2, -H, -d / 2, t, H, d)
    out, _ = occ.fuse([(3, arm)], [(3, upright)])
    link = tuple(tag for dim, tag in out if dim == 3)
    blocks = ()
    if block is not None:
        blocks = (occ.addBox(-t / 2, 0.0, -d / 2, t, block.thickness, d),)
    return ShapeBuild(
        link=link,
        clamp=Plane((-L, 0.0, 0.0), (1.0, 0.0, 0.0)),
        reference=Plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
        length=L,
        block=blocks,
        volume=volume(p),
        extra={"volume_source": "analytic", "reference_point": (0.0, 0.0, 0.0)},
    )
