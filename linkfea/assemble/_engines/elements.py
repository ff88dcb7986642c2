"""Chain elements the fast engines build in closed form (no per-posture eigen-decomposition or check).

A parallelogram's stiffness ``K_Plg(q)`` (:mod:`linkfea.assemble.parallelogram`) has rank 5 with the
bar-frame z translation as its null direction, known in closed form; the robust path finds it with an
eigen-decomposition per posture in :class:`~linkfea.assemble.chain.Spring`, which would dominate a
workspace map.  :func:`closed_form_parallelogram` gives the engines the same elements with the null
direction and the range compliance set directly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...conventions import rotation_matrix
from ..chain import Fixed, Joint, Spring
from ..parallelogram import analytic_stiffness, closed_form
from ..smalllinalg import spd_inverse

_RANGE = [0, 1, 3, 4, 5]      # K_Plg's range: everything but the bar-frame z translation


@dataclass(frozen=True, eq=False)
class TrustedSpring(Spring):
    """A singular-stiffness spring whose null direction and range compliance are known in closed form.

    Built only by :func:`closed_form_parallelogram`; the VJM core treats it as any
    :class:`~linkfea.assemble.chain.Spring`.
    """

    def __post_init__(self):
        pass


@dataclass(frozen=True, eq=False)
class TrustedFixed(Fixed):
    """A batched rigid transform built in closed form here (skips the per-posture rigidity check)."""

    def __post_init__(self):
        pass


def coordinate_axis(axis):
    """(k, sign) if ``axis`` is ±e_k, else None."""
    k = int(np.argmax(np.abs(axis)))
    if abs(abs(axis[k]) - 1.0) < 1e-15 and np.count_nonzero(axis) == 1:
        return k, float(np.sign(axis[k]))
    return None


def parallelogram_stiffness_bar(bar_compliance, length, width, q, model: str) -> np.ndarray:
    """K_Plg (P, 6, 6) in the bar frame: the exact closed form (``"numeric"``, ``"closed-form"``; it equals
    the two-chain model of eqs. 15–16 for any bar compliance) or eq. 17 literally (``"analytic"``)."""
    q = np.atleast_1d(np.asarray(q, dtype=float))
    C = np.asarray(bar_compliance, dtype=float)
    if model == "analytic":
        return analytic_stiffness(0.5 * (C + C.T), length, width, q)
    return closed_form(C, width, q)


def closed_form_parallelogram(bar_compliance, length, width, q, *, model: str, name: str = "plg",
                              with_range: bool = True) -> tuple:
    """Fast equivalent of :func:`linkfea.assemble.parallelogram.parallelogram_elements` (batched q).

    ``with_range=False`` (for the compiled kernel) skips the range compliance (``compliance_range`` is
    then ``None``: the kernel inverts the 5×5 range block itself), gives the null direction once
    (``(6, 1)``) and expresses the two rotations ``R_y(±q)`` as locked revolute joints about y (the
    kernel applies them by mixing two columns; no batched 4×4 transforms are built):
    ``R_y(q) · Tx(L) · spring · R_y(-q)``, the same frames as ``[R_y(q) Tx(L)] · spring · [R_y(-q)]``.
    """
    q = np.atleast_1d(np.asarray(q, dtype=float))
    K = parallelogram_stiffness_bar(bar_compliance, length, width, q, model)
    if not with_range:
        null = np.zeros((6, 1))
        null[2, 0] = 1.0
        sp = TrustedSpring(stiffness=K, name=name)
        object.__setattr__(sp, "compliance_range", None)
        object.__setattr__(sp, "null", null)
        Tx = np.eye(4)
        Tx[0, 3] = float(length)
        return (Joint("revolute", "y", q, role="locked", name=f"{name}_bar"),
                TrustedFixed(Tx, name=f"{name}_length"), sp,
                Joint("revolute", "y", -q, role="locked", name=f"{name}_back"))
    Kr = np.ascontiguousarray(K[:, _RANGE][:, :, _RANGE])
    Cr5, _, _ = spd_inverse(Kr)
    Cr = np.zeros_like(K)
    Cr[:, np.array(_RANGE)[:, None], np.array(_RANGE)[None, :]] = Cr5
    null = np.zeros((q.size, 6, 1))
    null[:, 2, 0] = 1.0
    sp = TrustedSpring(stiffness=K, name=name)
    object.__setattr__(sp, "compliance_range", Cr)
    object.__setattr__(sp, "null", null)
    RyL = np.zeros((q.size, 4, 4))                 # R_y(q) Tx(L)
    RyL[:, :3, :3] = rotation_matrix("y", q)
    RyL[:, :3, 3] = float(length) * RyL[:, :3, 0]
    RyL[:, 3, 3] = 1.0
    back = np.zeros((q.size, 4, 4))                # R_y(-q)
    back[:, :3, :3] = np.swapaxes(RyL[:, :3, :3], 1, 2)
    back[:, 3, 3] = 1.0
    return (TrustedFixed(RyL, name=f"{name}_bar"), sp, TrustedFixed(back, name=f"{name}_back"))
