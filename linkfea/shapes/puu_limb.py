"""``puu_limb``: the 3-PUU equivalent limb — a parallelogram bar with doubled section.

Section IV.A of Pashkevich, Chablat & Wenger replaces each parallelogram leg
of the Orthoglide by one limb with a U-joint at each end, "the parallelogram
bars with doubled cross-section area".  This family is the
:mod:`~linkfea.shapes.parallelogram_bar` geometry with the section scaled by
``area_factor`` (default 2) **along the joint axis y**: the bar width and the
eye length are multiplied by ``area_factor``, the bar height (in the plane of
the parallelogram) and the eye diameters are kept.  So the limb is the two
bars of the parallelogram put side by side: the area, the axial stiffness and
``Iy = ∫ z² dA`` (bending about y, in the plane x-z of the parallelogram)
double exactly — each bar bending about its own axis, as in the
parallelogram — while ``Iz = ∫ y² dA`` (bending about z, out of that plane)
grows by ``area_factor³`` because the section is wider along y.  The paper does
not say which way the area was doubled; this is the choice documented here.

Parameters are those of ``parallelogram_bar`` (the single bar's dimensions)
plus ``area_factor``.  Link frame, clamp (near bore), reference (far bore),
block (a pin filling the far bore): as ``parallelogram_bar``.

Plausible dimensions: the Orthoglide bar of ``parallelogram_bar``
(``length = 310.25``, 12 x 16 bar, Ø28/Ø12 x 16 eyes) with ``area_factor = 2``:
a 24 x 16 limb with 32 mm long eyes.
"""

from __future__ import annotations

from . import BlockOptions, Param, ShapeBuild
from . import parallelogram_bar as _bar
from ._eyebar import Eye

NAME = "puu_limb"
#: The plausible dimensions of the docstring (mm), as parameters.
EXAMPLE = dict(_bar.EXAMPLE, area_factor=2.0)
PARAMETERS = dict(_bar.PARAMETERS)
PARAMETERS["area_factor"] = Param(
    "ratio of the limb's section area to one parallelogram bar's (widens the bar and the eyes along y)",
    default=2.0,
)


def scaled(p: dict) -> tuple[float, float, Eye]:
    """The limb's (bar width, bar height, eye) after scaling by ``area_factor``, mm."""
    f = p["area_factor"]
    e = Eye(p["eye_diameter"], p["eye_bore"], f * p["eye_length"])
    return f * p["bar_width"], p["bar_height"], e


def check(p: dict) -> str | None:
    """As ``parallelogram_bar``, on the single bar (the scaling keeps every constraint)."""
    return _bar.check(p)


def default_block_thickness(p: dict) -> float:
    """Not used by the pin; the limb's eye length, mm."""
    return p["area_factor"] * p["eye_length"]


def build(p: dict, *, block: BlockOptions | None = None) -> ShapeBuild:
    b, h, e = scaled(p)
    return _bar.build_bar(p["length"], b, h, e, block=block)
