"""The beam models' fixed costs cut (issue #11 item 3): fewer planes, one build for both models.

What changed, and the reference each change is checked against (never numbers printed by the new
code):

* A feature piece whose faces are all x-extruded (:meth:`LinkFeatures.prismatic`) is cut once, its
  Gauss cuts all taking that polygon.  Reference: today's path, kept here (``_old_features``: the
  features without the face table, so that every Gauss cut of every piece is cut, as before).  The
  polygons are those of the same boolean, so the compliances agree to round-off: ``SAME`` (1e-12 of
  ``sqrt(C_ii C_jj)``).  Which pieces are prismatic is checked against the bundled links' known
  shapes (the foot's flange plate is, its tapered web and its boss are not; a straight tube is).
* A STEP part's face boxes come from a triangulation (inner bounds, short of the true extremes by
  its chord error); they are widened to the exact x extremes of the faces' curves.  Reference: the
  closed-form feature positions of the bundled foot (the STEP file is the ``orthoglide_foot``
  family's solid exported), e.g. the boss at ``±boss_diameter/2``, the bore at ``±boss_bore/2``,
  the lightening holes at their centres ``± hole_diameter/2``: within ``FEATURE_TOL`` (1e-6 mm, the
  parametric family's own padding is 1e-7 mm).  Its multi-beam then differs from today's (which
  had two spurious pieces 1.6e-3 mm long) by at most ``STEP_TOL``: the piece ends move by
  <= 1.6e-3 mm, 1.5e-5 of the 110 mm length, so the Gauss quadrature of each piece changes at that
  order; 1e-4 leaves a margin of ~7 and is far below the documented section-mesh error (5.6e-3,
  README "Beam models"), the bound the issue sets.
* :func:`linkfea.models.beam_models` builds and cuts the solid once for the single beam(s) and the
  multi-beam.  Reference: the separate calls :func:`single_beam` and :func:`multibeam`, same
  polygons, hence ``SAME``; the solid is built once (counted).  The pipeline computes a link's beam
  models so when more than one is missing from the store (counted, and the numbers equal the
  separate calls').
"""

from __future__ import annotations

import importlib
from types import SimpleNamespace

import numpy as np
import pytest

from linkfea.materials import beam_moduli, region_beam_moduli
from linkfea.models import (
    PartModuli,
    beam_models,
    link_features,
    multibeam,
    single_beam,
)
from linkfea.models.sections import clear_cache
from linkfea.pipeline import links as pipeline_links
from linkfea.pipeline.studyfile import LinkEntry
from linkfea.shapes import family
from linkfea.spec import load_link

surface = importlib.import_module("linkfea.models.surface")
cuts_mod = importlib.import_module("linkfea.models.cuts")

SAME = 1e-12
FEATURE_TOL = 1e-6
STEP_TOL = 1e-4
FOOT, STEP = "geometry/orthoglide_foot.toml", "geometry/orthoglide_foot_step.toml"


def _old_features(gmsh, link):
    """Today's ``_features`` before this change: the faces' boxes clustered, no face table."""
    boxes = [gmsh.model.getBoundingBox(3, t) for t in link]
    xs = [v for _, t in gmsh.model.getBoundary([(3, t) for t in link], combined=False, oriented=False)
          for v in gmsh.model.getBoundingBox(2, abs(t))[0::3]]
    lo, hi = min(b[0] for b in boxes), max(b[3] for b in boxes)
    tol = 1e-6 * max(hi - lo, 1.0)
    clusters: list[list[float]] = []
    for x in sorted(xs + [lo, hi]):
        if clusters and x - clusters[-1][-1] <= tol:
            clusters[-1].append(x)
        else:
            clusters.append([x])
    out = tuple(float(0.5 * (c[0] + c[-1])) for c in clusters)
    return surface.LinkFeatures(out[0], out[-1], out)


def _link(path):
    spec = load_link(path)
    laws = spec.region_laws()
    E, G, nu, _ = beam_moduli(laws)
    per = region_beam_moduli(laws)
    regions = {k: PartModuli(*v) for k, v in per.items()} if len(set(per.values())) > 1 else None
    return family(spec.family), dict(spec.params), E, G, nu, regions


def _close(new, old, tol, what):
    d = np.sqrt(np.outer(np.diag(old), np.diag(old)))
    err = float(np.max(np.abs(new - old) / d))
    assert err <= tol, f"{what}: largest scaled compliance difference {err:.3g} > {tol:g}"
    return err


class _Planes:
    """Counts the builds and the planes the beam models cut."""

    def __init__(self, monkeypatch):
        self.calls, self.planes = 0, 0
        real = cuts_mod.link_cut

        def spy(fam, params, plan, **kw):
            def counted(features):
                xs = np.atleast_1d(plan(features))
                self.planes += len(xs)
                return xs
            self.calls += 1
            if not callable(plan):
                self.planes += len(np.atleast_1d(plan))
                return real(fam, params, plan, **kw)
            return real(fam, params, counted, **kw)
        monkeypatch.setattr(cuts_mod, "link_cut", spy)


# ------------------------------------------------------------------------ prismatic pieces
def test_prismatic_pieces_of_known_shapes():
    fam, params, *_ = _link(FOOT)
    f = link_features(fam, params)
    flange = (-params["length"], -params["length"] + params["base_thickness"])
    pieces = list(zip(f.xs[:-1], f.xs[1:]))
    assert pieces[0] == pytest.approx(flange, abs=FEATURE_TOL)
    assert f.prismatic(*pieces[0])                          # the bolted plate with its bolt holes along x
    assert not any(f.prismatic(a, b) for a, b in pieces[1:])  # tapered web, holes across, boss across
    fam, params, *_ = _link("geometry/tube_300x20x16.toml")
    assert link_features(fam, params).prismatic(-params["length"], 0.0)
    assert not surface.LinkFeatures(-1.0, 0.0, (-1.0, 0.0)).prismatic(-1.0, 0.0)   # no face table: unknown


@pytest.mark.parametrize("path", ["geometry/box_300x20x10.toml", "geometry/l_bracket.toml",
                                  "geometry/delta_forearm_cfrp.toml", "geometry/tube_300x20_rod.toml", FOOT,
                                  "geometry/delta_arm.toml", "geometry/parallelogram_bar.toml"])
def test_multibeam_with_prismatic_pieces_cut_once_equals_todays(path, monkeypatch):
    fam, params, E, G, nu, regions = _link(path)
    clear_cache()
    with monkeypatch.context() as m:
        now = _Planes(m)
        new = multibeam(fam, params, E, nu, G=G, n=4, regions=regions)
    with monkeypatch.context() as m:
        m.setattr(surface, "_features", _old_features)
        before = _Planes(m)
        clear_cache()
        old = multibeam(fam, params, E, nu, G=G, n=4, regions=regions)
    clear_cache()
    assert now.planes < before.planes, f"{path}: {now.planes} planes cut, today {before.planes}"
    assert new.breaks == pytest.approx(old.breaks, abs=1e-9) and new.stations == pytest.approx(old.stations, abs=1e-9)
    _close(new.matrix, old.matrix, SAME, path)


# ------------------------------------------------------------------------ STEP features
def test_step_features_are_the_closed_form_positions():
    p = load_link(FOOT).params
    fam, params, *_ = _link(STEP)
    f = link_features(fam, params)
    L, t = p["length"], p["base_thickness"]
    pitch = (L - t - p["boss_diameter"] / 2) / (p["holes"] + 1)    # the family's even hole spacing
    centres = [-L + t + pitch * (k + 1) for k in range(p["holes"])]
    expect = [-L, -L + t, -p["boss_diameter"] / 2, -p["boss_bore"] / 2, p["boss_bore"] / 2, p["boss_diameter"] / 2]
    expect += [c + s * p["hole_diameter"] / 2 for c in centres for s in (-1, 1)]
    got = np.asarray(f.xs)
    for x in expect:
        assert np.min(np.abs(got - x)) <= FEATURE_TOL, f"no feature at x = {x:g} mm: {list(got)}"
    # and nothing else but the web edge meeting the boss (one more feature, between boss and bore)
    assert len(got) == len(expect) + 1
    extra = [x for x in got if np.min(np.abs(np.asarray(expect) - x)) > FEATURE_TOL]
    assert len(extra) == 1 and -p["boss_diameter"] / 2 < extra[0] < -p["boss_bore"] / 2


@pytest.mark.slow
def test_step_multibeam_equals_todays_within_the_feature_shift(monkeypatch):
    fam, params, E, G, nu, _ = _link(STEP)
    clear_cache()
    new = multibeam(fam, params, E, nu, G=G, n=4)
    with monkeypatch.context() as m:
        m.setattr(surface, "_features", _old_features)
        clear_cache()
        old = multibeam(fam, params, E, nu, G=G, n=4)
    clear_cache()
    _close(new.matrix, old.matrix, STEP_TOL, STEP)


# ------------------------------------------------------------------------ one build for both models
@pytest.mark.parametrize("path", ["geometry/box_300x20x10.toml", "geometry/delta_forearm_cfrp.toml", FOOT,
                                  pytest.param(STEP, marks=pytest.mark.slow)])
def test_beam_models_equal_the_separate_calls_from_one_build(path, monkeypatch):
    fam, params, E, G, nu, regions = _link(path)
    clear_cache()
    with monkeypatch.context() as m:
        spy = _Planes(m)
        singles, multi = beam_models(fam, params, E, nu, G=G, regions=regions, single=("timoshenko", "euler"))
    assert spy.calls == 1
    clear_cache()
    for theory in ("timoshenko", "euler"):
        s = single_beam(fam, params, E, nu, G=G, regions=regions, theory=theory)
        assert singles[theory].stations == s.stations and singles[theory].theory == theory
        _close(singles[theory].matrix, s.matrix, SAME, f"{path} single ({theory})")
    _close(multi.matrix, multibeam(fam, params, E, nu, G=G, regions=regions).matrix, SAME, f"{path} multi")
    clear_cache()


def test_beam_models_single_cut_on_a_multibeam_plane_is_reused(monkeypatch):
    """A single-beam cut that is one of the multi-beam's planes is not cut twice (two coincident planes in
    one boolean), and is still the section there."""
    fam, params, E, G, nu, _ = _link(FOOT)
    m = multibeam(fam, params, E, nu, G=G)
    x = m.stations[len(m.stations) // 2]
    clear_cache()
    with monkeypatch.context() as mp:
        spy = _Planes(mp)
        singles, multi = beam_models(fam, params, E, nu, G=G, at=x)
        planes = spy.planes
    with monkeypatch.context() as mp:
        alone = _Planes(mp)
        multibeam(fam, params, E, nu, G=G)
    assert planes == alone.planes
    _close(singles["timoshenko"].matrix, single_beam(fam, params, E, nu, G=G, at=x).matrix, SAME, "single at a plane")
    _close(multi.matrix, m.matrix, SAME, "multi")
    clear_cache()


def test_pipeline_builds_a_links_beam_models_once(tmp_path, monkeypatch):
    entry = LinkEntry("foot", ("beam", "beam_euler", "multibeam"), geometry=FOOT, multibeam_segments=4)
    study = SimpleNamespace(fea={}, links={"foot": entry}, source=None)
    clear_cache()
    with monkeypatch.context() as m:
        spy = _Planes(m)
        got = pipeline_links.resolve_links(study, cache=tmp_path)
    assert spy.calls == 1
    fam, params, E, G, nu, _ = _link(FOOT)
    clear_cache()
    _close(got["foot"]["beam"].compliance, single_beam(fam, params, E, nu, G=G).matrix, SAME, "beam")
    _close(got["foot"]["beam_euler"].compliance, single_beam(fam, params, E, nu, G=G, theory="euler").matrix,
           SAME, "beam_euler")
    _close(got["foot"]["multibeam"].compliance, multibeam(fam, params, E, nu, G=G, n=4).matrix, SAME, "multibeam")
    assert not any(r.provenance["cached"] for r in got["foot"].values())
    with monkeypatch.context() as m:              # all three stored: nothing is cut again
        spy = _Planes(m)
        again = pipeline_links.resolve_links(study, cache=tmp_path)
    assert spy.calls == 0 and all(r.provenance["cached"] for r in again["foot"].values())
    for k in ("beam", "beam_euler", "multibeam"):
        np.testing.assert_array_equal(again["foot"][k].compliance, got["foot"][k].compliance)
    clear_cache()
