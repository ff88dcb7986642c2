"""``results.json``: every number of a study, keyed by names a person can read.

Schema ``linkfea.results``, version :data:`SCHEMA_VERSION` (described in full in
``docs/results-schema.md``).  Matrices are 6×6 nested lists (rows: twist
``dx dy dz rx ry rz``, columns: wrench ``Fx Fy Fz Mx My Mz``), compliances in mm/N, 1/N,
rad/(N·mm), stiffnesses their inverse; points in mm (world frame); ``null`` stands for a
number that does not exist (a relative error of a structural zero, a posture outside the
workspace).  Top-level keys::

    schema, schema_version, study{name,title,source}, units,
    postures{NAME: [x,y,z]},
    links{LINK: {MODEL: {compliance, stiffness, principal_compliances{translational,rotational},
                         provenance}}},
    link_comparisons{LINK: {MODEL: {reference_model, headline_accuracy, headline_definition,
                         generalised_eigenvalues, worst_load_scaled, worst_principal_error,
                         worst_diagonal_error, relative_error, normalised_error,
                         principal_compliance_error{translational,rotational},
                         fea_uncertainty, fea_uncertainty_not_small}}},
    load{wrench, frame, units} | null,
    manipulators{MANIP: {type, links{ROLE: LINK}, link_models, [chains (type "chains")],
                         results{LINK_MODEL: {POSTURE: {point, stiffness, compliance,
                              principal_compliances{translational{values,directions},
                                                    rotational{values,directions}},
                              rank, condition_number, singular, soft_direction,
                              [deflection, chains{CHAIN: {wrench, spring_deflections{LABEL: {value, unit}},
                                                          passive_motions{LABEL: {value, unit}},
                                                          rank_q}}]   (with a [load] wrench)
                         }}}}},
    table1[{manipulator, type, link_model, posture, quantity, computed, paper, ratio, fea_uncertainty}],
    rotational_ratio[{puu, prpar, link_model, posture, ratio, paper}],
    workspace{MANIP: {LINK_MODEL: {diagonal|slice: {points, translational, rotational, valid,
                         coordinate | (axis, value, u, v, shape)}}}},
    fea_uncertainty{links, method, values{MANIP: {POSTURE: {translational, rotational}}}} | {},
    provenance{...}
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..conventions import principal_compliances

logger = logging.getLogger(__name__)

#: Name and version of the results schema (bump the version on any change of meaning).
SCHEMA = "linkfea.results"
SCHEMA_VERSION = 2
#: A comparison is flagged when the FEA's own estimated uncertainty (headline) exceeds this fraction
#: of the model's headline error: the model error is then not resolved by the reference.
FEA_UNCERTAINTY_FLAG = 0.2
#: Definition of the headline accuracy, repeated in every results.json.
HEADLINE_DEFINITION = (
    "max over load directions w of |w'(C_model - C_fea)w| / (w'C_fea w) = max_i |lambda_i - 1|, "
    "lambda_i the generalised eigenvalues of (C_model, C_fea); unit- and frame-invariant; bounds the "
    "relative error of every diagonal entry and every principal compliance"
)
UNITS = {
    "compliance": "rows dx,dy,dz [mm], rx,ry,rz [rad]; columns Fx,Fy,Fz [N], Mx,My,Mz [N*mm]",
    "translational_compliance": "mm/N",
    "rotational_compliance": "rad/(N*mm)",
    "point": "mm, world frame",
    "stiffness": "inverse of the compliance: N/mm, N, N*mm/rad",
    "twist": "dx, dy, dz [mm], rx, ry, rz [rad]",
    "wrench": "Fx, Fy, Fz [N], Mx, My, Mz [N*mm], world frame, about the platform point",
}

#: Name and version of the ``linkfea assemble --json`` document (the ``manipulators`` records of
#: ``results.json`` with the study, units, postures and load).
ASSEMBLY_SCHEMA = "linkfea.assembly"
#: Its version (unchanged by version 2 of ``linkfea.results``, which added the FEA error estimates).
ASSEMBLY_SCHEMA_VERSION = 1


def plain(x: Any) -> Any:
    """Convert numpy arrays/scalars, mappings and sequences to JSON values (NaN/inf -> None)."""
    if isinstance(x, np.ndarray):
        return plain(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, dict) or hasattr(x, "items"):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, Path):
        return str(x)
    return x


def _principal(p, with_directions: bool) -> dict:
    """Values ascending; an unbounded value (a singular posture: +inf along an unresisted direction) is
    ``null`` with ``unbounded`` true at its index."""
    if not with_directions:
        return {"translational": p.translational, "rotational": p.rotational}
    return {
        "translational": {"values": p.translational, "directions": p.translational_directions.T,
                          "unbounded": np.isposinf(p.translational)},
        "rotational": {"values": p.rotational, "directions": p.rotational_directions.T,
                       "unbounded": np.isposinf(p.rotational)},
    }


def fea_uncertainty(result, link: str) -> float | None:
    """The estimated FEA uncertainty (headline) of ``link``'s fea model, ``None`` without an estimate."""
    r = result.links.get(link, {}).get("fea")
    rec = None if r is None else r.provenance.get("fea_error")
    return None if not rec else rec.get("headline")


def uncertainty_not_small(fea_unc: float | None, model_error: float) -> bool | None:
    """``True`` when the FEA's uncertainty exceeds :data:`FEA_UNCERTAINTY_FLAG` of the model error."""
    if fea_unc is None:
        return None
    return bool(fea_unc > FEA_UNCERTAINTY_FLAG * abs(model_error))


def _comparison(c, fea_unc: float | None = None) -> dict:
    return {
        "fea_uncertainty": fea_unc,
        "fea_uncertainty_not_small": uncertainty_not_small(fea_unc, c.headline),
        "reference_model": c.reference_model,
        "headline_accuracy": c.headline,
        "headline_definition": HEADLINE_DEFINITION,
        "generalised_eigenvalues": c.generalised,
        "worst_load_scaled": c.worst_load,
        "worst_principal_error": c.worst_principal,
        "worst_diagonal_error": c.worst_diagonal,
        "relative_error": c.relative,
        "normalised_error": c.normalised,
        "principal_compliance_error": dict(c.principal_error),
        "notes": list(c.notes),
    }


def _labelled(d) -> dict:
    return {lab: {"value": v, "unit": u} for lab, (v, u) in d.items()}


def posture_record(pr) -> dict:
    """The record of one :class:`linkfea.pipeline.PostureResult` (a manipulator, link model and posture)."""
    rec = {
        "point": pr.point,
        "stiffness": pr.K,
        "compliance": pr.C,
        "principal_compliances": _principal(pr.principal, True),
        "rank": pr.rank,
        "condition_number": pr.condition,
        "singular": pr.singular,
        "unbounded": bool(np.isposinf(pr.principal.translational).any() or np.isposinf(pr.principal.rotational).any()),
        "soft_direction": pr.soft_direction,
    }
    if pr.deflection is not None:
        rec["deflection"] = pr.deflection
        rec["chains"] = {
            c.name: {"wrench": c.wrench, "spring_deflections": _labelled(c.spring_deflections),
                     "passive_motions": _labelled(c.passive_motions), "rank_q": c.rank_q}
            for c in pr.chains
        }
    return rec


def manipulator_records(study, assembly) -> dict:
    """``manipulators{MANIP: {type, links, link_models, [chains], results{LINK_MODEL: {POSTURE: record}}}}``."""
    manips = {}
    for name, entry in study.manipulators.items():
        res = assembly.get(name, {})
        manips[name] = {
            "type": entry.type,
            "links": dict(entry.links),
            "link_models": list(entry.link_models),
            "results": {lm: {pn: posture_record(pr) for pn, pr in per_p.items()} for lm, per_p in res.items()},
        }
        if entry.type == "chains":
            manips[name]["chains"] = [c["name"] for c in entry.chains.chains]
    return manips


def load_record(study) -> dict | None:
    """``load``: the study's ``[load] wrench`` or ``None``."""
    if study.wrench is None:
        return None
    return {"wrench": study.wrench, "frame": "world, about the platform point", "units": UNITS["wrench"]}


def assembly_document(study, assembly) -> dict:
    """The ``linkfea assemble --json`` document: the assembly records of ``results.json``."""
    return plain({
        "schema": ASSEMBLY_SCHEMA,
        "schema_version": ASSEMBLY_SCHEMA_VERSION,
        "study": {"name": study.name, "title": study.title, "source": str(study.source)},
        "units": UNITS,
        "postures": dict(study.postures),
        "load": load_record(study),
        "manipulators": manipulator_records(study, assembly),
    })


def _map(wm) -> dict:
    d = {"points": wm.points, "translational": wm.translational, "rotational": wm.rotational, "valid": wm.valid,
         "unbounded": wm.unbounded, "masked": wm.masked,
         "rank": None if wm.rank is None else np.asarray(wm.rank)}
    if wm.kind == "diagonal":
        d["coordinate"] = wm.coordinate
    else:
        d.update(axis=wm.axis, value=wm.value, u=wm.u, v=wm.v, shape=list(wm.shape))
    return d


def to_dict(result) -> dict:
    """The ``results.json`` document of a :class:`linkfea.pipeline.StudyResult`."""
    st = result.study
    links = {
        ln: {
            m: {
                "compliance": r.compliance,
                "stiffness": r.stiffness,
                "principal_compliances": _principal(principal_compliances(r.compliance), False),
                "provenance": dict(r.provenance),
            }
            for m, r in per.items()
        }
        for ln, per in result.links.items()
    }
    comps = {ln: {m: _comparison(c, fea_uncertainty(result, ln)) for m, c in per.items()}
             for ln, per in result.comparisons.items()}
    unc = dict(getattr(result, "fea_uncertainty", {}) or {})
    manips = manipulator_records(st, result.assembly)
    table1 = [
        {
            "manipulator": r.manipulator,
            "type": st.manipulators[r.manipulator].type if r.manipulator in st.manipulators else None,
            "link_model": r.link_model,
            "posture": r.posture,
            "quantity": r.quantity,
            "computed": r.computed,
            "paper": r.paper,
            "ratio": r.ratio,
            "fea_uncertainty": (unc.get("values", {}).get(r.manipulator, {}).get(r.posture, {}).get(r.quantity)
                                if r.link_model == "fea" else None),
            "statistic": r.statistic,
            "other_statistic_value": r.other,
        }
        for r in result.reference_rows
    ]
    ratios = [
        {"puu": r.puu, "prpar": r.prpar, "link_model": r.link_model, "posture": r.posture, "ratio": r.ratio,
         "paper": r.paper}
        for r in result.ratios
    ]
    ws = {mn: {lm: {k: _map(wm) for k, wm in maps.items()} for lm, maps in per.items()}
          for mn, per in result.workspace.items()}
    doc = {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "study": {"name": st.name, "title": st.title, "source": str(st.source)},
        "units": UNITS,
        "postures": dict(st.postures),
        "links": links,
        "link_comparisons": comps,
        "load": load_record(st),
        "manipulators": manips,
        "table1": table1,
        "rotational_ratio": ratios,
        "workspace": ws,
        "fea_uncertainty": unc,
        "provenance": dict(result.provenance),
    }
    return plain(doc)


def write(result, path: Path) -> Path:
    """Write ``results.json`` (strict JSON: no NaN) to ``path``."""
    path = Path(path)
    path.write_text(dumps(to_dict(result)), encoding="utf-8")
    return path


def dumps(document: dict) -> str:
    """A JSON document as the text linkfea writes (strict JSON, one-space indent, final newline)."""
    return json.dumps(document, indent=1, allow_nan=False) + "\n"
