"""Study files (``pipelines/*.toml``): parsing and validation into a frozen :class:`Study`.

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
                  actuator_stiffness, parallelogram ("numeric"|"analytic"|"closed-form"),
                  link_models (optional subset), postures (optional subset of [postures]),
                  [manipulators.NAME.geometry] overrides
                  or type = "chains": [[manipulators.NAME.chains]] tables of chain elements
                  (linkfea.pipeline.chains), posture_name, link_models
    [postures]    NAME = [x, y, z] (mm, world frame)
    [load]        wrench = [Fx, Fy, Fz, Mx, My, Mz] (N, N·mm, world frame, about the platform
                  point; default none): deflections, spring deflections, passive motions
    [workspace]   diagonal = {start, stop, points}; slice = {axis, value, range, points}
    [reference]   table = "path.toml" (the paper's Table I)
    [outputs]     plots = true|false

Relative paths are resolved against the study file's folder, then the repository root.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from ..outputs import NAME_RE
from ..assemble.manipulators import MANIPULATORS
from ..assemble.parallelogram import MODELS
from ..reference import check_model, check_stiffness_ratio
from ..spec import check_max_dofs, check_order, check_size, check_tolerance
from ..tomlio import read_toml
from ..bounds import ACTUATOR_MAX, COORD_MAX, MAX_MAP_POINTS, MAX_POSTURES, MAX_SEGMENTS, WRENCH_MAX
from ._checks import _choices, _err, _keys, _matrix6, _number, _resolve_path, _table, _vector
from .chains import CHAINS_KEYS, DEFAULT_POSTURE_NAME, check_chains

#: Link model names (STUDY-SCHEMA.md).
LINK_MODELS = ("fea", "beam", "beam_euler", "multibeam", "explicit")
#: Models built by default for a link given by its geometry.
DEFAULT_GEOMETRY_MODELS = ("fea", "beam", "multibeam")
#: Parallelogram models of the parallelogram machines (defined in :mod:`linkfea.assemble.parallelogram`).
PARALLELOGRAM_MODELS = MODELS
#: Default number of multi-beam segments.
DEFAULT_SEGMENTS = 4
#: The default study file and output root.
DEFAULT_PIPELINE = "pipelines/orthoglide.toml"

_SECTIONS = ("study", "fea", "links", "manipulators", "postures", "load", "workspace", "reference", "outputs")
_FEA_KEYS = ("size", "order", "reference", "stiffness_ratio", "max_dofs", "force", "tolerance", "estimate")
_FEA_CHECKS = {"size": check_size, "order": check_order, "reference": check_model,
               "stiffness_ratio": check_stiffness_ratio, "max_dofs": check_max_dofs}
_LINK_KEYS = ("geometry", "models", "multibeam_segments", "compliance", "stiffness")
_MANIP_KEYS = ("type", "foot", "leg", "actuator_stiffness", "parallelogram", "geometry", "link_models", "postures")
_WORKSPACE_KEYS = ("diagonal", "slice")
_NAME = NAME_RE  # a file name, never a path (linkfea.outputs)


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
    spec
        A :class:`linkfea.spec.LinkSpec` to use instead of reading ``geometry`` (a design point of
        ``linkfea sweep``: the geometry file's content with parameters changed), else ``None``.
    """

    name: str
    models: tuple[str, ...]
    geometry: Path | None = None
    explicit: np.ndarray | None = None
    multibeam_segments: int = DEFAULT_SEGMENTS
    spec: Any = None


@dataclass(frozen=True, eq=False)
class ManipulatorEntry:
    """One ``[manipulators.NAME]`` table (validated; the geometry overrides are passed on)."""

    name: str
    type: str
    links: Mapping[str, str]  # role ("foot", "leg") -> link name
    link_models: tuple[str, ...]
    postures: tuple[str, ...]  # names of the postures evaluated (default: all)
    table: Mapping[str, Any]  # the raw table, for the assembly stage
    chains: Any = None  # type "chains": its linkfea.pipeline.chains.ChainsDescription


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
    wrench
        ``[load] wrench``: (6,) ``[Fx, Fy, Fz, Mx, My, Mz]`` (N, N·mm) at the platform point,
        world frame, or ``None``.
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
    wrench: np.ndarray | None = None


def manipulator_types() -> tuple[str, ...]:
    """Valid manipulator types (the registry :data:`linkfea.assemble.manipulators.MANIPULATORS`)."""
    return (*MANIPULATORS, "chains")


def _study_section(raw, src):
    st = _table(raw.get("study", {}), src, "study")
    _keys(st, ("name", "title", "notes"), src, "study")
    name = st.get("name", src.stem)
    if not isinstance(name, str) or not _NAME.match(name):
        raise _err(f"{name!r}: must be a file name (1 to 128 letters, digits, '_', '.', '-', not starting "
                   "with '.'; never a path)", src, "study.name")
    title = st.get("title", name)
    if not isinstance(title, str):
        raise _err(f"{title!r}: must be a string", src, "study.title")
    notes = st.get("notes", [])
    notes = [notes] if isinstance(notes, str) else notes
    if not isinstance(notes, list) or not all(isinstance(n, str) for n in notes):
        raise _err(f"{notes!r}: must be a string or a list of strings", src, "study.notes")
    return name, title, tuple(notes)


def _fea_section(raw, src) -> dict[str, Any]:
    fea = dict(_table(raw.get("fea", {}), src, "fea"))
    _keys(fea, _FEA_KEYS, src, "fea")
    out: dict[str, Any] = {}
    for key, check in _FEA_CHECKS.items():  # the link stage's own checks (spec, reference)
        if key in fea:
            out[key] = check(fea[key], source=str(src), field=f"fea.{key}")
    if "force" in fea:
        if not isinstance(fea["force"], bool):
            raise _err(f"{fea['force']!r}: must be true or false", src, "fea.force")
        out["force"] = fea["force"]
    if "tolerance" in fea:  # relative; refine each FEA link until its estimated error is below it
        out["tolerance"] = check_tolerance(fea["tolerance"], source=str(src), field="fea.tolerance")
    if "estimate" in fea:  # solve the error-estimate ladder (linkfea.convergence) at the given size
        if not isinstance(fea["estimate"], bool):
            raise _err(f"{fea['estimate']!r}: must be true or false", src, "fea.estimate")
        out["estimate"] = fea["estimate"]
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
                  minimum=1, exclusive=False, integer=True, maximum=MAX_SEGMENTS)
    return LinkEntry(name, tuple(dict.fromkeys(models)), geom, explicit, seg)


def _roles(mtype: str) -> tuple[str, ...]:
    return ("foot", "leg")


def _manip_entry(name, t, src, links: Mapping[str, LinkEntry], types, postures) -> ManipulatorEntry:
    fld = f"manipulators.{name}"
    t = _table(t, src, fld)
    if t.get("type") == "chains":
        return _chains_entry(name, t, src, links)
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
        _number(t["actuator_stiffness"], src, f"{fld}.actuator_stiffness", minimum=0, maximum=ACTUATOR_MAX,
                unit="N/mm or N*mm/rad")
    if "parallelogram" in t:
        if mtype == "puu":
            raise _err("only for parallelogram machines (orthoglide, delta)", src, f"{fld}.parallelogram")
        if t["parallelogram"] not in PARALLELOGRAM_MODELS:
            raise _err(f"{t['parallelogram']!r}: unknown parallelogram model; valid: {_choices(PARALLELOGRAM_MODELS)}",
                       src, f"{fld}.parallelogram")
    if "geometry" in t:
        _table(t["geometry"], src, f"{fld}.geometry")
    common = _link_models(t, roles, links, src, fld)
    pn = t.get("postures", list(postures))
    if not isinstance(pn, list) or not pn:
        raise _err(f"{pn!r}: must be a non-empty list of posture names from {_choices(postures)}", src,
                   f"{fld}.postures")
    for p in pn:
        if p not in postures:
            raise _err(f"{p!r}: unknown posture; valid postures: {_choices(postures)}", src, f"{fld}.postures")
    return ManipulatorEntry(name, mtype, MappingProxyType(roles), tuple(common), tuple(dict.fromkeys(pn)),
                            MappingProxyType(dict(t)))


def _link_models(t, roles: Mapping[str, str], links: Mapping[str, LinkEntry], src, fld) -> list[str]:
    """Link models of a manipulator: those every link of it has (a single-model explicit link fits any),
    or the subset ``link_models`` of them; ``["explicit"]`` when it uses no study link."""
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
    return common


def _chains_entry(name, t, src, links: Mapping[str, LinkEntry]) -> ManipulatorEntry:
    """A ``type = "chains"`` manipulator (:mod:`linkfea.pipeline.chains`): one posture, the described one."""
    fld = f"manipulators.{name}"
    for k in t:
        if k not in CHAINS_KEYS:
            hint = (" (a chains manipulator has one posture, the one described: name it with posture_name)"
                    if k == "postures" else "")
            raise _err(f"unknown key {k!r} for type \"chains\"; valid keys: {_choices(CHAINS_KEYS)}{hint}", src,
                       f"{fld}.{k}")
    if "chains" not in t:
        raise _err(f"missing: a chains manipulator needs [[{fld}.chains]] tables", src, f"{fld}.chains")
    desc = check_chains(name, t["chains"], src, list(links))
    pname = t.get("posture_name", DEFAULT_POSTURE_NAME)
    if not isinstance(pname, str) or not pname.strip():
        raise _err(f"{pname!r}: must be a non-empty string", src, f"{fld}.posture_name")
    common = _link_models(t, desc.roles, links, src, fld)
    return ManipulatorEntry(name, "chains", desc.roles, tuple(common), (pname,), MappingProxyType(dict(t)), desc)


def _load(raw, src) -> np.ndarray | None:
    """``[load] wrench = [Fx, Fy, Fz, Mx, My, Mz]`` (N, N·mm) or ``None``."""
    ld = _table(raw.get("load", {}), src, "load")
    _keys(ld, ("wrench",), src, "load")
    if "wrench" not in ld:
        return None
    return _vector(ld["wrench"], src, "load.wrench", 6, "[Fx, Fy, Fz, Mx, My, Mz], six finite numbers", "N, N*mm; "
                   "world frame, about the platform point", bound=WRENCH_MAX)


def _postures(raw, src, required: bool = True) -> dict[str, np.ndarray]:
    p = _table(raw.get("postures", {}), src, "postures")
    if not p and required:
        raise _err("at least one posture NAME = [x, y, z] (mm) is needed", src, "postures")
    if len(p) > MAX_POSTURES:
        raise _err(f"{len(p)} postures: more than the limit of {MAX_POSTURES}; use [workspace] maps for many points",
                   src, "postures")
    return {k: _vector(v, src, f"postures.{k}", 3, "[x, y, z], three finite numbers", "mm", bound=COORD_MAX)
            for k, v in p.items()}


def _map_points(v, src, fld, dims: int) -> int:
    """Points per side of a map (>= 2); the map's ``points**dims`` must stay within :data:`MAX_MAP_POINTS`."""
    n = _number(v, src, fld, minimum=2, exclusive=False, integer=True)
    if n ** dims > MAX_MAP_POINTS:
        total = f"{n}" if dims == 1 else f"{n}^{dims} = {n ** dims}"
        raise _err(f"{total} map points: more than the limit of {MAX_MAP_POINTS} (about 3 kB per point at peak: "
                   f"~{n ** dims * 3e-6:.3g} GB)", src, fld)
    return n


def _workspace(raw, src) -> dict[str, Any]:
    w = dict(_table(raw.get("workspace", {}), src, "workspace"))
    _keys(w, _WORKSPACE_KEYS, src, "workspace")
    out = {}
    if "diagonal" in w:
        d = _table(w["diagonal"], src, "workspace.diagonal")
        _keys(d, ("start", "stop", "points"), src, "workspace.diagonal")
        s = _number(d.get("start"), src, "workspace.diagonal.start", unit="mm", minimum=-COORD_MAX,
                    exclusive=False, maximum=COORD_MAX)
        e = _number(d.get("stop"), src, "workspace.diagonal.stop", unit="mm", minimum=-COORD_MAX,
                    exclusive=False, maximum=COORD_MAX)
        if e <= s:
            raise _err(f"stop = {e:g} must be > start = {s:g}", src, "workspace.diagonal.stop")
        n = _map_points(d.get("points", 41), src, "workspace.diagonal.points", 1)
        out["diagonal"] = {"start": s, "stop": e, "points": n}
    if "slice" in w:
        d = _table(w["slice"], src, "workspace.slice")
        _keys(d, ("axis", "value", "range", "points"), src, "workspace.slice")
        ax = d.get("axis", "z")
        if ax not in ("x", "y", "z"):
            raise _err(f"{ax!r}: must be one of x, y, z", src, "workspace.slice.axis")
        val = _number(d.get("value", 0.0), src, "workspace.slice.value", unit="mm", minimum=-COORD_MAX,
                      exclusive=False, maximum=COORD_MAX)
        rg = d.get("range")
        lo, hi = _vector(rg, src, "workspace.slice.range", 2, "[min, max]", "mm", bound=COORD_MAX)
        if hi <= lo:
            raise _err(f"{rg!r}: max must be > min", src, "workspace.slice.range")
        n = _map_points(d.get("points", 21), src, "workspace.slice.points", 2)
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
    return study_from_dict(read_toml(src), src)


def study_from_dict(raw: Mapping[str, Any], src: str | os.PathLike) -> Study:
    """Validate parsed study-file content ``raw`` as if read from ``src`` (relative paths resolve
    against ``src``'s folder; errors name ``src``); :func:`load_study` is ``read_toml`` + this."""
    src = Path(src)
    base = src.resolve().parent
    _keys(raw, _SECTIONS, src, "")
    name, title, notes = _study_section(raw, src)
    fea = _fea_section(raw, src)
    lt = _table(raw.get("links", {}), src, "links")
    if not lt:
        raise _err("at least one [links.NAME] table is needed", src, "links")
    links = {n: _link_entry(n, t, src, base) for n, t in lt.items()}
    types = manipulator_types()
    mt = _table(raw.get("manipulators", {}), src, "manipulators")
    # a study of chains manipulators only needs no [postures]: each has its described posture
    only_chains = bool(mt) and all(isinstance(t, Mapping) and t.get("type") == "chains" for t in mt.values())
    postures = _postures(raw, src, required=not only_chains)
    manips = {n: _manip_entry(n, t, src, links, types, postures) for n, t in mt.items()}
    workspace = _workspace(raw, src)
    wrench = _load(raw, src)
    ref = _table(raw.get("reference", {}), src, "reference")
    _keys(ref, ("table",), src, "reference")
    ref_path = table = None
    if "table" in ref:
        ref_path = _resolve_path(ref["table"], base, src, "reference.table")
        table = read_toml(ref_path)
        # a posture compared with the table must be the table's posture (same name, same point)
        tp = table.get("postures", {})
        for pn, pt in (tp.items() if isinstance(tp, Mapping) else ()):
            pt = _vector(pt, ref_path, f"postures.{pn}", 3, "[x, y, z], three finite numbers", "mm", bound=COORD_MAX)
            if pn in postures and not np.allclose(postures[pn], pt, rtol=0, atol=1e-6):
                raise _err(f"{postures[pn].tolist()} differs from {pn} = {pt.tolist()} of the reference table "
                           f"{ref_path.name}; rename the posture or use the table's point", src, f"postures.{pn}")
    outs = _table(raw.get("outputs", {}), src, "outputs")
    _keys(outs, ("plots",), src, "outputs")
    plots = outs.get("plots", True)
    if not isinstance(plots, bool):
        raise _err(f"{plots!r}: must be true or false", src, "outputs.plots")
    return Study(name, title, src, MappingProxyType(fea), MappingProxyType(links), MappingProxyType(manips),
                 MappingProxyType(postures), MappingProxyType(workspace), table, ref_path, plots, raw, notes,
                 wrench)
