"""The bundled Table I calibration (``pipelines/table1_calibration.toml``).

References and tolerances
-------------------------
* The paper's Table I (``data/reference/table1.toml``, read here independently of the calibration
  file): its posture ratios Q1/Q0, Q2/Q0 of the 3-PUU's rotational column (1.153, 1.234).  Under the
  largest-eigenvalue reading the bundled model cannot produce them for ANY parameter set in the
  file's bounds (the smallest of 64 Latin-hypercube samples is > 1.2 × the paper's ratio: the legs'
  resisting couples tilt at Q1, Q2); under the diagonal-entry reading the median of the samples is
  within 5 % of the paper's ratio.  Both margins are wide (measured: 1.80 vs 1.153 and 1.14 vs 1.153),
  so sampling noise does not decide the test.
* FEA confirmation (slow, coarse 8 mm P2 FEA through an isolated cache): every target predicted with
  the FEA links at the fitted parameters lies within 10 % of the same target predicted by the fit's
  (start-corrected) closed forms — the fast model the fit trusted is confirmed to 10 %; every fitted
  parameter lies inside its bounds and each fitted link geometry passes the family's own checks
  (it was meshed).
* NOT met (strict xfail, so the test fails the day it passes): all twelve within 5 % of the paper
  under the adopted reading.  With the bundled link families and plausible bounds the best fit misses
  the translational Q0 entries by ~46 %; with the joint mounting springs free as well
  (``table1_calibration_mounting.toml``) by 58.5 % (the 3-PRPaR's Q2 entry).  It is NOT shown
  unreachable: with fully general coupled SPD link compliances the VJM reproduces all twelve
  (``benchmarks/table1_bound.py``), but only with compliances 1e-5 to 2e4 times the bundled links' —
  not a plausible machine (README "Which number Table I lists", "Why not, and what is missing").
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from linkfea.calibrate import Model, load_calibration
from linkfea.tomlio import read_toml

ROOT = Path(__file__).resolve().parents[1]
CAL = ROOT / "pipelines" / "table1_calibration.toml"
TABLE = read_toml(ROOT / "data" / "reference" / "table1.toml")


def test_bundled_file_is_the_paper_table():
    cal = load_calibration(CAL)
    vals = TABLE["values"]
    kinds = {"puu": "puu", "orthoglide": "orthoglide"}
    assert len(cal.targets) == 12
    for t in cal.targets:
        assert t.value == vals[kinds[t.manipulator]][t.posture][t.block]
        assert t.statistic == TABLE["meta"]["statistic"] == "diagonal"


def test_reading_evidence_puu_rotational_ratios():
    from linkfea.calibrate.evidence import ratio_ranges

    cal = load_calibration(CAL)
    rows = {(e.manipulator, e.block, e.posture): e for e in ratio_ranges(Model(cal), samples=64, seed=0)}
    v = TABLE["values"]["puu"]
    for p in ("Q1", "Q2"):
        paper = v[p]["rotational"] / v["Q0"]["rotational"]
        e = rows[("puu", "rotational", p)]
        assert e.target == pytest.approx(paper, rel=1e-12)
        assert e.ranges["max"][0] > 1.1 * paper, (p, e.ranges["max"], paper)
        assert abs(e.ranges["diagonal"][1] / paper - 1) < 0.05, (p, e.ranges["diagonal"], paper)
        assert e.ranges["diagonal"][0] <= paper <= e.ranges["diagonal"][2]


@pytest.fixture(scope="module")
def table1_fit():
    from linkfea.calibrate.run import calibrate

    return calibrate(CAL, fea=True, readings=False, starts=1)


@pytest.mark.slow
def test_table1_fea_confirms_the_fit(table1_fit):
    r = table1_fit
    f = r.fit
    assert r.confirmation is not None
    dev = r.confirmation.predicted / f.predicted - 1
    assert np.max(np.abs(dev)) < 0.10, dev
    lo = np.array([p.low for p in r.cal.free])
    hi = np.array([p.high for p in r.cal.free])
    assert np.all((f.x >= lo * (1 - 1e-9)) & (f.x <= hi * (1 + 1e-9)))
    assert set(r.confirmation.links) == {"foot", "puu_limb", "parallelogram_bar"}


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="not reached: no plausible parameterisation tried (bundled link families, "
                                       "tool offset, leg length, foot angle, joint mounting springs) reproduces "
                                       "Table I within 5 %; only implausible coupled SPD link compliances do "
                                       "(README 'Which number Table I lists')")
def test_table1_all_twelve_within_5_percent(table1_fit):
    y = np.array([t.value for t in table1_fit.cal.targets])
    assert np.max(np.abs(table1_fit.fit.predicted / y - 1)) < 0.05


def test_mounting_variant_loads_with_joint_springs_tied_across_machines():
    cal = load_calibration(ROOT / "pipelines" / "table1_calibration_mounting.toml")
    mounts = [f for f in cal.free if any(".mounting." in p for p in f.paths)]
    assert len(mounts) == 8
    for f in mounts:
        assert len(f.paths) == 2 and {p.split(".")[1] for p in f.paths} == {"puu", "orthoglide"}
        assert f.low < f.start < f.high
    doc = Model(cal).document([f.start for f in cal.free])
    assert doc["manipulators"]["puu"]["mounting"]["joint1"]["rx"] == 1e-8


def test_free_leg_variant_loads_and_ties_the_lengths():
    cal = load_calibration(ROOT / "pipelines" / "table1_calibration_free_leg.toml")
    leg = next(f for f in cal.free if f.name == "leg_length")
    assert set(leg.paths) == {"manipulators.puu.geometry.leg_length", "manipulators.orthoglide.geometry.leg_length",
                              "links.parallelogram_bar.link.length", "links.puu_limb.link.length"}
    doc = Model(cal).document([f.start if f.name != "leg_length" else 350.0 for f in cal.free])
    assert doc["links"]["puu_limb"]["link"]["length"] == doc["manipulators"]["puu"]["geometry"]["leg_length"] == 350.0


def test_table1_postures_are_the_critical_points_of_the_study_leg_length():
    """Reference: the Orthoglide's design rule (Chablat & Wenger, IEEE T-RA 19(3), 2003, the paper's
    [15]): the velocity amplification of the actuated joints stays within [1/2, 2] over the workspace,
    reached at its critical points.  With linkfea's inverse kinematics at the study's leg length the
    largest singular value of the Cartesian-to-actuator velocity map's inverse is 2 at Q1 and the
    smallest 1/2 at Q2, within 1 % (Table I prints the postures to 0.01 mm; measured 2.016, 0.501)."""
    from linkfea.assemble.manipulators.orthoglide import Orthoglide

    m = Orthoglide.example()
    assert m.leg_length == 310.25
    post = TABLE["postures"]
    ik = m.inverse_kinematics(np.array([post["Q0"], post["Q1"], post["Q2"]]))
    sv = []
    for u in ik.leg_directions:  # (3 chains, 3): rho_dot_i = (u_i . v) / (u_i . e_i)
        A = u / np.diag(u)[:, None]
        sv.append(np.linalg.svd(np.linalg.inv(A), compute_uv=False))
    assert np.allclose(sv[0], 1.0, atol=1e-12)
    assert sv[1].max() == pytest.approx(2.0, rel=0.01)
    assert sv[2].min() == pytest.approx(0.5, rel=0.01)
