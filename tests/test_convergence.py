"""Discretisation-error estimates (linkfea.convergence) against known and measured errors.

References and tolerances
-------------------------
* Synthetic sequences ``c(h) = c∞ + a h^p`` (closed form): the observed order and ``c∞`` are
  recovered to 1e-9 (a root find on smooth functions); the estimate is exactly ``Fs = 1.25`` times
  the true error for ``p ≤ 2`` and larger (the order is capped at 2 for the estimate) above.
* Box cantilever 300×20×10 mm (steel, pseudo-rigid block), nested ladders (base mesh 32 mm and
  24 mm refined 0, 1, 2 times: finest 43 k and 77 k DOF): the "true" error of the finest level is
  measured against a plain mesh of 203 k DOF (size 1.9 mm), itself ~1e-4 (axial, bending) to ~8e-4
  (torsion) from converged (docs/error-estimates.md).  Measured true/estimate at 77 k DOF over the
  axial, bending, coupling and torsion terms: 0.25–0.57 (0.36–0.87 against the extrapolation of the
  next nested window, k = 1, 2, 3).  Asserted: within [1/8, 2] — at most 2× optimistic (the
  reference's own error is up to half the smallest measured errors) and at most 8× pessimistic.
* L-bracket (re-entrant edge), nested ladder of base 8 mm (2.4 k, 15 k, 104 k DOF); the reference is
  the next refinement of the same base (777 k DOF).  It is not converged itself (slow convergence),
  and nested errors decrease monotonically here, so the error measured against it is a LOWER bound
  of the true one: asserted estimate ≥ measured (measured estimate/measured 1.77–2.17) and
  estimate ≤ 15× measured.  The observed orders of the nested ladders: the bracket's in-plane
  terms (1.35, 1.40) below the bar's bending terms (1.69–1.76) by more than 0.15.
* Tolerance runs (a 120 mm box, so that a fourth level stays small): the estimated error of the
  returned value is below the tolerance; the second, tighter call reuses the first call's three
  levels (counted through the cache-hit flags) and computes one.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from linkfea.characterise import characterise
from linkfea.cli import app
from linkfea.convergence import (
    ASYMPTOTIC,
    FALLBACK_SAFETY,
    NOISE_FLOOR,
    ORDER_HIGH,
    ORDER_LOW,
    OSCILLATING,
    SAFETY,
    STRUCTURAL_ZERO,
    base_size,
    converge,
    effective_sizes,
    estimate,
    estimate_term,
    fit_order,
    ladder_size,
    level_spec,
)
from linkfea.errors import InputError
from linkfea.spec import check_tolerance, load_link, with_overrides

ROOT = Path(__file__).resolve().parents[1]
BOX = ROOT / "geometry" / "box_300x20x10.toml"
LB = ROOT / "geometry" / "l_bracket.toml"
runner = CliRunner()

#: The bracket of true/estimate on the bar (see the module docstring).
BRACKET = (1 / 8, 2.0)
#: How much larger than the error measured against the 181 k DOF mesh the bracket's estimate may be:
#: measured up to 12x (ry/My at 21 k DOF, observed order 0.8, whose Richardson factor is ~4 and whose
#: measured error understates the true one, the reference converging slowly itself).
LB_PESSIMISM = 15.0
#: The L-bracket ladder's finest nominal size (base mesh 8 mm: 2.4 k, 15 k, 95 k DOF; reference k = 3).
LB_FINEST = 2.0
#: Tolerances of the bar's counted reuse test (from 8 mm): met by three levels, then by four.
BOX_LOOSE, BOX_TIGHT = 0.03, 0.005
#: The bar's terms: axial, bending (two planes), torsion, bending rotations and the couplings.
BAR_TERMS = [(0, 0), (1, 1), (2, 2), (3, 3), (4, 4), (5, 5), (1, 5), (2, 4)]


# -- the rules on closed-form sequences -----------------------------------------------------------

H = [1.0, 0.77, 0.61]   # non-constant ratios, as gmsh's DOF-based sizes are


@pytest.mark.parametrize("p", [0.8, 1.0, 2.0, 3.0, 4.0, 4.9])
def test_exact_power_law_recovered(p):
    c_inf, a = 2.5, -0.3
    vals = [c_inf + a * h ** p for h in H]
    t = estimate_term(vals, H, floor=0.0)
    assert t.flag == ASYMPTOTIC
    assert t.order == pytest.approx(p, abs=1e-9)
    assert t.extrapolated == pytest.approx(c_inf, rel=1e-9)
    true = abs(vals[-1] - c_inf) / c_inf
    if p <= 2.0:
        assert t.error == pytest.approx(SAFETY * true, rel=1e-9)
    else:  # the estimate uses order 2: more conservative
        assert t.error > SAFETY * true
    # the extrapolated value is exact here; its uncertainty is the spread between the orders
    assert t.error_extrapolated >= (SAFETY - 1) * true * 0.999


def test_oscillating_levels_fall_back_to_three_times_the_largest_difference():
    t = estimate_term([1.0, 1.01, 1.005], H, floor=0.0)
    assert t.flag == OSCILLATING and math.isnan(t.order)
    assert t.extrapolated == 1.005
    assert t.error == pytest.approx(FALLBACK_SAFETY * 0.01 / 1.005)


def test_order_outside_the_asymptotic_range_is_flagged():
    low = estimate_term([1.0, 1.001, 1.002], H, floor=0.0)  # equal steps on shrinking h: p < 0.5
    assert low.flag == ORDER_LOW and low.error == pytest.approx(FALLBACK_SAFETY * 0.001 / 1.002, rel=1e-6)
    high = estimate_term([2.0 + h ** 8 for h in H], H, floor=0.0)
    assert high.flag == ORDER_HIGH and high.order == pytest.approx(8.0, abs=1e-6)
    assert high.error == pytest.approx(FALLBACK_SAFETY * (H[0] ** 8 - H[1] ** 8) / (2 + H[2] ** 8))


def test_noise_floor_and_structural_zeros():
    t = estimate_term([1.0, 1.0 + 1e-9, 1.0 + 1.5e-9], H)
    assert t.error == NOISE_FLOOR
    C = np.diag([1e-5, 6e-3, 2.5e-2, 8e-7, 8.5e-7, 2e-7])
    C[1, 5] = C[5, 1] = 3e-5          # a genuine coupling (0.87 of its bound)
    levels = []
    rng = np.random.default_rng(1)
    for h in H:
        Ck = C * (1 + 0.01 * h ** 2)
        noise = rng.normal(size=(6, 6)) * 1e-8 * np.sqrt(np.outer(np.diag(C), np.diag(C)))
        levels.append(Ck + noise + noise.T)
    dofs = [int(round(h ** -3 * 1e4)) for h in H]
    e = estimate(levels, dofs)
    assert e.terms[0][1].flag == STRUCTURAL_ZERO and e.error[0, 1] == 0.0
    assert e.terms[1][5].flag == ASYMPTOTIC
    assert e.order[1, 5] == pytest.approx(2.0, abs=0.01)
    # every entry scaled alike: the headline (worst over load directions) equals the common error
    assert e.headline == pytest.approx(e.worst_diagonal, rel=1e-3)
    assert e.headline == pytest.approx(SAFETY * 0.01 * H[2] ** 2, rel=2e-3)  # error relative to C∞


def test_effective_sizes_and_ladder():
    assert effective_sizes([1000, 8000]) == pytest.approx([0.1, 0.05])
    assert ladder_size(4.5, -2) == 18.0 and ladder_size(4.5, 1) == 2.25 and base_size(4.5) == 18.0
    p, c = fit_order([3.0 + 0.2 * h ** 2.5 for h in H + [0.5]], H + [0.5])
    assert p == pytest.approx(2.5, abs=0.011) and c == pytest.approx(3.0, rel=1e-3)


@pytest.mark.parametrize("text, value", [("0.5%", 0.005), ("0.005", 0.005), (0.02, 0.02), ("1e-3", 0.001),
                                         (" 2 % ", 0.02)])
def test_check_tolerance(text, value):
    assert check_tolerance(text) == pytest.approx(value)


@pytest.mark.parametrize("bad", ["0", "-1%", "100%", "1", "1.5", "abc", "nan", "%", "inf"])
def test_bad_tolerance_on_the_command_line(tmp_path, bad):
    root = tmp_path / "cache"
    r = runner.invoke(app, ["link", str(BOX), "--tolerance", bad, "--cache", str(root)])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --tolerance: "), r.stderr
    assert "> 0 and < 1" in lines[0] and "Traceback" not in r.output
    assert not root.exists() or list(root.iterdir()) == []


@pytest.mark.parametrize("bad", ["0.0", "1.0", "\"lots\"", "true"])
def test_bad_tolerance_in_the_file(tmp_path, bad):
    geo = tmp_path / "bar.toml"
    geo.write_text(BOX.read_text().replace("order = 2", f"order = 2\ntolerance = {bad}"))
    r = runner.invoke(app, ["link", str(geo), "--cache", str(tmp_path / "c")])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {geo}: mesh.tolerance: "), r.stderr


def test_file_tolerance_is_read_and_not_part_of_the_key(tmp_path):
    from linkfea.cache import cache_key

    geo = tmp_path / "bar.toml"
    geo.write_text(BOX.read_text().replace("order = 2", "order = 2\ntolerance = \"0.5%\""))
    spec = load_link(geo)
    assert spec.mesh.tolerance == 0.005
    assert cache_key(spec) == cache_key(load_link(BOX))


# -- FEA: the bar and the L-bracket against finer meshes -------------------------------------------

@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("conv-cache")


@pytest.fixture(scope="module")
def box_reference(cache):
    return characterise(BOX, size=1.9, cache=cache).compliance


def _true(C, ref):
    return np.abs(C - ref) / np.abs(ref)


@pytest.mark.slow
@pytest.mark.parametrize("finest", [8.0, 6.0], ids=["43k", "77k"])
def test_box_estimate_brackets_the_true_error(cache, box_reference, finest):
    conv = converge(with_overrides(load_link(BOX), size=finest), cache=cache)
    base = 4 * finest
    assert [lv.size for lv in conv.levels] == [base, base / 2, base / 4]
    assert [lv.refine for lv in conv.levels] == [0, 1, 2]
    assert conv.levels[-1].dofs <= 100_000
    est = conv.estimate
    true = _true(conv.levels[-1].compliance, box_reference)
    for i, j in BAR_TERMS:
        ratio = true[i, j] / est.error[i, j]
        assert BRACKET[0] <= ratio <= BRACKET[1], (i, j, true[i, j], est.error[i, j], est.flags[i][j])
    # nested levels: every diagonal term in the asymptotic range, orders near the edge-singular 2
    assert est.asymptotic and all(1.2 <= est.order[i, i] <= 2.6 for i in range(6)), np.diag(est.order)
    # torsion is the slowest term: it sets the headline
    assert est.headline == pytest.approx(est.error[3, 3], rel=0.05)
    # the bar's symmetric couplings (e.g. axial-bending) are recognised as zeros
    for i, j in [(0, 1), (0, 2), (1, 2), (0, 3), (3, 4)]:
        assert est.flags[i][j] == STRUCTURAL_ZERO


@pytest.fixture(scope="module")
def lb_ladder(cache):
    """The L-bracket's nested ladder to k = 3 (2.4 k, 15 k, 95 k, 600 k DOF): the estimate of the
    first three, the fourth as the reference."""
    spec = with_overrides(load_link(LB), size=LB_FINEST)
    first = converge(spec, cache=cache)
    ref = characterise(level_spec(spec, first.base_size, 3), cache=cache)
    return first, ref


@pytest.mark.slow
def test_l_bracket_estimate_bounds_the_error(lb_ladder):
    conv, ref = lb_ladder
    est = conv.estimate
    R = ref.compliance
    measured = _true(conv.levels[-1].compliance, R)
    for i in range(6):
        assert measured[i, i] <= est.error[i, i] <= LB_PESSIMISM * measured[i, i], (i, measured[i, i], est.error[i, i])
    from linkfea.compare import compare_link

    assert compare_link(conv.levels[-1].compliance, R).headline <= est.headline


@pytest.mark.slow
def test_l_bracket_converges_more_slowly_than_the_bar(cache, lb_ladder):
    """Observed orders of the nested three-level ladders (no re-meshing noise): the bracket's
    in-plane terms (dx/Fx, rz/Mz: loaded across the re-entrant edge; measured 1.35, 1.40) below the
    bar's bending terms (both planes, displacement and rotation; measured 1.69-1.76 on the same
    ladder) by a margin of 0.15, and below the P2 smooth-solution rate.  (The bar's axial term,
    1.47, is slowed by the clamped edge too: it is not a smooth reference.)"""
    bar = converge(with_overrides(load_link(BOX), size=6.0), cache=cache).estimate.order
    bracket = lb_ladder[0].estimate.order
    bar_bending = min(bar[i, i] for i in (1, 2, 4, 5))
    assert max(bracket[0, 0], bracket[5, 5]) < bar_bending - 0.15, (np.diag(bracket), np.diag(bar))
    assert max(bracket[0, 0], bracket[5, 5]) < 3.0 < 4.0


# -- meshing to a tolerance ---------------------------------------------------------------------

@pytest.mark.slow
def test_tolerance_reached_and_levels_reused(tmp_path, box_reference):
    """The bundled bar from 8 mm (base 32 mm: 1 k, 6 k, 43 k DOF): a loose tolerance met by the three
    levels; a tighter one by a fourth (one more refinement, ~290 k DOF), reusing the first three
    (counted); the error measured against the 203 k DOF mesh is below the tolerance too."""
    spec = with_overrides(load_link(BOX), size=8.0)
    store = tmp_path / "cache"
    first = converge(spec, tolerance=BOX_LOOSE, cache=store)
    assert first.reached and first.error <= BOX_LOOSE and len(first.levels) == 3
    assert first.computed == 3 and first.cache_hits == 0
    second = converge(spec, tolerance=BOX_TIGHT, cache=store)
    assert second.reached and second.error <= BOX_TIGHT
    assert len(second.levels) == 4 and second.levels[-1].refine == 3
    assert second.cache_hits == 3 and second.computed == 1
    assert [lv.key for lv in second.levels[:3]] == [lv.key for lv in first.levels]
    true = _true(second.levels[-1].compliance, box_reference)
    assert np.max(np.diag(true)) <= BOX_TIGHT


@pytest.mark.slow
def test_l_bracket_tolerance_reached_then_limit_with_reuse(cache):
    """The bundled L-bracket (levels shared with the tests above when run with them): 1.2 % met by the three levels; 0.5 % is not
    within a 200 k DOF limit (the fourth level, 777 k, is not tried): warned with the figure, marked,
    and the three levels come from the cache (none computed)."""
    spec = with_overrides(load_link(LB), size=LB_FINEST)
    met = converge(spec, tolerance=0.012, cache=cache)
    assert met.reached and met.error <= 0.012 and len(met.levels) == 3
    with pytest.warns(UserWarning, match="not reached within the DOF limit") as w:
        tight = converge(spec, tolerance=0.005, cache=cache, max_dofs=200_000)
    assert not tight.reached and tight.stopped == "dof limit" and tight.computed == 0 and tight.cache_hits == 3
    assert f"estimated error {100 * tight.error:.3g} %" in str(w[0].message)


@pytest.mark.slow
def test_unreachable_tolerance_warns_with_the_figure_and_marks_the_result(tmp_path):
    out = tmp_path / "lb.json"
    r = runner.invoke(app, ["link", str(LB), "--tolerance", "0.1%", "--max-dofs", "120000",
                            "--cache", str(tmp_path / "c"), "--json", str(out), "-q"])
    assert r.exit_code == 0, r.output
    warn = [ln for ln in r.stderr.splitlines() if ln.startswith("warning: ")]
    assert len(warn) == 1 and "tolerance 0.1 % not reached" in warn[0], r.stderr
    doc = json.loads(out.read_text())
    conv = doc["convergence"]
    assert conv["reached"] is False and conv["stopped"] == "dof limit"
    assert f"estimated error {100 * conv['error']:.3g} %" in warn[0]
    assert conv["error"] > 0.001
    assert all(lv["dofs"] <= 120_000 for lv in conv["levels"]) and len(conv["levels"]) == 3
    assert conv["returned"] == "finest"
    assert doc["compliance"] == conv["compliance"]


@pytest.mark.slow
def test_cli_estimate_json_and_extrapolate(tmp_path):
    store = tmp_path / "c"
    out = tmp_path / "bar.json"
    r = runner.invoke(app, ["link", str(BOX), "--size", "6", "--estimate", "--cache", str(store), "--json", str(out)])
    assert r.exit_code == 0, r.output
    assert "estimated relative FEA error of C" in r.stdout and "mesh ladder" in r.stdout
    doc = json.loads(out.read_text())
    conv = doc["convergence"]
    assert [lv["size"] for lv in conv["levels"]] == [24.0, 12.0, 6.0] and conv["nested"] is True
    assert [lv["refine"] for lv in conv["levels"]] == [0, 1, 2] and conv["base_size"] == 24.0
    level_keys = {"size", "dofs", "seconds", "cpu_seconds", "cached"}  # the record's fields (no timing is asserted)
    assert all(set(lv) >= level_keys for lv in conv["levels"])
    est = conv["estimate"]
    assert len(est["error"]) == 6 and len(est["flags"][0]) == 6 and est["rules"]["safety"] == SAFETY
    finest = characterise(level_spec(load_link(BOX), 24.0, 2), cache=store)   # the finest level, by its key
    assert finest.cached and np.allclose(doc["compliance"], finest.compliance, rtol=0, atol=0)
    r2 = runner.invoke(app, ["link", str(BOX), "--size", "6", "--extrapolate", "--cache", str(store),
                             "--json", str(out), "-q"])
    assert r2.exit_code == 0, r2.output
    doc2 = json.loads(out.read_text())
    assert doc2["convergence"]["returned"] == "extrapolated"
    assert all(lv["cached"] for lv in doc2["convergence"]["levels"])
    assert np.allclose(doc2["compliance"], doc2["convergence"]["estimate"]["extrapolated"])


# -- studies: [fea] tolerance / estimate, and the propagation to Table I ------------------------------

@pytest.mark.parametrize("text, fragment", [("tolerance = 0", "fea.tolerance"), ("tolerance = \"5\"", "fea.tolerance"),
                                            ("estimate = 1", "fea.estimate")])
def test_bad_study_fea_tolerance(tmp_path, text, fragment):
    from linkfea.pipeline.studyfile import _fea_section

    with pytest.raises(InputError) as e:
        _fea_section({"fea": dict([tuple(x.strip().strip('"') for x in text.split("="))])}, tmp_path / "s.toml")
    assert fragment in str(e.value)
    assert _fea_section({"fea": {"tolerance": "0.5%", "estimate": True}}, "s.toml") == {"tolerance": 0.005,
                                                                                         "estimate": True}


def test_table1_uncertainty_by_reassembly(tmp_path):
    """Every link moved by eps·C: the machine's largest principal compliances move by a positive
    fraction ≤ eps (the actuators' compliance does not move); E = 0 moves nothing."""
    import dataclasses
    from types import MappingProxyType

    from test_pipeline import explicit_study

    from linkfea.pipeline import LinkModelResult, assemble_study, load_study
    from linkfea.pipeline.uncertainty import table1_uncertainty

    study = load_study(explicit_study(tmp_path))
    study = dataclasses.replace(study, manipulators={n: dataclasses.replace(e, link_models=("fea",))
                                                     for n, e in study.manipulators.items()})
    eps = 0.01
    given = {ln: np.asarray(per["explicit"].compliance) for ln, per in _explicit_links(study).items()}
    for scale in (eps, 0.0):
        links = {ln: {"fea": LinkModelResult(ln, "fea", C, MappingProxyType({"fea_error": {"signed_error": scale * C}}))}
                 for ln, C in given.items()}
        assembly, _ = assemble_study(study, links, maps=False)
        unc = table1_uncertainty(study, links, assembly)
        assert sorted(unc["links"]) == sorted(links)
        vals = [v for per in unc["values"].values() for q in per.values() for v in q.values()]
        assert vals and all(0.0 <= v <= scale * (1 + 1e-9) for v in vals)
        if scale:
            # compliances of a chain's links add: a quantity carried by the links alone moves by eps
            # (measured: the rotational ones), one shared with the actuators by less, never by nothing
            assert max(vals) == pytest.approx(eps, rel=1e-6) and min(vals) > 0


def _explicit_links(study):
    from linkfea.pipeline import resolve_links

    return resolve_links(study, cache=False)


# -- the l_bracket family ------------------------------------------------------------------------

def test_l_bracket_volume_frame_and_bad_parameters():
    """CAD and mesh volume vs the closed form (arm + upright); clamp nodes on x = -length, reference
    nodes on y = 0 centred on the origin (tolerances as tests/test_shapes.py: 1e-6 relative CAD,
    1e-6 mm positions, 0.02 mm centroid); rise/length not above 1.5 thickness refused."""
    from linkfea.mesh import MeshOptions, generate, gmsh_session
    from linkfea.shapes import BlockOptions, check_params, family

    fam = family("l_bracket")
    p = check_params(fam, {"length": 60.0, "rise": 40.0, "thickness": 10.0, "depth": 10.0})
    ref = (60.0 + 5.0) * 10.0 * 10.0 + (40.0 - 10.0) * 10.0 * 10.0
    with gmsh_session() as gmsh:
        sb = fam.build(p, block=None)
        cad = sum(gmsh.model.occ.getMass(3, t) for t in sb.link)
    assert cad == pytest.approx(ref, rel=1e-6) and sb.volume == pytest.approx(ref, rel=1e-12)
    mesh = generate(fam, p, MeshOptions(size=5.0), block=BlockOptions(thickness=5.0))
    assert mesh.stats["volume"] == pytest.approx(ref, rel=1e-6)
    X = mesh.nodes
    np.testing.assert_allclose(X[mesh.clamp_nodes][:, 0], -60.0, atol=1e-6)
    np.testing.assert_allclose(X[mesh.reference_nodes][:, 1], 0.0, atol=1e-6)
    tri = X[mesh.reference_faces[:, :3]]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    centroid = (area[:, None] * tri.mean(axis=1)).sum(axis=0) / area.sum()
    np.testing.assert_allclose(centroid, 0.0, atol=0.02)
    assert area.sum() == pytest.approx(10.0 * 10.0, rel=1e-9)   # the upright's end face
    for bad, fld in (({"rise": 14.0}, "link.rise"), ({"length": 12.0}, "link.length"), ({"depth": 0.0}, "link.depth")):
        with pytest.raises(InputError) as e:
            check_params(fam, dict(p, **bad))
        assert fld in str(e.value)


@pytest.mark.slow
def test_study_with_fea_estimate_reports_the_uncertainty(tmp_path):
    """A study with `[fea] estimate = true`: results.json (schema 2) carries the link's fea_error and
    each comparison's FEA uncertainty and flag; the report's link table shows the column."""
    from test_pipeline import explicit_study

    from linkfea import pipeline

    extra = (f'\n[fea]\nsize = 8.0\nestimate = true\n[links.box]\ngeometry = "{BOX.as_posix()}"\n'
             'models = ["fea", "beam"]\n')
    run = pipeline.run(explicit_study(tmp_path, extra=extra), tmp_path / "out", cache=tmp_path / "c")
    doc = json.loads((run.out_dir / "results.json").read_text())
    assert doc["schema_version"] == 2
    rec = doc["links"]["box"]["fea"]["provenance"]["fea_error"]
    assert [lv["size"] for lv in rec["levels"]] == [32.0, 16.0, 8.0]
    comp = doc["link_comparisons"]["box"]["beam"]
    assert comp["fea_uncertainty"] == pytest.approx(rec["headline"])
    assert comp["fea_uncertainty_not_small"] == (rec["headline"] > 0.2 * comp["headline_accuracy"])
    assert doc["fea_uncertainty"] == {}   # no manipulator is assembled with the fea links here
    md = (run.out_dir / "report.md").read_text()
    assert "FEA uncertainty" in md


# -- the ladder driver with a stand-in for characterise (closed-form levels) ---------------------------

def _fake(dofs_of, calls):
    """A characterise stand-in: a level's size h = base / 2^refine, DOFs from ``dofs_of(h)``,
    C = C∞ (1 + 0.001 h²), the DOF limit enforced like linkfea.mesh; ``calls`` counts the levels
    computed (a dict as cache)."""
    from types import SimpleNamespace

    C_inf = np.diag([1e-5, 6e-3, 2.5e-2, 8e-7, 8.5e-7, 2e-7])

    def characterise(spec, *, max_dofs, progress=None, **kw):
        h = spec.mesh.size / 2 ** spec.mesh.refine
        n = dofs_of(h)
        if n > max_dofs:
            raise InputError(f"{spec.mesh.size!r} mm gives {n:,} estimated DOFs, above the limit of {max_dofs:,}",
                             field="mesh.size")
        name = (spec.mesh.size, spec.mesh.refine, spec.mesh.curvature)
        cached = name in calls
        calls[name] = calls.get(name, 0) + (0 if cached else 1)
        return SimpleNamespace(mesh={"dofs": n}, compliance=C_inf * (1 + 0.001 * h ** 2), cached=cached,
                               key=f"k{name}")

    return characterise


def test_driver_refines_to_the_tolerance_then_stops_at_the_limit():
    spec = with_overrides(load_link(BOX), size=4.0)
    calls: dict = {}
    fake = _fake(lambda h: int(1e6 / h ** 3), calls)
    conv = converge(spec, tolerance=0.006, characterise=fake)
    h = conv.levels[-1].size
    true = 0.001 * h ** 2 / (1 + 0.001 * h ** 2)
    assert conv.reached and conv.error <= 0.006 and conv.stopped == "tolerance"
    assert [lv.size for lv in conv.levels] == [16.0, 8.0, 4.0, 2.0]
    # exact h² law on exactly halved sizes: the estimate is Fs × the error relative to C∞ (to the
    # finest level's own error, ~h², of the error's denominator)
    assert conv.estimate.worst_diagonal == pytest.approx(SAFETY * 0.001 * h ** 2, rel=1e-9)
    assert conv.estimate.worst_diagonal == pytest.approx(SAFETY * true, rel=0.01)
    n1 = len(conv.levels)
    assert conv.computed == n1 == 4
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        tight = converge(spec, tolerance=1e-4, characterise=fake, max_dofs=2_000_000)
    assert not tight.reached and tight.stopped == "dof limit"
    assert tight.cache_hits == n1 and all(lv.dofs <= 2_000_000 for lv in tight.levels)
    assert len(w) == 1 and f"estimated error {100 * tight.error:.3g} %" in str(w[0].message)
    assert max(calls.values()) == 1   # no level computed twice


def test_driver_refills_to_the_limit_when_the_next_refinement_does_not_fit():
    """Levels 16/8/4 mm (15.6 k DOF, estimate 2 %), tolerance 1.5 %, limit 100 k: the next refinement
    (125 k) does not fit, the observed order (2) predicts 0.61 % at 93 k DOF: a second ladder whose
    base (8.83 mm, found from N ∝ h^-3) puts its third level at 93 k DOF meets it (estimate
    Fs · 0.001 h² exactly on the closed-form levels)."""
    spec = with_overrides(load_link(BOX), size=4.0)
    calls: dict = {}
    conv = converge(spec, tolerance=0.015, characterise=_fake(lambda h: int(1e6 / h ** 3), calls), max_dofs=100_000)
    assert conv.reached and conv.stopped == "tolerance" and conv.error <= 0.015
    assert len(conv.levels) == 6 and conv.levels[-1].dofs <= 100_000 and conv.levels[-1].dofs > 0.85 * 93_000
    assert [lv.refine for lv in conv.levels] == [0, 1, 2, 0, 1, 2] and conv.base_size == conv.levels[-1].base_size
    h = conv.levels[-1].size
    assert conv.estimate.worst_diagonal == pytest.approx(SAFETY * 0.001 * h ** 2, rel=1e-9)
    assert conv.probes == () and max(calls.values()) == 1
    # unreachable even at the limit (0.5 % predicted 0.61 %): no refill, the DOF-limit warning
    with pytest.warns(UserWarning, match="not reached"):
        miss = converge(spec, tolerance=0.005, characterise=_fake(lambda h: int(1e6 / h ** 3), {}), max_dofs=100_000)
    assert not miss.reached and len(miss.levels) == 3


def test_refill_steps_through_a_base_size_range_where_the_mesh_does_not_change():
    """Base meshes pinned at 1000 DOFs for sizes ≥ 10 mm (small features), 8x per refinement: the
    refill's first probes (14.13, 11.3 mm) give the same mesh and are stepped over (×0.8), the third
    (9.04 mm, 1353 DOFs) puts the third level at 87 k ≤ 100 k; the two unused probes are reported."""
    from types import SimpleNamespace

    C_inf = np.diag([1e-5, 6e-3, 2.5e-2, 8e-7, 8.5e-7, 2e-7])

    def fake(spec, *, max_dofs, progress=None, **kw):
        base, j = spec.mesh.size, spec.mesh.refine
        n = int(1e6 / min(base, 10.0) ** 3) * 8 ** j
        if n > max_dofs:
            raise InputError(f"{n:,} DOFs above the limit of {max_dofs:,}", field="mesh.size")
        h = base / 2 ** j
        return SimpleNamespace(mesh={"dofs": n}, compliance=C_inf * (1 + 0.001 * h ** 2), cached=False, key=f"{base}/{j}")

    conv = converge(with_overrides(load_link(BOX), size=4.0), tolerance=0.0165, characterise=fake, max_dofs=100_000)
    assert conv.reached and [lv.base_size for lv in conv.probes] == [14.13, 11.3]   # 4 significant digits
    assert conv.levels[-1].base_size == 9.04 and conv.levels[-1].dofs == int(1e6 / 9.04 ** 3) * 64 <= 100_000
    assert conv.computed == 6 + 2


def test_driver_refuses_a_ladder_that_does_not_grow_or_exceeds_the_limit():
    spec = with_overrides(load_link(BOX), size=4.0)
    with pytest.raises(InputError, match="do not grow"):
        converge(spec, characterise=_fake(lambda h: 1000, {}))
    with pytest.raises(InputError, match="above the limit"):   # the third level itself beyond the limit
        converge(spec, characterise=_fake(lambda h: int(1e6 / h ** 3), {}), max_dofs=10_000)


# -- the nested levels: refinement on the CAD, keys ------------------------------------------------

@pytest.mark.slow
def test_refinement_puts_new_boundary_nodes_on_the_cad_and_keys_the_level():
    """The Orthoglide foot's base mesh (20 mm, 6 per circle) refined once: every node of the Ø14
    reference bore at radius 7 mm (1e-9 mm: gmsh places the new nodes on the OCC cylinder, the P2
    mid-edge nodes are projected on it), the mesh volume closer to the CAD volume than the base's
    (curved boundary recovered), ~6-8x the DOFs; refinements and curvature count enter the key."""
    from linkfea.cache import cache_key
    from linkfea.mesh import generate
    from linkfea.reference import block_options
    from linkfea.shapes import family

    spec = load_link(ROOT / "geometry" / "orthoglide_foot.toml")
    fam = family(spec.family)
    blk = block_options(fam, spec.params, spec.reference.model, spec.reference.block_thickness)
    meshes = [generate(fam, dict(spec.params), level_spec(spec, 20.0, j).mesh, block=blk) for j in (0, 1)]
    for m in meshes:
        X = m.nodes[m.reference_nodes]
        np.testing.assert_allclose(np.hypot(X[:, 0], X[:, 2]), 7.0, atol=1e-9)
    cad = meshes[0].stats["geometry_volume"]
    assert abs(meshes[1].stats["volume"] - cad) < abs(meshes[0].stats["volume"] - cad)
    assert 6.0 < meshes[1].dofs / meshes[0].dofs < 8.0
    assert meshes[1].stats["refine"] == 1 and meshes[1].stats["curvature"] == 6
    keys = {cache_key(level_spec(spec, 20.0, j)) for j in (0, 1, 2)} | {cache_key(with_overrides(spec, size=20.0))}
    assert len(keys) == 4
    assert "refine" not in load_link(BOX).canonical()["mesh"]          # a plain mesh's key material is unchanged
    for bad in ({"refine": 5}, {"refine": -1}, {"refine": 1.5}, {"curvature": 2}, {"curvature": 13}):
        with pytest.raises(InputError):
            with_overrides(spec, **bad)
