"""Cost of the beam and multi-beam link models: import, cut, section FE, per family and N.

Run: ``python benchmarks/bench_models.py [--elements 300] [--n 1 4 8]``.  Prints, for each
bundled family's EXAMPLE (or its first geometry), the seconds of the OCC cuts and of the
sectionproperties solutions per section, the number of section triangles, and the time of
a repeated (cached) multi-beam call.
"""

from __future__ import annotations

import argparse
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--elements", type=int, default=300)
    ap.add_argument("--n", type=int, nargs="+", default=[1, 4, 8])
    args = ap.parse_args()

    t = time.perf_counter()
    import sectionproperties.analysis.section  # noqa: F401

    from linkfea.models import link_sections, multibeam, section_properties
    from linkfea.models.sections import clear_cache
    from linkfea.shapes import check_params, families

    print(f"imports: {time.perf_counter() - t:.2f} s")
    examples = {"box": {"length": 300.0, "width": 20.0, "height": 10.0},
                "tube": {"length": 300.0, "outer_diameter": 20.0, "inner_diameter": 16.0},
                "taper": {"length": 200.0, "width_root": 30.0, "height_root": 12.0,
                          "width_tip": 15.0, "height_tip": 8.0}}
    for name, fam in sorted(families().items()):
        raw = examples.get(name, getattr(fam, "EXAMPLE", None))
        if raw is None:
            continue
        p = check_params(fam, dict(raw))
        L = float(p.get("length", 0.0)) or None
        if L is None:
            continue
        for n in args.n:
            clear_cache()
            xs = [-L + (i + 0.5) * L / n for i in range(n)]
            t = time.perf_counter()
            polys = link_sections(fam, p, xs)
            t_cut = time.perf_counter() - t
            t = time.perf_counter()
            secs = [section_properties(q, elements=args.elements) for q in polys]
            t_sec = time.perf_counter() - t
            t = time.perf_counter()
            multibeam(fam, p, 2.1e5, 0.3, n=n, elements=args.elements)
            t_again = time.perf_counter() - t
            tri = sum(s.elements for s in secs)
            print(f"{name:18s} N={n:2d}  cut {t_cut:6.2f} s  sections {t_sec:6.2f} s "
                  f"({t_sec / n:5.2f} s each, {tri / n:5.0f} triangles each)  cached call {t_again:5.2f} s")


if __name__ == "__main__":
    main()
