"""``linkfea calibrate --workers N``: the starts and the FEA confirmation on the sweep's Dask engine.

References and tolerances
-------------------------
* Reference: the same calibration run serially in this process.  The fit's starts run as tasks of
  :func:`linkfea.calibrate.fit.start_task` and the FEA as tasks of the sweep's
  :func:`linkfea.sweep.tasks.fea_task` — the same functions, native threads pinned to one in both
  cases — so the results must be EQUAL, bit for bit (tolerance 0): every start's end point, cost
  and evaluation count, the best parameters, the predicted targets and, with FEA (slow), every
  link compliance computed afresh by each run in its own empty cache.
* The cluster is a real :class:`distributed.LocalCluster` of 2 worker processes on 127.0.0.1,
  started by :func:`linkfea.calibrate.run.calibrate` and stopped by it before it returns: the
  test checks that it ran there (``executor``) and that no worker process is left afterwards.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import psutil
import pytest

from linkfea.calibrate.run import calibrate
from linkfea.cli import main

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "pipelines" / "orthoglide.toml"

BODY = """
[fit]
starts = 3
seed = 2
[confirm]
fea = true
size = 10.0
[[free]]
name = "K_act"
path = "manipulators.orthoglide.actuator_stiffness"
bounds = [1e3, 1e5]
[[free]]
name = "bar_height"
path = "links.parallelogram_bar.link.bar_height"
bounds = [6.0, 27.0]
[[free]]
name = "tool_offset"
path = "manipulators.orthoglide.geometry.tool_offset.0"
bounds = [5.0, 120.0]
""" + "".join(f"""
[[targets]]
manipulator = "orthoglide"
posture = "{p}"
block = "{b}"
value = {v!r}
digits = 3
""" for p, b, v in (("Q0", "translational", 2.78e-4), ("Q0", "rotational", 1.94e-7), ("Q1", "translational", 9.86e-4),
                    ("Q1", "rotational", 2.06e-7), ("Q2", "translational", 21.2e-4), ("Q2", "rotational", 2.65e-7)))


def _file(tmp_path):
    f = tmp_path / "cal.toml"
    f.write_text(f'[calibration]\nname = "dask"\nstudy = "{STUDY.as_posix()}"\n' + BODY, encoding="utf-8")
    return f


def _children() -> dict[int, str]:
    """This process's descendants, pid -> command line, without multiprocessing's own helpers (its
    resource tracker / fork server live as long as this process, whoever started them)."""
    out = {}
    for p in psutil.Process().children(recursive=True):
        try:
            cmd = " ".join(p.cmdline())
        except psutil.Error:
            continue
        if "resource_tracker" not in cmd and "forkserver" not in cmd:
            out[p.pid] = cmd
    return out


def _same_fit(a, b):
    assert len(a.starts) == len(b.starts) == 3
    for s, t in zip(a.starts, b.starts):
        assert np.array_equal(s.start, t.start)
        assert np.array_equal(s.x, t.x)
        assert s.cost == t.cost and s.nfev == t.nfev and s.status == t.status
        assert np.array_equal(s.history, t.history)
    assert np.array_equal(a.x, b.x)
    assert np.array_equal(a.predicted, b.predicted)
    assert np.array_equal(a.ident.singular_values, b.ident.singular_values)


def test_starts_on_two_local_workers_equal_serial(tmp_path):
    f = _file(tmp_path)
    serial = calibrate(f, fea=False, readings=False, cache=False)
    before = _children()
    dist = calibrate(f, fea=False, readings=False, cache=False, workers=2)
    assert dist.executor["kind"] == "local" and dist.executor["workers"] == 2
    assert dist.executor["address"].startswith("tcp://127.0.0.1:")
    assert serial.executor["kind"] == "none"
    _same_fit(serial.fit, dist.fit)
    left = {p: c for p, c in _children().items() if p not in before}
    assert not left, f"processes left running: {left}"


@pytest.mark.slow
def test_fea_confirmation_on_two_local_workers_equal_serial(tmp_path):
    f = _file(tmp_path)
    serial = calibrate(f, fea=True, readings=False, cache=tmp_path / "c1")
    dist = calibrate(f, fea=True, readings=False, cache=tmp_path / "c2", workers=2)
    assert dist.executor["kind"] == "local"
    assert set(serial.confirmation.links) == set(dist.confirmation.links) == {"foot", "parallelogram_bar"}
    for ln in serial.confirmation.links:  # each run computed its FEA afresh in its own cache
        assert np.array_equal(serial.confirmation.links[ln], dist.confirmation.links[ln]), ln
    for ln in serial.corrections:
        assert np.array_equal(serial.corrections[ln], dist.corrections[ln]), ln
    _same_fit(serial.fit, dist.fit)
    assert np.array_equal(serial.confirmation.predicted, dist.confirmation.predicted)
    _same_fit(serial.confirmation.refit, dist.confirmation.refit) if len(serial.confirmation.refit.starts) == 3 \
        else np.testing.assert_array_equal(serial.confirmation.refit.x, dist.confirmation.refit.x)


def test_cli_bad_workers_one_line_exit_2(tmp_path, capsys):
    f = _file(tmp_path)
    out = tmp_path / "out"
    assert main(["calibrate", str(f), "--no-fea", "--workers", "0", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "--workers" in err[0], err
    assert not out.exists()


def test_cli_unreachable_scheduler_one_line_exit_2(tmp_path, capsys):
    f = _file(tmp_path)
    out = tmp_path / "out"
    assert main(["calibrate", str(f), "--no-fea", "--scheduler", "127.0.0.1:1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "--scheduler" in err[0], err
    assert not out.exists()
