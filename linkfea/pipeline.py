"""The study pipeline behind ``linkfea run``: links → link models → manipulators → reports.

A study file (``pipelines/*.toml``, schema in ``/work/notes/STUDY-SCHEMA.md`` and below)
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
   over the workspace maps (:mod:`linkfea.assemble.study`);
5. :func:`write_outputs` — ``report.html``, ``report.md``, ``results.json``, PNG plots
   and ``provenance.json``, built in a temporary folder next to the output folder and
   moved into place only when complete (nothing half-written).

Study file
----------
::

    [study]       name (letters, digits, ``_.-``), title, notes (string or list: assumptions
                  printed in the report)
    [fea]         study-wide FEA overrides: size (mm), order (1|2), reference
                  ("block"|"rigid"|"distributing"), stiffness_ratio, max_dofs, force
    [links.NAME]  geometry = "path.toml" (then models ⊂ fea, beam, beam_euler, multibeam;
                  default fea, beam, multibeam; multibeam_segments = 4), or
                  compliance = 6×6 / stiffness = 6×6 (model "explicit")
    [manipulators.NAME]  type ("puu"|"orthoglide"|"delta"), foot, leg (link names),
                  actuator_stiffness, parallelogram ("numeric"|"analytic"),
                  link_models (optional subset), postures (optional subset of [postures]),
                  [manipulators.NAME.geometry] overrides
    [postures]    NAME = [x, y, z] (mm, world frame)
    [workspace]   diagonal = {start, stop, points}; slice = {axis, value, range, points}
    [reference]   table = "path.toml" (the paper's Table I)
    [outputs]     plots = true|false

Relative paths are resolved against the study file's folder, then the repository root.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import re
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, Mapping

import numpy as np

from .errors import InputError
from .paths import repo_root
from .tomlio import read_toml

logger = logging.getLogger(__name__)

#: Link model names (STUDY-SCHEMA.md).
LINK_MODELS = ("fea", "beam", "beam_euler", "multibeam", "explicit")
#: Models built by default for a link given by its geometry.
DEFAULT_GEOMETRY_MODELS = ("fea", "beam", "multibeam")
#: Parallelogram models of the parallelogram machines.
PARALLELOGRAM_MODELS = ("numeric", "analytic")
#: Default number of multi-beam segments.
DEFAULT_SEGMENTS = 4
#: The default study file and output root.
DEFAULT_PIPELINE = "pipelines/orthoglide.toml"

_SECTIONS = ("study", "fea", "links", "manipulators", "postures", "workspace", "reference", "outputs")
_FEA_KEYS = ("size", "order", "reference", "stiffness_ratio", "max_dofs", "force")
_LINK_KEYS = ("geometry", "models", "multibeam_segments", "compliance", "stiffness")
_MANIP_KEYS = ("type", "foot", "leg", "actuator_stiffness", "parallelogram", "geometry", "link_models", "postures")
_WORKSPACE_KEYS = ("diagonal", "slice")
_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")


# ----------------------------------------------------------------------------- study spec


@dataclass(frozen=True, eq=False)
class LinkEntry:
    """One ``[links.NAME]`` table.

    Attributes
    ----------
    name
        The link's name in the study.
    models
        Link models to build, in :data:`LINK_MODELS`.
    geometry
        Absolute path of the geometry TOML, or ``None`` for an explicit link.
    explicit
        (6, 6) compliance for an explicit link (from ``compliance`` or ``inv(stiffness)``).
    multibeam_segments
        N for the multi-beam model.
    """

    name: str
    models: tuple[str, ...]
    geometry: Path | None = None
    explicit: np.ndarray | None = None
    multibeam_segments: int = DEFAULT_SEGMENTS


@dataclass(frozen=True, eq=False)
class ManipulatorEntry:
    """One ``[manipulators.NAME]`` table (validated; the geometry overrides are passed on)."""

    name: str
    type: str
    links: Mapping[str, str]  # role ("foot", "leg") -> link name
    link_models: tuple[str, ...]
    postures: tuple[str, ...]  # names of the postures evaluated (default: all)
    table: Mapping[str, Any]  # the raw table, for the assembly stage


@dataclass(frozen=True, eq=False)
class Study:
    """A validated study file.

    Attributes
    ----------
    name, title
        From ``[study]``.
    source
        The study file.
    fea
        Study-wide FEA overrides (``size``, ``order``, ``reference``, ...).
    links, manipulators
        By name, in file order.
    postures
        Name -> (3,) platform point, mm.
    workspace
        The validated ``[workspace]`` table (may be empty).
    reference
        The parsed reference table (``data/reference/table1.toml``) or ``None``.
    reference_path
        Its path or ``None``.
    plots
        Whether PNG plots are drawn.
    raw
        The parsed file (for the assembly stage, which reads its own sections).
    notes
        ``[study] notes``: the study's assumptions, printed in the report.
    """

    name: str
    title: str
    source: Path
    fea: Mapping[str, Any]
    links: Mapping[str, LinkEntry]
    manipulators: Mapping[str, ManipulatorEntry]
    postures: Mapping[str, np.ndarray]
    workspace: Mapping[str, Any]
    reference: Mapping[str, Any] | None
    reference_path: Path | None
    plots: bool
    raw: Mapping[str, Any]
    notes: tuple[str, ...] = ()


def _err(msg, src, fld):
    return InputError(msg, source=str(src), field=fld)


def _choices(xs) -> str:
    return ", ".join(str(x) for x in xs) if xs else "(none)"


def _resolve_path(value, base: Path, src, fld) -> Path:
    if not isinstance(value, str) or not value:
        raise _err(f"{value!r}: must be a file path (string)", src, fld)
    p = Path(value).expanduser()
    cands = [p] if p.is_absolute() else [base / p, repo_root() / p]
    for c in cands:
        if c.is_file():
            return c.resolve()
    raise _err(f"{value!r}: file not found (looked in {', '.join(str(c.parent) for c in cands)})", src, fld)


def _number(v, src, fld, *, minimum=None, exclusive=True, integer=False, unit=""):
    ok = isinstance(v, (int, float)) and not isinstance(v, bool)
    if ok and integer and not float(v).is_integer():
        ok = False
    if ok and not math.isfinite(float(v)):
        ok = False
    if ok and minimum is not None:
        ok = v > minimum if exclusive else v >= minimum
    if not ok:
        what = "an integer" if integer else "a number"
        if minimum is not None:
            what += f" {'>' if exclusive else '>='} {minimum:g}"
        raise _err(f"{v!r}: must be {what}{' (' + unit + ')' if unit else ''}", src, fld)
    return int(v) if integer else float(v)


def _table(v, src, fld) -> Mapping[str, Any]:
    if not isinstance(v, Mapping):
        raise _err(f"{v!r}: must be a table", src, fld)
    return v


def _keys(table, allowed, src, prefix):
    for k in table:
        if k not in allowed:
            raise _err(f"unknown key {k!r}; valid keys: {_choices(allowed)}", src, f"{prefix}.{k}" if prefix else k)


def _matrix6(v, src, fld) -> np.ndarray:
    try:
        M = np.array(v, dtype=float)
    except (TypeError, ValueError):
        raise _err("must be a 6x6 array of numbers", src, fld) from None
    if M.shape != (6, 6):
        raise _err(f"must be a 6x6 array of numbers, got shape {M.shape}", src, fld)
    if not np.all(np.isfinite(M)):
        raise _err("has non-finite entries", src, fld)
    asym = np.linalg.norm(M - M.T) / max(np.linalg.norm(M), 1e-300)
    if asym > 1e-6:
        raise _err(f"is not symmetric (||M - M^T||/||M|| = {asym:.2e} > 1e-6)", src, fld)
    M = 0.5 * (M + M.T)
    ev = np.linalg.eigvalsh(M)
    if ev[0] <= 0:
        raise _err(f"is not positive definite (smallest eigenvalue {ev[0]:.3e})", src, fld)
    return M


def manipulator_types() -> tuple[str, ...]:
    """Valid manipulator types (the registry :data:`linkfea.assemble.manipulators.MANIPULATORS`)."""
    from .assemble.manipulators import MANIPULATORS

    return tuple(MANIPULATORS)


def _study_section(raw, src):
    st = _table(raw.get("study", {}), src, "study")
    _keys(st, ("name", "title", "notes"), src, "study")
    name = st.get("name", src.stem)
    if not isinstance(name, str) or not _NAME.match(name):
        raise _err(f"{name!r}: must be a name of letters, digits, '_', '.', '-'", src, "study.name")
    title = st.get("title", name)
    if not isinstance(title, str):
        raise _err(f"{title!r}: must be a string", src, "study.title")
    notes = st.get("notes", [])
    notes = [notes] if isinstance(notes, str) else notes
    if not isinstance(notes, list) or not all(isinstance(n, str) for n in notes):
        raise _err(f"{notes!r}: must be a string or a list of strings", src, "study.notes")
    return name, title, tuple(notes)


def _fea_section(raw, src) -> dict[str, Any]:
    from .spec import REFERENCE_MODELS

    fea = dict(_table(raw.get("fea", {}), src, "fea"))
    _keys(fea, _FEA_KEYS, src, "fea")
    out: dict[str, Any] = {}
    if "size" in fea:
        out["size"] = _number(fea["size"], src, "fea.size", minimum=0, unit="mm")
    if "order" in fea:
        if fea["order"] not in (1, 2) or isinstance(fea["order"], bool):
            raise _err(f"{fea['order']!r}: must be 1 or 2", src, "fea.order")
        out["order"] = int(fea["order"])
    if "reference" in fea:
        if fea["reference"] not in REFERENCE_MODELS:
            raise _err(f"{fea['reference']!r}: unknown reference model; valid: {_choices(REFERENCE_MODELS)}",
                       src, "fea.reference")
        out["reference"] = fea["reference"]
    if "stiffness_ratio" in fea:
        out["stiffness_ratio"] = _number(fea["stiffness_ratio"], src, "fea.stiffness_ratio", minimum=0)
    if "max_dofs" in fea:
        out["max_dofs"] = _number(fea["max_dofs"], src, "fea.max_dofs", minimum=0, integer=True)
    if "force" in fea:
        if not isinstance(fea["force"], bool):
            raise _err(f"{fea['force']!r}: must be true or false", src, "fea.force")
        out["force"] = fea["force"]
    return out


def _link_entry(name, t, src, base) -> LinkEntry:
    fld = f"links.{name}"
    t = _table(t, src, fld)
    _keys(t, _LINK_KEYS, src, fld)
    given = [k for k in ("geometry", "compliance", "stiffness") if k in t]
    if len(given) != 1:
        raise _err(f"give exactly one of geometry, compliance, stiffness (got {_choices(given)})", src, fld)
    if given[0] == "geometry":
        geom = _resolve_path(t["geometry"], base, src, f"{fld}.geometry")
        allowed = tuple(m for m in LINK_MODELS if m != "explicit")
        default = DEFAULT_GEOMETRY_MODELS
        explicit = None
    else:
        geom = None
        allowed, default = ("explicit",), ("explicit",)
        M = _matrix6(t[given[0]], src, f"{fld}.{given[0]}")
        explicit = M if given[0] == "compliance" else np.linalg.inv(M)
    models = t.get("models", list(default))
    if not isinstance(models, list) or not models:
        raise _err(f"{models!r}: must be a non-empty list of link models from {_choices(allowed)}", src,
                   f"{fld}.models")
    for m in models:
        if m not in allowed:
            what = "unknown link model" if m not in LINK_MODELS else f"not a model of a link given by {given[0]}"
            raise _err(f"{m!r}: {what}; valid here: {_choices(allowed)}", src, f"{fld}.models")
    seg = _number(t.get("multibeam_segments", DEFAULT_SEGMENTS), src, f"{fld}.multibeam_segments",
                  minimum=1, exclusive=False, integer=True)
    return LinkEntry(name, tuple(dict.fromkeys(models)), geom, explicit, seg)


def _roles(mtype: str) -> tuple[str, ...]:
    return ("foot", "leg")


def _manip_entry(name, t, src, links: Mapping[str, LinkEntry], types, postures) -> ManipulatorEntry:
    fld = f"manipulators.{name}"
    t = _table(t, src, fld)
    _keys(t, _MANIP_KEYS, src, fld)
    mtype = t.get("type")
    if mtype not in types:
        raise _err(f"{mtype!r}: unknown manipulator type; valid: {_choices(types)}", src, f"{fld}.type")
    roles = {}
    for role in _roles(mtype):
        ln = t.get(role)
        if ln not in links:
            raise _err(f"{ln!r}: unknown link; valid links: {_choices(links)}", src, f"{fld}.{role}")
        roles[role] = ln
    if "actuator_stiffness" in t:
        _number(t["actuator_stiffness"], src, f"{fld}.actuator_stiffness", minimum=0,
                unit="N/mm or N*mm/rad")
    if "parallelogram" in t:
        if mtype == "puu":
            raise _err("only for parallelogram machines (orthoglide, delta)", src, f"{fld}.parallelogram")
        if t["parallelogram"] not in PARALLELOGRAM_MODELS:
            raise _err(f"{t['parallelogram']!r}: unknown parallelogram model; valid: {_choices(PARALLELOGRAM_MODELS)}",
                       src, f"{fld}.parallelogram")
    if "geometry" in t:
        _table(t["geometry"], src, f"{fld}.geometry")
    # link models: those every role's link has; a single-model (explicit) link fits any model
    per_role = [links[ln].models for ln in roles.values()]
    multi = [ms for ms in per_role if not (len(ms) == 1 and ms[0] == "explicit")]
    if multi:
        common = [m for m in multi[0] if all(m in ms for ms in multi[1:])]
    else:
        common = ["explicit"]
    if "link_models" in t:
        req = t["link_models"]
        if not isinstance(req, list) or not req:
            raise _err(f"{req!r}: must be a non-empty list of link models from {_choices(common)}", src,
                       f"{fld}.link_models")
        for m in req:
            if m not in common:
                raise _err(f"{m!r}: not built for every link of this manipulator; valid: {_choices(common)}",
                           src, f"{fld}.link_models")
        common = list(dict.fromkeys(req))
    if not common:
        raise _err(f"its links share no link model ({', '.join(f'{r}={ln}' for r, ln in roles.items())})",
                   src, fld)
    pn = t.get("postures", list(postures))
    if not isinstance(pn, list) or not pn:
        raise _err(f"{pn!r}: must be a non-empty list of posture names from {_choices(postures)}", src,
                   f"{fld}.postures")
    for p in pn:
        if p not in postures:
            raise _err(f"{p!r}: unknown posture; valid postures: {_choices(postures)}", src, f"{fld}.postures")
    return ManipulatorEntry(name, mtype, MappingProxyType(roles), tuple(common), tuple(dict.fromkeys(pn)),
                            MappingProxyType(dict(t)))


def _postures(raw, src) -> dict[str, np.ndarray]:
    p = _table(raw.get("postures", {}), src, "postures")
    if not p:
        raise _err("at least one posture NAME = [x, y, z] (mm) is needed", src, "postures")
    out = {}
    for k, v in p.items():
        try:
            a = np.array(v, dtype=float)
        except (TypeError, ValueError):
            a = np.array([])
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise _err(f"{v!r}: must be [x, y, z], three finite numbers (mm)", src, f"postures.{k}")
        out[k] = a
    return out


def _workspace(raw, src) -> dict[str, Any]:
    w = dict(_table(raw.get("workspace", {}), src, "workspace"))
    _keys(w, _WORKSPACE_KEYS, src, "workspace")
    out = {}
    if "diagonal" in w:
        d = _table(w["diagonal"], src, "workspace.diagonal")
        _keys(d, ("start", "stop", "points"), src, "workspace.diagonal")
        s = _number(d.get("start"), src, "workspace.diagonal.start", unit="mm")
        e = _number(d.get("stop"), src, "workspace.diagonal.stop", unit="mm")
        if e <= s:
            raise _err(f"stop = {e:g} must be > start = {s:g}", src, "workspace.diagonal.stop")
        n = _number(d.get("points", 41), src, "workspace.diagonal.points", minimum=2, exclusive=False, integer=True)
        out["diagonal"] = {"start": s, "stop": e, "points": n}
    if "slice" in w:
        d = _table(w["slice"], src, "workspace.slice")
        _keys(d, ("axis", "value", "range", "points"), src, "workspace.slice")
        ax = d.get("axis", "z")
        if ax not in ("x", "y", "z"):
            raise _err(f"{ax!r}: must be one of x, y, z", src, "workspace.slice.axis")
        val = _number(d.get("value", 0.0), src, "workspace.slice.value", unit="mm")
        rg = d.get("range")
        if not (isinstance(rg, list) and len(rg) == 2):
            raise _err(f"{rg!r}: must be [min, max] (mm)", src, "workspace.slice.range")
        lo = _number(rg[0], src, "workspace.slice.range", unit="mm")
        hi = _number(rg[1], src, "workspace.slice.range", unit="mm")
        if hi <= lo:
            raise _err(f"{rg!r}: max must be > min", src, "workspace.slice.range")
        n = _number(d.get("points", 21), src, "workspace.slice.points", minimum=2, exclusive=False, integer=True)
        out["slice"] = {"axis": ax, "value": val, "range": [lo, hi], "points": n}
    return out


def load_study(path: str | os.PathLike) -> Study:
    """Read and validate a study file.

    Parameters
    ----------
    path
        The study TOML.

    Raises
    ------
    InputError
        One line naming the file, the field, the bad value and the valid choices.
    """
    src = Path(path)
    raw = read_toml(src)
    base = src.resolve().parent
    _keys(raw, _SECTIONS, src, "")
    name, title, notes = _study_section(raw, src)
    fea = _fea_section(raw, src)
    lt = _table(raw.get("links", {}), src, "links")
    if not lt:
        raise _err("at least one [links.NAME] table is needed", src, "links")
    links = {n: _link_entry(n, t, src, base) for n, t in lt.items()}
    postures = _postures(raw, src)
    types = manipulator_types()
    mt = _table(raw.get("manipulators", {}), src, "manipulators")
    manips = {n: _manip_entry(n, t, src, links, types, postures) for n, t in mt.items()}
    workspace = _workspace(raw, src)
    ref = _table(raw.get("reference", {}), src, "reference")
    _keys(ref, ("table",), src, "reference")
    ref_path = table = None
    if "table" in ref:
        ref_path = _resolve_path(ref["table"], base, src, "reference.table")
        table = read_toml(ref_path)
        # a posture compared with the table must be the table's posture (same name, same point)
        for pn, pt in table.get("postures", {}).items():
            if pn in postures and not np.allclose(postures[pn], np.asarray(pt, float), rtol=0, atol=1e-6):
                raise _err(f"{postures[pn].tolist()} differs from {pn} = {list(pt)} of the reference table "
                           f"{ref_path.name}; rename the posture or use the table's point", src, f"postures.{pn}")
    outs = _table(raw.get("outputs", {}), src, "outputs")
    _keys(outs, ("plots",), src, "outputs")
    plots = outs.get("plots", True)
    if not isinstance(plots, bool):
        raise _err(f"{plots!r}: must be true or false", src, "outputs.plots")
    return Study(name, title, src, MappingProxyType(fea), MappingProxyType(links), MappingProxyType(manips),
                 MappingProxyType(postures), MappingProxyType(workspace), table, ref_path, plots, raw, notes)


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True, eq=False)
class LinkModelResult:
    """A link's compliance by one model.

    Attributes
    ----------
    link, model
        Names.
    compliance
        (6, 6) in the link frame (:mod:`linkfea.conventions`), mm/N, 1/N, rad/(N·mm).
    provenance
        How it was obtained: ``source`` (geometry file), ``cache_key`` and ``cached``
        (fea), ``mesh`` figures, ``quality``, ``seconds``, model settings.
    """

    link: str
    model: str
    compliance: np.ndarray
    provenance: Mapping[str, Any] = field(default_factory=dict)

    @property
    def stiffness(self) -> np.ndarray:
        return np.linalg.inv(self.compliance)


@dataclass(frozen=True, eq=False)
class PostureResult:
    """A manipulator with one link model at one posture.

    Attributes
    ----------
    point
        (3,) platform reference point, mm, world frame.
    K, C
        (6, 6) Cartesian stiffness and compliance of the platform (world frame, about ``point``).
    principal
        :class:`linkfea.compare.Principal` of ``C``.
    rank, condition, singular
        Of ``K`` (as reported by the assembly).
    """

    posture: str
    point: np.ndarray
    K: np.ndarray
    C: np.ndarray
    principal: Any
    rank: int = 6
    condition: float = float("nan")
    singular: bool = False


@dataclass(frozen=True, eq=False)
class WorkspaceMap:
    """Principal compliances over a set of postures.

    ``kind`` is ``"diagonal"`` (``coordinate`` (n,): x = y = z of each point, mm) or
    ``"slice"`` (``u``, ``v`` (n,), the two in-plane coordinates, ``axis``/``value`` the
    plane).  ``points`` (n, 3) mm; ``translational``/``rotational`` (n, 3) ascending principal
    compliances (NaN where the posture is outside the workspace); ``valid`` (n,) bool.
    """

    kind: str
    points: np.ndarray
    translational: np.ndarray
    rotational: np.ndarray
    valid: np.ndarray
    coordinate: np.ndarray | None = None
    u: np.ndarray | None = None
    v: np.ndarray | None = None
    axis: str | None = None
    value: float | None = None
    shape: tuple[int, ...] | None = None


@dataclass(frozen=True)
class RatioRow:
    """Rotational compliance ratio of a 3-PUU to a 3-PRPaR (largest principal values)."""

    puu: str
    prpar: str
    link_model: str
    posture: str
    ratio: float
    paper: float | None


@dataclass(frozen=True, eq=False)
class StudyResult:
    """Everything a study computed; the reports are drawn from this alone.

    Attributes
    ----------
    study
        The validated :class:`Study`.
    links
        ``links[link][model]`` -> :class:`LinkModelResult`.
    comparisons
        ``comparisons[link][model]`` -> :class:`linkfea.compare.LinkComparison` (model vs fea).
    assembly
        ``assembly[manipulator][link_model][posture]`` -> :class:`PostureResult`.
    workspace
        ``workspace[manipulator][link_model][kind]`` -> :class:`WorkspaceMap`.
    reference_rows
        :class:`linkfea.compare.ReferenceRow` per manipulator, link model, posture, quantity.
    ratios
        :class:`RatioRow` per (PUU, PRPaR) pair, link model and posture.
    provenance
        Versions, timings per stage (s), cache keys, host, date.
    """

    study: Study
    links: Mapping[str, Mapping[str, LinkModelResult]]
    comparisons: Mapping[str, Mapping[str, Any]]
    assembly: Mapping[str, Mapping[str, Mapping[str, PostureResult]]]
    workspace: Mapping[str, Mapping[str, Mapping[str, WorkspaceMap]]]
    reference_rows: tuple = ()
    ratios: tuple = ()
    provenance: Mapping[str, Any] = field(default_factory=dict)


# ----------------------------------------------------------------------------- stages

#: ``progress(stage, fraction)``: a stage name and the fraction done in [0, 1] (or ``None``).
Progress = Callable[[str, "float | None"], None]


def _tick(progress, stage, fraction=None):
    if progress is not None:
        progress(stage, fraction)


def _link_spec(entry: LinkEntry):
    from .spec import load_link

    return load_link(entry.geometry)


def _fea(entry: LinkEntry, fea: Mapping[str, Any], cache, progress) -> LinkModelResult:
    from .characterise import characterise

    opts = {k: fea[k] for k in ("size", "order", "reference", "stiffness_ratio", "max_dofs", "force") if k in fea}
    t0 = time.perf_counter()
    sub = None if progress is None else (lambda stage, frac: progress(f"fea {entry.name}: {stage}", frac))
    res = characterise(entry.geometry, cache=cache, progress=sub, **opts)
    prov = {
        "source": str(entry.geometry),
        "cache_key": res.key,
        "cached": bool(res.cached),
        "mesh": dict(res.mesh),
        "quality": dict(res.quality),
        "timings": dict(res.timings),
        "settings": {"size": res.spec.mesh.size, "order": res.spec.mesh.order,
                     "reference": res.spec.reference.model},
        "seconds": time.perf_counter() - t0,
    }
    return LinkModelResult(entry.name, "fea", np.asarray(res.compliance, float), MappingProxyType(prov))


#: Version of the cached beam-model payloads (bump when the beam models change meaning).
BEAM_CACHE_SCHEMA = 1
#: Libraries whose versions key the cached beam models.
BEAM_KEY_LIBRARIES = ("linkfea", "sectionproperties", "trimesh", "shapely", "gmsh", "numpy", "scipy")


def _beam_store(cache):
    """The store of beam-model results: ``<cache root>/models`` (not listed by ``linkfea cache list``)."""
    if cache is False:
        return None
    from .cache import Cache, default_cache

    if isinstance(cache, Cache):
        root = cache.root
    elif cache is None:
        root = default_cache().root
    else:
        root = Path(cache)
    return Cache(root / "models", bundled=())


def _beam_key(spec, model: str, settings: Mapping[str, Any]) -> str:
    from importlib.metadata import PackageNotFoundError, version

    from .cache import key_of

    vers = {}
    for d in BEAM_KEY_LIBRARIES:
        try:
            vers[d] = version(d)
        except PackageNotFoundError:
            vers[d] = None
    c = spec.canonical()
    return key_of({"kind": "beam-model", "schema": BEAM_CACHE_SCHEMA, "model": model, "settings": dict(settings),
                   "family": c.get("family"), "params": c.get("params"), "material": c.get("material"),
                   "versions": vers})


def _beam(entry: LinkEntry, model: str, cache=None) -> LinkModelResult:
    from .shapes import family

    spec = _link_spec(entry)
    t0 = time.perf_counter()
    E, nu = spec.material.E, spec.material.nu
    if model == "multibeam":
        settings = {"segments": entry.multibeam_segments, "theory": "timoshenko"}
    else:
        settings = {"theory": "euler" if model == "beam_euler" else "timoshenko", "section_at": "mid-length"}
    store = _beam_store(cache)
    key = _beam_key(spec, model, settings)
    payload = store.get(key) if store is not None else None
    cached = payload is not None
    if payload is None:
        from . import models

        fam = family(spec.family)
        if model == "multibeam":
            bm = models.multibeam(fam, dict(spec.params), E, nu, n=entry.multibeam_segments, theory="timoshenko")
        else:
            bm = models.single_beam(fam, dict(spec.params), E, nu, theory=settings["theory"])
        payload = {"compliance": np.asarray(bm.matrix, float).tolist(), "stations": list(bm.stations),
                   "spec": spec.to_dict(), "model": model, "settings": settings}
        if store is not None:
            from .errors import CacheError

            try:
                store.put(key, payload)
            except CacheError as exc:  # pragma: no cover - disk trouble: compute next time
                logger.warning("beam model not cached: %s", exc)
    prov = {"source": str(entry.geometry), "settings": dict(settings, stations=payload["stations"]), "E": E,
            "nu": nu, "cache_key": key, "cached": cached, "seconds": time.perf_counter() - t0}
    return LinkModelResult(entry.name, model, np.asarray(payload["compliance"], float), MappingProxyType(prov))


def resolve_links(study: Study, *, fea_overrides: Mapping[str, Any] | None = None, cache=None,
                  progress: Progress | None = None) -> dict[str, dict[str, LinkModelResult]]:
    """Every link of the study with every requested model, as a 6×6 compliance.

    Parameters
    ----------
    study
        From :func:`load_study`.
    fea_overrides
        Settings overriding the study's ``[fea]`` table (e.g. from the command line).
    cache
        Passed to :func:`linkfea.characterise.characterise` (``None``: the default cache).
    progress
        ``progress(stage, fraction)``.

    Returns
    -------
    dict
        ``links[link][model]`` -> :class:`LinkModelResult`.
    """
    fea = dict(study.fea)
    fea.update({k: v for k, v in (fea_overrides or {}).items() if v is not None})
    jobs = [(e, m) for e in study.links.values() for m in e.models]
    out: dict[str, dict[str, LinkModelResult]] = {}
    for i, (e, m) in enumerate(jobs):
        _tick(progress, f"link {e.name}: {m}", i / max(len(jobs), 1))
        if m == "explicit":
            r = LinkModelResult(e.name, m, e.explicit, MappingProxyType({"source": str(study.source)}))
        elif m == "fea":
            r = _fea(e, fea, cache, progress)
        else:
            r = _beam(e, m, cache)
        logger.info("link %s, model %s: C resolved (%.2f s)", e.name, m, r.provenance.get("seconds", 0.0))
        out.setdefault(e.name, {})[m] = r
    _tick(progress, "links", 1.0)
    return out


def compare_links(links: Mapping[str, Mapping[str, LinkModelResult]]) -> dict[str, dict[str, Any]]:
    """Each non-FEA model of each link against its FEA compliance (links without ``fea`` are skipped)."""
    from .compare import compare_link

    out: dict[str, dict[str, Any]] = {}
    for ln, per in links.items():
        if "fea" not in per:
            continue
        for m, r in per.items():
            if m in ("fea", "explicit"):
                continue
            out.setdefault(ln, {})[m] = compare_link(r.compliance, per["fea"].compliance, link=ln, model_name=m)
    return out


# ----------------------------------------------------------------------------- assembly


def build_machine(study: Study, entry: ManipulatorEntry, links: Mapping[str, Mapping[str, LinkModelResult]],
                  link_model: str):
    """The manipulator object of ``entry`` with the link compliances of ``link_model``.

    A link with the single model ``explicit`` supplies it whatever ``link_model`` is.
    Built by :func:`linkfea.assemble.manipulators.build` (which validates the geometry keys).
    """
    from .assemble.manipulators import build

    comp = {}
    for role, ln in entry.links.items():
        per = links[ln]
        comp[role] = (per[link_model] if link_model in per else per["explicit"]).compliance
    t = entry.table
    return build(entry.type, foot_compliance=comp["foot"], leg_compliance=comp["leg"],
                 actuator_stiffness=t.get("actuator_stiffness"), parallelogram=t.get("parallelogram"),
                 geometry=t.get("geometry"), source=str(study.source), field=f"manipulators.{entry.name}")


def _ascending(a: np.ndarray) -> np.ndarray:
    return np.sort(np.asarray(a, float), axis=-1)


def _convert_map(wm) -> WorkspaceMap:
    """A :class:`linkfea.assemble.workspace.WorkspaceMap` as this module's flat :class:`WorkspaceMap`."""
    shape = wm.reachable.shape
    P = np.asarray(wm.points, float).reshape(-1, 3)
    tr = _ascending(wm.translational.reshape(-1, 3))
    rot = _ascending(wm.rotational.reshape(-1, 3))
    ok = np.asarray(wm.reachable).reshape(-1)
    if wm.kind == "diagonal":
        return WorkspaceMap("diagonal", P, tr, rot, ok, coordinate=np.asarray(wm.coordinates[0], float))
    axis = next(a for a in "xyz" if a not in wm.axes)
    iu, iv = ("xyz".index(a) for a in wm.axes)
    value = float(P[0, "xyz".index(axis)])
    return WorkspaceMap("slice", P, tr, rot, ok, u=P[:, iu], v=P[:, iv], axis=axis, value=value,
                        shape=tuple(shape))


def workspace_maps(machine, ws: Mapping[str, Any]) -> dict[str, WorkspaceMap]:
    """The study's workspace maps of one machine (batched; points outside the workspace are NaN)."""
    import warnings

    from .assemble.workspace import diagonal_map, slice_map
    from .errors import SingularityWarning

    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SingularityWarning)  # a map may graze singular postures
        if "diagonal" in ws:
            d = ws["diagonal"]
            out["diagonal"] = _convert_map(diagonal_map(machine, d["start"], d["stop"], d["points"]))
        if "slice" in ws:
            d = ws["slice"]
            out["slice"] = _convert_map(slice_map(machine, d["axis"], d["value"], d["range"], d["points"]))
    return out


def assemble_study(study: Study, links: Mapping[str, Mapping[str, LinkModelResult]], *,
                   progress: Progress | None = None):
    """Every manipulator with each of its link models at its postures and over the workspace.

    Returns
    -------
    assembly : dict
        ``assembly[manipulator][link_model][posture]`` -> :class:`PostureResult`.
    workspace : dict
        ``workspace[manipulator][link_model][kind]`` -> :class:`WorkspaceMap`.

    Raises
    ------
    KinematicsError
        A named posture is outside a manipulator's workspace (the study file, the manipulator,
        the posture and the chain are named).
    """
    from .assemble.workspace import evaluate
    from .compare import principal_compliances
    from .errors import KinematicsError

    assembly: dict = {}
    workspace: dict = {}
    jobs = [(e, lm) for e in study.manipulators.values() for lm in e.link_models]
    for i, (e, lm) in enumerate(jobs):
        _tick(progress, f"assemble {e.name} with {lm} links", i / max(len(jobs), 1))
        machine = build_machine(study, e, links, lm)
        pts = np.array([study.postures[p] for p in e.postures])
        try:
            res = evaluate(machine, pts)
        except KinematicsError as exc:
            raise KinematicsError(f"{study.source}: manipulators.{e.name} (postures {', '.join(e.postures)}): "
                                  f"{exc}") from None
        ms = res.stiffness
        per = {}
        for j, pn in enumerate(e.postures):
            C = np.asarray(ms.C[j], float)
            per[pn] = PostureResult(pn, pts[j], np.asarray(ms.K[j], float), C, principal_compliances(C),
                                    int(ms.rank[j]), float(ms.cond[j]), bool(ms.singular[j]))
        assembly.setdefault(e.name, {})[lm] = per
        workspace.setdefault(e.name, {})[lm] = workspace_maps(machine, study.workspace)
    _tick(progress, "assemble", 1.0)
    return assembly, workspace


def reference_rows(study: Study, assembly) -> tuple:
    """Rows of the paper's table (largest principal compliances) for every matching manipulator."""
    from .compare import against_reference

    if study.reference is None:
        return ()
    rows = []
    for mn, per in assembly.items():
        mtype = study.manipulators[mn].type
        for lm, per_p in per.items():
            for pn, pr in per_p.items():
                rows += against_reference(mn, mtype, lm, pn, pr.C, study.reference)
    return tuple(rows)


def rotational_ratios(study: Study, assembly) -> tuple:
    """PUU / PRPaR ratios of the largest principal rotational compliance, per link model and posture."""
    puus = [m for m, e in study.manipulators.items() if e.type == "puu" and m in assembly]
    prs = [m for m, e in study.manipulators.items() if e.type == "orthoglide" and m in assembly]
    vals = (study.reference or {}).get("values", {})
    rows = []
    for a in puus:
        for b in prs:
            for lm in assembly[a]:
                if lm not in assembly[b]:
                    continue
                for pn in assembly[a][lm]:
                    if pn not in assembly[b][lm]:
                        continue
                    r = assembly[a][lm][pn].principal.rotational[-1] / assembly[b][lm][pn].principal.rotational[-1]
                    pa, pb = vals.get("puu", {}).get(pn), vals.get("orthoglide", {}).get(pn)
                    paper = pa["rotational"] / pb["rotational"] if pa and pb else None
                    rows.append(RatioRow(a, b, lm, pn, float(r), paper))
    return tuple(rows)


# ----------------------------------------------------------------------------- outputs


def _versions() -> dict[str, str | None]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for d in ("linkfea", "numpy", "scipy", "gmsh", "scikit-fem", "sectionproperties", "trimesh", "matplotlib",
              "pypardiso"):
        try:
            out[d] = version(d)
        except PackageNotFoundError:
            out[d] = None
    return out


def write_outputs(result: StudyResult, out_dir: str | os.PathLike) -> list[Path]:
    """Write the reports into ``out_dir`` atomically.

    Everything is written into a fresh temporary folder next to ``out_dir`` and only then
    moved into place (an existing ``out_dir`` is replaced); on any error the temporary folder is
    removed and ``out_dir`` is left as it was.

    Returns the paths of the files written (inside ``out_dir``).
    """
    import json

    from . import report
    from .report import html, jsonout, markdown, plots

    out = Path(out_dir).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    old = None
    try:
        figs = plots.draw_all(result, tmp) if result.study.plots else []
        blocks = report.build_document(result, figs)
        markdown.write(blocks, tmp / "report.md")
        html.write(blocks, tmp, tmp / "report.html")
        jsonout.write(result, tmp / "results.json")
        (tmp / "provenance.json").write_text(json.dumps(jsonout.plain(dict(result.provenance)), indent=1,
                                                        allow_nan=False) + "\n", encoding="utf-8")
        shutil.copy2(result.study.source, tmp / "study.toml")
        if out.exists():
            old = out.parent / f".{out.name}.old-{os.getpid()}-{time.time_ns()}"
            os.replace(out, old)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and not out.exists():
            os.replace(old, out)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return sorted(out.iterdir())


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
        cache=None) -> RunOutput:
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
        ``stiffness_ratio``, ``max_dofs``, ``force``).
    cache
        The compliance cache for :func:`linkfea.characterise.characterise`.

    Raises
    ------
    InputError, KinematicsError, GeometryError, SolverError
        Nothing is written then.
    """
    import platform
    from datetime import datetime, timezone

    t0 = time.perf_counter()
    timings = {}
    path = Path(path) if path is not None else repo_root() / DEFAULT_PIPELINE
    study = load_study(path)
    timings["load"] = time.perf_counter() - t0
    t = time.perf_counter()
    links = resolve_links(study, fea_overrides=fea_overrides, cache=cache, progress=progress)
    timings["links"] = time.perf_counter() - t
    t = time.perf_counter()
    comparisons = compare_links(links)
    timings["compare"] = time.perf_counter() - t
    t = time.perf_counter()
    assembly, workspace = assemble_study(study, links, progress=progress)
    timings["assemble"] = time.perf_counter() - t
    import hashlib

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
    }
    result = StudyResult(study, links, comparisons, assembly, workspace, reference_rows(study, assembly),
                         rotational_ratios(study, assembly), prov)
    out = Path(out_dir) if out_dir is not None else default_out_dir(study)
    t = time.perf_counter()
    _tick(progress, "reports", None)
    timings["total_before_reports"] = time.perf_counter() - t0
    prov["timings"] = timings
    files = write_outputs(result, out)
    logger.info("study %s written to %s in %.1f s", study.name, out, time.perf_counter() - t0)
    return RunOutput(result, out.resolve(), tuple(files))
