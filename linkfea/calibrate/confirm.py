"""FEA confirmation of a fitted parameter set: the fitted links characterised by FEA (cached).

Each link whose geometry the fit changed (or every link, with ``all_links``) is written as a
:class:`linkfea.spec.LinkSpec` with the fitted parameters and material and characterised by
:func:`linkfea.characterise.characterise` (the compliance cache keys on the parameters, so a
repeated confirmation is a cache hit).  The targets are then predicted with those FEA
compliances in place of the closed forms (:class:`~.model.Model` ``link_override``).
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any, Mapping

import numpy as np

from ..characterise import characterise
from ..materials import Material
from ..shapes import check_params, family
from ..spec import load_link, with_overrides
from .model import Model

logger = logging.getLogger(__name__)


def fitted_spec(model: Model, doc: Mapping[str, Any], link: str, *, size=None, order=None):
    """The :class:`~linkfea.spec.LinkSpec` of ``link`` with the document's parameters and material."""

    e = model.cal.study.links[link]
    spec = load_link(e.geometry)
    t = doc["links"][link]
    params = check_params(family(spec.family), dict(t["link"]), source=str(model.cal.source))
    mat = t["material"]
    material = spec.material
    if float(mat["E"]) != material.E or float(mat["nu"]) != material.nu:
        material = Material(float(mat["E"]), float(mat["nu"]), None)
    spec = dataclasses.replace(spec, params=params, material=material)
    fea = dict(model.cal.study.fea)
    return with_overrides(spec, size=size if size is not None else fea.get("size"),
                          order=order if order is not None else fea.get("order"),
                          reference=fea.get("reference"), source=str(model.cal.source))


def fea_links(model: Model, values, *, size=None, order=None, cache=None, progress=None) -> dict[str, np.ndarray]:
    """FEA compliances (link frame) of the model's geometry links at the parameter values."""

    doc = model.document(values)
    out = {}
    links = [ln for ln in model.links if model.cal.study.links[ln].geometry is not None]
    for i, ln in enumerate(links):
        if progress is not None:
            progress(f"fea {ln}", i / max(len(links), 1))
        spec = fitted_spec(model, doc, ln, size=size, order=order)
        res = characterise(spec, cache=cache)
        out[ln] = np.asarray(res.compliance, float)
        logger.info("fea %s: %s (%s)", ln, res.key[:12], "cached" if res.cached else "computed")
    return out
