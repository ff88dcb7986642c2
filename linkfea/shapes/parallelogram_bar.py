"""``parallelogram_bar``: one bar of a parallelogram leg, with an eye at each end.

A rectangular bar (``bar_width`` along y, the joint axis; ``bar_height`` along
z) joins two identical eyes (cylinders along y of ``eye_diameter`` and
``eye_length``, bored to ``eye_bore``) whose centres are ``length`` apart:
``length`` is the bar's joint-to-joint distance, the ``L`` of eqs 15-17 of
Pashkevich, Chablat & Wenger.  In the parallelogram the two bars lie at
``z = ±d/2`` and turn about y (eqs 15-16).

Link frame (:mod:`linkfea.conventions`): origin at the far eye's centre (the
far joint centre, the reference point), x from the near eye towards it.
Clamp: the near eye's bore (a :class:`~linkfea.shapes.selectors.Cylinder`
about ``(-length, 0, 0)`` along y).  Reference: the far eye's bore.  Block: a
pin filling the far bore (the ``thickness`` of :class:`BlockOptions` is not
used: the pin is as long as the eye).

Plausible dimensions (the Orthoglide's aluminium parallelogram bars, after
the prototype of Chablat & Wenger's reference [15]: leg length 310.25 mm):
``length = 310.25``, ``bar_width = 12``, ``bar_height = 16``, ``eye_diameter =
28``, ``eye_bore = 12`` (a Ø12 mm pin or bearing seat), ``eye_length = 16``.
The Delta forearm uses the same family with ``length = 500``, a 10 x 10 bar
and Ø20/Ø8 x 12 eyes (``geometry/delta_forearm.toml``).

Volume: closed form of :mod:`linkfea.shapes._eyebar`.
"""

from __future__ import annotations

from . import BlockOptions, Param, ShapeBuild
from ._eyebar import Eye, bore_selector, build_eyebar, check_eyes, pin, volume

NAME = "parallelogram_bar"
#: The plausible dimensions of the docstring (mm), as parameters.
EXAMPLE = {"length": 310.25, "bar_width": 12.0, "bar_height": 16.0, "eye_diameter": 28.0,
           "eye_bore": 12.0, "eye_length": 16.0}
PARAMETERS = {
    "length": Param("distance between the eye centres (joint to joint) along x, mm"),
    "bar_width": Param("bar section along y (the joint axis), mm"),
    "bar_height": Param("bar section along z, mm; < eye_diameter"),
    "eye_diameter": Param("outer diameter of the eyes, mm"),
    "eye_bore": Param("bore diameter of the eyes, mm; < eye_diameter"),
    "eye_length": Param("length of the eyes along y, mm; >= bar_width"),
}


def eye(p: dict) -> Eye:
    """The (identical) eyes of the bar."""
    return Eye(p["eye_diameter"], p["eye_bore"], p["eye_length"])


def check(p: dict) -> str | None:
    """Bore inside the eye, bar inside the eye's outline, eyes not overlapping."""
    return check_eyes(p["length"], p["bar_width"], p["bar_height"], {"eye": eye(p)})


def default_block_thickness(p: dict) -> float:
    """Not used by the pin (it fills the bore); the eye length, mm, for the record."""
    return p["eye_length"]


def build(p: dict, *, block: BlockOptions | None = None) -> ShapeBuild:
    return build_bar(p["length"], p["bar_width"], p["bar_height"], eye(p), block=block)


def build_bar(L: float, b: float, h: float, e: Eye, *, block: BlockOptions | None = None) -> ShapeBuild:
    """A bar ``b`` (y) × ``h`` (z) with equal eyes ``e`` at ``x = -L`` (clamped bore) and ``x = 0``
    (reference bore, pin block), mm; shared with :mod:`.puu_limb`."""
    import gmsh  # lazy: heavy (OpenCASCADE); only while building a solid

    occ = gmsh.model.occ
    link = build_eyebar(occ, L, b, h, e, e)
    blocks = (pin(occ, 0.0, e),) if block is not None else ()
    return ShapeBuild(
        link=(link,),
        clamp=bore_selector(-L, e),
        reference=bore_selector(0.0, e),
        length=L,
        block=blocks,
        volume=volume(L, b, h, e, e),
        extra={"volume_source": "analytic", "reference_point": (0.0, 0.0, 0.0)},
    )
