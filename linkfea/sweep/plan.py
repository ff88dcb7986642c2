"""Design points → distinct FEA tasks (keyed by the cache key) → design (assembly) tasks.

Every design point's document is validated on the client by the loaders a hand-written file goes
through (:func:`linkfea.spec.spec_from_dict`, :func:`linkfea.pipeline.studyfile.study_from_dict`);
an invalid point refuses the whole sweep before anything runs.  Two points whose link has the same
cache key share one FEA task (a sweep over ``actuator_stiffness`` alone runs each link's FEA once).
Tasks carry plain dicts only (a :class:`~linkfea.spec.LinkSpec` holds a ``mappingproxy``, which
does not pickle): a worker re-validates the same document, which gives the same spec.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

from ..cache import PRESENTATION, cache_key, key_of, source_fingerprint
from ..dotted import assign
from ..errors import InputError
from ..pipeline.studyfile import study_from_dict
from ..spec import spec_from_dict, with_overrides
from .sweepfile import LINK_SECTIONS, Sweep

#: Version of a stored design row (bump when the row's meaning changes).
ROW_SCHEMA = 1
_FEA_OPTS = ("size", "order", "reference", "stiffness_ratio", "max_dofs")


@dataclass(frozen=True)
class FeaTask:
    """One distinct link characterisation: the link file's document, its source, the FEA options."""

    key: str
    name: str                      # the link's name in the study ("link" for a link sweep)
    document: Mapping[str, Any]
    source: str
    options: Mapping[str, Any]     # characterise() overrides: size, order, reference, ...
    force: bool = False
    density: float | None = None   # t/mm³
    first_design: int = 0          # the first design point using it (FEA counts are attributed to it)


@dataclass(frozen=True)
class Design:
    """One validated design point."""

    index: int
    values: Mapping[str, Any]      # {dotted path: value}
    document: Mapping[str, Any]    # the base document with the values applied
    fea: Mapping[str, str]         # link name -> FeaTask key
    key: str                       # content address of the row (resume)
    material: Mapping[str, Any] = field(default_factory=dict, compare=False)  # what ``key`` hashes

    def label(self) -> str:
        return ", ".join(f"{k} = {v!r}" for k, v in self.values.items())


@dataclass(frozen=True)
class Plan:
    sweep: Sweep
    designs: tuple[Design, ...]
    tasks: Mapping[str, FeaTask] = field(default_factory=dict)


def split_study(doc: Mapping[str, Any]) -> tuple[dict, dict[str, dict]]:
    """``(study raw, {link: link-file document})`` of a study document with inlined link files."""

    raw = copy.deepcopy(dict(doc))
    links = {}
    for name, t in raw.get("links", {}).items():
        if isinstance(t, dict) and "geometry" in t:
            links[name] = {k: t.pop(k) for k in LINK_SECTIONS if k in t}
    return raw, links


def build_study(doc: Mapping[str, Any], base: str | Path):
    """The :class:`~linkfea.pipeline.Study` of a design document, its links' specs substituted."""


    raw, link_docs = split_study(doc)
    study = study_from_dict(raw, base)
    links = {}
    for name, entry in study.links.items():
        if name in link_docs:
            spec = spec_from_dict(link_docs[name], source=str(entry.geometry))
            entry = dataclasses.replace(entry, spec=spec)
        links[name] = entry
    return dataclasses.replace(study, links=MappingProxyType(links)), link_docs


def link_spec(doc: Mapping[str, Any], source: str):

    return spec_from_dict(doc, source=source)


def design_key(sweep: Sweep, doc: Mapping[str, Any], fea: Mapping[str, str], densities: Mapping[str, Any]) -> str:
    return key_of(design_material(sweep, doc, fea, densities))


def design_material(sweep: Sweep, doc: Mapping[str, Any], fea: Mapping[str, str],
                    densities: Mapping[str, Any]) -> dict[str, Any]:
    """What a design row's key hashes (recorded in its cache entry and checked on reading)."""
    return dict({"kind": "sweep-design", "schema": ROW_SCHEMA, "base": sweep.kind, "source": str(sweep.base),
                   "objective": sweep.objective, "document": doc, "fea": dict(sorted(fea.items())),
                   "densities": dict(sorted(densities.items())),
                   "code": source_fingerprint(exclude=PRESENTATION)})  # every module but presentation


def make_plan(sweep: Sweep) -> Plan:
    """Validate every design point and derive the distinct FEA tasks.

    Raises
    ------
    InputError
        ``<sweep file>: design N (path = value, ...): <the loader's one-line error>``.
    """

    tasks: dict[str, FeaTask] = {}
    designs = []
    for i, values in enumerate(sweep.points):
        label = ", ".join(f"{k} = {v!r}" for k, v in values.items())
        try:
            doc = assign(sweep.document, values, source=str(sweep.source))
            if sweep.kind == "link":
                per = {"link": (doc, str(sweep.base))}
                opts, force = {}, False
                specs = {"link": link_spec(doc, str(sweep.base))}
            else:
                study, link_docs = build_study(doc, sweep.base)
                fea = dict(study.fea)
                opts = {k: fea[k] for k in _FEA_OPTS if k in fea}
                force = bool(fea.get("force", False))
                specs, per = {}, {}
                for name, entry in study.links.items():
                    if entry.spec is not None and "fea" in entry.models:
                        specs[name] = entry.spec
                        per[name] = (link_docs[name], str(entry.geometry))
            keys, dens = {}, {}
            for name, spec in specs.items():
                eff = with_overrides(spec, source="study [fea]", **opts)
                k = cache_key(eff)
                keys[name] = k
                dens[name] = spec.material.density
                if k not in tasks:
                    tasks[k] = FeaTask(k, name, per[name][0], per[name][1], dict(opts), force,
                                       spec.material.density, i)
        except InputError as exc:
            raise InputError(f"design {i} ({label}): {' '.join(str(exc).split())}", source=str(sweep.source)) from None
        material = design_material(sweep, doc, keys, dens)
        designs.append(Design(i, dict(values), doc, keys, key_of(material), material))
    return Plan(sweep, tuple(designs), tasks)
