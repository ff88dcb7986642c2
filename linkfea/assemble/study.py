"""The assembly stage of a study: manipulators from ``[manipulators.*]``, postures, workspace maps.

Input: the study dict (the parsed study TOML, schema in the pipeline's docs) and the
already-resolved link compliances ``{link name: {link model: (6, 6)}}`` (link frames per
:mod:`linkfea.conventions`; a link given only as ``explicit`` serves every link model).
It does not depend on the FEA stage.  Output: JSON-ready dicts (lists, floats, ``None``
for infinities), keyed ``results[manipulator][link_model][posture]``.

Per posture (:func:`posture_record`)::

    point              [x, y, z] mm (world)
    K, C               6×6 (N/mm, N, N·mm/rad / mm/N, 1/N, rad/(N·mm)); C is the pseudo-inverse
                       at a singular posture
    rank, condition    rank of K_m and its length-scaled condition number (None = infinite)
    singular           bool; soft_direction: unit twist of the smallest scaled eigenvalue
    principal          {translational: [3] mm/N, translational_directions: 3×3 (columns),
                        rotational: [3] rad/(N·mm), rotational_directions: 3×3}, largest first
    max_translational, max_rotational    the largest principal compliances (Table I's figures)
    actuated, passive  rigid inverse kinematics per chain (mm or rad; rad)
    wrench, deflection the applied wrench [6] (N, N·mm) and the platform twist [6] (mm, rad),
                       when a wrench is given
    chains             per chain: name, wrench carried [6], spring_deflections {label: value},
                       passive_motions {label: value}, rank_q
    warnings           the SingularityWarning messages raised at this posture

Maps (:func:`workspace_records`): ``maps[manipulator][link_model][kind]`` with the arrays of
:meth:`linkfea.assemble.workspace.WorkspaceMap.as_dict`.

A wrench for the deflections may be given per manipulator (``[manipulators.NAME] wrench =
[Fx, Fy, Fz, Mx, My, Mz]``) or study-wide (``[load] wrench = [...]``).
"""

from __future__ import annotations

import logging
import warnings
from typing import Any, Mapping

import numpy as np

from ..errors import InputError, KinematicsError, SingularityWarning
from .manipulators import MANIPULATORS, build
from .workspace import PostureResults, diagonal_map, evaluate, slice_map

logger = logging.getLogger(__name__)

#: Keys of a ``[manipulators.NAME]`` table.
MANIPULATOR_KEYS = ("type", "foot", "leg", "actuator_stiffness", "parallelogram", "geometry", "link_models",
                    "postures", "wrench")


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None


def _lst(a):
    a = np.asarray(a, dtype=float)
    if a.ndim == 0:
        return _num(a)
    return [_lst(v) for v in a]


def build_manipulator(name: str, table: Mapping[str, Any], compliances: Mapping[str, Any], *,
                      source: str | None = None):
    """The machine of ``[manipulators.NAME]`` with the link compliances ``{"foot": C, "leg": C}``.

    Errors name ``manipulators.NAME.<key>`` (geometry keys: ``manipulators.NAME.geometry.KEY``).
    """
    fld = f"manipulators.{name}"
    if not isinstance(table, Mapping):
        raise InputError(f"must be a table, got {type(table).__name__}", source=source, field=fld)
    for k in table:
        if k not in MANIPULATOR_KEYS:
            raise InputError(f"unknown key {k!r}: must be one of {sorted(MANIPULATOR_KEYS)}", source=source,
                             field=f"{fld}.{k}")
    if "type" not in table:
        raise InputError(f"missing 'type': one of {sorted(MANIPULATORS)}",
                         source=source, field=f"{fld}.type")
    for role in ("foot", "leg"):
        if role not in compliances:
            raise InputError(f"no compliance given for the {role} link", source=source, field=f"{fld}.{role}")
    return build(table["type"], foot_compliance=compliances["foot"], leg_compliance=compliances["leg"],
                 actuator_stiffness=table.get("actuator_stiffness"), parallelogram=table.get("parallelogram"),
                 geometry=table.get("geometry"), source=source, field=fld)


def parse_postures(postures: Mapping[str, Any], *, source: str | None = None) -> dict[str, np.ndarray]:
    """``[postures]``: name -> [x, y, z] mm (world)."""
    if not isinstance(postures, Mapping) or not postures:
        raise InputError("must be a table of named points [x, y, z] (mm)", source=source, field="postures")
    out = {}
    for k, v in postures.items():
        try:
            p = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            p = np.zeros(0)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InputError(f"{v!r}: must be 3 finite numbers [x, y, z] (mm)", source=source, field=f"postures.{k}")
        out[str(k)] = p
    return out


def parse_wrench(w, *, source: str | None = None, field: str = "load.wrench"):
    if w is None:
        return None
    try:
        a = np.asarray(w, dtype=float)
    except (TypeError, ValueError):
        a = np.zeros(0)
    if a.shape != (6,) or not np.all(np.isfinite(a)):
        raise InputError(f"{w!r}: must be 6 finite numbers [Fx, Fy, Fz, Mx, My, Mz] (N, N·mm)", source=source,
                         field=field)
    return a


def posture_record(res: PostureResults, j: int, *, warnings_: list[str] = ()) -> dict:
    """JSON-ready record of posture ``j`` of a :class:`~linkfea.assemble.workspace.PostureResults`."""
    st, pc = res.stiffness, res.principal
    rec = {
        "point": _lst(res.points[j]),
        "K": _lst(st.K[j]), "C": _lst(st.C[j]),
        "rank": int(st.rank[j]), "condition": _num(st.cond[j]), "singular": bool(st.singular[j]),
        "soft_direction": _lst(st.soft_direction[j]),
        "principal": {"translational": _lst(pc.translational[j]),
                      "translational_directions": _lst(pc.translational_directions[j]),
                      "rotational": _lst(pc.rotational[j]),
                      "rotational_directions": _lst(pc.rotational_directions[j])},
        "max_translational": _num(pc.translational[j, 0]), "max_rotational": _num(pc.rotational[j, 0]),
        "actuated": _lst(res.actuated[j]), "passive": _lst(res.passive[j]),
        "wrench": None if res.wrench is None else _lst(res.wrench),
        "deflection": None if res.deflection is None else _lst(res.deflection[j]),
        "chains": [{"name": c.name, "wrench": _lst(c.wrench[j]),
                    "spring_deflections": dict(zip(c.theta_labels, _lst(c.dtheta[j]))),
                    "passive_motions": dict(zip(c.q_labels, _lst(c.dq[j]))),
                    "rank_q": int(c.rank_q[j])} for c in res.chains],
        "warnings": list(warnings_),
    }
    return rec


def evaluate_postures(machine, postures: Mapping[str, np.ndarray], *, wrench=None, name: str = "",
                      source: str | None = None) -> dict[str, dict]:
    """All named postures of one machine (one batched evaluation): ``{posture: record}``.

    Raises
    ------
    KinematicsError
        Naming the study file, the manipulator, the posture (by name) and the chain.
    """
    names = list(postures)
    pts = np.array([postures[n] for n in names], dtype=float)
    try:
        machine.inverse_kinematics(pts)
    except KinematicsError as e:
        bad = ~machine.reachable(pts)
        which = ", ".join(f"{n} = {postures[n].tolist()}" for n, b in zip(names, bad) if b)
        head = f"{source}: " if source else ""
        raise KinematicsError(f"{head}manipulators.{name}: posture {which} is outside the workspace ({e})") from None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SingularityWarning)
        res = evaluate(machine, pts, wrench=wrench)
    msgs = [str(w.message) for w in caught if issubclass(w.category, SingularityWarning)]
    for w in caught:                  # re-issue so that the caller (CLI) still sees them
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    out = {}
    for j, n in enumerate(names):
        mine = msgs if (res.stiffness.singular[j] or res.stiffness.cond[j] > 1e6) else []
        out[n] = posture_record(res, j, warnings_=mine)
    return out


def workspace_records(machine, workspace: Mapping[str, Any] | None, *, source: str | None = None) -> dict:
    """The ``[workspace]`` maps of one machine, JSON-ready (``{"diagonal": ..., "slice": ...}``)."""
    out = {}
    if not workspace:
        return out
    for k in workspace:
        if k not in ("diagonal", "slice"):
            raise InputError(f"unknown map {k!r}: must be one of ['diagonal', 'slice']", source=source,
                             field=f"workspace.{k}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SingularityWarning)     # a map may graze singular postures
        if "diagonal" in workspace:
            d = workspace["diagonal"]
            try:
                wm = diagonal_map(machine, d["start"], d["stop"], d["points"])
            except KeyError as e:
                raise InputError(f"missing {e.args[0]!r} (need start, stop, points)", source=source,
                                 field="workspace.diagonal") from None
            out["diagonal"] = wm.as_dict()
        if "slice" in workspace:
            d = workspace["slice"]
            try:
                wm = slice_map(machine, d["axis"], d["value"], d["range"], d["points"])
            except KeyError as e:
                raise InputError(f"missing {e.args[0]!r} (need axis, value, range, points)", source=source,
                                 field="workspace.slice") from None
            out["slice"] = wm.as_dict()
    return out


def _link_models(name, table, link_compliances, source):
    per = {}
    for role in ("foot", "leg"):
        ln = table.get(role)
        if ln is None:
            raise InputError(f"missing {role!r}: the name of a link of [links]", source=source,
                             field=f"manipulators.{name}.{role}")
        if ln not in link_compliances:
            raise InputError(f"{ln!r}: unknown link; valid: {sorted(link_compliances)}", source=source,
                             field=f"manipulators.{name}.{role}")
        per[role] = link_compliances[ln]
    models = [m for m in per["foot"] if m in per["leg"] or list(per["leg"]) == ["explicit"]]
    if list(per["foot"]) == ["explicit"]:
        models = list(per["leg"])
    wanted = table.get("link_models")
    if wanted is not None:
        for m in wanted:
            if m not in models:
                raise InputError(f"{m!r}: not available for both links; valid: {sorted(models)}", source=source,
                                 field=f"manipulators.{name}.link_models")
        models = list(wanted)
    return per, models


def run_study(study: Mapping[str, Any], link_compliances: Mapping[str, Mapping[str, Any]], *,
              source: str | None = None, maps: bool = True) -> dict:
    """Every manipulator of ``study`` with each link model, at every posture and over the maps.

    Returns
    -------
    dict
        ``{"results": {manipulator: {link_model: {posture: record}}},
        "maps": {manipulator: {link_model: {kind: map}}}}`` — JSON-ready.
    """
    mans = study.get("manipulators")
    if not isinstance(mans, Mapping) or not mans:
        raise InputError("no [manipulators.*] table", source=source, field="manipulators")
    postures = parse_postures(study.get("postures"), source=source)
    load = study.get("load", {})
    study_wrench = parse_wrench(load.get("wrench") if isinstance(load, Mapping) else None, source=source)
    results: dict = {}
    mp: dict = {}
    for name, table in mans.items():
        per, models = _link_models(name, table, link_compliances, source)
        wrench = parse_wrench(table.get("wrench"), source=source, field=f"manipulators.{name}.wrench")
        wrench = study_wrench if wrench is None else wrench
        sel = table.get("postures")
        pose = postures if sel is None else {p: postures[p] for p in sel}
        for lm in models:
            comp = {role: (per[role][lm] if lm in per[role] else per[role]["explicit"]) for role in per}
            machine = build_manipulator(name, table, comp, source=source)
            logger.info("assemble %s with %s links at %d postures", name, lm, len(pose))
            results.setdefault(name, {})[lm] = evaluate_postures(machine, pose, wrench=wrench, name=name,
                                                                 source=source)
            if maps:
                mp.setdefault(name, {})[lm] = workspace_records(machine, study.get("workspace"), source=source)
    return {"results": results, "maps": mp}
