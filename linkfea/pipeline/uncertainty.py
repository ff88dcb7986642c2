"""Propagation of the links' FEA error estimates to the manipulators (the report's Table I).

Method (a bound by re-assembly, not a first-order formula): every FEA link that carries an
estimate (``[fea] tolerance`` or ``[fea] estimate = true``, :mod:`linkfea.convergence`) is moved
by its signed estimated error, ``C + E`` (``E_ij`` = the estimated error of ``C_ij`` in the
direction of convergence, structural zeros unchanged); the manipulators assembled with the
``fea`` links are assembled again with these matrices, and the relative change of the statistic
Table I lists (:func:`linkfea.compare.table_statistic`: the diagonal entry of each 3×3 block of
``C_m``, or its largest eigenvalue) is the propagated FEA uncertainty.  Compliances of the links of
a serial chain add, so the change is of the order of the links' estimated errors weighted by
their share of the machine's compliance; links without an estimate contribute nothing (the
record says which links were included).
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any, Mapping

import numpy as np

from ..compare import block_statistic, table_statistic
from .machines import assemble_study

logger = logging.getLogger(__name__)

QUANTITIES = ("translational", "rotational")


def table1_uncertainty(study, links: Mapping[str, Mapping[str, Any]], assembly) -> dict[str, Any]:
    """``{"links": [names], "method": str, "values": {MANIP: {POSTURE: {quantity: relative}}}}``, or ``{}``
    when no FEA link carries an estimate or no manipulator uses the ``fea`` links."""

    has = sorted(ln for ln, per in links.items() if "fea" in per and per["fea"].provenance.get("fea_error"))
    manips = {n: e for n, e in study.manipulators.items() if "fea" in e.link_models and n in assembly}
    if not has or not manips:
        return {}
    shifted = {}
    for ln, per in links.items():
        shifted[ln] = dict(per)
        if ln in has:
            r = per["fea"]
            E = np.asarray(r.provenance["fea_error"]["signed_error"], float)
            shifted[ln]["fea"] = dataclasses.replace(r, compliance=np.asarray(r.compliance, float) + E)
    sub = dataclasses.replace(study, manipulators={n: dataclasses.replace(e, link_models=("fea",))
                                                   for n, e in manips.items()})
    moved, _ = assemble_study(sub, shifted, maps=False)
    stat = table_statistic(study.reference or {})
    values: dict = {}
    for mn, per in moved.items():
        for pn, pr in per["fea"].items():
            base = assembly[mn]["fea"][pn]
            for q in QUANTITIES:
                a = block_statistic(base.C, q, stat)
                b = block_statistic(pr.C, q, stat)
                values.setdefault(mn, {}).setdefault(pn, {})[q] = abs(b - a) / abs(a)
    return {"links": has, "values": values,
            "method": "re-assembly with every estimated FEA link moved by its signed estimated error "
                      f"(C + E); relative change of the {stat} statistic of C_m's 3x3 blocks (as Table I)"}
