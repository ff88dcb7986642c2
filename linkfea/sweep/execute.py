"""Running a sweep's plan on Dask distributed.

Order of work:

1. design points already finished (their row is in ``<cache>/sweep-designs`` under the design's
   content key) are taken as they are: an interrupted sweep resumes;
2. each distinct FEA task still needed is looked up in the compliance cache by the client; the
   rest run on the cluster (:func:`linkfea.sweep.tasks.fea_task`);
3. a design whose FEA tasks are done is assembled (study sweeps: :func:`~linkfea.sweep.tasks.design_task`
   on the cluster; link sweeps: its row is read off the FEA payload on the client).

The cluster is a :class:`distributed.LocalCluster` of single-threaded worker processes on 127.0.0.1
(``workers`` of them), or an existing cluster at ``scheduler`` (``tcp://host:port`` or a scheduler
file).  No cluster is started when everything is cached.  Workers write the compliance cache
themselves (a shared folder: on a multi-machine cluster ``--cache`` must be on a shared file
system) and return the payloads; the client stores every payload it receives too, so a cluster
without a shared folder still fills the client's cache.  :meth:`linkfea.cache.Cache.put` is atomic
(temporary folder + ``os.replace``); when two writers race on one key the second ``os.replace``
fails on the non-empty target, the second writer checks the installed entry and discards its copy:
one valid entry per key.
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from ..cache import Cache, CacheWarning, default_cache
from ..cluster import default_workers as workers_for
from ..cluster import start_client, stop
from ..errors import CacheError
from .plan import Design, Plan
from .tasks import design_task, fea_task, link_row

logger = logging.getLogger(__name__)

#: Sub-folder of the cache root holding finished design rows (resume; ``linkfea cache list`` skips it).
DESIGN_STORE = "sweep-designs"
#: DOFs assumed for a link whose DOF count is not known yet (not in the cache).
DEFAULT_DOFS = 300_000


class Reporter:
    """Progress hooks (no-ops); the CLI shows them with rich."""

    def start(self, *, fea_tasks: int, designs: int, resumed: int, executor: Mapping[str, Any]) -> None: ...

    def fea_done(self, ok: bool) -> None: ...

    def design_done(self, row: Mapping[str, Any], total: int) -> None: ...


@dataclass(frozen=True, eq=False)
class SweepRun:
    """The rows (design order), counts, and how it ran.

    ``summary``: ``designs``, ``ok``, ``failed``, ``resumed`` (rows taken from the store),
    ``fea_tasks`` (distinct FEA tasks the remaining designs need), ``fea_computed`` (FEA actually
    run, not served from a cache), ``fea_cached``, ``design_tasks``, ``seconds`` (the whole run),
    ``cluster_start_seconds`` (starting or reaching the cluster) and ``tasks_seconds`` (first task
    submitted to last result: the part that scales with the workers).
    """

    rows: tuple[dict, ...]
    summary: Mapping[str, Any]
    executor: Mapping[str, Any] = field(default_factory=dict)


def default_workers(plan: Plan, cache) -> int:
    """The cores, capped by the available memory over a per-task estimate from the largest link's DOFs
    (:func:`linkfea.cluster.default_workers`)."""
    dofs = DEFAULT_DOFS
    known = [cache.get(k) for k in plan.tasks]
    known = [p.get("mesh", {}).get("dofs") for p in known if p]
    if known and len(known) == len(plan.tasks):
        dofs = max(int(d) for d in known if d) if any(known) else DEFAULT_DOFS
    return workers_for(dofs)


def _base_row(d: Design) -> dict[str, Any]:
    return {"design": d.index, **d.values}


def run_plan(plan: Plan, *, cache=None, workers: int | None = None, scheduler: str | None = None,
             reporter: Reporter | None = None, dashboard: bool = True,
             on_design: Callable[[Mapping[str, Any]], None] | None = None,
             closing: list | None = None) -> SweepRun:
    """Run ``plan`` (see the module docstring) and return every design's row.

    Parameters
    ----------
    cache
        A :class:`linkfea.cache.Cache`, a folder, or ``None`` (the default cache).
    workers
        Worker processes of the local cluster (default :func:`default_workers`); ignored with ``scheduler``.
    scheduler
        ``tcp://HOST:PORT`` or a scheduler file of an existing Dask cluster.
    reporter
        Progress hooks.
    on_design
        Called with each finished row (after it is stored).
    closing
        A list: the local cluster is then shut down in a background thread appended to it (its
        worker processes take 1-4 s to exit), so the caller can write its outputs meanwhile and
        ``join`` the thread afterwards. ``None``: shut down before returning.
    """

    t0 = time.perf_counter()
    rep = reporter or Reporter()
    store = cache if isinstance(cache, Cache) else default_cache(cache)
    dstore = Cache(store.root / DESIGN_STORE, bundled=())
    designs = plan.designs
    rows: dict[int, dict] = {}
    for d in designs:
        got = dstore.get(d.key)
        if got is not None and isinstance(got.get("row"), dict):
            rows[d.index] = got["row"]
    resumed = len(rows)
    todo = [d for d in designs if d.index not in rows]
    needed = {k for d in todo for k in d.fea.values()}
    payloads: dict[str, dict] = {}
    fea_errors: dict[str, str] = {}
    for k in sorted(needed):
        p = store.get(k)
        if p is not None:
            payloads[k] = p
    fea_cached = len(payloads)
    to_run = [plan.tasks[k] for k in sorted(needed) if k not in payloads]
    counts = {"fea_computed": 0, "fea_worker_hits": 0, "design_tasks": 0}
    new_fea: dict[str, int] = {}  # key -> 1 if computed, for attribution to the first design using it

    def finish(d: Design, row: dict) -> None:
        rows[d.index] = row
        if row.get("status") == "ok":
            try:
                dstore.put(d.key, {"row": row, "key_material": dict(d.material)})
            except CacheError as exc:  # disk trouble: a warning line, recomputed next time
                warnings.warn(f"design {d.index} not cached: {exc}", CacheWarning, stacklevel=2)
        rep.design_done(row, len(designs))
        if on_design is not None:
            on_design(row)

    def seconds_of(d: Design) -> float:
        return float(sum(fea_seconds.get(k, 0.0) for k in set(d.fea.values()) if plan.tasks[k].first_design == d.index))

    def fea_count(d: Design) -> int:
        return sum(new_fea.get(k, 0) for k in set(d.fea.values()) if plan.tasks[k].first_design == d.index)

    fea_seconds: dict[str, float] = {}

    def ready(d: Design):
        """The design's row now, ``None`` if it needs an assembly task, or a failed row."""
        errs = [f"{name}: {fea_errors[k]}" for name, k in d.fea.items() if k in fea_errors]
        if errs:
            return {**_base_row(d), "status": "failed", "error": "; ".join(errs), "seconds": seconds_of(d),
                    "fea_computed": fea_count(d)}
        if plan.sweep.kind == "link":
            t = plan.tasks[d.fea["link"]]
            return {**_base_row(d), "status": "ok", "error": None, "seconds": seconds_of(d),
                    "fea_computed": fea_count(d), **link_row(payloads[d.fea["link"]], t.density)}
        return None

    executor: dict[str, Any] = {"kind": "none", "workers": 0}
    timing: dict[str, float] = {}
    waiting = [d for d in todo]
    # everything local first: rows whose FEA is all cached (link sweeps), then the cluster
    need_cluster = bool(to_run) or plan.sweep.kind == "study" and bool(todo)
    client = cluster = None
    submitted: list = []
    try:
        if need_cluster:
            n = workers or default_workers(plan, store)
            t_start = time.perf_counter()
            client, cluster, executor = start_client(n, scheduler, dashboard)
            timing["start_seconds"] = time.perf_counter() - t_start
        rep.start(fea_tasks=len(to_run), designs=len(designs), resumed=resumed, executor=executor)
        for d in list(waiting):
            if all(k in payloads for k in d.fea.values()):
                row = ready(d)
                if row is not None:
                    waiting.remove(d)
                    finish(d, row)
        if client is None:
            return _result(plan, rows, resumed, fea_cached, counts, executor, t0, needed, timing)
        from distributed import as_completed  # lazy: dask distributed starts only for a sweep that runs

        root = str(store.root)
        t_tasks = time.perf_counter()
        meta: dict[str, tuple[str, Any]] = {}
        futs = []
        for t in to_run:
            f = client.submit(_fea_entry, dict(t.document), t.source, dict(t.options), t.force, root,
                              key=f"linkfea-fea-{t.key}", pure=False)
            meta[f.key] = ("fea", t.key)
            futs.append(f)
            submitted.append(f)
        ac = as_completed(futs)

        def submit_design(d: Design) -> None:
            fea = {name: payloads[k] for name, k in d.fea.items()}
            dens = {name: plan.tasks[k].density for name, k in d.fea.items()}
            f = client.submit(_design_entry, dict(d.document), str(plan.sweep.base), fea, dens, root,
                              key=f"linkfea-design-{d.key}", pure=False)
            meta[f.key] = ("design", d)
            submitted.append(f)
            counts["design_tasks"] += 1
            ac.add(f)

        for d in list(waiting):
            if all(k in payloads for k in d.fea.values()):
                waiting.remove(d)
                submit_design(d)
        for fut in ac:
            kind, ident = meta[fut.key]
            res = _outcome(fut)
            if kind == "fea":
                if res.get("ok"):
                    p = res["payload"]
                    payloads[ident] = p
                    new_fea[ident] = int(bool(res.get("computed")))
                    counts["fea_computed"] += int(bool(res.get("computed")))
                    counts["fea_worker_hits"] += int(not res.get("computed"))
                    if p.get("key") != ident:  # a worker with other library versions: another key
                        logger.warning("FEA task %s came back under key %s (the worker's versions differ); "
                                       "not stored in the client's cache", ident[:12], str(p.get("key"))[:12])
                    elif store.get(ident) is None:  # a cluster without the shared folder
                        store.store(ident, p)
                else:
                    fea_errors[ident] = res["error"]
                fea_seconds[ident] = float(res.get("seconds", 0.0))
                rep.fea_done(bool(res.get("ok")))
                for d in list(waiting):
                    if all(k in payloads or k in fea_errors for k in d.fea.values()):
                        waiting.remove(d)
                        row = ready(d)
                        if row is not None:
                            finish(d, row)
                        else:
                            submit_design(d)
            else:
                d = ident
                base = {**_base_row(d), "seconds": seconds_of(d) + float(res.get("seconds", 0.0)),
                        "fea_computed": fea_count(d)}
                if res.get("ok"):
                    finish(d, {**base, "status": "ok", "error": None, **res["row"]})
                else:
                    finish(d, {**base, "status": "failed", "error": res["error"]})
        timing["tasks_seconds"] = time.perf_counter() - t_tasks
        return _result(plan, rows, resumed, fea_cached, counts, executor, t0, needed, timing)
    finally:
        if client is not None:
            try:
                pending = [f for f in submitted if not f.done()]
                if pending:  # interrupted: do not leave our tasks on a user's cluster
                    client.cancel(pending)
            finally:
                stop(client, cluster, closing)


def _outcome(fut) -> dict[str, Any]:
    """A task's result dict; a task Dask gave up on (e.g. its workers kept dying) as a failure."""
    if fut.status == "finished":
        return fut.result()
    try:
        exc = fut.exception()
    except Exception as e:  # pragma: no cover
        exc = e
    return {"ok": False, "error": f"task failed on the cluster: {type(exc).__name__}: {' '.join(str(exc).split())}"}


def _fea_entry(*args):

    return fea_task(*args)


def _design_entry(*args):

    return design_task(*args)


def _result(plan, rows, resumed, fea_cached, counts, executor, t0, needed, timing) -> SweepRun:
    ordered = tuple(rows[d.index] for d in plan.designs if d.index in rows)
    failed = sum(r.get("status") != "ok" for r in ordered)
    summary = {"designs": len(plan.designs), "finished": len(ordered), "ok": len(ordered) - failed,
               "failed": failed, "resumed": resumed, "fea_tasks": len(needed),
               "fea_computed": counts["fea_computed"], "fea_cached": fea_cached + counts["fea_worker_hits"],
               "design_tasks": counts["design_tasks"], "seconds": time.perf_counter() - t0,
               "cluster_start_seconds": timing.get("start_seconds", 0.0),
               "tasks_seconds": timing.get("tasks_seconds", 0.0)}
    return SweepRun(ordered, summary, dict(executor))
