"""Parameters → predicted targets, through linkfea's own link models and VJM.

For a parameter vector the expanded study document (:func:`linkfea.calibrate.calfile.expand`)
gets the free values at their paths; every link the targets' manipulators use gets its
closed-form compliance (:mod:`.closedform`), optionally corrected by a fixed congruence to a
reference compliance (:func:`.closedform.correction`); the manipulators are built by
:func:`linkfea.assemble.manipulators.build` and evaluated at the targets' postures by
:func:`linkfea.assemble.workspace.evaluate_fast`; each target's statistic is read from the
6×6 compliance ``C_m`` (:func:`statistic`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..assemble.manipulators import build
from ..assemble.workspace import evaluate_fast
from ..conventions import TWIST, rotation_matrix, transform_compliance
from ..dotted import assign
from ..dotted import get as get_path
from ..errors import SingularityWarning
from .calfile import FOOT_ANGLE, FOOT_TILT_Y, FOOT_TILT_Z, MOUNTING, Calibration, Target
from .closedform import link_compliance

_BLK = {"translational": slice(0, 3), "rotational": slice(3, 6)}


def statistic(C: np.ndarray, t: Target, *, statistic_override: str | None = None) -> float:
    """The quantity of target ``t`` read from a manipulator compliance ``C`` (6×6).

    ``block``: of the 3×3 block, ``diagonal`` = the mean of its diagonal entries (at the
    Orthoglide's diagonal postures the three are equal, ``C_xx = C_yy = C_zz``), ``max`` / ``min`` =
    its largest / smallest eigenvalue, ``mean`` = trace / 3 (the same number as ``diagonal``,
    kept as a name for the mean principal compliance); ``entry``: ``C[row, column]``;
    ``deflection``: ``(C w)[component]``.
    """
    if t.kind == "entry":
        return float(C[t.row, t.column])
    if t.kind == "deflection":
        return float((C @ np.asarray(t.wrench))[t.component])
    B = C[_BLK[t.block], _BLK[t.block]]
    s = statistic_override or t.statistic
    if s in ("diagonal", "mean"):
        return float(np.trace(B) / 3.0)
    ev = np.linalg.eigvalsh(0.5 * (B + B.T))
    return float(ev[-1] if s == "max" else ev[0])


@dataclass(frozen=True, eq=False)
class Prediction:
    """Predicted target values and the manipulator compliances they came from."""

    values: np.ndarray
    compliances: Mapping[str, Mapping[str, np.ndarray]]  # manipulator -> posture -> (6, 6)
    links: Mapping[str, np.ndarray]


class Model:
    """The fit's forward model of a :class:`Calibration`.

    Parameters
    ----------
    cal
        The calibration.
    corrections
        ``link name -> S`` (6×6): the link's compliance is ``S C(p) Sᵀ`` (start-point correction).
    link_override
        ``link name -> (6, 6)``: a fixed compliance used instead of the closed form (the FEA
        confirmation substitutes the FEA compliances here).
    """

    def __init__(self, cal: Calibration, *, corrections: Mapping[str, np.ndarray] | None = None,
                 link_override: Mapping[str, np.ndarray] | None = None):
        self.cal = cal
        self.corrections = dict(corrections or {})
        self.link_override = dict(link_override or {})
        self.manipulators = tuple(dict.fromkeys(t.manipulator for t in cal.targets))
        self.postures = {m: tuple(p for p in cal.study.manipulators[m].postures
                                  if any(t.manipulator == m and t.posture == p for t in cal.targets))
                         for m in self.manipulators}
        self.links = tuple(dict.fromkeys(ln for m in self.manipulators
                                         for ln in cal.study.manipulators[m].links.values()))
        self.nfev = 0

    # -- parameters -----------------------------------------------------------------------------
    def document(self, values) -> dict[str, Any]:
        """The expanded study document with the free values set (a copy)."""
        return assign(self.cal.document, [(p, float(v)) for f, v in zip(self.cal.free, np.asarray(values, float))
                                          for p in f.paths])

    def start(self) -> np.ndarray:
        return np.array([f.start for f in self.cal.free])

    # -- links ----------------------------------------------------------------------------------
    def link_compliances(self, doc) -> dict[str, np.ndarray]:
        out = {}
        for ln in self.links:
            if ln in self.link_override:
                out[ln] = self.link_override[ln]
                continue
            e = self.cal.study.links[ln]
            if e.geometry is None:
                out[ln] = e.explicit
                continue
            t = doc["links"][ln]
            C = link_compliance(t["family"], t["link"], float(t["material"]["E"]), float(t["material"]["nu"]))
            S = self.corrections.get(ln)
            out[ln] = C if S is None else S @ C @ S.T
        return out

    # -- manipulators ---------------------------------------------------------------------------
    def _machine(self, name, doc, links):


        entry = self.cal.study.manipulators[name]
        t = doc["manipulators"][name]
        geom = dict(t.get("geometry") or {})
        angle, tz, ty = (float(geom.pop(k, 0.0)) for k in (FOOT_ANGLE, FOOT_TILT_Z, FOOT_TILT_Y))
        if angle or tz or ty:
            geom["foot_frame"] = foot_frame(geom["foot_frame"], angle=angle, tilt_z=tz, tilt_y=ty)
        foot, leg = mounted(links[entry.links["foot"]], links[entry.links["leg"]], t.get(MOUNTING) or {},
                            foot_length=_length(doc, entry.links["foot"]))
        return build(entry.type, foot_compliance=foot,
                     leg_compliance=leg, actuator_stiffness=t.get("actuator_stiffness"),
                     parallelogram=t.get("parallelogram"), geometry=geom,
                     source=str(self.cal.study.source), field=f"manipulators.{name}")

    def compliances(self, values) -> tuple[dict, dict]:
        """``(C[manipulator][posture], link compliances)`` at the parameter values."""

        doc = self.document(values)
        links = self.link_compliances(doc)
        out: dict[str, dict[str, np.ndarray]] = {}
        for m in self.manipulators:
            machine = self._machine(m, doc, links)
            pts = np.array([self.cal.study.postures[p] for p in self.postures[m]])
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", SingularityWarning)
                res = evaluate_fast(machine, pts, engine="numpy")
            out[m] = {p: np.asarray(res.C[j]) for j, p in enumerate(self.postures[m])}
        self.nfev += 1
        return out, links

    def predict(self, values, *, statistic_override: Mapping[str, str] | None = None) -> Prediction:
        """Predicted target values (``statistic_override``: block statistic by target label)."""
        C, links = self.compliances(values)
        so = statistic_override or {}
        v = np.array([statistic(C[t.manipulator][t.posture], t, statistic_override=so.get(t.label))
                      for t in self.cal.targets])
        return Prediction(v, C, links)


def foot_frame(frame, *, angle: float = 0.0, tilt_z: float = 0.0, tilt_y: float = 0.0) -> np.ndarray:
    """``R_z(tilt_z) R_y(tilt_y) · frame · R_x(angle)``: a foot frame (columns in chain axes) turned by
    ``angle`` about its own x axis and inclined by ``tilt_y``, then ``tilt_z`` about the chain's local
    y and z axes through the joint centre (rad).

    >>> F = foot_frame(np.eye(3), tilt_z=np.pi / 2)       # the foot's axis turned onto the chain's y
    >>> bool(np.allclose(F[:, 0], [0.0, 1.0, 0.0]))
    True
    """
    R = rotation_matrix([0.0, 0.0, 1.0], tilt_z) @ rotation_matrix([0.0, 1.0, 0.0], tilt_y)
    return R @ np.asarray(frame, float) @ rotation_matrix([1.0, 0.0, 0.0], angle)


def _length(doc, link) -> float | None:
    v = (doc["links"][link].get("link") or {}).get("length")
    return float(v) if v is not None else None


def mounted(C_foot, C_leg, mounting: Mapping[str, Mapping[str, float]], *, foot_length: float | None):
    """The foot and leg compliances with the joint mounting springs in series (:data:`.calfile.MOUNTINGS`).

    ``joint1`` (foot frame, at the joint centre) is added to the foot's compliance as it is;
    ``foot_base`` (foot frame axes, at ``x = -foot_length``) after the adjoint to the foot's
    reference point, ``Ad C Adᵀ`` with ``p = (-foot_length, 0, 0)``; ``joint2`` (leg frame, at its
    reference point) is added to the leg's (one bar's) compliance.  All zero: the inputs unchanged.
    (A turn ``rz`` of the base moves the joint by ``+foot_length·rz`` along y: ``C[dy, Mz] = +L c``, the
    sign of eq. 13.)

    >>> m = {"foot_base": {"rz": 1e-7}}
    >>> f, _ = mounted(np.eye(6) * 1e-6, np.eye(6), m, foot_length=100.0)
    >>> bool(np.isclose(f[1, 1] - 1e-6, 1e-7 * 100.0**2)), bool(np.isclose(f[1, 5], +1e-7 * 100.0))
    (True, True)
    """

    def diag(where):
        return np.diag([float((mounting.get(where) or {}).get(c, 0.0)) for c in TWIST])

    foot, leg = np.asarray(C_foot, float), np.asarray(C_leg, float)
    j1, base, j2 = diag("joint1"), diag("foot_base"), diag("joint2")
    if j1.any():
        foot = foot + j1
    if base.any():
        if foot_length is None:
            raise ValueError("a foot_base mounting needs the foot link's length (a geometry link)")
        foot = foot + transform_compliance(base, np.eye(3), [-foot_length, 0.0, 0.0])
    if j2.any():
        leg = leg + j2
    return foot, leg


def study_value(cal: Calibration, path: str) -> float:
    """The expanded study's value at ``path``."""
    return float(get_path(dict(cal.document), path))
