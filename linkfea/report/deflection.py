"""The report's section "Deflection under the study's load" (when the study has a ``[load] wrench``).

Per manipulator: the platform deflection ``t = C_m w`` at each posture and link model, and for
one representative link model (``fea`` if the machine has it) per posture and chain which
virtual spring takes the deflection — the designer's information after eq. 9 of the paper.

The *share* of a spring is its part of the work of the load, ``wᵀ t``; the pipeline computes it
(:func:`linkfea.pipeline.shares.spring_shares`, held in ``PostureResult.shares``) and this module
only formats it.
"""

from __future__ import annotations

import logging

import numpy as np

from .blocks import Heading as H
from .blocks import Image as I  # noqa: E741
from .blocks import Paragraph as P
from .blocks import Table as T
from .blocks import anchor_deflection, fmt, pct

logger = logging.getLogger(__name__)


def representative_model(per_model) -> str:
    """The link model whose chains the report details: ``fea`` if present, else the first."""
    return "fea" if "fea" in per_model else next(iter(per_model))


def _largest(comps: dict, unit: str):
    vals = [(c, v) for c, (v, u) in comps.items() if u == unit]
    return max(vals, key=lambda cv: abs(cv[1])) if vals else None


def _spring_cell(comps: dict, share: float | None, fmt, pct) -> str:
    parts = []
    for unit in ("mm", "rad"):
        cv = _largest(comps, unit)
        if cv is not None:
            c, v = cv
            parts.append(f"{c + ' ' if c != 'q' else ''}{fmt(v)} {unit}")
    cell = ", ".join(parts) or "—"
    return cell if share is None else f"{cell} ({pct(share)})"


def _passive_cell(motions, fmt) -> str:
    rad = all(u == "rad" for _, u in motions.values())
    parts = []
    for lab, (v, u) in motions.items():
        name = lab[:-2] if lab.endswith(":q") else lab
        parts.append(f"{name} {fmt(v)}" + ("" if rad else (f" {u}" if u in ("rad", "mm") else f" ({u})")))
    return (", ".join(parts) + (" rad" if rad else "")) if parts else "—"


def _chain_label(names: list[str]) -> str:
    """``"puu chain x, y, z"`` for chains whose rows are identical."""
    if len(names) == 1:
        return names[0]
    heads = {n.rpartition(" ")[0] for n in names}
    if len(heads) == 1 and heads != {""}:
        return f"{heads.pop()} {', '.join(n.rpartition(' ')[2] for n in names)}"
    return ", ".join(names)


def section(result, figures=()) -> list:
    """The section's blocks (``[]`` when the study has no wrench); ``figures`` as from :func:`~.plots.draw_all`."""
    w = result.study.wrench
    if w is None:
        return []
    w = np.asarray(w, float)
    out = [H(2, "Deflection under the study's load"),
           P(f"Load w = [{', '.join(f'{v:g}' for v in w)}] (Fx, Fy, Fz in N; Mx, My, Mz in N·mm), world frame, "
             "about the platform point. Deflection t = C_m w: dx, dy, dz in mm, rx, ry, rz in rad; "
             "|d| is the translation's length"
             + (", 'along F' its component along the force, wᵀt/|F| for a pure force." if np.any(w[:3]) else "."))]
    unit_f = w[:3] / np.linalg.norm(w[:3]) if np.any(w[:3]) else None
    for mn, per in result.assembly.items():
        rows = []
        for lm, per_p in per.items():
            for pn, pr in per_p.items():
                if pr.deflection is None:
                    continue
                d = np.asarray(pr.deflection, float)
                along = () if unit_f is None else (fmt(d[:3] @ unit_f),)
                rows.append((lm, pn, *[fmt(v) for v in d[:3]], fmt(np.linalg.norm(d[:3])), *along,
                             *[fmt(v) for v in d[3:]]))
        if rows:
            out.append(T(("link model", "posture", "dx mm", "dy mm", "dz mm", "|d| mm",
                          *(() if unit_f is None else ("along F mm",)), "rx rad", "ry rad", "rz rad"),
                         tuple(rows), f"{mn}: platform deflection", anchor=anchor_deflection(mn)))
    out.append(P("Per chain, for one link model per machine (FEA links if present): the largest component "
                 "of each virtual spring's deflection, in the spring's local frame (actuator: its joint "
                 "coordinate; links: the link frame), with the spring's share of the work wᵀt of the load "
                 "(Δθᵀ K Δθ / wᵀt; for a pure force, its share of the deflection along the force), and the "
                 "passive-joint motions. Springs without a stiffness known to the report (a parallelogram's "
                 "equivalent spring) take the chain's remainder. Springs: act = actuator, foot and leg = those "
                 "links, plg = a parallelogram's equivalent spring; passive joints: free0 is the coordinate of a "
                 "parallelogram's free direction (a unit twist), the others joint angles (rad) or slides (mm). "
                 "Chains loaded alike share one row (the shares are per chain)."))
    for mn, per in result.assembly.items():
        if not per:
            continue
        lm = representative_model(per)
        per_p = {pn: pr for pn, pr in per[lm].items() if pr.shares is not None}
        if not per_p:
            continue
        springs: list[str] = []
        for pr in per_p.values():
            for ch in pr.chains:
                springs += [s for s in ch.spring_groups() if s not in springs]
        merged: list = []
        for pn, pr in per_p.items():
            for ch in pr.chains:
                g = ch.spring_groups()
                shares = pr.shares.chain_fractions(ch.name)
                cells = (*[_spring_cell(g[s], shares.get(s), fmt, pct) if s in g else "—" for s in springs],
                         _passive_cell(ch.passive_motions, fmt))
                same = next((r for r in merged if r[0] == pn and r[2] == cells), None)
                if same is None:
                    merged.append([pn, [ch.name], cells])
                else:  # chains loaded alike (symmetric posture and load): one row
                    same[1].append(ch.name)
        rows = [(pn, _chain_label(names), *cells) for pn, names, cells in merged]
        out.append(T(("posture", "chain", *springs, "passive joints"), tuple(rows),
                     f"{mn} with {lm} links: spring deflections (share of wᵀt) and passive motions"))
        out += [I(f.file, f.title, f.caption) for f in figures
                if getattr(f, "group", "") == "deflection" and f.file == share_plot_file(mn)]
    return out


def share_plot_file(manipulator: str) -> str:
    return f"{manipulator}_spring_shares.png"


def share_table(result, manipulator: str) -> tuple[str, dict[str, dict[str, float]]]:
    """``(link_model, {posture: {spring: share of wᵀt}})`` of the representative link model (chains summed)."""
    per = result.assembly[manipulator]
    lm = representative_model(per)
    out = {}
    for pn, pr in per[lm].items():
        if pr.shares is not None:
            out[pn] = pr.shares.fractions()
    return lm, out
