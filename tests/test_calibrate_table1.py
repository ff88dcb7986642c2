"""The bundled Table I calibration (``pipelines/table1_calibration.toml``).

References and tolerances
-------------------------
* The paper's Table I (``data/reference/table1.toml``, read here independently of the calibration
  file): its posture ratios Q1/Q0, Q2/Q0 of the 3-PUU's rotational column (1.153, 1.234).  Under the
  largest-eigenvalue reading the bundled model does not produce them anywhere in the file's bounds
  (the smallest of 64 Latin-hypercube samples is > 1.3 × the paper's Q1 ratio and > 1.05 × its Q2
  ratio: the legs' resisting couples tilt at Q1, Q2; measured 1.55 × and 1.07 ×, so the Q1 margin is
  the wide one); under the diagonal-entry reading both ratios lie inside the sampled range.
* FEA confirmation (slow, coarse 8 mm P2 FEA through an isolated cache): every target predicted with
  the FEA links at the fitted parameters lies within 10 % of the same target predicted by the fit's
  (start-corrected) closed forms — the fast model the fit trusted is confirmed to 10 %; every fitted
  parameter lies inside its bounds and each fitted link geometry passes the family's own checks
  (it was meshed).
* All twelve within 5 % of the paper under the adopted reading (slow, the same FEA-corrected fit):
  the bundled file frees the foot's axis inclination (``foot_tilt_z``, ``foot_tilt_y``) and its roll
  (``foot_angle``) beside the link dimensions; without them the best fit missed by 46 % (the 3-PRPaR's
  translational column needs a foot coupling odd in the leg's tilt, derived and checked below).
  Measured: worst 2.7 % (FEA-corrected closed forms), FEA-confirmed targets within 7.3 % of the
  paper; every fitted value inside the file's bounds.  5 % is the issue's criterion; the margin
  (2.7 against 5) covers the start-point correction's dependence on the coarse 8 mm FEA.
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
        assert e.ranges["max"][0] > {"Q1": 1.3, "Q2": 1.05}[p] * paper, (p, e.ranges["max"], paper)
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
def test_table1_all_twelve_within_5_percent(table1_fit):
    y = np.array([t.value for t in table1_fit.cal.targets])
    assert np.max(np.abs(table1_fit.fit.predicted / y - 1)) < 0.05
    assert np.max(np.abs(table1_fit.confirmation.predicted / y - 1)) < 0.10   # the FEA-confirmed model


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


def test_orthoglide_translational_column_needs_a_foot_coupling_odd_in_the_leg_tilt():
    """Why the foot's axis inclination is free in the bundled calibration (README "Which number Table I
    lists").  Reference: a derivation, not linkfea's VJM.  A rotation-rigid Orthoglide under the diagonal
    reading: a force F is carried by the legs' axial forces f = U⁻ᵀF (rows of U: the unit leg directions
    u_i from linkfea's inverse kinematics), each chain yields c(u) = uᵀ C_chain u along its leg, so
    C_xx(Q) = c(θ) · tr(U⁻¹U⁻ᵀ)/3 with θ the leg's tilt from its actuator.  With the foot's beam along
    the actuator, c(θ) = c0 + k sin²θ (actuator, leg axial, the foot's tt block: even in θ); the leg
    tilts the other way at Q1 and Q2 (d_y = d_z = s), and the paper's 3-PRPaR ratios need
    k = 6.8 c0 from Q1 but 2.6 c0 from Q2 (asserted: the two differ by > 2×).  With a term odd in θ,
    c = c0 + k sin²θ + b sinθ cosθ, both are met with b ≠ 0 and k > 0 (solved exactly), and an odd term
    in the foot's uᵀFu exists only when the foot's axis is inclined to the actuator (asserted with the
    closed-form foot: the odd part is 0 to round-off for every roll, non-zero once tilted)."""
    from linkfea.assemble.manipulators.orthoglide import Orthoglide
    from linkfea.calibrate.closedform import link_compliance
    from linkfea.calibrate.model import foot_frame

    post = TABLE["postures"]
    v = TABLE["values"]["orthoglide"]
    ik = Orthoglide.example().inverse_kinematics(np.array([post["Q0"], post["Q1"], post["Q2"]]))
    s2, sc, need = [], [], []
    for j, q in ((1, "Q1"), (2, "Q2")):
        U = ik.leg_directions[j]
        Ui = np.linalg.inv(U)
        a = np.trace(Ui @ Ui.T) / 3.0
        u = U[0]                                   # chain x in machine = chain axes
        assert u[1] == pytest.approx(u[2], rel=1e-12)   # tilt along (0, 1, 1)/√2 at the diagonal postures
        s = np.sign(u[1]) * np.sqrt(1.0 - u[0] ** 2)
        s2.append(s * s)
        sc.append(s * u[0])
        need.append(v[q]["translational"] / v["Q0"]["translational"] / a - 1.0)
    assert sc[0] * sc[1] < 0                       # the tilt flips sign between Q1 and Q2
    k_even = np.array(need) / np.array(s2)
    assert k_even[0] / k_even[1] > 2.0, k_even
    k, b = np.linalg.solve(np.array([s2, sc]).T, need)
    assert k > 0 and abs(b) > 0.5, (k, b)

    C = link_compliance("orthoglide_foot", dict(length=110.0, base_thickness=10.0, web_thickness=14.0,
                                                web_root_height=40.0, web_tip_height=28.0), 7e4, 0.33)
    th = np.radians(25.0)
    up, dn = (np.array([np.cos(th), g * np.sin(th) / np.sqrt(2), g * np.sin(th) / np.sqrt(2)]) for g in (1, -1))

    def odd(F):
        T = F @ C[:3, :3] @ F.T                     # the foot's tt block in chain axes
        return (up @ T @ up - dn @ T @ dn) / (up @ T @ up)

    FF = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    for roll in (0.0, 0.7, -1.3):
        assert abs(odd(foot_frame(FF, angle=roll))) < 1e-12
    assert abs(odd(foot_frame(FF, tilt_z=0.4))) > 0.1
