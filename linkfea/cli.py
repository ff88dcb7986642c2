"""The ``linkfea`` command line.

Commands::

    linkfea link GEOMETRY.toml [--json FILE|-] [--vtu FILE] [--size MM] [--order 1|2]
                 [--reference block|rigid|distributing] [--stiffness-ratio R] [--force]
                 [--estimate] [--tolerance 0.5%] [--extrapolate] [--max-dofs N]
                 [--cache DIR] [--no-cache] [-v/-q]
    linkfea cache list | show KEY | verify | clear [--yes]
    linkfea assemble PIPELINE.toml [--json FILE|-] (assembly stage only)
    linkfea run [PIPELINE.toml] [--out DIR] (the whole study)
    linkfea sweep SWEEP.toml [--out DIR] [--workers N] [--scheduler ADDRESS] [--cache DIR]
                  (a design study on Dask; exit 10 + n when n design points failed)
    linkfea calibrate CALIBRATION.toml [--out DIR] [--no-fea] [--starts N] [--workers N]
                  [--scheduler ADDRESS] [--cache DIR] (starts and FEA on the sweep's Dask engine
                  with --workers / --scheduler)
    linkfea warmup (compile the numba kernels once, ahead of the first run)

Every :class:`linkfea.errors.LinkfeaError` becomes one line ``error: <message>``
on stderr and exit code 2 (:class:`~linkfea.errors.InputError`) or 1 (others);
warnings are printed as ``warning: <message>``.  Only this module maps
exceptions to exit codes.
"""

from __future__ import annotations

import functools
import json
import logging
import sys
import time
import warnings
from pathlib import Path
from typing import Any, Callable, Optional

import typer
from rich.console import Console

from .cache import cache_key, default_cache
from .calibrate.run import run as run_calibration
from .characterise import LinkResult, characterise
from .convergence import converge, level_spec, with_estimate
from .convergence_summary import print_convergence
from .errors import CacheError, InputError, LinkfeaError, LinkfeaWarning
from .jsonio import write_text_atomic
from .paths import bundled_compliance_dir
from .pipeline import assemble_study, load_study, resolve_links
from .pipeline import run as run_study
from .reference import REFERENCE_MODELS
from .report import jsonout
from .report.terminal import assembly_rows, run_summary
from .spec import SOLVERS, check_tolerance, load_link
from .summary import print_summary
from .sweep import load_sweep, run_sweep

logger = logging.getLogger(__name__)

app = typer.Typer(no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False,
                  help="Link compliance by FEA and manipulator stiffness by the virtual joint method.")
cache_app = typer.Typer(no_args_is_help=True, help="Inspect and maintain the compliance cache.")
app.add_typer(cache_app, name="cache")

_VERBOSE = typer.Option(0, "--verbose", "-v", count=True, help="More log output (-vv for debug).")
_QUIET = typer.Option(0, "--quiet", "-q", count=True, help="Less output (no summary).")
_CACHE_DIR = typer.Option(None, "--cache", help="Cache folder (default: $LINKFEA_CACHE or the user cache).")


def _console(stderr: bool = False):
    return Console(file=sys.stderr if stderr else sys.stdout, highlight=False, soft_wrap=False)


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is now (test runners swap it)."""

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):
        pass


class _LineFormatter(logging.Formatter):
    """Warnings and errors logged by a library as the documented one-line ``warning: <message>`` /
    ``error: <message>``; debug and info (``-v``, ``-vv``) with their level and logger name."""

    def __init__(self):
        super().__init__("%(levelname)s: %(name)s: %(message)s")

    def format(self, record: logging.LogRecord) -> str:
        if record.levelno >= logging.WARNING:
            tag = "error" if record.levelno >= logging.ERROR else "warning"
            return f"{tag}: {_one_line(record.getMessage())}"
        return super().format(record)


def _setup_logging(verbose: int, quiet: int) -> None:
    level = logging.WARNING - 10 * verbose + 10 * quiet
    level = min(max(level, logging.DEBUG), logging.CRITICAL)
    log = logging.getLogger("linkfea")
    log.setLevel(level)
    if not any(isinstance(h, _StderrHandler) for h in log.handlers):
        h = _StderrHandler()
        h.setFormatter(_LineFormatter())
        log.addHandler(h)
        log.propagate = False


def _errors(fn: Callable) -> Callable:
    """Turn linkfea errors into one line on stderr and an exit code; print warnings as one line each."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                result = fn(*args, **kwargs)
            except LinkfeaError as exc:
                _print_warnings(caught)
                print(f"error: {_one_line(exc)}", file=sys.stderr)
                raise typer.Exit(2 if isinstance(exc, InputError) else 1) from None
            _print_warnings(caught)
            return result

    return wrapper


def _warning_line(w) -> str:
    """One ``warning:`` line.  linkfea's own warnings carry their context in the message; another
    library's (numpy's ``RuntimeWarning: invalid value encountered ...``) gets its category and the
    place that raised it, so that the user can tell what it is about."""
    text = _one_line(w.message)
    if issubclass(w.category, LinkfeaWarning):
        return f"warning: {text}"
    where = Path(str(w.filename))
    pkg = Path(__file__).resolve().parent
    try:
        where = Path("linkfea") / where.resolve().relative_to(pkg)
    except (ValueError, OSError):
        where = Path(where.name)
    return f"warning: {w.category.__name__}: {text} (in {where.as_posix()}:{w.lineno})"


def _print_warnings(caught: list) -> None:
    seen = set()
    for w in caught:
        msg = _warning_line(w)
        if msg not in seen and not issubclass(w.category, (DeprecationWarning, PendingDeprecationWarning)):
            seen.add(msg)
            print(msg, file=sys.stderr)
    caught.clear()


def _one_line(exc: Any) -> str:
    return " ".join(str(exc).split())


# -- linkfea link ---------------------------------------------------------------------------------

@app.command()
@_errors
def link(
    geometry: Path = typer.Argument(..., help="Link definition file (geometry/*.toml)."),
    json_out: Optional[str] = typer.Option(None, "--json", help="Write the result as JSON to FILE ('-': stdout)."),
    vtu: Optional[Path] = typer.Option(None, "--vtu", help="Write the mesh and six displacement fields (ParaView)."),
    size: Optional[float] = typer.Option(None, "--size", help="Override the file's mesh size, mm."),
    order: Optional[int] = typer.Option(None, "--order", help="Override the file's mesh order (1 or 2)."),
    reference: Optional[str] = typer.Option(None, "--reference",
                                            help=f"Reference body: {', '.join(REFERENCE_MODELS)}."),
    stiffness_ratio: Optional[float] = typer.Option(None, "--stiffness-ratio",
                                                    help="Block modulus / link modulus (block model)."),
    force: bool = typer.Option(False, "--force", help="Mesh even above the DOF limit."),
    solver: str = typer.Option("auto", "--solver", help=f"Solver: {', '.join(SOLVERS)} "
                                                      "(pmg: multigrid CG, P2 block/distributing)."),
    estimate: bool = typer.Option(False, "--estimate",
                                  help="Solve a nested ladder (a base mesh at 4x the size refined once and twice, "
                                       "the finest at the size) and estimate the discretisation error of every term "
                                       "(docs/error-estimates.md)."),
    tolerance: Optional[str] = typer.Option(None, "--tolerance",
                                            help="Refine until the estimated relative FEA error of every diagonal "
                                                 "term and of the headline is below it: 0.005 or 0.5%."),
    extrapolate: bool = typer.Option(False, "--extrapolate",
                                     help="Return the Richardson-extrapolated compliance (implies --estimate)."),
    max_dofs: Optional[int] = typer.Option(None, "--max-dofs", help="DOF limit of a mesh (the ladder stops there)."),
    cache_dir: Optional[Path] = _CACHE_DIR,
    no_cache: bool = typer.Option(False, "--no-cache", help="Neither read nor write the cache."),
    verbose: int = _VERBOSE,
    quiet: int = _QUIET,
):
    """Characterise one link: its 6x6 compliance by FEA (served from the cache when unchanged)."""
    _setup_logging(verbose, quiet)
    if tolerance is not None:
        tolerance = check_tolerance(tolerance, field="--tolerance")
    spec = load_link(geometry, size=size, order=order, reference=reference, stiffness_ratio=stiffness_ratio,
                     max_dofs=max_dofs)
    _check_output(json_out if json_out != "-" else None, "--json", (".json",))
    _check_output(vtu, "--vtu", (".vtu", ".vtk"))
    cache = False if no_cache else default_cache(cache_dir)
    summary_console = _console(stderr=json_out == "-")
    ladder = estimate or extrapolate or tolerance is not None or spec.mesh.tolerance is not None
    conv = None
    with _progress(summary_console, enabled=quiet == 0) as progress:
        if ladder:
            conv = converge(spec, tolerance=tolerance, extrapolate=extrapolate, force=force, solver=solver,
                            cache=cache, progress=progress)
            res = with_estimate(conv.result, conv)
            if vtu is not None:
                res = characterise(level_spec(spec, conv.base_size, conv.levels[-1].refine), force=force,
                                   solver=solver, cache=cache, keep_fields=True, progress=progress)
        else:
            res = characterise(spec, force=force, solver=solver, cache=cache, keep_fields=vtu is not None,
                               progress=progress)
    if vtu is not None:
        res.write_vtu(vtu)
    if conv is not None:
        doc = dict(res.to_dict(), convergence=conv.to_dict())
        text = json.dumps(doc, indent=1, allow_nan=False)
        if json_out == "-":
            sys.stdout.write(text + "\n")
        elif json_out:
            write_text_atomic(Path(json_out), text + "\n")
    elif json_out == "-":
        sys.stdout.write(res.to_json() + "\n")
    elif json_out:
        res.write_json(json_out)
    if quiet == 0:
        print_summary(summary_console, res)
        if conv is not None:
            print_convergence(summary_console, conv)


def _check_output(path, option: str, suffixes: tuple[str, ...]) -> None:
    """Refuse, before any computation, an output file whose folder is missing or whose type is unknown."""
    if path is None:
        return
    path = Path(path)
    if path.suffix.lower() not in suffixes:
        raise InputError(f"{path.name!r}: the file name must end in {' or '.join(suffixes)}", field=option)
    if not path.parent.is_dir():
        raise InputError(f"{str(path)!r}: folder {str(path.parent)!r} does not exist", field=option)


class _progress:
    """A rich status line fed by ``progress(stage, fraction)`` callbacks.

    On a terminal, one live status line; elsewhere (a log, CI) one plain line per new stage on
    the console (stderr for the commands whose stdout may carry JSON), without the fractions.
    """

    LABELS = {"mesh": "meshing (gmsh)", "assemble": "assembling", "constrain": "constraining",
              "factorise": "factorising", "solve": "solving six load cases", "fit": "fitting rigid motions"}

    def __init__(self, console, *, enabled: bool):
        self.console, self.status, self.last = console, None, None
        self.live = enabled and console.is_terminal
        self.plain = enabled and not console.is_terminal
        self.enabled = self.live
        if self.live and console.file is not sys.stderr:
            # the animated status line is drawn on stderr: its refresh thread must not write to file
            # descriptor 1 while a gmsh session points it at the log (linkfea.streams)
            err = _console(stderr=True)
            self.console = err
            self.enabled = self.live = err.is_terminal

    def __enter__(self):
        if self.enabled:
            self.status = self.console.status("starting")
            self.status.__enter__()
        return self

    def __call__(self, stage: str, fraction: float | None = None) -> None:
        label = self.LABELS.get(stage, stage)
        if self.status is not None:
            self.status.update(label if fraction is None else f"{label} {100 * fraction:.0f} %")
        elif self.plain and label != self.last:
            self.last = label
            self.console.print(f"... {label}", markup=False, highlight=False, soft_wrap=True)

    def __exit__(self, *exc):
        if self.status is not None:
            self.status.__exit__(*exc)
        return False


# -- linkfea cache --------------------------------------------------------------------------------

@cache_app.command("list")
@_errors
def cache_list(cache_dir: Optional[Path] = _CACHE_DIR):
    """List the cached compliance entries (user cache, then bundled)."""
    cache = default_cache(cache_dir)
    entries = cache.list()
    if not entries:
        print(f"no entries in {cache.root}")
        return
    rows = [("key", "name", "family", "mesh", "reference", "created", "bytes", "store")]
    rows += [(e.key[:12], e.name, e.family, e.mesh, e.model, e.created.replace("T", " ")[:16], str(e.bytes),
              e.store)
             for e in entries]
    print(f"cache {cache.root}")
    _print_columns(rows)


def _print_columns(rows, file=None) -> None:
    """Plain text columns (no wrapping, whatever the terminal width), first row a header."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip(), file=file)


@cache_app.command("show")
@_errors
def cache_show(key: str = typer.Argument(..., help="A key or a unique prefix (>= 4 hex digits)."),
               cache_dir: Optional[Path] = _CACHE_DIR,
               as_json: bool = typer.Option(False, "--json", help="Print the stored payload as JSON.")):
    """Show one cached entry: its spec, compliance and provenance."""
    cache = default_cache(cache_dir)
    full = cache.find(key)
    payload = cache.get(full)
    if payload is None:
        raise CacheError(f"cache entry {full[:12]} is corrupt and was removed")
    if as_json:
        sys.stdout.write(json.dumps(payload, indent=1) + "\n")
        return
    print_summary(_console(), LinkResult.from_payload(payload))


@cache_app.command("verify")
@_errors
def cache_verify(cache_dir: Optional[Path] = _CACHE_DIR):
    """Check every entry (link compliances, beam models, sweep design rows, artifacts; user cache and
    bundled): checksum, key against its recorded inputs, matrices.  Remove corrupt user entries and
    killed writers' leftovers; entries being written are left alone."""
    cache = default_cache(cache_dir)
    rep = cache.verify()
    con = _console()
    failed = dict(rep.not_removed)
    for key, store in rep.ok:
        con.print(f"ok       {key[:12]}  {store}")
    for key, store, why in rep.corrupt:
        gone = not store.startswith("bundled:") and f"{store}/{key}" not in failed
        con.print(f"corrupt  {key[:12]}  {store}  {why}" + ("  (removed)" if gone else ""))
    for name in rep.removed_temp:
        con.print(f"removed leftover temporary folder {name}")
    for name in rep.in_progress:
        con.print(f"left alone: {name} (being written)")
    for name, why in rep.not_removed:
        con.print(f"could not remove {name} ({why})")
    con.print(f"{len(rep.ok)} ok, {len(rep.corrupt)} corrupt")
    if not rep.clean:
        raise CacheError(f"{len(rep.corrupt)} corrupt cache entries ({len(rep.corrupt) - len(failed)} removed; "
                         "they are recomputed on the next run)")


@cache_app.command("clear")
@_errors
def cache_clear(cache_dir: Optional[Path] = _CACHE_DIR,
                yes: bool = typer.Option(False, "--yes", "-y", help="Do not ask.")):
    """Remove every entry of the user cache (bundled entries are never touched)."""
    cache = default_cache(cache_dir)
    if not yes:
        if not sys.stdin.isatty():
            raise InputError("not a terminal: add --yes to clear the cache without asking", field="--yes")
        if not typer.confirm(f"remove every entry in {cache.root}?"):
            raise typer.Exit(1)
    rep = cache.clear()
    kinds = ", ".join(f"{n} {label}" for label, n in rep.removed.items() if n and label != "user")
    _console().print(f"removed {rep.removed.get('user', 0)} entries" + (f" (and {kinds})" if kinds else "")
                     + f" from {cache.root}"
                     + (f"; left {len(rep.in_progress)} being written" if rep.in_progress else ""))
    if rep.not_removed:
        name, why = rep.not_removed[0]
        raise CacheError(f"could not remove {len(rep.not_removed)} cache entries from {cache.root} "
                         f"(first: {name}: {why})")


@cache_app.command("export")
@_errors
def cache_export(items: list[str] = typer.Argument(..., help="Keys (or prefixes) or link definition files."),
                 to: Optional[Path] = typer.Option(None, "--to", help="Destination store (default: data/compliance)."),
                 cache_dir: Optional[Path] = _CACHE_DIR):
    """Copy cached entries into a read-only bundled store (default data/compliance) with their keys."""
    cache = default_cache(cache_dir)
    dest = to or bundled_compliance_dir()
    con = _console()
    for item in items:
        key = cache_key(load_link(item)) if Path(item).is_file() else cache.find(item)
        entry = cache.export(key, dest)
        con.print(f"exported {key[:12]} -> {entry}")


# -- linkfea assemble / run: parse, call the pipeline, print what the report module formats ------------

@app.command()
@_errors
def assemble(pipeline: Path = typer.Argument(..., help="Study file (pipelines/*.toml)."),
             json_out: Optional[str] = typer.Option(
                 None, "--json", help="Write K_m, C_m, principal compliances, deflections ... as JSON to FILE "
                                      "('-': stdout); schema in docs/results-schema.md."),
             size: Optional[float] = typer.Option(None, "--size", help="Override every link's mesh size, mm."),
             cache_dir: Optional[Path] = _CACHE_DIR, verbose: int = _VERBOSE, quiet: int = _QUIET):
    """Assemble the manipulators of a study from its (cached) link compliances; print the principal
    compliances at each posture (no report files: that is `linkfea run`)."""
    _setup_logging(verbose, quiet)
    study = load_study(pipeline)
    _check_output(json_out if json_out != "-" else None, "--json", (".json",))
    con = _console(stderr=json_out == "-")
    overrides = {"size": size} if size is not None else {}
    with _progress(con, enabled=quiet == 0) as progress:
        links = resolve_links(study, fea_overrides=overrides, cache=default_cache(cache_dir), progress=progress)
        assembly, _ = assemble_study(study, links, progress=progress, maps=False)
    if json_out:
        text = jsonout.dumps(jsonout.assembly_document(study, assembly))
        if json_out == "-":
            sys.stdout.write(text)
        else:
            Path(json_out).write_text(text, encoding="utf-8")
    if not quiet:
        _print_columns(assembly_rows(assembly, loaded=study.wrench is not None),
                       file=sys.stderr if json_out == "-" else None)


@app.command()
@_errors
def run(pipeline: Optional[Path] = typer.Argument(None, help="Study file (default: the bundled study)."),
        out: Optional[Path] = typer.Option(None, "--out", help="Output folder (default out/<study name>)."),
        size: Optional[float] = typer.Option(None, "--size", help="Override every link's mesh size, mm."),
        order: Optional[int] = typer.Option(None, "--order", help="Override every link's mesh order."),
        reference: Optional[str] = typer.Option(None, "--reference", help="Override the reference body."),
        workers: Optional[int] = typer.Option(None, "--workers",
                                              help="Local Dask worker processes for the links and plots (default: "
                                                   "the cores, capped by memory; 1: all in this process)."),
        scheduler: Optional[str] = typer.Option(None, "--scheduler",
                                                help="An existing Dask cluster: tcp://HOST:PORT or a scheduler file."),
        cache_dir: Optional[Path] = _CACHE_DIR, verbose: int = _VERBOSE, quiet: int = _QUIET):
    """Run a whole study: links, link models, manipulators, reports."""
    _setup_logging(verbose, quiet)
    logging.getLogger("distributed").setLevel(logging.ERROR)
    overrides = {k: v for k, v in (("size", size), ("order", order), ("reference", reference)) if v is not None}
    con = _console()
    with _progress(con, enabled=quiet == 0) as progress:
        result = run_study(pipeline, out, progress=progress, fea_overrides=overrides, cache=default_cache(cache_dir),
                           workers=workers, scheduler=scheduler)
    if quiet == 0:
        con.print(run_summary(result))


@app.command()
@_errors
def warmup(verbose: int = _VERBOSE, quiet: int = _QUIET):
    """Compile the numba kernels now (FEA assembly, multigrid CG, workspace maps), once per install."""
    _setup_logging(verbose, quiet)
    # lazy: imports numba and every kernel's module
    from .warmup import warmup as compile_kernels

    con = _console(stderr=True)

    def say(group, seconds):
        if quiet == 0:
            con.print(f"warmup: {group} kernels " + ("compiling (or loading from numba's cache)..."
                                                      if seconds is None else f"ready in {seconds:.1f} s"),
                      markup=False, highlight=False, soft_wrap=True)

    t = time.perf_counter()
    res = compile_kernels(progress=say)
    for group in res.skipped:
        con.print(f"warning: {group} kernels skipped: numba is not importable here", markup=False, highlight=False)
    sys.stdout.write(f"warmup: {len(res.seconds)} kernel groups ready in {time.perf_counter() - t:.1f} s\n")


# -- linkfea sweep --------------------------------------------------------------------------------

#: Exit code of a sweep in which ``n`` design points failed: ``SWEEP_FAILED_BASE + min(n, 115)``.
SWEEP_FAILED_BASE = 10


class _SweepProgress:
    """A rich progress bar (FEA tasks, designs; counts and ETA) on a terminal; one plain line per
    finished design elsewhere."""

    def __init__(self, console, *, enabled: bool):
        self.console, self.enabled = console, enabled
        self.live = enabled and console.is_terminal
        self.bar = None
        self.done = 0
        self.params: set[str] = set()

    def start(self, *, fea_tasks, designs, resumed, executor):
        if not self.enabled:
            return
        ex = executor or {}
        where = {"local": f"local cluster, {ex.get('workers')} worker processes",
                 "scheduler": f"scheduler {ex.get('address')}, {ex.get('workers')} workers",
                 "none": "everything cached: no cluster"}.get(ex.get("kind"), "")
        self.console.print(f"sweep: {designs} design points ({resumed} already finished), {fea_tasks} FEA tasks "
                           f"to run; {where}", markup=False, highlight=False, soft_wrap=True)
        if ex.get("dashboard"):
            self.console.print(f"Dask dashboard: {ex['dashboard']}", markup=False, highlight=False, soft_wrap=True)
        self.done = resumed
        if self.live:
            from rich.progress import (  # lazy: rich's progress only on a terminal
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeRemainingColumn,
            )

            self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                TimeRemainingColumn(), console=self.console)
            self.bar.__enter__()
            self.t_fea = self.bar.add_task("FEA tasks", total=fea_tasks)
            self.t_des = self.bar.add_task("designs", total=designs, completed=resumed)

    def fea_done(self, ok):
        if self.bar is not None:
            self.bar.advance(self.t_fea)

    def design_done(self, row, total):
        self.done += 1
        if self.bar is not None:
            self.bar.advance(self.t_des)
        elif self.enabled:
            vals = ", ".join(f"{k} = {row[k]!r}" for k in row if k not in ("design",) and k in self.params)
            tail = f"failed: {row.get('error')}" if row.get("status") != "ok" else f"ok ({row.get('seconds', 0):.1f} s)"
            self.console.print(f"design {row['design']} [{self.done}/{total}] {vals}: {tail}", markup=False,
                               highlight=False, soft_wrap=True)

    def close(self):
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None


@app.command()
@_errors
def sweep(sweep_file: Path = typer.Argument(..., help="Sweep file (pipelines/*.toml with a [sweep] table)."),
          out: Optional[Path] = typer.Option(None, "--out", help="Output folder (default out/<sweep name>)."),
          workers: Optional[int] = typer.Option(None, "--workers",
                                                help="Local worker processes (default: the cores, capped by memory)."),
          scheduler: Optional[str] = typer.Option(None, "--scheduler",
                                                  help="An existing Dask cluster: tcp://HOST:PORT or a scheduler file."),
          no_plots: bool = typer.Option(False, "--no-plots", help="No PNG plots in the report."),
          cache_dir: Optional[Path] = _CACHE_DIR, verbose: int = _VERBOSE, quiet: int = _QUIET):
    """A design study: every design point of a sweep file, FEA and assembly on Dask distributed."""
    _setup_logging(verbose, quiet)
    logging.getLogger("distributed").setLevel(logging.ERROR)

    con = _console()
    rep = _SweepProgress(con, enabled=quiet == 0)
    try:

        pts = load_sweep(sweep_file).points  # the plain lines show the parameters that vary
        rep.params = {k for k in (pts[0] if pts else {}) if len({repr(p[k]) for p in pts}) > 1}
        res = run_sweep(sweep_file, out, cache=default_cache(cache_dir), workers=workers, scheduler=scheduler,
                        reporter=rep, plots=not no_plots)
    except KeyboardInterrupt:
        rep.close()
        print("interrupted: the finished design points are kept; run the same command again to resume",
              file=sys.stderr)
        raise typer.Exit(130) from None
    finally:
        rep.close()
    s = res.run.summary
    if quiet == 0:
        con.print(f"{s['ok']} of {s['designs']} design points ok, {s['failed']} failed; FEA: {s['fea_computed']} "
                  f"computed, {s['fea_cached']} from the cache; {s['seconds']:.1f} s; wrote {res.out_dir}",
                  markup=False, highlight=False, soft_wrap=True)
    if s["failed"]:
        print(f"error: {s['failed']} of {s['designs']} design points failed (see results.csv, column error)",
              file=sys.stderr)
        raise typer.Exit(SWEEP_FAILED_BASE + min(int(s["failed"]), 115))


@app.command()
@_errors
def calibrate(calibration: Path = typer.Argument(..., help="Calibration file (pipelines/*_calibration.toml)."),
              out: Optional[Path] = typer.Option(None, "--out", help="Output folder (default out/<name>)."),
              no_fea: bool = typer.Option(False, "--no-fea", help="Skip the FEA correction and confirmation."),
              starts: Optional[int] = typer.Option(None, "--starts", help="Override [fit] starts."),
              workers: Optional[int] = typer.Option(None, "--workers",
                                                    help="Run the starts and FEA on a local Dask cluster of N "
                                                         "worker processes (default: serially, in this process)."),
              scheduler: Optional[str] = typer.Option(None, "--scheduler",
                                                      help="An existing Dask cluster: tcp://HOST:PORT or a "
                                                           "scheduler file."),
              cache_dir: Optional[Path] = _CACHE_DIR, verbose: int = _VERBOSE, quiet: int = _QUIET):
    """Fit a study's free parameters to measured or published stiffness (see docs/calibration-files.md)."""
    _setup_logging(verbose, quiet)
    logging.getLogger("distributed").setLevel(logging.ERROR)

    con = _console()
    with _progress(con, enabled=quiet == 0) as progress:
        result, where, files = run_calibration(calibration, out, fea=False if no_fea else None, progress=progress,
                                               starts=starts, cache=default_cache(cache_dir), workers=workers,
                                               scheduler=scheduler)
    if quiet == 0:
        con.print(f"wrote {where} ({len(files)} files)")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``linkfea`` console script; returns the exit code."""
    try:
        app(args=argv, prog_name="linkfea")
    except SystemExit as exc:
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
