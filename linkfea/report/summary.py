"""The report's opening summary: what a designer needs in ten seconds, each figure linked to its table.

:func:`compute` reads a :class:`linkfea.pipeline.StudyResult` once into a frozen
:class:`StudySummary`; :func:`section` prints it first in the report and :func:`workspace_table`
prints its workspace extremes in the detailed section, so the summary and the tables show the same
numbers (computed once, printed twice).  Every figure is a link ``[value](#anchor)`` to the
detailed table it comes from (an ``id`` in HTML, an ``<a id>`` in Markdown).

Per machine (for its representative link model, FEA links when present): the largest principal
translational and rotational compliance over the study's postures (and where), the worst over each
workspace map (and where), and the largest platform deflection under the study's load.  Per link:
whether the single beam or the multi-beam model is within :data:`ACCURACY` of FEA (headline
accuracy).  Flags: a fit residual above :data:`FIT_RESIDUAL_FLAG`, a singular or ill-conditioned
posture, a map whose compliance varies more than :data:`MAP_RANGE_FLAG` times (nearing a
singularity) or with unreachable points, a calibrated parameter named in the study's notes, and the
warnings met while computing.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .blocks import (ANCHOR_LINKS, ANCHOR_WARNINGS, ANCHOR_WORKSPACE, Heading, Paragraph, Table, anchor_deflection,
                     anchor_manipulator, anchor_picture, fmt, pct)
from .deflection import representative_model

#: A link model is "good enough" when its headline accuracy against FEA is within this fraction.
ACCURACY = 0.10
#: A link's rigid-motion fit residual (relative RMS) above this is flagged.
FIT_RESIDUAL_FLAG = 0.02
#: A workspace map whose largest translational compliance varies by more than this factor is flagged.
MAP_RANGE_FLAG = 10.0
#: A posture with a stiffness condition number above this is flagged.
CONDITION_FLAG = 1e8

@dataclass(frozen=True)
class MapExtreme:
    """The worst (largest) principal compliances over one workspace map."""

    kind: str
    translational: float          # mm/N
    translational_at: tuple       # (3,) mm
    rotational: float             # rad/(N·mm)
    rotational_at: tuple
    range_factor: float           # max / min of the largest translational compliance over reachable points
    unreachable: int
    points: int
    masked: int = 0               # reachable points at or near a singularity (drawn blank, not in the extremes)


@dataclass(frozen=True)
class MachineFigures:
    """Headline figures of one manipulator with one link model."""

    manipulator: str
    type: str
    link_model: str
    translational: float          # largest principal translational compliance over the postures, mm/N
    translational_posture: str
    rotational: float             # rad/(N·mm)
    rotational_posture: str
    maps: tuple                   # MapExtreme per map kind
    deflection: float | None      # largest |d| (translation) under the study's load, mm
    deflection_posture: str | None


@dataclass(frozen=True)
class LinkVerdict:
    """A link's beam models against FEA: ``headlines`` ``((model, headline accuracy), ...)``."""

    link: str
    headlines: tuple
    good: tuple                   # models within ACCURACY


@dataclass(frozen=True)
class StudySummary:
    machines: tuple               # MachineFigures
    links: tuple                  # LinkVerdict
    flags: tuple                  # str (Markdown-lite, with links)
    accuracy: float = ACCURACY


def _fmt(x):
    return fmt(x)


def _pct(x):
    return pct(x)


def _pt(p) -> str:
    return "(" + ", ".join(f"{v:g}" for v in p) + ") mm"


def compute(result) -> StudySummary:
    """The summary record of a study result (pure; no formatting)."""
    st = result.study
    machines = []
    flags = []
    for mn, per in result.assembly.items():
        if not per:
            continue
        lm = representative_model(per)
        pp = per[lm]
        tp = max(pp, key=lambda p: pp[p].principal.translational[-1])
        rp = max(pp, key=lambda p: pp[p].principal.rotational[-1])
        maps = []
        for kind, wm in (result.workspace.get(mn, {}).get(lm, {}) or {}).items():
            masked = np.asarray(wm.masked, bool)
            ok = np.asarray(wm.valid, bool) & ~masked & np.isfinite(wm.translational[:, -1])
            if not ok.any():
                if masked.any():
                    flags.append(_masked_flag(mn, kind, int(masked.sum()), int(len(masked))))
                continue
            t = np.where(ok, wm.translational[:, -1], -np.inf)
            r = np.where(ok, wm.rotational[:, -1], -np.inf)
            it, ir = int(np.argmax(t)), int(np.argmax(r))
            tmin = float(np.min(wm.translational[ok, -1]))
            maps.append(MapExtreme(kind, float(t[it]), tuple(map(float, wm.points[it])), float(r[ir]),
                                   tuple(map(float, wm.points[ir])), float(t[it] / tmin) if tmin > 0 else np.inf,
                                   int((~np.asarray(wm.valid, bool)).sum()), int(len(ok)), int(masked.sum())))
        dfl = [(float(np.linalg.norm(np.asarray(pr.deflection)[:3])), pn) for pn, pr in pp.items()
               if pr.deflection is not None]
        d, dp = max(dfl) if dfl else (None, None)
        machines.append(MachineFigures(mn, st.manipulators[mn].type, lm, float(pp[tp].principal.translational[-1]), tp,
                                       float(pp[rp].principal.rotational[-1]), rp, tuple(maps), d, dp))
        # flags of this machine
        for lmx, per_p in per.items():
            for pn, pr in per_p.items():
                inf = bool(np.isposinf(pr.principal.translational).any() or np.isposinf(pr.principal.rotational).any())
                if inf or pr.singular or pr.rank < 6 or (np.isfinite(pr.condition) and pr.condition > CONDITION_FLAG):
                    what = ("a singular posture: the compliance is unbounded (∞) along an unresisted direction"
                            if inf or pr.rank < 6 else "a near-singular posture")
                    flags.append(f"**{mn}** with {lmx} links at {pn}: stiffness rank {pr.rank}, condition "
                                 f"{_fmt(pr.condition)} — {what} ([table](#{anchor_manipulator(mn)})).")
        for m in maps:
            if m.range_factor > MAP_RANGE_FLAG:
                flags.append(f"**{mn}**: over the {m.kind} map the largest translational compliance varies "
                             f"×{m.range_factor:.0f}, rising to [{_fmt(m.translational)}](#{ANCHOR_WORKSPACE}) mm/N at "
                             f"{_pt(m.translational_at)} — a sign of a nearby singularity.")
            if m.masked:
                flags.append(_masked_flag(mn, m.kind, m.masked, m.points))
            if m.unreachable:
                flags.append(f"**{mn}**: {m.unreachable} of {m.points} points of the {m.kind} map are outside "
                             f"the workspace ([table](#{ANCHOR_WORKSPACE})).")
        k = st.manipulators[mn].table.get("actuator_stiffness") if hasattr(st.manipulators[mn], "table") else None
        if k is not None and any(re.search(r"calibrat", n, re.I) and re.search(r"K_act|actuator", n) for n in st.notes):
            unit = "N·mm/rad" if st.manipulators[mn].type == "delta" else "N/mm"
            flags.append(f"**{mn}**: the actuator stiffness K_act = {float(k):g} {unit} is a calibrated parameter "
                         "(study notes), not a measured one.")
    links = []
    for ln, per in result.comparisons.items():
        hl = tuple((m, float(c.headline)) for m, c in per.items())
        links.append(LinkVerdict(ln, hl, tuple(m for m, h in hl if h <= ACCURACY)))
        fea = result.links.get(ln, {}).get("fea")
        q = dict((fea.provenance.get("quality") or {}) if fea is not None else {})
        res = q.get("fit_residual")
        if res is not None and res > FIT_RESIDUAL_FLAG:
            flags.append(f"**{ln}**: the FEA rigid-motion fit residual is {_pct(res)} (above "
                         f"{_pct(FIT_RESIDUAL_FLAG)}): the reference body does not move rigidly; its compliance "
                         f"is uncertain by about that much.")
    warned = list(result.provenance.get("warnings") or [])
    if warned:
        flags.append(f"{len(warned)} warning(s) met while computing: see [Warnings](#{ANCHOR_WARNINGS}).")
    return StudySummary(tuple(machines), tuple(links), tuple(dict.fromkeys(flags)))


def _masked_flag(mn: str, kind: str, n: int, points: int) -> str:
    return (f"**{mn}**: {n} of {points} points of the {kind} map are at or near a singularity (unbounded or "
            f"ill-conditioned compliance): drawn blank in the plots and left out of the extremes "
            f"([table](#{ANCHOR_WORKSPACE})).")


def _model_name(m: str) -> str:
    return {"beam": "single beam", "beam_euler": "single beam (Euler-Bernoulli)", "multibeam": "multi-beam"}.get(m, m)


def section(s: StudySummary, result, figures=()) -> list:
    """The summary's blocks (printed first in the report)."""
    out: list = [Heading(2, "Summary", anchor="summary")]
    has_load = result.study.wrench is not None
    if s.machines:
        any_maps = any(mf.maps for mf in s.machines)
        header = ["machine", "link model", "max translational mm/N (posture)", "max rotational rad/(N·mm) (posture)"]
        if any_maps:
            header += ["worst translational over the maps mm/N (map)", "worst rotational over the maps rad/(N·mm) (map)"]
        if has_load:
            header.append("largest deflection under the load mm (posture)")
        rows = []
        for mf in s.machines:
            am = anchor_manipulator(mf.manipulator)
            row = [mf.manipulator, mf.link_model,
                   f"[{_fmt(mf.translational)}](#{am}) ({mf.translational_posture})",
                   f"[{_fmt(mf.rotational)}](#{am}) ({mf.rotational_posture})"]
            if any_maps:
                if mf.maps:
                    mt = max(mf.maps, key=lambda m: m.translational)
                    mr = max(mf.maps, key=lambda m: m.rotational)
                    row += [f"[{_fmt(mt.translational)}](#{ANCHOR_WORKSPACE}) ({mt.kind})",
                            f"[{_fmt(mr.rotational)}](#{ANCHOR_WORKSPACE}) ({mr.kind})"]
                else:
                    row += ["—", "—"]
            if has_load:
                row.append("—" if mf.deflection is None else
                           f"[{_fmt(mf.deflection)}](#{anchor_deflection(mf.manipulator)}) ({mf.deflection_posture})")
            rows.append(tuple(row))
        out.append(Table(tuple(header), tuple(rows), "Headline stiffness figures per machine (smaller is stiffer); "
                         "each figure links to its detailed table"))
        t = min(s.machines, key=lambda m: m.translational)
        r = min(s.machines, key=lambda m: m.rotational)
        out.append(Paragraph(f"Stiffest in translation at the study's postures: **{t.manipulator}** "
                             f"({_fmt(t.translational)} mm/N at worst); in rotation: **{r.manipulator}** "
                             f"({_fmt(r.rotational)} rad/(N·mm) at worst)."))
    if s.links:
        out.append(Paragraph(f"**Link models** (headline accuracy against FEA, the worst relative compliance error "
                             f"over all load directions; good enough = within {_pct(s.accuracy)}):"))
        for lv in s.links:
            parts = [f"the {_model_name(m)} [{_pct(h)}](#{ANCHOR_LINKS})" for m, h in lv.headlines]
            if lv.good:
                verdict = " and ".join(_model_name(m) for m in lv.good) + f" within {_pct(s.accuracy)}: usable in place of FEA"
            else:
                verdict = f"neither within {_pct(s.accuracy)}: use the FEA model for this link"
            out.append(Paragraph(f"• **{lv.link}**: " + ", ".join(parts) + f" — {verdict}."))
    out.append(Paragraph("**Flags**" + (":" if s.flags else ": none.")))
    out += [Paragraph("• " + f) for f in s.flags]
    out.append(Paragraph("FEA discretisation uncertainty is not estimated by a study run (no mesh-refinement "
                         "sequence); the link stage's quality figures are in the Provenance section."))
    pics = [f for f in figures if getattr(f, "group", "").startswith("pictures")]
    if pics:
        out.append(Paragraph("Pictures: " + ", ".join(f"[{f.title.split(':')[0]}](#{anchor_picture(f.file)})"
                                                      for f in pics) + "."))
    return out


def workspace_table(s: StudySummary) -> list:
    """The detailed table of the workspace extremes (the summary's map figures), anchored."""
    rows = []
    for mf in s.machines:
        for m in mf.maps:
            rows.append((mf.manipulator, mf.link_model, m.kind, _fmt(m.translational), _pt(m.translational_at),
                         _fmt(m.rotational), _pt(m.rotational_at), f"×{m.range_factor:.1f}",
                         f"{m.points - m.unreachable} / {m.points}", str(m.masked)))
    if not rows:
        return []
    return [Paragraph("Worst (largest) principal compliances over each map for the summary's link model, where "
                      "they occur, how much the largest translational compliance varies over the map "
                      "(max/min), how many points are inside the workspace, and how many of them are at or near a singularity "
                      "(masked: drawn blank, left out of the extremes)."),
            Table(("machine", "link model", "map", "worst translational mm/N", "at", "worst rotational rad/(N·mm)",
                   "at", "variation", "reachable", "near a singularity"), tuple(rows), "Workspace extremes", anchor=ANCHOR_WORKSPACE)]
