"""FEA confirmation of a fitted parameter set: the fitted links characterised by FEA (cached).

Each geometry link of the model is written as its link file's document with the fitted
parameters and material (:func:`fitted_document`) and characterised by the sweep engine's FEA task
(:func:`linkfea.sweep.tasks.fea_task`: :func:`linkfea.characterise.characterise` through the
compliance cache, native threads pinned to one), in this process or, given a Dask client
(:func:`linkfea.cluster.cluster_client`), one task per link on its workers — the same
function either way, so the compliances are the same.  The compliance cache keys on the
parameters, so a repeated confirmation is a cache hit.  The targets are then predicted with those
FEA compliances in place of the closed forms (:class:`~.model.Model` ``link_override``).
"""

from __future__ import annotations

import copy
import logging
from typing import Any, Mapping

import numpy as np

from ..cache import Cache, default_cache
from ..cluster import map_ordered
from ..errors import LinkfeaError
from ..spec import load_link, spec_from_dict
from ..sweep.tasks import fea_task
from ..tomlio import read_toml
from .model import Model

logger = logging.getLogger(__name__)


def fitted_document(model: Model, doc: Mapping[str, Any], link: str) -> dict[str, Any]:
    """The link file's document (``[link]``, ``[material]``, ``[mesh]``, ``[reference]``) with the
    fitted parameters of ``doc`` (and the fitted E, nu if they differ from the file's)."""

    e = model.cal.study.links[link]
    raw = copy.deepcopy(dict(read_toml(e.geometry)))
    spec = load_link(e.geometry)
    t = doc["links"][link]
    raw["link"] = {"family": spec.family, **{k: v for k, v in dict(t["link"]).items()}}
    mat = t["material"]
    if float(mat["E"]) != spec.material.E or float(mat["nu"]) != spec.material.nu:
        raw["material"] = {"E": float(mat["E"]), "nu": float(mat["nu"])}
    return raw


def fea_options(model: Model, *, size=None, order=None) -> dict[str, Any]:
    """``characterise`` overrides of a confirmation: the ``[confirm]`` size/order, else the study's ``[fea]``."""
    fea = dict(model.cal.study.fea)
    opts = {"size": size if size is not None else fea.get("size"),
            "order": order if order is not None else fea.get("order"), "reference": fea.get("reference")}
    return {k: v for k, v in opts.items() if v is not None}


def fea_links(model: Model, values, *, size=None, order=None, cache=None, progress=None,
              client=None) -> dict[str, np.ndarray]:
    """FEA compliances (link frame) of the model's geometry links at the parameter values.

    ``cache``: a :class:`~linkfea.cache.Cache`, a folder, ``None`` (the default cache) or ``False``
    (none).  ``client``: a Dask client; ``None`` runs the tasks here, one after the other.
    """

    doc = model.document(values)
    links = [ln for ln in model.links if model.cal.study.links[ln].geometry is not None]
    opts = fea_options(model, size=size, order=order)
    store = None if cache is False else (cache if isinstance(cache, Cache) else default_cache(cache))
    root = str(store.root) if store is not None else None
    args = []
    for ln in links:
        d = fitted_document(model, doc, ln)
        spec_from_dict(d, source=str(model.cal.study.links[ln].geometry))  # bad parameters: InputError here
        args.append((d, str(model.cal.study.links[ln].geometry), opts, False, root))
    res = map_ordered(client, fea_task, args, name="fea", progress=progress)
    out = {}
    for ln, r in zip(links, res):
        if not r.get("ok"):
            raise LinkfeaError(f"FEA confirmation of {ln}: {r.get('error')}")
        p = r["payload"]
        if store is not None and store.get(p["key"]) is None:  # a cluster without the shared folder
            store.store(p["key"], p)
        out[ln] = np.asarray(p["compliance"], float)
        logger.info("fea %s: %s (%s)", ln, str(p["key"])[:12], "computed" if r.get("computed") else "cached")
    return out
