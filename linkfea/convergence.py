"""Discretisation-error estimates of an FEA compliance, and meshing to a tolerance.

A link is characterised on a *nested ladder*: one base mesh at ``H = 4 h`` (``h`` the file's
``[mesh] size``, :func:`base_size`; :data:`BASE_CURVATURE` elements per circle) refined
uniformly ``k = 0, 1, 2, ...`` times by gmsh (every tetrahedron split into 8, the new boundary
nodes placed on the CAD surfaces), so level ``k`` has the size ``H / 2^k`` exactly and the third
level (``k = 2``) the file's size.  Nested levels have no re-meshing scatter, and the ladder costs
about ``1 + 1/7 + 1/49`` of its finest level.  Every level is an ordinary
:func:`linkfea.characterise` call (:func:`level_spec`), hence cached on its own.  From the last
three levels, per entry ``c`` of the 6×6 compliance (and per principal compliance),
:func:`estimate_term` gives the Richardson-extrapolated value, the observed order and the
estimated relative error of the finest level and of the extrapolated value.

The rules (justified by the measurements quoted in ``docs/error-estimates.md``):

* sizes: the nested levels' exact ``H / 2^k``; for unrelated meshes (:func:`estimate` without
  ``sizes``) effective sizes from the DOF counts, ``h_k ∝ N_k^(-1/3)``;
* differences ``d1 = c1 − c0``, ``d2 = c2 − c1``.  *Monotone* when ``d1 · d2 > 0``: the
  observed order ``p`` solves ``d1/d2 = (h0^p − h1^p)/(h1^p − h2^p)`` (``ln(d1/d2)/ln(1/r)``
  for a constant ratio), the extrapolated value is ``c∞ = c2 + d2 h2^p/(h1^p − h2^p)``;
* *asymptotic* when monotone and :data:`P_MIN` ≤ ``p`` ≤ ``p_theory + 1`` (``p_theory = 2k``:
  compliance is an energy, P2 → 4); the finest level's estimated error is then
  ``Fs |c∞(q) − c2| / |c∞|`` with Roache's three-grid safety factor ``Fs`` = :data:`SAFETY`
  (1.25) and ``q = min(p, P_ESTIMATE_MAX = 2)`` (edge singularities set the asymptotic rate of
  these parts, see :data:`P_ESTIMATE_MAX`), and the extrapolated value's
  ``max((Fs − 1) |c∞ − c2|, |c∞(q) − c∞|) / |c∞|``;
* otherwise (*oscillating*: ``d1 · d2 ≤ 0``; *order low*; *order high*) the levels are not in
  the asymptotic range, the extrapolation is not used (``c∞ := c2``) and the estimate is the
  conservative ``FALLBACK_SAFETY · max(|d1|, |d2|) / |c2|`` (:data:`FALLBACK_SAFETY` = 3,
  Roache's factor when the order is not confirmed; it covers an error decaying as slowly as
  ``h^0.42`` at the ratio 1/2 (``h^1`` at 0.75), for which the error of the finest level is ``3 |d2|``);
* no estimate below :data:`NESTED_NOISE_FLOOR` (1e-4; :data:`NOISE_FLOOR`, 3e-4, for unrelated
  meshes: the scatter of re-meshing);
* *structural zero*: ``|c| < ZERO_TOL · sqrt(C_ii C_jj)`` (1e-3) on the finest level (zero by
  symmetry, up to mesh asymmetry; its relative error is meaningless and is not reported).

The *headline* estimate is the figure of :func:`linkfea.compare.compare_link` between the
finest level and the finest level plus the signed estimated error matrix: the largest
estimated relative error of the compliance over all load directions.

:func:`converge` drives the ladder: the three levels ``k = 0, 1, 2``, then ``k = 3, ...`` while a
tolerance is asked and not met, within the DOF limit.  The finest level is NOT the plain mesh at
the file's size (a refined mesh of the same nominal size: more elements where gmsh's sizing of
small features pinned the base mesh); its compliance is the one returned.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
import warnings
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .characterise import characterise as characterise_link
from .compare import compare_link
from .errors import InputError
from .jsonio import jsonable
from .spec import MAX_REFINE as SPEC_MAX_REFINE
from .spec import LinkSpec, check_tolerance, load_link, with_overrides

logger = logging.getLogger(__name__)

#: Ratio of successive mesh sizes of the nested ladder: each level splits every tetrahedron of the
#: previous one into 8 (edges halved).
RATIO = 0.5
#: Roache's safety factor of the grid convergence index for three grids with a confirmed order.
SAFETY = 1.25
#: Safety factor on the largest of the last two differences when the order is not confirmed.
FALLBACK_SAFETY = 3.0
#: Lowest observed order accepted as asymptotic (below it the extrapolation is unreliable).
P_MIN = 0.5
#: Smallest relative error estimate reported: the scatter of gmsh's non-nested re-meshing.  On the
#: box bar (45–52 k DOF, sizes 3.30–3.46 mm) the compliances of nearly equal meshes scatter by
#: 2–4e-5 (std) on the axial and bending terms, and there the three-level differences (4e-5) are
#: noise: their Richardson estimates (0.3–4e-4) fall short of the true errors (2.5–6e-4).
NOISE_FLOOR = 3e-4
#: Highest order used for the error ESTIMATE (the extrapolated value uses the observed order): the
#: asymptotic rate of these parts is set by edge singularities (clamped edges, re-entrant corners).
#: Measured: least-squares fits over seven levels (7 k–445 k DOF) give p = 1.4–2.3 on the box bar
#: and 1.9–3.2 on the L-bracket, while three-level orders scatter between 0 and 6 (re-meshing
#: noise); an order of 4 seen on three coarse levels made the estimate miss the L-bracket's error
#: by 1.8x, the capped one does not.
P_ESTIMATE_MAX = 2.0
#: Off-diagonal entries below ``ZERO_TOL · sqrt(C_ii C_jj)`` on the finest level are structural zeros.
#: Measured: the couplings that vanish by symmetry come out of gmsh's asymmetric meshes at up to
#: 2.7e-5 of that bound on the box bar and 1.4e-4 on the L-bracket (levels 1.07–4.5 mm; 6.4e-4 at
#: 6 mm); the smallest genuine coupling there is 4.7e-3, the bar's bending couplings 0.87.
ZERO_TOL = 1e-3
#: Lowest ladder index relative to the file's size: the base mesh is ``size / RATIO^-FIRST_LEVEL``
#: (4x coarser) and the estimate's levels are its 0, 1 and 2 refinements.
FIRST_LEVEL = -2
#: Elements per full circle on curved edges of the base mesh (gmsh ``MeshSizeFromCurvature``; a plain
#: mesh has 12): the first refinement has 12, the second 24.  Measured on the Orthoglide foot, whose
#: Ø6.6 bolt holes pin the size: the base mesh has 26 k DOF at 12 (any size ≥ 16 mm), 11 k at 6, so
#: that its second refinement (516 k) fits a 600 k DOF limit.
BASE_CURVATURE = 6
#: Smallest relative error estimate of a nested ladder: no re-meshing scatter, but the iterative
#: solvers' residual (1e-6) and the fit; 1e-4 keeps the estimate well above both.
NESTED_NOISE_FLOOR = 1e-4
#: Most refinements of the base mesh (linkfea.spec.MAX_REFINE).
MAX_REFINE = SPEC_MAX_REFINE

#: Flags of a term.
ASYMPTOTIC = "asymptotic"
OSCILLATING = "oscillating"
ORDER_LOW = "order low"
ORDER_HIGH = "order high"
STRUCTURAL_ZERO = "structural zero"
FLAGS = (ASYMPTOTIC, OSCILLATING, ORDER_LOW, ORDER_HIGH, STRUCTURAL_ZERO)


def theoretical_order(order: int) -> float:
    """Convergence order of an energy-type quantity (compliance) for Pk elements on a smooth
    solution: ``2k`` (P2 → 4, P1 → 2)."""
    return 2.0 * int(order)


@dataclass(frozen=True)
class TermEstimate:
    """The estimate of one quantity from three levels.

    Attributes
    ----------
    value
        The finest level's value (units of the quantity).
    extrapolated
        Richardson-extrapolated value; equal to ``value`` unless ``flag == "asymptotic"``.
    order
        Observed order of convergence (NaN when not monotone or a structural zero).
    error
        Estimated relative error of ``value`` (0 for a structural zero).
    error_extrapolated
        Estimated relative error of ``extrapolated``.
    flag
        One of :data:`FLAGS`.
    """

    value: float
    extrapolated: float
    order: float
    error: float
    error_extrapolated: float
    flag: str

    #: Direction of the last difference (+1 or -1): the sign of the error where not extrapolated.
    direction: float = 1.0

    @property
    def signed_error(self) -> float:
        """Estimated error of ``value`` towards the converged value, absolute units."""
        sign = np.sign(self.extrapolated - self.value) or self.direction
        return float(sign * self.error * abs(self.extrapolated))

    def to_dict(self) -> dict[str, Any]:
        return {"value": self.value, "extrapolated": self.extrapolated,
                "order": None if not math.isfinite(self.order) else self.order,
                "error": self.error, "error_extrapolated": self.error_extrapolated, "flag": self.flag}


def _solve_order(h: Sequence[float], ratio: float) -> float:
    """The order p with ``(h0^p − h1^p)/(h1^p − h2^p) = ratio`` (ratio > 0), NaN if outside [0.01, 30]."""
    import scipy.optimize  # lazy: only the least-squares order fit needs it

    h0, h1, h2 = (float(x) for x in h)
    lr = math.log(ratio)

    def f(p):
        return math.log((h0 ** p - h1 ** p) / (h1 ** p - h2 ** p)) - lr

    lo, hi = 0.01, 30.0
    flo, fhi = f(lo), f(hi)
    if flo > 0:
        return 0.0  # the ratio is below the p → 0 limit ln(h0/h1)/ln(h1/h2): order ≤ 0
    if fhi < 0:
        return math.inf
    return float(scipy.optimize.brentq(f, lo, hi, xtol=1e-10))


def estimate_term(values: Sequence[float], h: Sequence[float], *, p_theory: float = 4.0,
                  scale: float | None = None, zero_tol: float = ZERO_TOL, safety: float = SAFETY,
                  fallback_safety: float = FALLBACK_SAFETY, p_min: float = P_MIN,
                  floor: float = NOISE_FLOOR, p_estimate_max: float = P_ESTIMATE_MAX) -> TermEstimate:
    """Richardson estimate of one quantity from three levels (coarse to fine), see the module rules.

    Parameters
    ----------
    values : three floats
        The quantity on the levels, coarsest first.
    h : three floats
        Effective mesh sizes (any common unit), decreasing.
    p_theory
        Theoretical order (``2k`` for a compliance with Pk elements); ``p_theory + 1`` is the
        highest order accepted as asymptotic.
    floor
        Smallest relative error reported (:data:`NOISE_FLOOR`; ``0`` in the example below).
    p_estimate_max
        Highest order used for the error estimate (:data:`P_ESTIMATE_MAX`; 4 in the example).
    scale
        Magnitude that makes the quantity "zero by symmetry" when the finest ``|value| <
        zero_tol · scale`` (e.g. ``sqrt(C_ii C_jj)`` for an off-diagonal entry); ``None``: never.

    Examples
    --------
    An exact h^4 sequence is extrapolated exactly, the estimate is Fs times the true error:

    >>> h = [1.0, 0.75, 0.5625]
    >>> t = estimate_term([2.0 + x ** 4 for x in h], h, floor=0.0, p_estimate_max=4.0)
    >>> round(t.order, 6), round(t.extrapolated, 12), t.flag
    (4.0, 2.0, 'asymptotic')
    >>> round(t.error / (0.5625 ** 4 / 2.0), 6)
    1.25
    """
    c0, c1, c2 = (float(v) for v in values)
    h = [float(x) for x in h]
    if not all(math.isfinite(v) for v in (c0, c1, c2)):
        raise InputError(f"non-finite level values {[c0, c1, c2]}")
    if not (h[0] > h[1] > h[2] > 0):
        raise InputError(f"level sizes must decrease: {h}")
    if scale is not None and abs(c2) < zero_tol * scale:
        return TermEstimate(c2, c2, math.nan, 0.0, 0.0, STRUCTURAL_ZERO)
    d1, d2 = c1 - c0, c2 - c1
    direction = 1.0 if d2 >= 0 else -1.0
    if d1 == 0.0 and d2 == 0.0:
        return TermEstimate(c2, c2, math.nan, floor, floor, ASYMPTOTIC, direction)
    fallback = max(floor, fallback_safety * max(abs(d1), abs(d2)) / abs(c2)) if c2 != 0 else math.inf
    if d1 * d2 <= 0:
        return TermEstimate(c2, c2, math.nan, fallback, fallback, OSCILLATING, direction)
    p = _solve_order(h, d1 / d2)
    if not p >= p_min:
        return TermEstimate(c2, c2, p, fallback, fallback, ORDER_LOW, direction)
    if p > p_theory + 1.0:
        return TermEstimate(c2, c2, p, fallback, fallback, ORDER_HIGH, direction)
    def richardson(q):
        return c2 + d2 * h[2] ** q / (h[1] ** q - h[2] ** q)

    c_inf = richardson(p)
    c_cap = richardson(min(p, p_estimate_max))
    err = safety * abs(c_cap - c2) / abs(c_inf)
    err_x = max((safety - 1.0) * abs(c_inf - c2), abs(c_cap - c_inf)) / abs(c_inf)
    return TermEstimate(c2, float(c_inf), float(p), max(floor, err), max(floor, err_x), ASYMPTOTIC, direction)


def fit_order(values: Sequence[float], h: Sequence[float], *, p_range: tuple[float, float] = (0.2, 8.0)
              ) -> tuple[float, float]:
    """Least-squares fit ``c(h) = c∞ + a h^p`` over four or more levels: ``(p, c∞)``.

    Less sensitive to re-meshing noise than the three-level order (every level counts); ``p`` is
    searched on a 0.02 grid of ``p_range``.

    >>> h = [1.0, 0.8, 0.6, 0.45]
    >>> p, c = fit_order([3.0 - 0.1 * x ** 1.5 for x in h], h)
    >>> round(p, 2), round(c, 9)
    (1.5, 3.0)
    """
    v = np.asarray(values, float)
    h = np.asarray(h, float)
    if v.size < 4 or v.size != h.size:
        raise InputError(f"need four levels or more with their sizes, got {v.size} and {h.size}")
    best = (math.inf, math.nan, math.nan)
    for p in np.arange(p_range[0], p_range[1] + 1e-9, 0.02):
        A = np.c_[np.ones_like(h), h ** p]
        coef = np.linalg.lstsq(A, v, rcond=None)[0]
        r = float(np.sum((A @ coef - v) ** 2))
        if r < best[0]:
            best = (r, float(p), float(coef[0]))
    return best[1], best[2]


# -- one ladder ----------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Level:
    """One rung of the ladder: index ``k`` (= refinements of the base mesh), nominal size (mm: the
    base size halved ``k`` times), DOFs, seconds (wall, this call), cache hit, key, the compliance
    (6×6, mm/N, 1/N, rad/(N·mm)), refinements, base size (mm), and the CPU seconds of this process
    for the level (all its threads; the machine may be shared, wall seconds then overstate the cost)."""

    k: int
    size: float
    dofs: int
    seconds: float
    cached: bool
    key: str
    compliance: np.ndarray
    refine: int = 0
    base_size: float = math.nan
    cpu_seconds: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        return {"k": self.k, "size": self.size, "dofs": self.dofs, "seconds": self.seconds,
                "cpu_seconds": self.cpu_seconds, "cached": self.cached, "key": self.key,
                "refine": self.refine, "base_size": self.base_size}


@dataclass(frozen=True, eq=False)
class ErrorEstimate:
    """Per-term error estimate of a compliance from its last three ladder levels.

    Attributes
    ----------
    terms : 6×6 tuple of :class:`TermEstimate`
        One per entry ``C_ij`` (row twist, column wrench).
    principal : dict
        ``"translational"``/``"rotational"`` -> three :class:`TermEstimate` of the ascending
        principal compliances.
    headline, headline_extrapolated : float
        Estimated largest relative error over all load directions, of the finest and of the
        extrapolated matrix.
    p_theory : float
        Theoretical order used for the asymptotic check.
    """

    terms: tuple
    principal: Mapping[str, tuple]
    headline: float
    headline_extrapolated: float
    p_theory: float
    safety: float = SAFETY
    fallback_safety: float = FALLBACK_SAFETY
    floor: float = NOISE_FLOOR
    sizes: str = "DOFs^(-1/3)"

    def _grid(self, attr: str) -> np.ndarray:
        return np.array([[getattr(t, attr) for t in row] for row in self.terms], dtype=float)

    @property
    def compliance(self) -> np.ndarray:
        """The finest level's compliance."""
        return self._grid("value")

    @property
    def extrapolated(self) -> np.ndarray:
        """Richardson-extrapolated compliance (the finest level's value where not asymptotic), symmetric."""
        X = self._grid("extrapolated")
        return 0.5 * (X + X.T)

    @property
    def error(self) -> np.ndarray:
        """Estimated relative error of the finest level per entry (0 on structural zeros)."""
        return self._grid("error")

    @property
    def error_extrapolated(self) -> np.ndarray:
        return self._grid("error_extrapolated")

    @property
    def order(self) -> np.ndarray:
        return self._grid("order")

    @property
    def flags(self) -> list[list[str]]:
        return [[t.flag for t in row] for row in self.terms]

    @property
    def worst_diagonal(self) -> float:
        """Largest estimated relative error of the six diagonal entries (finest level)."""
        return float(np.max(np.diag(self.error)))

    @property
    def worst_diagonal_extrapolated(self) -> float:
        return float(np.max(np.diag(self.error_extrapolated)))

    @property
    def asymptotic(self) -> bool:
        """Every diagonal entry in the asymptotic range."""
        return all(self.terms[i][i].flag == ASYMPTOTIC for i in range(6))

    def error_of(self, extrapolated: bool = False) -> float:
        """The figure the tolerance is checked against: max(worst diagonal, headline) of the
        returned value (finest, or extrapolated)."""
        if extrapolated:
            return max(self.worst_diagonal_extrapolated, self.headline_extrapolated)
        return max(self.worst_diagonal, self.headline)

    def to_dict(self) -> dict[str, Any]:

        return jsonable({
            "extrapolated": self.extrapolated,
            "error": self.error,
            "error_extrapolated": self.error_extrapolated,
            "order": [[None if not math.isfinite(v) else v for v in row] for row in self.order.tolist()],
            "flags": self.flags,
            "principal": {k: [t.to_dict() for t in v] for k, v in self.principal.items()},
            "headline": self.headline,
            "headline_extrapolated": self.headline_extrapolated,
            "worst_diagonal": self.worst_diagonal,
            "asymptotic": self.asymptotic,
            "rules": {"noise_floor": self.floor, "p_estimate_max": P_ESTIMATE_MAX, "safety": self.safety, "fallback_safety": self.fallback_safety, "p_min": P_MIN,
                      "p_theory": self.p_theory, "p_max": self.p_theory + 1.0, "zero_tol": ZERO_TOL,
                      "effective_size": self.sizes},
        })


def effective_sizes(dofs: Sequence[int]) -> list[float]:
    """Effective mesh sizes ``N^(-1/3)`` (relative units) of levels with ``N`` DOFs."""
    return [float(n) ** (-1.0 / 3.0) for n in dofs]


def _headline(C: np.ndarray, signed_err: np.ndarray) -> float:
    """Largest relative deviation over load directions between ``C`` and ``C + E``."""
    E = 0.5 * (signed_err + signed_err.T)
    try:
        return float(compare_link(C, C + E).headline)
    except InputError:
        return math.inf


def estimate(compliances: Sequence[np.ndarray], dofs: Sequence[int], *, order: int = 2,
             sizes: Sequence[float] | None = None, **rules) -> ErrorEstimate:
    """:class:`ErrorEstimate` from the last three of ``compliances`` (coarse to fine) with their DOFs.

    ``sizes``: the levels' mesh sizes (nested levels: exactly halved); ``None``: effective sizes from
    the DOFs (:func:`effective_sizes`, for unrelated meshes).  ``rules`` are passed to
    :func:`estimate_term` (``safety``, ``fallback_safety``, ``p_min``, ``zero_tol``, ``floor``).
    """
    if len(compliances) < 3 or len(dofs) != len(compliances):
        raise InputError(f"need three levels or more with their DOFs, got {len(compliances)} and {len(dofs)}")
    Cs = [0.5 * (np.asarray(C, float) + np.asarray(C, float).T) for C in compliances[-3:]]
    h = effective_sizes(dofs[-3:]) if sizes is None else [float(x) for x in sizes[-3:]]
    if not (h[0] > h[1] > h[2]):
        raise InputError(f"levels must have increasing DOFs, got {list(dofs[-3:])}")
    p_theory = theoretical_order(order)
    d = np.sqrt(np.abs(np.outer(np.diag(Cs[-1]), np.diag(Cs[-1]))))
    terms = tuple(tuple(estimate_term([C[i, j] for C in Cs], h, p_theory=p_theory,
                                      scale=None if i == j else d[i, j], **rules)
                        for j in range(6)) for i in range(6))
    principal = {}
    for name, sl in (("translational", slice(0, 3)), ("rotational", slice(3, 6))):
        eig = [np.linalg.eigvalsh(C[sl, sl]) for C in Cs]
        principal[name] = tuple(estimate_term([e[n] for e in eig], h, p_theory=p_theory, **rules)
                                for n in range(3))
    signed = np.array([[t.signed_error for t in row] for row in terms])
    C2 = Cs[-1]
    X = np.array([[t.extrapolated for t in row] for row in terms])
    X = 0.5 * (X + X.T)
    err_x = np.array([[t.error_extrapolated for t in row] for row in terms])
    signed_x = np.sign(signed) * err_x * np.abs(X)
    return ErrorEstimate(terms=terms, principal=principal, headline=_headline(C2, signed),
                         headline_extrapolated=_headline(X, signed_x), p_theory=p_theory,
                         safety=rules.get("safety", SAFETY),
                         fallback_safety=rules.get("fallback_safety", FALLBACK_SAFETY),
                         floor=rules.get("floor", NOISE_FLOOR),
                         sizes="DOFs^(-1/3)" if sizes is None else "nested (halved)")


# -- the tolerance driver ----------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Convergence:
    """A ladder run: its levels, the estimate from the last three, the returned compliance.

    Attributes
    ----------
    levels : tuple of :class:`Level`
        Coarse to fine.
    estimate : :class:`ErrorEstimate`
    extrapolate : bool
        ``True``: :attr:`compliance` is the extrapolated matrix, else the finest level's.
    tolerance : float or None
        The relative tolerance asked for.
    reached : bool
        The tolerance was met (always ``True`` without a tolerance).
    stopped : str
        Why the ladder stopped: ``"estimate"`` (no tolerance), ``"tolerance"`` or ``"dof limit"``.
    result
        The finest level's :class:`linkfea.characterise.LinkResult`.
    base_size : float
        Size (mm) of the base mesh that every level refines (:func:`base_size`).
    """

    levels: tuple
    estimate: ErrorEstimate
    extrapolate: bool
    tolerance: float | None
    reached: bool
    stopped: str
    result: Any
    ratio: float = RATIO
    base_size: float = math.nan
    probes: tuple = ()

    @property
    def compliance(self) -> np.ndarray:
        return self.estimate.extrapolated if self.extrapolate else self.levels[-1].compliance

    @property
    def error(self) -> float:
        """The estimated relative error of the returned value (max of the diagonal and headline figures)."""
        return self.estimate.error_of(self.extrapolate)

    @property
    def ladder_order(self) -> list[float] | None:
        """:func:`fit_order` of the six diagonal entries over every level (four or more), else ``None``."""
        same = [lv for lv in self.levels if lv.base_size == self.levels[-1].base_size]
        if len(same) < 4:
            return None
        h = [lv.size for lv in same]
        return [fit_order([lv.compliance[i, i] for lv in same], h)[0] for i in range(6)]

    @property
    def computed(self) -> int:
        """Levels (and refill probes) computed in this call."""
        return sum(not lv.cached for lv in self.levels + self.probes)

    @property
    def cache_hits(self) -> int:
        return sum(lv.cached for lv in self.levels + self.probes)

    @property
    def seconds(self) -> float:
        """Wall seconds of the levels and probes (cache hits count their read time)."""
        return float(sum(lv.seconds for lv in self.levels + self.probes))

    @property
    def cpu_seconds(self) -> float:
        return float(sum(lv.cpu_seconds for lv in self.levels + self.probes))

    def to_dict(self) -> dict[str, Any]:

        return jsonable({
            "ratio": self.ratio,
            "nested": True,
            "base_size": self.base_size,
            "curvature": BASE_CURVATURE,
            "levels": [lv.to_dict() for lv in self.levels],
            "probes": [lv.to_dict() for lv in self.probes],
            "returned": "extrapolated" if self.extrapolate else "finest",
            "compliance": self.compliance,
            "tolerance": self.tolerance,
            "reached": self.reached,
            "stopped": self.stopped,
            "error": self.error,
            "ladder_order": self.ladder_order,
            "estimate": self.estimate.to_dict(),
        })


def base_size(size: float) -> float:
    """Size (mm) of the base mesh of the nested ladder whose third level (two refinements) has the
    nominal size ``size``: ``size / RATIO²`` rounded to 6 significant digits (the same level has the
    same cache key in every call).

    >>> base_size(3.0)
    12.0
    """
    return float(f"{size / RATIO ** (-FIRST_LEVEL):.6g}")


def ladder_size(size: float, k: int, ratio: float = RATIO) -> float:
    """Nominal size of ladder level ``k`` (``k = 0``: the file's size): ``size · ratio^k``, 6 significant digits."""
    return float(f"{size * ratio ** k:.6g}")


def level_spec(spec: LinkSpec, base: float, refine: int) -> LinkSpec:
    """The spec of one nested level: the base mesh at ``base`` mm (:data:`BASE_CURVATURE` elements per
    circle) refined ``refine`` times."""
    return with_overrides(spec, size=base, refine=refine, curvature=BASE_CURVATURE)


def converge(spec, *, tolerance: float | None = None, extrapolate: bool = False,
             max_dofs: int | None = None, characterise: Callable | None = None,
             progress: Callable | None = None, **kwargs) -> Convergence:
    """Characterise ``spec`` on the nested ladder and estimate the discretisation error; refine to a tolerance.

    Parameters
    ----------
    spec
        A :class:`linkfea.spec.LinkSpec` or a link definition file.  Its ``[mesh] size`` is the
        nominal size of the third level: the base mesh is made at ``base_size(size)`` (4× coarser)
        and refined once and twice; its ``[mesh] tolerance`` (if any) is used when ``tolerance``
        is ``None``.
    tolerance
        Relative tolerance on the estimated error of every diagonal entry and of the headline
        measure of the returned value; ``None``: the three levels only.  Not met: a further
        refinement (8× the elements) while it stays within the DOF limit.
    extrapolate
        Return (and check against the tolerance) the extrapolated compliance instead of the finest level's.
    max_dofs
        DOF limit (default: the spec's); the ladder stops before a level predicted (from the last
        DOF growth) or meshed beyond it, with a warning giving the error reached.
    characterise
        The level function (default :func:`linkfea.characterise`), called as
        ``characterise(level_spec, max_dofs=..., progress=..., **kwargs)``.
    progress
        ``progress(stage, fraction)``; the stage names the level.
    kwargs
        Passed to ``characterise`` (``cache``, ``solver``, ``force`` ...).

    Raises
    ------
    InputError
        The third level is already beyond the DOF limit (the message gives its DOFs).
    """
    if characterise is None:
        characterise = characterise_link
    if not isinstance(spec, LinkSpec):
        spec = load_link(spec)
    if tolerance is None:
        tolerance = getattr(spec.mesh, "tolerance", None)
    if tolerance is not None:
        tolerance = check_tolerance(tolerance, field="tolerance")
    limit = int(max_dofs if max_dofs is not None else spec.mesh.max_dofs)
    note = progress or (lambda stage, fraction=None: None)
    base = base_size(spec.mesh.size)
    results: dict[tuple, Any] = {}

    def run(j: int, allow_limit: bool, base: float = base) -> Level | None:
        size = float(f"{base * RATIO ** j:.6g}")
        t, cpu = time.perf_counter(), time.process_time()
        try:
            res = characterise(level_spec(spec, base, j), max_dofs=limit,
                               progress=lambda s, f=None: note(f"level {j} ({size:g} mm): {s}", f), **kwargs)
        except InputError as exc:
            if allow_limit and getattr(exc, "field", None) == "mesh.size" and "above the limit" in str(exc):
                return None
            raise
        results[base, j] = res
        dofs = int(res.mesh.get("dofs") or 0)
        logger.info("level %d: %g mm base refined %d times, %d DOFs, %s", j, base, j, dofs,
                    "cached" if res.cached else "computed")
        return Level(k=j, size=size, dofs=dofs, seconds=time.perf_counter() - t, cached=bool(res.cached),
                     key=res.key, compliance=np.asarray(res.compliance, float), refine=j, base_size=base,
                     cpu_seconds=time.process_time() - cpu)

    levels = [run(j, False) for j in range(-FIRST_LEVEL + 1)]
    if not levels[0].dofs < levels[1].dofs < levels[2].dofs:
        raise InputError(f"the refined meshes do not grow ({', '.join(str(lv.dofs) for lv in levels)} DOFs)",
                         source=spec.source, field="mesh.size")
    order = int(spec.mesh.order)

    def estimate_of(lv):
        return estimate([x.compliance for x in lv], [x.dofs for x in lv], order=order,
                        sizes=[x.size for x in lv], floor=NESTED_NOISE_FLOOR)

    est = estimate_of(levels)
    stopped = "estimate" if tolerance is None else "tolerance"
    reached = True
    tried: list[Level] = []   # base levels meshed while looking for a refill ladder (not in the estimate)
    if tolerance is not None:
        while est.error_of(extrapolate) > tolerance:
            growth = levels[-1].dofs / max(levels[-2].dofs, 1)
            predicted = levels[-1].dofs * max(growth, 1.0)
            j = levels[-1].refine + 1
            new = None if predicted > limit or j > MAX_REFINE else run(j, True)
            if new is None:
                refill = _refill(levels, est, tolerance, extrapolate, limit, run, tried)
                if refill is None:
                    reached, stopped = False, "dof limit"
                    break
                levels = levels + refill
            else:
                levels.append(new)
            est = estimate_of(levels[-3:])
        if reached and est.error_of(extrapolate) > tolerance:
            reached = False
    last = results[levels[-1].base_size, levels[-1].refine]
    conv = Convergence(levels=tuple(levels), estimate=est, extrapolate=extrapolate, tolerance=tolerance,
                       reached=reached, stopped=stopped, result=last, base_size=levels[-1].base_size,
                       probes=tuple(tried))
    if tolerance is not None and not reached:
        warnings.warn(f"{spec.name}: tolerance {100 * tolerance:.3g} % not reached within the DOF limit "
                      f"({limit:,}): estimated error {100 * conv.error:.3g} % at {levels[-1].dofs:,} DOFs "
                      f"(size {levels[-1].size:g} mm); result marked not converged", stacklevel=2)
    return conv


#: A refill ladder's third level aims at this fraction of the DOF limit.
REFILL_FILL = 0.93
#: Base meshes tried (mesh + solve of the coarse level) to find a refill ladder's base size.
REFILL_TRIES = 5
#: Size step of the base-size search where the base mesh's DOFs did not change (pinned by features).
REFILL_STEP = 0.8


def _refill(levels: list[Level], est: ErrorEstimate, tolerance: float, extrapolate: bool, limit: int,
            run: Callable, tried: list) -> list[Level] | None:
    """A second nested ladder that fills the DOF limit, when the next refinement does not fit and
    the observed convergence predicts that a finest level of ``REFILL_FILL · limit`` DOFs meets the
    tolerance; ``None`` otherwise.

    The prediction is the estimated error scaled by ``(N / N_last)^(-q/3)`` with ``q`` the smallest
    capped order of the diagonal terms (every diagonal term must be asymptotic).  The base size is
    found from the measured DOF(size) relation of base meshes (``N0 ∝ H^-a``, ``a`` fitted from the
    last two bases meshed, 3 to start; where the DOFs did not change — small features pin the mesh — the
    size steps down by :data:`REFILL_STEP`): at most
    :data:`REFILL_TRIES` base meshes, each solved and cached like any level (the ones not used are
    reported as ``probes``); a base is used when its predicted third level (its DOFs × the first
    ladder's growth) fits the limit and is predicted to meet the tolerance.  The refill ladder's own three levels give
    the estimate; it costs about 1.2× its finest level, on top of the first ladder.
    """
    if not est.asymptotic:
        return None
    last = levels[-1]
    first = next(lv for lv in levels if lv.base_size == last.base_size and lv.refine == 0)
    q = min(min(est.terms[i][i].order, P_ESTIMATE_MAX) for i in range(6))
    target = REFILL_FILL * limit
    if not q > 0 or target < 1.03 * last.dofs:
        return None
    if est.error_of(extrapolate) * (target / last.dofs) ** (-q / 3.0) > tolerance:
        return None
    growth = last.dofs / first.dofs   # the DOF growth of `last.refine` refinements
    want = target / growth            # DOFs of the new base mesh
    pts = [(first.base_size, first.dofs)]
    for _ in range(REFILL_TRIES):
        if len(pts) >= 2 and pts[-1][1] == pts[-2][1]:
            size = float(f"{min(h for h, _ in pts) * REFILL_STEP:.4g}")   # flat: features pin the mesh
        else:
            a = 3.0
            if len(pts) >= 2:
                (h1, n1), (h2, n2) = pts[-2:]
                a = max(0.5, min(6.0, math.log(n2 / n1) / math.log(h1 / h2)))
            h_ref, n_ref = min(pts, key=lambda x: abs(math.log(x[1] / want)))
            size = float(f"{h_ref * (n_ref / want) ** (1.0 / a):.4g}")
        if any(size == h for h, _ in pts):
            return None
        base_level = run(0, True, size)
        if base_level is None:
            return None
        tried.append(base_level)
        pts.append((size, base_level.dofs))
        finest = base_level.dofs * growth   # predicted DOFs of its third level
        if finest <= limit and est.error_of(extrapolate) * (finest / last.dofs) ** (-q / 3.0) <= tolerance:
            new = [base_level] + [run(j, True, size) for j in range(1, last.refine + 1)]
            if any(lv is None for lv in new):
                return None
            tried.pop()
            return new if len(new) >= 3 else None
    return None


def fea_error_record(conv: Convergence) -> dict[str, Any]:
    """The compact record a study keeps of a link's estimate (``links.LINK.fea.provenance.fea_error``
    of ``results.json``): relative errors, signed absolute errors, flags, levels, tolerance."""

    est = conv.estimate
    signed = np.array([[t.signed_error for t in row] for row in est.terms])
    return jsonable({
        "headline": est.headline, "worst_diagonal": est.worst_diagonal, "error": est.error,
        "signed_error": 0.5 * (signed + signed.T), "extrapolated": est.extrapolated, "flags": est.flags,
        "asymptotic": est.asymptotic, "tolerance": conv.tolerance, "reached": conv.reached,
        "levels": [lv.to_dict() for lv in conv.levels], "returned": "finest",
    })


def with_estimate(result, conv: Convergence):
    """``result`` (a LinkResult) with its compliance replaced by the returned value of ``conv``."""
    if not conv.extrapolate:
        return result
    C = conv.compliance
    return dataclasses.replace(result, compliance=C, stiffness=np.linalg.inv(C))
