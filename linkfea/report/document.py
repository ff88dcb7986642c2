"""The report's document: :func:`build_document` turns a :class:`linkfea.pipeline.StudyResult` (and the
plots drawn by :mod:`.plots`) into the blocks of :mod:`.blocks`.  It formats what the pipeline
computed; it computes nothing but ratios of the figures it prints."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..conventions import principal_compliances
from .deflection import section as deflection_section
from .blocks import Heading, Image, Paragraph, Table, fmt, pct
from .jsonout import HEADLINE_DEFINITION  # noqa: F401  (the JSON's definition of the headline)
from .jsonout import fea_uncertainty, uncertainty_not_small
from . import summary


HEADLINE_TEXT = (
    "**Headline accuracy** of a link model: the worst relative error of its compliance over all "
    "load directions, max_w |wᵀ(C_model − C_fea)w| / (wᵀ C_fea w) = max_i |λ_i − 1| with λ_i the "
    "generalised eigenvalues of (C_model, C_fea). It does not depend on units, on the reference point "
    "or on the frame, and it bounds the relative error of every diagonal entry and of every principal "
    "compliance (Courant–Fischer). Principal compliances are the eigenvalues of the translational "
    "(mm/N) and rotational (rad/(N·mm)) 3×3 blocks of C in the link frame."
)

TABLE1_TEXT = (
    "The paper's Table I labels its columns as stiffness (N/mm, N·mm/rad) but lists compliances "
    "(mm/N, rad/(N·mm)). Computed values are the statistic the table lists (data/reference/table1.toml "
    "[meta] statistic: 'diagonal' = the diagonal entry C_xx = C_yy = C_zz of the translational or "
    "rotational 3×3 block of C_m at these diagonal postures, 'max' = its largest eigenvalue), × computed / "
    "paper; in brackets the other statistic and its ratio. Why the diagonal reading: "
    "pipelines/table1_calibration.toml and README."
)

_STAT_NAMES = {"diagonal": "Diagonal entries", "max": "Largest principal compliances"}


FEA_UNCERTAINTY_TEXT = (
    "**FEA uncertainty**: the estimated discretisation error of the FEA compliance itself, as the same "
    "headline figure (worst relative error over all load directions), from a ladder of three or more meshes "
    "(Richardson extrapolation with a safety factor, docs/error-estimates.md); '—' when the study did not ask "
    "for it (`[fea] tolerance` or `[fea] estimate = true`). A comparison is flagged (⚠) when the FEA "
    "uncertainty exceeds a fifth of the model's error: that model error is then not resolved by the reference."
)


_TYPE_NAMES = {"puu": "3-PUU", "orthoglide": "3-PRPaR", "delta": "Delta 3-RRPaR"}


def _link_section(result) -> list:
    out: list = [Heading(2, "Links: single beam and multi-beam against FEA"), Paragraph(HEADLINE_TEXT)]
    rows = []
    any_unc = False
    for ln, per in result.comparisons.items():
        unc = fea_uncertainty(result, ln)
        any_unc = any_unc or unc is not None
        for m, c in per.items():
            flag = "⚠ not small" if uncertainty_not_small(unc, c.headline) else ""
            rows.append((ln, m, pct(c.headline), _pct_fine(unc) + (f" {flag}" if flag else ""),
                         pct(c.worst_principal), pct(c.worst_diagonal),
                         f"{c.generalised[0]:.3f} … {c.generalised[-1]:.3f}"))
    if rows:
        out.append(Table(("link", "model", "headline accuracy", "FEA uncertainty", "worst principal error",
                          "worst diagonal error", "λ range"), tuple(rows), "Link models vs FEA",
                         anchor=summary.ANCHOR_LINKS))
        if any_unc:
            out.append(Paragraph(FEA_UNCERTAINTY_TEXT))
        out.append(Paragraph("For comparison, the paper (section III.C) reports an accuracy of about 50 % for a "
                             "single beam and 30 % for four beams on the Orthoglide foot, without defining the "
                             "figure; λ range < 1 … > 1 means the model is stiffer in some load directions and "
                             "softer in others."))
    for ln, per in result.links.items():
        prow = []
        for m, r in per.items():
            p = principal_compliances(r.compliance)
            prow.append((m, *[fmt(v) for v in p.translational], *[fmt(v) for v in p.rotational]))
        out.append(Table(("model", "t1 mm/N", "t2", "t3", "r1 rad/(N·mm)", "r2", "r3"), tuple(prow),
                         f"Principal compliances of link {ln}"))
    return out


def _pct_fine(x) -> str:
    """A small fraction as per cent with two significant digits; ``—`` for missing."""
    if x is None or not np.isfinite(x):
        return "—"
    return f"{100 * float(x):.2g} %"


def _table1_section(result) -> list:
    rows_by = {}
    for r in result.reference_rows:
        rows_by.setdefault((r.manipulator, r.link_model), {})[(r.posture, r.quantity)] = r
    if not rows_by:
        return []
    postures = list(dict.fromkeys(r.posture for r in result.reference_rows))
    header = ["manipulator", "link model"]
    for p in postures:
        header += [f"{p} k_tran mm/N", f"{p} k_rot rad/(N·mm)"]
    rows = []
    papers = {}
    unc = (getattr(result, "fea_uncertainty", None) or {}).get("values", {})
    for (mn, lm), d in rows_by.items():
        row = [mn, lm]
        for p in postures:
            for q in ("translational", "rotational"):
                r = d.get((p, q))
                u = unc.get(mn, {}).get(p, {}).get(q) if lm == "fea" else None
                row.append("—" if r is None else f"{fmt(r.computed)} (×{r.ratio:.2f})"
                           + ("" if u is None else f" ±{_pct_fine(u)}")
                           + f" [{r.statistic == 'max' and 'diag' or 'max'}: {fmt(r.other)} ×{r.other_ratio:.2f}]")
                if r is not None:
                    papers.setdefault(mn, {})[(p, q)] = r.paper
        rows.append(tuple(row))
    for mn, d in papers.items():
        row = [f"paper: {_TYPE_NAMES.get(result.study.manipulators[mn].type, mn)}", "FEA (paper)"]
        for p in postures:
            for q in ("translational", "rotational"):
                row.append(fmt(d.get((p, q))))
        rows.append(tuple(row))
    out = [Heading(2, "Manipulators: the paper's Table I"), Paragraph(TABLE1_TEXT),
           Table(tuple(header), tuple(rows), f"{_STAT_NAMES[result.reference_rows[0].statistic]} of C_m "
                                             "(× computed / paper) [the other statistic]")]
    if unc:
        links = ", ".join(result.fea_uncertainty.get("links", []))
        out.append(Paragraph(
            "± figures: FEA uncertainty of C_m propagated from the links' estimates (" + links + "): the "
            "manipulators are assembled again with every such link's compliance moved by its estimated "
            "discretisation error (C + E, in the direction of convergence), and the relative change of the "
            "largest principal compliance is shown — a bound by re-assembly, not a first-order formula."))
    if result.ratios:
        ps = list(dict.fromkeys(r.posture for r in result.ratios))
        by = {}
        paper = {}
        for r in result.ratios:
            by.setdefault((r.puu, r.prpar, r.link_model), {})[r.posture] = r.ratio
            paper[r.posture] = r.paper
        rrows = [(f"{a} / {b}", lm, *[f"{d.get(p, float('nan')):.1f}" for p in ps]) for (a, b, lm), d in by.items()]
        rrows.append(("paper", "FEA", *[("—" if paper.get(p) is None else f"{paper[p]:.1f}") for p in ps]))
        out += [Heading(3, "Rotational compliance ratio 3-PUU / 3-PRPaR"),
                Paragraph(f"Ratio of the rotational compliances ({result.reference_rows[0].statistic} statistic "
                          "of the 3×3 block, as Table I); the paper finds about 10."),
                Table(("machines", "link model", *ps), tuple(rrows))]
        out += _translational_pairs(result, ps)
    return out


def _translational_pairs(result, postures) -> list:
    """Relative difference of the translational compliance of each 3-PUU / 3-PRPaR pair."""
    rows = []
    seen = set()
    for r in result.ratios:
        key = (r.puu, r.prpar, r.link_model)
        if key in seen:
            continue
        seen.add(key)
        a, b = result.assembly[r.puu][r.link_model], result.assembly[r.prpar][r.link_model]
        cells = []
        for p in postures:
            if p in a and p in b:
                ta, tb = a[p].principal.largest_translational, b[p].principal.largest_translational
                cells.append(f"{(ta - tb) / tb:+.2e}")
            else:
                cells.append("—")
        rows.append((f"{r.puu} vs {r.prpar}", r.link_model, *cells))
    if not rows:
        return []
    return [Heading(3, "Translational compliance 3-PUU vs 3-PRPaR"),
            Paragraph("Relative difference (PUU − PRPaR)/PRPaR of the largest principal translational "
                      "compliance. At Q0 every leg is parallel to its actuator and passes through the platform "
                      "point, so a force is carried axially through one chain (actuator, foot, leg) in both "
                      "machines; they differ only by the limb's vs the two bars' axial compliance and by the "
                      "links' force–rotation couplings (the paper finds them equal)."),
            Table(("machines", "link model", *postures), tuple(rows))]


def _manipulator_section(result) -> list:
    out: list = [Heading(2, "Manipulators: principal compliances at each posture")]
    for mn, per in result.assembly.items():
        entry = result.study.manipulators[mn]
        rows = []
        for lm, per_p in per.items():
            for pn, pr in per_p.items():
                p = pr.principal
                rows.append((lm, pn, *[fmt(v) for v in p.translational], *[fmt(v) for v in p.rotational],
                             str(pr.rank), fmt(pr.condition, 2)))
        out.append(Table(("link model", "posture", "t1 mm/N", "t2", "t3", "r1 rad/(N·mm)", "r2", "r3", "rank",
                          "cond"), tuple(rows),
                         f"{mn} ({'; '.join([entry.type, *(f'{r} = {ln}' for r, ln in entry.links.items())])})",
                         anchor=summary.anchor_manipulator(mn)))
    return out


def _provenance_section(result) -> list:
    prov = result.provenance
    out: list = [Heading(2, "Provenance")]
    vers = prov.get("versions", {})
    if vers:
        out.append(Table(("package", "version"), tuple((k, str(v)) for k, v in vers.items()), "Versions"))
    rows = []
    for ln, per in result.links.items():
        for m, r in per.items():
            pv = r.provenance
            mesh = pv.get("mesh") or {}
            rows.append((ln, m, str(pv.get("cache_key", "—"))[:16], str(pv.get("cached", "—")),
                         str(mesh.get("dofs", "—")), f"{pv.get('seconds', float('nan')):.2f}"))
    if rows:
        out.append(Table(("link", "model", "cache key", "from cache", "mesh DOFs", "seconds"), tuple(rows),
                         "Link models"))
    tm = prov.get("timings", {})
    if tm:
        out.append(Table(("stage", "seconds"), tuple((k, f"{v:.2f}") for k, v in tm.items()), "Timings"))
    misc = {k: v for k, v in prov.items()
            if k not in ("versions", "timings", "warnings") and not isinstance(v, (dict, list))}
    if misc:
        out.append(Table(("item", "value"), tuple((k, str(v)) for k, v in misc.items())))
    return out


def _pictures(figures, group: str, title: str) -> list:
    pics = [f for f in figures if getattr(f, "group", "") == group]
    if not pics:
        return []
    return [Heading(2, title)] + [Image(f.file, f.title, f.caption, anchor=summary.anchor_picture(f.file))
                                  for f in pics]


def build_document(result, figures: Sequence = ()) -> list:
    """The report's blocks, in order."""
    st = result.study
    doc: list = [Heading(1, st.title),
                 Paragraph(f"Study `{st.name}` from `{st.source}`. Units: mm, N, rad. Frames: link frame at "
                           "the far joint centre, x along the link; manipulator compliances in the world "
                           "frame about the platform reference point.")]
    record = summary.compute(result)          # the summary's figures, computed once, printed twice
    doc += summary.section(record, result, figures)
    if st.notes:
        doc.append(Heading(2, "Assumptions"))
        doc += [Paragraph("• " + n) for n in st.notes]
    doc += _link_section(result)
    doc += [Image(f.file, f.title, f.caption) for f in figures if f.group == "links"]
    doc += _pictures(figures, "pictures-links", "Links: FEA meshes and deformed shapes")
    doc += _table1_section(result)
    doc += _manipulator_section(result)
    doc += _pictures(figures, "pictures-machines", "Machines at the study's postures")
    doc += deflection_section(result, figures)
    ws = [f for f in figures if f.group == "workspace"]
    extremes = summary.workspace_table(record)
    if ws or extremes:
        doc.append(Heading(2, "Workspace"))
        doc += extremes
        doc += [Image(f.file, f.title, f.caption) for f in ws]
    warned = result.provenance.get("warnings") or []
    if warned:
        doc.append(Heading(2, "Warnings", anchor=summary.ANCHOR_WARNINGS))
        doc.append(Paragraph("Suspicious-but-usable results met while computing (each once):"))
        doc += [Paragraph("• " + w) for w in warned]
    doc += _provenance_section(result)
    return doc
