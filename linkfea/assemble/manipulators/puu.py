"""The 3-PUU translational manipulator of section IV.A (Orthoglide layout, U-joint legs).

Each leg is the *equivalent limb* of the Orthoglide's parallelogram (one bar
with doubled cross-section area) with a universal joint at each end, the
intermediate and exterior axes parallel.  Chain ``i`` (eq. 1 of the paper):

    T_base · Tx(rho + θ0) · [R_f, f] · V_s(foot) · [R_fᵀ, 0] · R_z(q1) R_y(q2)
          · Tx(L) · V_s(leg) · R_y(q3) R_z(q4) · [R_iᵀ, t]

with ``q3 = -q2``, ``q4 = -q1`` in the rigid case; in the flexible model all four
passive joints are free.  Layout, axes and parameters: :mod:`._orthogonal`.

Default geometry (assumed, Orthoglide prototype): ``L = 310.25`` mm — the leg
length for which the 200 mm cubic Cartesian workspace has its critical points
Q1 = −73.65·(1,1,1) and Q2 = 126.35·(1,1,1) (Pashkevich, Wenger & Chablat,
"Design strategies for the geometric synthesis of Orthoglide-type mechanisms",
Mech. Mach. Theory 40, 2005; quoted from memory — and consistent with Table I: at
this length the largest velocity amplification is 2.02 at Q1 and the smallest 0.50 at Q2, the
Orthoglide's design limits, ``benchmarks/table1_bound.py``); tool offset 40 mm along each
leg (assumed); ``K_act = 1e4`` N/mm (assumed: Table I's translational compliance
at Q0, 2.78e-4 mm/N, bounds ``1/K_act`` from above, i.e. ``K_act >= 3.6e3`` N/mm).

>>> import numpy as np
>>> from linkfea.assemble.manipulators.puu import PUU
>>> m = PUU.example()
>>> ik = m.inverse_kinematics([[0.0, 0.0, 0.0]])
>>> bool(np.allclose(ik.leg_directions[0], np.eye(3)))     # Q0: legs along the actuators
True
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..chain import Chain, Fixed, Joint, Spring
from ._common import InverseKinematics
from ._orthogonal import OrthogonalMachine, tool_transform

logger = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class PUU(OrthogonalMachine):
    """3-PUU: parameters of :class:`~._orthogonal.OrthogonalMachine`; ``leg_compliance`` is the limb's."""

    kind = "puu"
    passive_names = ("q1", "q2", "q3", "q4")
    #: :meth:`example`: the equivalent limb, two bars' section side by side, 2 × (20×10) mm².
    example_leg_section = (20.0, 20.0)

    def inverse_kinematics(self, points) -> InverseKinematics:
        ik = super().inverse_kinematics(points)
        q = np.concatenate([ik.passive, -ik.passive[..., ::-1]], axis=-1)    # q3 = -q2, q4 = -q1
        return InverseKinematics(ik.points, ik.actuated, q, self.passive_names, ik.leg_directions)

    def chains_from_ik(self, ik: InverseKinematics) -> tuple:
        """Chains at the IK's postures."""
        out = []
        for i in range(3):
            q = ik.passive[:, i, :]
            els = self._head(i, ik.actuated[:, i]) + (
                Joint("revolute", "z", q[:, 0], name="u1a"),
                Joint("revolute", "y", q[:, 1], name="u1b"),
                Fixed(np.array([[1, 0, 0, self.leg_length], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]),
                      name="leg"),
                Spring(compliance=self.leg_compliance, name="leg"),
                Joint("revolute", "y", q[:, 2], name="u2a"),
                Joint("revolute", "z", q[:, 3], name="u2b"),
                Fixed(tool_transform(i, self.tool_offset), name="tool"),
            )
            out.append(Chain(els, name=f"puu chain {'xyz'[i]}"))
        return tuple(out)
