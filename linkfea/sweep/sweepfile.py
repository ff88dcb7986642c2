"""Sweep files (``pipelines/*.toml`` with a ``[sweep]`` table): parsing, validation and sampling.

Schema (``docs/sweep-files.md``)::

    [sweep]
    name = "box_sweep"                       # optional: letters, digits, _.- (default: the file's stem)
    link = "../geometry/box_300x20x10.toml"  # the base: a link file ... or: study = "orthoglide.toml"
    method = "grid"                          # grid (product) | zip | sobol | lhs
    samples = 16                             # sobol / lhs: number of design points
    seed = 1                                 # sobol / lhs (default 0)
    objective = "translational"              # the compliance of the Pareto front: translational | rotational
    [sweep.parameters]                       # dotted paths into the base file's TOML (linkfea.dotted)
    "link.width" = [12.0, 16.0, 20.0]                       # explicit values
    "link.height" = { low = 8.0, high = 12.0, points = 3 }  # a range (grid/zip) or bounds (sobol/lhs)

In a study, ``links.NAME.<section>.<key>`` addresses the link file of ``[links.NAME]`` (its
``link``, ``material``, ``mesh``, ``reference`` sections), everything else the study file itself.

Sampling: ``grid`` is the Cartesian product in file order (last parameter fastest); ``zip`` pairs
the i-th values (all lists/ranges of one length); ``sobol`` and ``lhs`` draw ``samples`` points of
``scipy.stats.qmc`` (scrambled Sobol', Latin hypercube) with ``seed``: a range maps to
``low + u (high - low)``, a list of values is picked by ``floor(u · n)``.
"""

from __future__ import annotations

import itertools
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..outputs import NAME_RE
from ..dotted import check_path
from ..errors import InputError, check_number
from ..paths import repo_root
from ..pipeline import load_study
from ..tomlio import read_toml

METHODS = ("grid", "zip", "sobol", "lhs")
OBJECTIVES = ("translational", "rotational")
_SWEEP_KEYS = ("name", "link", "study", "method", "samples", "seed", "objective", "parameters")
_RANGE_KEYS = ("low", "high", "points")
#: Link-file sections inlined under ``links.NAME`` of a study base.
LINK_SECTIONS = ("link", "material", "mesh", "reference")
_NAME = NAME_RE  # a file name, never a path (linkfea.outputs)
#: A grid larger than this is refused (a typo in ``points`` should not start 10⁶ FEA runs).
MAX_POINTS = 10000


@dataclass(frozen=True)
class Parameter:
    """One swept parameter: explicit ``values``, or a range ``low``..``high`` (``points`` for grid/zip)."""

    path: str
    values: tuple | None = None
    low: float | None = None
    high: float | None = None
    points: int | None = None


@dataclass(frozen=True, eq=False)
class Sweep:
    """A validated sweep file.

    Attributes
    ----------
    name, source
        The sweep's name and file.
    kind
        ``"link"`` or ``"study"``: what the base is.
    base
        The base file (absolute).
    document
        The base file's parsed TOML (a study with each geometry link's file inlined under
        ``links.NAME``); the dotted paths address it.
    method, samples, seed, objective
        As in the file.
    parameters
        In file order.
    points
        The design points: one ``{path: value}`` dict each, in order.
    raw
        The parsed sweep file.
    """

    name: str
    source: Path
    kind: str
    base: Path
    document: Mapping[str, Any]
    method: str
    samples: int | None
    seed: int
    objective: str
    parameters: tuple[Parameter, ...]
    points: tuple[dict, ...]
    raw: Mapping[str, Any]


def _err(msg: str, src, field: str) -> InputError:
    return InputError(msg, source=str(src), field=field)


def _resolve(value, src: Path, field: str) -> Path:

    if not isinstance(value, str) or not value:
        raise _err(f"{value!r}: must be the path of a file", src, field)
    p = Path(value).expanduser()
    cands = [p] if p.is_absolute() else [src.resolve().parent / p, repo_root() / p]
    for c in cands:
        if c.is_file():
            return c.resolve()
    raise _err(f"{value!r}: file not found (relative paths: from the sweep file's folder, then the repository)",
               src, field)


def base_document(kind: str, base: Path) -> dict[str, Any]:
    """The document the dotted paths address: the link file, or the study with its links inlined."""
    doc = read_toml(base)
    if kind == "study":

        study = load_study(base)  # the base itself must be valid
        for name, entry in study.links.items():
            if entry.geometry is not None:
                doc["links"][name].update(read_toml(entry.geometry))
    return doc


def _number(v, src, field: str) -> float:
    """:func:`linkfea.errors.check_number` (finite, |v| <= 1e15, no booleans); the design point's own
    field check (link/study file) bounds it further when the point is built."""
    return check_number(v, source=str(src), field=field, minimum=None)


def _parameter(path: str, spec, doc, src, method: str) -> Parameter:
    field = f"sweep.parameters.{path}"
    check_path(doc, path, source=str(src))
    if isinstance(spec, list):
        if not spec:
            raise _err("[]: empty list of values; give at least one value", src, field)
        if len(spec) > MAX_POINTS:
            raise _err(f"{len(spec)} values: more than the limit of {MAX_POINTS}", src, field)
        for j, v in enumerate(spec):  # numbers as every number; strings/tables go to the base file's check
            if isinstance(v, (bool, int, float)) and not isinstance(v, bool):
                _number(v, src, f"{field}[{j}]")
        return Parameter(path, values=tuple(spec))
    if isinstance(spec, Mapping):
        unknown = sorted(set(spec) - set(_RANGE_KEYS))
        if unknown:
            raise _err(f"unknown key {unknown[0]!r} in a range; valid keys: {', '.join(_RANGE_KEYS)}", src, field)
        for k in ("low", "high"):
            if k not in spec:
                raise _err(f"missing {k!r}: a range is {{ low = ..., high = ..., points = N }}", src, field)
        lo, hi = _number(spec["low"], src, f"{field}.low"), _number(spec["high"], src, f"{field}.high")
        if hi < lo:
            raise _err(f"{{low = {lo!r}, high = {hi!r}}}: empty range; high must be >= low", src, field)
        pts = spec.get("points")
        if method in ("grid", "zip"):
            if pts is None:
                raise _err(f"missing 'points': a {method} range needs points = N (>= 1)", src, field)
        if pts is not None:
            pts = check_number(pts, source=str(src), field=f"{field}.points", minimum=1, exclusive=False,
                               integer=True, maximum=MAX_POINTS)
        if pts is not None and pts > 1 and hi == lo:
            raise _err(f"{{low = {lo!r}, high = {hi!r}}}: empty range for {pts} points; high must be > low",
                       src, field)
        return Parameter(path, low=float(lo), high=float(hi), points=pts)
    raise _err(f"{spec!r}: must be a list of values or a range {{ low = ..., high = ..., points = N }}", src, field)


def _values(p: Parameter) -> list:
    if p.values is not None:
        return list(p.values)
    if p.points == 1:
        return [p.low]
    return [float(v) for v in np.linspace(p.low, p.high, p.points)]


def sample(parameters: tuple[Parameter, ...], method: str, *, samples: int | None = None, seed: int = 0,
           src=None) -> list[dict]:
    """The design points ``[{path: value}, ...]`` of ``parameters`` by ``method`` (module docstring)."""
    if method == "grid":
        lists = [_values(p) for p in parameters]
        n = math.prod(len(v) for v in lists)
        if n > MAX_POINTS:
            raise _err(f"{n} design points: more than the limit of {MAX_POINTS}; use sobol or lhs with samples",
                       src, "sweep.parameters")
        return [dict(zip((p.path for p in parameters), combo)) for combo in itertools.product(*lists)]
    if method == "zip":
        lists = [_values(p) for p in parameters]
        lengths = {p.path: len(v) for p, v in zip(parameters, lists)}
        if len(set(lengths.values())) != 1:
            raise _err(f"zip needs lists of one length; got {', '.join(f'{k}: {v}' for k, v in lengths.items())}",
                       src, "sweep.parameters")
        return [dict(zip((p.path for p in parameters), combo)) for combo in zip(*lists)]
    from scipy.stats import qmc  # lazy: scipy.stats only for sobol/lhs sampling

    d = len(parameters)
    eng = qmc.Sobol(d, scramble=True, seed=seed) if method == "sobol" else qmc.LatinHypercube(d, seed=seed)
    if method == "sobol":

        with warnings.catch_warnings():  # balance of a non-power-of-2 Sobol' sample: the user's choice
            warnings.simplefilter("ignore")
            u = eng.random(samples)
    else:
        u = eng.random(samples)
    out = []
    for row in u:
        pt = {}
        for p, x in zip(parameters, row):
            if p.values is not None:
                pt[p.path] = p.values[min(int(x * len(p.values)), len(p.values) - 1)]
            else:
                pt[p.path] = float(p.low + x * (p.high - p.low))
        out.append(pt)
    return out


def _flatten(params: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Unquoted keys (``link.width = [...]`` is TOML for a nested table) as dotted paths."""
    out = {}
    for k, v in params.items():
        p = f"{prefix}.{k}" if prefix else k
        if isinstance(v, Mapping) and not set(v) & set(_RANGE_KEYS):
            out.update(_flatten(v, p))
        else:
            out[p] = v
    return out


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read and validate a sweep file and draw its design points (nothing is computed).

    Raises
    ------
    InputError
        One line naming the file, the field, the value and what is allowed (unknown key,
        base, method, path, empty range, ``points`` < 1 ...).
    """
    src = Path(path)
    raw = read_toml(src)
    if "sweep" not in raw or not isinstance(raw["sweep"], Mapping):
        raise _err("missing [sweep] table", src, "sweep")
    unknown_top = sorted(set(raw) - {"sweep"})
    if unknown_top:
        raise _err(f"unknown section {unknown_top[0]!r}; a sweep file has only [sweep] and [sweep.parameters]",
                   src, unknown_top[0])
    sw = raw["sweep"]
    unknown = sorted(set(sw) - set(_SWEEP_KEYS))
    if unknown:
        raise _err(f"unknown key {unknown[0]!r}; valid keys: {', '.join(_SWEEP_KEYS)}", src, f"sweep.{unknown[0]}")
    name = sw.get("name", src.stem)
    if not isinstance(name, str) or not _NAME.match(name):
        raise _err(f"{name!r}: must be a file name (1 to 128 letters, digits, '_', '.', '-', not starting "
                   "with '.'; never a path)", src, "sweep.name")
    given = [k for k in ("link", "study") if k in sw]
    if len(given) != 1:
        raise _err("give exactly one base: link = \"geometry/....toml\" or study = \"pipelines/....toml\"", src,
                   "sweep")
    kind = given[0]
    base = _resolve(sw[kind], src, f"sweep.{kind}")
    method = sw.get("method", "grid")
    if method not in METHODS:
        raise _err(f"{method!r}: unknown method; valid methods: {', '.join(METHODS)}", src, "sweep.method")
    samples = sw.get("samples")
    if method in ("sobol", "lhs"):
        if samples is None:
            raise _err(f"missing: {method} needs samples = N (>= 1)", src, "sweep.samples")
        samples = check_number(samples, source=str(src), field="sweep.samples", minimum=1, exclusive=False,
                               integer=True, maximum=MAX_POINTS)
    elif samples is not None:
        raise _err(f"{samples!r}: samples is for sobol and lhs only (method is {method!r})", src, "sweep.samples")
    seed = sw.get("seed", 0)
    seed = check_number(seed, source=str(src), field="sweep.seed", minimum=0, exclusive=False, integer=True,
                        maximum=2**63 - 1)
    objective = sw.get("objective", "translational")
    if objective not in OBJECTIVES:
        raise _err(f"{objective!r}: valid objectives: {', '.join(OBJECTIVES)}", src, "sweep.objective")
    params = sw.get("parameters")
    if not isinstance(params, Mapping) or not params:
        raise _err("missing or empty: at least one \"dotted.path\" = [values] in [sweep.parameters]", src,
                   "sweep.parameters")
    doc = base_document(kind, base)
    parameters = tuple(_parameter(p, v, doc, src, method) for p, v in _flatten(params).items())
    points = sample(parameters, method, samples=samples, seed=seed, src=src)
    return Sweep(name, src, kind, base, doc, method, samples, seed, objective, parameters, tuple(points), raw)
