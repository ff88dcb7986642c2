"""Reports of a calibration: ``report.md``, ``report.html``, ``results.json``, the convergence plot.

Written into a temporary folder next to the output folder and moved into place when complete.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from ..report import Heading, Image, Paragraph, Table, html, markdown
from .fit import combination_text


def _pct(a, b) -> str:
    return f"{100 * (a / b - 1):+.2f} %"


def _g(x) -> str:
    return "—" if x is None or not np.isfinite(x) else f"{x:.4g}"


def _fit_table(res, cal, title):
    rows = []
    k = math.sqrt(max(res.chi2_red, 1.0)) if np.isfinite(res.chi2_red) else math.nan
    for i, f in enumerate(cal.free):
        ok = bool(res.ident.identifiable[i])
        ci = f"[{_g(res.low95[i])}, {_g(res.high95[i])}]" if ok else "not identifiable"
        if ok and np.isfinite(k):
            u, su = res.u[i], res.ident.sigma_u[i] * k
            lo, hi = (u - 1.96 * su, u + 1.96 * su)
            if f.scale == "log":
                lo, hi = math.exp(lo), math.exp(hi)
            sc = f"[{_g(lo)}, {_g(hi)}]" + (" (wider than the bounds)" if lo < f.low and hi > f.high else "")
        else:
            sc = "—"
        rows.append((f.name, ", ".join(f.paths), f"[{f.low:g}, {f.high:g}]", f"{f.start:g}",
                     _g(res.x[i]) if ok else "not identifiable", ci, sc, "at bound" if res.at_bound[i] else ""))
    return Table(("parameter", "paths", "bounds", "start", "fitted", "95 % interval",
                  f"95 % × √(χ²/dof) = ×{k:.3g}", ""), tuple(rows), title)


def _combinations(res, cal):
    names = [f.name for f in cal.free]
    log = [f.scale == "log" for f in cal.free]
    s = res.ident.singular_values
    rows = []
    for k in range(len(s)):
        v = res.ident.vectors[:, k]
        rows.append((str(k + 1), f"{s[k]:.3g}", f"{s[k] / s.max():.2e}", "determined" if res.ident.determined[k]
                     else "NOT determined", combination_text(names, v, log=log),
                     f"{100 / s[k]:.3g} %" if s[k] > 0 and all(log) else _g(1 / s[k] if s[k] > 0 else math.inf)))
    return Table(("k", "singular value", "s_k / s_max", "", "combination (right singular vector)",
                  "1σ of the combination"), tuple(rows),
                 f"Singular values of the weighted Jacobian in log-parameter space; threshold "
                 f"s_k / s_max ≥ {res.ident.rtol:g}")


def build_document(result, figs):
    cal, res = result.cal, result.fit
    blocks = [Heading(1, f"Calibration: {cal.title}"),
              Paragraph(f"Base study `{cal.study.source.name}`; {len(cal.targets)} targets, {len(cal.free)} free "
                        f"parameters; link models in the loop: closed forms "
                        f"(correction: {cal.correction}); {len(res.starts)} starts.")]
    for n in cal.notes:
        blocks.append(Paragraph(n))
    has_block = any(t.kind == "block" for t in cal.targets)
    header = ["target", "paper / measured", "σ (rel)", "fitted", "fitted / target"]
    if has_block:
        header += ["other reading at this fit", "/ target"]
        if result.other is not None:
            header += ["other reading, own best fit", "/ target"]
    if result.confirmation is not None:
        header += ["FEA-confirmed", "/ target"]
    rows = []
    for i, t in enumerate(cal.targets):
        r = [t.label, f"{t.value:.4g}", f"{t.sigma / abs(t.value):.2g}", f"{res.predicted[i]:.4g}",
             _pct(res.predicted[i], t.value)]
        if has_block:
            r += [f"{result.other_at_fit[i]:.4g}", _pct(result.other_at_fit[i], t.value)]
            if result.other is not None:
                r += [f"{result.other.predicted[i]:.4g}", _pct(result.other.predicted[i], t.value)]
        if result.confirmation is not None:
            p = result.confirmation.predicted[i]
            r += [f"{p:.4g}", _pct(p, t.value)]
        rows.append(tuple(r))
    blocks += [Heading(2, "Targets"), Table(tuple(header), tuple(rows), "computed / target per entry")]
    worst = float(np.max(np.abs(res.predicted / np.array([t.value for t in cal.targets]) - 1)))
    blocks.append(Paragraph(f"Adopted reading: worst |fitted/target − 1| = {100 * worst:.2f} %, "
                            f"χ²/dof = {res.chi2_red:.3g} (dof {res.dof})."))
    if result.other is not None:
        yv = np.array([t.value for t in cal.targets])
        wo = float(np.max(np.abs(result.other.predicted / yv - 1)))
        blocks.append(Paragraph(f"Other reading, its own best fit with the same free parameters: worst "
                                f"{100 * wo:.2f} %, χ²/dof = {result.other.chi2_red:.3g}; "
                                f"χ² ratio other / adopted = {result.other.chi2 / max(res.chi2, 1e-300):.3g}."))
    if result.evidence:
        rows = []
        for e in result.evidence:
            d, m = e.ranges["diagonal"], e.ranges["max"]
            rows.append((f"{e.manipulator} {e.block} {e.posture}/{e.base}", f"{e.target:.3f}",
                         f"{d[0]:.3f} … {d[2]:.3f} (median {d[1]:.3f})", "yes" if d[0] <= e.target <= d[2] else "NO",
                         f"{m[0]:.3f} … {m[2]:.3f} (median {m[1]:.3f})", "yes" if m[0] <= e.target <= m[2] else "NO"))
        n_d = sum(e.ranges["diagonal"][0] <= e.target <= e.ranges["diagonal"][2] for e in result.evidence)
        n_m = sum(e.ranges["max"][0] <= e.target <= e.ranges["max"][2] for e in result.evidence)
        blocks += [Heading(2, "Which reading? Posture ratios under each statistic"),
                   Paragraph("A ratio of the same block statistic at two postures of one machine does not depend on "
                             "the compliances' overall scale. Ranges over Latin-hypercube samples of the free parameters' "
                             f"bounds box: the targets' ratio lies inside the diagonal-entry range for {n_d} of "
                             f"{len(result.evidence)} ratios and inside the largest-eigenvalue range for {n_m}."),
                   Table(("ratio", "target", "diagonal entry: range", "inside", "largest eigenvalue: range",
                          "inside"), tuple(rows))]
    blocks += [Heading(2, "Fitted parameters"),
               _fit_table(res, cal, "95 % intervals from the targets' stated uncertainties (not scaled by χ²)"),
               _combinations(res, cal)]
    if result.confirmation is not None and result.confirmation.refit is not None:
        rf = result.confirmation.refit
        rows = tuple((f.name, _g(res.x[i]), _g(rf.x[i]), _pct(rf.x[i], res.x[i])) for i, f in enumerate(cal.free))
        blocks += [Heading(2, "FEA confirmation"),
                   Paragraph(f"The fitted links characterised by FEA (mesh size "
                             f"{result.confirmation.settings.get('size') or 'of the study'} mm, order "
                             f"{result.confirmation.settings.get('order') or 'of the study'}; cached); "
                             "the fit repeated with the closed forms corrected to these FEA compliances moves "
                             "the parameters as follows."),
                   Table(("parameter", "fitted (closed forms)", "refit (FEA-corrected)", "shift"), rows)]
    blocks.append(Heading(2, "Convergence"))
    rows = tuple((str(k + 1), f"{s.cost:.4g}", str(s.nfev), str(s.status)) for k, s in enumerate(res.starts))
    blocks.append(Table(("start", "final cost ½χ²", "evaluations", "status"), rows))
    for f in figs:
        blocks.append(Image(f.name, "Fit convergence", "½χ² against model evaluations, per start."))
    return blocks


def _plot(result, folder: Path):
    import matplotlib  # lazy: matplotlib is heavy (~0.5 s)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib is heavy (~0.5 s)

    fig, ax = plt.subplots(figsize=(6, 4))
    for k, s in enumerate(result.fit.starts):
        if len(s.history):
            ax.semilogy(np.minimum.accumulate(np.maximum(s.history, 1e-300)), label=f"start {k + 1}")
    ax.set_xlabel("model evaluations")
    ax.set_ylabel("best ½χ² so far")
    ax.legend(fontsize=7)
    fig.tight_layout()
    p = folder / "convergence.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return [p]


def plain(result) -> dict:
    cal, res = result.cal, result.fit

    def fr(r):
        if r is None:
            return None
        return {"parameters": {n: {"value": float(x) if i else None, "at_optimum": float(x), "identifiable": bool(i),
                                   "low95": None if not np.isfinite(lo) else float(lo),
                                   "high95": None if not np.isfinite(hi) else float(hi), "at_bound": bool(b)}
                               for n, x, i, lo, hi, b in zip(r.names, r.x, r.ident.identifiable, r.low95, r.high95,
                                                             r.at_bound)},
                "predicted": [float(v) for v in r.predicted], "chi2": float(r.chi2), "dof": int(r.dof),
                "singular_values": [float(v) for v in r.ident.singular_values],
                "vectors": r.ident.vectors.tolist(), "determined": [bool(v) for v in r.ident.determined],
                "starts": [{"cost": s.cost, "nfev": s.nfev, "status": s.status, "x": s.x.tolist()} for s in r.starts]}

    conf = result.confirmation
    return {
        "calibration": cal.name, "source": str(cal.source), "study": str(cal.study.source),
        "targets": [{"label": t.label, "manipulator": t.manipulator, "posture": t.posture, "kind": t.kind,
                     "block": t.block, "statistic": t.statistic, "value": t.value,
                     "sigma": None if not np.isfinite(t.sigma) else t.sigma} for t in cal.targets],
        "free": [{"name": f.name, "paths": list(f.paths), "bounds": [f.low, f.high], "start": f.start,
                  "scale": f.scale} for f in cal.free],
        "fit": fr(res), "other_reading_at_fit": [float(v) for v in result.other_at_fit],
        "other_reading_fit": fr(result.other),
        "fea_confirmation": None if conf is None else {
            "predicted": [float(v) for v in conf.predicted], "settings": dict(conf.settings),
            "links": {k: v.tolist() for k, v in conf.links.items()}, "refit": fr(conf.refit)},
        "timings": dict(result.timings),
        "executor": {k: v for k, v in dict(result.executor).items() if k != "dashboard"},
        "reading_evidence": [{"manipulator": e.manipulator, "block": e.block, "posture": e.posture, "base": e.base,
                              "target_ratio": e.target,
                              "ranges": {k: {"min": v[0], "median": v[1], "max": v[2], "share_within_5pct": v[3]}
                                         for k, v in e.ranges.items()}} for e in result.evidence],
    }


def write_outputs(result, out_dir) -> list[Path]:
    """Write the reports into ``out_dir`` atomically; returns the files written."""

    out = Path(out_dir).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    old = None
    try:
        figs = _plot(result, tmp)
        blocks = build_document(result, figs)
        markdown.write(blocks, tmp / "report.md")
        html.write(blocks, tmp, tmp / "report.html")
        (tmp / "results.json").write_text(json.dumps(plain(result), indent=1, allow_nan=False) + "\n",
                                          encoding="utf-8")
        shutil.copy2(result.cal.source, tmp / "calibration.toml")
        if out.exists():
            old = out.parent / f".{out.name}.old-{os.getpid()}-{time.time_ns()}"
            os.replace(out, old)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and not out.exists():
            os.replace(old, out)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return sorted(out.iterdir())
