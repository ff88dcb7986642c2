"""Benchmark of general materials (linkfea.solve.forms) against the fast isotropic kernel.

1. Assembly seconds at ~190 k DOF (the 300×20×10 mm bar, P2, straight-sided elements): the fast
   kernel (``elasticity.assemble_upper``), the scikit-fem form on the same mesh with an isotropic C
   (``forms.region_matrix``: meshio → MeshTet, scikit-fem's scalar P2 basis and DOF map, the
   compiled evaluation of ``anisotropic_elasticity`` and its gather), the same with an orthotropic
   C, and optionally ``skfem.asm`` of the form itself (``--asm``; slow).
2. End to end (mesh, assemble, constrain, factorise, solve, fit; no cache): an orthotropic link
   (the bar in cfrp_ud, axes link; and a CFRP tube with cylindrical axes) against the isotropic
   one on the same mesh, with the same direct solver (PARDISO where installed), and both with
   ``solver="auto"`` (from 150 k DOF an iterative solver, which takes general materials too: the
   assembled matrix as fine operator).  The ratio orthotropic / isotropic is printed per solver
   pair against the issue's target (within 2×).

Each figure is the best of ``--repeat`` runs, wall and CPU (process) seconds; the load average
(``os.getloadavg``) is printed beside each, since the machine may be shared.

Usage::

    python benchmarks/bench_materials.py                 # ~190 k DOF, best of 3
    python benchmarks/bench_materials.py --dofs 60000 --repeat 1 --asm
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def _load() -> str:
    return "load {:.1f}/{:.1f}/{:.1f}".format(*os.getloadavg())


def _best(fn, repeat: int):
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def _best_cpu(fn, repeat: int):
    """``(wall s, CPU s, result)`` of the run with the least wall time (CPU: this process, all threads)."""
    best, cpu, out = float("inf"), float("nan"), None
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        r = fn()
        w = time.perf_counter() - t
        if w < best:
            best, cpu, out = w, time.process_time() - c, r
    return best, cpu, out


def _size_for(fam, params, dofs: int) -> float:
    """Mesh size whose P2 mesh has about ``dofs`` DOFs (bisection on linkfea.mesh.estimate_dofs)."""
    from linkfea.mesh import estimate_dofs

    if fam == "box":
        L, b, h = params["length"], params["width"], params["height"]
        V, S = L * b * h, 2 * (L * (b + h) + b * h)
    else:
        L, D, d = params["length"], params["outer_diameter"], params["inner_diameter"]
        V, S = np.pi / 4 * (D * D - d * d) * L, np.pi * (D + d) * L
    lo, hi = 0.05, 50.0
    for _ in range(60):
        mid = (lo * hi) ** 0.5
        lo, hi = (mid, hi) if estimate_dofs(V, S, mid, 2) > dofs else (lo, mid)
    return hi


def assembly(dofs: int, repeat: int, with_asm: bool) -> None:
    from skfem import asm

    from linkfea import shapes
    from linkfea.materials import ORTHOTROPIC_KEYS, Material, RegionLaw, material_by_name
    from linkfea.mesh import MeshOptions, generate
    from linkfea.solve import forms
    from linkfea.solve.elasticity import assemble_upper

    p = shapes.check_params(shapes.family("box"), {"length": 300.0, "width": 20.0, "height": 10.0})
    mesh = generate(shapes.family("box"), p, MeshOptions(_size_for("box", p, dofs), max_dofs=10**7))
    X, el = mesh.nodes, mesh.elements
    print(f"assembly: box 300×20×10, P2, {mesh.dofs} DOFs, {len(el)} elements")
    steel = material_by_name("steel")
    iso = Material(steel.E, steel.nu, model="orthotropic",
                   constants=tuple(steel.engineering()[k] for k in ORTHOTROPIC_KEYS))
    print("  " + _load())
    tk, U = _best(lambda: assemble_upper(X, el, steel.E, steel.nu), repeat)
    print(f"  fast kernel                         {tk:7.2f} s   ({_load()})")
    tf, Uf = _best(lambda: forms.region_matrix(X, el, RegionLaw(iso)), repeat)
    diff = abs(U - Uf).max() / abs(U).max()
    print(f"  scikit-fem form (isotropic C)       {tf:7.2f} s   {tf / tk:5.2f}× kernel; max |ΔK|/max|K| = {diff:.1e}"
          f"   ({_load()})")
    to, _ = _best(lambda: forms.region_matrix(X, el, RegionLaw(material_by_name("cfrp_ud"))), repeat)
    print(f"  scikit-fem form (orthotropic C)     {to:7.2f} s   {to / tk:5.2f}× kernel   ({_load()})")
    t = time.perf_counter()
    b, _ = forms.basis(X, el)
    tb = time.perf_counter() - t
    print(f"    of which the scikit-fem basis     {tb:7.2f} s")
    if with_asm:
        C = forms.stiffness_field(b, RegionLaw(iso))
        ta, _ = _best(lambda: asm(forms.anisotropic_elasticity, b, C=C), 1)
        print(f"  skfem.asm(anisotropic_elasticity)   {ta:7.2f} s   {ta / tk:5.2f}× kernel (basis excluded)   ({_load()})")


def end_to_end(dofs: int, repeat: int, only: str | None = None) -> None:
    from linkfea.cache import solver_backend
    from linkfea.characterise import characterise
    from linkfea.spec import spec_from_dict

    direct = solver_backend("auto")
    cases = [
        ("box", {"length": 300.0, "width": 20.0, "height": 10.0}, {"name": "steel"},
         {"name": "cfrp_ud", "axes": "link"}),
        ("tube", {"length": 300.0, "outer_diameter": 20.0, "inner_diameter": 16.0}, {"name": "steel"},
         {"name": "cfrp_wound_tube", "axes": "cylindrical"}),
    ]
    for fam, params, iso_mat, ortho_mat in cases:
        if only is not None and fam != only:
            continue
        size = _size_for(fam, params, dofs)
        rows = {}
        for label, mat, solver in (("isotropic", iso_mat, direct), ("orthotropic", ortho_mat, direct),
                                   ("isotropic", iso_mat, "auto"), ("orthotropic", ortho_mat, "auto")):
            spec = spec_from_dict({"link": {"family": fam, **params}, "material": mat,
                                   "mesh": {"size": size, "max_dofs": 10**7}, "reference": {"model": "block"}})
            load = _load()
            t, cpu, res = _best_cpu(lambda: characterise(spec, cache=False, solver=solver), repeat)
            rows[(label, solver)] = (t, cpu, res, load)
        first = next(iter(rows.values()))[2]
        print(f"end to end: {fam} {params}, P2 size {size:.3g} mm, {first.mesh['dofs']} DOFs, block")
        for (label, solver), (t, cpu, res, load) in rows.items():
            st = ", ".join(f"{k} {v:.1f}" for k, v in res.timings.items() if k != "total")
            ran = res.provenance.get("solver", solver) if hasattr(res, "provenance") else solver
            its = res.provenance.get("iterations", 0) if hasattr(res, "provenance") else 0
            ran = f"{ran}/{its}it" if its else ran
            print(f"  {label:11s} {solver:8s} ran {str(ran):11s} wall {t:7.2f} s  CPU {cpu:7.2f} s   ({st})   "
                  f"[{load} before]")
        for solver in (direct, "auto"):
            ti, ci = rows[("isotropic", solver)][:2]
            to, co = rows[("orthotropic", solver)][:2]
            ok = "within" if to / ti <= 2.0 else "NOT within"
            print(f"  orthotropic / isotropic, {solver:8s}: wall {to / ti:5.2f}×, CPU {co / ci:5.2f}×  ({ok} 2×)")
        print("  " + _load())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dofs", type=int, default=190_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--asm", action="store_true", help="also time skfem.asm of the form (slow)")
    ap.add_argument("--skip-end-to-end", action="store_true")
    ap.add_argument("--skip-assembly", action="store_true")
    ap.add_argument("--only", choices=("box", "tube"), help="end to end: this link only")
    a = ap.parse_args()
    print(f"{os.cpu_count()} CPUs; {_load()}")
    if not a.skip_assembly:
        assembly(a.dofs, a.repeat, a.asm)
    if not a.skip_end_to_end:
        end_to_end(a.dofs, a.repeat, a.only)


if __name__ == "__main__":
    main()
