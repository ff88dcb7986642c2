"""The link stage end to end (``linkfea.characterise``): result contents, cache behaviour, VTU output,
and a coarse physics check of box and tube against the closed-form cantilever.

Reference: Timoshenko cantilever with Cowper's shear factors and the exact Saint-Venant torsion
constant (tests/closed_form.py, written independently of linkfea), in the link frame of
linkfea.conventions (C[uy,Mz] = +L²/2EIz, C[uz,My] = -L²/2EIy).

Tolerances (coarse meshes, chosen to keep these tests in seconds; the 1 % claims on fine meshes
are in tests/test_fea_validation.py):
* axial, bending, couplings: 1 %.  The solid clamp stops Poisson contraction and warping at the
  root, which makes the solid 0.2-0.5 % stiffer than beam theory, and P2 at ~10 k DOF adds
  < 0.1 % on these terms (measured 0.994-0.998 here).
* torsion, ``distributing``: 3 % on the rectangle at 11 k DOF (torsion is P2's slowest term:
  0.6 % at 29 k DOF, roughly h³); exact to 0.1 % on the circular section (no warping, and
  the P2 curved boundary is close to the circle at 12 elements per turn).
* torsion, ``rigid``: the tie restrains warping of the rectangle's far face (about 1.5 % stiffer
  than Saint-Venant on fine meshes, measurements.md), and the coarse P2 mesh adds about 1.5 %
  more stiffness (measured ratio 0.967 at 11 k DOF): the window 0.95-0.98 accepts both and
  rejects a free-warping (ratio ~1) or a wrongly tied (ratio << 0.95) result.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import importlib

import pytest

import closed_form as cf
import linkfea
from linkfea.cache import Cache, CacheWarning, cache_key
from linkfea.characterise import LinkResult, characterise, is_cached, load_compliance
from linkfea.conventions import principal_compliances
from linkfea.errors import GeometryError, InputError
from linkfea.spec import spec_from_dict

char_mod = importlib.import_module("linkfea.characterise")

BAR = {"link": {"family": "box", "length": 300.0, "width": 20.0, "height": 10.0},
       "material": {"name": "steel"}, "mesh": {"size": 6.0, "order": 2}, "reference": {"model": "rigid"}}
ROD = {"link": {"family": "tube", "length": 150.0, "outer_diameter": 10.0, "inner_diameter": 0.0},
       "material": {"name": "steel"}, "mesh": {"size": 3.0, "order": 2}, "reference": {"model": "rigid"}}

#: Terms checked against beam theory: axial, shear+bending, torsion, bending rotations, couplings.
BEAM_TERMS = [(0, 0), (1, 1), (2, 2), (4, 4), (5, 5), (1, 5), (2, 4)]


def _spec(base, **ref):
    d = json.loads(json.dumps(base))
    d["reference"].update(ref)
    return spec_from_dict(d, source=f"{d['link']['family']}.toml")


def _theory(spec):
    p, E, nu = spec.params, spec.material.E, spec.material.nu
    if spec.family == "box":
        s = cf.rectangle(p["width"], p["height"], nu)
    else:
        s = cf.tube(p["outer_diameter"], p["inner_diameter"], nu)
    return cf.cantilever_compliance(p["length"], E, E / (2 * (1 + nu)), s.A, s.Iy, s.Iz, s.J, s.ky, s.kz)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return Cache(tmp_path_factory.mktemp("char-cache"), bundled=())


@pytest.fixture(scope="module")
def bar(store):
    return characterise(_spec(BAR), cache=store)


def test_result_is_frozen_and_complete(bar):
    assert isinstance(bar, LinkResult) and not bar.cached
    with pytest.raises(dataclasses.FrozenInstanceError):
        bar.key = "x"
    assert bar.compliance.shape == bar.stiffness.shape == bar.raw.shape == (6, 6)
    assert {"mesh", "assemble", "factorise", "solve", "fit", "total"} <= set(bar.timings)
    assert {"fit_residual", "asymmetry", "min_eigenvalue"} <= set(bar.quality)
    assert bar.mesh["dofs"] == 3 * bar.mesh["nodes"] and bar.mesh["order"] == 2
    assert bar.provenance["versions"]["gmsh"] and bar.provenance["solver"]
    assert bar.key == cache_key(bar.spec)
    assert bar.fields is not None and bar.fields.cases.displacements.shape[0] == 6


def test_symmetric_positive_definite_and_inverse(bar):
    C = bar.compliance
    assert np.array_equal(C, C.T)  # symmetrised
    # Raw asymmetry is FE/solver round-off with the exact tie: ~1e-11; 1e-8 leaves margin.
    assert np.linalg.norm(bar.raw - bar.raw.T) / np.linalg.norm(bar.raw) < 1e-8
    assert np.linalg.eigvalsh(C).min() > 0
    assert np.allclose(bar.stiffness @ C, np.eye(6), atol=1e-8)


def test_box_matches_timoshenko_coarse(bar):
    C, R = bar.compliance, _theory(bar.spec)
    for i, j in BEAM_TERMS:
        assert C[i, j] == pytest.approx(R[i, j], rel=0.01), (i, j, C[i, j] / R[i, j])
    assert C[1, 5] > 0 and C[2, 4] < 0  # eq. 13 signs in the link frame
    # Rigid tie: torsion stiffer than Saint-Venant by warping restraint + coarse mesh (see the top).
    assert 0.95 < C[3, 3] / R[3, 3] < 0.98


def test_box_torsion_distributing_coarse(store):
    res = characterise(_spec(BAR, model="distributing"), cache=store)
    R = _theory(res.spec)
    assert res.compliance[3, 3] == pytest.approx(R[3, 3], rel=0.03)
    assert res.compliance[3, 3] > characterise(_spec(BAR), cache=store).compliance[3, 3]  # no added stiffness


@pytest.mark.parametrize("model", ["rigid", "distributing"])
def test_rod_matches_closed_form_coarse(model):
    res = characterise(_spec(ROD, model=model), cache=False)
    C, R = res.compliance, _theory(res.spec)
    for i, j in BEAM_TERMS:
        assert C[i, j] == pytest.approx(R[i, j], rel=0.01), (i, j, C[i, j] / R[i, j])
    # Circle: no warping, so torsion is pi D^4/32 whatever the reference model (0.1 %: P2 geometry).
    assert C[3, 3] == pytest.approx(R[3, 3], rel=1e-3)


def test_hit_served_without_fea_and_identical(bar, store, monkeypatch):
    def no_fea(*a, **k):
        raise AssertionError("FEA ran on a cache hit")

    monkeypatch.setattr(char_mod, "_compute", no_fea)
    hit = characterise(_spec(BAR), cache=store)
    assert hit.cached and hit.fields is None and "cache" in hit.timings
    assert np.array_equal(hit.compliance, bar.compliance)  # floats stored in round-trip precision
    assert np.array_equal(hit.stiffness, bar.stiffness)
    assert hit.key == bar.key and hit.mesh == bar.mesh
    # A path and overrides reach the same entry.
    p = store.root.parent / "bar.toml"
    p.write_text("[link]\nfamily='box'\nlength=300.0\nwidth=20.0\nheight=10.0\n[material]\nname='steel'\n"
                 "[mesh]\nsize=3.0\n")
    assert characterise(p, size=6.0, reference="rigid", cache=store).cached
    with pytest.raises(InputError, match="cached result"):
        hit.write_vtu(store.root.parent / "x.vtu")


def test_is_cached_agrees_with_characterise_and_computes_nothing(bar, store, tmp_path, monkeypatch):
    # the question `linkfea run` asks before choosing its executor: exactly the hits of characterise
    monkeypatch.setattr(char_mod, "_compute", lambda *a, **k: pytest.fail("is_cached meshed or solved"))
    assert is_cached(_spec(BAR), cache=store)
    assert not is_cached(_spec(BAR), size=7.5, cache=store)                # another mesh: another key
    assert not is_cached(_spec(BAR), solver="scipy", cache=store)        # the solver keys the entry too
    assert not is_cached(_spec(BAR), cache=Cache(tmp_path / "empty", bundled=()))
    assert not is_cached(_spec(BAR), cache=False)                          # no cache: never a hit


def test_miss_on_change(bar, store):
    res = characterise(_spec(BAR), size=8.0, cache=store)
    assert not res.cached and res.key != bar.key
    assert res.spec.mesh.size == 8.0


def test_corrupt_entry_recomputed(store):
    spec = _spec(BAR, model="distributing")
    first = characterise(spec, cache=store)
    (store.root / first.key / "payload.json").write_text('{"key": "%s"}' % first.key)
    with pytest.warns(CacheWarning, match="corrupt"):
        again = characterise(spec, cache=store)
    assert not again.cached
    # Remeshing may not reproduce the same mesh bit for bit (parallel HXT): equal to FE noise, 1e-3.
    assert np.allclose(again.compliance, first.compliance, rtol=1e-3, atol=1e-3 * np.abs(first.compliance).max())
    assert characterise(spec, cache=store).cached


def test_error_caches_nothing(tmp_path, monkeypatch):
    from linkfea.shapes import Plane, box

    orig = box.build
    monkeypatch.setattr(box, "build", lambda p, *, block=None: dataclasses.replace(
        orig(p, block=block), clamp=Plane((500.0, 0, 0), (1.0, 0, 0))))
    st = Cache(tmp_path / "c", bundled=())
    with pytest.raises(GeometryError, match="clamp"):
        characterise(_spec(BAR), cache=st)
    assert st.list() == [] and (not st.root.exists() or list(st.root.iterdir()) == [])


def test_json_and_vtu(store, tmp_path):
    import meshio

    # keep_fields computes afresh: the module's ``bar`` may have been served from ``store`` when
    # another test on this worker computed the same spec first.
    bar = characterise(_spec(BAR), cache=store, keep_fields=True)

    d = json.loads(bar.to_json())  # allow_nan=False inside: strict JSON
    for k in ("compliance", "stiffness", "frame", "quality", "mesh", "timings", "spec"):
        assert k in d
    assert np.array_equal(np.array(d["compliance"]), bar.compliance)
    bar.write_json(tmp_path / "r.json")
    assert json.loads((tmp_path / "r.json").read_text())["key"] == bar.key
    bar.write_vtu(tmp_path / "r.vtu")
    m = meshio.read(tmp_path / "r.vtu")
    assert len(m.points) == bar.mesh["nodes"]
    # The fields are the solver's: u_Mz at the reference nodes is the rigid rotation rz about z.
    u = m.point_data["u_Mz"]
    tip = np.isclose(m.points[:, 0], 0.0)
    rz = bar.compliance[5, 5]
    assert np.allclose(u[tip, 0], -rz * m.points[tip, 1], atol=1e-3 * rz * 10)


def test_load_compliance_for_assembler(bar, store):
    C, frame, prov = load_compliance(bar.spec, cache=store)
    assert np.array_equal(C, bar.compliance) and frame["origin"] == [0.0, 0.0, 0.0]
    assert prov["key"] == bar.key and "versions" in prov
    C2, _, _ = load_compliance(bar.key[:16], cache=store)
    assert np.array_equal(C2, C)


def test_package_level_api():
    assert linkfea.characterise is characterise
    p = principal_compliances(np.diag([3.0, 1, 2, 6, 5, 4]))
    assert p.translational.tolist() == [1.0, 2.0, 3.0] and p.rotational.tolist() == [4.0, 5.0, 6.0]


def test_bad_solver_name():
    with pytest.raises(InputError, match="solver"):
        characterise(_spec(BAR), solver="magic", cache=False)


def test_progress_called_with_stage_and_fraction():
    seen = []
    characterise(_spec(BAR), size=10.0, cache=False, progress=lambda stage, fraction: seen.append(stage))
    assert seen[0] == "mesh" and "factorise" in seen and seen[-1] == "fit"


def test_hit_path_imports_no_mesher_or_solver(bar, store):
    # The fast path of a hit is structural: neither gmsh, scikit-fem, the solver nor linkfea's
    # mesh/solve/fit stages are imported (checked in a fresh interpreter, not by timing).
    import subprocess
    import sys

    code = (
        "import sys, json; import linkfea; from linkfea.cache import Cache; from linkfea.spec import spec_from_dict\n"
        f"spec = spec_from_dict(json.loads({json.dumps(json.dumps(BAR))}))\n"
        f"r = linkfea.characterise(spec, cache=Cache({str(store.root)!r}, bundled=()))\n"
        "assert r.cached\n"
        "heavy = [m for m in ('gmsh', 'skfem', 'pypardiso', 'sksparse', 'numba', 'meshio', 'trimesh',"
        " 'sectionproperties', 'scipy.sparse', 'linkfea.mesh', 'linkfea.solve', 'linkfea.fit')"
        " if m in sys.modules]\n"
        "print(heavy)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
