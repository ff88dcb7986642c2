"""Spring shares: the work of the study's load split over the virtual springs (a stage of the assembly).

The *share* of a spring is its part of the work of the load, ``wᵀ t``.  For one chain ``i``
carrying the wrench ``w_i`` (``Σ_i w_i = w``), ``t = J_θ Δθ + J_q Δq``, ``J_qᵀ w_i = 0`` (passive
joints carry nothing) and ``J_θᵀ w_i = K_θ Δθ``, so ``w_iᵀ t = Σ_springs Δθ_sᵀ K_s Δθ_s``: the
work splits exactly into the springs' ``Δθᵀ K Δθ`` (twice their strain energies).  For a pure
force that is the split of the platform's deflection along the force, ``wᵀ t / |F|`` (mm).
``K_s`` is known for the springs of a study link (its compliance in the link frame, which is the
spring's local frame) and for a 1-dof spring (an actuator's stiffness, or a ``type = "chains"``
joint's ``stiffness``); the remaining springs of a chain (a parallelogram's equivalent spring) get
the remainder ``w_iᵀ t − Σ known``.
"""

from __future__ import annotations

import dataclasses
from typing import Mapping

import numpy as np

from ..assemble.chain import SPRING_COORDS
from ..assemble.manipulators import MANIPULATORS
from .results import LinkModelResult, PostureResult, SpringShares
from .studyfile import ManipulatorEntry, Study


def _actuator_stiffness(entry: ManipulatorEntry) -> float | None:
    """A built-in type's actuator stiffness: the study's ``actuator_stiffness`` or the type's default."""
    k = entry.table.get("actuator_stiffness")
    if k is not None:
        return float(k)
    try:
        f = {f.name: f for f in dataclasses.fields(MANIPULATORS[entry.type])}["actuator_stiffness"]
        return float(f.default)
    except (KeyError, TypeError, ValueError):
        return None


def _joint_stiffness(entry: ManipulatorEntry, chain: str, joint: str) -> float | None:
    """Stiffness of a 1-dof spring ``joint``: a ``type = "chains"`` element's, else the actuator's."""
    if entry.chains is not None:
        for ch in entry.chains.chains:
            if ch.get("name") == chain:
                for el in ch.get("elements", ()):
                    if el.get("name") == joint and el.get("stiffness") is not None:
                        return float(el["stiffness"])
        return None
    return _actuator_stiffness(entry) if joint == "act" else None


def _link_compliance(links: Mapping[str, Mapping[str, LinkModelResult]], link: str, model: str):
    per = links.get(link, {})
    r = per.get(model) or per.get("explicit") or (next(iter(per.values())) if len(per) == 1 else None)
    return None if r is None else np.asarray(r.compliance, float)


def spring_shares(study: Study, links: Mapping[str, Mapping[str, LinkModelResult]], manipulator: str,
                  link_model: str, posture: PostureResult) -> SpringShares:
    """Split ``wᵀ t`` of ``posture`` (with ``wrench``, ``deflection`` and ``chains``) over its springs.

    Parameters
    ----------
    study, links
        The study (for the actuator and joint stiffnesses) and the link results (their compliances).
    manipulator, link_model
        Names of the machine and of the link model ``posture`` was assembled with.
    posture
        The posture result.
    """
    entry = study.manipulators[manipulator]
    t = np.asarray(posture.deflection, float)
    work, chain_work = {}, {}
    for ch in posture.chains:
        cw = float(np.asarray(ch.wrench, float) @ t)
        known, unknown = {}, []
        for name, comps in ch.spring_groups().items():
            link = entry.links.get(name) or entry.links.get(f"{ch.name}.{name}")  # built-in role; chains
            C = _link_compliance(links, link, link_model) if link else None
            k = _joint_stiffness(entry, ch.name, name) if len(comps) == 1 else None
            if C is not None and set(comps) == set(SPRING_COORDS):
                d = np.array([comps[c][0] for c in SPRING_COORDS])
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


def with_shares(study: Study, links, assembly) -> dict:
    """``assembly`` with every loaded posture result carrying its :class:`SpringShares`."""
    out: dict = {}
    for mn, per in assembly.items():
        out[mn] = {}
        for lm, per_p in per.items():
            out[mn][lm] = {pn: (dataclasses.replace(pr, shares=spring_shares(study, links, mn, lm, pr))
                                if pr.deflection is not None and pr.chains else pr)
                           for pn, pr in per_p.items()}
    return out
