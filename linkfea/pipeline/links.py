"""Link stage of a study: every link with every requested model as a 6×6 compliance, and the
comparison of each model with FEA."""

from __future__ import annotations

import logging
import time
import warnings
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, Mapping

import numpy as np

from .. import models
from ..cache import Cache, default_cache, key_of, source_fingerprint
from ..characterise import characterise, is_cached
from ..cluster import map_ordered, pinned
from ..compare import compare_link
from ..convergence import converge, fea_error_record
from ..errors import CacheError, SolverError, nonfinite
from ..materials import beam_moduli, region_beam_moduli
from ..models.section_cache import using_store
from ..shapes import family
from ..spec import load_link, with_overrides
from .results import LinkModelResult
from .studyfile import LinkEntry, Study

logger = logging.getLogger(__name__)


#: ``progress(stage, fraction)``: a stage name and the fraction done in [0, 1] (or ``None``).
Progress = Callable[[str, "float | None"], None]


def _tick(progress, stage, fraction=None):
    if progress is not None:
        progress(stage, fraction)


def _link_spec(entry: LinkEntry):
    return entry.spec if entry.spec is not None else load_link(entry.geometry)


def _fea(entry: LinkEntry, fea: Mapping[str, Any], cache, progress) -> LinkModelResult:
    opts = _fea_options(fea)
    t0 = time.perf_counter()
    sub = None if progress is None else (lambda stage, frac: progress(f"fea {entry.name}: {stage}", frac))
    fea_error = None
    base = _link_spec(entry)
    if fea.get("tolerance") is not None or fea.get("estimate"):
        spec = with_overrides(base, **{k: v for k, v in opts.items() if k != "force"})
        conv = converge(spec, tolerance=fea.get("tolerance"), cache=cache, progress=sub,
                        force=bool(opts.get("force", False)))
        res, fea_error = conv.result, fea_error_record(conv)
    else:
        res = characterise(base, cache=cache, progress=sub, **opts)
    prov = {
        "source": str(entry.geometry),
        "cache_key": res.key,
        "cached": bool(res.cached),
        "mesh": dict(res.mesh),
        "quality": dict(res.quality),
        "timings": dict(res.timings),
        "settings": {"size": res.spec.mesh.size, "order": res.spec.mesh.order,
                     "reference": res.spec.reference.model},
        "seconds": time.perf_counter() - t0,
    }
    if fea_error is not None:
        prov["fea_error"] = fea_error
        finest = conv.levels[-1]   # the nested level's nominal size (its spec carries the base mesh's)
        prov["settings"].update(size=finest.size, base_size=finest.base_size, refine=finest.refine)
    return LinkModelResult(entry.name, "fea", np.asarray(res.compliance, float), MappingProxyType(prov),
                           surface=res.surface)


#: Version of the cached beam-model payloads (bump when the beam models change meaning).
BEAM_CACHE_SCHEMA = 3
#: Libraries whose versions key the cached beam models.
BEAM_KEY_LIBRARIES = ("linkfea", "sectionproperties", "trimesh", "shapely", "gmsh", "numpy", "scipy")


def _beam_store(cache):
    """The store of beam-model results: ``<cache root>/models`` (not listed by ``linkfea cache list``)."""
    if cache is False:
        return None
    if isinstance(cache, Cache):
        root = cache.root
    elif cache is None:
        root = default_cache().root
    else:
        root = Path(cache)
    return Cache(root / "models", bundled=())


def _beam_key(spec, model: str, settings: Mapping[str, Any]) -> str:
    return key_of(_beam_material(spec, model, settings))


def _beam_material(spec, model: str, settings: Mapping[str, Any]) -> dict[str, Any]:
    """What a beam-model entry's key hashes (recorded in the entry and checked on reading)."""
    vers = {}
    for d in BEAM_KEY_LIBRARIES:
        try:
            vers[d] = version(d)
        except PackageNotFoundError:
            vers[d] = None
    vers["linkfea-source"] = source_fingerprint()  # an edited model never serves old numbers
    c = spec.canonical()
    return {"kind": "beam-model", "schema": BEAM_CACHE_SCHEMA, "model": model, "settings": dict(settings),
            "family": c.get("family"), "params": c.get("params"), "material": c.get("material"),
            "versions": vers}


#: The link models built from the link's own cut sections (:mod:`linkfea.models`).
BEAM_MODELS = ("beam", "beam_euler", "multibeam")


def _beam_settings(entry: LinkEntry, model: str) -> dict[str, Any]:
    if model == "multibeam":
        return {"segments": entry.multibeam_segments, "theory": "timoshenko", "placement": "features",
                "cuts": 3, "openings": True}
    return {"theory": "euler" if model == "beam_euler" else "timoshenko", "section_at": "mid-length"}


def _beam(entry: LinkEntry, model: str, cache=None, shared: dict | None = None) -> LinkModelResult:
    """One beam model of a link, through the beam-model store.

    ``shared`` (one dict per :func:`resolve_links` call) lets the beam models of one link come from
    one build: when this model must be computed and the link asks for the multi-beam and a single
    beam, every one of them that is not in the store is computed now by
    :func:`linkfea.models.beam_models` (one build and cut of the solid, e.g. one read of a STEP part),
    and the others' payloads wait in ``shared`` for their own call (their provenance ``seconds`` is then
    ~0, the first one's holds the whole build).
    """
    spec = _link_spec(entry)
    t0 = time.perf_counter()
    laws = spec.region_laws()
    E, G, nu, note = beam_moduli(laws)
    per_region = region_beam_moduli(laws)
    regions = {k: models.PartModuli(*v) for k, v in per_region.items()} if len(set(per_region.values())) > 1 \
        else None
    settings = _beam_settings(entry, model)
    store = _beam_store(cache)
    material = _beam_material(spec, model, settings)
    key = key_of(material)

    def payload(m: str, bm) -> dict[str, Any]:
        C = np.asarray(bm.matrix, float)
        if not np.all(np.isfinite(C)):  # never stored (linkfea.bounds keeps it from happening)
            raise SolverError(f"{entry.geometry}: the {m} model gave a non-finite compliance; not cached")
        st = _beam_settings(entry, m)
        return {"compliance": C.tolist(), "stations": list(bm.stations),
                "spec": spec.to_dict(), "model": m, "settings": st, "key_material": _beam_material(spec, m, st)}

    def together() -> list[str]:
        """This link's beam models to compute with this one (those not in the store), or []."""
        mine = [m for m in entry.models if m in BEAM_MODELS]
        if "multibeam" not in mine or len(mine) < 2:
            return []
        return [m for m in mine if m == model or store is None
                or store.get(key_of(_beam_material(spec, m, _beam_settings(entry, m)))) is None]

    def compute() -> dict[str, Any]:
        if shared is not None and (entry.name, model) in shared:
            return shared.pop((entry.name, model))
        fam = family(spec.family)
        # section constants by shape in <root>/sections (models.section_cache), beside the model store
        with using_store(None if store is None else store.root.parent):
            group = together() if shared is not None else []
            if len(group) > 1:
                ms = _beam_settings(entry, "multibeam")
                singles, multi = models.beam_models(
                    fam, dict(spec.params), E, nu, G=G, regions=regions, n=ms["segments"], theory=ms["theory"],
                    placement=ms["placement"], cuts=ms["cuts"], openings=ms["openings"],
                    single=[_beam_settings(entry, m)["theory"] for m in group if m != "multibeam"])
                built = {m: multi if m == "multibeam" else singles[_beam_settings(entry, m)["theory"]]
                         for m in group}
                out = {m: payload(m, bm) for m, bm in built.items()}
                shared.update({(entry.name, m): p for m, p in out.items() if m != model})
                return out[model]
            if model == "multibeam":
                bm = models.multibeam(fam, dict(spec.params), E, nu, G=G, n=settings["segments"],
                                      theory=settings["theory"], placement=settings["placement"],
                                      cuts=settings["cuts"], openings=settings["openings"], regions=regions)
            else:
                bm = models.single_beam(fam, dict(spec.params), E, nu, theory=settings["theory"], G=G,
                                        regions=regions)
            return payload(model, bm)

    payload_, cached = store.get_or_compute(key, compute) if store is not None else (compute(), False)
    if nonfinite(payload_.get("compliance")) is not None or np.shape(payload_.get("compliance")) != (6, 6):
        raise CacheError(f"{entry.geometry}: beam-model entry {key[:12]} holds no finite 6x6 compliance: corrupt")
    prov = {"source": str(entry.geometry), "settings": dict(settings, stations=payload_["stations"]), "E": E,
            "nu": nu, "G": G, **({"regions": {k: {"E": v[0], "G": v[1], "nu": v[2]} for k, v in per_region.items()}}
                                if regions else {}), **({"material_note": note} if note else {}), "cache_key": key, "cached": cached, "seconds": time.perf_counter() - t0}
    return LinkModelResult(entry.name, model, np.asarray(payload_["compliance"], float), MappingProxyType(prov))


def _fea_options(fea: Mapping[str, Any]) -> dict[str, Any]:
    return {k: fea[k] for k in ("size", "order", "reference", "stiffness_ratio", "max_dofs", "force") if k in fea}


def _fea_settings(study: Study, fea_overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    """The study's ``[fea]`` with the overrides that are set."""
    return {**study.fea, **{k: v for k, v in (fea_overrides or {}).items() if v is not None}}


def fea_to_compute(study: Study, *, fea_overrides: Mapping[str, Any] | None = None, cache=None) -> int:
    """How many of the study's FEA links the cache does not hold yet (nothing is meshed; a link whose
    mesh follows an error tolerance or estimate counts as one to compute)."""
    fea = _fea_settings(study, fea_overrides)
    if fea.get("tolerance") is not None or fea.get("estimate"):
        return sum("fea" in e.models for e in study.links.values())
    opts = {k: v for k, v in _fea_options(fea).items() if k != "force"}
    return sum(not is_cached(_link_spec(e), cache=cache, **opts) for e in study.links.values() if "fea" in e.models)


def _resolve_link(entry: LinkEntry, fea: Mapping[str, Any], cache, source: str, progress=None,
                  shared: dict | None = None, done: int = 0, total: int = 1) -> dict[str, LinkModelResult]:
    """Every requested model of one link (see :func:`resolve_links`); ``source``: the study file (of an
    ``explicit`` model); ``done`` of ``total`` models resolved before this link (progress)."""
    shared = {} if shared is None else shared   # beam models computed together with another of the link
    out: dict[str, LinkModelResult] = {}
    for k, m in enumerate(entry.models):
        _tick(progress, f"link {entry.name}: {m}", (done + k) / max(total, 1))
        if m == "explicit":
            r = LinkModelResult(entry.name, m, entry.explicit, MappingProxyType({"source": source}))
        elif m == "fea":
            r = _fea(entry, fea, cache, progress)
        else:
            r = _beam(entry, m, cache, shared)
        logger.info("link %s, model %s: C resolved (%.2f s)", entry.name, m, r.provenance.get("seconds", 0.0))
        out[m] = r
    return out


def link_task(entry: LinkEntry, fea: Mapping[str, Any], cache, source: str) -> tuple[dict[str, LinkModelResult],
                                                                                   list]:
    """:func:`_resolve_link` as a worker's task: one native thread (:func:`linkfea.cluster.pinned`),
    the warnings returned as ``(message, category, filename, lineno)`` for the client to re-emit."""
    with pinned(), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = _resolve_link(entry, fea, cache, source)
    return out, [(w.message, w.category, w.filename, w.lineno) for w in caught]


#: Relative cost of a link task by its models (an FEA dominates): costly tasks go to the cluster first.
def _task_cost(entry: LinkEntry) -> int:
    return 10 * ("fea" in entry.models) + sum(m in BEAM_MODELS for m in entry.models)


def resolve_links(study: Study, *, fea_overrides: Mapping[str, Any] | None = None, cache=None,
                  progress: Progress | None = None, client=None) -> dict[str, dict[str, LinkModelResult]]:
    """Every link of the study with every requested model, as a 6×6 compliance.

    Parameters
    ----------
    study
        From :func:`load_study`.
    fea_overrides
        Settings overriding the study's ``[fea]`` table (e.g. from the command line).
    cache
        Passed to :func:`linkfea.characterise.characterise` (``None``: the default cache).
    progress
        ``progress(stage, fraction)``.
    client
        A :class:`distributed.Client` (:mod:`linkfea.cluster`): one task per link on its workers
        (:func:`link_task`: the FEA and beam models of a link together, one native thread each, so a
        link's numbers do not depend on how many workers run them; the workers write the cache
        themselves, atomically); ``None``: in this process, link after link.

    Returns
    -------
    dict
        ``links[link][model]`` -> :class:`LinkModelResult`, in the study's link order.
    """
    fea = _fea_settings(study, fea_overrides)
    entries = list(study.links.values())
    if client is None:
        n = sum(len(e.models) for e in entries)
        out: dict[str, dict[str, LinkModelResult]] = {}
        done = 0
        for e in entries:
            out[e.name] = _resolve_link(e, fea, cache, str(study.source), progress, done=done, total=n)
            done += len(e.models)
    else:
        if cache is None:  # the workers use this process's cache (their environment may differ)
            cache = default_cache()
        order = sorted(range(len(entries)), key=lambda i: -_task_cost(entries[i]))
        got = map_ordered(client, link_task, [(entries[i], fea, cache, str(study.source)) for i in order], name="links",
                          progress=progress)
        by_index = dict(zip(order, got))
        out = {}
        for i, e in enumerate(entries):
            res, caught = by_index[i]
            for message, category, filename, lineno in caught:   # into this process's warnings (the report's)
                warnings.warn_explicit(message, category, filename, lineno)
            out[e.name] = res
    _tick(progress, "links", 1.0)
    return out


def compare_links(links: Mapping[str, Mapping[str, LinkModelResult]]) -> dict[str, dict[str, Any]]:
    """Each non-FEA model of each link against its FEA compliance (links without ``fea`` are skipped)."""
    out: dict[str, dict[str, Any]] = {}
    for ln, per in links.items():
        if "fea" not in per:
            continue
        for m, r in per.items():
            if m in ("fea", "explicit"):
                continue
            out.setdefault(ln, {})[m] = compare_link(r.compliance, per["fea"].compliance, link=ln, model_name=m)
    return out
