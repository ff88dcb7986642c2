"""Shared geometry of the bars with end eyes (parallelogram bar, 3-PUU limb, Delta arm).

A straight bar of rectangular section (``width`` along y, ``height`` along z)
runs along x between the centres of two eyes.  An eye is a cylinder whose axis
is parallel to y (the joint axis), with a diameter, a length along y and a
coaxial bore.  The near eye is centred at ``x = -length``, the far eye at the
origin (the far joint centre, the reference point).

Closed-form volume (valid under :func:`check_eyes`: the bar height is smaller
than each eye diameter and the bar width is not larger than each eye length,
so the bar end lies inside each eye and meets it on its round face)::

    V = L b h + Σ_eyes [ π (R² − r²) t − b A(R, h/2) ],
    A(R, a) = a √(R² − a²) + R² asin(a / R),

where ``A`` is the area of the half-disc strip ``{x > 0, |z| < a}`` of a disc
of radius ``R`` — the part of the bar already inside that eye.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import GeometryError
from .selectors import Cylinder

#: The joint axis (eye axis) in the link frame.
EYE_AXIS = (0.0, 1.0, 0.0)


@dataclass(frozen=True)
class Eye:
    """A joint eye: outer ``diameter``, ``bore`` diameter, ``length`` along the joint axis y, mm."""

    diameter: float
    bore: float
    length: float


def strip_area(R: float, a: float) -> float:
    """Area of ``{x > 0, |z| < a}`` inside the disc of radius ``R`` (``a <= R``), mm²."""
    return a * math.sqrt(R * R - a * a) + R * R * math.asin(a / R)


def volume(length: float, width: float, height: float, near: Eye, far: Eye) -> float:
    """Closed-form volume of the bar with its two eyes, mm³ (see the module docstring)."""
    v = length * width * height
    for e in (near, far):
        R, r = e.diameter / 2, e.bore / 2
        v += math.pi * (R * R - r * r) * e.length - width * strip_area(R, height / 2)
    return v


def check_eyes(length: float, width: float, height: float, eyes: dict[str, Eye], *,
               width_field: str = "bar_width", height_field: str = "bar_height") -> str | None:
    """Cross-field constraints; ``eyes`` maps the parameter prefix (e.g. ``"near_eye"``) to its eye.

    Returns a one-line message naming the field and the allowed range, or ``None``.
    """
    for name, e in eyes.items():
        if e.bore >= e.diameter:
            return (f"link.{name}_bore = {e.bore!r}: must be < {name}_diameter = {e.diameter!r} "
                    "(the eye needs a wall)")
        if height >= e.diameter:
            return (f"link.{height_field} = {height!r}: must be < {name}_diameter = {e.diameter!r} "
                    "(the bar must meet the eye on its round face)")
        if width > e.length:
            return (f"link.{width_field} = {width!r}: must be <= {name}_length = {e.length!r} "
                    "(the bar must not stick out of the eye along the joint axis)")
    gap = sum(e.diameter for e in eyes.values()) / len(eyes)
    if length <= gap:
        return (f"link.length = {length!r}: must be > {gap!r}, the mean eye diameter "
                "(the eyes must not overlap)")
    return None


def build_eyebar(occ, length: float, width: float, height: float, near: Eye, far: Eye) -> int:
    """OCC volume tag of the bar fused with its eyes and bored (call inside a gmsh session)."""
    L = length
    bar = occ.addBox(-L, -width / 2, -height / 2, L, width, height)
    eyes = [occ.addCylinder(x, -e.length / 2, 0.0, 0.0, e.length, 0.0, e.diameter / 2)
            for x, e in ((-L, near), (0.0, far))]
    fused, _ = occ.fuse([(3, bar)], [(3, t) for t in eyes])
    bores = [occ.addCylinder(x, -e.length, 0.0, 0.0, 2 * e.length, 0.0, e.bore / 2)
             for x, e in ((-L, near), (0.0, far))]
    out, _ = occ.cut(fused, [(3, t) for t in bores])
    vols = [t for d, t in out if d == 3]
    if len(vols) != 1:
        raise GeometryError(f"eye bar: expected one solid after the booleans, got {len(vols)}")
    return vols[0]


def pin(occ, x: float, e: Eye) -> int:
    """A pin filling the bore of eye ``e`` centred at ``x`` (the pseudo-rigid reference body)."""
    return occ.addCylinder(x, -e.length / 2, 0.0, 0.0, e.length, 0.0, e.bore / 2)


def bore_selector(x: float, e: Eye) -> Cylinder:
    """The bore surface of eye ``e`` centred at ``(x, 0, 0)``."""
    return Cylinder((x, 0.0, 0.0), EYE_AXIS, e.bore / 2, extent=(-e.length / 2, e.length / 2))
