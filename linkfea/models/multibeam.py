"""Multi-beam model of a link (section III.B): N serial beam segments along x.

Derivation
----------
The link is a serial chain of N prismatic segments ``[x_{i-1}, x_i]`` with
``x_0 = −L`` (clamp) and ``x_N`` the tip, rigidly joined end to end; segment
``i`` has the section cut at its station (default: its mid-length) and runs on
that section's centroidal line.  Each segment is a 6-d.o.f. virtual spring with
deflection ``θ_i`` (its tip twist relative to its root, about its tip point
``p_i``) and compliance ``K_i⁻¹`` (:func:`linkfea.models.beam.segment_compliance`
before transport).  The link's tip twist is the sum of the spring twists moved to
the origin, ``t = Σ Ad(p_i) θ_i = J_b θ`` with ``J_b = [Ad(p_1) … Ad(p_N)]``, and a
tip wrench ``w`` loads every spring with ``Ad(p_i)ᵀ w = J_bᵀ w`` (the segments
outboard are rigid for spring ``i``).  So ``θ = K_b⁻¹ J_bᵀ w`` with
``K_b = diag(K_i)`` and

    C_link = J_b K_b⁻¹ J_bᵀ = Σ_i Ad(p_i) K_i⁻¹ Ad(p_i)ᵀ,

the sum of the segments' compliances transported to the link frame (no passive
joints, no inversion of a singular matrix).  For N = 1 it is the single beam; for
a prismatic bar the segment integrals add up to the integral over the whole
length, so every N gives eq. 13 exactly (Euler-Bernoulli and Timoshenko alike).
"""

from __future__ import annotations

import logging
from types import ModuleType
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import InputError
from .beam import BeamModel, _check_theory, _length, resolve_family, segment_compliance
from .sections import section_properties
from .surface import link_sections

logger = logging.getLogger(__name__)


def chain_compliance(breaks: Sequence[float], sections: Sequence, E: float, nu: float, *,
                     theory: str = "timoshenko") -> np.ndarray:
    """``J_b K_b⁻¹ J_bᵀ`` for segments ``[breaks[i], breaks[i+1]]`` with the given sections."""
    _check_theory(theory)
    b = np.asarray(breaks, dtype=float)
    if len(sections) != len(b) - 1:
        raise InputError(f"{len(b)} breaks need {len(b) - 1} sections, got {len(sections)}")
    C = np.zeros((6, 6))
    for x0, x1, s in zip(b[:-1], b[1:], sections):
        C += segment_compliance(x0, x1, s, E, nu, theory=theory)
    return 0.5 * (C + C.T)


def multibeam(fam: ModuleType | str, params: Mapping[str, Any], E: float, nu: float, *,
              n: int = 4, breaks: Sequence[float] | None = None, stations: Sequence[float] | None = None,
              theory: str = "timoshenko", segments: int = 128, elements: int = 300) -> BeamModel:
    """The link ``fam(params)`` as a serial chain of beam segments with sections cut from its geometry.

    Parameters
    ----------
    fam
        Family module or name (then ``params`` are validated with ``check_params``).
    params
        The family's parameters.
    E, nu
        Young's modulus (MPa) and Poisson's ratio.
    n
        Number of equal segments (ignored when ``breaks`` is given).
    breaks
        Segment ends along x, mm, increasing from ``−L`` to ``0`` (e.g. to break at a step).
    stations
        Where to cut each segment's section, mm; default its mid-length.  A station on a
        face where the section changes is ambiguous: keep stations inside the segments.
    theory
        ``"timoshenko"`` or ``"euler"``.
    segments, elements
        Polygon edges per circle of the cut and section mesh size (see
        :func:`linkfea.models.surface.link_sections`, :func:`linkfea.models.sections.section_properties`).

    Raises
    ------
    InputError
        Bad ``n``, ``breaks``, ``stations`` or ``theory``.
    """
    _check_theory(theory)
    fam, params = resolve_family(fam, params)
    L = _length(fam, params)
    if breaks is None:
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise InputError(f"n = {n!r}: must be a whole number >= 1", field="model.segments")
        b = np.linspace(-L, 0.0, int(n) + 1)
    else:
        b = np.asarray(breaks, dtype=float)
        if b.ndim != 1 or len(b) < 2 or not np.all(np.diff(b) > 0) or not np.isclose(b[0], -L) \
                or not np.isclose(b[-1], 0.0):
            raise InputError(f"breaks = {list(map(float, b))}: must increase from -{L:g} to 0 mm",
                             field="model.breaks")
    st = 0.5 * (b[:-1] + b[1:]) if stations is None else np.asarray(stations, dtype=float)
    if st.shape != (len(b) - 1,) or np.any(st <= b[:-1]) or np.any(st >= b[1:]):
        raise InputError(f"stations = {list(map(float, np.atleast_1d(st)))}: need one inside each "
                         f"segment of {list(map(float, b))}", field="model.stations")
    polys = link_sections(fam, params, st, segments=segments)
    for x, q in zip(st, polys):
        if q.geom_type == "MultiPolygon":
            logger.info("%s: the cut at x = %g mm has %d disconnected parts; their torsion constants "
                        "and shear areas are added", fam.NAME, x, len(q.geoms))
    secs = tuple(section_properties(p, nu=nu, elements=elements) for p in polys)
    C = chain_compliance(b, secs, E, nu, theory=theory)
    logger.info("%s multi-beam, %d segment(s), %s", fam.NAME, len(secs), theory)
    return BeamModel(matrix=C, theory=theory, breaks=tuple(map(float, b)), stations=tuple(map(float, st)),
                     sections=secs)
