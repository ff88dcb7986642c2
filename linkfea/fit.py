"""Fit stage: small rigid motions fitted to nodal displacements, and the 6×6 compliance.

Column ``k`` of the compliance is the twist of the reference body under unit load ``k``, read by
the operator ``G`` of :func:`linkfea.reference.reference_operator` (loading with ``Gᵀ w`` and
reading with ``G`` gives ``C = G K⁻¹ Gᵀ``, symmetric by construction).  The plain SVD fit
:func:`fit_rigid_motion` measures how rigidly the reference nodes moved (the fit quality).
Units and frames: :mod:`linkfea.conventions`.

>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> r = rng.normal(size=(20, 3))
>>> t = np.array([1e-3, -2e-3, 5e-4, 1e-4, 3e-4, -2e-4])
>>> u = t[:3] + np.cross(t[3:], r)
>>> bool(np.allclose(fit_rigid_motion(r, u).twist[:, 0], t, rtol=1e-12, atol=0))
True
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .errors import FitQualityWarning
from .reference import reference_operator, rigid_design, shift

logger = logging.getLogger(__name__)

#: Asymmetry ‖C − Cᵀ‖/‖C‖ above which a warning is raised (block/distributing are symmetric
#: by construction, so anything beyond solver round-off signals a problem).
ASYMMETRY_WARN = 1e-6
#: Relative RMS fit residual of the reference-body nodes above which a warning is raised, per
#: reference model.  ``rigid`` ties the nodes exactly (round-off only); ``block`` moves almost
#: rigidly (residual ≈ deformation of the block, ~1/stiffness_ratio); ``distributing`` leaves the
#: face free to warp (torsion warping of a bar face gives several %), so only a gross misfit warns.
RESIDUAL_WARN = {"rigid": 1e-8, "block": 1e-2, "distributing": 0.3}


@dataclass(frozen=True, eq=False)
class RigidFit:
    """Least-squares small rigid motions.

    Attributes
    ----------
    twist : (6, k)
        Fitted twists ``[dx, dy, dz, rx, ry, rz]`` (mm, rad) about ``origin``, one column per field.
    residual : (k,)
        Relative (weighted) RMS residual ``‖u − A t‖ / ‖u‖`` of each field (0 for a zero field).
    rms : (k,)
        Absolute weighted RMS residual, mm.
    singular_values : (6,)
        Of the scaled, centred design matrix (its condition shows how well the nodes determine a motion).
    origin : (3,)
        Point the twists are about, mm.
    """

    twist: np.ndarray
    residual: np.ndarray
    rms: np.ndarray
    singular_values: np.ndarray
    origin: np.ndarray

    @property
    def condition(self) -> float:
        """Condition number of the scaled design matrix."""
        return float(self.singular_values[0] / self.singular_values[-1])


def fit_rigid_motion(points, displacements, *, weights=None, origin=(0.0, 0.0, 0.0)) -> RigidFit:
    """SVD least-squares fit of ``u = t + ω × (r − origin)`` to nodal displacements.

    Parameters
    ----------
    points : (n, 3) array_like
        Node positions, mm.
    displacements : (n, 3) or (k, n, 3) array_like
        One or ``k`` displacement fields, mm.
    weights : (n,) array_like, optional
        Non-negative node weights (uniform by default).
    origin : (3,) array_like
        Point the twists are expressed about, mm.

    Returns
    -------
    RigidFit

    Raises
    ------
    ValueError
        Bad shapes, or a node set that cannot determine a rigid motion (fewer than 3 points,
        collinear points).
    """
    P, w, sw, c, scale, U, s, Vt = rigid_design(points, weights)
    u = np.asarray(displacements, dtype=float)
    single = u.ndim == 2
    if single:
        u = u[None]
    if u.ndim != 3 or u.shape[1:] != P.shape:
        raise ValueError(f"displacements must have shape {P.shape} or (k, {len(P)}, 3), got {u.shape}")
    b = (u * sw[None, :, None]).reshape(len(u), -1).T  # (3n, k), weighted
    coef = Vt.T @ ((U.T @ b) / s[:, None])  # (6, k) in centred, scaled unknowns
    fitted = U @ (U.T @ b)
    res = np.linalg.norm(b - fitted, axis=0)
    norm = np.linalg.norm(b, axis=0)
    rel = np.divide(res, norm, out=np.zeros_like(res), where=norm > 0)
    rms = res / np.sqrt(w.sum())
    twist = shift(c, origin, scale) @ coef
    return RigidFit(twist, rel, rms, s, np.asarray(origin, float))


# --- compliance -------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Compliance:
    """The 6×6 compliance of a link about its reference point, link frame.

    Attributes
    ----------
    matrix : (6, 6)
        Symmetrised compliance ``(C + Cᵀ)/2``: mm/N, 1/N, rad/(N·mm) (:data:`linkfea.conventions.UNITS`).
    raw : (6, 6)
        As fitted; column ``k`` is the twist under unit load ``k`` (1 N or 1 N·mm).
    stiffness : (6, 6)
        ``inv(matrix)``: N/mm, N, N·mm/rad.
    quality : mapping
        ``fit_residual`` (max relative RMS residual of the reference-body nodes over the six
        cases), ``residuals`` (six values), ``asymmetry`` ‖C − Cᵀ‖_F/‖C‖_F, ``min_eigenvalue``
        (of ``matrix`` as is, mixed units), ``min_eigenvalue_scaled`` (of ``D C D`` with
        ``D = diag(1,1,1,ℓ,ℓ,ℓ)``, ℓ the link's extent, all in mm/N), ``condition``
        (2-norm condition number of ``D C D``), ``positive_definite``, ``reference``,
        ``fit_nodes`` and, for ``rigid``, ``direct_difference`` (fit vs tie, relative).
    timings : mapping
        ``fit`` seconds.
    """

    matrix: np.ndarray
    raw: np.ndarray
    stiffness: np.ndarray
    quality: Mapping[str, Any]
    timings: Mapping[str, float] = field(default_factory=dict)


def compliance_from_cases(mesh, cases) -> Compliance:
    """Fit the reference-body motion of each unit load case; assemble the compliance.

    Column ``k`` of ``raw`` is the twist read by :func:`reference_operator` under unit
    load ``k``; ``matrix`` is its symmetric part.  Warns :class:`FitQualityWarning`
    (with the figure) when the fit residual exceeds :data:`RESIDUAL_WARN`, when the
    asymmetry exceeds :data:`ASYMMETRY_WARN`, or when C is not positive definite.
    """
    t0 = time.perf_counter()
    ref = cases.options.reference
    u = np.asarray(cases.displacements, float)
    X = np.asarray(mesh.nodes, float)
    ids, G = reference_operator(mesh, ref)
    raw = G @ u[:, ids, :].reshape(6, -1).T
    fit = fit_rigid_motion(X[ids], u[:, ids, :])  # residual of a plain point fit, for quality
    C = 0.5 * (raw + raw.T)
    ell = float(np.ptp(X, axis=0).max())
    D = np.diag([1.0, 1, 1, ell, ell, ell])
    ev = np.linalg.eigvalsh(C)
    evs = np.linalg.eigvalsh(D @ C @ D)
    quality = {
        "reference": ref,
        "fit_nodes": int(len(ids)),
        "fit_residual": float(fit.residual.max()),
        "residuals": [float(r) for r in fit.residual],
        "asymmetry": float(np.linalg.norm(raw - raw.T) / np.linalg.norm(raw)),
        "min_eigenvalue": float(ev[0]),
        "min_eigenvalue_scaled": float(evs[0]),
        "condition": float(evs[-1] / evs[0]) if evs[0] > 0 else float("inf"),
        "positive_definite": bool(evs[0] > 0),
        "solver_residual": float(getattr(cases, "residual", float("nan"))),
    }
    if cases.compliance_direct is not None:
        Cd = np.asarray(cases.compliance_direct)
        quality["direct_difference"] = float(np.linalg.norm(raw - Cd) / np.linalg.norm(Cd))
    _warn(quality, ref)
    K = np.linalg.inv(C)
    return Compliance(C, raw, K, quality, {"fit": time.perf_counter() - t0})


def _warn(q, ref) -> None:
    lim = RESIDUAL_WARN.get(ref, 1e-2)
    if q["fit_residual"] > lim:
        warnings.warn(f"rigid-motion fit residual {q['fit_residual']:.3g} of the {ref} reference "
                      f"nodes exceeds {lim:g}", FitQualityWarning, stacklevel=3)
    if q["asymmetry"] > ASYMMETRY_WARN:
        warnings.warn(f"compliance asymmetry {q['asymmetry']:.3g} exceeds {ASYMMETRY_WARN:g}",
                      FitQualityWarning, stacklevel=3)
    if not q["positive_definite"]:
        warnings.warn(f"compliance is not positive definite (smallest scaled eigenvalue "
                      f"{q['min_eigenvalue_scaled']:.3g} mm/N)", FitQualityWarning, stacklevel=3)
