"""Readable summary of a characterised link (rich): the 6×6 C with units per block, principal
compliances, quality figures, mesh size and time per stage."""

from __future__ import annotations

import numpy as np
from rich import box
from rich.table import Table
from rich.text import Text

from .conventions import TWIST, WRENCH, principal_compliances

_BLOCK_UNITS = ("units: [d, F] mm/N    [d, M] 1/N    [r, F] 1/N    [r, M] rad/(N·mm)")
_STAGES = ("mesh", "assemble", "constrain", "factorise", "solve", "fit", "cache", "total")


def print_summary(console, res) -> None:
    """Print ``res`` (a :class:`linkfea.characterise.LinkResult`) on a rich ``console``."""

    spec = res.spec
    params = ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}" for k, v in spec.params.items())
    mat = spec.material
    mat_s = f"{mat.name} (E = {mat.E:g} MPa, nu = {mat.nu:g})" if mat.name else f"E = {mat.E:g} MPa, nu = {mat.nu:g}"
    if spec.regions:
        def one(law):
            m = law.material
            what = (f"E = {m.E:g} MPa, nu = {m.nu:g}" if m.isotropic else
                    f"orthotropic E1 = {m.E:g} MPa, G12 = {m.engineering()['G12']:g} MPa, axes {law.axes if isinstance(law.axes, str) else 'given'}")
            return f"{m.name + ' ' if m.name else ''}({what})"
        mat_s = "; ".join(f"[{k}] {one(v)}" for k, v in spec.regions.items())
    ref = spec.reference.model
    if ref == "block":
        ref += f" (stiffness ratio {spec.reference.stiffness_ratio:g}, thickness {spec.reference.block_thickness:g} mm)"
    console.print(Text.assemble((spec.name, "bold"), f": {spec.family} ({params}, mm)"))
    size = f"size {spec.mesh.size:g} mm"
    if spec.mesh.refine:   # a nested ladder's level (linkfea.convergence)
        size = (f"size {spec.mesh.size / 2 ** spec.mesh.refine:g} mm (base mesh {spec.mesh.size:g} mm, "
                f"{spec.mesh.curvature} per circle, refined {spec.mesh.refine}x)")
    console.print(f"material {mat_s}; mesh P{spec.mesh.order}, {size}; reference {ref}")
    state = "served from the cache" if res.cached else "computed"
    console.print(f"cache key {res.key[:12]} ({state})")

    t = Table(title="compliance C (link frame, about the reference point)", caption=Text(_BLOCK_UNITS),
              box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False, padding=(0, 1))
    t.add_column("")
    for w in WRENCH:
        t.add_column(w, justify="right")
    C = np.asarray(res.compliance)
    for i, name in enumerate(TWIST):
        t.add_row(name, *(f"{C[i, j]: .3e}" for j in range(6)))
    console.print(t)

    pc = principal_compliances(C)
    tr, rot = pc.translational, pc.rotational
    console.print("principal compliances: translation " + ", ".join(f"{v:.4e}" for v in tr) + " mm/N")
    console.print("                       rotation    " + ", ".join(f"{v:.4e}" for v in rot) + " rad/(N·mm)")

    q = res.quality
    parts = []
    for k, fmt in (("fit_residual", ".2e"), ("asymmetry", ".2e"), ("min_eigenvalue", ".3e"), ("condition", ".3e")):
        if q.get(k) is not None:
            parts.append(f"{k.replace('_', ' ')} {format(q[k], fmt)}")
    console.print("quality: " + ("; ".join(parts) if parts else "n/a"))

    m = res.mesh
    dofs = m.get("dofs")
    free = m.get("free_dofs")
    console.print(f"mesh: {m.get('nodes', '?')} nodes, {m.get('elements', '?')} elements, {dofs} DOFs"
                  + (f" ({free} free)" if free is not None else ""))
    prov = res.provenance
    if prov.get("solver"):
        its = prov.get("iterations")
        console.print(f"solver: {prov['solver']}" + (f", {its} CG iterations" if its else "")
                      + (f", residual {prov['solve_residual']:.1e}" if prov.get("solve_residual") is not None else ""))
    tim = dict(res.timings)
    shown = [f"{k} {tim[k]:.2f} s" for k in _STAGES if k in tim]
    shown += [f"{k} {v:.2f} s" for k, v in tim.items() if k not in _STAGES]
    console.print("time: " + ", ".join(shown))
    if res.cached and res.provenance.get("timings"):
        orig = res.provenance["timings"]
        console.print("computed in: " + ", ".join(f"{k} {v:.2f} s" for k, v in orig.items()))
