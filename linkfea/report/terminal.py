"""What the command line prints: the study's results as rows of text (formatting only).

:func:`assembly_rows` is the table of ``linkfea assemble``; :func:`run_summary` the closing line of
``linkfea run``.  The CLI prints them (:func:`linkfea.cli._print_columns`); the numbers are the
pipeline's (:mod:`linkfea.pipeline`).
"""

from __future__ import annotations

from typing import Mapping

from .blocks import fmt


def assembly_rows(assembly: Mapping, *, loaded: bool) -> list[tuple[str, ...]]:
    """Header and one row per manipulator, link model and posture: principal compliances (ascending),
    the translation of the deflection under the study's load (``loaded``) and a singularity flag.

    >>> assembly_rows({}, loaded=False)[0][:3]
    ('manipulator', 'links', 'posture')
    """
    rows = [("manipulator", "links", "posture", "principal translational, mm/N",
             "principal rotational, rad/(N·mm)", *(("deflection dx dy dz, mm",) if loaded else ()), "")]
    for man, by_model in assembly.items():
        for model, by_posture in by_model.items():
            for posture, r in by_posture.items():
                p = r.principal
                dfl = (" ".join(f"{v:+.3e}" for v in r.deflection[:3]),) if loaded else ()
                rows.append((man, model, posture, " ".join(fmt(v, 4) for v in p.translational),
                             " ".join(fmt(v, 4) for v in p.rotational), *dfl, "singular" if r.singular else ""))
    return rows


def run_summary(output) -> str:
    """``wrote <folder> (<n> files)`` for a :class:`linkfea.pipeline.RunOutput`."""
    files = tuple(getattr(output, "files", ()))
    return f"wrote {getattr(output, 'out_dir', output)}" + (f" ({len(files)} files)" if files else "")
