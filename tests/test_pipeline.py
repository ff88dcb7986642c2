"""Tests of the study pipeline (linkfea.pipeline): bad input, physics of the assembled machines,
and the bundled quick study end to end.

Physics references (not the code's own output):

* Q0 equality.  At the isotropic posture Q0 every leg is parallel to its actuator and passes
  through the platform point, so a force along x goes axially through chain x alone: actuator,
  foot, leg.  The other chains' legs are perpendicular to it and swing freely about their
  joints, so they add no stiffness along x.  In both machines the path is the same except for
  the leg: the 3-PUU limb (one bar, doubled area: C_limb,xx) vs the parallelogram (two bars in
  parallel: C_bar,xx / 2).  Hence C_m,xx = 1/K_act + C_foot,aa + {C_limb,xx | C_bar,xx / 2}.
  When the links have force-rotation couplings (FEA links do), the rotations they cause are
  free in the 3-PUU (U joints) but partly constrained in the 3-PRPaR, which can only LOWER the
  PRPaR's compliance by at most the Schur complement c = a'C_tr C_rr^-1 C_rt a of each link
  (complementary energy bound); the tolerance of the FEA test is the sum of these terms.
* Rotational compliance: a 3-PUU chain resists platform rotation only through its limb's
  bending (U joints), a 3-PRPaR chain through axial forces in the parallelogram's bars on the
  lever d; with a nearly rigid foot the ratio PUU/PRPaR is large (the paper finds ~10 with its
  links); a compliant foot in series, common to both machines, reduces it.
"""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

import closed_form as cf
from linkfea import pipeline
from linkfea.errors import InputError, KinematicsError

ROOT = Path(__file__).resolve().parents[1]
TABLE = (ROOT / "data/reference/table1.toml").as_posix()
E_AL, NU_AL = 70e3, 0.33
L_LEG = 310.25  # mm, the bundled machines' leg length (H3b default), = joint-centre distance
K_ACT = 4.0e3  # N/mm


def bar(L, width, height, E=E_AL, nu=NU_AL):
    """Closed-form Timoshenko cantilever of a rectangular bar (tests/closed_form.py)."""
    s = cf.rectangle(width, height, nu)
    return cf.cantilever_compliance(L, E, E / (2 * (1 + nu)), s.A, s.Iy, s.Iz, s.J, s.ky, s.kz)


def mat(C):
    return "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in row) + "]" for row in C) + "]"


C_BAR = bar(L_LEG, 12.0, 16.0)
C_LIMB = bar(L_LEG, 24.0, 16.0)  # doubled cross-section along the joint axis: exactly half the axial
C_STIFF_FOOT = np.diag([1e-9, 1e-9, 1e-9, 1e-12, 1e-12, 1e-12])
C_FOOT = bar(110.0, 8.0, 40.0)  # a plain-web foot as a beam


def explicit_study(tmp_path, *, foot=C_FOOT, extra="", postures=None, name="explicit"):
    postures = postures or {"Q0": [0.0, 0.0, 0.0], "Q1": [-73.65] * 3, "Q2": [126.35] * 3}
    ptxt = "\n".join(f"{k} = {list(v)}" for k, v in postures.items())
    text = textwrap.dedent(f"""
        [study]
        name = "{name}"
        [links.foot]
        compliance = {mat(foot)}
        [links.bar]
        compliance = {mat(C_BAR)}
        [links.limb]
        compliance = {mat(C_LIMB)}
        [manipulators.puu]
        type = "puu"
        foot = "foot"
        leg = "limb"
        actuator_stiffness = {K_ACT}
        [manipulators.ortho]
        type = "orthoglide"
        foot = "foot"
        leg = "bar"
        actuator_stiffness = {K_ACT}
        [postures]
        {ptxt}
        [reference]
        table = "{TABLE}"
        [outputs]
        plots = false
        """) + extra
    f = tmp_path / f"{name}.toml"
    f.write_text(text)
    return f


# ----------------------------------------------------------------------------- bad input

GOOD = {
    "study": '[study]\nname = "bad"\n',
    "links": f'[links.foot]\ncompliance = {mat(C_FOOT)}\n[links.bar]\ncompliance = {mat(C_BAR)}\n',
    "manip": '[manipulators.m]\ntype = "orthoglide"\nfoot = "foot"\nleg = "bar"\n',
    "postures": "[postures]\nQ0 = [0.0, 0.0, 0.0]\n",
}

BAD = [
    # (id, section to replace, replacement, field named, words the message must contain)
    ("unknown-link", "manip", '[manipulators.m]\ntype = "orthoglide"\nfoot = "fooot"\nleg = "bar"\n',
     "manipulators.m.foot", ["'fooot'", "bar", "foot"]),
    ("unknown-type", "manip", '[manipulators.m]\ntype = "hexapod"\nfoot = "foot"\nleg = "bar"\n',
     "manipulators.m.type", ["'hexapod'", "puu", "orthoglide", "delta"]),
    ("unknown-link-model", "links",
     f'[links.foot]\ncompliance = {mat(C_FOOT)}\nmodels = ["fem"]\n[links.bar]\ncompliance = {mat(C_BAR)}\n',
     "links.foot.models", ["'fem'", "explicit"]),
    ("model-not-for-explicit", "links",
     f'[links.foot]\ncompliance = {mat(C_FOOT)}\nmodels = ["fea"]\n[links.bar]\ncompliance = {mat(C_BAR)}\n',
     "links.foot.models", ["'fea'", "explicit"]),
    ("unknown-posture", "manip",
     '[manipulators.m]\ntype = "orthoglide"\nfoot = "foot"\nleg = "bar"\npostures = ["Q7"]\n',
     "manipulators.m.postures", ["'Q7'", "Q0"]),
    ("posture-not-3", "postures", "[postures]\nQ0 = [0.0, 0.0]\n", "postures.Q0", ["[0.0, 0.0]", "three"]),
    ("not-spd", "links",
     f'[links.foot]\ncompliance = {mat(-C_FOOT)}\n[links.bar]\ncompliance = {mat(C_BAR)}\n',
     "links.foot.compliance", ["positive definite"]),
    ("missing-geometry", "links",
     f'[links.foot]\ngeometry = "nowhere.toml"\n[links.bar]\ncompliance = {mat(C_BAR)}\n',
     "links.foot.geometry", ["'nowhere.toml'", "not found"]),
    ("unknown-section", "study", '[study]\nname = "bad"\n[sudy]\nx = 1\n', "sudy", ["'sudy'", "manipulators"]),
    ("bad-parallelogram", "manip",
     '[manipulators.m]\ntype = "orthoglide"\nfoot = "foot"\nleg = "bar"\nparallelogram = "magic"\n',
     "manipulators.m.parallelogram", ["'magic'", "numeric", "analytic"]),
    ("bad-geometry-key", "manip",
     '[manipulators.m]\ntype = "orthoglide"\nfoot = "foot"\nleg = "bar"\n[manipulators.m.geometry]\nlegg = 1.0\n',
     "manipulators.m.geometry.legg", ["'legg'", "leg_length"]),
]


@pytest.mark.parametrize("case, section, text, fld, words", BAD, ids=[b[0] for b in BAD])
def test_bad_study_one_line_and_no_output(tmp_path, case, section, text, fld, words):
    parts = dict(GOOD)
    parts[section] = text
    f = tmp_path / "bad.toml"
    f.write_text("".join(parts.values()))
    out = tmp_path / "out"
    with pytest.raises(InputError) as ei:
        pipeline.run(f, out)
    msg = str(ei.value)
    assert "\n" not in msg
    assert msg.startswith(str(f)), msg  # names the file
    assert f"{fld}:" in msg, msg  # names the field
    for w in words:  # the value and the valid choices
        assert w in msg, (w, msg)
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad.toml"]  # no temporary leftovers


def test_posture_outside_workspace_leaves_no_output(tmp_path):
    # chain x: transverse distance sqrt(400² + 0²) = 400 mm > leg length 310.25 mm: unreachable
    f = explicit_study(tmp_path, postures={"Q0": [0.0, 0.0, 0.0], "far": [0.0, 400.0, 0.0]})
    out = tmp_path / "out"
    with pytest.raises(KinematicsError) as ei:
        pipeline.run(f, out)
    msg = str(ei.value)
    assert "far" in msg or "400" in msg, msg
    assert str(f) in msg and "\n" not in msg
    assert not out.exists()


# ----------------------------------------------------------------------------- physics, explicit links


def test_q0_equal_translational_compliance_and_hand_value(tmp_path):
    f = explicit_study(tmp_path)
    res = pipeline.run(f, tmp_path / "out").result
    a = res.assembly["puu"]["explicit"]["Q0"]
    b = res.assembly["ortho"]["explicit"]["Q0"]
    # hand derivation (module docstring): closed-form links are diagonal in translation/rotation
    # except the bending couplings, which the U joints / parallelogram joints release at Q0, and the
    # limb's axial compliance is exactly half the bar's (double area)
    assert C_LIMB[0, 0] == pytest.approx(C_BAR[0, 0] / 2, rel=1e-12)
    hand = 1 / K_ACT + C_FOOT[0, 0] + C_BAR[0, 0] / 2
    # round-off and the rank-aware solves of the assembly: 1e-6 relative
    assert np.allclose(a.principal.translational, hand, rtol=1e-6)
    assert np.allclose(b.principal.translational, hand, rtol=1e-6)
    # the 120° symmetry about (1,1,1): C_tt isotropic at Q0
    assert np.allclose(a.C[:3, :3], hand * np.eye(3), rtol=1e-6, atol=1e-6 * hand)


def test_rotational_ratio_large_with_stiff_foot(tmp_path):
    f = explicit_study(tmp_path, foot=C_STIFF_FOOT, name="stiff")
    res = pipeline.run(f, tmp_path / "out").result
    ratios = {r.posture: r.ratio for r in res.ratios}
    assert set(ratios) == {"Q0", "Q1", "Q2"}
    # limb bending vs parallelogram bar axial on the lever d = 80 mm: an order of magnitude at least
    # (the paper: ~10 with its FEA links)
    assert all(r > 10 for r in ratios.values()), ratios
    # outputs are complete: Table I rows for both machines at the three postures, both quantities
    assert {(r.manipulator, r.posture, r.quantity) for r in res.reference_rows} == {
        (m, p, q) for m in ("puu", "ortho") for p in ("Q0", "Q1", "Q2") for q in ("translational", "rotational")}


# ----------------------------------------------------------------------------- the quick study (FEA)


def coupling_bound(C, a) -> float:
    """a' C_tr C_rr^-1 C_rt a: the most a link's rotation constraint can lower its compliance along a."""
    a = np.asarray(a, float)
    return float(a @ C[:3, 3:] @ np.linalg.solve(C[3:, 3:], C[3:, :3]) @ a)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick") / "out"
    run = pipeline.run(ROOT / "pipelines/quick.toml", out)
    return run


@pytest.mark.slow
def test_quick_outputs_exist_and_parse(quick):
    names = {p.name for p in quick.out_dir.iterdir()}
    assert {"report.html", "report.md", "results.json", "provenance.json", "study.toml"} <= names
    doc = json.loads((quick.out_dir / "results.json").read_text())
    assert doc["schema"] == "linkfea.results" and doc["schema_version"] == 2
    for k in ("links", "link_comparisons", "manipulators", "table1", "rotational_ratio", "workspace", "provenance"):
        assert k in doc
    assert set(doc["manipulators"]) == {"puu", "orthoglide", "delta"}
    for m in ("puu", "orthoglide", "delta"):
        assert set(doc["manipulators"][m]["results"]) == {"fea", "beam", "multibeam"}
        for lm in ("fea", "beam", "multibeam"):
            r = doc["manipulators"][m]["results"][lm]
            assert set(r) == {"Q0", "Q1", "Q2"}
            C = np.array(r["Q0"]["compliance"])
            assert np.all(np.linalg.eigvalsh(0.5 * (C + C.T)) > 0)  # SPD away from singularities
    for ln in ("foot", "parallelogram_bar", "puu_limb", "delta_arm", "delta_forearm_bar"):
        assert set(doc["link_comparisons"][ln]) == {"beam", "multibeam"}
        assert doc["links"][ln]["fea"]["provenance"]["cache_key"]
    html = (quick.out_dir / "report.html").read_text()
    assert html.count("data:image/png;base64,") == sum(1 for n in names if n.endswith(".png"))
    from html.parser import HTMLParser

    class Balanced(HTMLParser):  # every opened element is closed in order
        def __init__(self):
            super().__init__()
            self.stack, self.bad = [], 0

        def handle_starttag(self, tag, attrs):
            if tag not in ("meta", "img", "br"):
                self.stack.append(tag)

        def handle_endtag(self, tag):
            if self.stack and self.stack[-1] == tag:
                self.stack.pop()
            else:
                self.bad += 1

    p = Balanced()
    p.feed(html)
    assert p.stack == [] and p.bad == 0
    prov = json.loads((quick.out_dir / "provenance.json").read_text())
    assert set(prov["cache_keys"]) == {"foot", "parallelogram_bar", "puu_limb", "delta_arm", "delta_forearm_bar"}
    assert all(prov["mesh"][ln]["dofs"] > 0 for ln in prov["mesh"])


@pytest.mark.slow
def test_quick_q0_translational_equal(quick):
    res = quick.result
    foot = res.links["foot"]["fea"].compliance
    bar_c = res.links["parallelogram_bar"]["fea"].compliance
    limb = res.links["puu_limb"]["fea"].compliance
    F = np.array(res.study.manipulators["puu"].table["geometry"]["foot_frame"], float)
    a_foot = F.T @ [1.0, 0.0, 0.0]  # the actuator direction in the foot's link frame
    for lm in ("fea",):
        ca = res.assembly["puu"][lm]["Q0"].principal.translational
        cb = res.assembly["orthoglide"][lm]["Q0"].principal.translational
        # tolerance (module docstring): the limb vs half-bar axial difference plus the coupling
        # (Schur) terms of foot, limb and bars, plus 1e-6 relative for round-off
        tol = (abs(limb[0, 0] - bar_c[0, 0] / 2) + coupling_bound(foot, a_foot) + coupling_bound(limb, [1, 0, 0])
               + coupling_bound(bar_c, [1, 0, 0]) / 2 + 1e-6 * ca[-1])
        assert np.all(np.abs(ca - cb) <= tol), (ca, cb, tol)
        # and the tolerance is small against the value itself (the test can fail)
        assert tol < 0.05 * ca[-1]
        # the hand value: 1/K_act + foot along the actuator + leg axial, within the same tolerance
        K = res.study.manipulators["puu"].table["actuator_stiffness"]
        hand = 1 / K + a_foot @ foot[:3, :3] @ a_foot + limb[0, 0]
        assert np.all(np.abs(ca - hand) <= tol + coupling_bound(foot, a_foot)), (ca, hand)
    # beam links: the limb's sliced section is exactly twice the bar's (24x16 vs 12x16 mm), so the
    # axial compliances halve exactly and the two machines agree to round-off (1e-9 relative)
    for lm in ("beam", "multibeam"):
        ca = res.assembly["puu"][lm]["Q0"].principal.translational
        cb = res.assembly["orthoglide"][lm]["Q0"].principal.translational
        assert np.allclose(ca, cb, rtol=1e-9), (lm, ca, cb)


@pytest.mark.slow
def test_quick_prpar_rotationally_stiffer(quick):
    # several times stiffer in rotation at every posture and link model (the paper: ~10); the foot,
    # in series with both kinds of leg, caps the ratio, so "several" = more than 3 here
    assert len(quick.result.ratios) == 9  # 3 link models x 3 postures
    for r in quick.result.ratios:
        assert r.ratio > 3.0, r


@pytest.mark.slow
def test_quick_rerun_served_from_cache(quick, tmp_path):
    again = pipeline.run(ROOT / "pipelines/quick.toml", tmp_path / "again")
    for ln, per in again.result.links.items():
        assert per["fea"].provenance["cached"] is True, ln
        # the same compliance as the first run (cache round trip in full float precision)
        assert np.array_equal(per["fea"].compliance, quick.result.links[ln]["fea"].compliance)


@pytest.mark.slow
def test_quick_on_a_two_worker_cluster_gives_the_same_study(quick, tmp_path):
    """``workers=2``: a real LocalCluster on 127.0.0.1 resolves the links (one task per link, its own cold
    cache, so the workers mesh and solve) and draws the plots.  Against the in-process run: every link
    model's compliance to 1e-7 of its largest entry, the same warnings, the same plot files at the same
    pixel sizes, and the executor in the provenance.  The tolerance is round-off: the workers factorise
    with one native thread, this process with two, and the direct solvers are not bitwise reproducible
    across thread counts; the stiff reference block makes the systems ill-conditioned (the foot's
    relative solver residual is ~7e-7, its measured difference 7.5e-9).  The same mesh is checked
    exactly (its DOFs), so a mesh change, ~1e-3, cannot hide in the tolerance."""
    from matplotlib.image import imread

    two = pipeline.run(ROOT / "pipelines/quick.toml", tmp_path / "two", cache=tmp_path / "cache", workers=2)
    prov = two.result.provenance
    assert prov["executor"]["kind"] == "local" and prov["executor"]["workers"] == 2
    assert prov["executor"]["address"].startswith("tcp://127.0.0.1:")
    assert "executor_start" in prov["timings"]
    assert list(two.result.links) == list(quick.result.links)
    for ln, per in two.result.links.items():
        assert set(per) == set(quick.result.links[ln])
        if "fea" in per:
            assert per["fea"].provenance["cached"] is False, ln  # computed on a worker, not read back
            assert per["fea"].provenance["mesh"]["dofs"] == quick.result.links[ln]["fea"].provenance["mesh"]["dofs"]
        for m, r in per.items():
            ref = quick.result.links[ln][m].compliance
            assert np.max(np.abs(r.compliance - ref)) <= 1e-7 * np.max(np.abs(ref)), (ln, m)
    assert prov["warnings"] == quick.result.provenance["warnings"]
    pngs = sorted(p.name for p in two.out_dir.glob("*.png"))
    assert pngs and pngs == sorted(p.name for p in quick.out_dir.glob("*.png"))
    for name in pngs:
        assert imread(two.out_dir / name).shape == imread(quick.out_dir / name).shape, name
    assert quick.result.provenance["executor"] == {"kind": "none", "workers": 0}


@pytest.mark.slow
def test_automatic_executor_counts_the_fea_links_to_compute(quick, tmp_path):
    """``workers=None`` (the command line's default) starts a cluster only for two or more FEA links the
    cache lacks (:data:`linkfea.pipeline.MIN_PARALLEL_FEA`, from the measurements beside it).  The count
    is the cache's: all five of the quick study after its run, none in an empty cache, and a mesh
    override changes the keys; a study of explicit links has none and runs here, saying why."""
    from linkfea.pipeline.links import fea_to_compute

    st = pipeline.load_study(ROOT / "pipelines/quick.toml")
    n_fea = sum("fea" in e.models for e in st.links.values())
    assert n_fea == 5
    assert fea_to_compute(st) == 0                                   # the quick fixture filled the cache
    assert fea_to_compute(st, cache=tmp_path / "empty") == n_fea
    assert fea_to_compute(st, fea_overrides={"size": 7.5}) == n_fea
    assert fea_to_compute(st, fea_overrides={"estimate": True}) == n_fea  # a ladder of meshes: counted as work
    run = pipeline.run(explicit_study(tmp_path), tmp_path / "out", workers=None)
    ex = run.result.provenance["executor"]
    assert ex["kind"] == "none" and ex["chosen"].startswith("automatic: 0 FEA link(s) to compute"), ex


def test_quick_study_is_the_default_study_coarsened():
    # the quick study tested above must be the bundled default study except for the documented
    # coarse settings (name/title, FEA element size, workspace map resolution)
    d = pipeline.load_study(ROOT / "pipelines/orthoglide.toml").raw
    q = pipeline.load_study(ROOT / "pipelines/quick.toml").raw
    for sec in ("links", "manipulators", "postures", "load", "reference", "outputs"):
        assert q[sec] == d[sec], sec
    assert q["study"]["notes"] == d["study"]["notes"]
    assert {k: v for k, v in q["fea"].items() if k != "size"} == {k: v for k, v in d["fea"].items() if k != "size"}
    for kind in ("diagonal", "slice"):
        assert {k: v for k, v in q["workspace"][kind].items() if k != "points"} == \
            {k: v for k, v in d["workspace"][kind].items() if k != "points"}


def test_posture_named_like_the_table_must_be_the_tables_point(tmp_path):
    # comparing a posture called Q1 with the paper's Q1 is only meaningful at the paper's point
    f = explicit_study(tmp_path, postures={"Q0": [0.0, 0.0, 0.0], "Q1": [-70.0, -73.65, -73.65]})
    with pytest.raises(InputError) as ei:
        pipeline.load_study(f)
    msg = str(ei.value)
    assert "postures.Q1:" in msg and "-70.0" in msg and "-73.65" in msg and "table1.toml" in msg


def test_link_models_must_be_built_for_every_link(tmp_path):
    f = explicit_study(tmp_path, extra=textwrap.dedent("""
        [manipulators.third]
        type = "puu"
        foot = "foot"
        leg = "limb"
        link_models = ["fea"]
        """))
    with pytest.raises(InputError) as ei:
        pipeline.load_study(f)
    msg = str(ei.value)
    assert "manipulators.third.link_models:" in msg and "'fea'" in msg and "explicit" in msg


@pytest.mark.parametrize("overrides, fld", [({"size": -3.0}, "fea.size"), ({"reference": "magic"}, "fea.reference"),
                                            ({"order": 3}, "fea.order")], ids=["size", "reference", "order"])
def test_bad_fea_override_refused_before_any_work(tmp_path, overrides, fld):
    f = explicit_study(tmp_path)
    out = tmp_path / "out"
    with pytest.raises(InputError) as ei:
        pipeline.run(f, out, fea_overrides=overrides)
    assert str(ei.value).startswith(f"command line: {fld}:")
    assert not out.exists()


def test_warnings_are_reported_once_and_reemitted(tmp_path, monkeypatch):
    import warnings as _w

    from linkfea.errors import FitQualityWarning

    real = pipeline.compare_links

    def noisy(links):
        for _ in range(3):  # the same warning three times: reported once
            _w.warn("compliance asymmetry 1.0e-03 exceeds 1e-06", FitQualityWarning, stacklevel=2)
        return real(links)

    monkeypatch.setattr(pipeline, "compare_links", noisy)
    with pytest.warns(FitQualityWarning):
        run = pipeline.run(explicit_study(tmp_path), tmp_path / "out")
    assert run.result.provenance["warnings"] == ["FitQualityWarning: compliance asymmetry 1.0e-03 exceeds 1e-06"]
    md = (run.out_dir / "report.md").read_text()
    assert md.count("compliance asymmetry 1.0e-03") == 1


def test_assemble_without_maps_gives_the_same_postures(tmp_path):
    st = pipeline.load_study(explicit_study(tmp_path, extra=textwrap.dedent("""
        [workspace]
        diagonal = { start = -50.0, stop = 50.0, points = 3 }
        """)))
    links = pipeline.resolve_links(st)
    a1, w1 = pipeline.assemble_study(st, links)
    a2, w2 = pipeline.assemble_study(st, links, maps=False)
    assert set(w1["puu"]["explicit"]) == {"diagonal"} and w2["puu"]["explicit"] == {}
    # the diagonal map passes through Q0 (t = 0): the same compliance as the named posture (same code path,
    # batched differently: round-off only)
    d = w1["puu"]["explicit"]["diagonal"]
    assert np.allclose(d.translational[1], a1["puu"]["explicit"]["Q0"].principal.translational, rtol=1e-9)
    for m in a1:
        for p in a1[m]["explicit"]:
            assert np.array_equal(a1[m]["explicit"][p].C, a2[m]["explicit"][p].C)


# ----------------------------------------------------------------------------- [load] wrench


def test_load_section_unknown_key_one_line(tmp_path):
    f = explicit_study(tmp_path, extra="\n[load]\nforce = [1.0, 0.0, 0.0]\n")
    with pytest.raises(InputError) as ei:
        pipeline.load_study(f)
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith(f"{f}: load.force: ") and "wrench" in msg


def test_without_a_wrench_no_deflection_records(tmp_path):
    from linkfea.report import jsonout

    st = pipeline.load_study(explicit_study(tmp_path))
    assert st.wrench is None
    assembly, _ = pipeline.assemble_study(st, pipeline.resolve_links(st, cache=False), maps=False)
    pr = assembly["puu"]["explicit"]["Q0"]
    assert pr.deflection is None and pr.chains == ()
    rec = jsonout.posture_record(pr)
    assert "deflection" not in rec and "chains" not in rec
    assert jsonout.assembly_document(st, assembly)["load"] is None


def test_wrench_deflection_is_c_times_wrench(tmp_path):
    w = np.array([5.0, 6.0, -7.0, 80.0, -90.0, 100.0])
    st = pipeline.load_study(explicit_study(tmp_path, extra=f"\n[load]\nwrench = {w.tolist()}\n"))
    assert np.array_equal(st.wrench, w)
    assembly, _ = pipeline.assemble_study(st, pipeline.resolve_links(st, cache=False), maps=False)
    for per in assembly.values():
        for pr in per["explicit"].values():
            # independent product C w; the chains' wrenches add up to w (equilibrium of the platform)
            assert np.allclose(pr.deflection, pr.C @ w, rtol=1e-9, atol=1e-12)
            assert np.allclose(sum(c.wrench for c in pr.chains), w, rtol=1e-8, atol=1e-8 * np.abs(w).max())


@pytest.mark.parametrize("args, fragment", [
    (["--workers", "0"], "--workers"),
    (["--workers", "100000"], "--workers"),
    (["--scheduler", "127.0.0.1:1"], "--scheduler"),            # no scheme
    (["--scheduler", "tcp://127.0.0.1:1"], "cannot reach"),     # nothing listens on port 1
])
def test_run_bad_executor_one_line_exit_2_nothing_written(tmp_path, capsys, monkeypatch, args, fragment):
    from linkfea import cluster
    from linkfea.cli import main

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", "2s")  # the refusal, not the 20 s wait, is under test

    out = tmp_path / "out"
    assert main(["run", str(explicit_study(tmp_path)), "--out", str(out), "-q", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and fragment in err[0], err
    assert not out.exists()
