"""Manipulator stiffness by the virtual joint method (section II of Pashkevich, Chablat & Wenger).

Pipeline: chains as data (:mod:`.chain`) → Jacobians J_θ, J_q (:mod:`.jacobian`) →
chain stiffness from the bordered system (11) and aggregation K_m = Σ K_i
(:mod:`.stiffness`); the parallelogram leg (eqs. 14–17) in :mod:`.parallelogram`; chains described
as data in :mod:`.describe`; many postures and workspace maps in :mod:`.workspace` (its fast engines in
:mod:`._engines`); the bundled machines in :mod:`.manipulators`.  Principal compliances, rotations
and adjoints come from :mod:`linkfea.conventions`.
Everything is batched over postures (leading axis P).

Errata of the paper found and resolved here (details in the module docstrings):

* eqs. 4–5: ``V'_Rotx`` has the sign of a passive rotation, and reading φ from ``T'``
  directly is valid only when the end orientation is the identity (:mod:`.jacobian`);
* section II.D: ``K_θ`` need not be non-singular — the analytic parallelogram stiffness
  (eq. 17) has rank 5; its null direction is treated as a passive coordinate (:mod:`.chain`);
  ``J_θ`` is 6×n, "non-singular" can only mean full row rank;
* eq. 11 cannot be inverted directly when ``J_q`` loses rank; ``K_i = U (UᵀSU)⁻¹Uᵀ`` is
  unique there (:mod:`.stiffness`);
* eq. 12 is referred to as "(14)" in the text; its matrix is 18×15 for parallelogram legs;
* eq. 14 places ``V_s`` after ``R_y(-q2)`` (base frame), but eq. 17 holds in the bar frame;
  eq. 17 is exact only for beam-type bar compliances; it is a stiffness, not a compliance
  (:mod:`.parallelogram`).
"""

from .chain import Chain, Fixed, Joint, Spring, rotation, translation, universal
from .describe import chain_from_dict
from .jacobian import ChainJacobian, chain_jacobian, chain_pose
from .parallelogram import Parallelogram, parallelogram_chains, parallelogram_elements, parallelogram_stiffness, realise
from .stiffness import (ChainResponse, ChainStiffness, ManipulatorStiffness, chain_response, chain_stiffness,
                        deflection, manipulator_response, manipulator_stiffness, manipulator_stiffness_eq12,
                        stiffness_report)

__all__ = [
    "Chain", "Fixed", "Joint", "Spring", "chain_from_dict", "rotation", "translation", "universal",
    "ChainJacobian", "chain_jacobian", "chain_pose",
    "Parallelogram", "parallelogram_chains", "parallelogram_elements", "parallelogram_stiffness", "realise",
    "ChainResponse", "ChainStiffness", "ManipulatorStiffness",
    "chain_response", "chain_stiffness", "deflection", "manipulator_response", "manipulator_stiffness",
    "manipulator_stiffness_eq12", "stiffness_report",
]
