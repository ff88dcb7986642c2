"""What runs on a Dask worker: one FEA characterisation, one design's assembly.

Both take and return plain JSON-able data.  A :class:`~linkfea.errors.LinkfeaError` (gmsh cannot
build the link, a posture outside the workspace ...) is returned as ``{"ok": False, "error": line}``
so that Dask does not retry a deterministic failure; a dead worker is Dask's to retry.

Every task runs with one thread in every native pool (:func:`pinned`: BLAS/LAPACK/MKL/OpenMP through
threadpoolctl, numba through ``numba.set_num_threads``): the sparse direct solvers are not bitwise
reproducible across thread counts, so pinning makes a result the same whatever executor or
worker count runs it.
"""

from __future__ import annotations

import json
import math
import tempfile
import time
import warnings
from typing import Any, Mapping

import numpy as np

from ..cache import Cache
from ..characterise import characterise
from ..cluster import pinned
from ..jsonio import jsonable
from ..conventions import TWIST, WRENCH, principal_compliances
from ..errors import LinkfeaError
from ..pipeline import assemble_study, resolve_links
from ..spec import spec_from_dict
from .plan import build_study


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _plain(obj: Any) -> Any:
    """JSON round trip (floats keep their exact value): a row is the same fresh or read back."""

    return json.loads(json.dumps(jsonable(obj), allow_nan=False))


def fea_task(document: Mapping[str, Any], source: str, options: Mapping[str, Any], force: bool,
             cache_root: str | None) -> dict[str, Any]:
    """Characterise one link (served from the cache at ``cache_root`` when there).

    Returns ``{"ok", "computed", "payload", "seconds"}`` or ``{"ok": False, "error", "seconds"}``.
    """

    t0 = time.perf_counter()
    with pinned(), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            spec = spec_from_dict(document, source=source)
            cache = Cache(cache_root) if cache_root else False
            res = characterise(spec, cache=cache, force=force, **dict(options))
        except LinkfeaError as exc:
            return {"ok": False, "error": _one_line(exc), "seconds": time.perf_counter() - t0}
    return {"ok": True, "computed": not res.cached, "payload": res.to_dict(), "seconds": time.perf_counter() - t0,
            "warnings": sorted({_one_line(w.message) for w in caught})}


def link_row(payload: Mapping[str, Any], density: float | None, prefix: str = "") -> dict[str, Any]:
    """Volume (mm³), mass (kg), principal compliances and the diagonal of C of one FEA payload."""

    C = np.asarray(payload["compliance"], float)
    vol = payload.get("mesh", {}).get("geometry_volume")
    row: dict[str, Any] = {f"{prefix}volume_mm3": vol,
                           f"{prefix}mass_kg": (vol * density * 1e3) if vol is not None and density else None}
    p = principal_compliances(C)
    for i in range(3):
        row[f"{prefix}fea.t{i + 1}"] = float(p.translational[i])
    for i in range(3):
        row[f"{prefix}fea.r{i + 1}"] = float(p.rotational[i])
    for i in range(6):
        row[f"{prefix}fea.C_{TWIST[i]}_{WRENCH[i]}"] = float(C[i, i])
    row[f"{prefix}dofs"] = payload.get("mesh", {}).get("dofs")
    row[f"{prefix}cache_key"] = payload["key"]
    return row


def _max(a) -> float | None:
    """The largest value (``inf`` when one is unbounded: nulled with the row's ``unbounded`` flag), NaN
    (outside the workspace) left out."""
    a = np.asarray(a, float)
    a = a[~np.isnan(a)]
    return float(a.max()) if a.size else None


def design_task(document: Mapping[str, Any], base: str, fea: Mapping[str, Mapping[str, Any]],
                densities: Mapping[str, float | None], cache_root: str | None) -> dict[str, Any]:
    """Assemble one design point of a study sweep: every machine with every link model.

    ``fea`` maps link name → FEA payload (from the FEA tasks); they are put into the cache at
    ``cache_root`` (if missing) so that :func:`linkfea.pipeline.resolve_links` is served from it.
    Returns ``{"ok", "row", "seconds"}`` or ``{"ok": False, "error", "seconds"}``.
    """

    t0 = time.perf_counter()
    with pinned(), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            cache = Cache(cache_root) if cache_root else None
            if cache is None:

                cache = Cache(tempfile.mkdtemp(prefix="linkfea-sweep-"), bundled=())
            for p in fea.values():
                if cache.get(p["key"]) is None:
                    cache.store(p["key"], p)  # a failed write: a warning, the payload still used below
            study, _ = build_study(document, base)
            links = resolve_links(study, cache=cache)
            assembly, workspace = assemble_study(study, links)
        except LinkfeaError as exc:
            return {"ok": False, "error": _one_line(exc), "seconds": time.perf_counter() - t0}
    row: dict[str, Any] = {}
    mass = {}
    for ln, per in links.items():
        if "fea" in per and ln in fea:
            vol = fea[ln].get("mesh", {}).get("geometry_volume")
            d = densities.get(ln)
            mass[ln] = vol * d * 1e3 if vol is not None and d else None
            row[f"{ln}.volume_mm3"] = vol
            row[f"{ln}.mass_kg"] = mass[ln]
            row[f"{ln}.cache_key"] = fea[ln]["key"]
        for m, r in per.items():
            p = principal_compliances(r.compliance)
            for i in range(3):
                row[f"{ln}.{m}.t{i + 1}"] = float(p.translational[i])
            for i in range(3):
                row[f"{ln}.{m}.r{i + 1}"] = float(p.rotational[i])
    for mn, per_lm in assembly.items():
        entry = study.manipulators[mn]
        ms = [mass.get(ln) for ln in entry.links.values()]
        row[f"{mn}.link_mass_kg"] = 3.0 * sum(ms) if ms and all(v is not None for v in ms) else None
        for lm, per_p in per_lm.items():
            pre = f"{mn}.{lm}"
            tr, rot = [], []
            unb = False  # a singular posture or map point: compliance unbounded (inf), written null + flag
            for pn, pr in per_p.items():
                unb |= bool(np.isposinf(pr.principal.translational).any() or np.isposinf(pr.principal.rotational).any())
                t, r = float(pr.principal.translational[-1]), float(pr.principal.rotational[-1])
                row[f"{pre}.{pn}.trans"], row[f"{pre}.{pn}.rot"] = t, r
                tr.append(t)
                rot.append(r)
                if pr.deflection is not None:
                    row[f"{pre}.{pn}.deflection_mm"] = float(np.linalg.norm(pr.deflection[:3]))
                    row[f"{pre}.{pn}.deflection_rad"] = float(np.linalg.norm(pr.deflection[3:]))
            for kind, wm in workspace.get(mn, {}).get(lm, {}).items():
                unb |= bool(np.any(wm.unbounded))
                wt, wr = _max(wm.translational[:, -1]), _max(wm.rotational[:, -1])
                row[f"{pre}.{kind}.worst_trans"], row[f"{pre}.{kind}.worst_rot"] = wt, wr
                tr += [wt] if wt is not None else []
                rot += [wr] if wr is not None else []
            row[f"{pre}.trans_max"] = max(tr) if tr else None
            row[f"{pre}.rot_max"] = max(rot) if rot else None
            row[f"{pre}.unbounded"] = unb
    row = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}
    return {"ok": True, "row": _plain(row), "seconds": time.perf_counter() - t0,
            "warnings": sorted({_one_line(w.message) for w in caught})}
