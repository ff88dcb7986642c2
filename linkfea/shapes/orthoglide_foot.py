"""``orthoglide_foot``: the bracket between the Orthoglide's slider and its leg.

Deliberately non-prismatic, so that beam models of it are visibly approximate
(Pashkevich, Chablat & Wenger, section III.C: about 50 % accuracy for one beam
and 30 % for four on their foot).  Three parts, fused:

* a **bolted base** flange bolted on the slider carriage: a plate
  ``base_thickness`` (x) by ``base_width`` (y) by ``base_height`` (z), its
  bolted face at ``x = -length``, with four bolt holes of ``bolt_diameter``
  along x at ``y = ±bolt_spacing_y/2``, ``z = ±bolt_spacing_z/2``;
* a **web**: a plate in the x-z plane, ``web_thickness`` along y, tapering
  linearly from ``web_root_height`` at the flange to ``web_tip_height`` at
  the joint, pierced by ``holes`` circular **lightening holes** of
  ``hole_diameter`` along y, on ``z = 0``, evenly spaced between the flange
  and the boss;
* the **joint boss** of the foot's far joint (the leg's first joint): a
  cylinder along y of ``boss_diameter`` by ``boss_length`` centred at the
  origin, bored to ``boss_bore``.

Link frame (:mod:`linkfea.conventions`): origin at the far joint centre (the
boss centre), x from the base towards it, the joint axis along y.  Clamp:
``clamp = "face"`` (default) fixes the whole bolted face ``x = -length``;
``clamp = "bolts"`` fixes the four bolt-hole bores instead (a softer, often
more realistic support).  Reference: the boss bore.  Block: a pin filling it
(``BlockOptions.thickness`` is not used).

Plausible dimensions (aluminium; the Orthoglide prototype's feet are brackets
of about this size carrying the parallelogram's first joint; a machining PKM
needs a foot much stiffer than its actuator, hence the thick web):
``length = 110``, base 10 x 80 x 56 with four Ø6.6 holes (M6) at 60 x 36,
web 20 thick tapering 56 -> 24, two Ø14 lightening holes, boss Ø36 x 30 with a
Ø14 bore.  Measured on it (P2 FEA, 5 mm, block reference): the single beam of
its mid-length section misses the FEA compliance by up to ~50 % (bending in
the web plane), four beams by up to ~100 % (torsion: two of the four sections
cut through lightening holes) — the paper's "visibly approximate".

Volume (closed form, :func:`volume`): flange minus bolt holes, plus the web
trapezoid minus the lightening holes and minus its part inside the boss, plus
the bored boss.  The web's edge ``z = h(x)/2`` meets the boss circle once in
``(-R, 0)``; the part of the web inside the circle is
``2 [∫_{-R}^{x*} √(R² − x²) dx + ∫_{x*}^{0} h(x)/2 dx]``.
"""

from __future__ import annotations

import math

from ..errors import GeometryError
from . import BlockOptions, Param, Plane, ShapeBuild
from .selector_spec import AnyOf
from .selectors import Cylinder

NAME = "orthoglide_foot"
#: The plausible dimensions of the docstring (mm), as parameters.
EXAMPLE = {"length": 110.0, "base_thickness": 10.0, "base_width": 80.0, "base_height": 56.0,
           "bolt_diameter": 6.6, "bolt_spacing_y": 60.0, "bolt_spacing_z": 36.0, "web_thickness": 20.0,
           "web_root_height": 56.0, "web_tip_height": 24.0, "holes": 2, "hole_diameter": 14.0,
           "boss_diameter": 36.0, "boss_length": 30.0, "boss_bore": 14.0, "clamp": "face"}
#: Smallest wall left between holes and edges, mm (a machinable ligament).
MIN_LIGAMENT = 2.0

PARAMETERS = {
    "length": Param("bolted face to the far joint centre along x, mm"),
    "base_thickness": Param("flange thickness along x, mm"),
    "base_width": Param("flange size along y, mm"),
    "base_height": Param("flange size along z, mm"),
    "bolt_diameter": Param("bolt hole diameter, mm"),
    "bolt_spacing_y": Param("distance between bolt hole centres along y, mm"),
    "bolt_spacing_z": Param("distance between bolt hole centres along z, mm"),
    "web_thickness": Param("web thickness along y, mm"),
    "web_root_height": Param("web height (z) at the flange, mm; <= base_height"),
    "web_tip_height": Param("web height (z) at the joint centre, mm; < boss_diameter"),
    "holes": Param("number of lightening holes in the web", default=2, minimum=0, exclusive=False,
                   kind="int"),
    "hole_diameter": Param("lightening hole diameter, mm", default=14.0),
    "boss_diameter": Param("joint boss outer diameter, mm"),
    "boss_length": Param("joint boss length along y, mm; >= web_thickness"),
    "boss_bore": Param("joint bore diameter, mm; < boss_diameter"),
    "clamp": Param("clamped region: the bolted face or the bolt-hole bores", default="face",
                   kind="str", choices=("face", "bolts")),
}


def hole_centres(p: dict) -> list[float]:
    """x of the lightening hole centres, mm (evenly spaced between flange and boss)."""
    xa, xb = -p["length"] + p["base_thickness"], -p["boss_diameter"] / 2
    n = p["holes"]
    return [xa + (i + 1) * (xb - xa) / (n + 1) for i in range(n)]


def web_height(p: dict, x: float) -> float:
    """Web height at ``x`` (linear from the flange face to the joint centre), mm."""
    xa = -p["length"] + p["base_thickness"]
    h0, h1 = p["web_root_height"], p["web_tip_height"]
    return h0 + (h1 - h0) * (x - xa) / (0.0 - xa)


def check(p: dict) -> str | None:
    """Holes fit in the web and the flange, bores inside their bosses, parts that must meet do."""
    lig = MIN_LIGAMENT
    R = p["boss_diameter"] / 2
    span = p["length"] - p["base_thickness"] - R
    rules = [
        (p["boss_bore"] < p["boss_diameter"], "boss_bore", f"< boss_diameter = {p['boss_diameter']!r}"),
        (p["web_tip_height"] < p["boss_diameter"], "web_tip_height",
         f"< boss_diameter = {p['boss_diameter']!r} (the web meets the boss on its round face)"),
        (p["web_root_height"] <= p["base_height"], "web_root_height",
         f"<= base_height = {p['base_height']!r}"),
        (p["web_thickness"] <= p["boss_length"], "web_thickness", f"<= boss_length = {p['boss_length']!r}"),
        (p["web_thickness"] < p["base_width"], "web_thickness", f"< base_width = {p['base_width']!r}"),
        (span >= lig, "length",
         f">= base_thickness + boss_diameter/2 + {lig:g} = {p['base_thickness'] + R + lig:g} (room for the web)"),
        ((p["bolt_spacing_y"] + p["bolt_diameter"]) / 2 + lig <= p["base_width"] / 2, "bolt_spacing_y",
         f"<= base_width - bolt_diameter - {2 * lig:g} = "
         f"{p['base_width'] - p['bolt_diameter'] - 2 * lig:g} (bolt holes inside the flange)"),
        ((p["bolt_spacing_z"] + p["bolt_diameter"]) / 2 + lig <= p["base_height"] / 2, "bolt_spacing_z",
         f"<= base_height - bolt_diameter - {2 * lig:g} = "
         f"{p['base_height'] - p['bolt_diameter'] - 2 * lig:g} (bolt holes inside the flange)"),
        ((p["bolt_spacing_y"] - p["bolt_diameter"]) / 2 >= p["web_thickness"] / 2 + lig, "bolt_spacing_y",
         f">= web_thickness + bolt_diameter + {2 * lig:g} = "
         f"{p['web_thickness'] + p['bolt_diameter'] + 2 * lig:g} (bolt holes clear of the web)"),
    ]
    for ok, name, allowed in rules:
        if not ok:
            return f"link.{name} = {p[name]!r}: must be {allowed}"
    n, d = p["holes"], p["hole_diameter"]
    if n:
        pitch = span / (n + 1)
        if pitch < d + lig:
            return (f"link.holes = {n}: {n} holes of {d:g} mm do not fit in the {span:g} mm web "
                    f"(pitch {pitch:.3g} mm < hole_diameter + {lig:g}); use fewer or smaller holes")
        for x in hole_centres(p):
            h = web_height(p, x + d / 2)  # the web is narrowest on the hole's joint side
            if d + 2 * lig > h:
                return (f"link.hole_diameter = {d!r}: must be <= {h - 2 * lig:.3g} (the web is {h:.3g} mm "
                        f"high at x = {x + d / 2:.3g} mm, with {lig:g} mm ligaments)")
    return None


def _web_in_boss(p: dict) -> float:
    """Area of the web's outline inside the boss circle (x <= 0), mm²."""
    R = p["boss_diameter"] / 2
    xa = -p["length"] + p["base_thickness"]
    a = p["web_tip_height"] / 2                                          # h(0)/2
    b = (p["web_tip_height"] - p["web_root_height"]) / 2 / (0.0 - xa)    # d(h/2)/dx (< 0 for a taper)
    # the edge a + b x meets √(R² − x²): (1 + b²) x² + 2ab x + a² − R² = 0, one root in (−R, 0)
    disc = math.sqrt((a * b) ** 2 - (1 + b * b) * (a * a - R * R))
    xs = [(-a * b + sgn * disc) / (1 + b * b) for sgn in (1, -1)]
    x0 = next(x for x in xs if -R <= x <= 0.0)

    def circle(x):  # ∫ √(R² − x²) dx
        return 0.5 * (x * math.sqrt(max(R * R - x * x, 0.0)) + R * R * math.asin(max(-1.0, min(1.0, x / R))))

    return 2 * ((circle(x0) - circle(-R)) + (-(a * x0 + 0.5 * b * x0 * x0)))


def volume(p: dict) -> float:
    """Closed-form volume of the foot, mm³ (see the module docstring)."""
    tf = p["base_thickness"]
    flange = (p["base_width"] * p["base_height"] - 4 * math.pi * (p["bolt_diameter"] / 2) ** 2) * tf
    trapezoid = 0.5 * (p["web_root_height"] + p["web_tip_height"]) * (p["length"] - tf)
    holes = p["holes"] * math.pi * (p["hole_diameter"] / 2) ** 2
    web = p["web_thickness"] * (trapezoid - holes - _web_in_boss(p))
    boss = math.pi * ((p["boss_diameter"] / 2) ** 2 - (p["boss_bore"] / 2) ** 2) * p["boss_length"]
    return flange + web + boss


def default_block_thickness(p: dict) -> float:
    """Not used by the pin; the boss length, mm."""
    return p["boss_length"]


def bolt_centres(p: dict) -> list[tuple[float, float]]:
    """(y, z) of the four bolt hole axes, mm."""
    sy, sz = p["bolt_spacing_y"] / 2, p["bolt_spacing_z"] / 2
    return [(a * sy, b * sz) for a in (-1, 1) for b in (-1, 1)]


def _web(occ, p: dict) -> int:
    xa = -p["length"] + p["base_thickness"]
    h0, h1, t = p["web_root_height"] / 2, p["web_tip_height"] / 2, p["web_thickness"]
    y = -t / 2
    pts = [occ.addPoint(x, y, z) for x, z in ((xa, -h0), (0.0, -h1), (0.0, h1), (xa, h0))]
    lines = [occ.addLine(pts[i], pts[(i + 1) % 4]) for i in range(4)]
    face = occ.addPlaneSurface([occ.addCurveLoop(lines)])
    out = occ.extrude([(2, face)], 0.0, t, 0.0)
    return next(tag for dim, tag in out if dim == 3)


def build(p: dict, *, block: BlockOptions | None = None) -> ShapeBuild:
    import gmsh  # lazy: heavy (OpenCASCADE); only while building a solid

    occ = gmsh.model.occ
    L, tf = p["length"], p["base_thickness"]
    bw, bh = p["base_width"], p["base_height"]
    R, r, lb = p["boss_diameter"] / 2, p["boss_bore"] / 2, p["boss_length"]
    flange = occ.addBox(-L, -bw / 2, -bh / 2, tf, bw, bh)
    web = _web(occ, p)
    boss = occ.addCylinder(0.0, -lb / 2, 0.0, 0.0, lb, 0.0, R)
    solid, _ = occ.fuse([(3, flange)], [(3, web), (3, boss)])
    rb = p["bolt_diameter"] / 2
    tools = [occ.addCylinder(-L - 1.0, y, z, tf + 2.0, 0.0, 0.0, rb) for y, z in bolt_centres(p)]
    tw = p["web_thickness"]
    tools += [occ.addCylinder(x, -tw, 0.0, 0.0, 2 * tw, 0.0, p["hole_diameter"] / 2) for x in hole_centres(p)]
    tools.append(occ.addCylinder(0.0, -lb, 0.0, 0.0, 2 * lb, 0.0, r))
    out, _ = occ.cut(solid, [(3, t) for t in tools])
    vols = [t for d, t in out if d == 3]
    if len(vols) != 1:
        raise GeometryError(f"orthoglide_foot: expected one solid after the booleans, got {len(vols)}")
    link = vols[0]
    blocks = (occ.addCylinder(0.0, -lb / 2, 0.0, 0.0, lb, 0.0, r),) if block is not None else ()
    if p["clamp"] == "face":
        clamp = Plane((-L, 0.0, 0.0), (1.0, 0.0, 0.0))
    else:
        clamp = AnyOf(tuple(Cylinder((-L, y, z), (1.0, 0.0, 0.0), rb, extent=(0.0, tf))
                            for y, z in bolt_centres(p)))
    return ShapeBuild(
        link=(link,),
        clamp=clamp,
        reference=Cylinder((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), r, extent=(-lb / 2, lb / 2)),
        length=L,
        block=blocks,
        volume=volume(p),
        extra={"volume_source": "analytic", "reference_point": (0.0, 0.0, 0.0)},
    )
