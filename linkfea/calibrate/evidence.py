"""Which reading of a published table do the numbers support?  Posture ratios under each statistic.

A ratio of one block statistic at two postures of the same machine (Table I: ``Q1/Q0``, ``Q2/Q0``)
does not depend on the overall scale of the compliances, so it tests the READING of the table more
directly than a fit does.  :func:`ratio_ranges` evaluates the calibration's forward model at
``samples`` Latin-hypercube points of its free parameters' bounds box (log scale where the parameter is) and
reports, per machine, block and posture pair, the range of the ratio under each statistic beside
the target's ratio: a published ratio outside the range every admissible parameter set gives under
a statistic is evidence against that reading (within the model and the bounds).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import Model, statistic

STATS = ("diagonal", "max")


@dataclass(frozen=True)
class RatioRange:
    """One ratio: the targets', and its range (min, median, max) under each statistic."""

    manipulator: str
    block: str
    posture: str
    base: str
    target: float
    ranges: dict  # statistic -> (min, median, max, share of samples within 5 % of the target)


def ratio_ranges(model: Model, *, samples: int = 64, seed: int = 0, progress=None) -> tuple[RatioRange, ...]:
    """Posture ratios of the block targets under both statistics over the bounds box (see module)."""
    from scipy.stats import qmc  # lazy: scipy.stats only for sobol/lhs sampling

    cal = model.cal
    lo = np.array([np.log(f.low) if f.scale == "log" else f.low for f in cal.free])
    hi = np.array([np.log(f.high) if f.scale == "log" else f.high for f in cal.free])
    islog = np.array([f.scale == "log" for f in cal.free])
    groups: dict = {}
    for t in cal.targets:
        if t.kind == "block":
            groups.setdefault((t.manipulator, t.block), []).append(t)
    pts = qmc.LatinHypercube(len(lo), seed=seed).random(samples)
    vals = {s: {k: [] for k in groups} for s in STATS}
    for n, p in enumerate(pts):
        if progress is not None:
            progress("reading evidence", n / samples)
        u = lo + p * (hi - lo)
        C, _ = model.compliances(np.where(islog, np.exp(u), u))
        for s in STATS:
            for k, ts in groups.items():
                vals[s][k].append([statistic(C[t.manipulator][t.posture], t, statistic_override=s) for t in ts])
    out = []
    for k, ts in groups.items():
        for j in range(1, len(ts)):
            target = ts[j].value / ts[0].value
            rg = {}
            for s in STATS:
                a = np.asarray(vals[s][k])
                r = a[:, j] / a[:, 0]
                rg[s] = (float(r.min()), float(np.median(r)), float(r.max()), float(np.mean(np.abs(r / target - 1) < 0.05)))
            out.append(RatioRange(k[0], k[1], ts[j].posture, ts[0].posture, float(target), rg))
    return tuple(out)
