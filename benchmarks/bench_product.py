"""Benchmark of the multigrid's block product ``K X`` (six columns): numba's default codegen against
the SLP codegen linkfea compiles it with (:func:`linkfea.solve.multigrid._compiled_product`).

The 300×20×10 steel bar with its reference block, P2, at a target DOF count; the fine matrix as the
pmg solver builds it (clamped nodes dropped, RCM order).  Prints the blocks, ms per product of each
codegen (best of 3 rounds of 10), their ratio, the bytes of K streamed per product and the
bandwidth that implies, and the largest difference of the two products (round-off).

Usage::

    python benchmarks/bench_product.py                 # ~1 M DOF
    python benchmarks/bench_product.py --dofs 190000
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from bench_link import BAR, NU, E, size_for
from numba import njit

from linkfea import shapes
from linkfea.mesh import MeshOptions, generate
from linkfea.reference import block_options, element_moduli
from linkfea.solve import multigrid
from linkfea.solve.elasticity import assemble_blocks


def _best(fn, args, rounds: int = 3, calls: int = 10) -> float:
    fn(*args)
    best = np.inf
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(calls):
            fn(*args)
        best = min(best, (time.perf_counter() - t) / calls)
    return best


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dofs", type=int, default=1_000_000)
    a = ap.parse_args(argv)
    fam = shapes.family("box")
    mesh = generate(fam, BAR, MeshOptions(size_for(a.dofs, True), max_dofs=10**8),
                    block=block_options(fam, BAR, "block"))
    els, Ee = element_moduli(mesh, E, "block", 1e4)
    nn = len(mesh.nodes)
    free = np.ones(nn, bool)
    free[mesh.clamp_nodes] = False
    order = multigrid.node_order(els, nn)
    order = order[free[order]]
    fine = np.full(nn, -1)
    fine[order] = np.arange(len(order))
    K = assemble_blocks(mesh.nodes, els, Ee, NU, numbering=fine)
    X = np.random.default_rng(0).standard_normal((K.shape[0] // 3, 3, multigrid.WIDTH))
    args = (K.indptr, K.indices, K.data, X, np.empty_like(X))
    default = njit(parallel=True, fastmath=True)(multigrid._bsr_mm6.py_func)  # numba's default flags
    t_def = _best(default, args)
    y_def = args[-1].copy()
    slp = multigrid._compiled_product(args)
    t_slp = _best(slp, args)
    diff = np.abs(args[-1] - y_def).max() / np.abs(y_def).max()
    gb = (K.data.nbytes + K.indices.nbytes) / 1e9
    print(f"bar 300x20x10 + block, {mesh.dofs} DOF, {len(K.indices)} 3x3 blocks ({gb:.2f} GB), "
          f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")
    print(f"  default codegen (loop vectoriser): {1e3 * t_def:6.1f} ms a product ({gb / t_def:5.1f} GB/s)")
    print(f"  SLP codegen (linkfea's):           {1e3 * t_slp:6.1f} ms a product ({gb / t_slp:5.1f} GB/s)")
    print(f"  ratio {t_def / t_slp:.2f}x; max |difference| / max |K X| {diff:.1e}")


if __name__ == "__main__":
    main()
