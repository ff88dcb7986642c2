"""Design studies: ``linkfea sweep`` over link and machine parameters, on Dask distributed.

Stages: :mod:`.sweepfile` (sweep file → validated :class:`Sweep` with its design points) →
:mod:`.plan` (each point validated like a hand-written file; distinct FEA tasks by cache key,
then design tasks) → :mod:`.execute` (a :class:`distributed.LocalCluster` or an existing
scheduler; resume from stored rows) → :mod:`.results` / :mod:`.report` (table, ``sweep.json``,
Pareto fronts).  Schema: ``docs/sweep-files.md``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..cache import library_versions
from ..cluster import check_workers, cluster_client, map_ordered
from ..outputs import OutputFolder
from . import report
from .execute import Reporter, SweepRun, default_workers, run_plan
from .plan import Design, FeaTask, Plan, make_plan
from .results import check_out_dir, sweep_document, table, to_json, write_outputs
from .sweepfile import METHODS, Parameter, Sweep, load_sweep, sample

__all__ = ["Design", "FeaTask", "METHODS", "Parameter", "Plan", "Reporter", "Sweep", "SweepOutput", "SweepRun",
           "cluster_client", "default_out_dir", "default_workers", "load_sweep", "make_plan", "map_ordered",
           "run_plan", "run_sweep", "sample",
           "write_sweep_outputs"]


@dataclass(frozen=True, eq=False)
class SweepOutput:
    """What :func:`run_sweep` returns."""

    sweep: Sweep
    run: SweepRun
    out_dir: Path
    files: tuple[Path, ...]


def default_out_dir(sweep: Sweep) -> Path:
    """``out/<sweep name>`` under the current folder."""
    return Path("out") / sweep.name


def write_sweep_outputs(sweep: Sweep, run: SweepRun, out_dir: str | os.PathLike, *, plots: bool = True) -> list[Path]:
    """``results.parquet``, ``results.csv``, ``sweep.json``, ``report.md``, ``report.html`` (+ ``plots/``)."""
    import pyarrow.csv as pcsv  # lazy: pyarrow is heavy (~0.3 s); only writing the tables needs it
    import pyarrow.parquet as pq  # lazy: pyarrow is heavy (~0.3 s); only writing the tables needs it


    params = [p.path for p in sweep.parameters]
    tab = table(run.rows, params)
    doc = sweep_document(sweep, run, versions=library_versions())
    files: dict[str, Any] = {
        "results.parquet": lambda p: pq.write_table(tab, p),
        "results.csv": lambda p: pcsv.write_csv(tab, p),
        "sweep.json": to_json(doc),
    }
    files.update(report.documents(sweep, run, plots=plots))
    return write_outputs(out_dir, files)


def run_sweep(path: str | os.PathLike, out_dir: str | os.PathLike | None = None, *, cache=None,
              workers: int | None = None, scheduler: str | None = None, reporter: Reporter | None = None,
              dashboard: bool = True, plots: bool = True, on_design=None) -> SweepOutput:
    """Load, validate, run a sweep and write its outputs (see :mod:`linkfea.sweep`).

    Raises
    ------
    InputError
        A bad sweep file or design point (nothing runs then), a bad ``--out`` or ``--scheduler``.
    """

    sweep = load_sweep(path)
    out = Path(out_dir) if out_dir is not None else default_out_dir(sweep)
    check_out_dir(out)  # refused before the sweep runs; checked again under the lock below
    workers = check_workers(workers)
    plan = make_plan(sweep)
    closing: list = []  # the local cluster shuts down while the outputs are written
    try:
        with OutputFolder(out, "sweep") as folder:  # a second sweep into the same folder fails at once
            run = run_plan(plan, cache=cache, workers=workers, scheduler=scheduler, reporter=reporter,
                           dashboard=dashboard, on_design=on_design, closing=closing)
            files = write_sweep_outputs(sweep, run, folder, plots=plots)
    finally:
        for thread in closing:
            thread.join()
    return SweepOutput(sweep, run, folder.path, tuple(files))
