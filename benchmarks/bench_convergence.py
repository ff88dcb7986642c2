"""Benchmark of meshing to a tolerance (linkfea.convergence, nested ladder): accuracy per second.

For each link (the 300×20×10 mm box bar, the Orthoglide foot, the STEP foot) one nested ladder is
run from an empty cache with the tightest tolerance (0.2 %) by :func:`linkfea.convergence.converge`;
the estimate after ``n`` levels is the one ``converge`` computes there, so the time at which each
tolerance (1 %, 0.5 %, 0.2 %) is first met is the time ``converge(spec, tolerance=tol)`` takes from
scratch.  When the next refinement does not fit the DOF limit, ``converge`` may start a second
(refill) ladder whose third level fills the limit; its base-size probes count in the ladder's cost.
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
    from linkfea.convergence import NESTED_NOISE_FLOOR, converge, estimate
    from linkfea.spec import load_link, with_overrides

    spec = with_overrides(load_link(path), size=START[name])
    cache = Path(tempfile.mkdtemp(prefix=f"bench-conv-{name}-"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the 0.2 % warning: its figure is printed below
        conv = converge(spec, tolerance=min(TOLERANCES), cache=cache, max_dofs=max_dofs)
    levels = conv.levels
    errs = {}
    for n in range(3, len(levels) + 1):
        win = levels[n - 3:n]
        if len({lv.base_size for lv in win}) != 1:
            continue   # a refill ladder's first levels: no estimate of their own
        est = estimate([lv.compliance for lv in win], [lv.dofs for lv in win],
                       sizes=[lv.size for lv in win], floor=NESTED_NOISE_FLOOR, order=spec.mesh.order)
        errs[n] = (est.error_of(False), est.headline, est.asymptotic)
    for lv in conv.probes:
        print(f"  {name}: refill probe, base {lv.base_size:g} mm: {lv.dofs:,} DOFs, {lv.seconds:.2f} s wall, "
              f"{lv.cpu_seconds:.2f} s CPU (not used)", flush=True)
    probe_s = sum(lv.seconds for lv in conv.probes)
    probe_cpu = sum(lv.cpu_seconds for lv in conv.probes)
    for n, lv in enumerate(levels, 1):
        line = (f"  {name}: level {lv.refine} (base {lv.base_size:g} mm refined {lv.refine}x, {lv.size:g} mm), "
                f"{lv.dofs:,} DOFs, {lv.seconds:.2f} s wall, {lv.cpu_seconds:.2f} s CPU")
        if n in errs:
            e, head, asym = errs[n]
            line += (f"; estimated error {100 * e:.3g} % (headline {100 * head:.3g} %, "
                     f"{'asymptotic' if asym else 'NOT asymptotic'})")
        print(line, flush=True)
    rows = []
    for tol in TOLERANCES:
        n = next((n for n in sorted(errs) if errs[n][0] <= tol), None)
        if n is None:
            rows.append({"tolerance": tol, "reached": False, "levels": len(levels), "dofs": levels[-1].dofs,
                         "ladder_s": sum(lv.seconds for lv in levels) + probe_s,
                         "ladder_cpu": sum(lv.cpu_seconds for lv in levels) + probe_cpu,
                         "error": errs[max(errs)][0]})
            continue
        used = levels[:n]
        refilled = used[-1].base_size != levels[0].base_size
        ladder = sum(lv.seconds for lv in used) + (probe_s if refilled else 0.0)
        cpu = sum(lv.cpu_seconds for lv in used) + (probe_cpu if refilled else 0.0)
        rows.append({"tolerance": tol, "reached": True, "levels": n, "dofs": used[-1].dofs, "size": used[-1].size,
                     "ladder_s": ladder, "finest_s": used[-1].seconds, "ratio": ladder / used[-1].seconds,
                     "ladder_cpu": cpu, "finest_cpu": used[-1].cpu_seconds, "ratio_cpu": cpu / used[-1].cpu_seconds,
                     "error": errs[n][0]})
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
            if not row["reached"]:
                print(f"{r['link']:10s} {100 * row['tolerance']:5.2g}% {row['levels']:6d} {row['dofs']:9,d} "
                      f"{row['ladder_s']:9.1f} {'—':>9s} {'—':>6s} {row['ladder_cpu']:10.1f} {'—':>10s} {'—':>6s} "
                      f"{100 * row['error']:9.3g}%  not reached within {args.max_dofs:,} DOFs")
                continue
            print(f"{r['link']:10s} {100 * row['tolerance']:5.2g}% {row['levels']:6d} {row['dofs']:9,d} "
                  f"{row['ladder_s']:9.1f} {row['finest_s']:9.1f} {row['ratio']:6.2f} {row['ladder_cpu']:10.1f} "
                  f"{row['finest_cpu']:10.1f} {row['ratio_cpu']:6.2f} {100 * row['error']:9.3g}%")
    print(f"load after: {uptime()}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
