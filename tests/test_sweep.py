"""``linkfea sweep``: sweep files, validation, Dask execution, determinism, faults, dedup, resume.

References and tolerances:

* Box bar rows against the Timoshenko cantilever (``tests/closed_form.py``: Cowper shear
  coefficient, exact Saint-Venant torsion series), 300 mm long, P2 tetrahedra of 6 mm, reference
  ``rigid``: axial, the two bending-and-shear deflections and the two bending rotations within
  1 % (the root effects of a clamped solid make it 0.3-0.5 % stiffer at L/h = 30, see
  ``test_fea_validation.py``; measured here ≤ 0.6 %).  Torsion: the rigid tie also restrains tip
  warping, a boundary condition: 0-5 % stiffer than Saint-Venant (measured 2.6-3.6 % for these
  flat sections).
* Mass against ρ·L·w·h with ρ of ``data/materials.toml`` read independently here: relative
  1e-9 (OCC's volume of a box is exact up to round-off).
* Determinism: the table of a ≥ 12-design sweep with ``--workers 1`` (local cluster) and through a
  real ``dask scheduler`` + two ``dask worker`` processes on 127.0.0.1, each with its own empty
  cache (so both compute), must be EQUAL, bit for bit, except the wall-clock ``seconds``.
* Dedup: a study sweep over ``actuator_stiffness`` alone computes each link's FEA once (counted
  by the executor: FEA runs, not cache hits).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

import closed_form as cf
from linkfea.cache import Cache
from linkfea.cli import SWEEP_FAILED_BASE, main
from linkfea.sweep import load_sweep, make_plan, run_sweep

ROOT = Path(__file__).resolve().parent.parent
E, NU = 210000.0, 0.3
G = E / (2 * (1 + NU))
L = 300.0
#: Columns that legitimately differ between runs (wall clock, and how much FEA this run did).
RUN_COLUMNS = ("seconds", "fea_computed")

BOX = """[link]
family = "box"
length = 300.0
width = 20.0
height = 10.0
[material]
name = "steel"
[mesh]
size = {size}
order = 2
max_dofs = {max_dofs}
[reference]
model = "rigid"
"""


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _box(tmp: Path, size: float = 6.0, max_dofs: int = 1500000) -> Path:
    return _write(tmp / "box.toml", BOX.format(size=size, max_dofs=max_dofs))


def _sweep(tmp: Path, params: str, head: str = 'link = "box.toml"', name: str = "s.toml") -> Path:
    return _write(tmp / name, f"[sweep]\n{head}\n[sweep.parameters]\n{params}\n")


GRID12 = '"link.width" = [14.0, 16.0, 20.0, 24.0]\n"link.height" = { low = 8.0, high = 12.0, points = 3 }'


def _cli(*args) -> int:
    return main([str(a) for a in args])


def _strip(rows):
    return [{k: v for k, v in r.items() if k not in RUN_COLUMNS} for r in rows]


# -- sweep files and validation (no FEA) ---------------------------------------------------------

@pytest.mark.parametrize("params, head, needle", [
    ('"link.widht" = [1.0]', None, None),  # a new leaf: the loader refuses it with its own list
    ('"lnk.width" = [1.0]', None, "unknown path (no table 'lnk'); valid paths: link."),
    ('"link.width" = []', None, "empty list of values"),
    ('"link.width" = { low = 12.0, high = 8.0, points = 3 }', None, "empty range"),
    ('"link.width" = { low = 8.0, high = 12.0, points = 0 }', None, "must be a whole number >= 1"),
    ('"link.width" = [1.0]', 'link = "box.toml"\nmethod = "random"', "unknown method; valid methods: grid, zip, sobol, lhs"),
    ('"link.width" = [16.0, -2.0]', None, "design 1 (link.width = -2.0)"),
    ('"material.name" = ["steel", "unobtainium"]', None, "unknown material 'unobtainium'; valid materials:"),
    ('"link.width" = { low = 8.0, high = 12.0 }', None, "needs points"),
], ids=["new-leaf", "unknown-path", "empty-list", "empty-range", "points0", "method", "bad-value", "bad-material",
        "grid-range-no-points"])
def test_bad_input_one_line_exit_2_nothing_run(tmp_path, capsys, params, head, needle):
    _box(tmp_path)
    sw = _sweep(tmp_path, params, head or 'link = "box.toml"')
    cache = tmp_path / "cache"
    rc = _cli("sweep", sw, "--out", tmp_path / "out", "--cache", cache)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("error: ") and str(sw) in err[0], err
    if needle:
        assert needle in err[0], err[0]
    else:
        assert "unknown parameter" in err[0] or "widht" in err[0]
    assert not (tmp_path / "out").exists() and not cache.exists()  # nothing run, nothing written


def test_grid_zip_and_qmc_sampling(tmp_path):
    _box(tmp_path)
    g = load_sweep(_sweep(tmp_path, GRID12))
    assert len(g.points) == 12
    assert g.points[0] == {"link.width": 14.0, "link.height": 8.0}
    assert g.points[-1] == {"link.width": 24.0, "link.height": 12.0}
    assert sorted({p["link.height"] for p in g.points}) == [8.0, 10.0, 12.0]
    z = load_sweep(_sweep(tmp_path, '"link.width" = [14.0, 16.0]\n"link.height" = [8.0, 9.0]', head='link = "box.toml"\nmethod = "zip"'))
    assert z.points == ({"link.width": 14.0, "link.height": 8.0}, {"link.width": 16.0, "link.height": 9.0})
    n = 16
    for method in ("sobol", "lhs"):
        head = f'link = "box.toml"\nmethod = "{method}"\nsamples = {n}\nseed = 3'
        params = '"link.width" = { low = 10.0, high = 30.0 }\n"material.name" = ["steel", "aluminium"]'
        a = load_sweep(_sweep(tmp_path, params, head=head))
        b = load_sweep(_sweep(tmp_path, params, head=head))
        w = np.array([p["link.width"] for p in a.points])
        assert a.points == b.points and len(w) == n  # the seed fixes the sample
        assert np.all((w >= 10.0) & (w <= 30.0))
        # both are stratified: each of n equal bins of [10, 30] holds exactly one sample
        # (LHS by construction, a scrambled Sobol' 2^4 net by its (0, m, 2)-net property)
        assert np.array_equal(np.bincount(((w - 10.0) / 20.0 * n).astype(int), minlength=n), np.ones(n))
        assert {p["material.name"] for p in a.points} == {"steel", "aluminium"}


def test_dotted_paths_of_a_study_and_unknown_path_lists_nearby(tmp_path):
    sw = _sweep(tmp_path, '"links.foot.link.widht" = [1.0]\n"manipulators.orthoglide.actuator_stiffnes" = [1.0]',
                head=f'study = "{ROOT / "pipelines/quick.toml"}"')
    from linkfea.errors import InputError

    with pytest.raises(InputError, match="link.widht|unknown"):
        make_plan(load_sweep(sw))
    sw = _sweep(tmp_path, '"links.fot.link.width" = [1.0]', head=f'study = "{ROOT / "pipelines/quick.toml"}"')
    with pytest.raises(InputError, match=r"no table 'links.fot'.*links.foot"):
        load_sweep(sw)


# -- the box-bar sweep: closed form, mass, determinism ---------------------------------------------

@pytest.fixture(scope="module")
def box12(tmp_path_factory):
    """The 12-design box sweep with --workers 1 (local cluster), its own cache."""
    tmp = tmp_path_factory.mktemp("box12")
    _box(tmp)
    sw = _sweep(tmp, GRID12)
    out = run_sweep(sw, tmp / "out", cache=tmp / "cache", workers=1, dashboard=False, plots=False)
    return tmp, sw, out


def _density(name: str) -> float:
    return tomllib.loads((ROOT / "data/materials.toml").read_text())[name]["density"]


def test_box_rows_vs_timoshenko_and_mass(box12):
    _, _, out = box12
    rows = out.run.rows
    assert len(rows) == 12 and all(r["status"] == "ok" for r in rows)
    assert out.run.summary["fea_computed"] == 12
    rho = _density("steel")
    names = ("dx_Fx", "dy_Fy", "dz_Fz", "rx_Mx", "ry_My", "rz_Mz")
    for r in rows:
        b, h = r["link.width"], r["link.height"]
        s = cf.rectangle(b, h, NU)
        k = cf.cowper_rectangle(NU)
        Ct = cf.cantilever_compliance(L, E, G, s.A, s.Iy, s.Iz, s.J, ky=k, kz=k)
        for i in (0, 1, 2, 4, 5):
            assert r[f"fea.C_{names[i]}"] / Ct[i, i] == pytest.approx(1.0, abs=0.01), (b, h, names[i])
        assert 0.95 < r["fea.C_rx_Mx"] / Ct[3, 3] < 1.0, (b, h)
        assert r["fea.t3"] == pytest.approx(max(Ct[1, 1], Ct[2, 2]), rel=0.01)
        assert r["volume_mm3"] == pytest.approx(L * b * h, rel=1e-9)
        assert r["mass_kg"] == pytest.approx(rho * L * b * h * 1e3, rel=1e-9)


def test_outputs_written(box12):
    _, _, out = box12
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    names = {p.name for p in out.files}
    assert {"results.parquet", "results.csv", "sweep.json", "report.html", "report.md"} <= names
    t = pq.read_table(out.out_dir / "results.parquet").to_pylist()
    assert _strip(t) == _strip(out.run.rows)
    c = pcsv.read_csv(out.out_dir / "results.csv").to_pylist()
    assert [r["fea.t3"] for r in c] == [r["fea.t3"] for r in t]
    doc = json.loads((out.out_dir / "sweep.json").read_text())
    assert len(doc["points"]) == 12 and doc["summary"]["designs"] == 12
    assert "Pareto front" in (out.out_dir / "report.md").read_text()
    assert not [p for p in out.out_dir.parent.iterdir() if p.name.startswith(".out.tmp-")]  # no temp left


def test_rerun_is_served_from_the_cache(box12):
    tmp, sw, out = box12
    again = run_sweep(sw, tmp / "out2", cache=tmp / "cache", workers=1, dashboard=False, plots=False)
    assert again.run.summary["fea_computed"] == 0 and again.run.summary["resumed"] == 12
    assert again.run.executor["kind"] == "none"  # no cluster started
    assert again.run.rows == out.run.rows


# -- a real scheduler and two workers on 127.0.0.1 -------------------------------------------------

def _dask(*args) -> list[str]:
    exe = Path(sys.executable).parent / "dask"
    return [str(exe), *args] if exe.exists() else [sys.executable, "-m", "dask", *args]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """``dask scheduler`` and two ``dask worker`` processes (one thread each) on 127.0.0.1 only."""
    from distributed import Client

    tmp = tmp_path_factory.mktemp("dask")
    sched_file = tmp / "scheduler.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    procs = [subprocess.Popen(_dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                    "--scheduler-file", str(sched_file)), env=env, cwd=tmp,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(300):
            if sched_file.exists() and sched_file.stat().st_size:
                break
            time.sleep(0.1)
        for i in range(2):
            procs.append(subprocess.Popen(_dask("worker", "--scheduler-file", str(sched_file), "--nthreads", "1",
                                                "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard",
                                                "--name", f"w{i}", "--local-directory", str(tmp / f"w{i}")),
                                          env=env, cwd=tmp, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(scheduler_file=str(sched_file), timeout="30s") as c:
            c.wait_for_workers(2, timeout=120)
            assert c.scheduler.address.startswith("tcp://127.0.0.1:")
        yield {"file": sched_file, "procs": procs}
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_scheduler_two_workers_same_table_bit_for_bit(box12, cluster, tmp_path):
    _, sw, ref = box12
    out = run_sweep(sw, tmp_path / "out", cache=tmp_path / "cache", scheduler=str(cluster["file"]),
                    dashboard=False, plots=False)
    assert out.run.executor["kind"] == "scheduler" and out.run.executor["workers"] == 2
    assert out.run.summary["fea_computed"] == 12  # its own empty cache: everything computed again
    assert _strip(out.run.rows) == _strip(ref.run.rows)  # floats compared with ==: to the last bit
    assert Cache(tmp_path / "cache", bundled=()).verify().clean


@pytest.mark.slow
def test_worker_killed_mid_sweep_changes_nothing(box12, cluster, tmp_path):
    import psutil

    _, sw, ref = box12
    killed = []

    def kill_one(row):
        if killed:
            return
        nanny = psutil.Process(cluster["procs"][1].pid)
        victims = nanny.children(recursive=True)
        for v in victims:  # the worker process under the nanny: the nanny restarts it
            os.kill(v.pid, signal.SIGKILL)
        killed.append(len(victims))

    out = run_sweep(sw, tmp_path / "out", cache=tmp_path / "cache", scheduler=str(cluster["file"]),
                    dashboard=False, plots=False, on_design=kill_one)
    assert killed and killed[0] >= 1
    assert all(r["status"] == "ok" for r in out.run.rows)
    assert _strip(out.run.rows) == _strip(ref.run.rows)
    assert _cli("cache", "verify", "--cache", tmp_path / "cache") == 0


@pytest.mark.slow
def test_four_concurrent_sweeps_into_one_cache(tmp_path):
    _box(tmp_path, size=8.0)
    sw = _sweep(tmp_path, '"link.width" = [16.0, 20.0, 24.0]')
    cache = tmp_path / "cache"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    procs = [subprocess.Popen([sys.executable, "-m", "linkfea.cli", "sweep", str(sw), "--out", str(tmp_path / f"o{i}"),
                               "--cache", str(cache), "--workers", "1", "--no-plots", "-q"], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for i in range(4)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, outs
    rep = Cache(cache, bundled=()).verify()
    # one valid entry per key: 3 link compliances, and (verify covers every kind) 3 design rows
    assert rep.clean and sorted(lbl for _, lbl in rep.ok) == ["sweep-designs"] * 3 + ["user"] * 3
    assert not [p for p in cache.iterdir() if p.name.startswith(".tmp-")]
    import pyarrow.parquet as pq

    tabs = [_strip(pq.read_table(tmp_path / f"o{i}" / "results.parquet").to_pylist()) for i in range(4)]
    assert all(t == tabs[0] for t in tabs)


# -- faults, resume, dedup ---------------------------------------------------------------------------

def test_failing_design_is_recorded_and_the_others_finish(tmp_path, capsys):
    _box(tmp_path, size=8.0, max_dofs=40000)
    # size 1 mm exceeds max_dofs = 40000: refused at meshing (a LinkfeaError inside the FEA task)
    sw = _sweep(tmp_path, '"mesh.size" = [8.0, 1.0, 10.0]')
    rc = _cli("sweep", sw, "--out", tmp_path / "out", "--cache", tmp_path / "cache", "--workers", "1", "--no-plots")
    err = capsys.readouterr().err
    assert rc == SWEEP_FAILED_BASE + 1, err
    import pyarrow.csv as pcsv

    rows = pcsv.read_csv(tmp_path / "out" / "results.csv").to_pylist()
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    assert "max_dofs" in rows[1]["error"] or "DOF" in rows[1]["error"]
    assert rows[0]["fea.t3"] > 0 and rows[2]["fea.t3"] > 0


def test_interrupted_sweep_resumes(tmp_path):
    _box(tmp_path, size=8.0)
    sw = _sweep(tmp_path, '"link.width" = [14.0, 16.0, 20.0, 24.0]\n"link.height" = [8.0, 12.0]')
    ref = run_sweep(sw, tmp_path / "ref", cache=tmp_path / "refcache", workers=1, dashboard=False, plots=False)
    seen = []

    def interrupt(row):
        seen.append(row["design"])
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sw, tmp_path / "out", cache=tmp_path / "cache", workers=1, dashboard=False, plots=False,
                  on_design=interrupt)
    assert not (tmp_path / "out").exists()  # nothing half-written
    out = run_sweep(sw, tmp_path / "out", cache=tmp_path / "cache", workers=1, dashboard=False, plots=False)
    s = out.run.summary
    assert s["resumed"] >= 3 and s["fea_computed"] <= 8 - 3  # the finished points are not recomputed
    assert _strip(out.run.rows) == _strip(ref.run.rows)


MINI_STUDY = """[study]
name = "mini"
[links.foot]
geometry = "foot.toml"
models = ["fea"]
[links.leg]
geometry = "leg.toml"
models = ["fea"]
[manipulators.puu]
type = "puu"
foot = "foot"
leg = "leg"
actuator_stiffness = 4.0e3
[manipulators.orthoglide]
type = "orthoglide"
foot = "foot"
leg = "leg"
actuator_stiffness = 4.0e3
[postures]
Q0 = [0.0, 0.0, 0.0]
Q1 = [-50.0, -50.0, -50.0]
[load]
wrench = [100.0, 100.0, 100.0, 0.0, 0.0, 0.0]
[workspace]
diagonal = { start = -50.0, stop = 50.0, points = 5 }
[outputs]
plots = false
"""


def _mini(tmp: Path) -> Path:
    _write(tmp / "foot.toml", BOX.format(size=8.0, max_dofs=1500000).replace("length = 300.0", "length = 100.0")
           .replace("width = 20.0", "width = 30.0").replace("height = 10.0", "height = 20.0")
           .replace('name = "steel"', 'name = "aluminium"'))
    _write(tmp / "leg.toml", BOX.format(size=8.0, max_dofs=1500000))
    return _write(tmp / "study.toml", MINI_STUDY)


def test_actuator_stiffness_sweep_runs_no_fea_after_the_first_point(tmp_path):
    _mini(tmp_path)
    sw = _sweep(tmp_path, '"manipulators.orthoglide.actuator_stiffness" = [2.0e3, 4.0e3, 8.0e3, 1.6e4]',
                head='study = "study.toml"')
    plan = make_plan(load_sweep(sw))
    assert len(plan.tasks) == 2  # one FEA task per distinct link, shared by the four points
    out = run_sweep(sw, tmp_path / "out", cache=tmp_path / "cache", workers=1, dashboard=False, plots=False)
    rows = out.run.rows
    assert all(r["status"] == "ok" for r in rows), [r.get("error") for r in rows]
    assert out.run.summary["fea_computed"] == 2
    assert [r["fea_computed"] for r in rows] == [2, 0, 0, 0]
    # the stiffer actuator can only make the machine stiffer; the 3-PUU does not change at all
    t = [r["orthoglide.fea.Q0.trans"] for r in rows]
    assert all(a > b for a, b in zip(t, t[1:]))
    assert len({r["puu.fea.Q0.trans"] for r in rows}) == 1
    # at Q0 the three actuator axes are orthogonal and C is isotropic (a triple eigenvalue); each
    # actuator spring is in series along its axis, so the compliance shifts by exactly Δ(1/K_act)
    assert t[0] - t[1] == pytest.approx(1 / 2e3 - 1 / 4e3, rel=1e-6)
    # mass: 3 x (foot + leg), foot aluminium 100x30x20, leg steel 300x20x10
    m = 3 * (_density("aluminium") * 100 * 30 * 20 + _density("steel") * 300 * 20 * 10) * 1e3
    assert rows[0]["orthoglide.link_mass_kg"] == pytest.approx(m, rel=1e-9)


def test_dotted_paths_module():
    from linkfea import dotted
    from linkfea.errors import InputError

    doc = {"link": {"width": 20.0, "height": 10.0}, "mesh": {"size": 3.0}, "links": {"foot": {"models": ["fea"]}}}
    new = dotted.assign(doc, {"link.width": 12.0, "mesh.order": 1, "links.foot.models": ["fea", "beam"]})
    assert new["link"] == {"width": 12.0, "height": 10.0} and new["mesh"] == {"size": 3.0, "order": 1}
    assert doc["link"]["width"] == 20.0 and doc["links"]["foot"]["models"] == ["fea"]  # a deep copy
    with pytest.raises(InputError, match=r"no table .lnk.\); valid paths: link\."):
        dotted.assign(doc, {"lnk.width": 1.0})
    with pytest.raises(InputError, match="not a table"):
        dotted.assign(doc, {"link.width.x": 1.0})
    with pytest.raises(InputError, match="is a table, not a value"):
        dotted.assign(doc, {"link": 1.0})
    with pytest.raises(InputError, match="dotted path"):
        dotted.split("link..width")
    assert sorted(dotted.leaf_paths(doc)) == ["link.height", "link.width", "links.foot.models", "mesh.size"]
