"""The bounds of every number linkfea reads (one table; ``docs/study-files.md`` "Bounds" prints it).

Every numeric field of a link, study or sweep file and every numeric command-line option goes
through :func:`linkfea.errors.check_number` (or :func:`~linkfea.errors.check_array` for arrays)
with one of these bounds.  They are not physical limits but the range in which the computation
stays finite and meaningful in double precision:

=========================  ======================  ===================================================
quantity                   allowed                 why
=========================  ======================  ===================================================
any number                 finite, abs <= 1e15     no ``inf``/``nan``; integers beyond a float refused
                           booleans refused        ``true`` is not 1
link dimensions, mm        (1e-3, 1e5]             1 µm .. 100 m: V/size³ and EI stay finite
mesh.size, mm              [1e-3, 1e5]             the DOF estimate (``mesh.estimate_dofs``) stays
                                                   finite; the mesh is then refused above max_dofs
mesh.max_dofs              1 .. 1e9                a 1e9-DOF factorisation does not fit 24 GiB anyway
material E, MPa            [1e-3, 1e7]             foams to beyond diamond (1.2e6); E·I, 1/E finite
reference.stiffness_ratio  [1, 1e8]                the block is stiffer than the link; E_block <= 1e15
                                                   keeps the stiffness matrix's condition < 1e16
block_thickness, mm        (1e-3, 1e5]             a dimension
coordinates, mm            [-1e5, 1e5]             postures, map ranges, offsets, chain points
wrench, N / N·mm           [-1e12, 1e12]           deflections stay finite at any sane compliance
actuator_stiffness         (0, 1e12]               N/mm or N·mm/rad
=========================  ======================  ===================================================

Size guards (refused before any work, one line with the figure and the limit, exit 2):
:data:`MAX_POSTURES`, :data:`MAX_MAP_POINTS`, :data:`MAX_SEGMENTS`, and the sweep's
``MAX_POINTS`` (:mod:`linkfea.sweep.sweepfile`).
"""

from __future__ import annotations

#: Link dimensions (mm): strictly above LENGTH_MIN, at most LENGTH_MAX.
LENGTH_MIN = 1e-3
LENGTH_MAX = 1e5
#: World coordinates (mm): |x| <= COORD_MAX.
COORD_MAX = 1e5
#: Young's modulus (MPa).
E_MIN = 1e-3
E_MAX = 1e7
#: Block modulus / link modulus of the ``block`` reference model.
RATIO_MIN = 1.0
RATIO_MAX = 1e8
#: Largest mesh DOF limit one may ask for.
MAX_DOFS_LIMIT = 1_000_000_000
#: Wrench components (N, N·mm).
WRENCH_MAX = 1e12
#: Actuator stiffness (N/mm or N·mm/rad).
ACTUATOR_MAX = 1e12

#: Named postures of a study.  Each is evaluated on the detailed path (per-chain Jacobians and
#: stiffnesses, ~50 kB of arrays and report rows per posture and link model): 10 000 postures are
#: ~0.5 GB per link model, and a table no one reads; use a workspace map for more.
MAX_POSTURES = 10_000
#: Points of one workspace map (diagonal ``points``, slice ``points``²).  Measured with tracemalloc
#: (100 000 points of the 3-PUU diagonal, numpy engine): 1.84 kB per point at the peak of the evaluation
#: (C_m, eigenvectors, principal values and the engine's temporaries), then 1.13 kB per point of JSON
#: lists and 0.27 kB of JSON text: ~3 kB per point in all, so the 1 000 000-point limit is ~3 GB per
#: map and link model, safe on 24 GiB with the other maps (issue #12's 10 000 000 points: MemoryError).
MAX_MAP_POINTS = 1_000_000
#: Multi-beam segments.  The multi-beam model converges as O(1/N²) (``tests/test_multibeam.py``):
#: 1000 segments are a relative change below 1e-6 against 4; each segment costs a section
#: integration and a 6×6 product, so 1000 are well under a second.
MAX_SEGMENTS = 1000
#: Dask worker processes of ``linkfea sweep --workers`` on the local machine: a typo guard (10**9
#: workers would fork until the machine stops), far above the cores of one machine; the memory of each
#: worker's FEA is bounded by ``mesh.max_dofs``, not by this; a cluster is given by ``--scheduler``.
MAX_WORKERS = 64
