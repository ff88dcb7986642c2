"""Tests of the reports (linkfea.report.*) and of the atomic output writing, on synthetic results.

The inputs are hand-made matrices with known principal values, so every number a report
shows can be predicted here without running the pipeline: a diagonal compliance has its
diagonal as principal compliances; a model equal to 1.5 x FEA has a 50 % headline.
"""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pytest

from linkfea import pipeline
from linkfea.compare import principal_compliances
from linkfea.report import build_document, html, jsonout, markdown, plots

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
    # Table I rows: computed = largest principal (3e-4 at Q0), paper 2.78e-4 (data/reference/table1.toml)
    t = [x for x in doc["table1"] if x["manipulator"] == "mpuu" and x["posture"] == "Q0"
         and x["quantity"] == "translational"][0]
    assert t["computed"] == pytest.approx(3e-4) and t["paper"] == pytest.approx(2.78e-4)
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
    # one heat map (foot has fea), per manipulator one diagonal + one slice
    assert len(figs) == 1 + 2 * 2
    for f in figs:
        data = (tmp_path / f.file).read_bytes()
        assert data.startswith(PNG_MAGIC)
        import matplotlib.image as mpimg

        img = mpimg.imread(tmp_path / f.file)
        assert img.shape[0] > 100 and img.shape[1] > 100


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
    assert page.count("<table>") == sum(1 for b in blocks if type(b).__name__ == "Table")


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
