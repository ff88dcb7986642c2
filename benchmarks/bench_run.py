"""``linkfea run`` of a study end to end: cold and warm compliance cache, in this process vs a local cluster.

Run: ``python benchmarks/bench_run.py [STUDY.toml] [--repeat N] [--workers 1 2 auto]``.  Each case is a
fresh ``linkfea run`` process (interpreter start-up and imports included, as a user sees it) on a
throw-away cache: ``cold`` on an empty one (every FEA link meshed and solved), ``warm`` on the one the
cold run filled (only the plots and reports are redone).  The cases are interleaved, ``--repeat`` times,
because this VM's speed drifts by up to 1.5x within minutes: compare the columns of one row, not runs of
different days.  Printed per case: wall seconds, CPU seconds of the process and its workers, peak
memory of the largest process, the run's own stage timings from ``provenance.json`` (links, cluster
start, reports = total - before reports) and the executor it chose; then the median ratio of each
executor to ``--workers 1``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def one(study: str, workers: str, cache: Path, out: Path) -> dict:
    cmd = [sys.executable, "-m", "linkfea.cli", "run", study, "--cache", str(cache), "--out", str(out), "-q"]
    if workers != "auto":
        cmd += ["--workers", workers]
    # through a fresh interpreter that reports its children's resource use (this process's own
    # RUSAGE_CHILDREN peak would be the largest of all runs so far)
    probe = ("import json, resource, subprocess, sys, time; t = time.perf_counter(); "
             "subprocess.run(sys.argv[1:], check=True); w = time.perf_counter() - t; "
             "u = resource.getrusage(resource.RUSAGE_CHILDREN); "
             "print(json.dumps([w, u.ru_utime + u.ru_stime, u.ru_maxrss / 1024]))")
    done = subprocess.run([sys.executable, "-c", probe, *cmd], check=True, cwd=ROOT, capture_output=True, text=True)
    wall, cpu, peak = json.loads(done.stdout.strip().splitlines()[-1])
    prov = json.loads((out / "provenance.json").read_text())
    tm = prov["timings"]
    return {"wall": wall, "cpu": cpu, "peak_mb": peak, "links": tm["links"], "start": tm.get("executor_start", 0.0),
            "reports": wall - tm["total_before_reports"], "executor": prov["executor"]}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("study", nargs="?", default=str(ROOT / "pipelines" / "orthoglide.toml"))
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--workers", nargs="+", default=["1", "2", "auto"])
    args = ap.parse_args(argv)
    rows: dict[tuple[str, str], list[dict]] = {}
    with tempfile.TemporaryDirectory(prefix="linkfea-bench-run-") as tmp:
        for r in range(args.repeat):
            for w in args.workers:
                base = Path(tmp) / f"{w}-{r}"
                for state in ("cold", "warm"):
                    got = one(args.study, w, base / "cache", base / f"out-{state}")
                    rows.setdefault((w, state), []).append(got)
                    print(f"repeat {r + 1}, --workers {w:>4}, {state}: {got['wall']:5.1f} s wall, {got['cpu']:5.1f} s CPU, "
                          f"links {got['links']:4.1f} s, cluster start {got['start']:3.1f} s, "
                          f"executor {got['executor'].get('kind')} ({got['executor'].get('workers')})", flush=True)
    print(f"\n{'workers':>8} {'cache':>5} {'wall s':>7} {'CPU s':>6} {'links s':>8} {'start s':>8} "
          f"{'rest s':>7} {'peak MB':>8} {'vs 1':>6}")
    for (w, state), runs in rows.items():
        med = {k: statistics.median(r[k] for r in runs) for k in ("wall", "cpu", "links", "start", "reports", "peak_mb")}
        ref = statistics.median(r["wall"] for r in rows.get(("1", state), runs))
        print(f"{w:>8} {state:>5} {med['wall']:7.1f} {med['cpu']:6.1f} {med['links']:8.1f} {med['start']:8.1f} "
              f"{med['reports']:7.1f} {med['peak_mb']:8.0f} {med['wall'] / ref:6.2f}")
    print("\nrest = wall - (load + links + assembly): imports, plots, reports; peak MB: the largest single process")


if __name__ == "__main__":
    main()
