"""Manipulator stiffness by the virtual joint method (section II of Pashkevich, Chablat & Wenger).

Pipeline: chains as data (:mod:`.chain`) → Jacobians J_θ, J_q (:mod:`.jacobian`) →
chain stiffness from the bordered system (11) and aggregation K_m = Σ K_i
(:mod:`.stiffness`); the parallelogram leg (eqs. 14–17) in :mod:`.parallelogram`.
Everything is batched over postures (leading axis P).
"""

from .chain import Chain, Fixed, Joint, Spring, chain_from_dict, rotation, translation, universal
from .jacobian import ChainJacobian, chain_jacobian, chain_pose

__all__ = [
    "Chain", "Fixed", "Joint", "Spring", "chain_from_dict", "rotation", "translation", "universal",
    "ChainJacobian", "chain_jacobian", "chain_pose",
]
