"""Tests of the reports (linkfea.report.*) and of the atomic output writing, on synthetic results.

The inputs are hand-made matrices with known principal values, so every number a report
shows can be predicted here without running the pipeline: a diagonal compliance has its
diagonal as principal compliances; a model equal to 1.5 x FEA has a 50 % headline.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest

from linkfea import pipeline
from linkfea.conventions import principal_compliances
from linkfea.report import build_document, deflection, html, jsonout, markdown, plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _mat(d):
    return "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in row) + "]" for row in d) + "]"


C_FOOT = np.diag([1e-5, 4e-5, 4e-5, 1e-7, 2e-7, 2e-7])
C_LEG = np.diag([2e-5, 1e-3, 1e-3, 1e-6, 1e-6, 1e-6])


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    f = tmp_path_factory.mktemp("study") / "synthetic.toml"
    f.write_text(f"""
[study]
name = "synthetic"
title = "Synthetic study"

[links.foot]
compliance = {_mat(C_FOOT)}

[links.leg]
compliance = {_mat(C_LEG)}

[manipulators.mpuu]
type = "puu"
foot = "foot"
leg = "leg"

[manipulators.mortho]
type = "orthoglide"
foot = "foot"
leg = "leg"

[postures]
Q0 = [0.0, 0.0, 0.0]
Q1 = [-73.65, -73.65, -73.65]

[reference]
table = "{(Path(__file__).parents[1] / 'data/reference/table1.toml').as_posix()}"
""")
    return pipeline.load_study(f)


def synthetic_result(study):
    """Links with fea/beam models, assembly results with known principal values, maps."""
    links = {
        "foot": {
            "fea": pipeline.LinkModelResult("foot", "fea", C_FOOT, {"cache_key": "ab" * 32, "cached": True,
                                                                    "mesh": {"dofs": 1234}, "seconds": 0.1}),
            "beam": pipeline.LinkModelResult("foot", "beam", 1.5 * C_FOOT, {"seconds": 0.01}),
        },
        "leg": {"explicit": pipeline.LinkModelResult("leg", "explicit", C_LEG, {})},
    }
    comps = pipeline.compare_links(links)
    assembly, workspace = {}, {}
    for mn, rot in (("mpuu", 2e-6), ("mortho", 2e-7)):
        per = {}
        for pn, tr in (("Q0", 3e-4), ("Q1", 1e-3)):
            C = np.diag([tr, tr / 2, tr / 3, rot, rot / 2, rot / 4])
            per[pn] = pipeline.PostureResult(pn, study.postures[pn], np.linalg.inv(C), C, principal_compliances(C),
                                             6, 10.0, False)
        assembly[mn] = {"fea": per}
        s = np.linspace(-70, 120, 5)
        pts = np.repeat(s[:, None], 3, 1)
        diag = pipeline.WorkspaceMap("diagonal", pts, np.tile([1e-4, 2e-4, 3e-4], (5, 1)) * (1 + s[:, None] / 200),
                                     np.tile([1e-7, 2e-7, rot], (5, 1)), np.ones(5, bool), coordinate=s)
        g = np.linspace(-50, 50, 4)
        U, V = np.meshgrid(g, g)
        P = np.stack([U.ravel(), V.ravel(), np.zeros(16)], 1)
        valid = np.ones(16, bool)
        valid[0] = False
        tr3 = np.where(valid[:, None], 1e-4 * (1 + np.abs(P[:, :1]) / 50), np.nan) * [1, 2, 3]
        sl = pipeline.WorkspaceMap("slice", P, tr3, tr3 * 1e-3, valid, u=U.ravel(), v=V.ravel(), axis="z",
                                   value=0.0, shape=U.shape)
        workspace[mn] = {"fea": {"diagonal": diag, "slice": sl}}
    return pipeline.StudyResult(study, links, comps, assembly, workspace,
                                pipeline.reference_rows(study, assembly), pipeline.rotational_ratios(study, assembly),
                                {"versions": {"numpy": np.__version__}, "timings": {"links": 1.0}})


def test_results_json_keys_and_numbers(study):
    res = synthetic_result(study)
    doc = json.loads(json.dumps(jsonout.to_dict(res), allow_nan=False))  # strict JSON round trip
    assert doc["schema"] == "linkfea.results" and doc["schema_version"] == jsonout.SCHEMA_VERSION
    for k in ("study", "units", "postures", "links", "link_comparisons", "manipulators", "table1",
              "rotational_ratio", "workspace", "provenance"):
        assert k in doc
    assert np.allclose(doc["links"]["foot"]["fea"]["compliance"], C_FOOT, rtol=0, atol=0)
    assert np.allclose(doc["links"]["foot"]["fea"]["stiffness"], np.linalg.inv(C_FOOT), rtol=1e-12)
    # the beam model is 1.5 x FEA: 50 % headline (exact algebra, see test_compare)
    assert doc["link_comparisons"]["foot"]["beam"]["headline_accuracy"] == pytest.approx(0.5, rel=1e-9)
    # structural zeros of a diagonal FEA matrix have no relative error: null, not NaN
    assert doc["link_comparisons"]["foot"]["beam"]["relative_error"][0][1] is None
    r = doc["manipulators"]["mpuu"]["results"]["fea"]["Q1"]
    assert r["principal_compliances"]["translational"]["values"] == pytest.approx([1e-3 / 3, 1e-3 / 2, 1e-3])
    assert r["principal_compliances"]["rotational"]["values"] == pytest.approx([5e-7, 1e-6, 2e-6])
    # ratio of largest rotational compliances 2e-6 / 2e-7 = 10
    rr = {(x["posture"]): x["ratio"] for x in doc["rotational_ratio"]}
    assert rr["Q0"] == pytest.approx(10.0)
    # Table I rows: computed = the table's statistic, the diagonal entry (here the mean of the diagonal
    # 3e-4, 1.5e-4, 1e-4 = 11/18 * 3e-4), the largest principal (3e-4) beside it; paper 2.78e-4
    t = [x for x in doc["table1"] if x["manipulator"] == "mpuu" and x["posture"] == "Q0"
         and x["quantity"] == "translational"][0]
    assert t["statistic"] == "diagonal"
    assert t["computed"] == pytest.approx(3e-4 * 11 / 18) and t["paper"] == pytest.approx(2.78e-4)
    assert t["other_statistic_value"] == pytest.approx(3e-4)
    # the outside posture of the slice is null
    assert doc["workspace"]["mpuu"]["fea"]["slice"]["translational"][0][0] is None
    assert doc["workspace"]["mpuu"]["fea"]["slice"]["valid"][0] is False


def test_schema_document_lists_the_keys():
    text = (Path(__file__).parents[1] / "docs/results-schema.md").read_text()
    for k in ("schema_version", "link_comparisons", "headline_accuracy", "manipulators", "table1",
              "rotational_ratio", "workspace", "provenance", "principal_compliances"):
        assert k in text, k


@pytest.fixture(scope="module")
def drawn(study, tmp_path_factory):
    """The plots drawn once for the module (each takes ~0.5 s on a shared 2-core machine)."""
    folder = tmp_path_factory.mktemp("plots")
    res = synthetic_result(study)
    return res, plots.draw_all(res, folder), folder


def test_plots_are_pngs(drawn):
    res, figs, tmp_path = drawn
    # one heat map (foot has fea), per manipulator one diagonal + one slice and one machine picture (the
    # explicit links have no FEA surface, so no link picture)
    assert len(figs) == 1 + 2 * 2 + 2
    assert sorted(f.file for f in figs if f.group == "pictures-machines") == ["mortho_machine.png", "mpuu_machine.png"]
    for f in figs:
        data = (tmp_path / f.file).read_bytes()
        assert data.startswith(PNG_MAGIC)
        import matplotlib.image as mpimg

        img = mpimg.imread(tmp_path / f.file)
        assert img.shape[0] > 100 and img.shape[1] > 100


def test_plots_keep_every_label_inside_the_canvas(study, tmp_path, monkeypatch):
    """The heat maps, diagonal and slice plots are saved without a tight bounding box (one draw instead of
    two: 30 % of their time), so their explicit layouts must hold every label: the drawn content's tight
    box lies inside the figure, to 0.02 in (under two pixels at 90 dpi).  The layouts before this change
    failed it (the diagonal plot's y labels reached 0.07 in past the left edge)."""
    boxes = {}
    orig = plots._save

    def spy(fig, path, *, tight=False):
        out = orig(fig, path, tight=tight)  # drawn: the renderer now knows every text's extent
        boxes[Path(path).name] = (fig.get_tightbbox(fig.canvas.get_renderer()), fig.get_size_inches(), tight)
        return out

    monkeypatch.setattr(plots, "_save", spy)
    res = synthetic_result(study)
    jobs = [j for j in plots.plot_jobs(res) if j.figure.group in ("links", "workspace")]
    for j in jobs:
        j(tmp_path / j.figure.file)
    diag = next(j for j in jobs if j.figure.file.endswith("_diagonal.png"))
    for stat in ("max", "diagonal"):  # both label texts ("max ...", the longer "diagonal-entry ...")
        dataclasses.replace(diag, figure=dataclasses.replace(diag.figure, file=f"d_{stat}.png"),
                            kwargs={**diag.kwargs, "statistic": stat})(tmp_path / f"d_{stat}.png")
    assert {"d_max.png", "d_diagonal.png"} <= set(boxes) and len(boxes) == len(jobs) + 2
    outside = {name: (bb.extents, (w, h)) for name, (bb, (w, h), tight) in boxes.items()
               if tight or not (bb.x0 >= -0.02 and bb.y0 >= -0.02 and bb.x1 <= w + 0.02 and bb.y1 <= h + 0.02)}
    assert not outside, outside


def test_markdown_and_html_hold_the_tables(drawn):
    res, figs, tmp_path = drawn
    blocks = build_document(res, figs)
    md = markdown.render(blocks)
    assert "headline accuracy" in md.lower() and "50.0 %" in md
    assert "2.78e-04" in md  # the paper's Q0 value
    assert "10.0" in md  # the rotational ratio
    # the synthetic machines have equal translational compliance (3e-4 at Q0, 1e-3 at Q1): difference 0
    assert "| mpuu vs mortho | fea | +0.00e+00 | +0.00e+00 |" in md
    # every markdown table row has as many cells as its header
    for table in re.findall(r"(\| .+\|\n\|(?:---\|)+\n(?:\|.*\|\n)+)", md):
        lines = table.strip().split("\n")
        n = lines[0].count(" | ")
        assert all(ln.replace("\\|", "").count(" | ") == n for ln in lines[2:])
    page = html.render(blocks, tmp_path)
    srcs = re.findall(r"src='([^']*)'", page)
    assert len(srcs) == len(figs)
    for s in srcs:  # self-contained: only data URIs, decoding to PNGs
        assert s.startswith("data:image/png;base64,")
        assert base64.b64decode(s.split(",", 1)[1]).startswith(PNG_MAGIC)
    assert "http://" not in page and "https://" not in page
    assert page.count("<table") == sum(1 for b in blocks if type(b).__name__ == "Table")   # some carry an id


def test_write_outputs_is_atomic(study, tmp_path, monkeypatch):
    import dataclasses

    # plots are tested above; here one heat map is enough to see PNGs land (fewer plots: faster)
    res = synthetic_result(study)
    res = dataclasses.replace(res, workspace={})
    out = tmp_path / "run"
    files = {p.name for p in pipeline.write_outputs(res, out)}
    assert {"report.html", "report.md", "results.json", "provenance.json", "study.toml"} <= files
    assert any(f.endswith(".png") for f in files)
    before = sorted(p.name for p in out.iterdir())

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(jsonout, "write", boom)
    with pytest.raises(RuntimeError):
        pipeline.write_outputs(res, out)
    # the previous complete output is untouched and no temporary folder is left
    assert sorted(p.name for p in out.iterdir()) == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    fresh = tmp_path / "fresh"
    with pytest.raises(RuntimeError):
        pipeline.write_outputs(res, fresh)
    assert not fresh.exists()


# ----------------------------------------------------------------------------- deflection under the load
#
# A study with a [load] wrench gets the section "Deflection under the study's load". The synthetic
# chains below are built so that their numbers are known by hand: each chain carries the whole
# load w = [100, 0, 0, 0, 0, 0] N, its actuator (K_act = 4000 N/mm) deflects 0.01 mm
# (work K dq² = 0.4 N·mm), its foot spring carries [100, 0, ...] N so deflects C_FOOT·f =
# [1e-3, 0, ...] mm (work fᵀ C_FOOT f = 0.1 N·mm), its leg likewise C_LEG·f = [2e-3, 0, ...] mm
# (0.2 N·mm). With the platform's dx = 0.007 mm the work wᵀt = 0.7 N·mm splits 4/7, 1/7, 2/7.
# "mortho" has two identical chains, each carrying w/2 = [50, 0, ...] N, with a parallelogram spring
# "plg" of no stiffness known to the report; dx = 0.01 mm: wᵀt = 1.0 N·mm, each chain's work is
# 50 N x 0.01 mm = 0.5 N·mm = act 0.4 + foot 50² x 1e-5 = 0.025 + plg remainder 0.075 (7.5 %).

K_ACT = 4000.0
LOAD = [100.0, 0.0, 0.0, 0.0, 0.0, 0.0]


@pytest.fixture(scope="module")
def loaded_study(study, tmp_path_factory):
    text = study.source.read_text().replace('leg = "leg"\n', f'leg = "leg"\nactuator_stiffness = {K_ACT}\n')
    text = text.replace("[postures]", f"[load]\nwrench = {LOAD}\n\n[postures]")
    # a foot frame that is not symmetric for C_FOOT (x and y exchanged, up to sign): the spring
    # deflections are then not in the chain's axes, which test_shares_of_real_chains_... needs
    text = text.replace("[manipulators.mortho]", "[manipulators.mpuu.geometry]\n"
                        "foot_frame = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]\n\n[manipulators.mortho]")
    f = tmp_path_factory.mktemp("loaded") / "loaded.toml"
    f.write_text(text)
    return pipeline.load_study(f)


def _six(prefix, v):
    return {f"{prefix}:{c}": (float(x), "mm" if c[0] == "d" else "rad")
            for c, x in zip(("dx", "dy", "dz", "rx", "ry", "rz"), v)}


def loaded_result(study):
    res = synthetic_result(study)
    f = np.array(LOAD)
    act = {"act:q": (0.01, "mm")}
    assembly = {}
    for mn, dx, springs, passive, names in (
            ("mpuu", 0.007, {**act, **_six("foot", C_FOOT @ f), **_six("leg", C_LEG @ f)},
             {"u1a:q": (4.7e-4, "rad"), "u1b:q": (-5.6e-4, "rad")}, ("x",)),
            ("mortho", 0.01, {**act, **_six("foot", C_FOOT @ f / 2), **_six("plg", [2.5e-3, 0, 0, 1e-4, 0, 0])},
             {"r1:q": (4.3e-4, "rad"), "plg:free0": (-0.179, "free-direction coordinate")}, ("x", "y"))):
        per = {}
        for pn, rz in (("Q0", 0.0), ("Q1", 3e-5)):  # rz does no work under a pure force
            pr = res.assembly[mn]["fea"][pn]
            d = np.array([dx, 0, 0, 0, 0, rz])
            chains = tuple(pipeline.ChainResponse.from_labelled(f"{mn} chain {c}", f / len(names), springs, passive, 4)
                           for c in names)
            loaded = dataclasses.replace(pr, wrench=f, deflection=d, chains=chains)
            # the pipeline's stage computes the shares; the report only formats them
            per[pn] = dataclasses.replace(loaded, shares=pipeline.spring_shares(study, res.links, mn, "fea", loaded))
        assembly[mn] = {"fea": per}
    return dataclasses.replace(res, study=study, assembly=assembly)


def test_spring_shares_split_the_work(loaded_study):
    res = loaded_result(loaded_study)
    sh = pipeline.spring_shares(res.study, res.links, "mpuu", "fea", res.assembly["mpuu"]["fea"]["Q1"])
    # hand-derived works (module comment), to round-off of a 6x6 solve
    assert sh.total == pytest.approx(0.7, rel=1e-12)
    assert sh.by_spring() == pytest.approx({"act": 0.4, "foot": 0.1, "leg": 0.2}, rel=1e-9)
    sh = pipeline.spring_shares(res.study, res.links, "mortho", "fea", res.assembly["mortho"]["fea"]["Q0"])
    assert sh.chain_work == pytest.approx({"mortho chain x": 0.5, "mortho chain y": 0.5}, rel=1e-12)
    assert sh.by_spring() == pytest.approx({"act": 0.8, "foot": 0.05, "plg": 0.15}, rel=1e-9)


def test_report_shows_the_deflection_section(loaded_study, tmp_path):
    res = loaded_result(loaded_study)
    figs = plots.draw_all(dataclasses.replace(res, workspace={}, comparisons={}), tmp_path)
    assert [f.file for f in figs if f.group == "deflection"] == ["mpuu_spring_shares.png", "mortho_spring_shares.png"]
    for f in figs:
        assert (tmp_path / f.file).read_bytes().startswith(PNG_MAGIC)
    blocks = build_document(res, figs)
    md = markdown.render(blocks)
    assert "## Deflection under the study's load" in md
    # the deflection table shows the given numbers (fmt: 3 significant digits)
    # (|d| and the component along F = x are dx here)
    assert "| fea | Q1 | 7.00e-03 | 0.00e+00 | 0.00e+00 | 7.00e-03 | 7.00e-03 | 0.00e+00 | 0.00e+00 | 3.00e-05 |" in md
    assert "| fea | Q0 | 1.00e-02 | 0.00e+00 | 0.00e+00 | 1.00e-02 | 1.00e-02 |" in md
    # spring cells: largest component, unit, share 4/7 = 57.1 %, 1/7 = 14.3 %, 2/7 = 28.6 %
    assert "| Q0 | mpuu chain x | 1.00e-02 mm (57.1 %) | dx 1.00e-03 mm, rx 0.00e+00 rad (14.3 %) | " \
           "dx 2.00e-03 mm, rx 0.00e+00 rad (28.6 %) | u1a 4.70e-04, u1b -5.60e-04 rad |" in md
    # identical chains share a row; the parallelogram spring's remainder 7.5 %; units per entry when mixed
    assert "| Q1 | mortho chain x, y | 1.00e-02 mm (40.0 %) | dx 5.00e-04 mm, rx 0.00e+00 rad (2.5 %) | " \
           "dx 2.50e-03 mm, rx 1.00e-04 rad (7.5 %) | " \
           "r1 4.30e-04 rad, plg:free0 -1.79e-01 (free-direction coordinate) |" in md
    assert md.count("![mpuu: spring shares under the load](mpuu_spring_shares.png)") == 1
    for table in re.findall(r"(\| .+\|\n\|(?:---\|)+\n(?:\|.*\|\n)+)", md):
        lines = table.strip().split("\n")
        n = lines[0].count(" | ")
        assert all(ln.replace("\\|", "").count(" | ") == n for ln in lines[2:])
    page = html.render(blocks, tmp_path)
    _assert_self_contained_and_balanced(page, blocks, len(figs))
    assert "Deflection under the study&#x27;s load" in page


def test_no_deflection_section_without_a_wrench(study):
    res = synthetic_result(study)
    assert study.wrench is None
    assert deflection.section(res) == []
    md = markdown.render(build_document(res))
    assert "Deflection under" not in md and "spring" not in md.lower()


def _assert_self_contained_and_balanced(page, blocks, n_figs):
    srcs = re.findall(r"src='([^']*)'", page)
    assert len(srcs) == n_figs
    for s in srcs:
        assert s.startswith("data:image/png;base64,")
        assert base64.b64decode(s.split(",", 1)[1]).startswith(PNG_MAGIC)
    assert "http://" not in page and "https://" not in page
    for tag in ("table", "tr", "figure", "p", "h2", "caption", "body", "html"):
        assert page.count(f"<{tag}>") + page.count(f"<{tag} ") == page.count(f"</{tag}>"), tag
    assert page.count("<table") == sum(1 for b in blocks if type(b).__name__ == "Table")   # some carry an id


def test_shares_of_real_chains_sum_to_the_work(loaded_study):
    # the built-in 3-PUU and Orthoglide with the synthetic links under the load: the report's
    # per-spring works (Δθᵀ K Δθ from the link compliances and K_act) must add up to each chain's
    # wᵢᵀt, by the virtual-work identity of linkfea/pipeline/shares.py's docstring — this checks that the springs'
    # local frames are the link frames. For the 3-PUU every spring's stiffness is known, so nothing
    # is a remainder; tolerance 1e-8 relative: round-off of the 6x6 assembly and solves.
    links = pipeline.resolve_links(loaded_study)
    assembly, _ = pipeline.assemble_study(dataclasses.replace(loaded_study, workspace={}), links)
    res = dataclasses.replace(synthetic_result(loaded_study), study=loaded_study, links=links, assembly=assembly,
                              comparisons={}, workspace={},
                              reference_rows=pipeline.reference_rows(loaded_study, assembly),
                              ratios=pipeline.rotational_ratios(loaded_study, assembly))
    lm = deflection.representative_model(assembly["mpuu"])
    for pn, pr in assembly["mpuu"][lm].items():
        sh = pr.shares                      # computed by the assembly stage (linkfea.pipeline.shares)
        assert sh.total == pytest.approx(float(np.asarray(LOAD) @ pr.deflection), rel=1e-12)
        assert sum(sh.chain_work.values()) == pytest.approx(sh.total, rel=1e-8), pn
        for ch, per in sh.work.items():
            assert set(per) == {"act", "foot", "leg"}
            assert sum(per.values()) == pytest.approx(sh.chain_work[ch], rel=1e-8), (pn, ch)
            assert all(v >= 0 for v in per.values())
    for pn, pr in assembly["mortho"][lm].items():  # plg: a remainder, never negative beyond round-off
        sh = pr.shares  # (at Q0 the unloaded chains' work is 0)
        assert all(per["plg"] >= -1e-9 * sh.total for per in sh.work.values()), pn
        assert sum(per["plg"] for per in sh.work.values()) > 0, pn
    md = markdown.render(build_document(res))
    assert f"mpuu with {lm} links: spring deflections" in md


def test_bundled_studies_have_the_same_machining_load():
    # the default study and its coarse copy (tests/test_pipeline.py) carry the same [load]: a 173 N
    # cutting force along the workspace diagonal, no moment; |F| = 100 sqrt(3) N exactly
    root = Path(__file__).parents[1]
    d = pipeline.load_study(root / "pipelines/orthoglide.toml")
    q = pipeline.load_study(root / "pipelines/quick.toml")
    assert d.raw["load"] == q.raw["load"]
    assert np.array_equal(d.wrench, q.wrench)
    assert np.linalg.norm(d.wrench[:3]) == pytest.approx(100 * np.sqrt(3), rel=1e-15)
    assert np.all(d.wrench[3:] == 0)


def test_deflection_table_length_and_component_along_the_force(loaded_study):
    # t = [3, 4, 0] µm under F along x: |d| = 5 µm (3-4-5), along F = 3 µm; a posture without
    # chain records still gets its deflection row
    res = loaded_result(loaded_study)
    pr = res.assembly["mpuu"]["fea"]["Q0"]
    per = dict(res.assembly["mpuu"]["fea"], Q0=dataclasses.replace(pr, deflection=np.array([3e-3, 4e-3, 0, 0, 0, 0]),
                                                                    chains=()))
    res = dataclasses.replace(res, assembly={**res.assembly, "mpuu": {"fea": per}})
    md = markdown.render(build_document(res))
    assert "| fea | Q0 | 3.00e-03 | 4.00e-03 | 0.00e+00 | 5.00e-03 | 3.00e-03 | 0.00e+00 | 0.00e+00 | 0.00e+00 |" in md
    assert "| Q0 | mpuu chain x |" not in md and "| Q1 | mpuu chain x |" in md


def test_shares_of_a_chains_manipulator_sum_to_the_work():
    # pipelines/custom_chains.toml: springs named per chain ("x.bar" -> link bar) and joint
    # stiffnesses given in the file; every spring is known, so the per-spring works must add up to
    # each chain's wᵢᵀt exactly (virtual work; 1e-8 relative: round-off of the 6x6 solves)
    st = pipeline.load_study(Path(__file__).parents[1] / "pipelines/custom_chains.toml")
    links = pipeline.resolve_links(st)
    assembly, _ = pipeline.assemble_study(dataclasses.replace(st, workspace={}), links)
    res = pipeline.StudyResult(st, links, {}, assembly, {})
    for mn, per in assembly.items():
        lm = deflection.representative_model(per)
        for pn, pr in per[lm].items():
            sh = pr.shares
            assert sum(sh.chain_work.values()) == pytest.approx(sh.total, rel=1e-8)
            for ch, works in sh.work.items():
                assert not any(" + " in k for k in works), works  # no remainder
                assert sum(works.values()) == pytest.approx(sh.chain_work[ch], rel=1e-8), (mn, pn, ch)
