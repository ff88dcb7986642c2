"""Multi-beam (effective sections) vs single beam vs FEA on the bundled links.

Reference: the P2 FEA of each bundled geometry file at its own mesh size (not cached here:
``cache=False``), 37-67 k DOF.  Its mesh error is far below the model errors compared:
against meshes 1.6× finer in size the headline figure moves by < 0.6 % (measurements.md, P2
at these sizes), and even the coarse meshes tried for these tests (foot at 8 mm, bars at
6-7 mm) were within 1.2 % and 2.1 % of these; the model errors compared below are 4-60 %
and the gaps between the models ≥ 4 % (the forearm, the closest case).

Figure: the headline accuracy of :func:`linkfea.compare.compare_link` (worst relative error
of the compliance over all load directions, max |λ − 1| of the generalised eigenvalues).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

GEOMETRY = Path(__file__).resolve().parents[1] / "geometry"

pytestmark = pytest.mark.slow


@functools.lru_cache(maxsize=None)
def _fea(name):
    import linkfea

    r = linkfea.characterise(GEOMETRY / f"{name}.toml", cache=False)
    return r.spec, np.asarray(r.compliance)


def _models(spec, **kw):
    from linkfea.models import multibeam, single_beam
    from linkfea.shapes import family

    fam, p, E, nu = family(spec.family), dict(spec.params), spec.material.E, spec.material.nu
    return single_beam(fam, p, E, nu).matrix, multibeam(fam, p, E, nu, **kw).matrix


def _headline(C, ref):
    from linkfea.compare import compare_link

    return compare_link(C, ref).headline


def _lambda(C, ref):
    import scipy.linalg

    return scipy.linalg.eigh(C, ref, eigvals_only=True)


@pytest.mark.parametrize("name", ["orthoglide_foot", "parallelogram_bar", "puu_limb", "delta_arm",
                                  "delta_forearm"])
def test_multibeam_no_worse_than_single_beam(name):
    # The four-segment model of the default study against the single beam cut at mid-length:
    # better on every bundled link (the single beam ignores the eyes, the taper, the flange
    # and the boss; the effective sections see them).
    spec, fea = _fea(name)
    one, four = _models(spec, n=4)
    assert _headline(four, fea) < _headline(one, fea)


@pytest.mark.parametrize("name", ["parallelogram_bar", "delta_arm"])
def test_eyes_stiffen_the_bar(name):
    # The single beam has the shank's section over the whole joint-to-joint length, so it is
    # softer than the solid in EVERY load direction (all λ > 1): it misses the eyes, which
    # take up 2 × 14 of 310 mm on the bar and 25 + 13 of 250 mm on the Delta arm, and whose
    # cuts are several times stiffer than the shank.  The effective sections include them:
    # the bias must go (all λ within 15 %: what beam theory along x cannot see — the eye's
    # ovalisation around its pin, the load spreading from eye to shank and, on the Delta arm,
    # its 120 mm end tube flexing as a beam along y between the pin and the arm, which leaves
    # the converged chain ~13 % stiffer there; measured λ 0.97-1.02 on the bar, 0.87-1.00 on
    # the arm) and the headline error must at least halve (a rigid eye alone would remove about
    # 1 − (1 − 2R/L)³ ≈ 25 % of the bending compliance of the bar, most of the single beam's
    # 20 %, and ≈ 40 % on the arm, most of its 51 %).
    spec, fea = _fea(name)
    one, four = _models(spec, n=4)
    assert _lambda(one, fea).min() > 1.0
    lam = _lambda(four, fea)
    assert lam.min() > 0.85 and lam.max() < 1.15, lam
    assert _headline(four, fea) < 0.5 * _headline(one, fea)


def test_foot_holes_and_torsion():
    # The Orthoglide foot (tapered web with two Ø14 lightening holes, boss, flange).  The
    # paper reports about 30 % for four beams on its foot; ours must do at least as well.
    # Torsion across the holes: adding the parts' Saint-Venant constants alone (openings=False,
    # a series model of two separate strips) makes the model's torsion far too soft (the
    # strips are tied at both ends of each hole), so that variant must be worse in the
    # headline figure, and its torsion entry softer than the FEA's by more than 30 % while
    # the frame term brings it within 25 % (its fixed-guided strips are the stiff bound:
    # the solid around a round hole is not rigid).
    spec, fea = _fea("orthoglide_foot")
    one, four = _models(spec, n=4)
    _, series = _models(spec, n=4, openings=False)
    assert _headline(four, fea) < 0.30
    assert _headline(four, fea) < _headline(series, fea)
    assert series[3, 3] / fea[3, 3] > 1.3
    assert abs(four[3, 3] / fea[3, 3] - 1) < 0.25
