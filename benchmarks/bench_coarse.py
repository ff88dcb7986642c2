"""Benchmark of pmg's coarse level and prolongation on one bundled link (the #11 eyed-link study).

Meshes a link (geometry TOML) at a mesh size, then runs ``linkfea.solve.multigrid.solve`` once per
variant, each in its own subprocess (so its peak resident memory is its own), on the same mesh:
the coarse level (``p1`` rediscretised, ``galerkin`` PᵀKP, ``sa``), the block's stiffness ratio, the
``distributing`` model (no block), curved-edge weights (the element moduli, as the solver does, or
uniform) and the block's curved edges straightened (mid-edge nodes moved to their chords: the
check that the block's curved faces are what costs the iterations).  Prints CG iterations, seconds
per stage, wall and CPU seconds, peak GiB and the load average.

Usage::

    python benchmarks/bench_coarse.py geometry/delta_forearm.toml --size 2.03 \\
        --variants p1 galerkin p1:ratio=100 p1:distributing p1:straight p1:uniform

A variant is ``COARSE[:OPTION...]`` with options ``ratio=R``, ``distributing``, ``straight``
(the block's edges), ``uniform`` (curved-edge weights).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np


def make_mesh(path: str, size: float, out: str) -> int:
    """Mesh the link at ``size`` (mm) and store what the solver needs in ``out`` (npz)."""
    from linkfea.mesh import generate
    from linkfea.reference import block_options, unit_wrench_loads
    from linkfea.shapes import family
    from linkfea.spec import load_link, with_overrides

    spec = with_overrides(load_link(path), size=size, max_dofs=10**8)
    fam = family(spec.family)
    block = block_options(fam, spec.params, "block", spec.reference.block_thickness)
    mesh = generate(fam, dict(spec.params), dataclasses.replace(spec.mesh, force=True), block=block,
                    source=spec.source)
    np.savez(out, nodes=mesh.nodes, elements=mesh.elements, region=mesh.region, clamp=mesh.clamp_nodes,
             E=spec.material.E, nu=spec.material.nu, ratio=spec.reference.stiffness_ratio,
             F_block=unit_wrench_loads(mesh, "block"), F_distributing=unit_wrench_loads(mesh, "distributing"))
    return int(mesh.dofs)


def run_variant(npz: str, variant: str) -> dict:
    """One solve of the stored mesh, in this process."""
    from linkfea.solve import multigrid
    from linkfea.solve.direct import pick_solver
    from linkfea.solve.elasticity import TET10_EDGES

    coarse, *opts = variant.split(":")
    d = np.load(npz)
    X, el, reg, clamp = d["nodes"].copy(), d["elements"], d["region"], d["clamp"]
    E, nu = float(d["E"]), float(d["nu"])
    ratio = next((float(o[6:]) for o in opts if o.startswith("ratio=")), float(d["ratio"]))
    if "straight" in opts:
        blk = el[reg == 1]
        for k, (i, j) in enumerate(TET10_EDGES):
            X[blk[:, 4 + k]] = 0.5 * (X[blk[:, i]] + X[blk[:, j]])
    if "distributing" in opts:
        els, Ee, F = el[reg == 0], E, d["F_distributing"]
        used = np.unique(els)
        new = np.full(len(X), -1)
        new[used] = np.arange(len(used))
        X, els, clamp = X[used], new[els], new[clamp]
        clamp, F = clamp[clamp >= 0], F.reshape(-1, 3, 6)[used].reshape(-1, 6)
    else:
        els, Ee, F = el, np.where(reg == 1, E * ratio, E), d["F_block"]
    if "uniform" in opts:
        plain = multigrid.prolongation
        multigrid.prolongation = lambda *a, element_weight=None, **k: plain(*a, **k)
    t0, c0 = time.perf_counter(), time.process_time()
    _, info = multigrid.solve(X, els, Ee, nu, clamp, F, coarse_solver=pick_solver("auto"), coarse=coarse)
    return {"variant": variant, "dofs": 3 * len(X), "iterations": info.iterations,
            "coarse_dofs": info.coarse_dofs, "wall": time.perf_counter() - t0,
            "cpu": time.process_time() - c0, **info.timings,
            "gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, "load": os.getloadavg()[0]}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("link", help="geometry TOML")
    ap.add_argument("--size", type=float, required=True, help="mesh size, mm")
    ap.add_argument("--variants", nargs="+", default=["p1", "galerkin"])
    ap.add_argument("--one", nargs=2, metavar=("NPZ", "VARIANT"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        print(json.dumps(run_variant(*a.one)))
        return
    with tempfile.TemporaryDirectory() as tmp:
        npz = os.path.join(tmp, "mesh.npz")
        dofs = make_mesh(a.link, a.size, npz)
        print(f"{os.path.basename(a.link)} at {a.size} mm: {dofs} DOF; load {os.getloadavg()[0]:.1f}")
        print(f"{'variant':<24} {'it':>4} {'assemble':>9} {'constrain':>9} {'factorise':>9} {'solve':>7} "
              f"{'wall s':>7} {'cpu s':>7} {'GiB':>6} {'load':>5}", flush=True)
        for v in a.variants:
            proc = subprocess.run([sys.executable, __file__, a.link, "--size", str(a.size), "--one", npz, v],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                print(f"{v:<24} failed: {(proc.stderr.strip().splitlines() or ['?'])[-1]}", flush=True)
                continue
            r = json.loads(proc.stdout.strip().splitlines()[-1])
            print(f"{v:<24} {r['iterations']:4d} {r['assemble']:9.2f} {r['constrain']:9.2f} "
                  f"{r['factorise']:9.2f} {r['solve']:7.2f} {r['wall']:7.1f} {r['cpu']:7.1f} "
                  f"{r['gib']:6.2f} {r['load']:5.1f}", flush=True)


if __name__ == "__main__":
    main()
