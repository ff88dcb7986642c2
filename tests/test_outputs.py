"""Output folders (linkfea.outputs; issue #12 rule 1): linkfea replaces only what it wrote.

References are the rules themselves, checked on the file system: a stranger's folder or file is
refused before any computation with everything in it byte-identical afterwards; a study name is a
file name; a second concurrent run into one folder fails; a writer killed (SIGKILL) at every step of
the report swap leaves a complete report (old or new) at the path, or, on filesystems without an
atomic exchange, one that the next run restores before anything else.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from linkfea import outputs, pipeline
from linkfea.cli import app
from linkfea.errors import InputError
from linkfea.outputs import MARKER, OutputFolder

ROOT = Path(__file__).resolve().parents[1]
C = np.diag([1e-4, 2e-4, 3e-4, 1e-7, 2e-7, 3e-7])


def _mat(M) -> str:
    return "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in row) + "]" for row in M) + "]"


def study(tmp_path: Path, *, name: str = "tiny", title: str = "tiny", fname: str | None = None) -> Path:
    """An explicit-compliance study (no FEA): runs in well under a second."""
    text = textwrap.dedent(f"""
        [study]
        name = {json.dumps(name)}
        title = {json.dumps(title)}
        [links.foot]
        compliance = {_mat(C)}
        [links.bar]
        compliance = {_mat(C)}
        [manipulators.ortho]
        type = "orthoglide"
        foot = "foot"
        leg = "bar"
        [postures]
        Q0 = [0.0, 0.0, 0.0]
        [outputs]
        plots = false
        """)
    f = tmp_path / (fname or f"{name if outputs.NAME_RE.match(name) else 'odd'}.toml")
    f.write_text(text)
    return f


def snapshot(folder: Path) -> dict:
    """Every path under ``folder`` with its bytes (folders as None)."""
    return {p.relative_to(folder).as_posix(): (None if p.is_dir() else p.read_bytes())
            for p in sorted(folder.rglob("*"))}


@pytest.fixture()
def no_compute(monkeypatch):
    """Make any computation fail loudly: a refusal must come before it."""
    def boom(*a, **k):
        raise AssertionError("computed although the output folder should have been refused")
    monkeypatch.setattr(pipeline, "resolve_links", boom)


# -- refusals -------------------------------------------------------------------------------------

def test_stranger_folder_refused_nothing_touched(tmp_path, no_compute):
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "thesis.tex").write_text("years of work")
    (docs / "sub").mkdir()
    (docs / "sub" / "data.csv").write_text("1,2\n")
    before = snapshot(docs)
    with pytest.raises(InputError, match="not a linkfea report"):
        pipeline.run(study(tmp_path), docs)
    assert snapshot(docs) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["docs", "tiny.toml"]  # no lock, no temp left


def test_rerun_replaces_its_own_report_as_a_whole(tmp_path):
    # A folder with linkfea's marker is linkfea's: replaced whole (README: do not keep your own
    # files inside a report folder); no sibling (temp, old, lock) is left.
    out = tmp_path / "rep"
    pipeline.run(study(tmp_path), out)
    assert json.loads((out / MARKER).read_text())["kind"] == "study"
    res = pipeline.run(study(tmp_path, title="second"), out)
    assert res.out_dir == out.resolve() and "second" in (out / "study.toml").read_text()
    assert not any(p.name.startswith((".rep.tmp-", ".rep.old-", ".rep.lock")) for p in tmp_path.iterdir())


@pytest.mark.parametrize("where", ["dot", "cwd-parent", "file"])
def test_dot_parent_and_file_refused(tmp_path, monkeypatch, no_compute, where):
    work = tmp_path / "work"
    work.mkdir()
    (work / "keep.txt").write_text("mine")
    f = study(work)
    monkeypatch.chdir(work)
    target = {"dot": ".", "cwd-parent": "..", "file": "keep.txt"}[where]
    before = snapshot(tmp_path)
    r = CliRunner().invoke(app, ["run", str(f), "--out", target])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --out: "), r.stderr
    assert "Traceback" not in r.output
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("name", ["..", ".", "", "a/b", "../escape", "/abs", ".hidden", "x" * 129])
def test_study_name_is_a_file_name(tmp_path, monkeypatch, no_compute, name):
    f = study(tmp_path, name=name, fname="s.toml")
    monkeypatch.chdir(tmp_path)
    before = snapshot(tmp_path)
    r = CliRunner().invoke(app, ["run", str(f)])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "study.name" in lines[0] and "never a path" in lines[0], r.stderr
    assert snapshot(tmp_path) == before


def test_empty_folder_accepted_and_default_name_works(tmp_path, monkeypatch):
    empty = tmp_path / "empty"
    empty.mkdir()
    pipeline.run(study(tmp_path), empty)
    assert (empty / "results.json").is_file()
    monkeypatch.chdir(tmp_path)
    res = pipeline.run(study(tmp_path))
    assert res.out_dir == (tmp_path / "out" / "tiny").resolve()


def test_sweep_outputs_follow_the_same_rule(tmp_path):
    from linkfea.sweep.results import check_out_dir, write_outputs

    out = tmp_path / "sw"
    write_outputs(out, {"sweep.json": "{}\n", "plots/a.png": b"x"})
    assert json.loads((out / MARKER).read_text())["kind"] == "sweep"
    write_outputs(out, {"sweep.json": "{\"v\": 2}\n"})  # replaced as a whole: the old plots/ are gone
    assert not (out / "plots").exists() and (out / "sweep.json").read_text() == "{\"v\": 2}\n"
    stranger = tmp_path / "stranger"
    stranger.mkdir()
    (stranger / "sweep.json").write_text("mine")  # looks like a sweep output, but has no marker
    with pytest.raises(InputError, match="not a linkfea report"):
        check_out_dir(stranger)
    with pytest.raises(InputError, match="not a linkfea report"):
        write_outputs(stranger, {"sweep.json": "{}"})
    assert (stranger / "sweep.json").read_text() == "mine"
    rep = tmp_path / "rep"
    pipeline.run(study(tmp_path), rep)
    with pytest.raises(InputError, match="study output, not a sweep"):
        check_out_dir(rep)


# -- the lock ---------------------------------------------------------------------------------------

def test_second_concurrent_run_fails_with_a_clear_message(tmp_path, no_compute):
    out = tmp_path / "rep"
    with OutputFolder(out, "study"):  # another run holds the folder (flock: per open file)
        with pytest.raises(InputError, match="another linkfea run is writing this folder"):
            pipeline.run(study(tmp_path), out)
    assert not (tmp_path / ".rep.lock").exists()  # released and removed


def test_second_concurrent_run_in_another_process(tmp_path):
    out = tmp_path / "rep"
    code = ("import sys, time\nfrom linkfea.outputs import OutputFolder\n"
            f"with OutputFolder({str(out)!r}, 'study'):\n    print('locked', flush=True); time.sleep(60)\n")
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert child.stdout.readline().strip() == "locked"
        r = CliRunner().invoke(app, ["run", str(study(tmp_path)), "--out", str(out)])
        assert r.exit_code == 2 and "another linkfea run is writing this folder" in r.stderr, r.output
    finally:
        child.kill()
        child.wait()
    pipeline.run(study(tmp_path), out)  # the kernel released the killed holder's lock
    assert (out / "results.json").is_file()


# -- kills during the swap --------------------------------------------------------------------------

def _run_and_kill(study_file: Path, out: Path, step: str, env_extra: dict) -> None:
    code = ("import sys\nfrom linkfea import pipeline\n"
            f"pipeline.run({str(study_file)!r}, {str(out)!r})\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT), LINKFEA_TEST_SWAP_PAUSE=f"{step}:60", **env_extra)
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        line = child.stdout.readline().strip()
        assert line == f"linkfea-test-step {step}", line
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()


def _complete_report(out: Path) -> str:
    """The report's title ('old'/'new') after checking it is complete."""
    assert json.loads((out / MARKER).read_text())["kind"] == "study"
    json.loads((out / "results.json").read_text())
    assert (out / "report.html").is_file() and (out / "report.md").is_file()
    return "new" if 'title = "new"' in (out / "study.toml").read_text() else "old"


@pytest.mark.parametrize("step,fallback,expect", [
    ("built", False, "old"), ("exchanged", False, "new"),        # renameat2(RENAME_EXCHANGE)
    ("built", True, "old"), ("moved-old", True, "old"), ("installed", True, "new"),  # two renames
])
def test_kill_at_every_step_of_the_swap_leaves_a_report(tmp_path, step, fallback, expect):
    out = tmp_path / "rep"
    pipeline.run(study(tmp_path, title="old", fname="old.toml"), out)
    new = study(tmp_path, title="new", fname="new.toml")
    _run_and_kill(new, out, step, {"LINKFEA_TEST_NO_EXCHANGE": "1"} if fallback else {})
    if step == "moved-old":
        # between the two renames: the old report waits in .rep.old-*; the next run (or any
        # OutputFolder on this path) restores it first, under the lock
        assert not out.exists() and any(p.name.startswith(".rep.old-") for p in tmp_path.iterdir())
        with OutputFolder(out, "study"):
            pass
    assert _complete_report(out) == expect
    pipeline.run(new, out)  # the next run cleans the killed run's siblings and writes the new report
    assert _complete_report(out) == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new.toml", "old.toml", "rep"]


def test_kill_on_a_first_run_leaves_nothing_half_written(tmp_path):
    out = tmp_path / "rep"
    _run_and_kill(study(tmp_path), out, "built", {})
    assert not out.exists()  # never a partial report at the path
    pipeline.run(study(tmp_path), out)
    assert _complete_report(out) == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep", "tiny.toml"]
