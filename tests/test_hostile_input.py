"""Issue #12, rules 3, 4 and 6: numbers, size guards, singular postures -- tried as a hostile user would.

* A SEEDED generator mutates valid link, study and sweep files (wrong types, booleans, out-of-bound and
  beyond-float numbers, NaN/inf, deep nesting, long strings, unknown keys, garbage bytes, truncation) and
  runs each through the CLI entry point in-process (:func:`linkfea.cli.main`).  Every case must end
  without a traceback; a refusal is exit 2 with exactly one ``error:`` line; an accepted file must hold
  only values within the documented bounds (``linkfea.bounds``).  No FEA runs: ``link`` and ``sweep``
  stop at a stub once the input is validated; ``assemble`` runs on explicit 6x6 links (no FEA).
* Each size guard refuses with the figure and the limit.
* A workspace map through the derived parallel singularity of the 3-PUU reports the compliance there as
  unbounded (JSON ``null`` + ``unbounded``), prints ``∞`` in tables, is drawn blank and is counted in the
  summary; before the fix it read the pseudo-inverse's ~2.8e-4 mm/N ("infinitely stiff").
"""

from __future__ import annotations

import copy
import json
import math
import random
from pathlib import Path

import numpy as np
import pytest

from linkfea import bounds, cli
from linkfea.cli import main
from linkfea.errors import InputError, check_array, check_number
from linkfea.pipeline import load_study
from linkfea.spec import load_link
from linkfea.sweep import load_sweep
from linkfea.sweep.sweepfile import MAX_POINTS

SEED = 20261217
REPO = Path(__file__).resolve().parents[1]


class _Accepted(Exception):
    """Raised by the stubs once the CLI has validated its input (so that no FEA runs)."""


# -- a small TOML writer (the generator writes hostile values tomllib must read back) --------------

def _val(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(float(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_val(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def _toml(doc: dict, prefix: tuple = ()) -> str:
    lines, subs = [], []
    for k, v in doc.items():
        if isinstance(v, dict) and v and all(isinstance(x, dict) for x in v.values()) or (
                isinstance(v, dict) and not prefix):
            subs.append((k, v))
        else:
            lines.append(f"{json.dumps(k)} = {_val(v)}")
    out = ""
    if prefix and lines:
        out += "[" + ".".join(json.dumps(p) for p in prefix) + "]\n"
    out += "\n".join(lines) + ("\n" if lines else "")
    for k, v in subs:
        if not isinstance(v, dict):
            continue
        out += _toml(v, prefix + (k,))
    return out


# -- base documents --------------------------------------------------------------------------------

LINK = {"link": {"family": "box", "length": 300.0, "width": 20.0, "height": 10.0},
        "material": {"E": 210000.0, "nu": 0.3},
        "mesh": {"size": 3.0, "order": 2, "max_dofs": 1500000},
        "reference": {"model": "block", "stiffness_ratio": 1e4, "block_thickness": 10.0}}

_C = np.diag([2e-5, 2e-5, 2e-5, 2e-8, 2e-8, 2e-8]).tolist()
STUDY = {"study": {"name": "fuzz", "title": "fuzz"},
         "fea": {"size": 8.0, "order": 2, "stiffness_ratio": 1e4, "max_dofs": 100000, "force": False},
         "links": {"foot": {"compliance": _C}, "leg": {"compliance": _C}},
         "manipulators": {"puu": {"type": "puu", "foot": "foot", "leg": "leg", "actuator_stiffness": 4e3,
                                  "geometry": {"foot_frame": [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]}}},
         "postures": {"Q0": [0.0, 0.0, 0.0], "Q1": [10.0, -5.0, 3.0]},
         "load": {"wrench": [100.0, 100.0, 100.0, 0.0, 0.0, 0.0]},
         "workspace": {"diagonal": {"start": -20.0, "stop": 20.0, "points": 5},
                       "slice": {"axis": "z", "value": 0.0, "range": [-20.0, 20.0], "points": 3}},
         "outputs": {"plots": False}}

SWEEP = {"sweep": {"name": "s", "link": "box.toml", "method": "grid",
                   "parameters": {"link.width": [12.0, 16.0], "link.height": {"low": 8.0, "high": 12.0, "points": 3}}}}
SWEEP_QMC = {"sweep": {"name": "q", "link": "box.toml", "method": "sobol", "samples": 8, "seed": 3,
                       "parameters": {"link.width": {"low": 12.0, "high": 20.0}}}}

HOSTILE = [True, False, "nan", "inf", "identity", "", "x" * 5000, 10 ** 400, -(10 ** 400), 1e-300, 1e300, -1e300,
           float("nan"), float("inf"), float("-inf"), 0, -1, 0.0, -0.0, 2 ** 63, 2 ** 64, 1.5, [], [1.0, 2.0],
           {"a": 1.0}, [[1.0, 0.0, 0.0]] * 3, [True, False, True], "3.0", 1e5 + 1, 1e-4, 1e8 + 1, 1e16, 7,
           [1e300] * 6, [float("nan")] * 3, [10 ** 400, 0.0, 0.0]]


def _paths(doc, prefix=()):
    """Every key path of ``doc`` (tables, leaves and list elements)."""
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append(prefix + (k,))
            out += _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out.append(prefix + (i,))
            out += _paths(v, prefix + (i,))
    return out


def _set(doc, path, value):
    d = doc
    for p in path[:-1]:
        d = d[p]
    d[path[-1]] = value


def _mutate(base: dict, rng: random.Random) -> bytes:
    """One hostile variant of ``base`` as file bytes."""
    doc = copy.deepcopy(base)
    for _ in range(rng.choice((1, 1, 1, 2))):
        paths = _paths(doc)
        op = rng.random()
        path = rng.choice(paths)
        if op < 0.65:
            _set(doc, path, copy.deepcopy(rng.choice(HOSTILE)))
        elif op < 0.8:  # an unknown key in a table
            tables = [p for p in paths if isinstance(_get(doc, p), dict)]
            t = _get(doc, rng.choice(tables)) if tables else doc
            t[rng.choice(("extra", "Size", "widht", "force ", "E2"))] = rng.choice(HOSTILE[:12])
        elif op < 0.9:  # a key removed
            parent = _get(doc, path[:-1]) if len(path) > 1 else doc
            if isinstance(parent, dict):
                parent.pop(path[-1], None)
        else:  # a number of the right kind, scaled far out
            v = _get(doc, path)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                _set(doc, path, type(v)(v * rng.choice((-1, 1e-9, 1e9, 1e30))) if v else 1e30)
    text = _toml(doc)
    r = rng.random()
    if r < 0.08:  # garbage bytes somewhere
        data = bytearray(text.encode())
        at = rng.randrange(len(data) + 1)
        return bytes(data[:at]) + bytes(rng.randrange(256) for _ in range(rng.randint(1, 12))) + bytes(data[at:])
    if r < 0.12:  # truncated
        return text.encode()[:rng.randrange(len(text) + 1)]
    if r < 0.16:  # a deep array, a 5000-digit integer, a float beyond double
        sec = rng.choice([k for k, v in doc.items() if isinstance(v, dict)] or ["x"])
        deep = rng.choice(("[" * 3000 + "]" * 3000, "[" * 40 + "1" + "]" * 40, "1" + "0" * 5000, "1e999",
                           "-1e999", "0x" + "f" * 400))
        return (text + f"\n[{json.dumps(sec)}.deep]\nv = {deep}\n").encode() if rng.random() < 0.5 else \
            text.replace("\n[", f"\nzz = {deep}\n[", 1).encode()
    return text.encode()


def _get(doc, path):
    d = doc
    for p in path:
        d = d[p]
    return d


def _run(argv, capsys):
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.err.strip().splitlines()


def _assert_refused_or_bounded(rc, err, accepted, check):
    if rc == 2 and not accepted:
        assert len(err) == 1 and err[0].startswith("error: "), err
        return "refused"
    assert accepted is not None, (rc, err)
    check(accepted)
    return "accepted"


def _in(v, lo, hi, *, lo_open=False):
    assert isinstance(v, (int, float)) and not isinstance(v, bool), v
    assert math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi, v


def _check_link(spec):
    for k in ("length", "width", "height"):
        _in(spec.params[k], bounds.LENGTH_MIN, bounds.LENGTH_MAX, lo_open=True)
    _in(spec.material.E, bounds.E_MIN, bounds.E_MAX)
    assert -1 < spec.material.nu < 0.5
    _in(spec.mesh.size, bounds.LENGTH_MIN, bounds.LENGTH_MAX)
    assert type(spec.mesh.order) is int and spec.mesh.order in (1, 2)
    assert type(spec.mesh.max_dofs) is int and 1 <= spec.mesh.max_dofs <= bounds.MAX_DOFS_LIMIT
    _in(spec.reference.stiffness_ratio, bounds.RATIO_MIN, bounds.RATIO_MAX)
    _in(spec.reference.block_thickness, bounds.LENGTH_MIN, bounds.LENGTH_MAX, lo_open=True)


def _check_study(path):
    st = load_study(path)
    for k, v in st.fea.items():
        if k in ("size",):
            _in(v, bounds.LENGTH_MIN, bounds.LENGTH_MAX)
        elif k == "stiffness_ratio":
            _in(v, bounds.RATIO_MIN, bounds.RATIO_MAX)
        elif k == "max_dofs":
            assert type(v) is int and 1 <= v <= bounds.MAX_DOFS_LIMIT
        elif k in ("force", "estimate"):
            assert type(v) is bool
    for p in st.postures.values():
        assert p.shape == (3,) and np.all(np.abs(p) <= bounds.COORD_MAX)
    if st.wrench is not None:
        assert np.all(np.abs(st.wrench) <= bounds.WRENCH_MAX)
    for e in st.links.values():
        assert type(e.multibeam_segments) is int and 1 <= e.multibeam_segments <= bounds.MAX_SEGMENTS
        if e.explicit is not None:
            assert np.all(np.isfinite(e.explicit)) and np.linalg.eigvalsh(e.explicit)[0] > 0
    for e in st.manipulators.values():
        k = e.table.get("actuator_stiffness")
        if k is not None:
            _in(k, 0, bounds.ACTUATOR_MAX, lo_open=True)
    ws = st.workspace
    if "diagonal" in ws:
        assert 2 <= ws["diagonal"]["points"] <= bounds.MAX_MAP_POINTS
    if "slice" in ws:
        assert 2 <= ws["slice"]["points"] ** 2 <= bounds.MAX_MAP_POINTS


def _check_sweep(path):
    sw = load_sweep(path)
    assert 1 <= len(sw.points) <= MAX_POINTS
    for pt in sw.points:
        for v in pt.values():
            if isinstance(v, float):
                assert math.isfinite(v) and abs(v) <= 1e15


@pytest.fixture()
def stubs(monkeypatch):
    """The CLI's heavy stages replaced by a stub that records what passed validation."""
    seen = {}

    def characterise(spec, **kw):
        seen["link"] = spec
        raise _Accepted

    def run_sweep(path, *a, **kw):
        seen["sweep"] = path
        raise _Accepted

    monkeypatch.setattr(cli, "characterise", characterise)
    monkeypatch.setattr(cli, "run_sweep", run_sweep)
    return seen


def _cases(base, n, seed):
    rng = random.Random(seed)
    return [_mutate(base, rng) for _ in range(n)]


def test_fuzzed_link_files(tmp_path, capsys, stubs):
    """130 hostile link files: refused with one line and exit 2, or accepted with values in bounds."""
    tally = {"refused": 0, "accepted": 0}
    for i, data in enumerate(_cases(LINK, 130, SEED)):
        f = tmp_path / f"l{i}.toml"
        f.write_bytes(data)
        stubs.pop("link", None)
        try:
            rc, err = _run(["link", f, "--cache", tmp_path / "c", "-q"], capsys)
        except _Accepted:
            rc, err = 0, []
        tally[_assert_refused_or_bounded(rc, err, stubs.get("link"), _check_link)] += 1
        if rc == 2:
            assert str(f) in err[0], err
    assert tally["refused"] > 90 and tally["accepted"] > 3, tally  # the generator does both


def test_fuzzed_study_files(tmp_path, capsys):
    """110 hostile study files through ``linkfea assemble`` (explicit links: no FEA)."""
    tally = {"refused": 0, "accepted": 0, "other": 0}
    for i, data in enumerate(_cases(STUDY, 110, SEED + 1)):
        f = tmp_path / f"s{i}.toml"
        f.write_bytes(data)
        rc, err = _run(["assemble", f, "--cache", tmp_path / "c", "-q", "--json", tmp_path / f"s{i}.json"], capsys)
        if rc == 0:
            _check_study(f)
            json.loads((tmp_path / f"s{i}.json").read_text())  # strict JSON came out
            tally["accepted"] += 1
        else:
            assert len(err) == 1 and err[0].startswith("error: "), err
            if rc == 1:  # not an input error: a posture outside the workspace (KinematicsError)
                assert "outside the workspace" in err[0], err
                tally["other"] += 1
            else:
                assert rc == 2, (rc, err)
                tally["refused"] += 1
    assert tally["refused"] > 70 and tally["accepted"] > 3, tally


def test_fuzzed_sweep_files(tmp_path, capsys, stubs):
    """70 hostile sweep files (grid and sobol bases): nothing runs unless every value is in bounds."""
    (tmp_path / "box.toml").write_text(_toml(LINK))
    tally = {"refused": 0, "accepted": 0}
    cases = _cases(SWEEP, 40, SEED + 2) + _cases(SWEEP_QMC, 30, SEED + 3)
    for i, data in enumerate(cases):
        f = tmp_path / f"w{i}.toml"
        f.write_bytes(data)
        stubs.pop("sweep", None)
        try:
            rc, err = _run(["sweep", f, "--out", tmp_path / "o", "--cache", tmp_path / "c", "-q"], capsys)
        except _Accepted:
            rc, err = 0, []
        tally[_assert_refused_or_bounded(rc, err, stubs.get("sweep"), _check_sweep)] += 1
    assert tally["refused"] > 40 and tally["accepted"] > 3, tally


# -- the issue's own inputs, one by one -------------------------------------------------------------

def _edit(doc, path, value):
    d = copy.deepcopy(doc)
    _set(d, path, value)
    return d


@pytest.mark.parametrize("path, value, fragment", [
    (("link", "width"), 10 ** 400, "integer of 401 digits"),
    (("mesh", "size"), 1e-300, ">= 0.001"),
    (("mesh", "size"), 1e300, "<= 100000"),
    (("material", "E"), 1e-300, "[0.001, 1e+07]"),
    (("reference", "stiffness_ratio"), 1e-300, ">= 1 and <= 1e+08"),
    (("link", "height"), True, "must be a number"),
    (("mesh", "order"), True, "must be 1 or 2"),
    (("mesh", "max_dofs"), 2.5, "whole number"),
    (("link", "length"), float("nan"), "finite"),
    (("link", "length"), "300", "must be a number"),
], ids=["int400", "size1e-300", "size1e300", "E1e-300", "ratio1e-300", "bool-height", "bool-order", "float-dofs",
        "nan", "string"])
def test_issue_link_values_one_line(tmp_path, capsys, stubs, path, value, fragment):
    f = tmp_path / "bad.toml"
    f.write_text(_toml(_edit(LINK, path, value)))
    rc, err = _run(["link", f, "-q"], capsys)
    assert rc == 2 and len(err) == 1 and err[0].startswith(f"error: {f}: {'.'.join(path)}: "), err
    assert fragment in err[0] and len(err[0]) < 300, err[0]


def test_issue_deep_array_and_long_int_one_line(tmp_path, capsys, stubs):
    for text in ("[link]\nwidth = " + "[" * 3000 + "]" * 3000 + "\n", "[link]\nwidth = 1" + "0" * 5000 + "\n"):
        f = tmp_path / "deep.toml"
        f.write_text(_toml(LINK).replace("[\"link\"]\n", "") + text)
        rc, err = _run(["link", f, "-q"], capsys)
        assert rc == 2 and len(err) == 1 and err[0].startswith(f"error: {f}: "), err


@pytest.mark.parametrize("path, value, fragment", [
    (("manipulators", "puu", "geometry", "foot_frame"), "identity", "3x3 rotation matrix"),
    (("manipulators", "puu", "geometry", "foot_frame"), [[True, 0, 0], [0, 0, -1], [0, 1, 0]], "3x3 rotation"),
    (("postures", "Q0"), [True, 0.0, 0.0], "three finite numbers"),
    (("postures", "Q0"), [10 ** 400, 0.0, 0.0], "three finite numbers"),
    (("load", "wrench"), [1e300] * 6, "six finite numbers"),
    (("links", "foot", "compliance"), [[1e-5] * 6] * 5 + [[True] * 6], "6x6"),
    (("manipulators", "puu", "actuator_stiffness"), 10 ** 400, "integer of 401 digits"),
], ids=["foot_frame-identity", "foot_frame-bool", "posture-bool", "posture-int400", "wrench-1e300",
        "compliance-bool", "actuator-int400"])
def test_issue_study_values_one_line(tmp_path, capsys, path, value, fragment):
    f = tmp_path / "bad.toml"
    f.write_text(_toml(_edit(STUDY, path, value)))
    rc, err = _run(["assemble", f, "-q", "--cache", tmp_path / "c"], capsys)
    assert rc == 2 and len(err) == 1 and err[0].startswith(f"error: {f}: "), err
    assert fragment in err[0] and ".".join(map(str, path)) in err[0], err[0]


def test_boolean_angle_in_a_chain_refused(tmp_path, capsys):
    text = (REPO / "pipelines" / "custom_chains.toml").read_text()
    text = text.replace("angle = 1.5707963267948966", "angle = true").replace(
        '"../geometry/', f'"{REPO}/geometry/')
    f = tmp_path / "chains.toml"
    f.write_text(text)
    rc, err = _run(["assemble", f, "-q", "--cache", tmp_path / "c"], capsys)
    assert rc == 2 and len(err) == 1 and "angle" in err[0] and "true" in err[0].lower(), err


def test_check_number_core():
    """The one number check: booleans, huge ints, non-finite, bounds; messages stay short."""
    for bad in (True, False, 10 ** 400, float("nan"), float("inf"), "1", None, [1]):
        with pytest.raises(InputError):
            check_number(bad, minimum=None)
    assert check_number(3, integer=True) == 3 and type(check_number(3, integer=True)) is int
    with pytest.raises(InputError, match=r"integer of 401 digits>: must be"):
        check_number(10 ** 400)
    with pytest.raises(InputError):
        check_number(1.0, minimum=1.0)  # exclusive by default
    assert check_number(1.0, minimum=1.0, exclusive=False) == 1.0
    with pytest.raises(InputError, match="entry"):
        check_array([[1.0, True]], (1, 2))
    with pytest.raises(InputError, match="nested too deeply"):
        check_array([[[1.0]]], (1, 1))


# -- size guards --------------------------------------------------------------------------------------

@pytest.mark.parametrize("path, value, figure", [
    (("workspace", "diagonal", "points"), 10_000_000, "10000000 map points"),
    (("workspace", "slice", "points"), 1001, "1001^2 = 1002001 map points"),
    (("links", "foot", "multibeam_segments"), 100000, "100000"),
])
def test_study_size_guards(tmp_path, capsys, path, value, figure):
    doc = _edit(STUDY, path, value)
    if path[0] == "links":  # segments belong to a geometry link
        doc["links"]["foot"] = {"geometry": str(REPO / "geometry" / "box_300x20x10.toml"), "models": ["beam"],
                                "multibeam_segments": value}
        doc["links"]["leg"] = {"geometry": str(REPO / "geometry" / "box_300x20x10.toml"), "models": ["beam"]}
    f = tmp_path / "big.toml"
    f.write_text(_toml(doc))
    rc, err = _run(["assemble", f, "-q", "--cache", tmp_path / "c"], capsys)
    assert rc == 2 and len(err) == 1 and figure in err[0], err
    limit = {"workspace": bounds.MAX_MAP_POINTS, "links": bounds.MAX_SEGMENTS}[path[0]]
    assert str(limit) in err[0], err


def test_posture_count_guard(tmp_path, capsys):
    doc = copy.deepcopy(STUDY)
    doc["postures"] = {f"P{i}": [0.0, 0.0, 0.0] for i in range(bounds.MAX_POSTURES + 1)}
    f = tmp_path / "many.toml"
    f.write_text(_toml(doc))
    rc, err = _run(["assemble", f, "-q", "--cache", tmp_path / "c"], capsys)
    assert rc == 2 and len(err) == 1 and f"{bounds.MAX_POSTURES + 1} postures" in err[0]
    assert str(bounds.MAX_POSTURES) in err[0]


@pytest.mark.parametrize("params, figure", [
    ({"link.width": {"low": 10.0, "high": 20.0, "points": 10 ** 9}}, "1000000000"),
    ({"link.width": [10.0 + i for i in range(200)], "link.height": [5.0 + i * 0.01 for i in range(51)]},
     "10200 design points"),
])
def test_sweep_size_guards(tmp_path, capsys, stubs, params, figure):
    (tmp_path / "box.toml").write_text(_toml(LINK))
    doc = copy.deepcopy(SWEEP)
    doc["sweep"]["parameters"] = params
    f = tmp_path / "big.toml"
    f.write_text(_toml(doc))
    rc, err = _run(["sweep", f, "--out", tmp_path / "o", "-q"], capsys)
    assert rc == 2 and len(err) == 1 and figure in err[0] and str(MAX_POINTS) in err[0], err
    assert "sweep" not in stubs


# -- singular postures ------------------------------------------------------------------------------

def _singular_study(tmp_path) -> tuple[Path, float]:
    """The 3-PUU of the study format at its derived parallel singularity on the diagonal.

    On p = t(1,1,1) the leg directions are cyclic permutations of (s, t, t)/L, s = sqrt(L² − 2t²), and
    det[u1 u2 u3] = (s − t)²(s + 2t)/L³ vanishes at t = −L/√6 (tests/test_manipulators.py): the legs are
    coplanar and the platform translates freely along n = (1,1,1)/√3."""
    from linkfea.assemble.manipulators import PUU

    L = PUU.example().leg_length
    t = -L / np.sqrt(6)
    doc = copy.deepcopy(STUDY)
    doc["study"]["name"] = "sing"
    doc["manipulators"]["puu"].pop("geometry")
    doc["postures"] = {"Q0": [0.0, 0.0, 0.0], "SING": [t, t, t]}
    doc["workspace"] = {"diagonal": {"start": t - 2.0, "stop": t + 2.0, "points": 5}}
    doc["outputs"] = {"plots": True}
    f = tmp_path / "sing.toml"
    f.write_text(_toml(doc))
    return f, t


def test_singular_posture_unbounded_everywhere(tmp_path, capsys, monkeypatch):
    import warnings

    from linkfea.report import plots

    f, t = _singular_study(tmp_path)
    # the explicit-link study runs end to end (no FEA); capture the diagonal plot's line data
    drawn = {}
    orig = plots._save

    def save(fig, path, **kw):
        if "diagonal" in str(path):
            drawn["y"] = fig.axes[0].lines[0].get_ydata().copy()
            drawn["note"] = " ".join(txt.get_text() for txt in fig.texts)
        return orig(fig, path, **kw)

    monkeypatch.setattr(plots, "_save", save)
    from linkfea.report import pictures

    machine_drawings = []
    orig_machine = pictures.machine_picture
    monkeypatch.setattr(pictures, "machine_picture",
                        lambda *a, **k: machine_drawings.append(orig_machine(*a, **k)) or machine_drawings[-1])
    out = tmp_path / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc, err = _run(["run", f, "--out", out, "--cache", tmp_path / "c", "-q"], capsys)
    assert rc == 0, err
    doc = json.loads((out / "results.json").read_text())
    rec = doc["manipulators"]["puu"]["results"]["explicit"]["SING"]
    tr = rec["principal_compliances"]["translational"]
    assert tr["values"][-1] is None and tr["unbounded"] == [False, False, True] and rec["unbounded"] is True
    assert rec["rank"] == 5
    # the unbounded direction is the null twist n = (1,1,1)/sqrt(3) (derived above), to rounding
    assert abs(abs(np.dot(tr["directions"][-1], np.ones(3) / np.sqrt(3))) - 1) < 1e-8
    assert all(v is not None and v > 0 for v in tr["values"][:2])
    reg = doc["manipulators"]["puu"]["results"]["explicit"]["Q0"]
    assert reg["unbounded"] is False and all(v is not None for v in reg["principal_compliances"]["translational"]["values"])
    # the map through the singularity: null + flag at the centre, masked, finite and large nearby
    wm = doc["workspace"]["puu"]["explicit"]["diagonal"]
    centre = 2
    assert abs(wm["coordinate"][centre] - t) < 1e-9
    assert wm["translational"][centre][-1] is None and wm["unbounded"][centre] and wm["masked"][centre]
    assert wm["rank"][centre] == 5
    near = [wm["translational"][i][-1] for i in (1, 3)]
    assert all(v is not None and v > 0.1 for v in near), near  # 1 mm away: large, finite (not ~1e-4)
    # plots: drawn blank there, with a note
    assert np.isnan(drawn["y"][centre]) and np.all(np.isfinite(np.delete(drawn["y"], centre)))
    assert "singularity" in drawn["note"] and "1 of 5" in drawn["note"]
    # the machine picture: at SING no ellipsoid axis along n (the pseudo-inverse's zero is not drawn as
    # stiff), n drawn as the unresisted direction; at Q0 the full ellipsoid, nothing unresisted
    (md,) = [d for d in machine_drawings if "SING" in d.postures]
    j = md.postures.index("SING")
    n = np.ones(3) / np.sqrt(3)
    assert md.unresisted[j].shape == (3, 1) and abs(abs(md.unresisted[j][:, 0] @ n) - 1) < 1e-8
    assert np.linalg.norm(n @ md.ellipsoid_axes[j]) < 1e-12 * np.abs(md.ellipsoid_axes[j]).max()
    q0 = md.postures.index("Q0")
    assert md.unresisted[q0].shape == (3, 0) and np.linalg.matrix_rank(md.ellipsoid_axes[q0]) == 3
    # tables and the summary
    md = next(out.glob("*.md")).read_text()
    assert "∞" in md
    assert "1 of 5 points of the diagonal map are at or near a singularity" in md
    assert "unbounded (∞)" in md


def test_singular_posture_terminal_and_assembly_json(tmp_path, capsys):
    import warnings

    f, _ = _singular_study(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["assemble", str(f), "--cache", str(tmp_path / "c"), "--json", str(tmp_path / "a.json")])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    row = [ln for ln in cap.out.splitlines() if "SING" in ln]
    assert row and "∞" in row[0] and "singular" in row[0], cap.out
    a = json.loads((tmp_path / "a.json").read_text())
    rec = a["manipulators"]["puu"]["results"]["explicit"]["SING"]
    assert rec["principal_compliances"]["translational"]["values"][-1] is None and rec["unbounded"] is True


# -- nothing non-finite is cached ---------------------------------------------------------------------

def test_nonfinite_fea_result_not_cached(tmp_path, monkeypatch):
    """A (simulated) FEA result with a NaN quality figure -- what E = 1e-300 produced before the bounds --
    is refused before the cache write: SolverError, no entry."""
    import dataclasses
    import importlib

    ch = importlib.import_module("linkfea.characterise")  # the module (linkfea.characterise is also a function)
    from linkfea.cache import Cache
    from linkfea.errors import SolverError

    f = tmp_path / "box.toml"
    f.write_text(_toml(LINK))
    spec = load_link(f)
    C = np.diag([1e-5, 1e-4, 1e-4, 1e-7, 1e-7, 1e-7])

    def fake(spec, *, key, **kw):
        fields = {fl.name: None for fl in dataclasses.fields(ch.LinkResult)}
        fields.update(spec=spec, compliance=C, stiffness=np.linalg.inv(C), raw=C, quality={"fit_residual": float("nan")},
                      mesh={}, timings={}, key=key, cached=False, provenance={}, frame={})
        return ch.LinkResult(**fields)

    monkeypatch.setattr(ch, "_compute", fake)
    cache = Cache(tmp_path / "c")
    with pytest.raises(SolverError, match="non-finite quality.fit_residual; not cached"):
        ch.characterise(spec, cache=cache)
    assert cache.list() == []


def test_principal_of_is_the_limit_of_the_regularised_inverse():
    """Reference: K_eps = K + eps n n' (n the null twist of K) inverted directly; as eps -> 0 the principal
    values of each 3x3 block of inv(K_eps) with a component along n go to +inf (one per block here) and
    the others converge to principal_of's finite values.  eps = 1e-9 of K's scale: the finite values
    agree to ~1e-6 relative (the limit is approached as O(eps))."""
    import warnings

    from linkfea.assemble.stiffness import principal_of, stiffness_report
    from linkfea.errors import SingularityWarning

    rng = np.random.default_rng(5)
    V, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    lam = np.r_[0.0, rng.uniform(1.0, 10.0, 5)]
    K = (V * lam) @ V.T
    with pytest.warns(SingularityWarning, match="rank 5"):
        ms = stiffness_report(K, length_scale=1.0)
    pc = principal_of(ms)
    assert np.isposinf(pc.translational[0, -1]) and np.isposinf(pc.rotational[0, -1])
    assert np.all(np.isfinite(pc.translational[0, :2])) and np.all(np.isfinite(pc.rotational[0, :2]))
    n = V[:, 0]
    Ce = np.linalg.inv(K + 1e-9 * np.outer(n, n))
    for blk, got, d in ((slice(0, 3), pc.translational[0], pc.translational_directions[0]),
                        (slice(3, 6), pc.rotational[0], pc.rotational_directions[0])):
        ref = np.linalg.eigvalsh(Ce[blk, blk])
        assert ref[-1] > 1e7                                    # the unbounded one, ~1/eps
        np.testing.assert_allclose(got[:2], ref[:2], rtol=1e-6)
        u = n[blk] / np.linalg.norm(n[blk])                      # its direction: n's part in the block
        assert abs(abs(d[:, -1] @ u) - 1) < 1e-9
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        reg = stiffness_report(K + np.outer(n, n), length_scale=1.0)
    from linkfea.conventions import principal_compliances
    np.testing.assert_array_equal(principal_of(reg).translational, principal_compliances(reg.C).translational)


@pytest.mark.parametrize("args, field", [
    (["--size", "nan"], "mesh.size"), (["--size", "1e400"], "mesh.size"), (["--size", "1e-300"], "mesh.size"),
    (["--max-dofs", "1" + "0" * 400], "mesh.max_dofs"), (["--stiffness-ratio", "1e-300"], "reference.stiffness_ratio"),
    (["--order", "1" + "0" * 400], "mesh.order"), (["--tolerance", "1" + "0" * 5000], "--tolerance"),
], ids=["size-nan", "size-inf", "size-tiny", "dofs-int400", "ratio-tiny", "order-int400", "tolerance-long"])
def test_cli_numeric_options_one_line(tmp_path, capsys, stubs, args, field):
    f = tmp_path / "box.toml"
    f.write_text(_toml(LINK))
    rc, err = _run(["link", f, "-q", *args], capsys)
    assert rc == 2 and len(err) == 1 and err[0].startswith("error: ") and field in err[0] and len(err[0]) < 300, err
    assert "link" not in stubs


def test_sweep_workers_bounded(tmp_path, capsys):
    (tmp_path / "box.toml").write_text(_toml(LINK))
    f = tmp_path / "s.toml"
    f.write_text(_toml(SWEEP))
    rc, err = _run(["sweep", f, "--out", tmp_path / "o", "-q", "--workers", "1" + "0" * 400], capsys)
    assert rc == 2 and len(err) == 1 and "--workers" in err[0] and str(bounds.MAX_WORKERS) in err[0], err
