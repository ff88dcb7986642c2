"""The smoother's λ_max estimate of D⁻¹K against ARPACK, per bundled link and mesh size.

For each link (geometry TOML) at each mesh size: the fine level as ``pmg`` builds it (clamped nodes
dropped, the 1e4-stiff block if the file's reference is ``block``), λ_max of ``D⁻¹K`` by
``scipy.sparse.linalg.eigsh`` (on the similar ``D^-1/2 K D^-1/2``, tol 1e-8), the former estimate
(10 power steps from a uniform random start) and the Lanczos estimate
(:func:`linkfea.solve.multigrid.lambda_max_estimate`: Ritz value θ and bound θ + r) at 10, 15
and 20 steps, each as a ratio to λ_max, with the degree-4 Chebyshev smoother's error factor at λ_max
for the interval built on it (closed form: above 1 in magnitude the smoother amplifies the top
modes and the V-cycle is indefinite; it crosses 1 at an estimate of 0.833 λ_max).  Seconds (wall
and CPU) and the load average are printed beside each row.

Usage::

    python benchmarks/bench_lambda.py --links geometry/tube_300x20x16.toml --sizes 2.0 0.97
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np
import scipy.sparse.linalg as sla

from linkfea.mesh import generate
from linkfea.reference import block_options, element_moduli
from linkfea.shapes import family
from linkfea.solve import multigrid
from linkfea.solve.elasticity import assemble_blocks
from linkfea.spec import load_link, with_overrides


def chebyshev_error(lam: float, est: float) -> float:
    """Error factor 1 − λ p(λ) of the Chebyshev smoother on CHEB_INTERVAL × ``est`` at ``lam``."""
    a, b = (f * est for f in multigrid.CHEB_INTERVAL)
    tk = np.polynomial.chebyshev.Chebyshev.basis(multigrid.CHEB_DEGREE)
    return float(tk((a + b - 2 * lam) / (b - a)) / tk((a + b) / (b - a)))


def fine_level(path: str, size: float):
    """K (BSR, clamped nodes dropped) and D⁻¹ of a link's mesh at ``size`` (0: the file's)."""
    spec = load_link(path)
    if size > 0:
        spec = with_overrides(spec, size=size, max_dofs=10**8)
    fam = family(spec.family)
    block = block_options(fam, spec.params, spec.reference.model, spec.reference.block_thickness)
    mesh = generate(fam, dict(spec.params), dataclasses.replace(spec.mesh, force=True), block=block,
                    source=spec.source)
    els, Ee = element_moduli(mesh, spec.material.E, spec.reference.model, spec.reference.stiffness_ratio)
    nn = len(mesh.nodes)
    free = np.ones(nn, bool)
    free[mesh.clamp_nodes] = False
    order = multigrid.node_order(np.asarray(els), nn)
    order = order[free[order]]
    fine = np.full(nn, -1, np.int64)
    fine[order] = np.arange(len(order))
    K = assemble_blocks(mesh.nodes, els, Ee, spec.material.nu, numbering=fine)
    return spec.mesh.size, K, 1.0 / K.diagonal()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--links", nargs="+", default=["geometry/tube_300x20x16.toml"])
    ap.add_argument("--sizes", nargs="+", type=float, default=[0.0], help="mesh sizes, mm (0: the file's)")
    a = ap.parse_args(argv)
    print("estimate / eigsh λ_max of D⁻¹K, Chebyshev error factor at λ_max in brackets")
    for path in a.links:
        for size in a.sizes:
            h, K, dinv = fine_level(path, size)
            s, Kc = np.sqrt(dinv), K.tocsr()
            op = sla.LinearOperator(K.shape, matvec=lambda v: s * (Kc @ (s * v)), dtype=float)
            t, c = time.perf_counter(), time.process_time()
            lam = float(sla.eigsh(op, k=1, which="LA", tol=1e-8)[0][0])
            t_e, c_e = time.perf_counter() - t, time.process_time() - c
            v = np.random.default_rng(0).random((K.shape[0], multigrid.WIDTH))
            t, c = time.perf_counter(), time.process_time()
            for _ in range(10):
                w = dinv[:, None] * multigrid.block_matmul(K, v)
                nw = np.linalg.norm(w, axis=0)
                power = float(np.max(nw / np.linalg.norm(v, axis=0)))
                v = w / nw
            t_p, c_p = time.perf_counter() - t, time.process_time() - c
            row = [f"power10 {power / lam:.4f} ({chebyshev_error(lam, power):+.3f}) {t_p:.1f}/{c_p:.1f} s"]
            for steps in (10, 15, 20):
                t, c = time.perf_counter(), time.process_time()
                theta, bound = multigrid.lambda_max_estimate(K, dinv, steps=steps)
                row.append(f"lanczos{steps} θ {theta / lam:.4f} θ+r {bound / lam:.4f} "
                           f"({chebyshev_error(lam, bound):+.3f}) {time.perf_counter() - t:.1f}/"
                           f"{time.process_time() - c:.1f} s")
            print(f"{os.path.basename(path)} {h:.3f} mm, {K.shape[0]} free DOF: λ_max {lam:.5f} "
                  f"(eigsh {t_e:.1f}/{c_e:.1f} s wall/CPU); " + "; ".join(row) +
                  f"; load {os.getloadavg()[0]:.1f}", flush=True)


if __name__ == "__main__":
    main()
