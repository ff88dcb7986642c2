"""Comparison of link models with the FEA reference, and of manipulators with the paper.

Link level
----------
For a link, the FEA compliance ``C_f`` is the reference and a model (single beam,
multi-beam) gives ``C_m``, both 6×6 in the link frame (:mod:`linkfea.conventions`).
:func:`compare_link` reports

``relative``
    element-wise relative error ``(C_m − C_f) / C_f`` (positive: the model's entry is
    larger in magnitude with the same sign; −2: same magnitude, opposite sign); entries whose reference is
    structurally zero (``|C_f,ij| < zero_tol · sqrt(C_f,ii C_f,jj)``) are ``NaN``
    (a relative error of a zero is meaningless);
``normalised``
    element-wise error scaled by the Cauchy–Schwarz bound of the entry,
    ``(C_m − C_f)_ij / sqrt(C_f,ii C_f,jj)``: dimensionless, always finite, equal to the
    relative error on the diagonal; this is what the heat maps show;
``principal``
    the principal compliances (eigenvalues of the translational 3×3 block, mm/N, and of
    the rotational 3×3 block, rad/(N·mm)) of both matrices and their relative errors;
``headline``
    ONE accuracy figure, defined as the worst relative error of the compliance over all
    load directions,

    .. math:: e = \\max_{w \\ne 0} \\frac{|w^T (C_m - C_f) w|}{w^T C_f w}
              = \\max_i |\\lambda_i - 1|, \\qquad C_m v = \\lambda C_f v,

    i.e. the largest deviation from 1 of the generalised eigenvalues of the pair
    ``(C_m, C_f)``.  Why this one: ``w^T C w`` is twice the complementary energy of the
    load ``w`` (physically meaningful, no arbitrary length scale to mix N and N·mm);
    the figure is unchanged by any change of units, of reference point or of frame
    (``C → Ad C Adᵀ`` is a congruence applied to both matrices); and it BOUNDS the other
    figures: every diagonal entry (``w = e_i``) and, by the Courant–Fischer theorem,
    every principal compliance of the translational and rotational blocks has a
    relative error inside ``[λ_min − 1, λ_max − 1]``.  ``worst_load`` is the wrench
    direction achieving it.

Manipulator level
-----------------
Principal compliances (:func:`linkfea.conventions.principal_compliances`: eigenvalues, ascending, and
directions of the 3×3 blocks) of a manipulator compliance ``C_m``, :func:`rotational_ratio` and :func:`against_reference`
(the paper's Table I, which lists COMPLIANCES despite its stiffness label: the statistic its
``[meta] statistic`` names is compared, the other one shown beside it, see ``data/reference/table1.toml``).

>>> import numpy as np
>>> Cf = np.diag([1e-4, 2e-3, 3e-3, 1e-6, 2e-6, 3e-6])
>>> c = compare_link(1.5 * Cf, Cf)
>>> round(c.headline, 12), bool(np.allclose(c.principal_error["translational"], 0.5))
(0.5, True)
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import scipy.linalg

from .conventions import PrincipalCompliances, principal_compliances
from .errors import InputError

logger = logging.getLogger(__name__)

#: The principal-compliance groups: name -> slice of the 6×6 matrix.
BLOCKS = {"translational": slice(0, 3), "rotational": slice(3, 6)}


def _as_compliance(C, name: str) -> np.ndarray:
    C = np.asarray(C, dtype=float)
    if C.shape != (6, 6):
        raise InputError(f"{name} must be a 6x6 matrix, got shape {C.shape}")
    if not np.all(np.isfinite(C)):
        raise InputError(f"{name} has non-finite entries")
    return 0.5 * (C + C.T)


@dataclass(frozen=True, eq=False)
class LinkComparison:
    """A link model compared with the reference (FEA) compliance; see the module docstring.

    Attributes
    ----------
    link, model, reference_model : str
        Names, e.g. ``"foot"``, ``"beam"``, ``"fea"``.
    relative : (6, 6) float
        ``(C_m − C_f)/C_f``, NaN where ``C_f`` is structurally zero.
    normalised : (6, 6) float
        ``(C_m − C_f)_ij / sqrt(C_f,ii C_f,jj)``.
    principal_model, principal_reference : linkfea.conventions.PrincipalCompliances
    principal_error : dict
        ``"translational"``/``"rotational"`` -> (3,) relative errors of the sorted eigenvalues.
    generalised : (6,) float
        Generalised eigenvalues λ of ``C_m v = λ C_f v``, ascending.
    headline : float
        ``max |λ − 1|``: the worst relative compliance error over all load directions.
    worst_load : (6,) float
        Wrench direction at which the headline error occurs, in scaled components
        ``w_i · sqrt(C_f,ii)`` (the physical wrench is ``w_i / sqrt(C_f,ii)``), unit norm.
    """

    link: str
    model: str
    reference_model: str
    relative: np.ndarray
    normalised: np.ndarray
    principal_model: PrincipalCompliances
    principal_reference: PrincipalCompliances
    principal_error: Mapping[str, np.ndarray]
    generalised: np.ndarray
    headline: float
    worst_load: np.ndarray
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def worst_principal(self) -> float:
        """Largest |relative error| over the six principal compliances."""
        return float(max(np.max(np.abs(v)) for v in self.principal_error.values()))

    @property
    def worst_diagonal(self) -> float:
        """Largest |relative error| over the six diagonal entries."""
        return float(np.max(np.abs(np.diag(self.relative))))


def compare_link(
    model,
    reference,
    *,
    link: str = "",
    model_name: str = "",
    reference_name: str = "fea",
    zero_tol: float = 1e-6,
) -> LinkComparison:
    """Compare a link model's compliance with the reference compliance.

    Parameters
    ----------
    model, reference : (6, 6) array_like
        Compliances in the same link frame, mm/N, 1/N, rad/(N·mm).  The reference must be
        symmetric positive definite.
    zero_tol : float, keyword-only
        An entry of the reference is structurally zero when ``|C_f,ij|`` is below
        ``zero_tol · sqrt(C_f,ii C_f,jj)``; its relative error is reported as NaN.

    Returns
    -------
    LinkComparison
    """
    Cm = _as_compliance(model, "model compliance")
    Cf = _as_compliance(reference, "reference compliance")
    d = np.diag(Cf)
    if np.any(d <= 0):
        raise InputError(f"reference compliance has non-positive diagonal entries {d.tolist()}")
    scale = np.sqrt(np.outer(d, d))
    diff = Cm - Cf
    normalised = diff / scale
    with np.errstate(divide="ignore", invalid="ignore"):
        relative = np.where(np.abs(Cf) >= zero_tol * scale, diff / Cf, np.nan)

    # generalised eigenvalues on the scaled pair (a congruence: the eigenvalues do not change,
    # the scaling only equilibrates entries spanning 1e-8 .. 1e-2)
    s = 1.0 / np.sqrt(d)
    A = Cm * np.outer(s, s)
    B = Cf * np.outer(s, s)
    try:
        lam, V = scipy.linalg.eigh(A, B)
    except np.linalg.LinAlgError as exc:
        raise InputError(f"reference compliance is not positive definite: {exc}") from exc
    dev = np.abs(lam - 1.0)
    k = int(np.argmax(dev))
    # the Rayleigh quotient w'Aw / w'Bw is extremal at the eigenvector itself
    w = V[:, k] / np.linalg.norm(V[:, k])
    w = w * np.sign(w[np.argmax(np.abs(w))])

    pm, pf = principal_compliances(Cm), principal_compliances(Cf)
    perr = {k_: (getattr(pm, k_) - getattr(pf, k_)) / getattr(pf, k_) for k_ in BLOCKS}
    notes = []
    if np.any(np.linalg.eigvalsh(A) <= 0):
        notes.append("model compliance is not positive definite")
    return LinkComparison(
        link=link,
        model=model_name,
        reference_model=reference_name,
        relative=relative,
        normalised=normalised,
        principal_model=pm,
        principal_reference=pf,
        principal_error=perr,
        generalised=lam,
        headline=float(dev[k]),
        worst_load=w,
        notes=tuple(notes),
    )


def rotational_ratio(C_a, C_b) -> float:
    """Ratio of the largest principal rotational compliances of two manipulators, a / b."""
    return float(principal_compliances(C_a).largest_rotational / principal_compliances(C_b).largest_rotational)


#: Statistics of a 3×3 block compared with the paper's Table I (``[meta] statistic`` of the table):
#: ``"diagonal"``: its diagonal entry (the mean of the three; at the table's diagonal postures they are
#: equal), ``"max"``: its largest eigenvalue (principal compliance).
TABLE_STATISTICS = ("diagonal", "max")


def block_statistic(C, quantity: str, statistic: str) -> float:
    """``statistic`` (:data:`TABLE_STATISTICS`) of the ``quantity`` (translational/rotational) block of ``C``."""
    C = _as_compliance(C, "compliance")
    B = C[BLOCKS[quantity], BLOCKS[quantity]]
    if statistic == "diagonal":
        return float(np.trace(B) / 3.0)
    if statistic == "max":
        return float(np.linalg.eigvalsh(B)[-1])
    raise InputError(f"statistic = {statistic!r}: must be one of {', '.join(TABLE_STATISTICS)}",
                     field="meta.statistic")


def table_statistic(table: Mapping) -> str:
    """The statistic a reference table lists (``[meta] statistic``; ``"max"`` when absent)."""
    s = (table or {}).get("meta", {}).get("statistic", "max")
    return s if s in TABLE_STATISTICS else "max"


@dataclass(frozen=True)
class ReferenceRow:
    """One manipulator at one posture against the paper's value.

    ``computed``: the table's statistic (:func:`table_statistic`) of the block (translational mm/N,
    rotational rad/(N·mm)); ``other``: the other statistic of :data:`TABLE_STATISTICS`, shown beside it;
    ``ratio`` = computed / paper.
    """

    manipulator: str
    link_model: str
    posture: str
    quantity: str
    computed: float
    paper: float
    statistic: str = "max"
    other: float = float("nan")

    @property
    def ratio(self) -> float:
        return self.computed / self.paper

    @property
    def other_ratio(self) -> float:
        return self.other / self.paper


def against_reference(
    manipulator: str, manipulator_type: str, link_model: str, posture: str, C, table: Mapping
) -> list[ReferenceRow]:
    """Rows comparing the table's statistic of the blocks of ``C`` with ``table`` (and the other statistic).

    ``table`` is the parsed ``data/reference/table1.toml``; its ``values`` are keyed by
    manipulator TYPE (``"puu"``, ``"orthoglide"``) and posture name; ``[meta] statistic`` names
    what it lists (:func:`table_statistic`).  Returns ``[]`` when the table has no value for this
    type and posture.
    """
    vals = table.get("values", {}).get(manipulator_type, {}).get(posture)
    if not vals:
        return []
    st = table_statistic(table)
    ot = next(s for s in TABLE_STATISTICS if s != st)
    rows = []
    for q in ("translational", "rotational"):
        if q in vals:
            rows.append(ReferenceRow(manipulator, link_model, posture, q, block_statistic(C, q, st),
                                     float(vals[q]), st, block_statistic(C, q, ot)))
    return rows
