"""The frozen results of a study: what the reports are drawn from."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ..assemble.stiffness import ChainResponse
from ..assemble.workspace import WorkspaceMap
from ..conventions import PrincipalCompliances
from .studyfile import Study

__all__ = ["ChainResponse", "LinkModelResult", "PostureResult", "RatioRow", "SpringShares", "StudyResult",
           "WorkspaceMap"]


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
    surface
        ``fea`` only: the :class:`linkfea.linksurface.LinkSurface` (mesh surface and the six unit-load
        fields) for the report's pictures, or ``None``.
    """

    link: str
    model: str
    compliance: np.ndarray
    provenance: Mapping[str, Any] = field(default_factory=dict)
    surface: Any = None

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
        :class:`linkfea.conventions.PrincipalCompliances` of ``C`` (ascending).
    rank, condition, singular
        Of ``K`` (as reported by the assembly).
    soft_direction
        (6,) unit twist of the smallest (length-scaled) eigenvalue of ``K``, or ``None``.
    wrench
        (6,) the study's ``[load] wrench`` (N, N·mm, world frame, about ``point``), or ``None``.
    deflection
        (6,) platform twist ``C · wrench`` (mm, rad), or ``None`` without a wrench.
    chains
        :class:`linkfea.assemble.stiffness.ChainResponse` per chain under ``wrench``, at this posture
        (empty without a wrench).
    shares
        :class:`SpringShares`: the work ``wᵀ t`` of the load split over the springs (``None`` without a
        wrench).
    """

    posture: str
    point: np.ndarray
    K: np.ndarray
    C: np.ndarray
    principal: PrincipalCompliances
    rank: int = 6
    condition: float = float("nan")
    singular: bool = False
    soft_direction: np.ndarray | None = None
    wrench: np.ndarray | None = None
    deflection: np.ndarray | None = None
    chains: tuple = ()
    shares: "SpringShares | None" = None


@dataclass(frozen=True)
class SpringShares:
    """Work ``wᵀ t`` of the load split over the springs of a machine at one posture
    (:func:`linkfea.pipeline.shares.spring_shares`).

    Attributes
    ----------
    total
        ``wᵀ t``, N·mm.
    work
        ``{chain: {spring: Δθᵀ K Δθ}}``, N·mm (springs by label prefix: ``act``, ``foot``, ...;
        a remainder of several springs without a known stiffness is labelled ``"a + b"``).
    chain_work
        ``{chain: w_iᵀ t}``, N·mm.
    """

    total: float
    work: dict
    chain_work: dict

    def by_spring(self) -> dict[str, float]:
        """Work per spring label summed over the chains, N·mm, in first-met order."""
        out: dict[str, float] = {}
        for per in self.work.values():
            for k, v in per.items():
                out[k] = out.get(k, 0.0) + v
        return out

    def fractions(self) -> dict[str, float]:
        """Share of ``wᵀ t`` per spring label (chains summed); NaN when ``wᵀ t`` is 0."""
        return {k: (v / self.total if self.total else float("nan")) for k, v in self.by_spring().items()}

    def chain_fractions(self, chain: str) -> dict[str, float | None]:
        """Share of ``wᵀ t`` per spring of ``chain``: a remainder ``"a + b"`` gives ``None`` to each of its
        springs (their split is not known), as does a zero ``wᵀ t``."""
        out: dict[str, float | None] = {}
        for k, v in self.work.get(chain, {}).items():
            for s in k.split(" + "):
                out[s] = v / self.total if (" + " not in k and self.total) else None
        return out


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
