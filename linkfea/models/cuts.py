"""Cutting a link's sections for the beam models: one material, or a composite of its regions.

:class:`SectionCutter` gives the beam models (:mod:`linkfea.models.multibeam`) their sections at
planes ``x = const`` without their knowing whether the link is of one material:

* one material (``regions`` ``None``, or every region of the same beam moduli): the fused solid is
  cut (:func:`linkfea.models.surface.link_cut`) and each cut analysed as a homogeneous section
  (:func:`linkfea.models.sections.section_properties`), used with the moduli ``(E, G)`` of the
  caller — the isotropic numbers of every earlier release;
* several materials: each region is cut on its own (:func:`linkfea.models.surface.link_cut` with
  ``by_region``, in the same build)
  and the cut is a composite section in transformed form with reference moduli ``(E, G)``
  (:func:`linkfea.models.sections.composite_section`): a cut through a steel insert alone is the
  insert's section scaled by ``E_steel/E`` and ``G_steel/G``, a cut through a tube and its fitting
  carries both materials.  So along the length the regions change the section where they begin and
  end (the regions' faces are features of :func:`linkfea.models.surface.link_features`, where the
  multi-beam segments and their Gauss cuts break).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Mapping

import numpy as np

from .sections import (
    PartModuli,
    SectionProperties,
    composite_section,
    section_properties,
)
from .surface import link_cut, link_region_sections

logger = logging.getLogger(__name__)

#: How far (fraction of the link's size) a composite cut on a region interface moves towards the clamp.
INTERFACE_SHIFT = 1e-6


def _overlapping(c: Mapping) -> bool:
    """Whether two regions' polygons of a cut overlap (the plane lies on their common face)."""
    ps = list(c.values())
    total = sum(p.area for p in ps)
    return any(ps[i].intersection(ps[j]).area > 1e-9 * total for i in range(len(ps)) for j in range(i + 1, len(ps)))


@dataclass(frozen=True, eq=False)
class SectionCutter:
    """Sections of one link for the beam models.

    Attributes
    ----------
    fam, params
        The family module and its validated parameters.
    E, G, nu
        Reference moduli (MPa) and the Poisson's ratio of a one-material link's shear coefficients.
    regions
        Region name → :class:`PartModuli`, or ``None`` (one material).
    segments, elements
        Polygon edges per circle of the cuts, section mesh triangles.
    """

    fam: ModuleType
    params: Mapping[str, Any]
    E: float
    G: float
    nu: float
    regions: Mapping[str, PartModuli] | None = None
    segments: int = 128
    elements: int = 300

    @property
    def composite(self) -> bool:
        """Whether the regions differ in their beam moduli (then cuts are per-region dicts)."""
        return self.regions is not None and len(set(self.regions.values())) > 1

    def cut(self, xs) -> list:
        """The cuts at ``xs`` (mm): shapely polygons, or dicts region → polygon when :attr:`composite`.

        A composite cut lying on the face between two regions (an insert's end face) sees both
        regions' faces on top of each other; it is taken :data:`INTERFACE_SHIFT` of the link's size
        towards the clamp instead (the clamp-side region's section).
        """
        return self.plan_and_cut(list(np.atleast_1d(xs)))[1]

    def plan_and_cut(self, plan) -> tuple:
        """``(features, cuts)`` from one build of the solid: the cuts at ``plan(features)``, as :meth:`cut`
        (``plan`` a sequence of positions: those, and ``features`` ``None``).

        The solid is built once for its features and all the planes (:func:`linkfea.models.surface.link_cut`,
        by region when :attr:`composite`); only cuts lying on a region interface are cut again.
        """
        if not self.composite:
            c = link_cut(self.fam, self.params, plan, segments=self.segments)
            return c.features, list(c.polygons)
        c = link_cut(self.fam, self.params, plan, segments=self.segments, by_region=True)
        xs, out = np.asarray(c.xs, float), list(c.polygons)
        bad = [k for k, cut in enumerate(out) if _overlapping(cut)]
        if bad:
            span = float(np.ptp(xs)) if len(xs) > 1 else 0.0
            dx = INTERFACE_SHIFT * max(span, max(self.shape(out[k]).length for k in bad))
            logger.info("%s: cuts at x = %s mm lie on a region interface; taken %.3g mm towards the clamp",
                        self.fam.NAME, ", ".join(f"{xs[k]:g}" for k in bad), dx)
            again = link_region_sections(self.fam, self.params, xs[bad] - dx, segments=self.segments)
            for k, cut in zip(bad, again):
                out[k] = cut
        return c.features, out

    def shape(self, c):
        """The whole cut as one shapely geometry."""
        if isinstance(c, Mapping):
            from shapely.ops import unary_union  # lazy: only for section analysis

            return unary_union(list(c.values()))
        return c

    def is_multi(self, c) -> bool:
        """Whether the cut is several disconnected parts (an opening)."""
        return self.shape(c).geom_type == "MultiPolygon"

    def props(self, c) -> SectionProperties:
        """The cut's constants (transformed to ``(E, G)`` when composite)."""
        if not isinstance(c, Mapping):
            return section_properties(c, nu=self.nu, elements=self.elements)
        return composite_section([(p, self.regions[n]) for n, p in c.items()], e_ref=self.E, g_ref=self.G,
                                 elements=self.elements)

    def parts(self, c) -> list[SectionProperties]:
        """The constants of each disconnected part of the cut."""
        if not isinstance(c, Mapping):
            return [section_properties(q, nu=self.nu, elements=self.elements) for q in c.geoms]
        out = []
        for comp in self.shape(c).geoms:
            mine = {n: p.intersection(comp) for n, p in c.items()}
            out.append(self.props({n: p for n, p in mine.items() if p.area > 0}))
        return out
