"""Calibration files (``pipelines/*_calibration.toml``): parsing and validation into a frozen
:class:`Calibration`.  The schema is documented in ``docs/calibration-files.md``.

::

    [calibration]   name, title, notes, study = "path.toml" (the base study)
    [model]         links = "closed_form" (the fast link models in the loop), correction =
                    "none" | "fea" (start-point congruence to the FEA compliances)
    [fit]           starts (default 8), seed, rtol (identifiability threshold s_k / s_max,
                    default 1e-3), intervals = true (then every target needs an uncertainty)
    [confirm]       fea = true|false, size (mm, FEA mesh size of the confirmation), order
    [[targets]]     manipulator, posture, value, one of sigma (absolute) | sigma_rel | digits
                    (rounding of a printed value: sigma = half a unit of the last digit / sqrt 3),
                    and the quantity:
                      kind = "block":  block = "translational"|"rotational",
                                       statistic = "diagonal"|"max"|"min"|"mean"
                      kind = "entry":  row = "dx".."rz", column = "Fx".."Mz"
                      kind = "deflection": wrench = [6 numbers], component = "dx".."rz"
    [[free]]        name, path = "dotted.path" or paths = [...] (tied: one value), bounds = [lo, hi],
                    start (default: the study's value), scale = "log" (default) | "linear";
                    besides the study's numbers: manipulators.NAME.geometry.foot_angle,
                    foot_tilt_z, foot_tilt_y (rad) and
                    manipulators.NAME.mounting.{foot_base,joint1,joint2}.{dx..rz} (joint mounting
                    compliances, 0 = rigid by default: give a start inside the bounds)

Every mistake is ONE :class:`~linkfea.errors.InputError` line naming the file, the field, the
value and what is allowed, raised before anything is computed.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from ..assemble.manipulators import geometry_parameters, manipulator_class
from ..conventions import TWIST, WRENCH
from ..dotted import get as get_path
from ..pipeline import load_study
from ..pipeline._checks import _choices, _err, _keys, _number, _resolve_path, _table
from ..spec import load_link
from ..tomlio import read_toml

_SECTIONS = ("calibration", "model", "fit", "confirm", "targets", "free")
KINDS = ("block", "entry", "deflection")
STATISTICS = ("diagonal", "max", "min", "mean")
BLOCKS = ("translational", "rotational")
LINK_MODELS = ("closed_form",)
CORRECTIONS = ("none", "fea")
#: Manipulator types whose machines the fit loop builds.
FIT_TYPES = ("puu", "orthoglide", "delta")


@dataclass(frozen=True)
class Target:
    """One measured or published quantity.

    ``value`` in the quantity's unit (mm/N, rad/(N·mm), 1/N, mm or rad); ``sigma`` its absolute
    standard uncertainty (``nan`` when none was given and none is needed).
    """

    label: str
    manipulator: str
    posture: str
    kind: str
    value: float
    sigma: float
    block: str = ""
    statistic: str = ""
    row: int = -1
    column: int = -1
    wrench: tuple[float, ...] = ()
    component: int = -1


@dataclass(frozen=True)
class FreeParameter:
    """A fitted quantity: the study values at ``paths`` (tied) within ``bounds``."""

    name: str
    paths: tuple[str, ...]
    low: float
    high: float
    start: float
    scale: str = "log"
    unit: str = ""


@dataclass(frozen=True, eq=False)
class Calibration:
    """A validated calibration file.  ``document``: the expanded study document (see :func:`expand`)."""

    name: str
    title: str
    source: Path
    study: Any  # linkfea.pipeline.Study
    document: Mapping[str, Any]
    targets: tuple[Target, ...]
    free: tuple[FreeParameter, ...]
    notes: tuple[str, ...] = ()
    correction: str = "none"
    starts: int = 8
    seed: int = 0
    rtol: float = 1e-3
    intervals: bool = True
    confirm_fea: bool = True
    confirm: Mapping[str, Any] = field(default_factory=dict)


def expand(study) -> dict[str, Any]:
    """The study as one document the free paths address.

    ``links.NAME.link.*`` / ``links.NAME.material.{E,nu}``: the link's geometry file (parameters with
    defaults filled in, the material's E and nu); ``manipulators.NAME.actuator_stiffness`` and
    ``manipulators.NAME.geometry.*``: the machine's values, defaults of its type filled in, plus the
    virtual ``foot_angle``, ``foot_tilt_z``, ``foot_tilt_y`` (rad, 0: the study's ``foot_frame``;
    :data:`FOOT_TILT_Z`) of machines with a foot frame;
    ``manipulators.NAME.mounting.WHERE.C``: virtual joint mounting compliances (:data:`MOUNTINGS`,
    ``C`` one of dx..rz; 0 = rigid).
    """


    doc = copy.deepcopy(dict(study.raw))
    for name, e in study.links.items():
        if e.geometry is None:
            continue
        spec = load_link(e.geometry)
        doc["links"][name]["family"] = spec.family
        doc["links"][name]["link"] = {k: v for k, v in spec.params.items()}
        doc["links"][name]["material"] = {"E": spec.material.E, "nu": spec.material.nu}
    for name, m in study.manipulators.items():
        if m.type not in FIT_TYPES:
            continue
        cls = manipulator_class(m.type)
        ex = cls.example()
        t = doc["manipulators"][name]
        t.setdefault("actuator_stiffness", getattr(ex, "actuator_stiffness", None))
        g = t.setdefault("geometry", {})
        for f in dataclasses.fields(cls):
            if f.name in geometry_parameters(m.type) and f.name not in g:
                v = getattr(ex, f.name)
                g[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
        if "foot_frame" in g:
            g[FOOT_ANGLE] = 0.0  # virtual: the foot frame turned about its own x axis (rad), see model.py
            g[FOOT_TILT_Z] = g[FOOT_TILT_Y] = 0.0  # virtual: the foot's axis inclined to the actuator (rad)
        # virtual: joint mounting compliances (0 = rigid mounting), see model.py and MOUNTINGS
        foot = doc["links"].get(m.links.get("foot"), {})
        t[MOUNTING] = {where: {c: 0.0 for c in TWIST} for where in MOUNTINGS
                       if where != "foot_base" or _numeric((foot.get("link") or {}).get("length"))}
    return doc


#: The virtual geometry key of a foot's mounting angle (rad, about the foot's x axis, from ``foot_frame``).
FOOT_ANGLE = "foot_angle"
#: The virtual geometry keys of a foot's axis inclination (rad): the foot frame turned, about the joint
#: centre, by ``foot_tilt_y`` about the chain's local y axis and then by ``foot_tilt_z`` about its local z
#: axis (``R_z(tz) R_y(ty) · foot_frame · R_x(foot_angle)``): a bracket whose beam is not along its actuator.
FOOT_TILT_Z, FOOT_TILT_Y = "foot_tilt_z", "foot_tilt_y"
#: The virtual table of joint mounting compliances of a machine (``manipulators.NAME.mounting.WHERE.C``).
MOUNTING = "mounting"
#: Where a mounting spring sits (each a diagonal 6-dof spring ``dx dy dz`` mm/N, ``rx ry rz``
#: rad/(N·mm), in series, default 0 = rigid):
#:
#: * ``foot_base``: the foot's bolted face on the carriage (foot frame axes, at ``x = -length`` of the
#:   foot link; moved to the foot's reference point by the adjoint; only for a foot with a geometry);
#: * ``joint1``: the leg's first joint (its bearing seat in the foot's boss; foot frame axes, at the
#:   foot's reference point = the joint centre);
#: * ``joint2``: the leg's far joint (leg frame axes at its reference point; for a parallelogram
#:   machine the joint of EACH bar, added to the bar's compliance).
MOUNTINGS = ("foot_base", "joint1", "joint2")


def _numeric(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def free_paths(doc: Mapping[str, Any], study) -> list[str]:
    """Every dotted path a free parameter may name (numbers of links and fitted machines)."""
    out = []
    for name in study.links:
        t = doc["links"][name]
        out += [f"links.{name}.link.{k}" for k, v in t.get("link", {}).items() if _numeric(v)]
        out += [f"links.{name}.material.{k}" for k in t.get("material", {})]
    for name, m in study.manipulators.items():
        if m.type not in FIT_TYPES:
            continue
        t = doc["manipulators"][name]
        if _numeric(t.get("actuator_stiffness")):
            out.append(f"manipulators.{name}.actuator_stiffness")
        for k, v in t.get("geometry", {}).items():
            if _numeric(v):
                out.append(f"manipulators.{name}.geometry.{k}")
            elif isinstance(v, list) and all(_numeric(x) for x in v):
                out += [f"manipulators.{name}.geometry.{k}.{i}" for i in range(len(v))]
        for where, comps in t.get(MOUNTING, {}).items():
            out += [f"manipulators.{name}.{MOUNTING}.{where}.{c}" for c in comps]
    return out


def _index(v, names, src, fld):
    if v not in names:
        raise _err(f"{v!r}: must be one of {_choices(names)}", src, fld)
    return names.index(v)


def _sigma(t, value, src, fld, required: bool) -> float:
    given = [k for k in ("sigma", "sigma_rel", "digits") if k in t]
    if len(given) > 1:
        raise _err(f"give one of sigma, sigma_rel, digits (got {_choices(given)})", src, fld)
    if not given:
        if required:
            raise _err("no uncertainty: give sigma (absolute), sigma_rel or digits (a rounded printed value); "
                       "required while [fit] intervals = true", src, fld)
        return math.nan
    k = given[0]
    if k == "sigma":
        return _number(t[k], src, f"{fld}.sigma", minimum=0)
    if k == "sigma_rel":
        return abs(value) * _number(t[k], src, f"{fld}.sigma_rel", minimum=0)
    n = _number(t[k], src, f"{fld}.digits", minimum=1, exclusive=False, integer=True)
    ulp = 10.0 ** (math.floor(math.log10(abs(value))) - n + 1)
    return 0.5 * ulp / math.sqrt(3.0)  # uniform rounding error of half a unit in the last digit


def _target(i, t, src, study, required) -> Target:
    fld = f"targets[{i}]"
    t = _table(t, src, fld)
    _keys(t, ("label", "manipulator", "posture", "kind", "value", "sigma", "sigma_rel", "digits", "block",
              "statistic", "row", "column", "wrench", "component"), src, fld)
    mn = t.get("manipulator")
    fitted = [n for n, m in study.manipulators.items() if m.type in FIT_TYPES]
    if mn not in fitted:
        raise _err(f"{mn!r}: not a manipulator of the study the fit can build; valid: {_choices(fitted)}", src,
                   f"{fld}.manipulator")
    pn = t.get("posture")
    valid = study.manipulators[mn].postures
    if pn not in valid:
        raise _err(f"{pn!r}: the study has no such posture for {mn}; valid postures: {_choices(valid)}", src,
                   f"{fld}.posture")
    kind = t.get("kind", "block")
    _index(kind, list(KINDS), src, f"{fld}.kind")
    value = _number(t.get("value"), src, f"{fld}.value")
    if kind != "deflection" and value <= 0:
        raise _err(f"{value!r}: a compliance target must be > 0 (fitted on logs)", src, f"{fld}.value")
    if value == 0:
        raise _err("0: must be non-zero (fitted on logs)", src, f"{fld}.value")
    sigma = _sigma(t, value, src, fld, required)
    kw: dict[str, Any] = {}
    if kind == "block":
        kw["block"] = BLOCKS[_index(t.get("block"), list(BLOCKS), src, f"{fld}.block")]
        kw["statistic"] = STATISTICS[_index(t.get("statistic", "diagonal"), list(STATISTICS), src,
                                            f"{fld}.statistic")]
        what = f"{kw['block'][:3]} {kw['statistic']}"
    elif kind == "entry":
        kw["row"] = _index(t.get("row"), list(TWIST), src, f"{fld}.row")
        kw["column"] = _index(t.get("column"), list(WRENCH), src, f"{fld}.column")
        what = f"C[{TWIST[kw['row']]},{WRENCH[kw['column']]}]"
    else:
        w = t.get("wrench")
        if not (isinstance(w, list) and len(w) == 6 and all(_numeric(x) for x in w)):
            raise _err(f"{w!r}: must be [Fx, Fy, Fz, Mx, My, Mz] (N, N*mm)", src, f"{fld}.wrench")
        kw["wrench"] = tuple(float(x) for x in w)
        kw["component"] = _index(t.get("component"), list(TWIST), src, f"{fld}.component")
        what = f"deflection {TWIST[kw['component']]}"
    label = t.get("label", f"{mn} {pn} {what}")
    return Target(str(label), mn, pn, kind, value, sigma, **kw)


def _free(i, t, src, doc, valid, study) -> FreeParameter:
    fld = f"free[{i}]"
    t = _table(t, src, fld)
    _keys(t, ("name", "path", "paths", "bounds", "start", "scale", "unit"), src, fld)
    if ("path" in t) == ("paths" in t):
        raise _err("give exactly one of path, paths", src, fld)
    paths = [t["path"]] if "path" in t else t["paths"]
    if not isinstance(paths, list) or not paths or not all(isinstance(p, str) for p in paths):
        raise _err(f"{paths!r}: must be a dotted path or a list of them", src, f"{fld}.paths")
    for p in paths:
        if p not in valid:
            raise _err(f"{p!r}: no such free path; valid paths: {_choices(valid)}", src,
                       f"{fld}.{'path' if 'path' in t else 'paths'}")
    scale = t.get("scale", "log")
    _index(scale, ["log", "linear"], src, f"{fld}.scale")
    b = t.get("bounds")
    if not (isinstance(b, list) and len(b) == 2 and all(_numeric(x) for x in b)):
        raise _err(f"{b!r}: must be [low, high]", src, f"{fld}.bounds")
    lo, hi = float(b[0]), float(b[1])
    if not lo < hi:
        raise _err(f"{b!r}: low must be < high", src, f"{fld}.bounds")
    if scale == "log" and lo <= 0:
        raise _err(f"{b!r}: a log-scale parameter needs low > 0 (or scale = \"linear\")", src, f"{fld}.bounds")
    start = t.get("start", get_path(doc, paths[0]))
    start = _number(start, src, f"{fld}.start")
    if not lo <= start <= hi:
        raise _err(f"{start!r}: the start must lie within bounds [{lo:g}, {hi:g}]", src, f"{fld}.start")
    name = t.get("name", paths[0])
    return FreeParameter(str(name), tuple(paths), lo, hi, start, scale, str(t.get("unit", "")))


def load_calibration(path) -> Calibration:
    """Read and validate a calibration file (and its base study).

    Raises
    ------
    InputError
        One line naming the file, the field, the value and what is allowed.
    """

    src = Path(path)
    raw = read_toml(src)
    base = src.resolve().parent
    _keys(raw, _SECTIONS, src, "")
    cal = _table(raw.get("calibration", {}), src, "calibration")
    _keys(cal, ("name", "title", "notes", "study"), src, "calibration")
    if "study" not in cal:
        raise _err("missing: the base study file (study = \"path.toml\")", src, "calibration.study")
    study = load_study(_resolve_path(cal["study"], base, src, "calibration.study"))
    name = cal.get("name", src.stem)
    notes = cal.get("notes", [])
    notes = (notes,) if isinstance(notes, str) else tuple(notes)
    model = _table(raw.get("model", {}), src, "model")
    _keys(model, ("links", "correction"), src, "model")
    _index(model.get("links", "closed_form"), list(LINK_MODELS), src, "model.links")
    corr = model.get("correction", "none")
    _index(corr, list(CORRECTIONS), src, "model.correction")
    fit = _table(raw.get("fit", {}), src, "fit")
    _keys(fit, ("starts", "seed", "rtol", "intervals"), src, "fit")
    starts = _number(fit.get("starts", 8), src, "fit.starts", minimum=1, exclusive=False, integer=True)
    seed = _number(fit.get("seed", 0), src, "fit.seed", minimum=0, exclusive=False, integer=True)
    rtol = _number(fit.get("rtol", 1e-3), src, "fit.rtol", minimum=0)
    intervals = fit.get("intervals", True)
    if not isinstance(intervals, bool):
        raise _err(f"{intervals!r}: must be true or false", src, "fit.intervals")
    conf = dict(_table(raw.get("confirm", {}), src, "confirm"))
    _keys(conf, ("fea", "size", "order"), src, "confirm")
    cfea = conf.pop("fea", True)
    if not isinstance(cfea, bool):
        raise _err(f"{cfea!r}: must be true or false", src, "confirm.fea")
    if "size" in conf:
        conf["size"] = _number(conf["size"], src, "confirm.size", minimum=0, unit="mm")
    if "order" in conf and conf["order"] not in (1, 2):
        raise _err(f"{conf['order']!r}: must be 1 or 2", src, "confirm.order")
    doc = expand(study)
    valid = free_paths(doc, study)
    tt = raw.get("targets", [])
    if not isinstance(tt, list) or not tt:
        raise _err("at least one [[targets]] table is needed", src, "targets")
    targets = tuple(_target(i, t, src, study, intervals) for i, t in enumerate(tt))
    ff = raw.get("free", [])
    if not isinstance(ff, list) or not ff:
        raise _err(f"at least one [[free]] table is needed; valid paths: {_choices(valid)}", src, "free")
    free = tuple(_free(i, t, src, doc, valid, study) for i, t in enumerate(ff))
    seen: dict[str, str] = {}
    for f in free:
        for p in f.paths:
            if p in seen:
                raise _err(f"{p!r}: already freed by {seen[p]!r}", src, "free")
            seen[p] = f.name
    return Calibration(str(name), str(cal.get("title", name)), src, study, MappingProxyType(doc), targets, free,
                       notes, corr, starts, seed, rtol, intervals, cfea, MappingProxyType(conf))
