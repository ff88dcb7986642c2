"""The command line through typer's CliRunner (and ``main(argv)``): output, exit codes, JSON keys,
one-line errors with nothing cached, cache maintenance commands.

FEA runs here use a coarse P2 mesh (size 8 mm on the 300x20x10 bar, a few thousand DOFs, ~1 s):
the CLI is under test, not the accuracy (that is tests/test_fea_validation.py).
"""

from __future__ import annotations

import json

import importlib

import pytest
from typer.testing import CliRunner

from linkfea.cli import app, main
from test_spec import BAD_INPUTS, BOX

char_mod = importlib.import_module("linkfea.characterise")
runner = CliRunner()
COARSE = ["--size", "8", "--reference", "rigid"]


def _entries(root):
    return [p for p in root.iterdir()] if root.exists() else []


@pytest.fixture(scope="module")
def box_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("geo") / "bar.toml"
    p.write_text(BOX)
    return p


@pytest.fixture(scope="module")
def filled(tmp_path_factory, box_file):
    """A cache holding the coarse bar, and the JSON of that first (computed) run."""
    root = tmp_path_factory.mktemp("cli-cache")
    out = tmp_path_factory.mktemp("out") / "bar.json"
    r = runner.invoke(app, ["link", str(box_file), *COARSE, "--cache", str(root), "--json", str(out)])
    assert r.exit_code == 0, r.output
    return root, json.loads(out.read_text()), r


# -- errors ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("case_id, text, field, fragments", BAD_INPUTS, ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_exit_2_one_line_nothing_cached(tmp_path, case_id, text, field, fragments):
    geo = tmp_path / "bad_link.toml"
    if text is not None:
        geo.write_text(text)
    root = tmp_path / "cache"
    r = runner.invoke(app, ["link", str(geo), "--cache", str(root)])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr  # one line, no traceback
    assert lines[0].startswith(f"error: {geo}: ")
    if field is not None:
        assert f": {field}" in lines[0]
    for frag in fragments:
        assert frag in lines[0]
    assert "Traceback" not in r.output
    assert _entries(root) == []


@pytest.mark.parametrize(
    "args, field, fragment",
    [
        (["--size", "-1"], "mesh.size", "-1.0"),
        (["--order", "3"], "mesh.order", "1 or 2"),
        (["--reference", "glue"], "reference.model", "block, rigid, distributing"),
        (["--stiffness-ratio", "0"], "reference.stiffness_ratio", ">= 1 and <= 1e+08"),
    ],
    ids=["size", "order", "reference", "ratio"],
)
def test_bad_override_exit_2(tmp_path, box_file, args, field, fragment):
    r = runner.invoke(app, ["link", str(box_file), *args, "--cache", str(tmp_path / "c")])
    assert r.exit_code == 2
    assert r.stderr.strip() == r.stderr.strip().splitlines()[0]
    assert f"command line: {field}" in r.stderr and fragment in r.stderr
    assert _entries(tmp_path / "c") == []


def test_dof_limit_refused_unless_forced(tmp_path, box_file):
    geo = tmp_path / "limited.toml"
    geo.write_text(BOX.replace("order = 2", "order = 2\nmax_dofs = 1000"))
    root = tmp_path / "c"
    r = runner.invoke(app, ["link", str(geo), *COARSE, "--cache", str(root)])
    assert r.exit_code == 2
    assert "mesh.size" in r.stderr and "1,000" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert _entries(root) == []
    r = runner.invoke(app, ["link", str(geo), *COARSE, "--cache", str(root), "--force", "-q"])
    assert r.exit_code == 0, r.output
    assert len(_entries(root)) == 1


def _patched_build(monkeypatch, how):
    from linkfea.shapes import Plane, box

    orig = box.build

    def build(p, *, block=None):
        if how == "gmsh-fails":
            import gmsh

            gmsh.model.occ.addBox(0, 0, 0, 0, 0, 0)  # a degenerate box: OCC refuses it
        b = orig(p, block=block)
        far = Plane((1000.0, 0.0, 0.0), (1.0, 0.0, 0.0))
        if how == "no-clamp":
            return type(b)(**{**b.__dict__, "clamp": far})
        if how == "no-reference":
            return type(b)(**{**b.__dict__, "reference": far})
        return b

    monkeypatch.setattr(box, "build", build)


@pytest.mark.parametrize("how, fragment", [("gmsh-fails", "gmsh could not build"),
                                           ("no-clamp", "clamp"), ("no-reference", "reference")])
def test_geometry_errors_exit_1_one_line(tmp_path, box_file, monkeypatch, how, fragment):
    _patched_build(monkeypatch, how)
    root = tmp_path / "c"
    r = runner.invoke(app, ["link", str(box_file), *COARSE, "--cache", str(root)])
    assert r.exit_code == 1, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and fragment in lines[0], r.stderr
    assert "Traceback" not in r.output
    assert _entries(root) == []


def test_main_returns_exit_codes(tmp_path, capsys):
    assert main(["link", str(tmp_path / "nope.toml")]) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"error: {tmp_path / 'nope.toml'}: file not found"
    assert main(["--help"]) == 0
    assert main(["link"]) == 2  # usage error: missing argument


# -- a successful run --------------------------------------------------------------------------------

def test_link_summary_output(filled):
    _, _, r = filled
    out = r.stdout
    for text in ("compliance C", "Fx", "Mz", "dx", "rz", "mm/N", "rad/(N·mm)", "principal compliances",
                 "quality:", "fit residual", "asymmetry", "mesh:", "nodes", "DOFs", "solver:", "time:", "factorise",
                 "(computed)"):
        assert text in out, text


def test_progress_shown_as_plain_stage_lines_off_a_terminal(filled):
    # CliRunner's output is not a terminal: long work still shows its stages, one line each
    _, _, r = filled
    out = r.output
    for stage in ("... meshing (gmsh)", "... assembling", "... factorising", "... solving six load cases"):
        assert stage in out, stage
    assert out.count("... factorising") == 1  # one line per stage, not one per fraction update


def test_json_keys_and_content(filled):
    _, data, _ = filled
    for key in ("compliance", "stiffness", "frame", "quality", "mesh", "timings", "spec", "provenance", "key"):
        assert key in data
    import numpy as np

    C, K = np.array(data["compliance"]), np.array(data["stiffness"])
    assert C.shape == K.shape == (6, 6)
    assert np.allclose(C @ K, np.eye(6), atol=1e-6)  # K = inv(C), checked independently of the code
    assert C[1, 5] > 0 and C[2, 4] < 0  # eq. 13 signs: C[uy,Mz] = +L²/2EIz, C[uz,My] = -L²/2EIy
    assert data["spec"]["family"] == "box" and data["spec"]["mesh"]["size"] == 8.0
    assert data["mesh"]["dofs"] > 0 and data["mesh"]["nodes"] * 3 == data["mesh"]["dofs"]
    assert data["frame"]["origin"] == [0.0, 0.0, 0.0]
    assert data["cache"] == {"key": data["key"], "hit": False}


def test_second_run_served_from_cache_without_fea(filled, box_file, monkeypatch, tmp_path):
    root, first, _ = filled

    def no_fea(*a, **k):
        raise AssertionError("FEA ran on a cache hit")

    monkeypatch.setattr(char_mod, "_compute", no_fea)
    r = runner.invoke(app, ["link", str(box_file), *COARSE, "--cache", str(root), "--json", "-", "-q"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    assert data["compliance"] == first["compliance"]  # bit-identical
    assert data["cache"]["hit"] is True
    r = runner.invoke(app, ["link", str(box_file), *COARSE, "--cache", str(root)])
    assert "served from the cache" in r.stdout


def test_json_stdout_keeps_summary_off_stdout(filled, box_file):
    root, _, _ = filled
    r = runner.invoke(app, ["link", str(box_file), *COARSE, "--cache", str(root), "--json", "-"])
    assert r.exit_code == 0
    json.loads(r.stdout)  # stdout is pure JSON, the summary went to stderr
    assert "principal compliances" in r.stderr


def test_no_cache_writes_nothing(tmp_path, box_file):
    root = tmp_path / "c"
    r = runner.invoke(app, ["link", str(box_file), *COARSE, "--no-cache", "--cache", str(root), "-q"])
    assert r.exit_code == 0 and r.stdout == ""
    assert _entries(root) == []


def test_vtu_has_six_displacement_fields(tmp_path, box_file):
    import meshio
    import numpy as np

    vtu = tmp_path / "bar.vtu"
    r = runner.invoke(app, ["link", str(box_file), *COARSE, "--no-cache", "--vtu", str(vtu), "-q"])
    assert r.exit_code == 0, r.output
    m = meshio.read(vtu)
    names = ["u_Fx", "u_Fy", "u_Fz", "u_Mx", "u_My", "u_Mz"]
    assert all(n in m.point_data for n in names)
    u = m.point_data["u_Fy"]
    assert u.shape == (len(m.points), 3)
    # A tip force Fy bends the bar in +y: the far end (x = 0) moves most, the clamp (x = -300) not at all.
    tip, root_ = np.isclose(m.points[:, 0], 0.0), np.isclose(m.points[:, 0], -300.0)
    assert u[tip, 1].mean() > 0 and np.abs(u[root_]).max() == 0.0


# -- cache commands ----------------------------------------------------------------------------------

def test_cache_list_show_verify_clear(filled, tmp_path):
    import shutil

    src, data, _ = filled
    root = tmp_path / "copy"
    shutil.copytree(src, root)
    key = data["key"]
    r = runner.invoke(app, ["cache", "list", "--cache", str(root)])
    assert r.exit_code == 0 and key[:12] in r.stdout and "bar" in r.stdout
    r = runner.invoke(app, ["cache", "show", key[:8], "--cache", str(root)])
    assert r.exit_code == 0, r.output
    assert "compliance C" in r.stdout and "served from the cache" in r.stdout
    r = runner.invoke(app, ["cache", "show", key[:8], "--cache", str(root), "--json"])
    assert json.loads(r.stdout)["compliance"] == data["compliance"]
    r = runner.invoke(app, ["cache", "show", "ffff", "--cache", str(root)])
    assert r.exit_code == 2 and "no cache entry" in r.stderr
    r = runner.invoke(app, ["cache", "verify", "--cache", str(root)])
    assert r.exit_code == 0 and "1 ok, 0 corrupt" in r.stdout
    (root / key / "payload.json").write_text("{}")
    r = runner.invoke(app, ["cache", "verify", "--cache", str(root)])
    assert r.exit_code == 1 and "corrupt" in r.stdout and r.stderr.startswith("error: 1 corrupt")
    assert not (root / key).exists()
    shutil.rmtree(root)
    shutil.copytree(src, root)
    r = runner.invoke(app, ["cache", "clear", "--cache", str(root)])  # no terminal, no --yes: refused
    assert r.exit_code == 2 and "--yes" in r.stderr and len(_entries(root)) == 1
    r = runner.invoke(app, ["cache", "clear", "--yes", "--cache", str(root)])
    assert r.exit_code == 0 and "removed 1" in r.stdout
    assert _entries(root) == []


def test_commands_listed():
    r = runner.invoke(app, ["--help"])
    for cmd in ("link", "cache", "assemble", "run"):
        assert cmd in r.stdout


def test_cache_export_to_bundled_store(filled, tmp_path, box_file):
    from linkfea.cache import Cache

    src, data, _ = filled
    dest = tmp_path / "bundled"
    r = runner.invoke(app, ["cache", "export", data["key"][:10], "--to", str(dest), "--cache", str(src)])
    assert r.exit_code == 0, r.output
    # The exported entry is served from the bundled store when the user cache is empty.
    user = Cache(tmp_path / "empty", bundled=(dest,))
    assert user.get(data["key"])["compliance"] == data["compliance"]
    assert user.verify().ok == ((data["key"], f"bundled:{dest}"),)
    r = runner.invoke(app, ["cache", "export", "ffff", "--to", str(dest), "--cache", str(src)])
    assert r.exit_code == 2 and r.stderr.startswith("error: key: 'ffff'")


@pytest.mark.parametrize("opt, value, fragment", [
    ("--json", "nowhere/out.json", "does not exist"),
    ("--vtu", "nowhere/out.vtu", "does not exist"),
    ("--vtu", "out.png", ".vtu"),
], ids=["json-folder", "vtu-folder", "vtu-type"])
def test_bad_output_refused_before_fea(tmp_path, box_file, monkeypatch, opt, value, fragment):
    def no_fea(*a, **k):
        raise AssertionError("FEA ran before the output was checked")

    monkeypatch.setattr(char_mod, "_compute", no_fea)
    monkeypatch.chdir(tmp_path)
    r = runner.invoke(app, ["link", str(box_file), *COARSE, "--no-cache", opt, value])
    assert r.exit_code == 2 and r.stderr.startswith(f"error: {opt}: ") and fragment in r.stderr, r.stderr


def test_unknown_solver_refused(tmp_path, box_file):
    r = runner.invoke(app, ["link", str(box_file), *COARSE, "--solver", "magic", "--cache", str(tmp_path / "c")])
    assert r.exit_code == 2 and "solver" in r.stderr and "pardiso" in r.stderr
    assert _entries(tmp_path / "c") == []


def test_real_unbuildable_geometry_exit_1(tmp_path):
    # A wall of 5e-9 mm: OpenCASCADE's cut leaves no solid; one line naming the file and the field.
    geo = tmp_path / "thin.toml"
    geo.write_text('[link]\nfamily = "tube"\nlength = 100.0\nouter_diameter = 20.0\ninner_diameter = 19.99999999\n'
                   '[material]\nname = "steel"\n[mesh]\nsize = 5.0\n')
    root = tmp_path / "c"
    r = runner.invoke(app, ["link", str(geo), "--reference", "rigid", "--cache", str(root)])
    assert r.exit_code == 1
    line = r.stderr.strip()
    assert "\n" not in line and line.startswith("error: gmsh could not build") and str(geo) in line
    assert "link.inner_diameter" in line
    assert _entries(root) == []


def test_assemble_and_run_report_bad_study_in_one_line(tmp_path):
    # The study commands are wired to linkfea.pipeline; a bad study file is one line, exit 2, no output.
    bad = tmp_path / "study.toml"
    bad.write_text("[study\n")
    for cmd in (["assemble", str(bad)], ["run", str(bad), "--out", str(tmp_path / "out")]):
        r = runner.invoke(app, cmd)
        assert r.exit_code == 2, r.output
        assert r.stderr.startswith(f"error: {bad}: ") and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


# -- linkfea assemble --json ----------------------------------------------------------------------

WRENCH = [10.0, -20.0, 30.0, 1000.0, -500.0, 250.0]  # N, N*mm


@pytest.fixture(scope="module")
def explicit_assembly(tmp_path_factory):
    """`linkfea assemble --json` of a study with explicit links (3-PUU, 3-PRPaR, three postures, a wrench)."""
    from test_pipeline import explicit_study

    d = tmp_path_factory.mktemp("assemble")
    study = explicit_study(d, extra=f"\n[load]\nwrench = {WRENCH}\n")
    out = d / "assembly.json"
    r = runner.invoke(app, ["assemble", str(study), "--json", str(out)])
    return study, r, out


def test_assemble_json_records(explicit_assembly):
    import numpy as np

    study, r, out = explicit_assembly
    assert r.exit_code == 0, r.output
    assert "puu" in r.stdout and "Q1" in r.stdout and "deflection" in r.stdout  # the summary table
    doc = json.loads(out.read_text())
    assert doc["schema"] == "linkfea.assembly" and doc["schema_version"] == 1
    assert doc["load"]["wrench"] == WRENCH
    assert set(doc["manipulators"]) == {"puu", "ortho"}
    w = np.array(WRENCH)
    for name, m in doc["manipulators"].items():
        assert m["type"] in ("puu", "orthoglide") and m["links"] == {"foot": "foot", "leg": "limb" if name == "puu"
                                                                      else "bar"}
        assert set(m["results"]) == {"explicit"}
        per = m["results"]["explicit"]
        assert set(per) == {"Q0", "Q1", "Q2"}
        for pn, rec in per.items():
            K, C = np.array(rec["stiffness"]), np.array(rec["compliance"])
            assert K.shape == C.shape == (6, 6)
            assert rec["rank"] == 6 and rec["singular"] is False and rec["condition_number"] > 1
            # regular posture: K C = I; round-off of a 6x6 inverse with scaled condition < 1e6,
            # checked in the unit-free form D^-1 (K C - I) D with D = sqrt(diag C)
            d = np.sqrt(np.diag(C))
            assert np.abs((K @ C - np.eye(6)) * d[None, :] / d[:, None]).max() < 1e-8
            assert np.abs(C - C.T).max() <= 1e-12 * np.abs(C).max()  # symmetric to round-off
            # the deflection is C w (independent product)
            assert np.allclose(rec["deflection"], C @ w, rtol=1e-9, atol=1e-12 * np.abs(C @ w).max())
            for q in ("translational", "rotational"):
                p = rec["principal_compliances"][q]
                V = np.array(p["directions"])  # rows = unit eigenvectors of the 3x3 block
                blk = C[:3, :3] if q == "translational" else C[3:, 3:]
                assert np.allclose(V @ V.T, np.eye(3), atol=1e-9)
                assert np.allclose(V @ blk @ V.T, np.diag(p["values"]), atol=1e-9 * np.abs(blk).max())
            assert len(rec["soft_direction"]) == 6
            # per chain: the three chains, their wrenches add up to the applied one (statics)
            chains = rec["chains"]
            assert len(chains) == 3
            total = sum(np.array(c["wrench"]) for c in chains.values())
            assert np.allclose(total, w, rtol=1e-8, atol=1e-8 * np.abs(w).max())
            for c in chains.values():
                sd, pm = c["spring_deflections"], c["passive_motions"]
                assert "act:q" in sd and sd["act:q"]["unit"] == "mm"
                assert {"foot:dx", "foot:rz"} <= set(sd) and sd["foot:rx"]["unit"] == "rad"
                assert all(set(v) == {"value", "unit"} for v in (*sd.values(), *pm.values()))
                assert pm and isinstance(c["rank_q"], int)


def test_assemble_json_is_the_results_json_record(explicit_assembly, tmp_path):
    """`linkfea run` writes the same manipulator records into results.json (one serialiser)."""
    study, r, out = explicit_assembly
    r2 = runner.invoke(app, ["run", str(study), "--out", str(tmp_path / "o")])
    assert r2.exit_code == 0, r2.output
    res = json.loads((tmp_path / "o" / "results.json").read_text())
    doc = json.loads(out.read_text())
    assert res["load"] == doc["load"]
    assert res["manipulators"] == doc["manipulators"]


def test_assemble_json_to_stdout_keeps_the_summary_off_stdout(explicit_assembly):
    study, _, out = explicit_assembly
    r = runner.invoke(app, ["assemble", str(study), "--json", "-"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)  # stdout is the JSON alone
    assert doc["manipulators"] == json.loads(out.read_text())["manipulators"]
    assert "principal translational" in r.stderr


def test_assemble_bad_study_with_json_one_line_exit_2_nothing_written(tmp_path):
    bad = tmp_path / "study.toml"
    bad.write_text('[study]\nname = "b"\n[links.a]\ncompliance = 1\n')
    out = tmp_path / "a.json"
    r = runner.invoke(app, ["assemble", str(bad), "--json", str(out)])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {bad}: links.a.compliance: ")
    assert not out.exists()


@pytest.mark.parametrize("wrench, fragment", [("[1.0, 2.0]", "[1.0, 2.0]"), ('"heavy"', "'heavy'"),
                                              ("[1, 2, 3, 4, 5, true]", "six finite numbers"),
                                              ("[1, 2, 3, 4, 5, nan]", "six finite numbers")],
                         ids=["five-numbers", "string", "bool", "nan"])
def test_assemble_bad_wrench_one_line_exit_2(tmp_path, wrench, fragment):
    from test_pipeline import explicit_study

    study = explicit_study(tmp_path, extra=f"\n[load]\nwrench = {wrench}\n")
    r = runner.invoke(app, ["assemble", str(study), "--json", str(tmp_path / "a.json")])
    assert r.exit_code == 2, r.output
    line = r.stderr.strip()
    assert "\n" not in line and line.startswith(f"error: {study}: load.wrench: ") and fragment in line
    assert not (tmp_path / "a.json").exists()


def test_assemble_posture_outside_workspace_exit_1_one_line(tmp_path):
    from test_pipeline import explicit_study

    study = explicit_study(tmp_path, postures={"far": [0.0, 400.0, 0.0]})
    r = runner.invoke(app, ["assemble", str(study), "--json", str(tmp_path / "a.json")])
    assert r.exit_code == 1, r.output
    line = r.stderr.strip()
    assert "\n" not in line and line.startswith("error: ") and "manipulators.puu" in line and "far" in line


def test_assemble_custom_chains_example(tmp_path):
    """The shipped chains example through the CLI: exit 0, its one posture, the chains' records."""
    from pathlib import Path

    ex = Path(__file__).resolve().parents[1] / "pipelines" / "custom_chains.toml"
    out = tmp_path / "c.json"
    r = runner.invoke(app, ["assemble", str(ex), "--json", str(out)])
    assert r.exit_code == 0, r.output
    m = json.loads(out.read_text())["manipulators"]["planar"]
    assert m["type"] == "chains" and m["chains"] == ["x", "y"] and m["links"] == {"x.bar": "bar", "y.bar": "bar"}
    rec = m["results"]["beam"]["home"]
    assert set(rec["chains"]) == {"x", "y"} and rec["chains"]["x"]["passive_motions"]["pin:q"]["unit"] == "rad"
