"""Cost of the calibration loop: one forward-model evaluation, its parts, one fit.

Run: ``python benchmarks/bench_calibrate.py [--starts 1]``.  On the bundled
``pipelines/table1_calibration.toml`` (two machines, three postures, eight free parameters) prints the
seconds of the closed-form links, of the VJM (``evaluate_fast``, numpy engine) and of one whole
evaluation (median of 20), then one fit (closed forms only, no FEA) with its number of evaluations and
seconds per evaluation, against the ~0.2 s a sectionproperties cut per link would cost per evaluation
(benchmarks/bench_models.py).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--starts", type=int, default=1)
    args = ap.parse_args()
    from linkfea.calibrate import Model, fit, load_calibration

    cal = load_calibration(ROOT / "pipelines" / "table1_calibration.toml")
    m = Model(cal)
    x = m.start()
    m.predict(x)
    doc = m.document(x)
    tl, te = [], []
    for _ in range(20):
        t = time.perf_counter()
        m.link_compliances(doc)
        tl.append(time.perf_counter() - t)
        t = time.perf_counter()
        m.predict(x)
        te.append(time.perf_counter() - t)
    print(f"closed-form links ({len(m.links)}): {1e3 * statistics.median(tl):.2f} ms")
    print(f"one evaluation (links + {len(m.manipulators)} machines x VJM): {1e3 * statistics.median(te):.1f} ms")
    m.nfev = 0
    t = time.perf_counter()
    res = fit(m, starts=args.starts)
    dt = time.perf_counter() - t
    print(f"fit, {args.starts} start(s), {len(cal.free)} parameters: {dt:.1f} s, {m.nfev} evaluations, "
          f"{1e3 * dt / max(m.nfev, 1):.1f} ms each; best 1/2 chi2 {min(s.cost for s in res.starts):.4g}")


if __name__ == "__main__":
    main()
