"""Assembly stage of a study: the manipulators with each link model at the named postures and over
the workspace maps, the paper's Table I rows and the PUU/PRPaR rotational ratios."""

from __future__ import annotations

import dataclasses
import logging
import warnings
from typing import Any, Mapping

import numpy as np

from ..assemble.manipulators import build
from ..assemble.workspace import WorkspaceMap, diagonal_map, evaluate, slice_map
from ..compare import against_reference, block_statistic, table_statistic
from ..conventions import PrincipalCompliances, principal_compliances
from ..errors import KinematicsError, SingularityWarning, SolverError
from .chains import DescribedMachine, build_chains
from .links import Progress, _tick
from .results import LinkModelResult, PostureResult, RatioRow
from .shares import spring_shares
from .studyfile import ManipulatorEntry, Study

logger = logging.getLogger(__name__)


def build_machine(study: Study, entry: ManipulatorEntry, links: Mapping[str, Mapping[str, LinkModelResult]],
                  link_model: str):
    """The manipulator object of ``entry`` with the link compliances of ``link_model``.

    A link with the single model ``explicit`` supplies it whatever ``link_model`` is.
    Built by :func:`linkfea.assemble.manipulators.build` (which validates the geometry keys), or for
    ``type = "chains"`` a :class:`linkfea.pipeline.chains.DescribedMachine` of the described chains
    with the links' compliances substituted.
    """
    comp = {}
    for role, ln in entry.links.items():
        per = links[ln]
        comp[role] = (per[link_model] if link_model in per else per["explicit"]).compliance
    if entry.type == "chains":
        by_link = {ln: comp[role] for role, ln in entry.links.items()}
        chains = build_chains(entry.chains.chains, by_link, source=str(study.source),
                              field=f"manipulators.{entry.name}")
        return DescribedMachine(entry.name, chains, entry.chains.point)
    t = entry.table
    return build(entry.type, foot_compliance=comp["foot"], leg_compliance=comp["leg"],
                 actuator_stiffness=t.get("actuator_stiffness"), parallelogram=t.get("parallelogram"),
                 geometry=t.get("geometry"), source=str(study.source), field=f"manipulators.{entry.name}")


def _principal_at(pc: PrincipalCompliances, j: int) -> PrincipalCompliances:
    """Posture ``j`` of batched principal compliances."""
    return PrincipalCompliances(pc.translational[j], pc.rotational[j], pc.translational_directions[j],
                                pc.rotational_directions[j])


def workspace_maps(machine, ws: Mapping[str, Any]) -> dict[str, WorkspaceMap]:
    """The study's workspace maps of one machine (batched; points outside the workspace are NaN)."""
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SingularityWarning)  # a map may graze singular postures
        if "diagonal" in ws:
            d = ws["diagonal"]
            out["diagonal"] = diagonal_map(machine, d["start"], d["stop"], d["points"])
        if "slice" in ws:
            d = ws["slice"]
            out["slice"] = slice_map(machine, d["axis"], d["value"], d["range"], d["points"])
    return out


def assemble_study(study: Study, links: Mapping[str, Mapping[str, LinkModelResult]], *,
                   progress: Progress | None = None, maps: bool = True):
    """Every manipulator with each of its link models at its postures and over the workspace.

    Returns
    -------
    assembly : dict
        ``assembly[manipulator][link_model][posture]`` -> :class:`PostureResult` (under a wrench with its
        chains' responses and the spring shares of :func:`linkfea.pipeline.shares.spring_shares`).
    workspace : dict
        ``workspace[manipulator][link_model][kind]`` -> :class:`WorkspaceMap` (empty tables when
        ``maps`` is false: postures only, e.g. for ``linkfea assemble``).

    Raises
    ------
    KinematicsError
        A named posture is outside a manipulator's workspace (the study file, the manipulator,
        the posture and the chain are named).
    """
    assembly: dict = {}
    workspace: dict = {}
    jobs = [(e, lm) for e in study.manipulators.values() for lm in e.link_models]
    for i, (e, lm) in enumerate(jobs):
        _tick(progress, f"assemble {e.name} with {lm} links", i / max(len(jobs), 1))
        machine = build_machine(study, e, links, lm)
        described = e.type == "chains"
        pts = (e.chains.point[None] if described else np.array([study.postures[p] for p in e.postures]))
        try:
            res = evaluate(machine, pts, wrench=study.wrench)
        except (KinematicsError, SolverError) as exc:
            raise type(exc)(f"{study.source}: manipulators.{e.name} (postures {', '.join(e.postures)}): "
                            f"{_one_line(exc)}") from None
        ms = res.stiffness
        pc = res.principal  # linkfea.assemble.stiffness.principal_of: +inf along unresisted directions
        per = {}
        for j, pn in enumerate(e.postures):
            C = np.asarray(ms.C[j], float)
            dfl = None if res.deflection is None else np.asarray(res.deflection[j], float)
            pr = PostureResult(pn, pts[j], np.asarray(ms.K[j], float), C, _principal_at(pc, j),
                               int(ms.rank[j]), float(ms.cond[j]), bool(ms.singular[j]),
                               np.asarray(ms.soft_direction[j], float), study.wrench, dfl,
                               tuple(c.at(j) for c in res.chains))
            if dfl is not None and pr.chains:
                pr = dataclasses.replace(pr, shares=spring_shares(study, links, e.name, lm, pr))
            per[pn] = pr
        assembly.setdefault(e.name, {})[lm] = per
        # workspace maps need inverse kinematics: a described machine has its one posture only
        workspace.setdefault(e.name, {})[lm] = (workspace_maps(machine, study.workspace)
                                                if maps and not described else {})
    _tick(progress, "assemble", 1.0)
    return assembly, workspace


def _one_line(exc) -> str:
    return " ".join(str(exc).split())


def reference_rows(study: Study, assembly) -> tuple:
    """Rows of the paper's table (the table's statistic, the other beside it) for every matching manipulator."""
    if study.reference is None:
        return ()
    rows = []
    for mn, per in assembly.items():
        mtype = study.manipulators[mn].type
        for lm, per_p in per.items():
            for pn, pr in per_p.items():
                rows += against_reference(mn, mtype, lm, pn, pr.C, study.reference)
    return tuple(rows)


def rotational_ratios(study: Study, assembly) -> tuple:
    """PUU / PRPaR ratios of the rotational compliance, per link model and posture.

    The statistic is the reference table's (``[meta] statistic``: the block's diagonal entry or its
    largest eigenvalue, :func:`linkfea.compare.table_statistic`; the largest eigenvalue without a table).
    """
    stat = table_statistic(study.reference or {})
    puus = [m for m, e in study.manipulators.items() if e.type == "puu" and m in assembly]
    prs = [m for m, e in study.manipulators.items() if e.type == "orthoglide" and m in assembly]
    vals = (study.reference or {}).get("values", {})
    rows = []
    for a in puus:
        for b in prs:
            for lm in assembly[a]:
                if lm not in assembly[b]:
                    continue
                for pn in assembly[a][lm]:
                    if pn not in assembly[b][lm]:
                        continue
                    r = (block_statistic(assembly[a][lm][pn].C, "rotational", stat)
                         / block_statistic(assembly[b][lm][pn].C, "rotational", stat))
                    pa, pb = vals.get("puu", {}).get(pn), vals.get("orthoglide", {}).get(pn)
                    paper = pa["rotational"] / pb["rotational"] if pa and pb else None
                    rows.append(RatioRow(a, b, lm, pn, float(r), paper))
    return tuple(rows)
