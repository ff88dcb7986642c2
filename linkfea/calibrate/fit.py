"""Weighted least squares on logs, several starts, bounds; identifiability at the optimum.

Residuals
    ``r_i = (ln m_i(p) − ln y_i) / s_i`` with ``s_i = σ_i / |y_i|`` (the relative standard
    uncertainty of target ``i``; a deflection target of either sign uses ``ln|·|`` and must keep
    its sign).  Parameters are fitted as ``u = ln p`` (``scale = "log"``) or ``u = p``
    (``"linear"``) within their bounds, by :func:`scipy.optimize.least_squares` (``trf``) from
    the file's start and ``starts − 1`` Latin-hypercube points of the bounds box (seeded).

Identifiability (at the best optimum)
    ``J = ∂r/∂u`` by central differences; ``J = U S Vᵀ``.  A right singular vector ``v_k``
    (a combination ``Σ_i v_ik u_i``, i.e. the product ``Π p_i^{v_ik}``) is *determined* when
    ``s_k ≥ rtol · s_max``, with standard uncertainty ``1/s_k``.  The covariance of ``u`` is
    ``(JᵀJ)⁺`` over the determined directions (``(JᵀWJ)⁻¹`` with the weights already in
    ``r``).  A parameter is *identifiable* when less than :data:`NULL_SHARE` of its unit vector
    lies in the undetermined directions AND its 95 % interval is narrower than its bounds;
    otherwise it is reported as not identifiable, without a number.  The intervals are from the
    stated uncertainties; ``chi2 / dof`` is reported beside them (``> 1``: the model or the
    uncertainties do not explain the targets, and ``scaled`` intervals multiply by its root).
"""

from __future__ import annotations

import logging
import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..cluster import map_ordered, pinned
from ..errors import KinematicsError
from .model import Model

logger = logging.getLogger(__name__)

#: Share of a parameter's unit vector allowed in the undetermined directions.
NULL_SHARE = 0.01
#: Two-sided 95 % normal quantile.
Z95 = 1.959963984540054


@dataclass(frozen=True, eq=False)
class StartResult:
    """One start: where it began, where it ended, its cost ``½Σr²``, evaluations, status, cost history."""

    start: np.ndarray
    x: np.ndarray
    cost: float
    nfev: int
    status: int
    history: np.ndarray


@dataclass(frozen=True, eq=False)
class Identifiability:
    """The Jacobian analysis at the optimum (see the module docstring)."""

    singular_values: np.ndarray
    vectors: np.ndarray  # (n, n): column k = right singular vector k
    determined: np.ndarray  # (n,) bool per singular vector
    sigma_u: np.ndarray  # (n,) standard uncertainty of u_i over the determined directions (nan if not)
    identifiable: np.ndarray  # (n,) bool per parameter
    null_share: np.ndarray  # (n,) share of each parameter in the undetermined directions
    covariance: np.ndarray
    rtol: float


@dataclass(frozen=True, eq=False)
class FitResult:
    """The fit: best parameters, residuals, identifiability, intervals, all starts."""

    names: tuple[str, ...]
    x: np.ndarray  # best parameters in their own units
    u: np.ndarray
    residuals: np.ndarray
    predicted: np.ndarray
    chi2: float
    dof: int
    ident: Identifiability
    low95: np.ndarray  # nan where not identifiable
    high95: np.ndarray
    at_bound: np.ndarray
    starts: tuple[StartResult, ...]

    @property
    def chi2_red(self) -> float:
        return self.chi2 / self.dof if self.dof > 0 else math.nan


class _Problem:
    def __init__(self, model: Model):
        cal = model.cal
        self.model = model
        self.log = np.array([f.scale == "log" for f in cal.free])
        self.lo = np.array([f.low for f in cal.free])
        self.hi = np.array([f.high for f in cal.free])
        self.y = np.array([t.value for t in cal.targets])
        sig = np.array([t.sigma for t in cal.targets])
        rel = sig / np.abs(self.y)
        self.s = np.where(np.isfinite(rel) & (rel > 0), rel, 1.0)  # no uncertainty: unit weights
        self.history: list[float] = []

    def to_x(self, u):
        return np.where(self.log, np.exp(u), u)

    def to_u(self, x):
        return np.where(self.log, np.log(np.where(self.log, x, 1.0)), x)

    def residuals(self, u):

        try:
            m = self.model.predict(self.to_x(u)).values
        except KinematicsError:  # a posture outside the workspace of this parameter set: far from any target
            r = np.full(len(self.y), 1e3)
            self.history.append(0.5 * float(r @ r))
            return r
        with np.errstate(invalid="ignore", divide="ignore"):
            r = (np.log(np.abs(m)) - np.log(np.abs(self.y))) / self.s
        r = np.where((np.sign(m) == np.sign(self.y)) & np.isfinite(r), r, 1e6)
        self.history.append(0.5 * float(r @ r))
        return r


def jacobian(prob: _Problem, u, step: float = 1e-4) -> np.ndarray:
    """Central-difference ``∂r/∂u`` (steps ``step`` in ``u``, kept inside the bounds)."""
    lo, hi = prob.to_u(prob.lo), prob.to_u(prob.hi)
    cols = []
    for i in range(len(u)):
        a, b = u.copy(), u.copy()
        h = step * max(1.0, abs(u[i])) if not prob.log[i] else step
        a[i] = max(u[i] - h, lo[i])
        b[i] = min(u[i] + h, hi[i])
        cols.append((prob.residuals(b) - prob.residuals(a)) / (b[i] - a[i]))
    return np.column_stack(cols)


def identifiability(J: np.ndarray, rtol: float, lo_u, hi_u) -> Identifiability:
    """Singular values, determined combinations, covariance and identifiable parameters of ``J``."""
    n = J.shape[1]
    _, s, Vt = np.linalg.svd(J, full_matrices=True) if J.shape[0] >= n else np.linalg.svd(J)
    s = np.concatenate([s, np.zeros(n - len(s))])
    V = Vt.T
    det = s >= rtol * (s.max() if s.size and s.max() > 0 else 1.0)
    det &= s > 0
    Vd = V[:, det]
    cov = (Vd / s[det] ** 2) @ Vd.T
    null = np.sum(V[:, ~det] ** 2, axis=1)
    sig = np.sqrt(np.diag(cov))
    width_ok = 2 * Z95 * sig < (np.asarray(hi_u) - np.asarray(lo_u))
    ident = (null < NULL_SHARE) & width_ok
    sig = np.where(null < NULL_SHARE, sig, np.nan)
    return Identifiability(s, V, det, sig, ident, null, cov, rtol)


def _starts(prob: _Problem, x0, n: int, seed: int) -> list[np.ndarray]:
    from scipy.stats import qmc  # lazy: scipy.stats only for sobol/lhs sampling

    out = [prob.to_u(np.clip(x0, prob.lo, prob.hi))]
    if n > 1:
        lo, hi = prob.to_u(prob.lo), prob.to_u(prob.hi)
        pts = qmc.LatinHypercube(len(lo), seed=seed).random(n - 1)
        out += [lo + p * (hi - lo) for p in pts]
    return out


def start_task(model: Model, u0) -> StartResult:
    """One start of the fit: :func:`scipy.optimize.least_squares` from ``u0`` (fitted coordinates).

    The task :func:`fit` runs for each start, in this process or on a Dask worker (the model is
    sent by cloudpickle); native thread pools are pinned to one thread
    (:func:`linkfea.cluster.pinned`) in both cases, so a start gives the same numbers wherever
    it runs.
    """
    prob = _Problem(model)
    lo_u, hi_u = prob.to_u(prob.lo), prob.to_u(prob.hi)
    u0 = np.asarray(u0, float)
    with pinned(), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = least_squares(prob.residuals, u0, bounds=(lo_u, hi_u), method="trf", x_scale=1.0,
                          diff_step=1e-5, xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=200 * len(u0))
    return StartResult(prob.to_x(u0), prob.to_x(r.x), float(r.cost), int(r.nfev), int(r.status),
                       np.array(prob.history))


def fit(model: Model, *, starts: int | None = None, seed: int | None = None, rtol: float | None = None,
        progress=None, client=None) -> FitResult:
    """Fit the calibration's free parameters to its targets (see the module docstring).

    Parameters
    ----------
    model
        The forward model (:class:`linkfea.calibrate.model.Model`).
    starts, seed, rtol
        Override the file's ``[fit]`` values.
    progress
        ``progress(stage, fraction)``.
    client
        A :class:`distributed.Client` (:func:`linkfea.cluster.cluster_client`): the starts run
        on its workers as tasks of :func:`start_task`; ``None``: one after the other in this process.
        The result is the same either way.
    """
    cal = model.cal
    starts = cal.starts if starts is None else starts
    seed = cal.seed if seed is None else seed
    rtol = cal.rtol if rtol is None else rtol
    prob = _Problem(model)
    lo_u, hi_u = prob.to_u(prob.lo), prob.to_u(prob.hi)
    eps = 1e-12 * np.maximum(1.0, np.abs(hi_u - lo_u))
    model.predict(model.start())  # the start must be a valid machine: KinematicsError names the posture
    u0s = [np.clip(u0, lo_u + eps, hi_u - eps) for u0 in _starts(prob, model.start(), starts, seed)]
    results = map_ordered(client, start_task, [(model, u0) for u0 in u0s], name="fit-start",
                          progress=progress)
    for k, s in enumerate(results):
        logger.info("start %d: cost %.6g after %d evaluations", k, s.cost, s.nfev)
    best = min(results, key=lambda s: s.cost)
    u = prob.to_u(best.x)
    r = prob.residuals(u)
    J = jacobian(prob, u)
    idf = identifiability(J, rtol, lo_u, hi_u)
    lo95 = np.where(idf.identifiable, u - Z95 * idf.sigma_u, np.nan)
    hi95 = np.where(idf.identifiable, u + Z95 * idf.sigma_u, np.nan)
    span = hi_u - lo_u
    at_bound = (np.abs(u - lo_u) < 1e-6 * span) | (np.abs(hi_u - u) < 1e-6 * span)
    pred = model.predict(best.x).values
    dof = len(r) - int(idf.determined.sum())
    names = tuple(f.name for f in cal.free)
    return FitResult(names, best.x, u, r, pred, float(r @ r), dof, idf, prob.to_x(lo95), prob.to_x(hi95),
                     at_bound, tuple(results))


def combination_text(names, v, *, log) -> str:
    """A right singular vector as a product ``p1^a · p2^b`` (log parameters) or a sum (linear)."""
    k = np.argmax(np.abs(v))
    v = v / v[k]
    parts = []
    for n, c, lg in zip(names, v, log):
        if abs(c) < 0.05:
            continue
        parts.append(f"{n}^{c:.2g}" if lg else f"{c:.2g}·{n}")
    return (" · " if all(log) else " + ").join(parts)
