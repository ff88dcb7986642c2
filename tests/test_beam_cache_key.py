"""The pipeline's cache of beam and multi-beam models misses whenever what determines them changes.

Independent reference: the key is a hash; a miss is the key changing.  Each case changes one
input and must give a different key; the same inputs must give the same key.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from linkfea import cache as cache_mod
from linkfea.pipeline import links
from linkfea.spec import load_link

GEOMETRY = Path(__file__).resolve().parents[1] / "geometry" / "box_300x20x10.toml"
BASE = {"segments": 4, "theory": "timoshenko", "placement": "features", "cuts": 3, "openings": True}


def test_same_inputs_same_key():
    spec = load_link(GEOMETRY)
    assert links._beam_key(spec, "multibeam", BASE) == links._beam_key(spec, "multibeam", dict(BASE))


@pytest.mark.parametrize("change", [{"segments": 8}, {"placement": "uniform"}, {"cuts": 5},
                                    {"openings": False}, {"theory": "euler"}], ids=lambda c: next(iter(c)))
def test_every_multibeam_setting_keys(change):
    spec = load_link(GEOMETRY)
    assert links._beam_key(spec, "multibeam", BASE) != links._beam_key(spec, "multibeam", {**BASE, **change})


def test_model_source_code_keys(monkeypatch):
    spec = load_link(GEOMETRY)
    before = links._beam_key(spec, "multibeam", BASE)
    monkeypatch.setattr(links, "source_fingerprint", lambda root=None: "edited")  # the name links calls
    assert links._beam_key(spec, "multibeam", BASE) != before


def test_model_fingerprint_covers_the_models_package(tmp_path):
    pkg = Path(cache_mod.__file__).resolve().parent
    fake = tmp_path / "linkfea"
    shutil.copytree(pkg, fake, ignore=shutil.ignore_patterns("__pycache__"))
    same = cache_mod.source_fingerprint(fake)
    assert same == cache_mod.source_fingerprint(pkg)
    (fake / "models" / "multibeam.py").write_text("# edited\n", encoding="utf-8")
    assert cache_mod.source_fingerprint(fake) != same
