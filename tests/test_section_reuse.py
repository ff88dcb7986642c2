"""Section reuse across cuts of equal shape (linkfea.models.sections.shape_key) against the
un-normalised path (sectionproperties on the polygon as cut, ``_cached(polygon.wkb, ...)``: the
code path before the key) and against closed-form sections.

Tolerances (tests/test_sections.py): A, Iy, Iz, Iyz and the centroid are exact integrals over
the polygon (1e-9 relative; the key's rounding moves vertices by 1e-12 of the section size); J,
k and the shear centre come from the warping FE solution, whose mesh changes when collinear
vertices are removed: each is within ~2e-4 of the exact value at the default 300 triangles, so
two meshes of the same section agree to 1e-3 (J_TOL).
"""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Polygon, box

import closed_form as cf
from linkfea.models import link_sections
from linkfea.models.sections import _cached, clear_cache, section_properties, shape_key
from linkfea.shapes import check_params, family

EXACT = 1e-9
J_TOL = 1e-3


def _with_collinear_points(poly: Polygon, t: float) -> Polygon:
    """The same polygon with an extra vertex at fraction ``t`` of every edge (as a slice through
    a triangulated prismatic surface has, where it crosses the triangles' diagonals)."""
    c = np.asarray(poly.exterior.coords)
    out = []
    for a, b in zip(c[:-1], c[1:]):
        out += [a, a + t * (b - a)]
    return Polygon(out)


def test_congruent_cuts_share_one_solution():
    """A rectangle cut at two x (collinear vertices at different places, translated): one
    sectionproperties solve; constants equal the closed form; the centroid follows the shape."""
    clear_cache()
    a = _with_collinear_points(box(-10, -5, 10, 5), 0.3)
    b = _with_collinear_points(box(-10 + 4, -5 + 1, 10 + 4, 5 + 1), 0.7)
    assert shape_key(a)[0] == shape_key(b)[0]
    sa, sb = section_properties(a, nu=0.3), section_properties(b, nu=0.3)
    assert _cached.cache_info().misses == 1
    ref = cf.rectangle(20.0, 10.0, 0.3)
    for s in (sa, sb):
        assert s.area == pytest.approx(ref.A, rel=EXACT)
        assert s.iy == pytest.approx(ref.Iy, rel=EXACT) and s.iz == pytest.approx(ref.Iz, rel=EXACT)
        assert s.j == pytest.approx(ref.J, rel=J_TOL)
    assert sb.centroid == pytest.approx((sa.centroid[0] + 4, sa.centroid[1] + 1), abs=EXACT * 20)
    assert sb.shear_centre == pytest.approx((sa.shear_centre[0] + 4, sa.shear_centre[1] + 1), abs=1e-4 * 20)


@pytest.mark.parametrize("name", ["orthoglide_foot", "parallelogram_bar", "tube"])
def test_bundled_cuts_equal_the_unnormalised_path(name):
    """Cuts of bundled links (holes, fillets, thin walls): the keyed result equals today's
    un-normalised one within the section-mesh error."""
    fam = family(name)
    raw = getattr(fam, "EXAMPLE", None) or {"length": 300.0, "outer_diameter": 20.0, "inner_diameter": 16.0}
    p = check_params(fam, dict(raw))
    L = float(p["length"])
    for poly in link_sections(fam, p, [-0.8 * L, -0.3 * L]):
        clear_cache()
        new = section_properties(poly, nu=0.3)
        old = _cached(poly.wkb, 0.3, 300)
        for f in ("area", "iy", "iz"):
            assert getattr(new, f) == pytest.approx(getattr(old, f), rel=1e-7)
        size = float(np.hypot(*np.subtract(poly.bounds[2:], poly.bounds[:2])))
        assert abs(new.iyz - old.iyz) <= 1e-7 * max(old.iy, old.iz)
        assert new.centroid == pytest.approx(old.centroid, abs=1e-7 * size)
        for f in ("j", "ky", "kz"):
            assert getattr(new, f) == pytest.approx(getattr(old, f), rel=J_TOL)
        assert new.shear_centre == pytest.approx(old.shear_centre, abs=1e-3 * size)
