"""The frozen results of a study: what the reports are drawn from."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .studyfile import Study


@dataclass(frozen=True, eq=False)
class LinkModelResult:
    """A link's compliance by one model.

    Attributes
    ----------
    link, model
        Names.
    compliance
        (6, 6) in the link frame (:mod:`linkfea.conventions`), mm/N, 1/N, rad/(N·mm).
    provenance
        How it was obtained: ``source`` (geometry file), ``cache_key`` and ``cached``
        (fea), ``mesh`` figures, ``quality``, ``seconds``, model settings.
    """

    link: str
    model: str
    compliance: np.ndarray
    provenance: Mapping[str, Any] = field(default_factory=dict)

    @property
    def stiffness(self) -> np.ndarray:
        return np.linalg.inv(self.compliance)


@dataclass(frozen=True, eq=False)
class PostureResult:
    """A manipulator with one link model at one posture.

    Attributes
    ----------
    point
        (3,) platform reference point, mm, world frame.
    K, C
        (6, 6) Cartesian stiffness and compliance of the platform (world frame, about ``point``).
    principal
        :class:`linkfea.compare.Principal` of ``C``.
    rank, condition, singular
        Of ``K`` (as reported by the assembly).
    soft_direction
        (6,) unit twist of the smallest (length-scaled) eigenvalue of ``K``, or ``None``.
    wrench
        (6,) the study's ``[load] wrench`` (N, N·mm, world frame, about ``point``), or ``None``.
    deflection
        (6,) platform twist ``C · wrench`` (mm, rad), or ``None`` without a wrench.
    chains
        :class:`ChainResponse` per chain under ``wrench`` (empty without a wrench).
    """

    posture: str
    point: np.ndarray
    K: np.ndarray
    C: np.ndarray
    principal: Any
    rank: int = 6
    condition: float = float("nan")
    singular: bool = False
    soft_direction: np.ndarray | None = None
    wrench: np.ndarray | None = None
    deflection: np.ndarray | None = None
    chains: tuple = ()


@dataclass(frozen=True, eq=False)
class ChainResponse:
    """One chain of a manipulator under the study's wrench at one posture (the information after eq. 9).

    Attributes
    ----------
    name
        The chain's name (e.g. ``"puu chain x"``).
    wrench
        (6,) the wrench this chain carries at the platform point (world; N, N·mm).
    spring_deflections
        Virtual-spring deflection per label (``"act:q"``, ``"foot:dx"``, ...), in the springs' local
        frames: ``{label: (value, unit)}``, unit ``"mm"`` or ``"rad"``.
    passive_motions
        Passive-joint motion per label (``"u1a:q"``; ``"...:free0"`` a free direction of a singular
        spring, a unit-twist coordinate): ``{label: (value, unit)}``.
    rank_q
        Rank of the chain's J_q.
    """

    name: str
    wrench: np.ndarray
    spring_deflections: Mapping[str, tuple]
    passive_motions: Mapping[str, tuple]
    rank_q: int


@dataclass(frozen=True, eq=False)
class WorkspaceMap:
    """Principal compliances over a set of postures.

    ``kind`` is ``"diagonal"`` (``coordinate`` (n,): x = y = z of each point, mm) or
    ``"slice"`` (``u``, ``v`` (n,), the two in-plane coordinates, ``axis``/``value`` the
    plane).  ``points`` (n, 3) mm; ``translational``/``rotational`` (n, 3) ascending principal
    compliances (NaN where the posture is outside the workspace); ``valid`` (n,) bool.
    """

    kind: str
    points: np.ndarray
    translational: np.ndarray
    rotational: np.ndarray
    valid: np.ndarray
    coordinate: np.ndarray | None = None
    u: np.ndarray | None = None
    v: np.ndarray | None = None
    axis: str | None = None
    value: float | None = None
    shape: tuple[int, ...] | None = None


@dataclass(frozen=True)
class RatioRow:
    """Rotational compliance ratio of a 3-PUU to a 3-PRPaR (largest principal values)."""

    puu: str
    prpar: str
    link_model: str
    posture: str
    ratio: float
    paper: float | None


@dataclass(frozen=True, eq=False)
class StudyResult:
    """Everything a study computed; the reports are drawn from this alone.

    Attributes
    ----------
    study
        The validated :class:`Study`.
    links
        ``links[link][model]`` -> :class:`LinkModelResult`.
    comparisons
        ``comparisons[link][model]`` -> :class:`linkfea.compare.LinkComparison` (model vs fea).
    assembly
        ``assembly[manipulator][link_model][posture]`` -> :class:`PostureResult`.
    workspace
        ``workspace[manipulator][link_model][kind]`` -> :class:`WorkspaceMap`.
    reference_rows
        :class:`linkfea.compare.ReferenceRow` per manipulator, link model, posture, quantity.
    ratios
        :class:`RatioRow` per (PUU, PRPaR) pair, link model and posture.
    provenance
        Versions, timings per stage (s), cache keys, host, date.
    fea_uncertainty
        Propagated FEA uncertainty of the manipulators' largest principal compliances
        (:func:`linkfea.pipeline.uncertainty.table1_uncertainty`; empty without link estimates).
    """

    study: Study
    links: Mapping[str, Mapping[str, LinkModelResult]]
    comparisons: Mapping[str, Mapping[str, Any]]
    assembly: Mapping[str, Mapping[str, Mapping[str, PostureResult]]]
    workspace: Mapping[str, Mapping[str, Mapping[str, WorkspaceMap]]]
    reference_rows: tuple = ()
    ratios: tuple = ()
    provenance: Mapping[str, Any] = field(default_factory=dict)
    fea_uncertainty: Mapping[str, Any] = field(default_factory=dict)
