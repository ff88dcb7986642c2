"""Tests of the study assembly stage (linkfea.assemble.study): JSON-ready results from a study dict
and explicit link compliances, physics checks on the records, and one-line errors for bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from linkfea.assemble.manipulators import Orthoglide, PUU
from linkfea.assemble.study import build_manipulator, run_study
from linkfea.errors import InputError, KinematicsError, SingularityWarning

FOOT = np.diag([2e-5, 7e-5, 3e-5, 4e-7, 9e-7, 6e-7])
BAR = Orthoglide.example().leg_compliance
LIMB = PUU.example().leg_compliance


def _study(**over):
    st = {
        "manipulators": {
            "prpar": {"type": "orthoglide", "foot": "foot", "leg": "bar", "actuator_stiffness": 1e4,
                      "parallelogram": "numeric"},
            "puu": {"type": "puu", "foot": "foot", "leg": "limb", "actuator_stiffness": 1e4},
            "delta": {"type": "delta", "foot": "arm", "leg": "forearm"},
        },
        "postures": {"Q0": [0.0, 0.0, 0.0], "Q1": [-73.65] * 3, "Q2": [126.35] * 3},
        "workspace": {"diagonal": {"start": -73.65, "stop": 126.35, "points": 5},
                      "slice": {"axis": "z", "value": 0.0, "range": [-100.0, 100.0], "points": 4}},
        "load": {"wrench": [10.0, -5.0, 20.0, 300.0, 0.0, -100.0]},
    }
    st.update(over)
    return st


def _links():
    from linkfea.assemble.manipulators import Delta
    d = Delta.example()
    return {"foot": {"beam": FOOT, "fea": FOOT * 1.1}, "bar": {"beam": BAR, "fea": BAR * 1.2},
            "limb": {"explicit": LIMB}, "arm": {"beam": d.foot_compliance}, "forearm": {"beam": d.leg_compliance}}


def test_run_study_json_and_physics():
    out = run_study(_study(), _links())
    s = json.dumps(out, allow_nan=False)           # strict JSON
    assert len(s) > 1000
    res = out["results"]
    assert sorted(res) == ["delta", "prpar", "puu"]
    assert sorted(res["prpar"]) == ["beam", "fea"]                 # both links have both models
    assert sorted(res["puu"]) == ["beam", "fea"]                   # an explicit link serves every model
    assert sorted(res["delta"]) == ["beam"]
    w = np.array(_study()["load"]["wrench"])
    for man, per in res.items():
        for lm, postures in per.items():
            assert sorted(postures) == ["Q0", "Q1", "Q2"]
            for name, r in postures.items():
                K, C = np.array(r["K"]), np.array(r["C"])
                assert r["rank"] == 6 and not r["singular"]
                # C is the inverse of K (length-scaled identity check, 1e-8: cond <~ 1e5)
                D = np.array([1, 1, 1, 300, 300, 300.0])
                I = (C / np.outer(D, D)) @ (K * np.outer(D, D))
                assert np.abs(I - np.eye(6)).max() < 1e-8
                # the largest principal compliance is the largest eigenvalue of C_tt
                assert np.isclose(r["max_translational"], np.linalg.eigvalsh(C[:3, :3])[-1], rtol=1e-10)
                # deflection = C w, and the chains' wrenches balance the load (equilibrium)
                assert np.allclose(r["deflection"], C @ w, rtol=1e-10, atol=1e-18)
                tot = np.sum([c["wrench"] for c in r["chains"]], axis=0)
                assert np.abs(tot - w).max() < 1e-8 * np.abs(w).max()
                assert "act:q" in r["chains"][0]["spring_deflections"]
    maps = out["maps"]["prpar"]["beam"]
    assert len(maps["diagonal"]["translational"]) == 5
    assert np.array(maps["slice"]["points"]).shape == (4, 4, 3)


def test_q0_translational_compliance_same_for_puu_and_prpar():
    """Equal actuator, foot and axial leg path at Q0 (the limb = two bars side by side): equal
    translational compliances, here with a limb compliance built as the bar's with C11 halved."""
    limb = BAR.copy()
    limb[0, 0] /= 2
    links = {"foot": {"beam": FOOT}, "bar": {"beam": BAR}, "limb": {"beam": limb}}
    st = _study()
    del st["manipulators"]["delta"]
    r = run_study(st, links, maps=False)["results"]
    a = r["puu"]["beam"]["Q0"]["principal"]["translational"]
    b = r["prpar"]["beam"]["Q0"]["principal"]["translational"]
    assert np.allclose(a, b, rtol=1e-10)
    # and the 3-PUU is rotationally much softer (no parallelogram): several times at every posture
    for q in ("Q0", "Q1", "Q2"):
        assert r["puu"]["beam"][q]["max_rotational"] > 3 * r["prpar"]["beam"][q]["max_rotational"]


def test_singular_posture_recorded_with_warning():
    t = -310.25 / np.sqrt(6)
    st = _study(postures={"S": [t, t, t]})
    st["manipulators"] = {"puu": st["manipulators"]["puu"]}
    with pytest.warns(SingularityWarning):
        r = run_study(st, _links(), maps=False)["results"]["puu"]["beam"]["S"]
    assert r["singular"] and r["rank"] == 5 and r["condition"] is None
    assert r["warnings"] and "rank" in r["warnings"][0]
    assert np.all(np.isfinite(np.array(r["C"])))


def test_posture_outside_workspace_names_posture_and_chain():
    st = _study(postures={"Q0": [0, 0, 0], "far": [0.0, 0.0, 900.0]})
    with pytest.raises(KinematicsError) as ei:
        run_study(st, _links(), source="study.toml", maps=False)
    msg = str(ei.value)
    assert "study.toml" in msg and "far" in msg and "chain" in msg and "\n" not in msg


@pytest.mark.parametrize("mutate, match", [
    (lambda s: s["manipulators"]["puu"].update(type="hexapod"), r"unknown manipulator type 'hexapod'"),
    (lambda s: s["manipulators"]["puu"].update(leg="nolink"), r"'nolink': unknown link"),
    (lambda s: s["manipulators"]["puu"].update(actuator_stiffness=-5.0), r"actuator_stiffness.*> 0"),
    (lambda s: s["manipulators"]["puu"].update(colour="red"), r"unknown key 'colour'"),
    (lambda s: s["manipulators"]["prpar"].update(geometry={"leg_lenght": 300.0}),
     r"manipulators\.prpar\.geometry\.leg_lenght"),
    (lambda s: s["manipulators"]["prpar"].update(parallelogram="exact"), r"'exact'"),
    (lambda s: s["postures"].update(Q3=[1.0, 2.0]), r"postures\.Q3"),
    (lambda s: s["load"].update(wrench=[1.0, 2.0]), r"load\.wrench"),
    (lambda s: s["workspace"].update(cube={}), r"unknown map 'cube'"),
], ids=["type", "link", "k_act", "key", "geometry", "parallelogram", "posture", "wrench", "map"])
def test_bad_input_one_line_input_error(mutate, match):
    st = _study()
    mutate(st)
    with pytest.raises(InputError, match=match) as ei:
        run_study(st, _links(), source="study.toml")
    assert "\n" not in str(ei.value) and str(ei.value).startswith("study.toml")


@pytest.mark.parametrize("bad, match", [
    (np.eye(5), "6x6"), (-np.eye(6), "positive definite"), (np.eye(6) + np.eye(6, k=1) * 0.5, "symmetric"),
], ids=["shape", "not-pd", "asymmetric"])
def test_bad_explicit_link_compliance(bad, match):
    with pytest.raises(InputError, match=match) as ei:
        build_manipulator("m", {"type": "puu", "foot": "f", "leg": "l"}, {"foot": bad, "leg": LIMB},
                          source="s.toml")
    assert "manipulators.m.foot_compliance" in str(ei.value)
