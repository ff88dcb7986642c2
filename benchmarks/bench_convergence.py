"""Benchmark of meshing to a tolerance (linkfea.convergence): accuracy per second.

For each link (the 300×20×10 mm box bar, the Orthoglide foot, the STEP foot) one ladder is run
from an empty cache with the tightest tolerance (0.2 %); after every level the estimate from the
last three levels is recomputed, so the time at which each tolerance (1 %, 0.5 %, 0.2 %) is first
met is exactly the time ``converge(spec, tolerance=tol)`` takes from scratch.  Printed per
tolerance: the ladder's levels, its wall time, the finest level's own time (one direct solve at
the size that happens to give that error, had it been known) and their ratio (the ladder's
overhead; target < 2×), and the estimated error reached.

Usage::

    python benchmarks/bench_convergence.py                   # all three links
    python benchmarks/bench_convergence.py --links box       # the bar only
    python benchmarks/bench_convergence.py --max-dofs 300000
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

LINKS = {
    "box": ROOT / "geometry" / "box_300x20x10.toml",
    "foot": ROOT / "geometry" / "orthoglide_foot.toml",
    "step_foot": ROOT / "geometry" / "orthoglide_foot_step.toml",
}
TOLERANCES = (0.01, 0.005, 0.002)


def bench(name: str, path: Path, max_dofs: int, start_size: float | None) -> dict:
    from linkfea.characterise import characterise
    from linkfea.convergence import FIRST_LEVEL, estimate, ladder_size
    from linkfea.spec import load_link, with_overrides

    spec = load_link(path)
    if start_size is not None:
        spec = with_overrides(spec, size=start_size)
    cache = Path(tempfile.mkdtemp(prefix=f"bench-conv-{name}-"))
    levels = []   # (k, size, dofs, seconds, C)
    met = {}
    k = FIRST_LEVEL
    while True:
        size = ladder_size(spec.mesh.size, k)
        if len(levels) >= 2:
            growth = levels[-1][2] / levels[-2][2]
            if levels[-1][2] * max(growth, 1.0) > max_dofs:
                break
        t = time.perf_counter()
        try:
            res = characterise(spec, size=size, max_dofs=max_dofs, cache=cache)
        except Exception as exc:  # the DOF limit met by the mesh itself
            print(f"  {name}: level {k:+d} ({size:g} mm) refused: {exc}", flush=True)
            break
        sec = time.perf_counter() - t
        levels.append((k, size, int(res.mesh["dofs"]), sec, np.asarray(res.compliance)))
        line = f"  {name}: level {k:+d} size {size:g} mm, {levels[-1][2]:,} DOFs, {sec:.2f} s"
        if len(levels) >= 3:
            est = estimate([lv[4] for lv in levels], [lv[2] for lv in levels], order=spec.mesh.order)
            err = est.error_of(False)
            line += f", estimated error {100 * err:.3g} % (headline {100 * est.headline:.3g} %)"
            for tol in TOLERANCES:
                if tol not in met and err <= tol:
                    met[tol] = (len(levels), err)
        print(line, flush=True)
        if all(t_ in met for t_ in TOLERANCES):
            break
        k += 1
    rows = []
    for tol in TOLERANCES:
        if tol not in met:
            rows.append({"tolerance": tol, "reached": False, "levels": len(levels),
                         "ladder_s": sum(lv[3] for lv in levels), "dofs": levels[-1][2] if levels else 0})
            continue
        n, err = met[tol]
        used = levels[:n]
        ladder = sum(lv[3] for lv in used)
        finest = used[-1][3]
        rows.append({"tolerance": tol, "reached": True, "levels": n, "dofs": used[-1][2], "size": used[-1][1],
                     "ladder_s": ladder, "finest_s": finest, "ratio": ladder / finest, "error": err})
    return {"link": name, "rows": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--links", nargs="*", default=list(LINKS), choices=list(LINKS))
    ap.add_argument("--max-dofs", type=int, default=600_000)
    ap.add_argument("--json", type=Path, default=None, help="Also write the figures as JSON.")
    args = ap.parse_args(argv)
    out = []
    for name in args.links:
        print(f"{name}: ladder from {LINKS[name].name}", flush=True)
        out.append(bench(name, LINKS[name], args.max_dofs, None))
    print()
    print(f"{'link':10s} {'tol':>6s} {'levels':>6s} {'DOFs':>9s} {'ladder s':>9s} {'finest s':>9s} "
          f"{'ratio':>6s} {'est. error':>10s}")
    for r in out:
        for row in r["rows"]:
            if not row["reached"]:
                print(f"{r['link']:10s} {100 * row['tolerance']:5.2g}% {row['levels']:6d} {row['dofs']:9,d} "
                      f"{row['ladder_s']:9.1f} {'—':>9s} {'—':>6s}  not reached within {args.max_dofs:,} DOFs")
                continue
            print(f"{r['link']:10s} {100 * row['tolerance']:5.2g}% {row['levels']:6d} {row['dofs']:9,d} "
                  f"{row['ladder_s']:9.1f} {row['finest_s']:9.1f} {row['ratio']:6.2f} {100 * row['error']:9.3g}%")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
