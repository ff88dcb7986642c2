"""Exceptions and warnings of linkfea.

Library code raises these; only :mod:`linkfea.cli` turns them into a one-line
message and a non-zero exit code.  A message names the file, the field, the bad
value and what is allowed, e.g.::

    geometry/bar.toml: link.width = -2.0: must be a number > 0 (mm)
"""

from __future__ import annotations

import math


class LinkfeaError(Exception):
    """Base class of every error linkfea raises on purpose."""


class InputError(LinkfeaError, ValueError):
    """A user's input (file, field, value) is invalid.

    Parameters
    ----------
    message
        What is wrong and what is allowed.
    source
        The file (or other origin) the value came from, if known.
    field
        Dotted name of the offending field, e.g. ``"link.width"``.
    """

    def __init__(self, message: str, *, source: str | None = None, field: str | None = None):
        self.source = source
        self.field = field
        self.detail = message
        head = f"{source}: " if source else ""
        head += f"{field}: " if field else ""
        super().__init__(head + message)


class GeometryError(LinkfeaError):
    """gmsh could not build or mesh the geometry, or a named group is missing."""


class SolverError(LinkfeaError):
    """The finite element system could not be solved."""


class KinematicsError(LinkfeaError):
    """A posture is outside the workspace (inverse kinematics has no solution)."""


class CacheError(LinkfeaError):
    """A cache entry is corrupt or cannot be written."""


class LinkfeaWarning(UserWarning):
    """Base class of suspicious-but-usable results."""


class FitQualityWarning(LinkfeaWarning):
    """The rigid-motion fit residual or the asymmetry of C is larger than expected."""


class SingularityWarning(LinkfeaWarning):
    """A posture is singular or near-singular: the stiffness is rank-deficient or ill-conditioned."""


def check_number(v, *, source: str | None = None, field: str | None = None, minimum: float = 0.0,
                 unit: str = "", integer: bool = False):
    """``v`` as a float (``int`` if ``integer``) when it is a finite number > ``minimum``, else a
    one-line :class:`InputError` naming the field, the value and what is allowed."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"{v!r}: must be a number > {minimum:g}{unit}", source=source, field=field)
    if not math.isfinite(v):
        raise InputError(f"{v!r}: must be a finite number > {minimum:g}{unit}", source=source, field=field)
    if integer and int(v) != v:
        raise InputError(f"{v!r}: must be a whole number", source=source, field=field)
    if v <= minimum:
        raise InputError(f"{v!r}: must be > {minimum:g}{unit}", source=source, field=field)
    return int(v) if integer else float(v)
