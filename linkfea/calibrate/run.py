"""``linkfea calibrate``: the calibration file → fit → FEA confirmation → reports."""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..cluster import check_workers, cluster_client
from .calfile import Calibration, load_calibration
from .closedform import correction
from .confirm import fea_links
from .evidence import ratio_ranges
from .fit import FitResult, fit
from .model import Model
from .report import write_outputs

logger = logging.getLogger(__name__)

#: The other reading of a block statistic (Table I: the diagonal entry vs the largest principal value).
OTHER = {"diagonal": "max", "max": "diagonal", "mean": "max", "min": "diagonal"}


@dataclass(frozen=True, eq=False)
class Confirmation:
    """The fitted parameters with FEA links: predicted targets, and the refit with the FEA correction."""

    predicted: np.ndarray  # targets with the FEA links at the fitted parameters
    links: Mapping[str, np.ndarray]
    refit: FitResult | None  # the fit again, corrected to FEA at the optimum (None if not run)
    settings: Mapping[str, Any]


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    cal: Calibration
    fit: FitResult
    other: FitResult | None  # the fit under the other reading of the block targets
    other_at_fit: np.ndarray  # the other statistic of each target at the adopted fit's optimum
    confirmation: Confirmation | None
    corrections: Mapping[str, np.ndarray]
    timings: Mapping[str, float]
    evidence: tuple = ()  # linkfea.calibrate.evidence.RatioRange rows
    executor: Mapping[str, Any] = dataclasses.field(default_factory=lambda: {"kind": "none", "workers": 0})


def other_reading(cal: Calibration) -> Calibration:
    """The calibration with every block target's statistic replaced by :data:`OTHER`."""
    ts = tuple(dataclasses.replace(t, statistic=OTHER[t.statistic]) if t.kind == "block" else t
               for t in cal.targets)
    return dataclasses.replace(cal, targets=ts)


def start_corrections(cal: Calibration, *, cache=None, progress=None, client=None) -> dict[str, np.ndarray]:
    """``[model] correction = "fea"``: congruences taking each closed-form link to its FEA compliance at the start."""

    m = Model(cal)
    conf = dict(cal.confirm)
    fea = fea_links(m, m.start(), size=conf.get("size"), order=conf.get("order"), cache=cache, progress=progress,
                    client=client)
    cf = m.link_compliances(m.document(m.start()))
    return {ln: correction(cf[ln], fea[ln]) for ln in fea}


def confirm(cal: Calibration, res: FitResult, corrections, *, cache=None, progress=None,
            refit: bool = True, client=None) -> Confirmation:
    """FEA links at the fitted parameters; the targets predicted with them; optionally the refit."""

    m = Model(cal, corrections=corrections)
    conf = dict(cal.confirm)
    fea = fea_links(m, res.x, size=conf.get("size"), order=conf.get("order"), cache=cache, progress=progress,
                    client=client)
    pred = Model(cal, link_override=fea).predict(res.x).values
    rf = None
    if refit:
        cf = Model(cal).link_compliances(m.document(res.x))
        corr = {ln: correction(cf[ln], fea[ln]) for ln in fea}
        cal1 = dataclasses.replace(cal, free=tuple(dataclasses.replace(f, start=float(x))
                                                   for f, x in zip(cal.free, res.x)))
        rf = fit(Model(cal1, corrections=corr), starts=1, client=client)
    return Confirmation(pred, fea, rf, {"size": conf.get("size"), "order": conf.get("order")})


@contextlib.contextmanager
def _executor(workers, scheduler):
    """``(client, info)``: the sweep engine's cluster (:func:`linkfea.cluster.cluster_client`) when
    ``workers`` or ``scheduler`` is given, else ``(None, {"kind": "none"})`` (this process)."""
    if workers is None and scheduler is None:
        yield None, {"kind": "none", "workers": 0}
        return
    with cluster_client(workers, scheduler, dashboard=False) as (client, info):
        yield client, info


def calibrate(path, *, fea: bool | None = None, readings: bool = True, cache=None, progress=None,
              starts: int | None = None, evidence_samples: int = 64, workers: int | None = None,
              scheduler: str | None = None) -> CalibrationResult:
    """Load, fit (both readings of the block targets), confirm by FEA.

    ``workers`` / ``scheduler``: run the fits' starts and the FEA tasks (start correction,
    confirmation) on the sweep engine's Dask cluster (a local cluster of ``workers`` processes on
    127.0.0.1, or the scheduler at ``scheduler``); the results are the same as without.
    """
    t0 = time.perf_counter()
    cal = load_calibration(path)
    workers = check_workers(workers)
    tm = {"load": time.perf_counter() - t0}
    fea = cal.confirm_fea if fea is None else fea
    with _executor(workers, scheduler) as (client, info):
        tm["executor_start"] = time.perf_counter() - t0 - tm["load"]
        corr = {}
        if cal.correction == "fea" and fea:
            t = time.perf_counter()
            corr = start_corrections(cal, cache=cache, progress=progress, client=client)
            tm["start_fea"] = time.perf_counter() - t
        t = time.perf_counter()
        res = fit(Model(cal, corrections=corr), starts=starts, progress=progress, client=client)
        tm["fit"] = time.perf_counter() - t
        has_block = any(tg.kind == "block" for tg in cal.targets)
        other = None
        alt = other_reading(cal)
        other_at = Model(alt, corrections=corr).predict(res.x).values
        if readings and has_block:
            t = time.perf_counter()
            other = fit(Model(alt, corrections=corr), starts=starts, progress=progress, client=client)
            tm["fit_other_reading"] = time.perf_counter() - t
        ev = ()
        if readings and has_block:
            t = time.perf_counter()
            ev = ratio_ranges(Model(cal, corrections=corr), samples=evidence_samples, seed=cal.seed,
                              progress=progress)
            tm["evidence"] = time.perf_counter() - t
        conf = None
        if fea:
            t = time.perf_counter()
            conf = confirm(cal, res, corr, cache=cache, progress=progress, client=client)
            tm["confirm"] = time.perf_counter() - t
        info = dict(info)
    tm["total"] = time.perf_counter() - t0
    return CalibrationResult(cal, res, other, other_at, conf, corr, tm, ev, info)


def run(path, out_dir=None, *, fea: bool | None = None, readings: bool = True, cache=None, progress=None,
        starts: int | None = None, workers: int | None = None, scheduler: str | None = None):
    """:func:`calibrate` and write ``report.md``, ``report.html``, ``results.json`` (atomically)."""

    cal_path = Path(path)
    load_calibration(cal_path)  # bad input: nothing computed, nothing written
    check_workers(workers)
    result = calibrate(cal_path, fea=fea, readings=readings, cache=cache, progress=progress, starts=starts,
                       workers=workers, scheduler=scheduler)
    out = Path(out_dir) if out_dir is not None else Path("out") / result.cal.name
    files = write_outputs(result, out)
    return result, out.resolve(), files
