"""Single-beam and multi-beam models of every bundled link: cold and warm seconds per stage.

Run: ``python benchmarks/bench_beam.py [geometry/x.toml ...] [--segments 4] [--mesh-study] [--fresh-process]``.

For each link (default: every ``geometry/*.toml``) and model (``beam``: the mid cut; ``multibeam``:
the default four segments of effective sections; ``both``: the two from one build,
:func:`linkfea.models.beam_models`, as the pipeline computes a link that asks for both), with the
in-memory section caches cleared:

* ``cold``: an empty section store (a fresh temporary cache root) — every distinct section is
  meshed and solved;
* ``warm``: the same call again in a fresh in-memory state, the sections read from the store.

Stages (wall and CPU seconds): ``cut`` (build the solid, its features and the planar cuts, gmsh;
for a part of B-spline faces, the STEP foot, the cuts from its triangulation: linkfea/models/planecut.py),
``sections`` (mesh + warping analysis of the distinct sections, composite pieces included, or their
store reads), ``rest``
(keys, averaging, break placement, chain); ``planes``: the cutting planes of the one boolean.  A link of several materials of different beam
moduli (the CFRP forearm) runs with its composite sections, as the pipeline's beam stage does.  ``uptime``'s load is printed before and after: the
machine is shared, read the CPU seconds when the load is high.  The beam-model store of the
pipeline (whole models, keyed on linkfea's source) is not involved here.

``--mesh-study``: the section-mesh error behind the default mesh instead.  Every distinct section
the two models cut on the links (parts of disconnected cuts separately) is solved at 40 ... 600
triangles and at 1200 (the reference); printed: the worst relative error of J, ky, kz, the worst
shear-centre error (fraction of the section size) and the CPU ms per section at each level.

``--repeat k``: each measurement k times, the repetition of least CPU printed (the machine is
shared: the least disturbed run is the closest to the code's own cost).

``--fresh-process``: each link and model once in a new Python process (cold process AND cold
section store, the first call of a user's session): the imports and the model call, wall and CPU.
"""

from __future__ import annotations

import argparse
import glob
import os
import tempfile
import time
from collections import defaultdict
from contextlib import contextmanager


def _load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


class Stages:
    def __init__(self):
        self.wall = defaultdict(float)
        self.cpu = defaultdict(float)
        self.depth = 0

    @contextmanager
    def stage(self, name):
        if self.depth:            # nested (a section solve inside a store read): count once
            yield
            return
        self.depth += 1
        w, c = time.perf_counter(), time.process_time()
        try:
            yield
        finally:
            self.wall[name] += time.perf_counter() - w
            self.cpu[name] += time.process_time() - c
            self.depth -= 1

    def wrap(self, module, attr, name):
        fn = getattr(module, attr)

        def timed(*a, **k):
            with self.stage(name):
                return fn(*a, **k)
        setattr(module, attr, timed)
        return fn


def _models():
    """``(single_beam, multibeam, both)``; ``both`` the two from one build (:func:`linkfea.models.beam_models`)
    or, on a linkfea before it (to measure the old code with this script), the two calls in turn."""
    from linkfea import models

    def both(fam, params, E, nu, **kw):
        if hasattr(models, "beam_models"):
            return models.beam_models(fam, params, E, nu, **kw)
        kw1 = {k: v for k, v in kw.items() if k != "n"}
        return {"timoshenko": models.single_beam(fam, params, E, nu, **kw1)}, models.multibeam(fam, params, E, nu, **kw)
    return models.single_beam, models.multibeam, both


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("geometry", nargs="*")
    ap.add_argument("--segments", type=int, default=4)
    ap.add_argument("--mesh-study", action="store_true", help="section-mesh error vs triangles instead")
    ap.add_argument("--fresh-process", action="store_true", help="each link and model in a new process")
    ap.add_argument("--repeat", type=int, default=1, help="repetitions; the one of least CPU is printed")
    ap.add_argument("--one", nargs=2, help=argparse.SUPPRESS)   # (link, model): the child of --fresh-process
    args = ap.parse_args()
    if args.one:
        _one(*args.one, args.segments)
        return
    print(f"load before: {_load()}")
    if args.fresh_process:
        _fresh(args.geometry or sorted(glob.glob("geometry/*.toml")), args.segments, args.repeat)
        print(f"load after: {_load()}")
        return

    w, c = time.perf_counter(), time.process_time()
    import importlib

    import gmsh  # noqa: F401

    from linkfea.materials import beam_moduli, region_beam_moduli
    from linkfea.models import PartModuli
    from linkfea.models.section_cache import using_store
    from linkfea.shapes import family
    from linkfea.spec import load_link
    single_beam, multibeam, beam_models = _models()
    print(f"imports: {time.perf_counter() - w:.2f} s wall, {time.process_time() - c:.2f} s CPU (once per process)")

    cuts = importlib.import_module("linkfea.models.cuts")
    secs = importlib.import_module("linkfea.models.sections")
    st = Stages()
    planes = [0]
    real_cut = cuts.link_cut

    def counted(fam, params, plan, **kw):   # the planes of each boolean
        def plan2(features):
            xs = plan(features)
            planes[0] += len(xs)
            return xs
        if not callable(plan):
            planes[0] += len(plan)
            return real_cut(fam, params, plan, **kw)
        return real_cut(fam, params, plan2, **kw)
    cuts.link_cut = counted
    st.wrap(cuts, "link_cut", "cut")
    st.wrap(cuts, "link_region_sections", "cut")
    stored = st.wrap(secs, "_stored", "sections")   # the memoised original (clear it, count its misses)
    composite = st.wrap(secs, "_composite_cached", "sections")   # composite pieces of several materials

    files = args.geometry or sorted(glob.glob("geometry/*.toml"))
    if args.mesh_study:
        _mesh_study(files, args.segments)
        print(f"load after: {_load()}")
        return
    print(f"{'link':28s} {'model':9s} {'state':5s} {'total wall':>10s} {'CPU':>6s} | "
          f"{'cut':>11s} {'sections':>11s} {'rest':>11s} (wall/CPU s)  distinct sections, planes")
    for path in files:
        spec = load_link(path)
        laws = spec.region_laws()
        E, G, nu, _ = beam_moduli(laws)
        per = region_beam_moduli(laws)   # as the pipeline: composite sections when the regions differ
        regions = {k: PartModuli(*v) for k, v in per.items()} if len(set(per.values())) > 1 else None
        fam = family(spec.family)
        params = dict(spec.params)
        name = os.path.basename(path)[:-5] + (" (composite)" if regions else "")
        for model in ("beam", "multibeam", "both"):
            rows = {}
            for _ in range(args.repeat):   # each repetition: a fresh store, cold then warm
                with tempfile.TemporaryDirectory() as root:
                    for state in ("cold", "warm"):
                        stored.cache_clear()
                        composite.cache_clear()
                        secs._cached.cache_clear()
                        st.wall.clear()
                        st.cpu.clear()
                        planes[0] = 0
                        w, c = time.perf_counter(), time.process_time()
                        with using_store(root):
                            if model == "beam":
                                single_beam(fam, params, E, nu, G=G, regions=regions)
                            elif model == "multibeam":
                                multibeam(fam, params, E, nu, G=G, n=args.segments, regions=regions)
                            else:
                                beam_models(fam, params, E, nu, G=G, n=args.segments, regions=regions)
                        tw, tc = time.perf_counter() - w, time.process_time() - c
                        n = stored.cache_info().misses + composite.cache_info().misses
                        row = (tc, tw, dict(st.wall), dict(st.cpu), n, planes[0])
                        if state not in rows or tc < rows[state][0]:   # the repetition of least CPU
                            rows[state] = row
            for state in ("cold", "warm"):
                tc, tw, wall, cpu, n, npl = rows[state]
                wall, cpu = defaultdict(float, wall), defaultdict(float, cpu)
                rw = tw - wall["cut"] - wall["sections"]
                rc = tc - cpu["cut"] - cpu["sections"]
                print(f"{name:28s} {model:9s} {state:5s} {tw:10.2f} {tc:6.2f} | "
                      f"{wall['cut']:5.2f}/{cpu['cut']:5.2f} {wall['sections']:5.2f}/"
                      f"{cpu['sections']:5.2f} {rw:5.2f}/{rc:5.2f}  {n}, {npl}", flush=True)
    print(f"load after: {_load()}")


def _one(path: str, model: str, n: int) -> None:
    """In a fresh process: the imports, then ``model`` of ``path`` with an empty section store."""
    w, c = time.perf_counter(), time.process_time()
    from linkfea.materials import beam_moduli, region_beam_moduli
    from linkfea.models import PartModuli
    from linkfea.models.section_cache import using_store
    from linkfea.shapes import family
    from linkfea.spec import load_link
    single_beam, multibeam, beam_models = _models()
    iw, ic = time.perf_counter() - w, time.process_time() - c
    spec = load_link(path)
    laws = spec.region_laws()
    E, G, nu, _ = beam_moduli(laws)
    per = region_beam_moduli(laws)
    regions = {k: PartModuli(*v) for k, v in per.items()} if len(set(per.values())) > 1 else None
    fam, params = family(spec.family), dict(spec.params)
    with tempfile.TemporaryDirectory() as root, using_store(root):
        w, c = time.perf_counter(), time.process_time()
        if model == "beam":
            single_beam(fam, params, E, nu, G=G, regions=regions)
        elif model == "multibeam":
            multibeam(fam, params, E, nu, G=G, n=n, regions=regions)
        else:
            beam_models(fam, params, E, nu, G=G, n=n, regions=regions)
        mw, mc = time.perf_counter() - w, time.process_time() - c
    print(f"{iw:.3f} {ic:.3f} {mw:.3f} {mc:.3f}")


def _fresh(files, n, repeat=1) -> None:
    import subprocess
    import sys

    print(f"{'link':28s} {'model':9s} {'imports wall/CPU':>17s} {'model wall/CPU':>15s} (s; fresh process, empty store)")
    for path in files:
        for model in ("beam", "multibeam", "both"):
            best = None
            for _ in range(repeat):
                out = subprocess.run([sys.executable, __file__, "--one", path, model, "--segments", str(n)],
                                     capture_output=True, text=True, check=True).stdout.split()
                got = tuple(map(float, out[-4:]))
                if best is None or got[3] < best[3]:
                    best = got
            iw, ic, mw, mc = best
            print(f"{os.path.basename(path)[:-5]:28s} {model:9s} {iw:8.2f}/{ic:5.2f}    {mw:8.2f}/{mc:5.2f}", flush=True)


def _mesh_study(files, n, levels=(40, 80, 150, 300, 600), ref=1200):
    import importlib

    import numpy as np
    from shapely import wkb

    from linkfea.materials import beam_moduli
    from linkfea.models import multibeam, single_beam
    from linkfea.models.sections import _cached, shape_key
    from linkfea.shapes import family
    from linkfea.spec import load_link

    mb = importlib.import_module("linkfea.models.cuts")   # the beam models' cutter solves the sections
    seen = {}
    orig = mb.section_properties

    def record(poly, **kw):
        for part in getattr(poly, "geoms", [poly]):
            k, _ = shape_key(part)
            seen.setdefault(k, (path, kw.get("nu", 0.3)))
        return orig(poly, **kw)
    mb.section_properties = record
    for path in files:
        spec = load_link(path)
        E, G, nu, _ = beam_moduli(spec.region_laws())
        fam = family(spec.family)
        single_beam(fam, dict(spec.params), E, nu, G=G)
        multibeam(fam, dict(spec.params), E, nu, G=G, n=n)
    mb.section_properties = orig
    worst = {e: dict(j=0.0, ky=0.0, kz=0.0, sc=0.0, ms=0.0) for e in levels}
    for k, (path, nu) in seen.items():
        r = _cached(k, nu, ref)
        b = wkb.loads(k).bounds
        size = float(np.hypot(b[2] - b[0], b[3] - b[1]))
        for e in levels:
            c = time.process_time()
            s = _cached(k, nu, e)
            w = worst[e]
            w["ms"] += (time.process_time() - c) * 1e3 / len(seen)
            w["j"] = max(w["j"], abs(s.j / r.j - 1))
            w["ky"] = max(w["ky"], abs(s.ky / r.ky - 1))
            w["kz"] = max(w["kz"], abs(s.kz / r.kz - 1))
            w["sc"] = max(w["sc"], float(np.hypot(*np.subtract(s.shear_centre, r.shear_centre))) / size)
    print(f"{len(seen)} distinct section parts of {len(files)} links, reference {ref} triangles")
    print(f"{'triangles':>9s} {'J':>8s} {'ky':>8s} {'kz':>8s} {'sc/size':>8s} {'CPU ms':>7s}")
    for e in levels:
        w = worst[e]
        print(f"{e:9d} {w['j']:8.1e} {w['ky']:8.1e} {w['kz']:8.1e} {w['sc']:8.1e} {w['ms']:7.1f}")


if __name__ == "__main__":
    main()
