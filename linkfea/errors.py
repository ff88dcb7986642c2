"""Exceptions and warnings of linkfea.

Library code raises these; only :mod:`linkfea.cli` turns them into a one-line
message and a non-zero exit code.  A message names the file, the field, the bad
value and what is allowed, e.g.::

    geometry/bar.toml: link.width = -2.0: must be a number > 0 (mm)
"""

from __future__ import annotations

import math
import re

#: A "word" of an error message longer than this (a hostile value quoted in it: a 5000-character string,
#: a 400-digit number) is cut, so that the message stays one readable line.
_WORD_MAX = 200
_LONG_WORD = re.compile(r"\S{%d,}" % (_WORD_MAX + 1))


def _cut_long_words(text: str) -> str:
    return _LONG_WORD.sub(lambda m: m.group(0)[:60] + f"...({len(m.group(0))} chars)", text)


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
        self.detail = message = _cut_long_words(" ".join(str(message).split()))
        head = f"{source}: " if source else ""
        head += f"{_cut_long_words(field)}: " if field else ""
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


#: Magnitude beyond which no input number of linkfea is meaningful (mm, N, MPa, counts): a
#: number outside +-1e15 (or an integer too long for a float) is refused before any arithmetic.
NUMBER_LIMIT = 1e15
#: Longest repr of a bad value quoted in an error message (a 400-digit integer stays one short line).
_REPR_MAX = 40


def value_repr(v) -> str:
    """``repr(v)`` cut to :data:`_REPR_MAX` characters (``...`` and the length when cut)."""
    try:
        r = repr(v) if not isinstance(v, int) or abs(v) < 10 ** 30 else f"<integer of {len(str(abs(v)))} digits>"
    except ValueError:  # int -> str beyond sys.get_int_max_str_digits
        r = "<integer of more than 4300 digits>"
    r = " ".join(r.split())
    return r if len(r) <= _REPR_MAX else r[:_REPR_MAX - 3] + f"... ({len(r)} chars)"


def check_number(v, *, source: str | None = None, field: str | None = None, minimum: float | None = 0.0,
                 unit: str = "", integer: bool = False, maximum: float | None = None,
                 exclusive: bool = True):
    """``v`` as a float (``int`` if ``integer``) when it is a finite number within the bounds,
    else a one-line :class:`InputError` naming the field, the value and what is allowed.

    The one number check of linkfea: every numeric field of a link, study or sweep file and
    every numeric command-line option goes through it (``docs/study-files.md``, "Bounds").

    Parameters
    ----------
    v
        The value as parsed (TOML int or float).  Booleans are refused (``true`` is not 1);
        so are strings, integers beyond a float and anything non-finite.
    minimum
        Lower bound, strict unless ``exclusive`` is false; ``None``: none (but +-:data:`NUMBER_LIMIT`).
    maximum
        Upper bound (inclusive), or ``None``: :data:`NUMBER_LIMIT`.
    unit
        Appended to the message, e.g. ``" (mm)"``.
    integer
        A whole number is required; returned as ``int``.
    """
    lo = -NUMBER_LIMIT if minimum is None else minimum
    hi = NUMBER_LIMIT if maximum is None else maximum
    incl = not exclusive or minimum is None
    kind = "a whole number" if integer else "a number"
    allowed = f"must be {kind} {'>=' if incl else '>'} {lo:g} and <= {hi:g}{unit}"
    bad = isinstance(v, bool) or not isinstance(v, (int, float))
    if not bad:
        if isinstance(v, int):
            bad = not -NUMBER_LIMIT <= v <= NUMBER_LIMIT  # exact: no float conversion of a huge int
        else:
            bad = not math.isfinite(v)
            if bad:
                allowed = "must be a finite number" + allowed[len("must be " + kind):]
    if not bad and integer and not float(v).is_integer():
        bad = True
    if not bad:
        f = float(v)
        bad = (f < lo if incl else f <= lo) or f > hi
    if bad:
        raise InputError(f"{value_repr(v)}: {allowed}", source=source, field=field)
    return int(v) if integer else float(v)


def check_array(v, shape: tuple[int, ...], *, source: str | None = None, field: str | None = None,
                what: str = "", unit: str = "", minimum: float | None = None, maximum: float | None = None):
    """A nested list (TOML array) of numbers of ``shape`` as a float array, each entry through
    :func:`check_number` (no booleans, strings, huge integers, NaN or inf), else one line.

    ``what`` describes the expected value, e.g. ``"[x, y, z]"``; ``minimum``/``maximum`` bound every
    entry (default +-:data:`NUMBER_LIMIT`).
    """
    import numpy as np  # lazy: errors.py is imported everywhere, numpy is not needed for the messages

    desc = what or "x".join(map(str, shape)) + " array of numbers"

    def walk(x, dims, depth):
        if not dims:
            if isinstance(x, (list, tuple)):
                raise InputError(f"{value_repr(v)}: must be {desc}{unit}: nested too deeply", source=source,
                                 field=field)
            try:
                return check_number(x, minimum=minimum, maximum=maximum, unit=unit)
            except InputError as e:
                raise InputError(f"{value_repr(v)}: must be {desc}{unit}: entry {e.detail}", source=source,
                                 field=field) from None
        if not isinstance(x, (list, tuple)) or len(x) != dims[0]:
            got = f"{len(x)} entries" if isinstance(x, (list, tuple)) else "not a list"
            raise InputError(f"{value_repr(v)}: must be {desc}{unit} ({got} at depth {depth})", source=source,
                             field=field)
        return [walk(y, dims[1:], depth + 1) for y in x]

    if isinstance(v, np.ndarray):
        v = v.tolist()
    return np.array(walk(v, tuple(shape), 0), dtype=float).reshape(shape)


def nonfinite(obj, where: str = "") -> str | None:
    """The dotted name of the first non-finite float in ``obj`` (nested dicts/lists/arrays), else ``None``.

    The check every result passes before it is cached or served (FEA payloads, beam-model entries):
    a NaN or inf figure means the computation went outside the bounds it is valid in.
    """
    import numpy as np  # lazy: as in check_array

    stack = [(where, obj)]
    while stack:
        w, x = stack.pop()
        if isinstance(x, dict):
            stack.extend((f"{w}.{k}" if w else str(k), v) for k, v in x.items())
        elif isinstance(x, (list, tuple)):
            stack.extend((f"{w}[{i}]", v) for i, v in enumerate(x))
        elif isinstance(x, np.ndarray):
            if x.dtype.kind in "fc" and not np.all(np.isfinite(x)):
                return w
            if x.dtype == object:
                stack.extend((f"{w}[{i}]", v) for i, v in enumerate(x.ravel().tolist()))
        elif isinstance(x, float) and not math.isfinite(x):
            return w
    return None
