"""The one record every VJM engine returns (:mod:`linkfea.assemble._engines`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class EngineResult:
    """What every engine returns for P postures (world frame, about the platform point).

    Attributes
    ----------
    K, C : (P, 6, 6)
        ``K_m`` and ``C_m``.
    condition : (P,)
        Scaled condition number of K_m: the Frobenius estimate ``|K_s|_F |C_s|_F`` (between 1 and 6
        times the 2-norm one) from the engines, the 2-norm one (``inf`` if singular) from the robust path.
    rank : (P,) int
        6 from the engines; the numerical rank from the robust path.
    ok : (P,) bool
        False where the engine was not safely regular (the caller re-evaluates those postures).
    translational, rotational : (P, 3)
        Principal compliances, ascending (:func:`linkfea.conventions.principal_compliances`).
    """

    K: np.ndarray
    C: np.ndarray
    condition: np.ndarray
    rank: np.ndarray
    ok: np.ndarray
    translational: np.ndarray
    rotational: np.ndarray

    def patched(self, where: np.ndarray, other: "EngineResult") -> "EngineResult":
        """A copy with the postures ``where`` (bool (P,)) taken from ``other`` (len = where.sum())."""
        out = {}
        for f in ("K", "C", "condition", "rank", "ok", "translational", "rotational"):
            a = getattr(self, f).copy()
            a[where] = getattr(other, f)
            out[f] = a
        return EngineResult(**out)
