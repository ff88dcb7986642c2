"""``delta_arm``: the upper arm of a Delta robot (Clavel), between the motor and the forearms.

A rectangular bar (``bar_width`` along y, ``bar_height`` along z) runs along x
from a hub on the motor shaft to a transverse end tube that carries the two
forearm joints of the parallelogram.  Both are cylinders along y (the
actuator axis, parallel to the parallelogram's joint axes in the 3-RRPaR
model): the hub (``hub_diameter`` x ``hub_length``, bored to ``hub_bore`` for
the shaft) and the end tube (``end_diameter`` x ``end_length``, bored to
``end_bore``).  ``end_length`` is about the forearm pair's spacing, so the end
tube is much longer than the hub: the arm is T-shaped, not prismatic.

Link frame (:mod:`linkfea.conventions`): origin at the centre of the end tube
(the far joint centre, midway between the forearm joints), x from the motor
axis towards it; the motor axis is the line ``x = -length, z = 0`` along y.
Clamp: the hub bore (the arm keyed on a rigid shaft).  Reference: the end
tube's bore.  Block: a pin filling that bore (``BlockOptions.thickness`` is
not used).

Plausible dimensions (an aluminium arm of a small Clavel-type Delta, arm
250 mm, forearm 500 mm, forearm pair 100 mm apart — the default study
``pipelines/orthoglide.toml`` sets its Delta to these lengths): ``length =
250``, ``bar_width = 12``, ``bar_height = 20``, hub Ø50 x 30 with a Ø16 bore,
end tube Ø26 x 120 (the forearm pair plus their bearings) with a Ø10 bore.

Volume: closed form of :mod:`linkfea.shapes._eyebar` (hub and end tube are
its two "eyes").
"""

from __future__ import annotations

from . import BlockOptions, Param, ShapeBuild
from ._eyebar import Eye, bore_selector, build_eyebar, check_eyes, pin, volume

NAME = "delta_arm"
#: The plausible dimensions of the docstring (mm), as parameters.
EXAMPLE = {"length": 250.0, "bar_width": 12.0, "bar_height": 20.0, "hub_diameter": 50.0,
           "hub_bore": 16.0, "hub_length": 30.0, "end_diameter": 26.0, "end_bore": 10.0,
           "end_length": 120.0}
PARAMETERS = {
    "length": Param("motor axis to the far joint centre along x, mm"),
    "bar_width": Param("arm section along y (the motor axis), mm; <= hub_length and end_length"),
    "bar_height": Param("arm section along z, mm; < hub_diameter and end_diameter"),
    "hub_diameter": Param("outer diameter of the hub, mm"),
    "hub_bore": Param("shaft bore of the hub, mm; < hub_diameter"),
    "hub_length": Param("hub length along y, mm"),
    "end_diameter": Param("outer diameter of the end tube, mm"),
    "end_bore": Param("bore of the end tube, mm; < end_diameter"),
    "end_length": Param("end tube length along y (about the forearm joint spacing), mm"),
}


def eyes(p: dict) -> dict[str, Eye]:
    """The hub and the end tube as eyes, by parameter prefix."""
    return {
        "hub": Eye(p["hub_diameter"], p["hub_bore"], p["hub_length"]),
        "end": Eye(p["end_diameter"], p["end_bore"], p["end_length"]),
    }


def check(p: dict) -> str | None:
    """Bores inside hub and end tube, bar inside their outlines, hub and end tube apart."""
    return check_eyes(p["length"], p["bar_width"], p["bar_height"], eyes(p))


def default_block_thickness(p: dict) -> float:
    """Not used by the pin; the end tube's length, mm."""
    return p["end_length"]


def build(p: dict, *, block: BlockOptions | None = None) -> ShapeBuild:
    import gmsh  # lazy: heavy (OpenCASCADE); only while building a solid

    occ = gmsh.model.occ
    L = p["length"]
    e = eyes(p)
    link = build_eyebar(occ, L, p["bar_width"], p["bar_height"], e["hub"], e["end"])
    blocks = (pin(occ, 0.0, e["end"]),) if block is not None else ()
    return ShapeBuild(
        link=(link,),
        clamp=bore_selector(-L, e["hub"]),
        reference=bore_selector(0.0, e["end"]),
        length=L,
        block=blocks,
        volume=volume(L, p["bar_width"], p["bar_height"], e["hub"], e["end"]),
        extra={"volume_source": "analytic", "reference_point": (0.0, 0.0, 0.0)},
    )
