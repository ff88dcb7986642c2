"""Benchmark of meshing to a tolerance (linkfea.convergence, nested ladder): accuracy per second.

For each link (the 300×20×10 mm box bar, the Orthoglide foot, the STEP foot)
:func:`linkfea.convergence.converge` is called with each tolerance (1 %, 0.5 %, 0.2 %, loosest
first) on one cache; every level's (and refill probe's) wall and CPU seconds are those of its first
computation, so each tolerance's cost is the time ``converge(spec, tolerance=tol)`` takes from
scratch.  When the next refinement does not fit the DOF limit, ``converge`` may start a second
(refill) ladder whose third level fills the limit; its base-size probes count in the cost.
Printed per tolerance: the levels used, the ladder's wall and CPU seconds, the finest
level's own (one direct solve at the size that happens to give that error, had it been known) and
their ratio (the ladder's overhead; target < 2×), and the estimated error reached.  The machine's
load (``uptime``) is printed before and after: the machine is shared, CPU seconds (all threads of
this process) are the steadier figure.

The first link computed pays numba's one-off compilation of the assembly (a few tens of seconds,
in its base level): ``--warm`` solves a small box first so that no ladder carries it.

Usage::

    python benchmarks/bench_convergence.py                   # all three links
    python benchmarks/bench_convergence.py --links box       # the bar only
    python benchmarks/bench_convergence.py --max-dofs 300000
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

LINKS = {
    "box": ROOT / "geometry" / "box_300x20x10.toml",
    "foot": ROOT / "geometry" / "orthoglide_foot.toml",
    "step_foot": ROOT / "geometry" / "orthoglide_foot_step.toml",
}
#: Finest nominal size of the first three levels (mm; base mesh 4x): the box from a coarse start
#: (base 32 mm, 1 k DOF), the feet at their files' 5 mm (base 20 mm, 11 k DOF: the smallest base
#: mesh their bolt holes allow, whose second refinement fits 600 k DOF).
START = {"box": 8.0, "foot": 5.0, "step_foot": 5.0}
TOLERANCES = (0.01, 0.005, 0.002)


def uptime() -> str:
    return os.popen("uptime").read().strip()


def bench(name: str, path: Path, max_dofs: int) -> dict:
    from linkfea.convergence import converge
    from linkfea.spec import load_link, with_overrides

    spec = with_overrides(load_link(path), size=START[name])
    cache = Path(tempfile.mkdtemp(prefix=f"bench-conv-{name}-"))
    cost: dict[str, tuple[float, float]] = {}   # key -> (wall, CPU) seconds when first computed
    rows = []
    for tol in TOLERANCES:   # loosest first, one cache: each call is timed as from scratch
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")   # the not-reached warning: its figure is printed below
            conv = converge(spec, tolerance=tol, cache=cache, max_dofs=max_dofs)
        for lv in conv.levels + conv.probes:
            if not lv.cached:
                cost[lv.key] = (lv.seconds, lv.cpu_seconds)
                print(f"  {name}: {'probe' if lv in conv.probes else 'level'} {lv.refine} (base {lv.base_size:g} mm "
                      f"refined {lv.refine}x, {lv.size:g} mm), {lv.dofs:,} DOFs, {lv.seconds:.2f} s wall, "
                      f"{lv.cpu_seconds:.2f} s CPU", flush=True)
        est = conv.estimate
        print(f"  {name} at {100 * tol:g} %: estimated error {100 * conv.error:.3g} % (headline "
              f"{100 * est.headline:.3g} %, {'asymptotic' if est.asymptotic else 'NOT asymptotic'}), "
              f"{'reached' if conv.reached else 'not reached'}; {len(conv.levels)} levels, {len(conv.probes)} probes",
              flush=True)
        used = conv.levels + conv.probes
        ladder = sum(cost[lv.key][0] for lv in used)
        cpu = sum(cost[lv.key][1] for lv in used)
        fw, fc = cost[conv.levels[-1].key]
        rows.append({"tolerance": tol, "reached": conv.reached, "levels": len(conv.levels),
                     "probes": len(conv.probes), "dofs": conv.levels[-1].dofs, "size": conv.levels[-1].size,
                     "ladder_s": ladder, "finest_s": fw, "ratio": ladder / fw, "ladder_cpu": cpu,
                     "finest_cpu": fc, "ratio_cpu": cpu / fc, "error": conv.error})
    return {"link": name, "rows": rows, "uptime": uptime()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--links", nargs="*", default=list(LINKS), choices=list(LINKS))
    ap.add_argument("--max-dofs", type=int, default=600_000)
    ap.add_argument("--warm", action="store_true", help="Solve a small box first (numba's compilation).")
    ap.add_argument("--json", type=Path, default=None, help="Also write the figures as JSON.")
    args = ap.parse_args(argv)
    print(f"load before: {uptime()}", flush=True)
    if args.warm:
        from linkfea.characterise import characterise

        characterise(LINKS["box"], size=20.0, cache=False)
    out = []
    for name in args.links:
        print(f"{name}: nested ladder from {LINKS[name].name}, finest of the first three {START[name]:g} mm", flush=True)
        out.append(bench(name, LINKS[name], args.max_dofs))
        print(f"  load: {out[-1]['uptime']}", flush=True)
    print()
    print(f"{'link':10s} {'tol':>6s} {'levels':>6s} {'DOFs':>9s} {'ladder s':>9s} {'finest s':>9s} {'ratio':>6s} "
          f"{'ladder CPU':>10s} {'finest CPU':>10s} {'ratio':>6s} {'est. error':>10s}")
    for r in out:
        for row in r["rows"]:
            note = "" if row["reached"] else f"  not reached within {args.max_dofs:,} DOFs"
            print(f"{r['link']:10s} {100 * row['tolerance']:5.2g}% {row['levels']:6d} {row['dofs']:9,d} "
                  f"{row['ladder_s']:9.1f} {row['finest_s']:9.1f} {row['ratio']:6.2f} {row['ladder_cpu']:10.1f} "
                  f"{row['finest_cpu']:10.1f} {row['ratio_cpu']:6.2f} {100 * row['error']:9.3g}%{note}")
    print(f"load after: {uptime()}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
