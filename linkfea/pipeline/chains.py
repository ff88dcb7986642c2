"""User-described chain manipulators (``type = "chains"`` in a study file), without Python.

A ``[manipulators.NAME]`` table with ``type = "chains"`` lists its serial chains as
``[[manipulators.NAME.chains]]`` tables in the format of
:func:`linkfea.assemble.describe.chain_from_dict` (fixed / prismatic / revolute / universal /
spring / parallelogram elements, joint values at the described posture), with two additions:

* a ``spring`` element may say ``link = "<link name>"`` instead of ``compliance`` /
  ``stiffness``: the compliance of that study link (in its link frame, which is the spring's
  local frame at that point of the chain) is substituted, once per link model of the study;
* a ``parallelogram`` element may say ``bar = "<link name>"`` instead of ``bar_compliance``.

Every chain must end at the same point, the platform reference point (world frame, mm); the
machine has one posture, the described one, named ``posture_name`` (default
:data:`DEFAULT_POSTURE_NAME`).  Errors are one line naming the file and the field, e.g.
``manipulators.my.chains[1].elements[2].type``.

>>> desc = check_chains("m", [{"name": "a", "elements": [
...     {"type": "prismatic", "axis": "x", "role": "actuated", "stiffness": 1e3},
...     {"type": "spring", "link": "bar"}]}], "study.toml", ["bar"])
>>> desc.roles["a.spring1"], desc.point.tolist()
('bar', [0.0, 0.0, 0.0])
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass
from types import MappingProxyType, SimpleNamespace
from typing import Any, Mapping, Sequence

import numpy as np

from ..assemble.describe import ELEMENT_TYPES, chain_from_dict
from ..assemble.jacobian import chain_pose
from ..errors import InputError, KinematicsError
from ._checks import _choices, _err

logger = logging.getLogger(__name__)

#: Name of the one posture of a chains manipulator unless ``posture_name`` is given.
DEFAULT_POSTURE_NAME = "as described"
#: Keys of a ``[manipulators.NAME]`` table of type ``"chains"``.
CHAINS_KEYS = ("type", "chains", "posture_name", "link_models")
#: Distance (mm) within which the chains' end points count as the same platform point.
POINT_ATOL = 1e-6

# a placeholder compliance for validating a description before the link models are known
_PLACEHOLDER = np.eye(6)
# element type -> (key naming a study link, the matrix key it replaces)
_LINK_KEYS = {"spring": ("link", "compliance"), "parallelogram": ("bar", "bar_compliance")}


@dataclass(frozen=True, eq=False)
class ChainsDescription:
    """A validated chains manipulator.

    Attributes
    ----------
    chains
        The chain tables (``chain_from_dict`` format, with ``link`` / ``bar`` references kept).
    roles
        ``"<chain>.<element>"`` -> study link name, for every element that refers to a link.
    point
        (3,) the common end point of the chains: the platform reference point, mm, world frame.
    """

    chains: tuple
    roles: Mapping[str, str]
    point: np.ndarray


def _element_name(e: Mapping, k: int) -> str:
    return str(e.get("name", f"{e.get('type')}{k}"))


def _chain_error(err: InputError, src, prefix: str) -> InputError:
    fld = f"{prefix}.{err.field}" if err.field else prefix
    return _err(err.detail, src, fld)


def substitute(chains: Sequence[Mapping], compliances: Mapping[str, Any]) -> list[dict]:
    """Copies of the chain tables with each ``link`` / ``bar`` reference replaced by its matrix.

    ``compliances`` maps a link name to its (6, 6) compliance (link frame).
    """
    out = []
    for ch in chains:
        ch = copy.deepcopy(dict(ch))
        els = []
        for e in ch.get("elements", []):
            e = dict(e)
            ref = _LINK_KEYS.get(e.get("type"))
            if ref is not None and ref[0] in e:
                e[ref[1]] = np.asarray(compliances[e.pop(ref[0])], float)
            els.append(e)
        ch["elements"] = els
        out.append(ch)
    return out


def build_chains(chains: Sequence[Mapping], compliances: Mapping[str, Any], *, source=None,
                 field: str = "manipulators") -> tuple:
    """:class:`linkfea.assemble.chain.Chain` objects of the tables with the link matrices substituted."""
    out = []
    for i, ch in enumerate(substitute(chains, compliances)):
        try:
            out.append(chain_from_dict(ch, source=None))
        except InputError as err:
            raise _chain_error(err, source, f"{field}.chains[{i}]") from None
    return tuple(out)


def _check_elements(els, src, fld, links) -> dict[str, str]:
    roles = {}
    if not isinstance(els, list) or not els:
        raise _err(f"{els!r}: must be a non-empty list of element tables ([[...elements]])", src, fld)
    for k, e in enumerate(els):
        efld = f"{fld}[{k}]"
        if not isinstance(e, Mapping):
            raise _err(f"{e!r}: must be a table", src, efld)
        typ = e.get("type")
        if typ not in ELEMENT_TYPES:
            continue  # chain_from_dict names the bad type and the valid ones
        for t, (ref, matrix) in _LINK_KEYS.items():
            if ref in e and typ != t:
                raise _err(f"{ref!r} names a link only in a {t} element, not in a {typ!r} element", src,
                           f"{efld}.{ref}")
        if typ in _LINK_KEYS and _LINK_KEYS[typ][0] in e:
            ref, matrix = _LINK_KEYS[typ]
            ln = e[ref]
            if ln not in links:
                raise _err(f"{ln!r}: unknown link; valid links: {_choices(links)}", src, f"{efld}.{ref}")
            clash = [m for m in (matrix, "stiffness" if typ == "spring" else None) if m and m in e]
            if clash:
                raise _err(f"give either {ref} = \"<link>\" or {clash[0]}, not both", src, f"{efld}.{ref}")
            roles[_element_name(e, k)] = ln
    return roles


def check_chains(name: str, chains: Any, src, links: Sequence[str]) -> ChainsDescription:
    """Validate the ``chains`` list of ``[manipulators.NAME]``; one-line :class:`InputError` otherwise.

    Every element is checked by building the chain with a placeholder matrix for each link
    reference; the chains' end points must coincide (within :data:`POINT_ATOL` mm).
    """
    fld = f"manipulators.{name}.chains"
    if not isinstance(chains, list) or not chains:
        raise _err(f"{chains!r}: must be a non-empty list of chain tables ([[{fld}]])", src, fld)
    roles: dict[str, str] = {}
    names: list[str] = []
    tables = []
    for i, ch in enumerate(chains):
        cfld = f"{fld}[{i}]"
        if not isinstance(ch, Mapping):
            raise _err(f"{ch!r}: must be a table", src, cfld)
        for k in ch:
            if k not in ("name", "elements"):
                raise _err(f"unknown key {k!r}; valid keys: name, elements", src, f"{cfld}.{k}")
        cname = ch.get("name", f"chain{i}")
        if not isinstance(cname, str) or not cname:
            raise _err(f"{cname!r}: must be a non-empty string", src, f"{cfld}.name")
        if cname in names:
            raise _err(f"{cname!r}: two chains have this name (names must be unique)", src, f"{cfld}.name")
        names.append(cname)
        for en, ln in _check_elements(ch.get("elements"), src, f"{cfld}.elements", links).items():
            roles[f"{cname}.{en}"] = ln
        tables.append(MappingProxyType({"name": cname, "elements": [dict(e) for e in ch["elements"]]}))
    built = build_chains(tables, {ln: _PLACEHOLDER for ln in links}, source=src, field=f"manipulators.{name}")
    ends = [chain_pose(c)[0, :3, 3] for c in built]
    for i, p in enumerate(ends[1:], start=1):
        if np.linalg.norm(p - ends[0]) > POINT_ATOL:
            where = "; ".join(f"{n} at {np.round(q, 6).tolist()}" for n, q in zip(names, ends))
            raise _err(f"the chains do not end at the same platform point ({where}); every chain must end at "
                       f"the platform reference point (world frame, mm)", src, fld)
    return ChainsDescription(tuple(tables), MappingProxyType(roles), np.asarray(ends[0], float))


@dataclass(frozen=True, eq=False)
class DescribedMachine:
    """A manipulator given by its chains at one posture (the interface :func:`linkfea.assemble.workspace.evaluate`
    uses: ``inverse_kinematics`` and ``chains_from_ik``).

    Attributes
    ----------
    name
        The manipulator's name in the study.
    chain_objects
        Its :class:`~linkfea.assemble.chain.Chain` objects (one posture).
    point
        (3,) the platform reference point, mm, world frame.
    """

    name: str
    chain_objects: tuple
    point: np.ndarray
    kind = "chains"

    def inverse_kinematics(self, points):
        """The described posture only: a :class:`KinematicsError` for any other point."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        far = np.linalg.norm(pts - self.point, axis=-1) > POINT_ATOL
        if np.any(far):
            raise KinematicsError(f"{self.name}: a chains manipulator has only its described posture "
                                  f"{self.point.tolist()} mm; {pts[far][0].tolist()} is another point")
        P = len(pts)
        return SimpleNamespace(points=pts, actuated=np.zeros((P, 0)), passive=np.zeros((P, 0, 0)))

    def chains_from_ik(self, ik) -> tuple:
        if len(ik.points) != 1:
            raise KinematicsError(f"{self.name}: a chains manipulator is evaluated at its one described posture")
        return self.chain_objects

    def chains(self, points) -> tuple:
        return self.chains_from_ik(self.inverse_kinematics(points))
