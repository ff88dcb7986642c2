"""Multi-beam model (section III.B) vs closed forms: N = 1, prismatic bars, a stepped and a tapered bar.

Tolerances
----------
- Entries built from A, Iy, Iz only on polygon-exact sections (boxes, the OCC cut of a taper):
  sectionproperties integrates them exactly, so 1e-9 relative; the taper's cut coordinates
  carry OpenCASCADE's ~1e-10 mm intersection tolerance, still < 1e-9 relative.
- The torsion entry uses J from the warping FE: 1e-3 (see test_sections.py).
- With analytic sections (no FE), every N reproduces eq. 13 to round-off: 1e-12.
- N = 1 against the single beam on the box: the two cut the same rectangle at different x, so
  the section FE meshes differ: the torsion entry within the J noise (1e-4, test_sections.py),
  the shear-centre couplings within 1e-6 of sqrt(C_ii C_jj) (its FE noise, ~1e-5 mm), the
  rest from A, Iy, Iz (exact polygons): 1e-9.
- The taper (effective sections, :mod:`linkfea.models.multibeam`): the axial, the two rotation
  entries (and torsion) are ∫ c(x) dx, integrated by 3-point Gauss per segment, so at N = 4 they
  are within 1e-5 of the Castigliano integral (the quadrature error of the smooth 1/A, 1/I is
  ~1e-7; 1e-5 leaves room for the OCC cut tolerance); the deflection entries (weights s, s²
  on a prismatic segment of mean compliance) carry an O(l²) error, so they must fall as N⁻²
  (observed rate from N = 4 to 8 within 2 ± 0.2).
"""

from __future__ import annotations

import types

import numpy as np
import pytest

import closed_form as cf
from linkfea.conventions import skew
from linkfea.errors import InputError
from linkfea.models import SectionProperties, chain_compliance, multibeam, single_beam

E, NU = 2.1e5, 0.3
G = E / (2 * (1 + NU))
BOX = {"length": 300.0, "width": 20.0, "height": 10.0}


def _rel_nonzero(C, ref, *, skip=()):
    m = np.abs(ref) > 0
    for ij in skip:
        m[ij] = False
    return float(np.max(np.abs(C - ref)[m] / np.abs(ref)[m]))


def test_n1_equals_single_beam():
    a = single_beam("box", BOX, E, NU, theory="timoshenko").matrix
    b = multibeam("box", BOX, E, NU, n=1, theory="timoshenko").matrix
    scale = np.sqrt(np.outer(np.diag(a), np.diag(a)))
    tol = np.where(np.abs(a) > 1e-6 * scale, 1e-9 * np.abs(a), 1e-6 * scale)
    tol[3, 3] = 1e-4 * a[3, 3]
    assert np.all(np.abs(b - a) <= tol), (b - a) / scale
    # the one-cut scheme with an explicit station is the single beam itself
    c = multibeam("box", BOX, E, NU, breaks=(-300.0, 0.0), stations=(-150.0,)).matrix
    np.testing.assert_allclose(c, a, rtol=1e-12, atol=1e-12 * np.abs(a).max())


@pytest.mark.parametrize("theory", ["euler", "timoshenko"])
def test_prismatic_analytic_sections_every_n_exact(theory):
    # Same section in every segment: the segments' integrals add up to the whole-length integral.
    s = cf.rectangle(20.0, 10.0, NU)
    sec = SectionProperties(area=s.A, iy=s.Iy, iz=s.Iz, iyz=0.0, j=s.J, ky=s.ky, kz=s.kz,
                            centroid=(0.0, 0.0), shear_centre=(0.0, 0.0), nu=NU, elements=0)
    k = (s.ky, s.kz) if theory == "timoshenko" else (None, None)
    ref = cf.cantilever_compliance(300.0, E, G, s.A, s.Iy, s.Iz, s.J, *k)
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 7, 50):
        b = np.linspace(-300.0, 0.0, n + 1)
        if n > 2:   # uneven breaks too
            b[1:-1] += rng.uniform(-0.3, 0.3, n - 1) * 300.0 / n
        C = chain_compliance(b, [sec] * n, E, NU, theory=theory)
        np.testing.assert_allclose(C, ref, rtol=1e-12, atol=1e-13 * np.abs(ref).max())


def test_prismatic_box_from_geometry_every_n():
    s = cf.rectangle(20.0, 10.0, NU)
    ref = cf.cantilever_compliance(300.0, E, G, s.A, s.Iy, s.Iz, s.J)
    for n in (1, 3, 6):
        m = multibeam("box", BOX, E, NU, n=n, theory="euler")
        assert len(m.sections) == n
        assert _rel_nonzero(m.matrix, ref, skip=[(3, 3)]) < 1e-9
        assert m.matrix[3, 3] == pytest.approx(ref[3, 3], rel=1e-3)


# ----------------------------------------------------------------------------- stepped bar
# Segment 1 (clamp side): x in [-L, -L2], b1 × h1; segment 2 (tip side): x in [-L2, 0], b2 × h2
# centred on the x axis; segment 1 sits on the same bottom face z = -h2/2, so its centroid is at
# z1 = -h2/2 + h1/2 (an offset axis).
L, L2 = 240.0, 90.0
B1, H1, B2, H2 = 24.0, 16.0, 14.0, 8.0
Z1 = -H2 / 2 + H1 / 2


def _stepped_build(p, *, block=None):
    import gmsh

    from linkfea.shapes import Plane, ShapeBuild

    occ = gmsh.model.occ
    a = occ.addBox(-L, -B1 / 2, -H2 / 2, L - L2, B1, H1)
    b = occ.addBox(-L2, -B2 / 2, -H2 / 2, L2, B2, H2)
    blocks = () if block is None else (occ.addBox(0.0, -B2 / 2, -H2 / 2, block.thickness, B2, H2),)
    return ShapeBuild(link=(a, b), clamp=Plane((-L, 0, 0), (1, 0, 0)), reference=Plane((0, 0, 0), (1, 0, 0)),
                      length=L, block=blocks, volume=(L - L2) * B1 * H1 + L2 * B2 * H2)


STEPPED = types.SimpleNamespace(NAME="stepped", PARAMETERS={}, check=lambda p: None, build=_stepped_build)


def _transport(C, p):
    """C about point p → about the origin: a twist (d, r) at p is d + p × r at the origin."""
    T = np.eye(6)
    T[:3, 3:] = skew(p)
    return T @ C @ T.T


def _stepped_reference(jscale=1.0):
    s1, s2 = cf.rectangle(B1, H1, NU), cf.rectangle(B2, H2, NU)
    C1 = cf.cantilever_compliance(L - L2, E, G, s1.A, s1.Iy, s1.Iz, jscale * s1.J)   # about its own tip
    C2 = cf.cantilever_compliance(L2, E, G, s2.A, s2.Iy, s2.Iz, jscale * s2.J)
    return _transport(C2, (0.0, 0.0, 0.0)) + _transport(C1, (-L2, 0.0, Z1))


def test_stepped_bar_equals_series_of_cantilevers():
    m = multibeam(STEPPED, {"length": L}, E, NU, breaks=(-L, -L2, 0.0), theory="euler")
    ref = _stepped_reference()
    assert m.sections[0].centroid == pytest.approx((0.0, Z1), abs=1e-9)
    # Entries fed by the torsion of the offset segment 1 (its twist moves the origin) carry the
    # J accuracy (1e-3): allow, per entry, the change a 1e-3 error of J would make, plus 1e-9.
    # Entries zero in theory see the FE noise of the shear centre (~1e-6 of the section size,
    # see test_sections.py), which couples shear and twist: 1e-6 of sqrt(C_ii C_jj).
    slack = np.abs(_stepped_reference(1.0 / (1.0 + 1e-3)) - ref) + 1e-9 * np.abs(ref)
    slack += 1e-6 * np.sqrt(np.outer(np.diag(ref), np.diag(ref))) * (ref == 0)
    assert np.all(np.abs(m.matrix - ref) <= slack)
    # the offset axis couples axial force and bending about y: a check that the transport is in
    assert ref[0, 4] != 0 and m.matrix[0, 4] == pytest.approx(ref[0, 4], rel=1e-9)
    # breaking away from the step (equal halves) is a different, wrong model: ~10 % off here
    off = multibeam(STEPPED, {"length": L}, E, NU, n=2, theory="euler", placement="uniform")
    assert abs(off.matrix[2, 2] / ref[2, 2] - 1) > 0.05
    # ... and the default placement finds the step by itself (a feature: the faces end there;
    # breaking there zeroes the moment errors of place_breaks), giving the same model
    auto = multibeam(STEPPED, {"length": L}, E, NU, n=2, theory="euler")
    assert auto.breaks == pytest.approx((-L, -L2, 0.0), abs=1e-9)
    assert np.all(np.abs(auto.matrix - ref) <= slack)


# ----------------------------------------------------------------------------- tapered bar
TAPER = {"length": 200.0, "width_root": 30.0, "height_root": 12.0, "width_tip": 15.0, "height_tip": 8.0}


def _taper_reference():
    Lt = TAPER["length"]
    b = lambda x: TAPER["width_root"] + (TAPER["width_tip"] - TAPER["width_root"]) * (x + Lt) / Lt  # noqa: E731
    h = lambda x: TAPER["height_root"] + (TAPER["height_tip"] - TAPER["height_root"]) * (x + Lt) / Lt  # noqa: E731
    J = np.vectorize(lambda x: cf.rectangle_torsion(b(x), h(x)))
    return cf.castigliano_compliance(Lt, E, G, lambda x: b(x) * h(x), lambda x: b(x) * h(x) ** 3 / 12,
                                     lambda x: h(x) * b(x) ** 3 / 12, J)


def test_taper_converges_as_n_squared():
    ref = _taper_reference()
    ns = np.array([2, 4, 8])
    entries = [(1, 1), (2, 2), (1, 5), (2, 4)]
    exact = [(0, 0), (4, 4), (5, 5)]
    errs = []
    for n in ns:
        C = multibeam("taper", TAPER, E, NU, n=int(n), theory="euler", elements=60).matrix
        errs.append([abs(C[ij] / ref[ij] - 1) for ij in entries])
        if n == 4:
            assert max(abs(C[ij] / ref[ij] - 1) for ij in exact) < 1e-5
    errs = np.array(errs)
    for k, ij in enumerate(entries):
        rate = -np.polyfit(np.log(ns[1:]), np.log(errs[1:, k]), 1)[0]   # the asymptotic range 4 → 8
        assert 1.8 < rate < 2.2, (ij, errs[:, k], rate)
    assert np.all(np.diff(errs, axis=0) < 0)
    # torsion: within the section FE noise (~2e-3 at 60 triangles)
    assert C[3, 3] == pytest.approx(ref[3, 3], rel=0.01)


def test_one_cut_scheme_still_the_midpoint_rule():
    # stations at the mid-lengths: the original scheme, the midpoint rule of the Castigliano
    # integral; its error also falls as N⁻² on every entry (rate 2 ± 0.2 from N = 4 to 8).
    ref = _taper_reference()
    errs = []
    for n in (4, 8):
        b = np.linspace(-200.0, 0.0, n + 1)
        C = multibeam("taper", TAPER, E, NU, breaks=b, stations=0.5 * (b[1:] + b[:-1]), theory="euler",
                      elements=60).matrix
        errs.append([abs(C[ij] / ref[ij] - 1) for ij in [(0, 0), (1, 1), (5, 5), (1, 5)]])
    rate = np.log(np.array(errs[0]) / np.array(errs[1])) / np.log(2.0)
    assert np.all((1.8 < rate) & (rate < 2.2)), rate


def test_bad_settings():
    with pytest.raises(InputError, match="n = 0"):
        multibeam("box", BOX, E, NU, n=0)
    with pytest.raises(InputError, match="breaks"):
        multibeam("box", BOX, E, NU, breaks=(-300.0, -100.0, -200.0, 0.0))
    with pytest.raises(InputError, match="breaks"):
        multibeam("box", BOX, E, NU, breaks=(-250.0, 0.0))
    with pytest.raises(InputError, match="stations"):
        multibeam("box", BOX, E, NU, breaks=(-300.0, 0.0), stations=(-310.0,))
    with pytest.raises(InputError, match="placement = 'even'"):
        multibeam("box", BOX, E, NU, placement="even")
    with pytest.raises(InputError, match="cuts = 0"):
        multibeam("box", BOX, E, NU, cuts=0)


@pytest.mark.slow
def test_taper_multibeam_tends_to_fea():
    # Reference: P2 FEA of the tapered bar (clamp at the root face, stiff pseudo-rigid block on the
    # tip face), ~25 k DOF.  The multi-beam error must fall with N on the axial and bending
    # entries and end within 2.5 % at N = 8: what is left is beam theory's own error on a 3-D
    # tapered solid (root restraint of Poisson contraction ~0.5 %, see measurements.md; the
    # taper's slanted faces; the shear coefficient ~1 % of the shear share); measured ≤ 1.5 %.
    # Torsion is not monotone (the FEA restrains warping at both ends): within 5 % at N = 8.
    from linkfea.fit import compliance_from_cases
    from linkfea.mesh import MeshOptions, generate
    from linkfea.reference import block_options
    from linkfea.shapes import check_params, family
    from linkfea.solve import SolveOptions, solve_unit_loads

    fam = family("taper")
    p = check_params(fam, TAPER)
    mesh = generate(fam, p, MeshOptions(size=4.0, order=2), block=block_options(fam, p, "block"))
    fea = compliance_from_cases(mesh, solve_unit_loads(mesh, E, NU, SolveOptions(reference="block"))).matrix
    entries = [(0, 0), (1, 1), (2, 2), (4, 4), (5, 5), (1, 5), (2, 4)]
    errs = []
    for n in (1, 2, 4, 8):
        C = multibeam(fam, p, E, NU, n=n, theory="timoshenko", elements=100).matrix
        errs.append([abs(C[ij] / fea[ij] - 1) for ij in entries])
    errs = np.array(errs)
    assert np.all(np.diff(errs.max(axis=1)) < 0), errs
    assert errs[-1].max() < 0.025, errs[-1]
    assert C[3, 3] == pytest.approx(fea[3, 3], rel=0.05)


@pytest.mark.slow
def test_stepped_bar_multibeam_vs_fea():
    # P2 FEA of the stepped bar (~33 k DOF, stiff block on the tip face).  The two-segment model
    # broken at the step ignores the step's local flexibility (the load spreads into the larger
    # section over a Saint-Venant length, so the larger segment is not fully effective next to
    # the step): it is stiffer than the solid by a few per cent (measured 1-4 %); allow 6 % on
    # the diagonal and the bending couplings.  A single beam cut at mid-length (in the larger
    # section) is far off (20-80 %): the break at the step must be at least 5× better.
    from linkfea.fit import compliance_from_cases
    from linkfea.mesh import MeshOptions, generate
    from linkfea.shapes import BlockOptions
    from linkfea.solve import SolveOptions, solve_unit_loads

    p = {"length": L}
    mesh = generate(STEPPED, p, MeshOptions(size=4.0, order=2), block=BlockOptions(8.0))
    fea = compliance_from_cases(mesh, solve_unit_loads(mesh, E, NU, SolveOptions(reference="block"))).matrix
    entries = [(i, i) for i in range(6)] + [(1, 5), (2, 4), (0, 4)]
    step = multibeam(STEPPED, p, E, NU, breaks=(-L, -L2, 0.0), theory="timoshenko").matrix
    one = multibeam(STEPPED, p, E, NU, n=1, theory="timoshenko").matrix
    e_step = np.array([abs(step[ij] / fea[ij] - 1) for ij in entries])
    e_one = np.array([abs(one[ij] / fea[ij] - 1) for ij in entries])
    assert e_step.max() < 0.06, e_step
    assert e_step.max() * 5 < e_one.max(), (e_step, e_one)


# ----------------------------------------------------------------------------- effective sections
def _rect_section(b, h, y=0.0, z=0.0):
    s = cf.rectangle(b, h, NU)
    return SectionProperties(area=s.A, iy=s.Iy, iz=s.Iz, iyz=0.0, j=s.J, ky=s.ky, kz=s.kz, centroid=(y, z),
                             shear_centre=(y, z), nu=NU, elements=0)


def test_mean_compliance_section_is_exact_for_the_segment_rotation_and_stretch():
    # Two halves of different sections in series (closed form: the compliances add) against one
    # segment of their mean-compliance section: the axial, torsion and rotation entries are the
    # segment's own integrals and must agree to round-off (1e-12); deflection entries need not.
    from linkfea.models import mean_compliance_section

    s1, s2 = _rect_section(20.0, 10.0), _rect_section(12.0, 30.0)
    two = chain_compliance([-100.0, -50.0, 0.0], [s1, s2], E, NU, theory="timoshenko")
    one = chain_compliance([-100.0, 0.0], [mean_compliance_section([s1, s2], [1.0, 1.0])], E, NU)
    for ij in [(0, 0), (3, 3), (4, 4), (5, 5)]:
        assert one[ij] == pytest.approx(two[ij], rel=1e-12)
    assert one[0, 0] == pytest.approx(50.0 / (E * s1.area) + 50.0 / (E * s2.area), rel=1e-12)


def test_frame_torsion_limits():
    # Two parts at z = ±d/2 (the strips beside a hole).  Long opening: the frame term falls as
    # ℓ⁻² (ℓ k_f / G with k_f ∝ 12 E I / ℓ³); short opening: it tends to the shear limit
    # Σ k A (z_i − z_c)² (k_f → Σ k G A r² / ℓ).  Closed forms, so 1e-9 (and the log-slope
    # within 1e-3 of −2 at ℓ = 1e4 d, where the shear term is 1e-8 of the bending term).
    from linkfea.models import frame_torsion

    d = 30.0
    parts = [_rect_section(20.0, 10.0, z=s * d / 2) for s in (-1, 1)]
    short = frame_torsion(parts, (0.0, 0.0), 1e-6, E, NU)
    assert short == pytest.approx(sum(p.ky * p.area * (d / 2) ** 2 for p in parts), rel=1e-9)
    a, b = (frame_torsion(parts, (0.0, 0.0), ell, E, NU) for ell in (1e4 * d, 2e4 * d))
    assert np.log(b / a) / np.log(2.0) == pytest.approx(-2.0, abs=1e-3)
