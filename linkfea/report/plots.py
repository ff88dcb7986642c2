"""PNG plots of a study (matplotlib, Agg canvas; no pyplot state).

* :func:`link_heatmap` — per link, one 6×6 panel per model: the element-wise error of the
  model's compliance against FEA, normalised by ``sqrt(C_f,ii C_f,jj)`` (see
  :mod:`linkfea.compare`), annotated in per cent;
* :func:`diagonal_plot` — per manipulator, the translational (mm/N) and rotational (rad/(N·mm))
  compliance along the workspace diagonal x = y = z (the reference table's statistic solid, the
  other dashed), one line per link model, the named postures marked;
* :func:`slice_plot` — per manipulator, the same two figures over a plane slice of the
  workspace, one column per link model (filled contours; postures outside the workspace blank).

:func:`plot_jobs` lists every plot of a :class:`linkfea.pipeline.StudyResult` as a :class:`Plot`
(its :class:`Figure` record — file name, title, caption — and the call that draws it); :func:`draw_all`
draws them into a folder, in this process or on a Dask client's workers (:mod:`linkfea.cluster`), and
returns the figures for the reports.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Mapping

import numpy as np

from ..cluster import map_ordered
from ..compare import table_statistic
from ..conventions import TWIST, WRENCH
from .canvas import DPI, Figure, Plot, new_figure, png_bytes
from .deflection import share_plot_file, share_table
from .pictures import picture_jobs

logger = logging.getLogger(__name__)

def _save(fig, path: Path, *, tight: bool = False) -> Path:
    """Write ``fig`` as PNG.  The heat maps, diagonal and slice plots have explicit layouts that keep every
    label inside the canvas (``tests/test_report.py`` checks their tight boxes), so they are drawn once;
    ``tight=True`` (the share plot, whose height follows its postures) crops to the drawn content, which
    costs a second layout pass (about 0.4 s on a heat map)."""
    if tight:
        fig.savefig(path, format="png", dpi=DPI, bbox_inches="tight", pad_inches=0.08)
    else:
        fig.savefig(path, format="png", dpi=DPI)
    return path


def link_heatmap(link: str, comparisons: Mapping, path: Path) -> Path:
    """6×6 heat maps of the normalised element-wise error of each model vs FEA.

    Parameters
    ----------
    link
        Link name (title).
    comparisons
        ``model -> LinkComparison``.
    path
        PNG file to write.
    """
    models = list(comparisons)
    n = max(len(models), 1)
    w = 3.6 * n + 1.0
    fig = new_figure(w, 3.9)
    axes = fig.subplots(1, n, squeeze=False)[0]
    # margins in inches, whatever the number of models: 0.35 in of tick labels on the left; on the right the
    # colour bar (0.07 in wide at 0.75 in from the edge) and its tick labels and label (~0.55 in)
    fig.subplots_adjust(left=0.45 / w, right=1 - 0.95 / w, bottom=0.12, top=0.84, wspace=0.3)
    vmax = 100 * max([float(np.max(np.abs(c.normalised))) for c in comparisons.values()] + [1e-3])  # per cent
    im = None
    for ax, m in zip(axes, models):
        c = comparisons[m]
        E = c.normalised
        im = ax.imshow(100 * E, cmap="RdBu_r", vmin=-vmax, vmax=vmax)   # per cent, like the cell labels
        for i in range(6):
            for j in range(6):
                v = round(100 * E[i, j])
                ax.text(j, i, f"{v:.0f}" if v else "0", ha="center", va="center", fontsize=7)
        ax.set_xticks(range(6), WRENCH, fontsize=8)
        ax.set_yticks(range(6), TWIST, fontsize=8)
        ax.set_xlabel("wrench: F in N, M in N·mm", fontsize=7)
        ax.set_ylabel("twist: d in mm, r in rad", fontsize=7)
        ax.set_title(f"{m} vs {c.reference_model}: headline {100 * c.headline:.1f} %", fontsize=9)
    if im is not None:
        cax = fig.add_axes([1 - 0.75 / w, 0.15, 0.07 / w, 0.66])
        cb = fig.colorbar(im, cax=cax)
        cb.set_label("(C_model − C_fea)_ij / √(C_ii C_jj), per cent", fontsize=7)
        cb.ax.tick_params(labelsize=7)
    fig.suptitle(f"link {link}: element-wise error (per cent)", fontsize=10)
    return _save(fig, path)


def _masked_note(fig, maps: Mapping) -> None:
    """One line under the figure counting the points drawn blank at or near a singularity, per link model."""
    parts = [f"{m}: {int(np.count_nonzero(wm.masked))} of {len(wm.masked)}" for m, wm in maps.items()
             if np.any(wm.masked)]
    if parts:
        fig.text(0.01, 0.005, "points at or near a singularity (unbounded or ill-conditioned compliance) drawn "
                 "blank — " + "; ".join(parts), fontsize=6, color="0.3")


def diagonal_plot(manipulator: str, maps: Mapping, path: Path, *, postures: Mapping | None = None,
                  reference: Mapping | None = None, statistic: str = "max") -> Path:
    """Principal compliances along the workspace diagonal, one line per link model.

    ``statistic``: what the solid lines show (the reference table's, :func:`linkfea.compare.table_statistic`):
    ``"max"`` the largest principal compliance, ``"diagonal"`` the diagonal entry of the block, which on the
    workspace diagonal equals the mean of the three principal compliances (120° symmetry); the other one is
    drawn dashed.

    Parameters
    ----------
    maps
        ``link_model -> WorkspaceMap`` of kind ``"diagonal"``.
    postures
        Optional ``name -> (3,) point`` marked on the curves when on the diagonal.
    reference
        Optional ``posture name -> {"translational": value, "rotational": value}`` (the paper's
        Table I for this machine type), drawn as black markers at those postures.
    """
    fig = new_figure(9.0, 3.6)
    ax_t, ax_r = fig.subplots(1, 2)
    fig.subplots_adjust(left=0.105, right=0.98, bottom=0.155, top=0.85, wspace=0.38)
    for model, wm in maps.items():
        s = wm.coordinate
        blank = ~np.asarray(wm.valid, bool) | wm.masked      # outside the workspace, or (near-)singular
        for ax, v in ((ax_t, wm.translational), (ax_r, wm.rotational)):
            v = np.asarray(v, float)
            mean, top = np.mean(v, axis=1), v[:, -1]
            main, other = (mean, top) if statistic == "diagonal" else (top, mean)
            main, other = np.where(blank, np.nan, main), np.where(blank, np.nan, other)
            line, = ax.plot(s, main, label=model)
            ax.plot(s, other, color=line.get_color(), ls="--", lw=0.7)
    _masked_note(fig, maps)
    for name, p in (postures or {}).items():
        p = np.asarray(p, float)
        ref = (reference or {}).get(name)
        if ref and np.allclose(p, p[0]):
            for ax, q in ((ax_t, "translational"), (ax_r, "rotational")):
                if q in ref:
                    ax.plot([p[0]], [ref[q]], "kD", ms=5, label="paper, Table I" if name == next(iter(reference)) else None)
        if np.allclose(p, p[0]):
            for ax in (ax_t, ax_r):
                ax.axvline(p[0], color="0.6", lw=0.8, ls=":")
                ax.text(p[0], 1.0, name, transform=ax.get_xaxis_transform(), fontsize=7, ha="center", va="bottom")
    what = "diagonal-entry" if statistic == "diagonal" else "max"
    ax_t.set_ylabel(f"{what} translational compliance, mm/N", fontsize=9)
    ax_r.set_ylabel(f"{what} rotational compliance, rad/(N·mm)", fontsize=9)
    for ax in (ax_t, ax_r):
        ax.set_xlabel("x = y = z, mm")
        ax.set_yscale("log")
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{manipulator}: principal compliances along the workspace diagonal", fontsize=10, y=0.97)
    return _save(fig, path)


def slice_plot(manipulator: str, maps: Mapping, path: Path) -> Path:
    """Largest principal compliances over a plane slice (log10 colour scale), one column per link model.

    Parameters
    ----------
    maps
        ``link_model -> WorkspaceMap`` of kind ``"slice"`` (same plane and grid).
    """
    models = list(maps)
    n = len(models)
    w = 3.0 * n + 1.2
    fig = new_figure(w, 5.6)
    axes = fig.subplots(2, n, squeeze=False)
    # margins in inches, as in link_heatmap (the colour bars' tick labels, log10 to four decimals, and
    # label need ~0.8 in right of the bars)
    fig.subplots_adjust(left=0.45 / w, right=1 - 1.2 / w, bottom=0.09, top=0.88, wspace=0.35, hspace=0.45)
    first = maps[models[0]]
    other = [a for a in "xyz" if a != first.axis]
    for row, (attr, label) in enumerate((("translational", "log10 max translational compliance, mm/N"),
                                         ("rotational", "log10 max rotational compliance, rad/(N·mm)"))):
        Zs = []
        for m in models:
            wm = maps[m]
            vals = wm.plotted(attr)  # NaN outside the workspace and at (near-)singular points
            with np.errstate(invalid="ignore", divide="ignore"):
                Zs.append(np.log10(vals).reshape(wm.shape))
        finite = np.concatenate([z[np.isfinite(z)] for z in Zs] + [np.array([])])
        if finite.size == 0:
            continue
        lo, hi = float(finite.min()), float(finite.max())
        levels = np.linspace(lo, hi if hi > lo else lo + 1e-9, 15)
        cs = None
        for col, (m, Z) in enumerate(zip(models, Zs)):
            wm = maps[m]
            ax = axes[row, col]
            U, V = wm.u.reshape(wm.shape), wm.v.reshape(wm.shape)
            cs = ax.contourf(U, V, np.ma.masked_invalid(Z), levels=levels, cmap="viridis")
            ax.set_title(f"{m} links", fontsize=8)
            ax.set_xlabel(f"{other[0]}, mm", fontsize=7)
            ax.set_ylabel(f"{other[1]}, mm", fontsize=7)
            ax.tick_params(labelsize=7)
            ax.set_aspect("equal")
        if cs is not None:
            cax = fig.add_axes([1 - 1.0 / w, 0.55 - 0.47 * row, 0.08 / w, 0.33])
            cb = fig.colorbar(cs, cax=cax)
            cb.set_label(label, fontsize=7)
            cb.ax.tick_params(labelsize=7)
    _masked_note(fig, maps)
    fig.suptitle(f"{manipulator}: workspace slice {first.axis} = {first.value:g} mm", fontsize=10)
    return _save(fig, path)


def share_plot(manipulator: str, link_model: str, shares: Mapping, path: Path) -> Path:
    """Stacked horizontal bars: per posture, the share of each spring (chains summed) in ``wᵀ t``.

    Parameters
    ----------
    shares
        ``posture -> {spring label: share}`` (fractions; they sum to 1 per posture).
    """
    postures = list(shares)
    springs = list(dict.fromkeys(s for d in shares.values() for s in d))
    fig = new_figure(7.0, 0.45 * len(postures) + 1.4)
    ax = fig.subplots()
    left = np.zeros(len(postures))
    y = np.arange(len(postures))
    for s in springs:
        v = np.array([100 * shares[p].get(s, 0.0) for p in postures])
        ax.barh(y, v, left=left, label=s)
        left = left + v
    ax.set_yticks(y, postures, fontsize=8)
    ax.set_ylabel("posture (platform point, mm: see the tables)", fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("share of the load's work wᵀt, per cent", fontsize=8)
    ax.set_xlim(0, max(100.0, float(left.max()) if left.size else 100.0))
    ax.legend(fontsize=7, ncol=len(springs), loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    ax.set_title(f"{manipulator} with {link_model} links: which spring deflects", fontsize=9, pad=18)
    return _save(fig, path, tight=True)


def plot_jobs(result) -> list[Plot]:
    """Every plot of a study result, in the reports' order (nothing drawn yet)."""
    jobs: list[Plot] = []
    for link, comps in result.comparisons.items():
        if not comps:
            continue
        jobs.append(Plot(Figure(f"link_{link}_errors.png", f"Link {link}: model vs FEA",
                                "Element-wise error (C_model − C_fea)_ij / √(C_fea,ii C_fea,jj), per cent.", "links"),
                         link_heatmap, (link, dict(comps))))
    for manip, per_model in result.workspace.items():
        diag = {m: maps["diagonal"] for m, maps in per_model.items() if "diagonal" in maps}
        if diag:
            mtype = result.study.manipulators[manip].type
            ref = (result.study.reference or {}).get("values", {}).get(mtype)
            stat = table_statistic(result.study.reference or {})
            solid, dashed = (("Diagonal entry (= mean principal compliance on this line)", "largest principal")
                             if stat == "diagonal" else ("Largest principal", "diagonal entry"))
            fig = Figure(f"{manip}_diagonal.png", f"{manip}: along the workspace diagonal",
                         f"{solid} translational and rotational compliance of C_m, per link model (solid; "
                         f"the table's statistic); {dashed} dashed.", "workspace")
            jobs.append(Plot(fig, diagonal_plot, (manip, diag),
                             {"postures": result.study.postures, "reference": ref, "statistic": stat}))
        sl = {m: maps["slice"] for m, maps in per_model.items() if "slice" in maps}
        if sl:
            jobs.append(Plot(Figure(f"{manip}_slice.png", f"{manip}: workspace slice",
                                    "Largest principal translational (top) and rotational (bottom) compliance over "
                                    "a plane slice, log10, per link model; blank: outside the workspace.",
                                    "workspace"),
                             slice_plot, (manip, sl)))
    if result.study.wrench is not None:
        for manip, per_model in result.assembly.items():
            if not per_model:
                continue
            lm, shares = share_table(result, manip)
            if shares:
                jobs.append(Plot(Figure(share_plot_file(manip), f"{manip}: spring shares under the load",
                                        f"Share of each virtual spring (summed over the chains) in the work wᵀt of "
                                        f"the study's load, {lm} links, per posture.", "deflection"),
                                 share_plot, (manip, lm, shares)))
    return jobs + picture_jobs(result)


#: Relative drawing cost of a plot by its group (measured: a link picture ~1 s, a heat map ~0.4 s):
#: on a cluster the costly ones are submitted first, so the last task to finish is a short one.
_COST = {"pictures-links": 3, "pictures-machines": 3, "workspace": 2}


def draw_all(result, out_dir: Path, *, client=None, progress=None) -> list[Figure]:
    """Draw every plot of a study result into ``out_dir``; return the figures drawn.

    Parameters
    ----------
    client
        A :class:`distributed.Client` (:mod:`linkfea.cluster`): the plots are drawn on its workers,
        costliest first, and their PNG bytes written here (the folder need not be shared); ``None``:
        drawn in this process, one after another.
    progress
        ``progress(stage, fraction)``.
    """
    out_dir = Path(out_dir)
    jobs = plot_jobs(result)
    if client is None:
        for i, job in enumerate(jobs):
            if progress is not None:
                progress(f"plot {job.figure.file}", i / max(len(jobs), 1))
            job(out_dir / job.figure.file)
    else:
        order = sorted(range(len(jobs)), key=lambda i: -_COST.get(jobs[i].figure.group, 1))
        pngs = map_ordered(client, png_bytes, [(jobs[i],) for i in order], name="plots", progress=progress)
        for i, data in zip(order, pngs):
            (out_dir / jobs[i].figure.file).write_bytes(data)
    logger.info("drew %d plots into %s", len(jobs), out_dir)
    return [job.figure for job in jobs]
