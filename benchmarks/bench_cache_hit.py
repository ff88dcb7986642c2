"""Cache hit vs miss for one link: seconds for the first (FEA) and second (cache) run.

Run: ``python benchmarks/bench_cache_hit.py [GEOMETRY.toml] [--size MM]``.  Prints the time of
the computed run, of the in-process hit, and of a fresh ``linkfea link`` process on a hit
(interpreter start-up included), in a throw-away cache folder.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("geometry", nargs="?", default=str(ROOT / "geometry" / "box_300x20x10.toml"))
    ap.add_argument("--size", type=float, default=None)
    args = ap.parse_args()
    from linkfea.cache import Cache
    from linkfea.characterise import characterise

    with tempfile.TemporaryDirectory() as tmp:
        cache = Cache(tmp, bundled=())
        t = time.perf_counter()
        miss = characterise(args.geometry, size=args.size, cache=cache)
        t_miss = time.perf_counter() - t
        t = time.perf_counter()
        hit = characterise(args.geometry, size=args.size, cache=cache)
        t_hit = time.perf_counter() - t
        assert hit.cached and (hit.compliance == miss.compliance).all()
        cmd = [sys.executable, "-m", "linkfea.cli", "link", args.geometry, "--cache", tmp, "-q"]
        if args.size:
            cmd += ["--size", str(args.size)]
        t = time.perf_counter()
        subprocess.run(cmd, check=True)
        t_cli = time.perf_counter() - t
    print(f"{Path(args.geometry).name}: {miss.mesh['dofs']} DOFs")
    print(f"computed           {t_miss:8.3f} s  ({', '.join(f'{k} {v:.2f}' for k, v in miss.timings.items())})")
    print(f"hit, in process    {t_hit:8.3f} s  (ratio {t_miss / t_hit:,.0f}x)")
    print(f"hit, fresh process {t_cli:8.3f} s  (python start-up and imports included)")


if __name__ == "__main__":
    main()
