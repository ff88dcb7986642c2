"""The compliance cache: keys, hits, misses, corrupt entries, atomic writes.

References are structural, not numeric: a key must change when any
result-determining input changes (and only then), a stored payload must come
back bit-identical, a corrupted byte must never be served, and an interrupted
write must leave no visible entry.  No FEA runs here.
"""

from __future__ import annotations

import dataclasses
import json
import os
import warnings

import pytest

from linkfea import cache as cache_mod
from linkfea.cache import Cache, CacheWarning, cache_key, library_versions
from linkfea.characterise import load_compliance
from linkfea.errors import CacheError
from linkfea.spec import load_link, spec_from_dict, with_overrides

BOX = {
    "link": {"family": "box", "length": 300.0, "width": 20.0, "height": 10.0},
    "material": {"name": "steel"},
    "mesh": {"size": 3.0, "order": 2},
}


def _spec(**changes):
    data = json.loads(json.dumps(BOX))
    for dotted, value in changes.items():
        sec, key = dotted.split("__")
        data.setdefault(sec, {})[key] = value
    return spec_from_dict(data, source="box.toml")


def _km(tag: str) -> dict:
    """Recorded key inputs of a test entry (an entry must record what its key hashes)."""
    return {"test-entry": tag}


def _payload(i: float = 1.0, tag: str = "a"):
    # 0.1 is not exactly representable: checks round-trip precision of the stored floats.
    return {"compliance": [[0.1 * i * (r == c) for c in range(6)] for r in range(6)],
            "spec": {"family": "box", "reference": {"model": "rigid"}},
            "provenance": {"date": "now", "key_material": _km(tag)}}


@pytest.fixture()
def store(tmp_path):
    return Cache(tmp_path / "c", bundled=())


KEY = cache_mod.key_of(_km("a"))
KEY_C = cache_mod.key_of(_km("c"))
KEY_D = cache_mod.key_of(_km("d"))


# -- keys -----------------------------------------------------------------------------------------

def test_key_is_sha256_hex_and_deterministic():
    k = cache_key(_spec())
    assert len(k) == 64 and int(k, 16) >= 0
    assert k == cache_key(_spec())


def test_key_ignores_source_and_material_name():
    # Same numbers from another file, material given as E/nu instead of a name: same result, same key.
    a = _spec()
    data = json.loads(json.dumps(BOX))
    data["material"] = {"E": 210000.0, "nu": 0.3}
    b = spec_from_dict(data, source="elsewhere/other.toml")
    assert cache_key(a) == cache_key(b)


@pytest.mark.parametrize(
    "change",
    [
        {"link__length": 301.0},
        {"link__width": 21.0},
        {"link__height": 11.0},
        {"material__name": "aluminium"},
        {"mesh__size": 2.5},
        {"mesh__order": 1},
        {"mesh__algorithm": "delaunay"},
        {"reference__model": "rigid"},
        {"reference__model": "distributing"},
        {"reference__stiffness_ratio": 1e3},
        {"reference__block_thickness": 7.0},
    ],
    ids=lambda d: next(iter(d)).replace("__", "."),
)
def test_key_misses_on_any_spec_change(change):
    assert cache_key(_spec(**change)) != cache_key(_spec())


def test_key_misses_on_material_E_and_nu():
    data = json.loads(json.dumps(BOX))
    data["material"] = {"E": 210000.0, "nu": 0.3}
    base = cache_key(spec_from_dict(data))
    data["material"] = {"E": 210001.0, "nu": 0.3}
    assert cache_key(spec_from_dict(data)) != base
    data["material"] = {"E": 210000.0, "nu": 0.31}
    assert cache_key(spec_from_dict(data)) != base


def test_block_settings_do_not_change_rigid_key():
    # With the rigid tie there is no block: its ratio and thickness cannot change the result.
    a = _spec(reference__model="rigid")
    b = _spec(reference__model="rigid", reference__stiffness_ratio=1e4, reference__block_thickness=3.0)
    assert cache_key(a) == cache_key(b)


def test_key_misses_on_overrides():
    s = _spec()
    assert cache_key(with_overrides(s, size=4.0)) != cache_key(s)
    assert cache_key(with_overrides(s, reference="rigid")) != cache_key(s)
    assert cache_key(with_overrides(s)) == cache_key(s)


def test_key_misses_on_schema_version():
    s = _spec()
    assert cache_key(s, schema=cache_mod.SCHEMA_VERSION + 1) != cache_key(s)


@pytest.mark.parametrize("lib", ["linkfea", "linkfea-source", "gmsh", "scikit-fem", "numpy", "scipy", "solver"])
def test_key_misses_on_library_version(lib):
    s = _spec()
    v = library_versions()
    assert lib in v
    changed = dict(v, **{lib: "999.0"})
    assert cache_key(s, versions=changed) != cache_key(s, versions=v)
    assert cache_key(s) == cache_key(s, versions=v)


def test_key_follows_installed_versions(monkeypatch):
    s = _spec()
    before = cache_key(s)
    real = cache_mod._version
    monkeypatch.setattr(cache_mod, "_version", lambda d: "0.0.1" if d == "scipy" else real(d))
    assert cache_key(s) != before


def test_key_follows_solver_backend():
    s = _spec()
    assert cache_key(s, solver="scipy") != cache_key(s, solver="pardiso")


# -- hits and misses --------------------------------------------------------------------------------

def test_put_get_roundtrip_exact(store):
    store.put(KEY, _payload())
    got = store.get(KEY)
    assert got["compliance"] == _payload()["compliance"]  # exact: floats stored in repr precision
    assert got["key"] == KEY


def test_get_missing_is_none(store):
    assert store.get(KEY) is None


def test_hit_does_not_call_compute(store):
    calls = []

    def compute():
        calls.append(1)
        return _payload()

    first, hit1 = store.get_or_compute(KEY, compute)
    second, hit2 = store.get_or_compute(KEY, compute)
    assert (hit1, hit2) == (False, True)
    assert calls == [1]
    assert first["compliance"] == second["compliance"]


def test_compute_error_stores_nothing(store):
    def boom():
        raise RuntimeError("solver failed")

    with pytest.raises(RuntimeError):
        store.get_or_compute(KEY, boom)
    assert store.list() == []
    assert not store.root.exists() or list(store.root.iterdir()) == []


# -- corruption ------------------------------------------------------------------------------------

@pytest.mark.parametrize("damage", ["flip_byte", "truncate", "drop_digest", "drop_payload", "wrong_key"])
def test_corrupt_entry_never_served_and_recomputed(store, damage):
    entry = store.put(KEY, _payload())
    p = entry / "payload.json"
    if damage == "flip_byte":
        b = bytearray(p.read_bytes())
        i = b.index(b"0.1")
        b[i + 2] = ord("7")  # 0.1 -> 0.7: still valid JSON, only the checksum can tell
        p.write_bytes(bytes(b))
    elif damage == "truncate":
        p.write_bytes(p.read_bytes()[:40])
    elif damage == "drop_digest":
        (entry / "payload.sha256").unlink()
    elif damage == "drop_payload":
        p.unlink()
    elif damage == "wrong_key":  # a valid entry filed under another key
        os.rename(entry, store.root / KEY_D)
        entry = store.root / KEY_D
    key = entry.name
    with pytest.warns(CacheWarning, match="corrupt"):
        assert store.get(key) is None
    assert not entry.exists()  # removed
    calls = []
    fresh = _payload(2.0, "d" if damage == "wrong_key" else "a")
    got, hit = store.get_or_compute(key, lambda: calls.append(1) or fresh)
    assert not hit and calls == [1]
    assert store.get(key)["compliance"] == fresh["compliance"]


def test_verify_reports_and_removes_corrupt(store):
    store.put(KEY, _payload())
    bad = store.put(KEY_C, _payload(tag="c"))
    (bad / "payload.json").write_text("{}")
    rep = store.verify()
    assert [k for k, _ in rep.ok] == [KEY]
    assert [k for k, _, _ in rep.corrupt] == [KEY_C]
    assert not rep.clean
    assert not bad.exists()
    assert store.verify().clean


def test_bundled_store_consulted_after_user_and_verified(tmp_path):
    bundled = Cache(tmp_path / "bundled", bundled=())
    bundled.put(KEY, _payload(3.0))
    user = Cache(tmp_path / "user", bundled=(tmp_path / "bundled",))
    assert user.get(KEY)["compliance"] == _payload(3.0)["compliance"]
    user.put(KEY, _payload(4.0))
    assert user.get(KEY)["compliance"] == _payload(4.0)["compliance"]  # user store first
    # A corrupt bundled entry is reported by verify but not removed (read-only store).
    (tmp_path / "bundled" / KEY / "payload.json").write_text("{}")
    rep = user.verify()
    assert any(lbl.startswith("bundled") for _, lbl, _ in rep.corrupt)
    assert (tmp_path / "bundled" / KEY).exists()
    user.clear()
    with pytest.warns(CacheWarning):
        assert user.get(KEY) is None


# -- atomicity -------------------------------------------------------------------------------------

def test_interrupted_write_leaves_no_entry(store, monkeypatch):
    # Simulate a kill after the temp dir is fully written but before the rename.
    def killed(src, dst):
        assert os.path.exists(os.path.join(src, "payload.json"))
        raise KeyboardInterrupt

    monkeypatch.setattr(cache_mod.os, "rename", killed)
    with pytest.raises(KeyboardInterrupt):
        store.put(KEY, _payload())
    monkeypatch.undo()
    assert store.get(KEY) is None
    assert list(store.root.iterdir()) == []  # the temp dir was cleaned up
    assert store.list() == []


def test_killed_writer_leftovers_not_served_and_cleaned(store):
    # A hard kill (no cleanup) leaves a .tmp-* dir: never listed or served; verify/clear remove it.
    store.root.mkdir(parents=True)
    tmp = store.root / ".tmp-dead"
    tmp.mkdir()
    (tmp / "payload.json").write_text(json.dumps(dict(_payload(), key=KEY)))
    assert store.get(KEY) is None and store.list() == []
    assert store.verify(stale_seconds=0).removed_temp == ("user/.tmp-dead",)
    assert list(store.root.iterdir()) == []


def test_put_over_existing_entry(store):
    store.put(KEY, _payload(1.0))
    store.put(KEY, _payload(5.0))  # target exists: the existing valid entry is kept
    assert store.get(KEY) is not None
    assert len([p for p in store.root.iterdir()]) == 1


def test_put_refuses_bad_key(store):
    with pytest.raises(CacheError):
        store.put("../escape", _payload())


# -- maintenance -------------------------------------------------------------------------------------

def _twins() -> tuple[str, str]:
    """Two test tags whose keys share their first 4 hex digits (a birthday search: ~300 hashes)."""
    seen = {}
    for i in range(100000):
        k = cache_mod.key_of(_km(f"t{i}"))[:4]
        if k in seen:
            return seen[k], f"t{i}"
        seen[k] = f"t{i}"
    raise AssertionError("no twins")  # pragma: no cover


def test_list_find_clear(store):
    store.put(KEY, _payload())
    store.put(KEY_C, _payload(tag="c"))
    keys = [e.key for e in store.list()]
    assert sorted(keys) == sorted([KEY, KEY_C])
    assert store.find(KEY[:4]) == KEY
    from linkfea.errors import InputError

    with pytest.raises(InputError, match="at least 4"):
        store.find("aa")
    store.clear()
    a, b = _twins()
    store.put(cache_mod.key_of(_km(a)), _payload(tag=a))
    store.put(cache_mod.key_of(_km(b)), _payload(tag=b))
    store.put(KEY, _payload())
    with pytest.raises(InputError, match="ambiguous"):
        store.find(cache_mod.key_of(_km(a))[:4])
    keys = [e.key for e in store.list()]
    absent = next(p for p in ("ffff", "eeee", "dddd") if not any(k.startswith(p) for k in keys))
    with pytest.raises(InputError, match="no cache entry"):
        store.find(absent)
    rep = store.clear()
    assert rep.total == 3 and rep.removed["user"] == 3 and rep.not_removed == ()
    assert store.list() == []


def test_location_precedence(tmp_path, monkeypatch):
    from linkfea.paths import cache_dir

    monkeypatch.setenv("LINKFEA_CACHE", str(tmp_path / "env"))
    assert cache_dir() == tmp_path / "env"
    assert cache_dir(tmp_path / "cli") == tmp_path / "cli"
    monkeypatch.delenv("LINKFEA_CACHE")
    assert "linkfea" in str(cache_dir())


def test_load_compliance_by_key_and_spec(tmp_path):
    import numpy as np

    store = Cache(tmp_path / "c", bundled=())
    s = _spec()
    key = cache_key(s)
    payload = dict(_payload(), frame={"origin": [0, 0, 0]}, mesh={"nodes": 1}, quality={},
                   provenance={"key_material": cache_mod.key_material(s)})
    store.put(key, payload)
    C, frame, prov = load_compliance(key[:10], cache=store)
    assert np.allclose(C, 0.1 * np.eye(6)) and prov["key"] == key
    C2, _, _ = load_compliance(s, cache=store, compute=False)
    assert np.array_equal(C, C2)
    with pytest.raises(CacheError):
        load_compliance(_spec(mesh__size=9.0), cache=store, compute=False)


def test_entry_whose_key_does_not_match_its_inputs_is_corrupt(store):
    # An entry records what was hashed; a payload filed under another key (a bad copy into a
    # bundled store, a hand edit) is refused even with a valid checksum.
    from linkfea.cache import key_material, key_of

    km = key_material(_spec())
    good = key_of(km)
    assert good == cache_key(_spec())
    store.put(good, dict(_payload(), provenance={"key_material": km}))
    assert store.get(good) is not None
    wrong = "d" * 64
    store.put(wrong, dict(_payload(), provenance={"key_material": km}))
    with pytest.warns(CacheWarning, match="does not match"):
        assert store.get(wrong) is None


def test_path_parameter_keyed_by_content_not_location(tmp_path):
    # A CAD file enters the key by its name and sha256: the same file in two folders gives one key
    # (bundled entries work on every machine), an edited file gives another.
    import shutil

    from linkfea.paths import repo_root

    geo = repo_root() / "geometry"
    keys = []
    for sub in ("a", "b"):
        d = tmp_path / sub
        (d / "cad").mkdir(parents=True)
        shutil.copy(geo / "cad" / "orthoglide_foot.step", d / "cad")
        shutil.copy(geo / "orthoglide_foot_step.toml", d)
        keys.append(cache_key(load_link(d / "orthoglide_foot_step.toml")))
    assert keys[0] == keys[1]
    step = tmp_path / "b" / "cad" / "orthoglide_foot.step"
    step.write_bytes(step.read_bytes() + b"\n")
    assert cache_key(load_link(tmp_path / "b" / "orthoglide_foot_step.toml")) != keys[0]


def _package_copy(tmp_path):
    import shutil
    from pathlib import Path

    import linkfea

    pkg = Path(linkfea.__file__).resolve().parent
    fake = tmp_path / "linkfea"
    shutil.copytree(pkg, fake, ignore=shutil.ignore_patterns("__pycache__"))
    return pkg, fake


def test_source_fingerprint_follows_every_result_module(tmp_path):
    # Editing any module that can change a result (here: in a copy of the package) changes the key;
    # the rule is the package tree minus the listed presentation/consumer parts, not a hand list.
    pkg, fake = _package_copy(tmp_path)
    same = cache_mod.source_fingerprint(fake)
    assert same == cache_mod.source_fingerprint(pkg)  # an identical copy: the same fingerprint
    sources = [f.relative_to(fake).as_posix() for f in cache_mod.fingerprint_sources(fake)]
    # the modules the link stage imports, incl. the one the old hand list missed (conventions.py)
    for must in ("conventions.py", "reference.py", "spec.py", "mesh.py", "fit.py", "characterise.py",
                 "solve/__init__.py", "solve/multigrid.py", "solve/direct.py", "solve/elasticity.py",
                 "shapes/box.py", "models/multibeam.py", "materials.py"):
        assert must in sources, must
    for rel in sources:
        before = cache_mod.source_fingerprint(fake)
        with open(fake / rel, "a") as fh:
            fh.write("\n# changed\n")
        after = cache_mod.source_fingerprint(fake)
        assert after not in (before, same), rel
    assert cache_mod.library_versions()["linkfea-source"] == cache_mod.source_fingerprint()


def test_source_fingerprint_ignores_presentation_and_consumers(tmp_path):
    # Modules that only print or consume link compliances do not invalidate the cache.
    pkg, fake = _package_copy(tmp_path)
    same = cache_mod.source_fingerprint(fake)
    excluded = ["cli.py", "summary.py", "compare.py", "report/__init__.py", "assemble/chain.py",
                "pipeline/studyfile.py"]
    for rel in excluded:
        assert (fake / rel).is_file(), rel
        with open(fake / rel, "a") as fh:
            fh.write("\n# changed\n")
    (fake / "report" / "new_format.py").write_text("x = 1\n")
    assert cache_mod.source_fingerprint(fake) == same
    (fake / "new_stage.py").write_text("x = 1\n")  # a new module elsewhere is covered at once
    assert cache_mod.source_fingerprint(fake) != same


def test_sigkill_during_write_leaves_no_entry(tmp_path):
    # A real kill: a child process stops (SIGKILL) between writing its temp dir and the rename.
    import signal
    import subprocess
    import sys

    root = tmp_path / "c"
    code = (
        "import os, sys, time\n"
        "from linkfea import cache as cm\n"
        "def stall(src, dst):\n"
        "    print('written', flush=True); time.sleep(60)\n"
        "cm.os.rename = stall\n"
        f"cm.Cache({str(root)!r}, bundled=()).put({KEY!r}, {{'compliance': [[1.0]]}})\n"
    )
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "written"
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
    store = Cache(root, bundled=())
    assert store.get(KEY) is None and store.list() == []  # nothing visible
    assert len(list(root.iterdir())) == 1  # only the dead writer's .tmp-* folder
    assert len(store.verify(stale_seconds=0).removed_temp) == 1
    assert list(root.iterdir()) == []


def test_get_or_compute_refresh_recomputes_and_stores(store):
    # refresh=True (characterise(keep_fields=True)) computes although an entry exists; the store
    # keeps one valid entry (put never replaces a valid one), and a missing entry is written.
    store.put(KEY, _payload(1.0))
    calls = []
    got, hit = store.get_or_compute(KEY, lambda: calls.append(1) or _payload(6.0), refresh=True)
    assert not hit and calls == [1] and got["compliance"] == _payload(6.0)["compliance"]
    assert store.get(KEY) is not None
    other = KEY_D
    got, hit = store.get_or_compute(other, lambda: calls.append(2) or _payload(7.0, "d"), refresh=True)
    assert not hit and calls == [1, 2]
    assert store.get(other)["compliance"] == _payload(7.0)["compliance"]
