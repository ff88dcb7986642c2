"""Link definition files: parsing, validation, canonical form, overrides.

The bad-input table :data:`BAD_INPUTS` is shared with ``test_cli.py``: every
case must give one :class:`InputError` whose one-line message names the file,
the field and the offending value (and, for a choice, the valid choices).
"""

from __future__ import annotations

import json
import textwrap

import pytest

from linkfea.errors import InputError
from linkfea.reference import DEFAULT_STIFFNESS_RATIO
from linkfea.spec import LinkSpec, load_link, with_overrides

BOX = """\
[link]
family = "box"
length = 300.0
width = 20.0
height = 10.0
[material]
name = "steel"
[mesh]
size = 3.0
order = 2
"""

TUBE = """\
[link]
family = "tube"
length = 300.0
outer_diameter = 20.0
inner_diameter = 16.0
[material]
E = 70000.0
nu = 0.33
[mesh]
size = 2.0
"""


def _edit(base: str, old: str, new: str) -> str:
    assert old in base, old
    return base.replace(old, new)


# (id, file text or None for a missing file, field named, fragments the message must contain)
BAD_INPUTS = [
    ("unknown-family", _edit(BOX, 'family = "box"', 'family = "cone"'), "link.family", ["'cone'", "box", "tube"]),
    ("missing-family", _edit(BOX, 'family = "box"\n', ""), "link.family", ["missing", "box"]),
    ("unknown-key", _edit(BOX, "height = 10.0", "height = 10.0\ndepth = 3.0"), "link.depth",
     ["'depth'", "length, width, height"]),
    ("unknown-section", BOX + "[meshing]\nsize = 1.0\n", "meshing", ["'meshing'", "link, material, mesh"]),
    ("unknown-mesh-key", _edit(BOX, "size = 3.0", "sizee = 3.0"), "mesh.sizee", ["'sizee'", "size, order"]),
    ("missing-dimension", _edit(BOX, "width = 20.0\n", ""), "link.width", ["missing", "mm"]),
    ("non-numeric-dimension", _edit(BOX, "width = 20.0", 'width = "wide"'), "link.width", ["'wide'", "number"]),
    ("negative-dimension", _edit(BOX, "width = 20.0", "width = -2.0"), "link.width", ["-2.0", "> 0"]),
    ("zero-dimension", _edit(BOX, "height = 10.0", "height = 0"), "link.height", ["0", "> 0"]),
    ("bool-dimension", _edit(BOX, "height = 10.0", "height = true"), "link.height", ["True", "number"]),
    ("inner-ge-outer", _edit(TUBE, "inner_diameter = 16.0", "inner_diameter = 20.0"), "link.inner_diameter",
     ["20.0", "outer_diameter"]),
    ("negative-inner", _edit(TUBE, "inner_diameter = 16.0", "inner_diameter = -1.0"), "link.inner_diameter",
     ["-1.0", ">= 0"]),
    ("E-negative", _edit(TUBE, "E = 70000.0", "E = -5.0"), "material.E", ["-5.0", "[0.001, 1e+07]"]),
    ("E-zero", _edit(TUBE, "E = 70000.0", "E = 0.0"), "material.E", ["0.0", "[0.001, 1e+07]"]),
    ("E-text", _edit(TUBE, "E = 70000.0", 'E = "stiff"'), "material.E", ["'stiff'", "number"]),
    ("nu-half", _edit(TUBE, "nu = 0.33", "nu = 0.5"), "material.nu", ["0.5", "(-1, 0.5)"]),
    ("nu-minus-one", _edit(TUBE, "nu = 0.33", "nu = -1.0"), "material.nu", ["-1.0", "(-1, 0.5)"]),
    ("nu-missing", _edit(TUBE, "nu = 0.33\n", ""), "material.nu", ["missing", "steel"]),
    ("unknown-material", _edit(BOX, 'name = "steel"', 'name = "unobtainium"'), "material.name",
     ["'unobtainium'", "aluminium, aluminium_7075, cfrp_ud, cfrp_wound_tube, steel, titanium"]),
    ("name-and-E", _edit(BOX, 'name = "steel"', 'name = "steel"\nE = 1.0'), "material", ["either"]),
    ("mesh-size-zero", _edit(BOX, "size = 3.0", "size = 0.0"), "mesh.size", ["0.0", ">= 0.001"]),
    ("mesh-size-negative", _edit(BOX, "size = 3.0", "size = -1.5"), "mesh.size", ["-1.5", ">= 0.001"]),
    ("mesh-size-text", _edit(BOX, "size = 3.0", 'size = "fine"'), "mesh.size", ["'fine'", "number"]),
    ("mesh-size-missing", _edit(BOX, "size = 3.0\n", ""), "mesh.size", ["missing"]),
    ("order-3", _edit(BOX, "order = 2", "order = 3"), "mesh.order", ["3", "1 or 2"]),
    ("order-text", _edit(BOX, "order = 2", 'order = "two"'), "mesh.order", ["'two'", "1 or 2"]),
    ("algorithm", _edit(BOX, "order = 2", 'order = 2\nalgorithm = "magic"'), "mesh.algorithm",
     ["'magic'", "hxt"]),
    ("reference-model", BOX + '[reference]\nmodel = "glued"\n', "reference.model",
     ["'glued'", "block, rigid, distributing"]),
    ("stiffness-ratio", BOX + "[reference]\nstiffness_ratio = -3.0\n", "reference.stiffness_ratio",
     ["-3.0", ">= 1 and <= 1e+08"]),
    ("missing-section", _edit(BOX, "[mesh]\nsize = 3.0\norder = 2\n", ""), "mesh", ["missing", "[mesh]"]),
    ("malformed-toml", _edit(BOX, 'family = "box"', "family = box"), None, ["malformed TOML", "line 2"]),
    ("not-a-table", "mesh = 3\n" + _edit(BOX, "[mesh]\nsize = 3.0\norder = 2\n", ""), "mesh", ["3", "table"]),
    ("missing-file", None, None, ["file not found"]),
]


def _write(tmp_path, text):
    p = tmp_path / "bad_link.toml"
    if text is not None:
        p.write_text(text)
    return p


@pytest.mark.parametrize("case_id, text, field, fragments", BAD_INPUTS, ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_one_line_names_file_field_value(tmp_path, case_id, text, field, fragments):
    path = _write(tmp_path, text)
    with pytest.raises(InputError) as ei:
        load_link(path)
    msg = str(ei.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: ")  # the file comes first
    if field is not None:
        assert f": {field}" in msg, msg  # the field is named
    for frag in fragments:
        assert frag in msg, (frag, msg)


def test_box_file_parsed(tmp_path):
    s = load_link(_write(tmp_path, BOX))
    assert s.family == "box" and dict(s.params) == {"length": 300.0, "width": 20.0, "height": 10.0,
                                                    "insert_length": 0.0}
    assert (s.material.E, s.material.nu, s.material.name) == (210000.0, 0.3, "steel")
    assert (s.mesh.size, s.mesh.order) == (3.0, 2)
    assert s.reference.model == "block" and s.reference.stiffness_ratio == DEFAULT_STIFFNESS_RATIO
    assert s.name == "bad_link"


def test_tube_defaults_and_block_thickness(tmp_path):
    s = load_link(_write(tmp_path, _edit(TUBE, "inner_diameter = 16.0\n", "")))
    assert s.params["inner_diameter"] == 0.0  # solid rod by default
    assert s.material.name is None and s.material.E == 70000.0
    assert s.mesh.order == 2
    assert s.reference.block_thickness == pytest.approx(10.0)  # tube default: half the outer diameter


def test_integer_values_accepted_as_floats(tmp_path):
    s = load_link(_write(tmp_path, _edit(BOX, "width = 20.0", "width = 20")))
    assert s.params["width"] == 20.0 and isinstance(s.params["width"], float)


def test_spec_is_frozen_and_hashable(tmp_path):
    s = load_link(_write(tmp_path, BOX))
    with pytest.raises(Exception):
        s.family = "tube"
    with pytest.raises(TypeError):
        s.params["width"] = 1.0
    assert hash(s) == hash(load_link(_write(tmp_path, BOX)))
    assert s == load_link(_write(tmp_path, BOX))


def test_canonical_json_deterministic_and_complete(tmp_path):
    s = load_link(_write(tmp_path, BOX))
    c = json.loads(s.canonical_json())
    assert set(c) == {"family", "params", "material", "mesh", "reference"}
    assert c["material"] == {"E": 210000.0, "nu": 0.3}
    assert c["mesh"] == {"size": 3.0, "order": 2, "algorithm": "hxt"}
    # Key order in the file does not matter.
    shuffled = _edit(BOX, "length = 300.0\nwidth = 20.0\nheight = 10.0", "height = 10.0\nlength = 300.0\nwidth = 20.0")
    assert load_link(_write(tmp_path, shuffled)).canonical_json() == s.canonical_json()


def test_overrides_validated_and_applied(tmp_path):
    s = load_link(_write(tmp_path, BOX))
    o = with_overrides(s, size=5.0, order=1, reference="rigid")
    assert (o.mesh.size, o.mesh.order, o.reference.model) == (5.0, 1, "rigid")
    assert o.params == s.params and o.source == s.source
    assert with_overrides(s) is s
    for kw, field in [({"size": -1.0}, "mesh.size"), ({"order": 3}, "mesh.order"),
                      ({"reference": "glue"}, "reference.model"), ({"stiffness_ratio": 0.0},
                                                                   "reference.stiffness_ratio")]:
        with pytest.raises(InputError, match=f"command line: {field}"):
            with_overrides(s, **kw)
    assert load_link(_write(tmp_path, BOX), size=4.0).mesh.size == 4.0


def test_shipped_geometry_files_load():
    from linkfea.paths import repo_root

    files = sorted((repo_root() / "geometry").glob("*.toml"))
    names = {f.stem for f in files}
    assert {"box_300x20x10", "tube_300x20x16", "tube_300x20_rod"} <= names
    for f in files:
        assert isinstance(load_link(f), LinkSpec), f


def test_materials_table_validated(tmp_path, monkeypatch):
    (tmp_path / "materials.toml").write_text("[rubber]\nE = 5.0\nnu = 0.7\n")
    monkeypatch.setenv("LINKFEA_DATA", str(tmp_path))
    from linkfea.materials import load_materials

    with pytest.raises(InputError, match=r"materials.toml: rubber.nu: 0.7"):
        load_materials()


def test_data_dir_override(tmp_path, monkeypatch):
    from linkfea import paths

    monkeypatch.setenv("LINKFEA_DATA", str(tmp_path))
    assert paths.data_dir() == tmp_path
    assert paths.bundled_compliance_dir() == tmp_path / "compliance"
    monkeypatch.delenv("LINKFEA_DATA")
    assert (paths.data_dir() / "materials.toml").is_file()


def test_tube_build_volume():
    # The tube family's OCC solid has the analytic volume (pi/4 (D^2 - d^2) L) to OCC precision.
    import math

    from linkfea.mesh import gmsh_session
    from linkfea.shapes import BlockOptions, tube

    p = {"length": 100.0, "outer_diameter": 20.0, "inner_diameter": 12.0}
    with gmsh_session() as gmsh:
        b = tube.build(p, block=BlockOptions(5.0))
        gmsh.model.occ.synchronize()
        v = gmsh.model.occ.getMass(3, b.link[0])
        vb = gmsh.model.occ.getMass(3, b.block[0])
    assert v == pytest.approx(math.pi / 4 * (400 - 144) * 100, rel=1e-9)
    assert b.volume == pytest.approx(v, rel=1e-9)
    assert vb == pytest.approx(math.pi / 4 * (400 - 144) * 5, rel=1e-9)
    assert b.length == 100.0


def test_from_dict_rebuilds_the_recorded_spec():
    # What a cache payload records (to_dict) reads back as the same spec (equal, same key), for
    # every shipped link and with non-default mesh and reference settings.
    from linkfea.paths import repo_root

    files = sorted((repo_root() / "geometry").glob("*.toml"))
    specs = [load_link(f) for f in files]
    specs.append(with_overrides(specs[0], order=1, algorithm="delaunay", reference="rigid",
                                stiffness_ratio=1e3, block_thickness=2.5, max_dofs=1000))
    for s in specs:
        back = LinkSpec.from_dict(json.loads(json.dumps(s.to_dict())))
        assert back == s and back.canonical_json() == s.canonical_json(), s.source
        assert back.source == s.source and back.material.name == s.material.name
