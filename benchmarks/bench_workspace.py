"""Benchmark: workspace maps, batched vs per-posture stiffness evaluation of the three-chain machines.

Prints postures per second of

* ``fast``     — :func:`linkfea.assemble.workspace.evaluate_fast` (the path of the maps: closed-form
                 kernel in chunks) with ``engine="numba"`` (compiled, both cores; if numba is
                 installed) and ``engine="numpy"`` on 1 and 2 threads;
* ``batched``  — :func:`linkfea.assemble.workspace.evaluate` (the robust rank-aware path, all postures at
                 once, with per-chain details);
* ``per-posture`` — :func:`linkfea.assemble.workspace.evaluate_per_posture` (one posture at a time);

and the ratios to the per-posture path.  Wall-clock and CPU seconds are both shown, with the load
average: on a shared machine the wall clock includes waiting for the cores.

Usage::

    python benchmarks/bench_workspace.py [--n 100000] [--per-posture 300] [--batched 20000]
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np

from linkfea.assemble import _engines
from linkfea.assemble.manipulators import Delta, Orthoglide, PUU
from linkfea.assemble.workspace import evaluate, evaluate_fast, evaluate_per_posture
from linkfea.errors import SingularityWarning


def _grid(machine, n, lo=-73.65, hi=126.35):
    """~n reachable postures of a cubic grid (the Orthoglide's 200 mm cube)."""
    k = int(round(n ** (1 / 3))) + 1
    g = np.linspace(lo, hi, k)
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    pts = pts[machine.reachable(pts)]
    return pts[:n]


def _time(fn):
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w0, time.process_time() - c0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100_000, help="postures of the fast path (default 100000)")
    ap.add_argument("--batched", type=int, default=20_000, help="postures of the robust batched path")
    ap.add_argument("--per-posture", type=int, default=300, help="postures of the per-posture path")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", SingularityWarning)
    machines = [("3-PUU", PUU.example()), ("Orthoglide numeric", Orthoglide.example()),
                ("Orthoglide eq17", Orthoglide.example(parallelogram="analytic")), ("Delta", Delta.example())]
    print(f"cores: {os.cpu_count()}, load average at start: {os.getloadavg()[0]:.2f}")
    print(f"{'machine':20s} {'path':22s} {'postures':>9s} {'wall s':>8s} {'cpu s':>8s} {'post/s wall':>12s} "
          f"{'post/s cpu':>11s} {'× per-posture':>14s}")
    for name, m in machines:
        pts = _grid(m, args.n)
        evaluate_fast(m, pts[:2000], engine="numpy")          # warm-up
        engines = [("numpy", 1), ("numpy", 2)]
        if _engines.available("numba"):
            evaluate_fast(m, pts[:2000], engine="numba")      # compile or load the cached kernel
            engines.insert(0, ("numba", None))
        rows = []
        n_pp = min(args.per_posture, len(pts))
        w, c = _time(lambda: evaluate_per_posture(m, pts[:n_pp]))
        base = n_pp / w
        rows.append(("per-posture (robust)", n_pp, w, c))
        n_b = min(args.batched, len(pts))
        w, c = _time(lambda: evaluate(m, pts[:n_b]))
        rows.append(("batched (robust)", n_b, w, c))
        for eng, th in engines:
            w, c = _time(lambda: evaluate_fast(m, pts, threads=th, engine=eng))
            label = "fast, numba" if eng == "numba" else f"fast, numpy, {th} thr."
            rows.append((label, len(pts), w, c))
        for path, n, w, c in rows:
            print(f"{name:20s} {path:22s} {n:9d} {w:8.2f} {c:8.2f} {n / w:12.0f} {n / c:11.0f} "
                  f"{n / w / base:14.1f}")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
