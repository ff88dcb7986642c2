"""The sweep report: Pareto fronts of mass against compliance, metric-vs-parameter plots, best designs.

For a link sweep the front is ``mass_kg`` against ``fea.t3`` (largest principal translational
compliance) or ``fea.r3`` (rotational, ``[sweep] objective``); for a study sweep, per machine and
link model, ``<machine>.link_mass_kg`` (3 × the masses of its foot and leg links: one of each per
chain, a proxy of the moving link mass) against ``<machine>.<links>.trans_max`` / ``rot_max``
(the worst over its postures and workspace maps).  A design is on the front when no other design
has both a smaller-or-equal mass and compliance, one strictly smaller.
"""

from __future__ import annotations

import html
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

#: Designs listed in the table of best designs (per front).
BEST = 10


def pareto(mass: Sequence[float], comp: Sequence[float]) -> np.ndarray:
    """Boolean mask of the non-dominated points (minimise both); NaN points are never on the front.

    >>> pareto([1, 2, 3, 2], [3, 2, 1, 3]).tolist()
    [True, True, True, False]
    """
    m, c = np.asarray(mass, float), np.asarray(comp, float)
    ok = np.isfinite(m) & np.isfinite(c)
    out = np.zeros(len(m), bool)
    for i in np.flatnonzero(ok):
        dom = ok & (m <= m[i]) & (c <= c[i]) & ((m < m[i]) | (c < c[i]))
        out[i] = not dom.any()
    return out


def fronts(sweep, rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """``[{"title", "mass", "compliance" (column names), "unit"}]`` for the sweep's objective."""
    rot = sweep.objective == "rotational"
    if sweep.kind == "link":
        return [{"title": "link", "mass": "mass_kg", "compliance": "fea.r3" if rot else "fea.t3",
                 "unit": "rad/(N·mm)" if rot else "mm/N"}]
    cols = {k for r in rows for k in r}
    out = []
    suffix = ".rot_max" if rot else ".trans_max"
    for c in sorted(cols):
        if c.endswith(suffix) and c.count(".") == 2:
            machine, lm = c.split(".")[:2]
            out.append({"title": f"{machine} with {lm} links", "mass": f"{machine}.link_mass_kg", "compliance": c,
                        "unit": "rad/(N·mm)" if rot else "mm/N"})
    return out


def _num(rows, col) -> np.ndarray:
    return np.array([r.get(col) if isinstance(r.get(col), (int, float)) and r.get("status") == "ok" else np.nan
                     for r in rows], float)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else "—"
    return "—" if v is None else str(v)


def documents(sweep, run, *, plots: bool = True) -> dict[str, Any]:
    """``report.md``, ``report.html`` and the PNG plots (``plots/*.png``) as files for :func:`write_outputs`."""
    rows = list(run.rows)
    # the parameters that vary (a single-valued one is a setting of the study, stated in sweep.json)
    params = [p.path for p in sweep.parameters if len({repr(r.get(p.path)) for r in rows}) > 1] or \
        [p.path for p in sweep.parameters]
    files: dict[str, Any] = {}
    md = [f"# Sweep {sweep.name}", "",
          f"Base: {sweep.kind} `{sweep.base}`; method {sweep.method}; {len(rows)} design points "
          f"({run.summary.get('ok')} ok, {run.summary.get('failed')} failed); FEA tasks "
          f"{run.summary.get('fea_tasks')} ({run.summary.get('fea_computed')} computed, "
          f"{run.summary.get('fea_cached')} from the cache); {run.summary.get('seconds', 0):.1f} s.", ""]
    figs = []
    for fr in fronts(sweep, rows):
        m, c = _num(rows, fr["mass"]), _num(rows, fr["compliance"])
        if len(rows) > 1 and len(set(m[np.isfinite(m)])) <= 1 and len(set(c[np.isfinite(c)])) <= 1:
            md += [f"## {fr['title']}", "", f"Mass and `{fr['compliance']}` do not depend on the swept parameters "
                   f"({_fmt(m[0])} kg, {_fmt(c[0])} {fr['unit']}).", ""]
            continue
        mask = pareto(m, c)
        idx = np.flatnonzero(mask)
        idx = idx[np.argsort(m[idx])]
        md += [f"## Pareto front: {fr['title']}", "",
               f"Mass `{fr['mass']}` (kg) against `{fr['compliance']}` ({fr['unit']}); "
               f"{len(idx)} non-dominated designs.", "",
               "| design | " + " | ".join(params) + " | mass, kg | compliance |",
               "|" + "---|" * (len(params) + 3)]
        for i in idx[:BEST]:
            md.append(f"| {rows[i]['design']} | " + " | ".join(_fmt(rows[i].get(p)) for p in params)
                      + f" | {_fmt(m[i])} | {_fmt(c[i])} |")
        md.append("")
        if plots:
            name = f"plots/pareto_{_slug(fr['title'])}.png"
            files[name] = _pareto_plot(m, c, mask, rows, fr)
            figs.append((name, f"Pareto front: {fr['title']}"))
            md += [f"![Pareto front: {fr['title']}]({name})", ""]
    failed = [r for r in rows if r.get("status") != "ok"]
    if failed:
        md += ["## Failed design points", "", "| design | error |", "|---|---|"]
        md += [f"| {r['design']} | {str(r.get('error')).replace('|', '/')} |" for r in failed]
        md.append("")
    if plots:
        for fr in fronts(sweep, rows):
            if len(set(_num(rows, fr["compliance"]).tolist())) <= 1 and len(rows) > 1:
                continue
            for col in ([fr["compliance"], fr["mass"]]):
                name = f"plots/{_slug(col)}_vs_parameters.png"
                if name in files:
                    continue
                files[name] = _param_plot(rows, params, col)
                figs.append((name, f"{col} against each parameter"))
                md += [f"![{col} against each parameter]({name})", ""]
    files["report.md"] = "\n".join(md) + "\n"
    files["report.html"] = _html(sweep, md)
    return files


def _slug(s: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in s).strip("_")


def _pareto_plot(m, c, mask, rows, fr):
    def draw(path: Path) -> None:
        import matplotlib  # lazy: matplotlib is heavy (~0.5 s)

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt  # lazy: matplotlib is heavy (~0.5 s)

        fig, ax = plt.subplots(figsize=(6.4, 4.4))
        ok = np.isfinite(m) & np.isfinite(c)
        ax.scatter(m[ok & ~mask], c[ok & ~mask], s=18, c="0.6", label="dominated")
        o = np.argsort(m[mask])
        ax.plot(m[mask][o], c[mask][o], "o-", c="C3", ms=6, label="Pareto front")
        for i in np.flatnonzero(mask):
            ax.annotate(str(rows[i]["design"]), (m[i], c[i]), textcoords="offset points", xytext=(4, 4), fontsize=7)
        ax.set_xlabel(f"{fr['mass']}, kg")
        ax.set_ylabel(f"{fr['compliance']}, {fr['unit']}")
        ax.set_title(f"Pareto front: {fr['title']}")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)

    return draw


def _param_plot(rows, params, col):
    def draw(path: Path) -> None:
        import matplotlib  # lazy: matplotlib is heavy (~0.5 s)

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt  # lazy: matplotlib is heavy (~0.5 s)

        y = _num(rows, col)
        n = max(len(params), 1)
        fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.0), squeeze=False, sharey=True)
        for ax, p in zip(axes[0], params):
            vals = [r.get(p) for r in rows]
            if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
                x = np.array(vals, float)
                ax.scatter(x, y, s=14)
            else:
                cats = list(dict.fromkeys(str(v) for v in vals))
                x = np.array([cats.index(str(v)) for v in vals], float)
                ax.scatter(x, y, s=14)
                ax.set_xticks(range(len(cats)), cats, rotation=30, fontsize=7)
            ax.set_xlabel(p, fontsize=8)
            ax.grid(alpha=0.3)
        axes[0][0].set_ylabel(col, fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=100)
        plt.close(fig)

    return draw


def _html(sweep, md_lines: list[str]) -> str:
    """A self-contained HTML rendering of the markdown lines (headings, tables, images, paragraphs)."""
    out = ["<!DOCTYPE html><html><head><meta charset='utf-8'>",
           f"<title>Sweep {html.escape(sweep.name)}</title>",
           "<style>body{font-family:sans-serif;max-width:1100px;margin:auto}table{border-collapse:collapse}"
           "td,th{border:1px solid #ccc;padding:2px 6px;font-size:90%}img{max-width:100%}</style></head><body>"]
    table: list[str] = []

    def flush():
        if table:
            cells = [[html.escape(c.strip()) for c in ln.strip("|").split("|")] for ln in table]
            out.append("<table><tr>" + "".join(f"<th>{c}</th>" for c in cells[0]) + "</tr>")
            for r in cells[2:]:
                out.append("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>")
            out.append("</table>")
            table.clear()

    for ln in md_lines:
        if ln.startswith("|"):
            table.append(ln)
            continue
        flush()
        if ln.startswith("## "):
            out.append(f"<h2>{html.escape(ln[3:])}</h2>")
        elif ln.startswith("# "):
            out.append(f"<h1>{html.escape(ln[2:])}</h1>")
        elif ln.startswith("!["):
            alt, src = ln[2:].split("](", 1)
            out.append(f"<p><img src='{html.escape(src.rstrip(')'))}' alt='{html.escape(alt)}'></p>")
        elif ln.strip():
            out.append(f"<p>{html.escape(ln).replace('`', '')}</p>")
    flush()
    out.append("</body></html>")
    return "\n".join(out) + "\n"
