"""``linkfea sweep`` throughput: designs per hour, scaling, Dask overhead per task, cached re-run.

Run: ``python benchmarks/bench_sweep.py [--size MM] [--points N]``.  In throw-away folders:

1. a ``N``-point (default 24) sweep of the 300×20×10 box bar (width × height × length grid, P2 at
   ``--size``) with 1 worker, 2 workers and 1 worker again, each into an empty cache: designs per hour
   and the scaling efficiency ``t1 / t2`` with the faster 1-worker run (the ideal on 2 cores is 2;
   FEA-bound points should reach ≥ 1.7), end to end and for the task phase alone;
2. the same sweep through a ``dask scheduler`` + two ``dask worker --nthreads 1`` on 127.0.0.1;
3. Dask's overhead per task: 200 cache-hit FEA tasks through one local worker against the same
   call made directly in this process (per task, ms);
4. the re-run of sweep 1 served from its cache (the whole sweep, s);
5. a control without Dask: three box characterisations in one plain process, alone and with two such
   processes at once: the parallelism this machine actually gives (on an idle 2-core machine the pair
   takes as long as one alone; on a shared one it shows why a sweep cannot scale there).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

BOX = """[link]
family = "box"
length = 300.0
width = 20.0
height = 10.0
[material]
name = "steel"
[mesh]
size = {size}
order = 2
[reference]
model = "rigid"
"""


def _files(tmp: Path, size: float, points: int) -> Path:
    (tmp / "box.toml").write_text(BOX.format(size=size))
    widths = [14.0, 16.0, 18.0, 20.0, 22.0, 24.0][: max(1, points // 4)]
    (tmp / "s.toml").write_text(
        "[sweep]\nlink = \"box.toml\"\n[sweep.parameters]\n"
        f"\"link.width\" = {widths}\n\"link.height\" = [8.0, 10.0]\n\"link.length\" = [250.0, 300.0]\n")
    return tmp / "s.toml"


def _run(sw, cache, **kw):
    from linkfea.sweep import run_sweep

    t = time.perf_counter()
    out = run_sweep(sw, Path(cache).parent / f"out-{time.time_ns()}", cache=cache, dashboard=False, plots=False, **kw)
    return time.perf_counter() - t, out


def _scheduler(tmp: Path):
    sched = tmp / "scheduler.json"
    exe = Path(sys.executable).parent / "dask"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    procs = [subprocess.Popen([str(exe), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(sched)], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    while not (sched.exists() and sched.stat().st_size):
        time.sleep(0.1)
    for i in range(2):
        procs.append(subprocess.Popen([str(exe), "worker", "--scheduler-file", str(sched), "--nthreads", "1",
                                       "--host", "127.0.0.1", "--no-dashboard"], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    from distributed import Client

    with Client(scheduler_file=str(sched)) as c:
        c.wait_for_workers(2, timeout=120)
    return sched, procs


CONTROL = """
import sys, time
sys.path.insert(0, {root!r})
from linkfea.characterise import characterise
from linkfea.cluster import pinned
g = {geom!r}
characterise(g, size=6.0, cache=False)
t = time.perf_counter()
with pinned():
    for k in range(3):
        characterise(g, size=4.0 + k / 1000, cache=False)
print(time.perf_counter() - t)
"""


def _control() -> tuple[float, list[float]]:
    code = CONTROL.format(root=str(ROOT), geom=str(ROOT / "geometry" / "box_300x20x10.toml"))
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    run = lambda: subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)  # noqa: E731
    alone = float(run().communicate()[0])
    pair = [run(), run()]
    return alone, [float(p.communicate()[0]) for p in pair]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", type=float, default=5.0)
    ap.add_argument("--points", type=int, default=24)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        sw = _files(tmp, args.size, args.points)
        # 1 worker, 2 workers, 1 worker again (fresh caches): the faster 1-worker run is t1, so a
        # first run that pays one-off costs (file cache, imports) cannot inflate the scaling
        t1, o1 = _run(sw, tmp / "c1", workers=1)
        n = len(o1.run.rows)
        t2, o2 = _run(sw, tmp / "c2", workers=2)
        t1b, o1b = _run(sw, tmp / "c1b", workers=1)
        print(f"  1-worker runs: {t1:.1f} s and {t1b:.1f} s (the faster one is used)")
        if t1b < t1:
            t1, o1 = t1b, o1b
        strip = lambda rows: [{k: v for k, v in r.items() if k not in ("seconds", "fea_computed")} for r in rows]  # noqa: E731
        assert strip(o1.run.rows) == strip(o2.run.rows)
        fea = [r["seconds"] for r in o1.run.rows]
        print(f"{n}-point box sweep, P2 {args.size:g} mm, {o1.run.rows[0]['dofs']}-{max(r['dofs'] for r in o1.run.rows)} DOF")
        fea2 = [r["seconds"] for r in o2.run.rows]
        print(f"  1 local worker : {t1:6.1f} s  {3600 * n / t1:7.0f} designs/h  (FEA task wall time {min(fea):.2f}-{max(fea):.2f} s, "
              f"sum {sum(fea):.1f} s)")
        print(f"  2 local workers: {t2:6.1f} s  {3600 * n / t2:7.0f} designs/h  scaling t1/t2 = {t1 / t2:.2f}  "
              f"(FEA task wall time sum {sum(fea2):.1f} s: {sum(fea2) / sum(fea):.2f}x the 1-worker sum; >1 = the "
              f"workers compete for cores)")
        s1, s2 = o1.run.summary, o2.run.summary
        print(f"  of which: cluster start {s1['cluster_start_seconds']:.1f} / {s2['cluster_start_seconds']:.1f} s; "
              f"task phase (first submit to last result) {s1['tasks_seconds']:.1f} / {s2['tasks_seconds']:.1f} s: "
              f"scaling {s1['tasks_seconds'] / s2['tasks_seconds']:.2f}; the rest (plan, outputs, shut-down "
              f"overlapped with the outputs) {t1 - s1['cluster_start_seconds'] - s1['tasks_seconds']:.1f} / "
              f"{t2 - s2['cluster_start_seconds'] - s2['tasks_seconds']:.1f} s")
        try:
            print(f"  load average during the runs: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        except OSError:  # pragma: no cover
            pass
        sched, procs = _scheduler(tmp)
        try:
            ts, os_ = _run(sw, tmp / "c3", scheduler=str(sched))
            assert strip(os_.run.rows) == strip(o1.run.rows)
            print(f"  scheduler + 2 workers (loopback): {ts:6.1f} s  {3600 * n / ts:7.0f} designs/h  t1/t = {t1 / ts:.2f}; "
                  f"task phase {os_.run.summary['tasks_seconds']:.1f} s: "
                  f"scaling {o1.run.summary['tasks_seconds'] / os_.run.summary['tasks_seconds']:.2f}")
        finally:
            for p in procs:
                p.terminate()
            for p in procs:
                p.wait(timeout=30)
        # cluster start-up
        from distributed import Client, LocalCluster

        t = time.perf_counter()
        cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None)
        client = Client(cluster)
        t_start = time.perf_counter() - t
        # per-task overhead: cache-hit FEA tasks through Dask vs direct
        from linkfea.sweep import load_sweep, make_plan
        from linkfea.sweep.execute import _fea_entry
        from linkfea.sweep.tasks import fea_task

        task = next(iter(make_plan(load_sweep(sw)).tasks.values()))
        a = (dict(task.document), task.source, dict(task.options), task.force, str(tmp / "c1"))
        reps = 200
        fea_task(*a)
        t = time.perf_counter()
        for _ in range(reps):
            fea_task(*a)
        direct = (time.perf_counter() - t) / reps
        client.submit(_fea_entry, *a, pure=False).result()
        t = time.perf_counter()
        futs = [client.submit(_fea_entry, *a, pure=False) for _ in range(reps)]
        client.gather(futs)
        dask_batch = (time.perf_counter() - t) / reps
        t = time.perf_counter()
        for _ in range(50):
            client.submit(_fea_entry, *a, pure=False).result()
        dask_serial = (time.perf_counter() - t) / 50
        client.close()
        cluster.close()
        print(f"  local cluster start-up (1 worker): {t_start:.2f} s")
        print(f"  per task (cache-hit FEA task): direct {1e3 * direct:.1f} ms; through Dask {1e3 * dask_batch:.1f} ms "
              f"batched (overhead {1e3 * (dask_batch - direct):+.1f} ms), {1e3 * dask_serial:.1f} ms one at a time "
              f"(overhead {1e3 * (dask_serial - direct):+.1f} ms)")
        alone, pair = _control()
        print(f"  control without Dask (3 FEA, P2 4 mm): one process alone {alone:.1f} s; two at once "
              f"{pair[0]:.1f} s and {pair[1]:.1f} s: throughput x{2 * alone / max(pair):.2f} from the second core")
        tr, orr = _run(sw, tmp / "c1", workers=2)
        print(f"  re-run served from the cache: {tr:.2f} s for {n} designs ({orr.run.summary['resumed']} resumed, "
              f"no cluster: {orr.run.executor['kind'] == 'none'})")


if __name__ == "__main__":
    main()
