"""The study pipeline behind ``linkfea run``: links → link models → manipulators → reports.

A study file (``pipelines/*.toml``)
names links, the link models to build for each, manipulators, postures, workspace maps,
the reference table and the outputs.  :func:`run` chains the stages:

1. :func:`load_study` — parse and validate the file; every mistake (unknown link, link
   model, manipulator type or posture, bad number) is ONE :class:`~linkfea.errors.InputError`
   line naming the file, the field, the value and the valid choices;
2. :func:`resolve_links` — every link with every requested model as a 6×6 compliance in
   its link frame: ``fea`` by :func:`linkfea.characterise.characterise` (cached),
   ``beam`` / ``beam_euler`` / ``multibeam`` by :mod:`linkfea.models`, ``explicit`` from
   the file;
3. :func:`compare_links` — each model against ``fea`` (:mod:`linkfea.compare`);
4. :func:`assemble_study` — the manipulators with each link model at each posture and
   over the workspace maps (:mod:`linkfea.assemble.manipulators`, :mod:`linkfea.assemble.workspace`);
5. :func:`write_outputs` — ``report.html``, ``report.md``, ``results.json``, PNG plots
   and ``provenance.json``, built in a temporary folder next to the output folder and
   moved into place only when complete (nothing half-written).

Modules: :mod:`.studyfile` (parsing, validation), :mod:`.chains` (manipulators described as
chains, ``type = "chains"``), :mod:`.links` (link stage), :mod:`.machines` (assembly stage),
:mod:`.shares` (the spring shares of the load's work), :mod:`.results` (frozen results); this module
chains them and writes the outputs.  With a
``[load] wrench`` the assembly also gives the deflection and, per chain, the spring deflections
and passive-joint motions.

The study-file schema is documented in :mod:`linkfea.pipeline.studyfile` and ``docs/study-files.md``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import platform
import shutil
import time
import warnings
from dataclasses import dataclass
from datetime import datetime, timezone
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, Mapping

from ..cluster import check_workers, cluster_client, default_workers
from ..outputs import MARKER, OutputFolder
from ..paths import repo_root
from ..report import build_document, html, jsonout, markdown, plots
from .links import Progress, _tick, compare_links, fea_to_compute, resolve_links
from .machines import assemble_study, build_machine, reference_rows, rotational_ratios, workspace_maps
from .results import (ChainResponse, LinkModelResult, PostureResult, RatioRow, SpringShares, StudyResult,
                      WorkspaceMap)
from .shares import spring_shares
from .studyfile import _fea_section as check_fea
from .studyfile import (DEFAULT_GEOMETRY_MODELS, DEFAULT_PIPELINE, DEFAULT_SEGMENTS, LINK_MODELS,
                        PARALLELOGRAM_MODELS, LinkEntry, ManipulatorEntry, Study, load_study, manipulator_types)
from .uncertainty import table1_uncertainty

logger = logging.getLogger(__name__)

#: DOFs of one link task assumed when sizing a local cluster (``workers=None``): the bundled links'
#: default meshes are 37-190 k DOF; 300 k (~1.6 GB a task) leaves room for a finer ``--size``.
DEFAULT_TASK_DOFS = 300_000
#: ``workers=None`` starts a local cluster only when at least this many FEA links are not cached.
#: Measured on the default study, 2 cores (``benchmarks/bench_run.py``, medians of interleaved runs):
#: cold cache (5 links to compute) 0.89-0.93x the in-process wall time on a 2-worker cluster; warm
#: cache (none to compute) 1.03x: the cluster's ~2 s start and worker imports outweigh the plots
#: drawn in parallel.
MIN_PARALLEL_FEA = 2

__all__ = [
    "ChainResponse", "SpringShares", "spring_shares", "DEFAULT_GEOMETRY_MODELS", "DEFAULT_PIPELINE", "DEFAULT_SEGMENTS", "LINK_MODELS", "PARALLELOGRAM_MODELS",
    "LinkEntry", "LinkModelResult", "ManipulatorEntry", "PostureResult", "Progress", "RatioRow", "RunOutput",
    "Study", "StudyResult", "WorkspaceMap", "assemble_study", "build_machine", "compare_links",
    "default_out_dir", "load_study", "manipulator_types", "reference_rows", "resolve_links",
    "rotational_ratios", "run", "workspace_maps", "write_outputs",
]


def _versions() -> dict[str, str | None]:
    out = {}
    for d in ("linkfea", "numpy", "scipy", "gmsh", "scikit-fem", "sectionproperties", "trimesh", "matplotlib",
              "pypardiso"):
        try:
            out[d] = version(d)
        except PackageNotFoundError:
            out[d] = None
    return out


def write_outputs(result: StudyResult, out_dir: "str | os.PathLike | OutputFolder", *, client=None,
                  progress: Progress | None = None) -> list[Path]:
    """Write the reports into ``out_dir`` atomically (:mod:`linkfea.outputs`).

    Everything is written into a fresh temporary folder next to ``out_dir``, marked as a linkfea
    study report, and only then swapped into place (an existing linkfea report is replaced in one
    atomic step; a file or a stranger's non-empty folder is refused with an
    :class:`~linkfea.errors.InputError`); on any error the temporary folder is removed and
    ``out_dir`` is left as it was.  ``out_dir`` may be an :class:`~linkfea.outputs.OutputFolder`
    already entered (checked and locked before the computation, as :func:`run` does).  With a Dask
    ``client`` the plots are drawn on its workers (:func:`linkfea.report.plots.draw_all`).

    Returns the paths of the files written (inside ``out_dir``).
    """

    def build(tmp: Path) -> None:
        figs = plots.draw_all(result, tmp, client=client, progress=progress) if result.study.plots else []
        blocks = build_document(result, figs)
        markdown.write(blocks, tmp / "report.md")
        html.write(blocks, tmp, tmp / "report.html")
        jsonout.write(result, tmp / "results.json")
        (tmp / "provenance.json").write_text(json.dumps(jsonout.plain(dict(result.provenance)), indent=1,
                                                        allow_nan=False) + "\n", encoding="utf-8")
        shutil.copy2(result.study.source, tmp / "study.toml")

    if isinstance(out_dir, OutputFolder):
        out = out_dir.publish(build)
    else:
        with OutputFolder(out_dir, "study") as folder:
            out = folder.publish(build)
    return sorted(p for p in out.iterdir() if p.name != MARKER)


@dataclass(frozen=True, eq=False)
class RunOutput:
    """What :func:`run` returns: the study result, the output folder and its files."""

    result: StudyResult
    out_dir: Path
    files: tuple[Path, ...]


def default_out_dir(study: Study) -> Path:
    """``out/<study name>`` under the current folder."""
    return Path("out") / study.name


def run(path: str | os.PathLike | None = None, out_dir: str | os.PathLike | None = None, *,
        progress: Progress | None = None, fea_overrides: Mapping[str, Any] | None = None,
        cache=None, workers: int | None = 1, scheduler: str | None = None) -> RunOutput:
    """Run a study end to end and write its reports.

    Parameters
    ----------
    path
        The study file; ``None``: the bundled ``pipelines/orthoglide.toml``.
    out_dir
        Output folder; ``None``: ``out/<study name>``.
    progress
        ``progress(stage, fraction)`` (the CLI shows it with rich).
    fea_overrides
        FEA settings overriding the study's ``[fea]`` (``size``, ``order``, ``reference``,
        ``stiffness_ratio``, ``max_dofs``, ``force``, ``tolerance``, ``estimate``).
    cache
        The compliance cache for :func:`linkfea.characterise.characterise`.
    workers
        ``1`` (default): everything in this process.  ``N > 1``: a :class:`distributed.LocalCluster`
        of N single-threaded worker processes on 127.0.0.1 (:mod:`linkfea.cluster`) resolves the links
        (one task per link) and draws the plots; ``None`` (the command line's default): such a cluster
        of :func:`linkfea.cluster.default_workers` processes (the cores, capped by memory) when at least
        :data:`MIN_PARALLEL_FEA` FEA links are not in the cache, else this process (the choice and why
        go into the provenance, ``executor.chosen``).  A link's numbers are the same either way to round-off (a worker factorises
        with one native thread, and the direct solvers are not bitwise reproducible across thread
        counts; the tests hold the two to 1e-7 of the largest entry).
    scheduler
        ``tcp://HOST:PORT`` or a scheduler file of an existing Dask cluster to use instead.

    Raises
    ------
    InputError, KinematicsError, GeometryError, SolverError
        Nothing is written then.  An ``out_dir`` that is a file, a non-empty folder that is not a
        linkfea study report, or one another run is writing, is an InputError before any
        computation (:mod:`linkfea.outputs`).
    """
    t0 = time.perf_counter()
    timings = {}
    workers = check_workers(workers)
    path = Path(path) if path is not None else repo_root() / DEFAULT_PIPELINE
    study = load_study(path)
    if fea_overrides:  # validated before any computation, like the file's [fea]
        fea_overrides = check_fea({"fea": {k: v for k, v in fea_overrides.items() if v is not None}},
                                  "command line")
    timings["load"] = time.perf_counter() - t0
    out = Path(out_dir) if out_dir is not None else default_out_dir(study)
    chosen = {}
    if workers is None and not scheduler:
        pending = fea_to_compute(study, fea_overrides=fea_overrides, cache=cache)
        cap = default_workers(DEFAULT_TASK_DOFS)
        workers = cap if pending >= MIN_PARALLEL_FEA else 1
        chosen = {"chosen": f"automatic: {pending} FEA link(s) to compute "
                            f"({'at least' if pending >= MIN_PARALLEL_FEA else 'fewer than'} {MIN_PARALLEL_FEA}); "
                            f"cores and memory allow {cap} worker(s): "
                            + (f"a local cluster of {workers}" if workers > 1 else "this process")}
    with OutputFolder(out, "study") as folder:  # checked and locked before any computation
        if workers == 1 and not scheduler:
            return _run(study, folder, t0, timings, progress=progress, fea_overrides=fea_overrides, cache=cache,
                        client=None, executor={"kind": "none", "workers": 0, **chosen})
        t = time.perf_counter()
        _tick(progress, "starting the Dask cluster", None)
        with cluster_client(workers, scheduler) as (client, info):
            timings["executor_start"] = time.perf_counter() - t
            return _run(study, folder, t0, timings, progress=progress, fea_overrides=fea_overrides, cache=cache,
                        client=client, executor={**info, **chosen})


def _run(study: Study, folder: OutputFolder, t0: float, timings: dict, *, progress, fea_overrides,
         cache, client, executor) -> RunOutput:
    with warnings.catch_warnings(record=True) as caught:  # recorded for the report, re-emitted below
        warnings.simplefilter("always")
        t = time.perf_counter()
        links = resolve_links(study, fea_overrides=fea_overrides, cache=cache, progress=progress, client=client)
        timings["links"] = time.perf_counter() - t
        t = time.perf_counter()
        comparisons = compare_links(links)
        timings["compare"] = time.perf_counter() - t
        t = time.perf_counter()
        assembly, workspace = assemble_study(study, links, progress=progress)
        timings["assemble"] = time.perf_counter() - t
        fea_uncertainty = table1_uncertainty(study, links, assembly)
    seen = {}
    for w in caught:
        seen.setdefault(f"{w.category.__name__}: {w.message}", w)
    for w in seen.values():
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    prov = {
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "host": platform.node(),
        "python": platform.python_version(),
        "study_file": str(study.source.resolve()),
        "study_sha256": hashlib.sha256(study.source.read_bytes()).hexdigest(),
        "fea_overrides": {k: v for k, v in (fea_overrides or {}).items() if v is not None},
        "versions": _versions(),
        "cache_keys": {ln: per["fea"].provenance.get("cache_key") for ln, per in links.items() if "fea" in per},
        "mesh": {ln: dict(per["fea"].provenance.get("mesh", {})) for ln, per in links.items() if "fea" in per},
        "warnings": list(seen),
        "executor": {k: v for k, v in executor.items() if k != "dashboard"},
    }
    result = StudyResult(study, links, comparisons, assembly, workspace, reference_rows(study, assembly),
                         rotational_ratios(study, assembly), prov, fea_uncertainty)
    _tick(progress, "reports", None)
    timings["total_before_reports"] = time.perf_counter() - t0
    prov["timings"] = timings
    t = time.perf_counter()
    files = write_outputs(result, folder, client=client, progress=progress)
    logger.info("reports written in %.1f s", time.perf_counter() - t)
    logger.info("study %s written to %s in %.1f s", study.name, folder.path, time.perf_counter() - t0)
    return RunOutput(result, folder.path, tuple(files))
