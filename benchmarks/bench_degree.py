"""The Chebyshev smoother's degree against CG iterations and time, per bundled link.

For each link (geometry TOML) at the mesh size of about ``--dofs`` DOF (``bench_link.link_size_for``)
the mesh is made once, then solved by ``solver="pmg"`` with each degree in ``--degrees`` (the
``degree`` of :class:`linkfea.solve.multigrid._Preconditioner`; a V-cycle costs ``2·degree + 1``
products with K and one coarse solve).  Printed: iterations, products with K, seconds of the
``solve`` stage (wall and CPU), the compliance difference to the first degree's, and the load.

Usage::

    python benchmarks/bench_degree.py --links geometry/box_300x20x10.toml geometry/tube_300x20x16.toml \\
        --dofs 190000 --degrees 3 4
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np
from bench_link import link_size_for

from linkfea.fit import compliance_from_cases
from linkfea.mesh import generate
from linkfea.reference import block_options
from linkfea.shapes import family
from linkfea.solve import SolveOptions, multigrid, solve_unit_loads
from linkfea.spec import load_link, with_overrides


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--links", nargs="+", default=["geometry/box_300x20x10.toml"])
    ap.add_argument("--dofs", type=int, default=190_000)
    ap.add_argument("--degrees", nargs="+", type=int, default=[3, 4])
    a = ap.parse_args(argv)
    defaults = multigrid._Preconditioner.__init__.__kwdefaults__
    default = defaults["degree"]
    print(f"pmg, Chebyshev degree (default {default}); {os.cpu_count()} cores")
    for path in a.links:
        spec = with_overrides(load_link(path), size=link_size_for(path, a.dofs), max_dofs=10**8)
        fam = family(spec.family)
        block = block_options(fam, spec.params, spec.reference.model, spec.reference.block_thickness)
        mesh = generate(fam, dict(spec.params), dataclasses.replace(spec.mesh, force=True), block=block,
                        source=spec.source)
        opts = SolveOptions(reference=spec.reference.model, stiffness_ratio=spec.reference.stiffness_ratio,
                            solver="pmg")
        C0 = None
        for deg in a.degrees:
            defaults["degree"] = deg
            try:
                t, c = time.perf_counter(), time.process_time()
                cases = solve_unit_loads(mesh, spec.material.E, spec.material.nu, opts)
                wall, cpu = time.perf_counter() - t, time.process_time() - c
            finally:
                defaults["degree"] = default
            C = compliance_from_cases(mesh, cases).matrix
            C0 = C if C0 is None else C0
            dc = np.abs((C - C0) / np.sqrt(np.outer(np.diag(C0), np.diag(C0)))).max()
            its = cases.iterations
            print(f"{os.path.basename(path):<22} {spec.mesh.size:6.3f} mm {mesh.dofs:8d} DOF degree {deg}: "
                  f"{its:3d} it, {its * (2 * deg + 1):4d} products; solve {cases.timings['solve']:6.2f} s "
                  f"(whole solve_unit_loads {wall:6.2f} s wall, {cpu:6.2f} s CPU); |dC| {dc:.1e}; "
                  f"load {os.getloadavg()[0]:.1f}", flush=True)


if __name__ == "__main__":
    main()
