"""Beam and multi-beam link models from real cross-sections (eq. 13 and section III.B).

Stages: :func:`surface.link_sections` cuts the link's solid by planes ``x = const``;
:func:`sections.section_properties` computes the constants of each cut;
:func:`beam.beam_compliance`, :func:`multibeam.single_beam` and :func:`multibeam.multibeam`
turn them into 6×6 compliances in the link frame (:mod:`linkfea.conventions`).
"""

from __future__ import annotations

from .beam import BeamModel, beam_compliance, section_compliance, segment_compliance
from .cuts import SectionCutter
from .multibeam import (
    beam_models,
    chain_compliance,
    frame_torsion,
    mean_compliance_section,
    multibeam,
    single_beam,
)
from .sections import (
    PartModuli,
    SectionProperties,
    composite_section,
    section_properties,
)
from .surface import (
    link_features,
    link_region_sections,
    link_sections,
    link_surface,
    slice_section,
)

__all__ = [
    "BeamModel",
    "PartModuli",
    "SectionCutter",
    "SectionProperties",
    "beam_compliance",
    "beam_models",
    "chain_compliance",
    "composite_section",
    "link_sections",
    "link_features",
    "link_region_sections",
    "link_surface",
    "frame_torsion",
    "mean_compliance_section",
    "multibeam",
    "section_compliance",
    "section_properties",
    "segment_compliance",
    "single_beam",
    "slice_section",
]
