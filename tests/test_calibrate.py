"""``linkfea calibrate``: synthetic recovery, identifiability, the closed forms, bad input.

References and tolerances
-------------------------
* Synthetic recovery: the test chooses the parameters, simulates the targets with the same forward
  model plus seeded Gaussian noise of a stated size (1 % relative, 1σ) and fits.  Each identifiable
  parameter must lie within 3σ of its fitted value (σ from the covariance of the stated noise):
  with ~5 parameters a 3σ miss has probability ~1 % — the check can fail, and a wrong covariance
  scaling (e.g. ten times too small) fails it.  The deliberately non-identifiable pair (the PUU
  limb's ``bar_width`` and ``area_factor``, which the closed-form limb only sees as their product,
  its width) must be flagged, and the determined combination must be their product
  (equal exponents in the right singular vector).
* The closed forms: the rectangle against the textbook eq. 13 (Euler-Bernoulli) terms plus the
  Timoshenko shear term ``L/(k G A)``, to 1e-12 (the same formulas); the tapered web against
  ``scipy.integrate.quad`` of the bending compliance ``∫ x²/(E I(x)) dx`` to 1 % (16 midpoint
  segments, error O(N⁻²) ≈ 0.3 % on the bundled taper).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from linkfea.calibrate import Model, closedform, fit, load_calibration
from linkfea.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "pipelines" / "orthoglide.toml"

TRUE = {"K_act": 5.0e3, "bar_height": 14.0, "tool_offset": 60.0, "web_thickness": 16.0,
        "limb_width": 9.0, "area_factor": 2.5}

FREE = """
[[free]]
name = "K_act"
paths = ["manipulators.puu.actuator_stiffness", "manipulators.orthoglide.actuator_stiffness"]
bounds = [1e3, 1e5]
[[free]]
name = "bar_height"
path = "links.parallelogram_bar.link.bar_height"
bounds = [4.0, 40.0]
[[free]]
name = "tool_offset"
paths = ["manipulators.puu.geometry.tool_offset.0", "manipulators.orthoglide.geometry.tool_offset.0"]
bounds = [5.0, 120.0]
[[free]]
name = "web_thickness"
path = "links.foot.link.web_thickness"
bounds = [5.0, 60.0]
[[free]]
name = "limb_width"
path = "links.puu_limb.link.bar_width"
bounds = [3.0, 40.0]
[[free]]
name = "area_factor"
path = "links.puu_limb.link.area_factor"
bounds = [1.0, 4.0]
"""


def _targets(values=None, sigma_rel=0.01):
    rows = []
    k = 0
    for m in ("puu", "orthoglide"):
        for p in ("Q0", "Q1", "Q2"):
            for b in ("translational", "rotational"):
                for s in ("diagonal", "max"):
                    v = 1.0 if values is None else values[k]
                    rows.append(f'[[targets]]\nmanipulator = "{m}"\nposture = "{p}"\nblock = "{b}"\n'
                                f'statistic = "{s}"\nvalue = {v!r}\nsigma_rel = {sigma_rel}\n')
                    k += 1
    return "\n".join(rows)


def _write(tmp_path, body, name="cal.toml"):
    f = tmp_path / name
    f.write_text(f'[calibration]\nname = "syn"\nstudy = "{STUDY.as_posix()}"\n' + body, encoding="utf-8")
    return f


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("syn")
    cal0 = load_calibration(_write(tmp, "[fit]\nstarts = 3\nseed = 1\n" + FREE + _targets()))
    truth = np.array([TRUE[f.name] for f in cal0.free])
    clean = Model(cal0).predict(truth).values
    rng = np.random.default_rng(20261217)
    noisy = clean * np.exp(0.01 * rng.standard_normal(clean.size))  # 1 % relative noise, 1 sigma
    cal = load_calibration(_write(tmp, "[fit]\nstarts = 3\nseed = 1\n" + FREE + _targets(noisy.tolist())))
    return cal, truth, fit(Model(cal))


def test_synthetic_recovery_within_three_sigma(synthetic):
    cal, truth, res = synthetic
    names = list(res.names)
    ident = dict(zip(names, res.ident.identifiable))
    for n in ("K_act", "bar_height", "tool_offset", "web_thickness"):
        assert ident[n], f"{n} should be identifiable"
        i = names.index(n)
        z = (math.log(res.x[i]) - math.log(truth[i])) / res.ident.sigma_u[i]
        assert abs(z) < 3.0, f"{n}: fitted {res.x[i]:.5g}, true {truth[i]:.5g}, {z:.2f} sigma"
        assert res.low95[i] < res.x[i] < res.high95[i]
    # the noise is what the uncertainties say: chi2/dof near 1 (24 targets, 5 determined: dof 19;
    # 0.3..2.0 holds with probability > 99 %)
    assert 0.3 < res.chi2_red < 2.0


def test_product_only_is_flagged(synthetic):
    cal, truth, res = synthetic
    names = list(res.names)
    ia, ib = names.index("limb_width"), names.index("area_factor")
    assert not res.ident.identifiable[ia] and not res.ident.identifiable[ib]
    assert np.isnan(res.low95[ia]) and np.isnan(res.high95[ib])
    und = ~res.ident.determined
    assert und.sum() == 1
    v = res.ident.vectors[:, und][:, 0]
    # the undetermined direction is the ratio limb_width / area_factor: +1, -1, nothing else
    assert abs(abs(v[ia]) - 1 / math.sqrt(2)) < 1e-3 and abs(v[ia] + v[ib]) < 1e-3
    # ... so their product is recovered within 3 sigma of the determined combination
    prod = math.log(res.x[ia] * res.x[ib])
    e = np.zeros(len(names)); e[ia] = e[ib] = 1.0
    sig = math.sqrt(e @ res.ident.covariance @ e)
    assert abs(prod - math.log(truth[ia] * truth[ib])) < 3 * sig


def test_rectangle_against_eq13_plus_shear():
    L, b, h, E, nu = 300.0, 20.0, 10.0, 7e4, 0.33
    C = closedform.link_compliance("box", {"length": L, "width": b, "height": h}, E, nu)
    G = E / (2 * (1 + nu))
    k = 10 * (1 + nu) / (12 + 11 * nu)
    Iy, Iz, A = b * h**3 / 12, h * b**3 / 12, b * h
    assert C[0, 0] == pytest.approx(L / (E * A), rel=1e-12)
    assert C[1, 1] == pytest.approx(L**3 / (3 * E * Iz) + L / (k * G * A), rel=1e-12)
    assert C[2, 2] == pytest.approx(L**3 / (3 * E * Iy) + L / (k * G * A), rel=1e-12)
    assert C[1, 5] == pytest.approx(L**2 / (2 * E * Iz), rel=1e-12)
    assert C[2, 4] == pytest.approx(-(L**2) / (2 * E * Iy), rel=1e-12)
    assert C[4, 4] == pytest.approx(L / (E * Iy), rel=1e-12)


def test_tapered_web_against_quadrature():
    from scipy.integrate import quad

    p = {"length": 110.0, "base_thickness": 10.0, "web_thickness": 20.0, "web_root_height": 56.0,
         "web_tip_height": 24.0}
    E, nu = 7e4, 0.33
    C = closedform.link_compliance("orthoglide_foot", p, E, nu)
    x0 = -100.0

    def h(x):
        return 56.0 + (x - x0) / (0.0 - x0) * (24.0 - 56.0)

    ref = quad(lambda x: x * x / (E * 20.0 * h(x) ** 3 / 12), x0, 0.0)[0]  # bending about y: dz under Fz
    assert C[4, 4] == pytest.approx(quad(lambda x: 1 / (E * 20.0 * h(x) ** 3 / 12), x0, 0.0)[0], rel=1e-2)
    shear = quad(lambda x: 1 / (10 * (1 + nu) / (12 + 11 * nu) * E / (2 * (1 + nu)) * 20.0 * h(x)), x0, 0.0)[0]
    assert C[2, 2] == pytest.approx(ref + shear, rel=1e-2)


def test_correction_congruence_keeps_spd():
    A = closedform.link_compliance("box", {"length": 300.0, "width": 20.0, "height": 10.0}, 7e4, 0.33)
    B = closedform.link_compliance("box", {"length": 300.0, "width": 18.0, "height": 11.0}, 7e4, 0.33) * 1.2
    S = closedform.correction(A, B)
    assert np.allclose(S @ A @ S.T, B, rtol=1e-9, atol=1e-12 * np.abs(B).max())
    A2 = closedform.link_compliance("box", {"length": 300.0, "width": 30.0, "height": 5.0}, 7e4, 0.33)
    assert np.linalg.eigvalsh(S @ A2 @ S.T).min() > 0


# ----------------------------------------------------------------------------- bad input

ONE_FREE = '[[free]]\npath = "manipulators.puu.actuator_stiffness"\nbounds = [1e3, 1e5]\n'
ONE_TARGET = ('[[targets]]\nmanipulator = "puu"\nposture = "Q0"\nblock = "translational"\n'
              'value = 2.78e-4\ndigits = 3\n')


@pytest.mark.parametrize("body, field, words", [
    (ONE_FREE + ONE_TARGET.replace('"Q0"', '"Q9"'), "targets[0].posture", "valid postures: Q0, Q1, Q2"),
    (ONE_FREE.replace("actuator_stiffness", "actuator_stifness") + ONE_TARGET, "free[0].path",
     "valid paths: links.foot.link.length"),
    (ONE_FREE.replace("[1e3, 1e5]", "[1e5, 1e3]") + ONE_TARGET, "free[0].bounds", "low must be < high"),
    (ONE_FREE + ONE_TARGET.replace("digits = 3\n", ""), "targets[0]", "no uncertainty"),
], ids=["posture", "path", "bounds", "uncertainty"])
def test_bad_input_one_line_exit_2(tmp_path, capsys, body, field, words):
    from linkfea.cli import main

    f = _write(tmp_path, body)
    out = tmp_path / "out"
    with pytest.raises(InputError):
        load_calibration(f)
    code = main(["calibrate", str(f), "--out", str(out), "--no-fea"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith(f"error: {f}: {field}: ") and words in err[0], err
    assert not out.exists()


def test_cli_writes_reports(tmp_path, capsys):
    """``linkfea calibrate --no-fea`` on a two-parameter problem: exit 0, the three reports, the JSON's
    numbers are the fit's (K_act recovered from targets simulated at 5e3 N/mm without noise, to 1e-6)."""
    import json

    from linkfea.cli import main

    free = ('[[free]]\nname = "K_act"\npaths = ["manipulators.puu.actuator_stiffness", '
            '"manipulators.orthoglide.actuator_stiffness"]\nbounds = [1e3, 1e5]\n'
            '[[free]]\nname = "bar_height"\npath = "links.parallelogram_bar.link.bar_height"\nbounds = [4.0, 40.0]\n')
    cal0 = load_calibration(_write(tmp_path, "[fit]\nstarts = 1\n" + free + _targets()))
    y = Model(cal0).predict([5e3, 14.0]).values
    f = _write(tmp_path, "[fit]\nstarts = 2\n" + free + _targets(y.tolist()), name="cli.toml")
    out = tmp_path / "out"
    assert main(["calibrate", str(f), "--out", str(out), "--no-fea", "-q"]) == 0
    assert {p.name for p in out.iterdir()} >= {"report.md", "report.html", "results.json", "convergence.png"}
    doc = json.loads((out / "results.json").read_text())
    k = doc["fit"]["parameters"]["K_act"]
    assert k["identifiable"] and k["value"] == pytest.approx(5e3, rel=1e-6)
    assert k["low95"] < k["value"] < k["high95"]
    md = (out / "report.md").read_text()
    assert "Which reading?" in md and "Singular values" in md


def test_foot_angle_is_a_turn_of_the_foot_frame(tmp_path):
    """The virtual ``foot_angle`` path: angle a gives the same C_m as the study with foot_frame @ R_x(a)
    written out (independently, through linkfea.assemble.manipulators.build), to 1e-12."""
    from linkfea.assemble.manipulators import build
    from linkfea.assemble.workspace import evaluate_fast
    from linkfea.conventions import rotation_matrix

    body = ('[[free]]\npath = "manipulators.puu.geometry.foot_angle"\nscale = "linear"\nbounds = [-3.2, 3.2]\n'
            + ONE_TARGET)
    cal = load_calibration(_write(tmp_path, body))
    m = Model(cal)
    C, links = m.compliances([0.7])
    FF = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    ref = build("puu", foot_compliance=links["foot"], leg_compliance=links["puu_limb"], actuator_stiffness=4e3,
                geometry={"foot_frame": FF @ rotation_matrix([1, 0, 0], 0.7)})
    Cr = evaluate_fast(ref, np.zeros((1, 3)), engine="numpy").C[0]
    assert np.allclose(C["puu"]["Q0"], Cr, rtol=1e-12, atol=1e-12 * np.abs(Cr).max())
    C0, _ = m.compliances([0.0])
    assert not np.allclose(C0["puu"]["Q0"], Cr, rtol=1e-6, atol=0)


# ---- joint mounting compliances ------------------------------------------------------------------
# Reference (derived by hand, independent of the code): at Q0 the 3-PUU's legs lie along their
# actuators and each U-joint chain resists only the force along its leg and the couple about it
# (its four joint axes span the other twists), so C_m[rx, Mx] and C_m[dx, Fx] are chain x's series
# compliances for those two wrenches.  A diagonal spring at the leg's first joint (foot frame x = the
# chain's x at Q0, origin at the joint centre, on the leg's axis) adds exactly its rx to C_m[rx, Mx]
# and its dx to C_m[dx, Fx]; by the 120° symmetry the diagonal mean of each block rises by the same
# amount.  Tolerance 1e-9 relative to the added value (round-off of a 6x6 inversion chain).
MOUNT = """
[[free]]
name = "j1_rx"
path = "manipulators.puu.mounting.joint1.rx"
bounds = [1e-10, 1e-5]
start = 1e-7
[[free]]
name = "j1_dx"
path = "manipulators.puu.mounting.joint1.dx"
bounds = [1e-7, 1e-3]
start = 1e-5
[[targets]]
manipulator = "puu"
posture = "Q0"
block = "rotational"
value = 2e-6
sigma_rel = 0.01
[[targets]]
manipulator = "puu"
posture = "Q0"
block = "translational"
value = 3e-4
sigma_rel = 0.01
"""


def test_joint1_mounting_adds_in_series_at_q0(tmp_path):
    cal = load_calibration(_write(tmp_path, MOUNT))
    m = Model(cal)
    tiny = np.array([1e-10, 1e-7])  # the bounds' floor: effectively rigid
    base = m.predict(tiny).values
    got = m.predict([1e-7, 1e-5]).values - base
    assert got[0] == pytest.approx(1e-7 - 1e-10, rel=1e-9)
    assert got[1] == pytest.approx(1e-5 - 1e-7, rel=1e-9)


def test_mounting_paths_listed_and_zero_by_default(tmp_path):
    from linkfea.calibrate.calfile import free_paths

    cal = load_calibration(_write(tmp_path, MOUNT))
    paths = free_paths(cal.document, cal.study)
    for where in ("joint1", "joint2", "foot_base"):
        for c in ("dx", "rz"):
            p = f"manipulators.orthoglide.mounting.{where}.{c}"
            assert p in paths
    assert cal.document["manipulators"]["puu"]["mounting"]["joint2"]["ry"] == 0.0


def test_mounting_without_start_is_refused(tmp_path):
    body = MOUNT.replace("start = 1e-7\n", "", 1)
    with pytest.raises(InputError, match="start must lie within bounds"):
        load_calibration(_write(tmp_path, body))
