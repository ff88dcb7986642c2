"""Assembly stage of a study: the manipulators with each link model at the named postures and over
the workspace maps, the paper's Table I rows and the PUU/PRPaR rotational ratios."""

from __future__ import annotations

import logging
from typing import Any, Mapping

import numpy as np

from .links import Progress, _tick
from .results import ChainResponse, LinkModelResult, PostureResult, RatioRow, WorkspaceMap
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
    from ..assemble.manipulators import build

    comp = {}
    for role, ln in entry.links.items():
        per = links[ln]
        comp[role] = (per[link_model] if link_model in per else per["explicit"]).compliance
    if entry.type == "chains":
        from .chains import DescribedMachine, build_chains

        by_link = {ln: comp[role] for role, ln in entry.links.items()}
        chains = build_chains(entry.chains.chains, by_link, source=str(study.source),
                              field=f"manipulators.{entry.name}")
        return DescribedMachine(entry.name, chains, entry.chains.point)
    t = entry.table
    return build(entry.type, foot_compliance=comp["foot"], leg_compliance=comp["leg"],
                 actuator_stiffness=t.get("actuator_stiffness"), parallelogram=t.get("parallelogram"),
                 geometry=t.get("geometry"), source=str(study.source), field=f"manipulators.{entry.name}")


def _coordinate_units(chain) -> tuple[list[str], list[str]]:
    """Units of a chain's spring coordinates and passive coordinates, in the order of its Jacobian's labels."""
    from ..assemble.chain import Joint, Spring

    th, q = [], []
    for e in chain.elements:
        if isinstance(e, Joint):
            u = "mm" if e.kind == "prismatic" else "rad"
            if e.role == "actuated":
                th.append(u)
            elif e.role == "passive":
                q.append(u)
        elif isinstance(e, Spring):
            th += ["mm"] * 3 + ["rad"] * 3
            q += ["free-direction coordinate"] * int(e.null.shape[-1])
    return th, q


def _chain_responses(res, chains, j: int) -> tuple:
    """Per chain at posture ``j`` of :func:`linkfea.assemble.workspace.evaluate`'s result under its wrench."""
    out = []
    for d, ch in zip(res.chains, chains):
        tu, qu = _coordinate_units(ch)
        if len(tu) != len(d.theta_labels) or len(qu) != len(d.q_labels):  # pragma: no cover - defensive
            tu, qu = [""] * len(d.theta_labels), [""] * len(d.q_labels)
        out.append(ChainResponse(
            d.name, np.asarray(d.wrench[j], float),
            {lab: (float(v), u) for lab, v, u in zip(d.theta_labels, d.dtheta[j], tu)},
            {lab: (float(v), u) for lab, v, u in zip(d.q_labels, d.dq[j], qu)},
            int(np.asarray(d.rank_q)[j])))
    return tuple(out)


def _ascending(a: np.ndarray) -> np.ndarray:
    return np.sort(np.asarray(a, float), axis=-1)


def _convert_map(wm) -> WorkspaceMap:
    """A :class:`linkfea.assemble.workspace.WorkspaceMap` as this module's flat :class:`WorkspaceMap`."""
    shape = wm.reachable.shape
    P = np.asarray(wm.points, float).reshape(-1, 3)
    tr = _ascending(wm.translational.reshape(-1, 3))
    rot = _ascending(wm.rotational.reshape(-1, 3))
    ok = np.asarray(wm.reachable).reshape(-1)
    if wm.kind == "diagonal":
        return WorkspaceMap("diagonal", P, tr, rot, ok, coordinate=np.asarray(wm.coordinates[0], float))
    axis = next(a for a in "xyz" if a not in wm.axes)
    iu, iv = ("xyz".index(a) for a in wm.axes)
    value = float(P[0, "xyz".index(axis)])
    return WorkspaceMap("slice", P, tr, rot, ok, u=P[:, iu], v=P[:, iv], axis=axis, value=value,
                        shape=tuple(shape))


def workspace_maps(machine, ws: Mapping[str, Any]) -> dict[str, WorkspaceMap]:
    """The study's workspace maps of one machine (batched; points outside the workspace are NaN)."""
    import warnings

    from ..assemble.workspace import diagonal_map, slice_map
    from ..errors import SingularityWarning

    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SingularityWarning)  # a map may graze singular postures
        if "diagonal" in ws:
            d = ws["diagonal"]
            out["diagonal"] = _convert_map(diagonal_map(machine, d["start"], d["stop"], d["points"]))
        if "slice" in ws:
            d = ws["slice"]
            out["slice"] = _convert_map(slice_map(machine, d["axis"], d["value"], d["range"], d["points"]))
    return out


def assemble_study(study: Study, links: Mapping[str, Mapping[str, LinkModelResult]], *,
                   progress: Progress | None = None, maps: bool = True):
    """Every manipulator with each of its link models at its postures and over the workspace.

    Returns
    -------
    assembly : dict
        ``assembly[manipulator][link_model][posture]`` -> :class:`PostureResult`.
    workspace : dict
        ``workspace[manipulator][link_model][kind]`` -> :class:`WorkspaceMap` (empty tables when
        ``maps`` is false: postures only, e.g. for ``linkfea assemble``).

    Raises
    ------
    KinematicsError
        A named posture is outside a manipulator's workspace (the study file, the manipulator,
        the posture and the chain are named).
    """
    from ..assemble.workspace import evaluate
    from ..compare import principal_compliances
    from ..errors import KinematicsError, SolverError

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
        chains = machine.chains(pts) if study.wrench is not None else ()
        ms = res.stiffness
        per = {}
        for j, pn in enumerate(e.postures):
            C = np.asarray(ms.C[j], float)
            dfl = None if res.deflection is None else np.asarray(res.deflection[j], float)
            per[pn] = PostureResult(pn, pts[j], np.asarray(ms.K[j], float), C, principal_compliances(C),
                                    int(ms.rank[j]), float(ms.cond[j]), bool(ms.singular[j]),
                                    np.asarray(ms.soft_direction[j], float), study.wrench, dfl,
                                    _chain_responses(res, chains, j) if study.wrench is not None else ())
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
    from ..compare import against_reference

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
    from ..compare import block_statistic, table_statistic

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
