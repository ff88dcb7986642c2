"""Streams (issue #12 rule 5): stdout carries only the requested result; C libraries' output goes to
the log; every warning is one documented ``warning:`` line.

References: bytes written to file descriptor 1 from C (``printf`` through ctypes, ``os.write``)
inside a gmsh session must not reach the process's stdout and must reach the log; ``linkfea link
STEP --json -`` must print exactly one JSON document.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from linkfea import cli

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable


def test_c_level_stdout_goes_to_the_log_not_to_stdout():
    code = (
        "import ctypes, logging, os, sys\n"
        "logging.basicConfig(level=logging.INFO, stream=sys.stderr, format='%(name)s|%(message)s')\n"
        "from linkfea.streams import c_stdout_to_log\n"
        "libc = ctypes.CDLL(None)\n"
        "with c_stdout_to_log('gmsh test'):\n"
        "    libc.printf(b'PLC Error: from C printf\\n')\n"
        "    os.write(1, b'*** step reader chatter\\n')\n"
        "    with c_stdout_to_log('inner'):\n"
        "        os.write(1, b'nested\\n')\n"
        "print('RESULT')\n"
    )
    r = subprocess.run([PY, "-c", code], capture_output=True, text=True, cwd=ROOT,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert r.returncode == 0, r.stderr
    assert r.stdout == "RESULT\n"
    for text in ("linkfea.gmsh|gmsh test: PLC Error: from C printf", "gmsh test: *** step reader chatter",
                 "gmsh test: nested"):
        assert text in r.stderr, r.stderr


def test_gmsh_session_output_is_captured():
    # gmsh itself, with its terminal output on (verbosity 5), inside a session: nothing on fd 1
    code = (
        "import logging, sys\n"
        "logging.basicConfig(level=logging.INFO, stream=sys.stderr, format='%(name)s|%(message)s')\n"
        "from linkfea.mesh import gmsh_session\n"
        "with gmsh_session('probe', verbosity=5) as g:\n"
        "    g.model.occ.addBox(0, 0, 0, 1, 1, 1); g.model.occ.synchronize(); g.model.mesh.generate(3)\n"
        "print('RESULT')\n"
    )
    r = subprocess.run([PY, "-c", code], capture_output=True, text=True, cwd=ROOT,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert r.returncode == 0, r.stderr
    assert r.stdout == "RESULT\n"
    assert "linkfea.gmsh|gmsh probe: Info" in r.stderr  # gmsh's chatter, in the log


def test_json_dash_is_pure_json_for_a_step_link(tmp_path):
    from linkfea.mesh import gmsh_session

    step = tmp_path / "bar.step"
    with gmsh_session() as g:
        g.model.occ.addBox(-300, -10, -5, 300, 20, 10)
        g.model.occ.synchronize()
        g.write(str(step))
    # two malformed entities: OpenCASCADE's STEP parser then prints "**** ERR StepFile : Incorrect
    # Syntax ..." to file descriptor 1 (it did, into the JSON, before linkfea.streams) and reads the rest
    text = step.read_text().replace("ENDSEC;\nEND-ISO", "#99999=CARTESIAN_POINT('',(0.,0.,0.),'oops', ));\n"
                                    "#99998=NOT_AN_ENTITY(#1);\nENDSEC;\nEND-ISO", 1)
    assert "#99999" in text
    step.write_text(text)
    toml = tmp_path / "bar.toml"
    toml.write_text('[link]\nfamily = "step"\nfile = "bar.step"\n'
                    "clamp = { plane = { point = [-300, 0, 0], normal = [1, 0, 0] } }\n"
                    "reference = { plane = { point = [0, 0, 0], normal = [1, 0, 0] } }\n"
                    '[material]\nname = "steel"\n[mesh]\nsize = 12.0\norder = 1\n[reference]\nmodel = "rigid"\n')
    r = subprocess.run([PY, "-m", "linkfea.cli", "link", str(toml), "--json", "-", "--no-cache", "-v"],
                       capture_output=True, text=True, cwd=tmp_path, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)  # the whole of stdout is one JSON document
    assert np.asarray(doc["compliance"]).shape == (6, 6)
    assert "StepFile" not in r.stdout
    assert "INFO: linkfea.gmsh: " in r.stderr and "StepFile" in r.stderr  # -v shows what OpenCASCADE printed


def test_library_warning_is_one_line_with_its_context():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        np.array([0.0]) / np.array([0.0])
    line = cli._warning_line(caught[0])
    assert line.startswith("warning: RuntimeWarning: invalid value encountered in divide (in ")
    assert "test_streams.py:" in line and "\n" not in line


def test_logged_warning_uses_the_documented_line(capsys):
    cli._setup_logging(0, 0)
    logging.getLogger("linkfea.cache").warning("result not cached: %s", "disk full")
    logging.getLogger("linkfea.cache").info("hidden at the default level")
    err = capsys.readouterr().err
    assert err == "warning: result not cached: disk full\n"
