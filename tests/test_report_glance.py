"""The report at a glance (issue 14): summary first, link and machine pictures, checked in a browser.

One small FEA study (tests/report_study.py: the 300x20x10 bar at 10 mm P2 elements as every link of
an Orthoglide and a Delta) is run once per module; its links are then served again from the cache.
The tests that need it are marked ``slow`` (FEA and the full report, ~30 s together on 2 shared cores).

References (independent of the code under test):
* summary figures: the detailed tables' cells as rendered (the same strings), and the largest
  eigenvalues of each posture's C_m blocks computed here with numpy (not the stored principal values);
* link pictures: the compliance C fitted to ALL reference-body nodes by the link stage, against the
  displacements drawn on the (surface) reference-body vertices; a rigid-motion field through the
  decimation (vertex averaging keeps a linear field exactly);
* machine drawings: the closed-form inverse kinematics written in the manipulator modules' docstrings,
  evaluated here, and the ellipsoid's semi-axes from C_m;
* the browser: Chromium's own DOM figures (naturalWidth, scrollWidth) and console.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from linkfea import pipeline
from linkfea.report import Image, Paragraph, Table, build_document, html, markdown, summary
from linkfea.report import pictures

from report_study import run_small

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
NOTE = "K_act = 4e3 N/mm (ortho) is CALIBRATED on Table I; the rest are predictions."


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    d = tmp_path_factory.mktemp("small")
    cache = d / "cache"
    run = run_small(d, notes=NOTE, cache=str(cache))
    return run, cache


# ------------------------------------------------------------------------------------------------ summary

_CELL = re.compile(r"\[([^\]]+)\]\(#([a-z0-9-]+)\)(?: \(([^)]+)\))?")


def _tables(blocks):
    return {b.anchor: b for b in blocks if isinstance(b, Table) and b.anchor}


def _cell(table, match: dict, column: str) -> str:
    h = list(table.header)
    rows = [r for r in table.rows if all(r[h.index(k)] == v for k, v in match.items())]
    assert len(rows) == 1, (table.caption, match, len(rows))
    return rows[0][h.index(column)]


@pytest.mark.slow
def test_summary_comes_first_and_its_figures_are_the_tables(small):
    run, _ = small
    res = run.result
    blocks = build_document(res, ())
    heads = [b.text for b in blocks if hasattr(b, "level")]
    assert heads[1] == "Summary"                       # right after the title
    tabs = _tables(blocks)
    summ = next(b for b in blocks if isinstance(b, Table) and b.caption.startswith("Headline stiffness"))
    h = list(summ.header)
    checked = 0
    for row in summ.rows:
        mn, lm = row[0], row[1]
        per = res.assembly[mn][lm]
        for col, dcol, block in ((2, "t3", slice(0, 3)), (3, "r3", slice(3, 6))):
            text, anchor, posture = _CELL.fullmatch(row[col]).groups()
            assert anchor == summary.anchor_manipulator(mn)
            assert text == _cell(tabs[anchor], {"link model": lm, "posture": posture}, dcol)
            # and it is the largest over the postures of the block's largest eigenvalue (numpy, here)
            lam = {pn: np.linalg.eigvalsh(0.5 * (pr.C[block, block] + pr.C[block, block].T))[-1]
                   for pn, pr in per.items()}
            assert posture == max(lam, key=lam.get)
            assert float(text) == pytest.approx(lam[posture], rel=5e-3)   # 3 significant digits
            checked += 2
        text, anchor, kind = _CELL.fullmatch(row[h.index("worst translational over the maps mm/N (map)")]).groups()
        assert text == _cell(tabs[anchor], {"machine": mn, "link model": lm, "map": kind}, "worst translational mm/N")
        wm = res.workspace[mn][lm][kind]
        assert float(text) == pytest.approx(np.nanmax(np.where(wm.valid, wm.translational[:, -1], np.nan)), rel=5e-3)
        text, anchor, posture = _CELL.fullmatch(row[h.index("largest deflection under the load mm (posture)")]).groups()
        assert text == _cell(tabs[anchor], {"link model": lm, "posture": posture}, "|d| mm")
        d = {pn: np.linalg.norm(pr.C[:3] @ np.asarray(res.study.wrench)) for pn, pr in per.items()}
        assert float(text) == pytest.approx(max(d.values()), rel=5e-3)
        checked += 2
    assert checked == 4 * len(res.assembly) + 2 * len(res.assembly)   # 4 posture figures + map + deflection
    # per link: the headline accuracies in the sentence are the link table's, model by model in order
    para = next(b for b in blocks if isinstance(b, Paragraph) and b.text.startswith("• **bar**"))
    found = _CELL.findall(para.text)
    models = list(res.comparisons["bar"])
    assert len(found) == len(models) >= 1
    for (text, anchor, _), model in zip(found, models):
        assert text == _cell(tabs[anchor], {"link": "bar", "model": model}, "headline accuracy")
        assert float(text.rstrip(" %")) == pytest.approx(100 * res.comparisons["bar"][model].headline, abs=0.051)


@pytest.mark.slow
def test_summary_flags_the_calibrated_parameter_and_states_the_accuracy(small):
    run, _ = small
    rec = summary.compute(run.result)
    assert any("ortho" in f and "calibrated" in f for f in rec.flags)
    assert not any("delta" in f and "calibrated" in f for f in rec.flags)   # no K_act given for it
    # a poor fit residual is flagged with its figure
    res = run.result
    fea = res.links["bar"]["fea"]
    bad = pipeline.LinkModelResult("bar", "fea", fea.compliance, {**fea.provenance, "quality": {"fit_residual": 0.07}})
    links = {"bar": {**res.links["bar"], "fea": bad}}
    other = pipeline.StudyResult(res.study, links, res.comparisons, res.assembly, res.workspace)
    flags = summary.compute(other).flags
    assert any("7.0 %" in f and "bar" in f for f in flags), flags


@pytest.mark.slow
def test_every_in_page_link_resolves_in_html_and_markdown(small):
    run, _ = small
    text = (run.out_dir / "report.html").read_text()
    ids = set(re.findall(r"id='([^']+)'", text))
    hrefs = set(re.findall(r"href='#([^']+)'", text))
    assert len(hrefs) >= 5 and hrefs <= ids, hrefs - ids
    md = (run.out_dir / "report.md").read_text()
    assert set(re.findall(r"\]\(#([a-z0-9-]+)\)", md)) <= set(re.findall(r'<a id="([^"]+)"></a>', md))
    assert md.index("## Summary") < md.index("## Links: single beam")


def test_error_heatmap_colour_bar_is_in_per_cent(tmp_path):
    from linkfea.compare import compare_link
    from linkfea.report import plots

    fea = np.diag([1e-5, 4e-5, 4e-5, 1e-7, 2e-7, 2e-7])
    model = fea.copy()
    model[1, 1] *= 1.37                                  # one cell 37 % off: the bar must reach 37, not 0.37
    comps = {"beam": compare_link(model, fea, link="x", model_name="beam")}
    captured = {}
    orig = plots._save

    def grab(fig, path, **kw):
        captured["fig"] = fig
        return orig(fig, path, **kw)

    plots._save = grab
    try:
        plots.link_heatmap("x", comps, tmp_path / "h.png")
    finally:
        plots._save = orig
    fig = captured["fig"]
    im = fig.axes[0].images[0]
    # the colour scale spans the largest cell in per cent (cells are labelled 100 * E)
    assert im.norm.vmax == pytest.approx(37.0)
    assert im.get_array()[1, 1] == pytest.approx(37.0)
    assert "per cent" in fig.axes[-1].get_ylabel()
    for ax in fig.axes[:-1]:
        assert ax.get_xlabel() and ax.get_ylabel()


# ------------------------------------------------------------------------------------------------ links


@pytest.mark.slow
def test_link_pictures_for_every_fea_link_also_from_the_cache(small):
    run, cache = small
    res = run.result
    for ln, per in res.links.items():
        if "fea" in per:
            f = run.out_dir / f"link_{ln}_picture.png"
            assert f.read_bytes()[:8] == PNG_MAGIC
    # a second resolution of the links is served from the cache and still has the surface
    again = pipeline.resolve_links(res.study, cache=str(cache))
    a, b = again["bar"]["fea"], res.links["bar"]["fea"]
    assert a.provenance["cached"] is True and a.surface is not None
    assert np.array_equal(a.surface.triangles, b.surface.triangles)
    assert np.array_equal(a.surface.displacements, b.surface.displacements)   # float32 both ways


@pytest.mark.slow
def test_deformed_shapes_move_the_reference_body_as_the_compliance_says(small, tmp_path):
    run, _ = small
    fea = run.result.links["bar"]["fea"]
    dr = pictures.link_picture("bar", fea.surface, tmp_path / "bar.png", compliance=fea.compliance)
    C = fea.compliance
    ref = dr.reference
    assert len(ref) > 10
    X = dr.points[ref]
    for j in range(6):
        u = (dr.deformed[j][ref] - X) / dr.scales[j]          # what the panel drew, back in mm per unit load
        i, k = np.unravel_index(np.argmax(np.abs(u)), u.shape)
        rigid = C[:3, j] + np.cross(C[3:, j], X)               # the rigid motion C says, at those vertices
        assert np.sign(u[i, k]) == np.sign(rigid[i, k]), (j, u[i, k], rigid[i, k])
        # and closely: the pseudo-rigid block (1e4 x E) and the fit residual (quality) allow ~1e-3
        tol = 0.01 * np.abs(rigid).max()
        assert np.abs(u - rigid).max() < tol, (j, np.abs(u - rigid).max(), tol)
    # the magnification: the largest drawn displacement at most DEFORMED_FRACTION of the extent and the drawn
    # rotation at most MAX_DRAWN_ROTATION, one of them reached within the rounding to 1, 2, 5 (a factor < 2.5)
    ext = np.max(dr.points.max(0) - dr.points.min(0))
    for j in range(6):
        dmax = np.linalg.norm(dr.deformed[j] - dr.points, axis=1).max() / (pictures.DEFORMED_FRACTION * ext)
        rot = dr.scales[j] * np.linalg.norm(C[3:, j]) / pictures.MAX_DRAWN_ROTATION
        assert dmax <= 1 + 1e-9 and rot <= 1 + 1e-9 and max(dmax, rot) > 0.4, (j, dmax, rot)


def test_surface_is_closed_outward_and_decimation_keeps_a_rigid_field():
    from linkfea.linksurface import LinkSurface, link_surface
    from linkfea.mesh import MeshOptions, generate
    from linkfea.shapes import BlockOptions, family

    mesh = generate(family("box"), {"length": 100.0, "width": 20.0, "height": 10.0}, MeshOptions(size=4.0, order=1),
                    block=BlockOptions(10.0))
    t, w = np.array([1e-3, -2e-3, 5e-4]), np.array([2e-5, -1e-5, 3e-5])
    U = np.stack([t * (j + 1) + np.cross(w * (j - 2.5), mesh.nodes) for j in range(6)])
    full = link_surface(mesh, U)
    P, T = full.points, full.triangles

    def volume(P, T):
        return np.einsum("ij,ij->i", P[T[:, 0]], np.cross(P[T[:, 1]], P[T[:, 2]])).sum() / 6

    block = float(np.ptp(mesh.nodes[:, 0])) - 100.0     # the block's length beyond the bar
    assert volume(P, T) == pytest.approx((100.0 + block) * 20.0 * 10.0, rel=1e-6)   # closed, outward
    assert set(np.unique(full.labels)) == {0, 1, 2}
    clamp = P[full.vertices_of("clamp")]
    assert np.allclose(clamp[:, 0], -100.0)                                     # the clamped face x = -L
    small_ = link_surface(mesh, U, max_triangles=200)
    assert small_.decimated and len(small_.triangles) <= 200 < full.source_triangles
    for j in range(6):                                 # a linear field survives vertex averaging exactly
        exp = t * (j + 1) + np.cross(w * (j - 2.5), small_.points)
        assert np.allclose(small_.displacements[j], exp, rtol=0, atol=1e-6 * np.abs(exp).max())
    back = LinkSurface.from_bytes(small_.to_bytes())
    assert np.array_equal(back.triangles, small_.triangles) and np.allclose(back.points, small_.points)


def test_surface_artifact_is_checksummed_with_the_entry(tmp_path):
    import hashlib
    import warnings

    from linkfea.cache import Cache, CacheWarning, key_of

    c = Cache(tmp_path, bundled=())
    km = {"test-entry": "surface"}  # an entry records what its key hashes, and a valid C
    key = key_of(km)
    c.put(key, {"compliance": (0.1 * np.eye(6)).tolist(), "key_material": km},
          artifacts={"surface.npz": b"\x00surface"})
    payload = json.loads((tmp_path / key / "payload.json").read_text())
    assert payload["artifacts"]["surface.npz"]["sha256"] == hashlib.sha256(b"\x00surface").hexdigest()
    assert c.artifact(key, "surface.npz") == b"\x00surface"
    assert c.artifact(key, "other.npz") is None
    assert not list(tmp_path.glob(".tmp-*"))
    c.export(key, tmp_path / "bundle")                       # an export carries the artifact with its digest
    assert Cache(tmp_path / "bundle", bundled=()).artifact(key, "surface.npz") == b"\x00surface"
    assert c.verify().clean
    (tmp_path / key / "surface.npz").write_bytes(b"\x00tampered")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        assert c.artifact(key, "surface.npz") is None
    assert any(issubclass(x.category, CacheWarning) for x in w)
    assert not (tmp_path / key).exists()                     # removed: recomputed next time, never served
    with pytest.raises(Exception):
        c.put(key, {}, artifacts={"payload.json": b"x"})


# ------------------------------------------------------------------------------------------------ machines


def _orthoglide_points(m, p):
    """Leg start/end of each chain from the closed form of _orthogonal's docstring (machine = world)."""
    from linkfea.assemble.manipulators._orthogonal import CHAIN_FRAMES

    L, t = m.leg_length, m.tool_offset
    out = []
    for i in range(3):
        R = CHAIN_FRAMES[i]
        d = R.T @ p
        rho = d[0] + L - np.sqrt(L * L - d[1] ** 2 - d[2] ** 2)
        start_local = np.array([rho - L, 0.0, 0.0]) - t          # the carriage (base at -(t + L e_x), moved by rho)
        end_local = d - t                                        # the last joint centre
        out.append((R @ start_local, R @ end_local))
    return out


@pytest.mark.parametrize("kind", ["puu", "orthoglide"])
def test_orthogonal_machine_drawing_is_where_the_kinematics_says(kind):
    from linkfea.assemble.manipulators import MANIPULATORS
    from linkfea.assemble.manipulators._orthogonal import CHAIN_FRAMES

    m = MANIPULATORS[kind].example(tool_offset=np.array([40.0, 5.0, -3.0]))
    pts = np.array([[0.0, 0.0, 0.0], [-60.0, 30.0, 45.0], [100.0, 80.0, 90.0]])
    chains = m.chains(pts)
    width = getattr(m, "parallelogram_width", None)
    for j, p in enumerate(pts):
        ref = _orthoglide_points(m, p)
        for i, ch in enumerate(chains):
            cd = pictures.chain_drawing(ch, j, parallelogram_width=width)
            assert np.allclose(cd.end, p, atol=1e-9)                     # the chain ends at the platform point
            s, e = cd.leg_centre
            assert np.allclose(s, ref[i][0], atol=1e-9) and np.allclose(e, ref[i][1], atol=1e-9)
            assert np.isclose(np.linalg.norm(e - s), m.leg_length)
            assert np.allclose(cd.actuator_axis, np.eye(3)[i]) and cd.actuator_kind == "prismatic"
            if kind == "orthoglide":                      # two bars, parallel, the width apart, each length L
                (a0, a1), (b0, b1) = cd.legs
                assert np.allclose(a1 - a0, e - s) and np.allclose(b1 - b0, e - s)
                assert np.isclose(np.linalg.norm(b0 - a0), width)
                # the short side lies along the first revolute's axis, chain-local z (_orthogonal's docstring)
                assert np.allclose(np.cross(b0 - a0, CHAIN_FRAMES[i][:, 2]), 0, atol=1e-9)
            else:
                assert len(cd.legs) == 1


def test_delta_drawing_is_where_the_kinematics_says():
    from linkfea.assemble.manipulators import Delta

    m = Delta.example(arm_length=250.0, forearm_length=500.0)
    pts = np.array([[0.0, 0.0, 0.0], [60.0, -40.0, -50.0]])
    chains = m.chains(pts)
    La, Lb, rp = m.arm_length, m.forearm_length, m.platform_radius
    for j, p in enumerate(pts):
        for i, ch in enumerate(chains):
            ph = m.phi0 + 2 * np.pi / 3 * i
            Rz = np.array([[np.cos(ph), -np.sin(ph), 0], [np.sin(ph), np.cos(ph), 0], [0, 0, 1.0]])
            A = np.array([m.base_radius * np.cos(ph), m.base_radius * np.sin(ph), m.base_height])
            c = Rz.T @ (p - A) + [rp, 0, 0]                    # the docstring's closure, chain axes
            E, F, G = c[0], -c[2], (c @ c + La**2 - Lb**2) / (2 * La)
            th = np.arctan2(F, E) - np.arccos(G / np.hypot(E, F))
            elbow = A + Rz @ (La * np.array([np.cos(th), 0.0, -np.sin(th)]))
            joint = p + rp * np.array([np.cos(ph), np.sin(ph), 0.0])
            cd = pictures.chain_drawing(ch, j, parallelogram_width=m.parallelogram_width)
            assert np.allclose(cd.actuator, A, atol=1e-9) and np.allclose(cd.foot[1], elbow, atol=1e-9)
            assert np.allclose(cd.leg_centre[0], elbow, atol=1e-9) and np.allclose(cd.leg_centre[1], joint, atol=1e-9)
            assert np.allclose(cd.end, p, atol=1e-9)
            (a0, a1), (b0, b1) = cd.legs                         # bars spaced along the actuator axis
            assert np.allclose(np.cross(b0 - a0, Rz @ [0, 1.0, 0]), 0, atol=1e-9)
            assert np.isclose(np.linalg.norm(b0 - a0), m.parallelogram_width)


@pytest.mark.slow
def test_machine_picture_ellipsoid_is_the_translational_compliance(small, tmp_path):
    run, _ = small
    res = run.result
    st = res.study
    per = res.assembly["ortho"]["fea"]
    machine = pipeline.build_machine(st, st.manipulators["ortho"], res.links, "fea")
    dr = pictures.machine_picture("ortho", machine, {pn: pr.point for pn, pr in per.items()},
                                  {pn: pr.C for pn, pr in per.items()}, tmp_path / "m.png", scale=2e4)
    assert (tmp_path / "m.png").read_bytes()[:8] == PNG_MAGIC
    for j, (pn, pr) in enumerate(per.items()):
        assert np.allclose(dr.points[j], st.postures[pn])
        A = dr.ellipsoid_axes[j]
        Ct = pr.C[:3, :3]
        # semi-axes a_k = s C v_k: A Aᵀ = s² C², so the ellipsoid is {s C f : |f| = 1}
        assert np.allclose(A @ A.T, 2e4**2 * Ct @ Ct, rtol=1e-9, atol=1e-12 * np.abs(2e4**2 * Ct @ Ct).max())
        for cd in dr.chains[j]:
            assert np.allclose(cd.end, st.postures[pn])
    assert (run.out_dir / "ortho_machine.png").exists() and (run.out_dir / "delta_machine.png").exists()


# ------------------------------------------------------------------------------------------------ browser


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        p = shutil.which(name)
        if p:
            return p
    return None


@pytest.mark.slow
def test_report_in_headless_chromium(small, tmp_path):
    exe = _chromium()
    if exe is None:
        pytest.skip("no chromium on this machine (.ci/run installs Debian's chromium; apt-get install -y chromium)")
    websocket = pytest.importorskip("websocket", reason="websocket-client (a test dependency) is not installed")
    import urllib.request

    run, _ = small
    report = (run.out_dir / "report.html").resolve()
    prof = tmp_path / "profile"
    proc = subprocess.Popen([exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                             "--disable-background-networking", "--disable-component-update", "--disable-sync",
                             "--disable-extensions", "--remote-debugging-address=127.0.0.1",
                             "--remote-debugging-port=0", f"--user-data-dir={prof}", "--window-size=1280,900",
                             "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        port_file = prof / "DevToolsActivePort"
        t0 = time.monotonic()
        while not (port_file.exists() and port_file.read_text().strip()):
            assert proc.poll() is None, "chromium exited"
            assert time.monotonic() - t0 < 30, "chromium did not open its debugging port"
            time.sleep(0.1)
        port = int(port_file.read_text().split()[0])
        targets = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10).read())
        page = next(t for t in targets if t.get("type") == "page")
        ws = websocket.create_connection(page["webSocketDebuggerUrl"], timeout=30, suppress_origin=True)
        seq = iter(range(1, 10**6))
        events = []

        def call(method, **params):
            i = next(seq)
            ws.send(json.dumps({"id": i, "method": method, "params": params}))
            while True:
                msg = json.loads(ws.recv())
                if msg.get("id") == i:
                    assert "error" not in msg, msg
                    return msg.get("result", {})
                events.append(msg)

        for dom in ("Page", "Runtime", "Log"):
            call(f"{dom}.enable")
        call("Emulation.setDeviceMetricsOverride", width=1280, height=900, deviceScaleFactor=1, mobile=False)
        call("Page.navigate", url=report.as_uri())
        t0 = time.monotonic()
        while not any(e.get("method") == "Page.loadEventFired" for e in events):
            assert time.monotonic() - t0 < 60, "the report did not load"
            events.append(json.loads(ws.recv()))
        got = call("Runtime.evaluate", returnByValue=True, expression="""JSON.stringify({
            images: Array.from(document.images).map(i => [i.complete, i.naturalWidth, i.alt]),
            scroll: document.documentElement.scrollWidth, inner: window.innerWidth,
            links: Array.from(document.querySelectorAll("a[href^='#']")).filter(
                a => !document.getElementById(a.getAttribute('href').slice(1))).length})""")
        page_state = json.loads(got["result"]["value"])
        shot = call("Page.captureScreenshot", format="png")
        import base64

        (run.out_dir.parent / "report_top.png").write_bytes(base64.b64decode(shot["data"]))
        ws.close()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:  # pragma: no cover
            proc.kill()
    n_png = len(list(run.out_dir.glob("*.png")))
    assert len(page_state["images"]) == n_png > 0
    assert all(ok and w > 0 for ok, w, _ in page_state["images"]), page_state["images"]
    errors = [e for e in events if e.get("method") == "Runtime.exceptionThrown"
              or (e.get("method") == "Runtime.consoleAPICalled" and e["params"].get("type") == "error")
              or (e.get("method") == "Log.entryAdded" and e["params"]["entry"].get("level") == "error")]
    assert not errors, errors
    assert page_state["inner"] == 1280
    assert page_state["scroll"] <= 1280, page_state
    assert page_state["links"] == 0


@pytest.mark.slow
def test_every_plot_axis_has_a_label_with_units(small, tmp_path, monkeypatch):
    from linkfea.report import plots

    run, _ = small
    seen = []
    for mod in (plots, pictures):
        orig = mod._save

        def grab(fig, path, _orig=orig, **kw):
            seen.append((Path(path).name, fig))
            return _orig(fig, path, **kw)

        monkeypatch.setattr(mod, "_save", grab)
    figs = plots.draw_all(run.result, tmp_path)
    assert len(seen) == len(figs) >= 6
    units = ("mm", "N", "rad", "per cent", "posture")
    for name, fig in seen:
        for ax in fig.axes:
            if not ax.axison:
                continue                                  # the small deformed-shape panels have no axes
            if getattr(ax, "_colorbar", None) is not None:
                label = ax.get_ylabel() or ax.get_xlabel()
                assert any(u in label for u in units), (name, label)
                continue
            labels = [ax.get_xlabel(), ax.get_ylabel()] + ([ax.get_zlabel()] if hasattr(ax, "get_zlabel") else [])
            for label in labels:
                assert any(u in label for u in units), (name, labels)
