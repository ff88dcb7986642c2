"""Self-checks of tests/closed_form.py against published tables and limits.

The reference module must itself be right; these checks use numbers from the
literature (cited) and limits that follow from the formulas, never its own output.
"""

from __future__ import annotations

import doctest

import numpy as np
import pytest

import closed_form as cf


def test_doctests():
    res = doctest.testmod(cf)
    assert res.attempted > 0 and res.failed == 0


# Timoshenko & Goodier §109 table: J = k1 a b³ for a/b = 1, 1.5, 2, 3, 5, 10 (3 digits printed,
# so the tolerance is half a unit of the last digit: 5e-4 absolute on k1).
@pytest.mark.parametrize("ratio,k1", [(1, 0.141), (1.5, 0.196), (2, 0.229), (3, 0.263), (5, 0.291), (10, 0.312)])
def test_rectangle_torsion_table(ratio, k1):
    assert abs(cf.rectangle_torsion(ratio * 3.0, 3.0) / (ratio * 3.0 * 27.0) - k1) < 5e-4


def test_rectangle_torsion_thin_limit():
    # a/b → ∞: J → a b³ (1/3 − 0.2100 b/a), the thin-strip asymptote; the tanh terms are 1 to
    # machine precision at a/b = 100.  The 50-term series drops Σ_{n>99} n⁻⁵ ≈ 1/(8·100⁴), i.e.
    # 0.21·0.01·1.25e-9/(1/3) ≈ 1e-11 relative: tolerance 1e-10.
    a, b = 100.0, 1.0
    s = sum(1.0 / n**5 for n in range(1, 2000, 2))
    assert cf.rectangle_torsion(a, b) == pytest.approx(a * b**3 * (1 / 3 - 64 / np.pi**5 * s * b / a), rel=1e-10)


def test_cowper_tube_limits():
    # m = 0 is the solid circle; m → 1 (thin-walled) gives Cowper's 2(1+ν)/(4+3ν).
    nu = 0.3
    assert cf.cowper_tube(nu, 0.0) == pytest.approx(cf.cowper_circle(nu), rel=1e-15)
    assert cf.cowper_tube(nu, 1.0) == pytest.approx(2 * (1 + nu) / (4 + 3 * nu), rel=1e-15)


def test_polygon_tends_to_circle():
    # Chord error of an inscribed n-gon: A/A_circle = sin(θ)/θ ≈ 1 − θ²/6, θ = 2π/n.
    R, r = 10.0, 6.0
    A, I = cf.regular_polygon_annulus(R, r, 4096)
    t = cf.tube(2 * R, 2 * r)
    assert A == pytest.approx(t.A, rel=(2 * np.pi / 4096) ** 2)
    assert I == pytest.approx(t.Iy, rel=2 * (2 * np.pi / 4096) ** 2)
    # a square (n = 4, R = 1): side √2, A = 2, I = 2²/12·... = (√2)⁴/12 = 1/3
    A4, I4 = cf.regular_polygon_annulus(1.0, 0.0, 4)
    assert (A4, I4) == pytest.approx((2.0, 1.0 / 3.0), rel=1e-14)


def test_castigliano_prismatic_equals_eq13():
    # With constant constants the integrand is a polynomial of degree 2: Gauss is exact (1e-12).
    L, E, G = 120.0, 2.1e5, 8.1e4
    s = cf.rectangle(12.0, 7.0)
    const = lambda v: (lambda x: np.full_like(x, v))  # noqa: E731
    C1 = cf.castigliano_compliance(L, E, G, const(s.A), const(s.Iy), const(s.Iz), const(s.J),
                                   const(s.ky), const(s.kz), points=4)
    C2 = cf.cantilever_compliance(L, E, G, s.A, s.Iy, s.Iz, s.J, s.ky, s.kz)
    np.testing.assert_allclose(C1, C2, rtol=1e-12, atol=1e-12 * np.abs(C2).max())


def test_cantilever_signs_by_energy():
    # A tip load Fy must produce a positive deflection and a positive rotation rz (the axis
    # tilts towards +y), a tip load Fz a positive deflection and a negative ry.
    C = cf.cantilever_compliance(100.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    t = C @ [0, 1, 0, 0, 0, 0]
    assert t[1] > 0 and t[5] > 0
    t = C @ [0, 0, 1, 0, 0, 0]
    assert t[2] > 0 and t[4] < 0
    assert np.all(np.linalg.eigvalsh(C) > 0)
