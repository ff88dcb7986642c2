"""Dask distributed for every stage that runs in parallel: ``linkfea run``, ``sweep`` and ``calibrate``.

* :func:`start_client` / :func:`cluster_client` — a :class:`distributed.LocalCluster` of
  single-threaded worker processes on 127.0.0.1, or an existing cluster at a user's scheduler
  address (``tcp://HOST:PORT`` or a scheduler file);
* :func:`map_ordered` — ``[fn(*a) for a in args]`` on a client (or in this process with ``None``),
  results in argument order, progress as tasks finish;
* :func:`pinned` — one native thread (BLAS/LAPACK/MKL/OpenMP, numba) inside a task: the sparse
  direct solvers are not bitwise reproducible across thread counts, so a pinned task gives the same
  number whatever executor or worker count runs it;
* :func:`default_workers` — the cores, capped by the available memory over a per-task estimate.

Nothing here aims traffic anywhere but 127.0.0.1, unless the user names a scheduler.
"""

from __future__ import annotations

import contextlib
import logging
import os
import threading
from pathlib import Path
from typing import Any, Callable

from .bounds import MAX_WORKERS
from .errors import InputError, check_number

#: Environment of the local cluster's worker processes (Dask already sets OMP/MKL/OPENBLAS to 1).
WORKER_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
              "NUMBA_NUM_THREADS": "1"}
#: Native threads per task (see :func:`pinned`).
TASK_THREADS = 1
#: Rough peak memory of one FEA task per DOF (PARDISO factor of a P2 tetra mesh), bytes, plus a base.
BYTES_PER_DOF = 4000
TASK_BASE_BYTES = 400e6
#: How long a client keeps trying a user's scheduler before the run is refused (it may be starting).
CONNECT_TIMEOUT = "20s"


@contextlib.contextmanager
def pinned(threads: int = TASK_THREADS):
    """Limit BLAS/OpenMP/MKL and numba to ``threads`` inside the block."""
    from threadpoolctl import threadpool_limits  # lazy: only a worker's task pins its threads

    old = None
    try:
        import numba  # lazy: numba is heavy (~0.5 s)

        old = numba.get_num_threads()
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    except Exception:  # pragma: no cover - numba missing or not initialisable
        numba = None
    try:
        with threadpool_limits(limits=threads):
            yield
    finally:
        if numba is not None and old is not None:
            numba.set_num_threads(old)


def check_workers(workers):
    """``--workers`` through :func:`~linkfea.errors.check_number` (1 .. :data:`linkfea.bounds.MAX_WORKERS`:
    a Dask worker process each, ~0.3-2 GB with its FEA); ``None`` stays ``None``."""
    if workers is None:
        return None
    return check_number(workers, field="--workers", minimum=1, exclusive=False, integer=True, maximum=MAX_WORKERS)


def default_workers(dofs: int) -> int:
    """The cores, capped by the available memory over the estimate of one task of ``dofs`` DOFs."""
    import psutil  # lazy: only sizing a local cluster needs it

    cores = os.cpu_count() or 1
    per = TASK_BASE_BYTES + BYTES_PER_DOF * int(dofs)
    by_mem = int(psutil.virtual_memory().available // per)
    return max(1, min(cores, by_mem))


def start_client(workers: int, scheduler: str | None, dashboard: bool = False):
    """``(client, cluster or None, executor info)``: the cluster at ``scheduler``, else a new local one.

    The info dict (``kind`` ``"scheduler"`` or ``"local"``, ``address``, ``workers``, ``dashboard``)
    goes into the run's provenance.  An unreachable or malformed scheduler is an
    :class:`~linkfea.errors.InputError` naming ``--scheduler``.
    """
    from distributed import Client, LocalCluster  # lazy: dask distributed starts only for a cluster run

    if scheduler:
        kw = {"scheduler_file": scheduler} if Path(scheduler).is_file() else {"address": scheduler}
        if "address" in kw and "://" not in scheduler:
            raise InputError(f"{scheduler!r}: give tcp://HOST:PORT or a scheduler file", field="--scheduler")
        try:
            client = Client(timeout=CONNECT_TIMEOUT, **kw)
        except (OSError, TimeoutError) as exc:
            raise InputError(f"{scheduler!r}: cannot reach the scheduler ({' '.join(str(exc).split())})",
                             field="--scheduler") from None
        n = len(client.scheduler_info().get("workers", {}))
        return client, None, {"kind": "scheduler", "address": client.scheduler.address, "workers": n,
                              "dashboard": client.dashboard_link if dashboard else None}
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": bool(dashboard)},
                           worker_dashboard_address=None, silence_logs=logging.ERROR, env=dict(WORKER_ENV))
    client = Client(cluster)
    return client, cluster, {"kind": "local", "address": cluster.scheduler_address, "workers": workers,
                             "dashboard": client.dashboard_link if dashboard else None}


def stop(client, cluster, closing: list | None = None) -> None:
    """Close ``client`` and stop a local ``cluster``; with a ``closing`` list, the cluster stops in a
    background thread appended to it (its worker processes take 1-4 s to exit) for the caller to join."""
    try:
        client.close()
    finally:
        if cluster is not None:
            if closing is None:
                cluster.close()
            else:
                closer = threading.Thread(target=cluster.close, name="linkfea-cluster-close", daemon=True)
                closer.start()
                closing.append(closer)


@contextlib.contextmanager
def cluster_client(workers: int | None = None, scheduler: str | None = None, *, dashboard: bool = False,
                   closing: list | None = None):
    """``(client, executor info)`` for the block: a :class:`distributed.LocalCluster` of ``workers``
    single-threaded worker processes on 127.0.0.1 (default :data:`os.cpu_count`), or the existing
    cluster at ``scheduler`` (``tcp://HOST:PORT`` or a scheduler file).  On leaving, the client is
    closed and a local cluster stopped (see :func:`stop` for ``closing``); :func:`map_ordered`
    cancels its own pending tasks first.
    """

    client, cluster, info = start_client(workers or os.cpu_count() or 1, scheduler, dashboard)
    try:
        yield client, info
    finally:
        stop(client, cluster, closing)


def map_ordered(client, fn: Callable, args: list[tuple], *, name: str, progress=None,
                label: Callable[[int], str] | None = None) -> list[Any]:
    """``[fn(*a) for a in args]`` on ``client`` (``None``: in this process), results in argument order.

    ``progress(stage, fraction)`` is called as tasks finish (in this process: before each task, with
    ``label(i)`` when given).  The task keys are ``linkfea-<name>-<i>-<token>`` (unique per call,
    ``pure=False``: every call computes).  A task's exception is raised here once the tasks have
    finished; on an interruption the pending ones are cancelled.
    """

    if client is None:
        out = []
        for i, a in enumerate(args):
            if progress is not None:
                progress(label(i) if label else f"{name} {i + 1} of {len(args)}", i / max(len(args), 1))
            out.append(fn(*a))
        return out
    from distributed import as_completed  # lazy: dask distributed starts only for a run on a cluster

    token = os.urandom(6).hex()
    futs = [client.submit(fn, *a, key=f"linkfea-{name}-{i}-{token}", pure=False) for i, a in enumerate(args)]
    try:
        for n, _ in enumerate(as_completed(futs)):
            if progress is not None:
                progress(f"{name}: {n + 1} of {len(args)} done", (n + 1) / max(len(args), 1))
        return [f.result() for f in futs]
    finally:
        pending = [f for f in futs if not f.done()]
        if pending:  # interrupted or failed: do not leave our tasks on a user's cluster
            client.cancel(pending)
