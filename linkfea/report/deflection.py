"""The report's section "Deflection under the study's load" (when the study has a ``[load] wrench``).

Per manipulator: the platform deflection ``t = C_m w`` at each posture and link model, and for
one representative link model (``fea`` if the machine has it) per posture and chain which
virtual spring takes the deflection — the designer's information after eq. 9 of the paper.

The *share* of a spring is its part of the work of the load, ``wᵀ t``.  For one chain ``i``
carrying the wrench ``w_i`` (``Σ_i w_i = w``), ``t = J_θ Δθ + J_q Δq``, ``J_qᵀ w_i = 0`` (passive
joints carry nothing) and ``J_θᵀ w_i = K_θ Δθ``, so ``w_iᵀ t = Σ_springs Δθ_sᵀ K_s Δθ_s``: the
work splits exactly into the springs' ``Δθᵀ K Δθ`` (twice their strain energies).  For a pure
force that is the split of the platform's deflection along the force, ``wᵀ t / |F|`` (mm).
``K_s`` is known to the report for the springs of a study link (its compliance in the link
frame, which is the spring's local frame) and for a 1-dof spring (an actuator's stiffness, or a
``type = "chains"`` joint's ``stiffness``); the remaining
springs of a chain (a parallelogram's equivalent spring) get the remainder ``w_iᵀ t − Σ known``.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass

import numpy as np

logger = logging.getLogger(__name__)

_SIX = ("dx", "dy", "dz", "rx", "ry", "rz")


@dataclass(frozen=True)
class SpringShares:
    """Work ``wᵀ t`` of the load split over the springs of a machine at one posture.

    Attributes
    ----------
    total
        ``wᵀ t``, N·mm.
    work
        ``{chain: {spring: Δθᵀ K Δθ}}``, N·mm (springs by label prefix: ``act``, ``foot``, ...;
        a remainder of several springs without a known stiffness is labelled ``"a + b"``).
    chain_work
        ``{chain: w_iᵀ t}``, N·mm.
    """

    total: float
    work: dict
    chain_work: dict

    def by_spring(self) -> dict[str, float]:
        """Work per spring label summed over the chains, N·mm, in first-met order."""
        out: dict[str, float] = {}
        for per in self.work.values():
            for k, v in per.items():
                out[k] = out.get(k, 0.0) + v
        return out


def _groups(spring_deflections) -> dict[str, dict[str, tuple]]:
    """``{"foot": {"dx": (value, unit), ...}, "act": {"q": ...}}`` from ``"foot:dx"`` labels."""
    out: dict[str, dict[str, tuple]] = {}
    for lab, vu in spring_deflections.items():
        pre, _, comp = lab.rpartition(":")
        out.setdefault(pre or lab, {})[comp] = vu
    return out


def _actuator_stiffness(entry) -> float | None:
    """A built-in type's actuator stiffness: the study's ``actuator_stiffness`` or the type's default."""
    k = entry.table.get("actuator_stiffness")
    if k is not None:
        return float(k)
    try:
        from ..assemble.manipulators import MANIPULATORS

        f = {f.name: f for f in dataclasses.fields(MANIPULATORS[entry.type])}["actuator_stiffness"]
        return float(f.default)
    except (KeyError, TypeError, ValueError):
        return None


def _joint_stiffness(entry, chain: str, joint: str) -> float | None:
    """Stiffness of a 1-dof spring ``joint``: a ``type = "chains"`` element's, else the actuator's."""
    if entry.chains is not None:
        for ch in entry.chains.chains:
            if ch.get("name") == chain:
                for el in ch.get("elements", ()):
                    if el.get("name") == joint and el.get("stiffness") is not None:
                        return float(el["stiffness"])
        return None
    return _actuator_stiffness(entry) if joint == "act" else None


def _link_compliance(result, link: str, model: str):
    per = result.links.get(link, {})
    r = per.get(model) or per.get("explicit") or (next(iter(per.values())) if len(per) == 1 else None)
    return None if r is None else np.asarray(r.compliance, float)


def spring_shares(result, manipulator: str, link_model: str, posture) -> SpringShares:
    """Split ``wᵀ t`` of :class:`~linkfea.pipeline.PostureResult` ``posture`` over its springs.

    Parameters
    ----------
    result
        The :class:`~linkfea.pipeline.StudyResult` (for the link compliances and actuator stiffness).
    manipulator, link_model
        Names of the machine and of the link model ``posture`` was assembled with.
    posture
        A posture result with ``wrench``, ``deflection`` and ``chains``.
    """
    entry = result.study.manipulators[manipulator]
    t = np.asarray(posture.deflection, float)
    work, chain_work = {}, {}
    for ch in posture.chains:
        cw = float(np.asarray(ch.wrench, float) @ t)
        known, unknown = {}, []
        for name, comps in _groups(ch.spring_deflections).items():
            link = entry.links.get(name) or entry.links.get(f"{ch.name}.{name}")  # built-in role; chains
            C = _link_compliance(result, link, link_model) if link else None
            k = _joint_stiffness(entry, ch.name, name) if len(comps) == 1 else None
            if C is not None and set(comps) == set(_SIX):
                d = np.array([comps[c][0] for c in _SIX])
                known[name] = float(d @ np.linalg.solve(C, d))
            elif k is not None:
                known[name] = k * float(next(iter(comps.values()))[0]) ** 2
            else:
                unknown.append(name)
        if unknown:
            known[" + ".join(unknown)] = cw - sum(known.values())
        work[ch.name] = known
        chain_work[ch.name] = cw
    return SpringShares(float(np.asarray(posture.wrench, float) @ t), work, chain_work)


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
    from . import Heading as H
    from . import Image as I  # noqa: E741
    from . import Paragraph as P
    from . import Table as T
    from . import fmt, pct
    from .summary import anchor_deflection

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
        per_p = {pn: pr for pn, pr in per[lm].items() if pr.deflection is not None and pr.chains}
        if not per_p:
            continue
        springs: list[str] = []
        for pr in per_p.values():
            for ch in pr.chains:
                springs += [s for s in _groups(ch.spring_deflections) if s not in springs]
        merged: list = []
        for pn, pr in per_p.items():
            sh = spring_shares(result, mn, lm, pr)
            for ch in pr.chains:
                g = _groups(ch.spring_deflections)
                shares = {}
                for k, v in sh.work[ch.name].items():
                    for s in k.split(" + "):
                        shares[s] = v / sh.total if (" + " not in k and sh.total) else None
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
        if pr.deflection is None or not pr.chains:
            continue
        sh = spring_shares(result, manipulator, lm, pr)
        out[pn] = {k: (v / sh.total if sh.total else float("nan")) for k, v in sh.by_spring().items()}
    return lm, out
