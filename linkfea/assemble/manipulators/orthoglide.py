"""The Orthoglide 3-PRPaR (section IV.B): prismatic actuators along x, y, z and parallelogram legs.

Chain ``i`` (layout and axes: :mod:`._orthogonal`):

    T_base · Tx(rho + θ0) · [R_f, f] · V_s(foot) · [R_fᵀ, 0] · R_z(q1)
          · [parallelogram: R_y(q2) Tx(L) · V_s(K_Plg(q2)) · R_y(-q2)] · R_z(q4) · [R_iᵀ, t]

with ``q4 = -q1``.  The first revolute's axis (local z) lies along the
parallelogram's short side; the parallelogram's bars, ``d`` apart along that
axis, pivot about local y.  The parallelogram is the 6×6 stiffness of
:func:`linkfea.assemble.parallelogram.parallelogram_elements`: either the
numeric two-chain model (eqs. 15–16, ``parallelogram="numeric"``, the default)
or the analytic K_Plg of eq. 17 (``"analytic"``).  It is singular (rank 5): its
free direction is the parallelogram's own mobility (the circular translation
``q2``), which the VJM core treats as a passive coordinate.

Default geometry (assumed; Orthoglide prototype): ``L = 310.25`` mm (see
:mod:`.puu`), parallelogram width ``d = 80`` mm, tool offset 40 mm,
``K_act = 1e4`` N/mm.  Q0 = (0, 0, 0) is the isotropic posture; Q1 =
−73.65·(1,1,1) mm and Q2 = 126.35·(1,1,1) mm lie on the workspace diagonal.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass


from ..chain import Chain, Fixed, Joint
from ..parallelogram import DEFAULT_MODEL, Parallelogram, check_model
from ._common import InverseKinematics, check_positive
from ._orthogonal import OrthogonalMachine, tool_transform

logger = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class Orthoglide(OrthogonalMachine):
    """Orthoglide 3-PRPaR; ``leg_compliance`` is ONE parallelogram bar's, in its link frame.

    Extra parameters: ``parallelogram_width`` d (mm, distance between the bars' axes) and
    ``parallelogram`` (``"numeric"`` or ``"analytic"``).
    """

    parallelogram_width: float = 80.0
    parallelogram: str = DEFAULT_MODEL

    #: :meth:`example`: ONE bar of the parallelogram, 20×10 mm.
    example_leg_section = (20.0, 10.0)

    kind = "orthoglide"
    passive_names = ("q1", "q2")

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "parallelogram_width",
                           check_positive(self.parallelogram_width, "orthoglide.geometry.parallelogram_width", "mm"))
        check_model(self.parallelogram, field="orthoglide.parallelogram")

    def chains_from_ik(self, ik: InverseKinematics) -> tuple:
        """Chains at the IK's postures; the parallelogram is one :class:`~linkfea.assemble.parallelogram.Parallelogram`
        element, realised by the engine that evaluates the chains."""
        out = []
        for i in range(3):
            q1, q2 = ik.passive[:, i, 0], ik.passive[:, i, 1]
            els = self._head(i, ik.actuated[:, i]) + (
                Joint("revolute", "z", q1, name="r1"),
                Parallelogram(self.leg_compliance, self.leg_length, self.parallelogram_width, q2,
                              model=self.parallelogram),
                Joint("revolute", "z", -q1, name="r2"),
                _tool(i, self.tool_offset),
            )
            out.append(Chain(els, name=f"orthoglide chain {'xyz'[i]}"))
        return tuple(out)


def _tool(i: int, tool_offset):
    return Fixed(tool_transform(i, tool_offset), name="tool")
