"""General materials: the scikit-fem form, orthotropic links, several materials per link, bad input.

Independent references, each with its tolerance and why:

* the fast isotropic kernel (:mod:`linkfea.solve.elasticity`, its own closed-form element
  integration) for the scikit-fem form with an isotropic ``C`` — round-off (1e-10 of the matrix
  scale: both integrate exactly on straight-sided P2 elements);
* ``skfem.asm`` of the form for linkfea's batched evaluation of it — round-off (1e-12);
* textbook lamina mechanics (Jones, *Mechanics of Composite Materials*, eqs. 2.87-2.88 and 4.x:
  the transformed reduced stiffnesses Q̄ written out in powers of cos θ, sin θ) for the material
  module's 3-D rotations — round-off;
* closed-form beam theory (tests/closed_form.py: Timoshenko cantilever, exact tube torsion
  constant) for orthotropic bars and tubes — 0.5 % (measured 0.05-0.2 %; the clamp's restraint
  of Poisson contraction and the mesh leave the same ~0.1-0.5 % as for isotropic bars,
  test_fea_validation.py);
* the series of two cantilever segments for a two-material bar — 1 %;
* frame covariance (a rotated mesh with rotated material axes gives the rotated compliance
  exactly) — solver round-off.

Which modulus governs which term (derived, with axis 1 along the beam x): the axial strain ε11 is
the only strain of axial load and bending, so ``C[dx,Fx] = L/(E1 A)`` and the bending terms carry
E1 (the transverse moduli E2, E3 and ν enter only through the clamp's local restraint).  Transverse
shear along y is the engineering strain γ12 (τ_xy = G12 γ_xy), so the Timoshenko shear term of
``C[dy,Fy]`` carries G12; along z it is γ13 and G13.  Torsion of a circular tube with axes
1 = axial, 2 = hoop: the only stress is τ_xθ = G12 γ_xθ, no warping, so ``C[rx,Mx] = L/(G12 J)``
with the exact ``J = π(D⁴ − d⁴)/32``; the test tube has t/D = 0.05 (the issue's bound is 0.1).
A rectangular bar's torsion (τ_xy with G12 and τ_xz with G13, and end warping restraint decaying
over ~b·sqrt(E1/G), metres for CFRP) is not a closed-form case and is not asserted.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from skfem import asm

import closed_form as cf
from linkfea import shapes
from linkfea.errors import InputError
from linkfea.fit import compliance_from_cases
from linkfea.materials import (ORTHOTROPIC_KEYS, Material, RegionLaw, bond_matrix, check_constants,
                               load_materials, material_by_name, material_from_table, rotate_stiffness,
                               wound_layer)
from linkfea.mesh import MeshOptions, generate
from linkfea.reference import block_options
from linkfea.solve import SolveOptions, forms, solve_unit_loads
from linkfea.solve.elasticity import assemble_upper
from linkfea.spec import spec_from_dict

BOX = shapes.family("box")
TUBE = shapes.family("tube")
STEEL = material_by_name("steel")
ALU = material_by_name("aluminium")
UD = material_by_name("cfrp_ud")
#: An orthotropic set with G12 ≠ G13 and E2 ≠ E3, so that each closed-form term tells which modulus it uses.
ORTHO = material_from_table({"model": "orthotropic", "E1": 140000.0, "E2": 12000.0, "E3": 9000.0,
                             "nu12": 0.3, "nu13": 0.28, "nu23": 0.45, "G12": 6000.0, "G13": 3500.0,
                             "G23": 3000.0})


def _as_orthotropic(m: Material) -> Material:
    return Material(m.E, m.nu, model="orthotropic", constants=tuple(m.engineering()[k] for k in ORTHOTROPIC_KEYS))


def _compliance(mesh, laws, reference):
    return compliance_from_cases(mesh, solve_unit_loads(mesh, 0.0, 0.0, SolveOptions(reference=reference),
                                                        laws=laws)).matrix


# --- materials --------------------------------------------------------------------------------

def test_isotropic_constants_and_rotation_invariance():
    C = STEEL.stiffness()
    lam, mu = STEEL.E * STEEL.nu / ((1 + STEEL.nu) * (1 - 2 * STEEL.nu)), STEEL.E / (2 * (1 + STEEL.nu))
    ref = np.zeros((6, 6))
    ref[:3, :3] = lam
    ref[range(3), range(3)] += 2 * mu
    ref[range(3, 6), range(3, 6)] = mu
    assert np.allclose(C, ref, rtol=1e-12)
    R = np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))[0]
    assert np.abs(rotate_stiffness(C, R) - C).max() <= 1e-12 * C.max()
    M = bond_matrix(R)  # energy invariance: M⁻¹ = (strain transformation)ᵀ
    assert np.abs(np.linalg.inv(M) - bond_matrix(R.T)).max() < 1e-12


def test_transversely_isotropic_fills_the_nine_constants():
    c = UD.engineering()
    assert (c["E3"], c["nu13"], c["G13"]) == (c["E2"], c["nu12"], c["G12"])
    assert math.isclose(c["G23"], c["E2"] / (2 * (1 + c["nu23"])), rel_tol=1e-15)
    S = UD.compliance()
    assert math.isclose(S[0, 1], -c["nu12"] / c["E1"]) and np.allclose(S, S.T)


def _qbar(Q11, Q12, Q22, Q66, t):
    """Jones eq. 2.84: transformed reduced stiffnesses of a ply at angle t (written out)."""
    c, s = math.cos(t), math.sin(t)
    return np.array([
        [Q11 * c**4 + 2 * (Q12 + 2 * Q66) * s**2 * c**2 + Q22 * s**4,
         (Q11 + Q22 - 4 * Q66) * s**2 * c**2 + Q12 * (s**4 + c**4), 0.0],
        [0.0, Q11 * s**4 + 2 * (Q12 + 2 * Q66) * s**2 * c**2 + Q22 * c**4, 0.0],
        [0.0, 0.0, (Q11 + Q22 - 2 * Q12 - 2 * Q66) * s**2 * c**2 + Q66 * (s**4 + c**4)]])


@pytest.mark.parametrize("theta", [0.0, 15.0, 45.0, 70.0])
def test_wound_layer_in_plane_constants_are_classical_lamination_theory(theta):
    c = UD.engineering()
    E1, E2, n12, G12 = c["E1"], c["E2"], c["nu12"], c["G12"]
    n21 = n12 * E2 / E1
    Q11, Q22, Q12, Q66 = E1 / (1 - n12 * n21), E2 / (1 - n12 * n21), n12 * E2 / (1 - n12 * n21), G12
    A = _qbar(Q11, Q12, Q22, Q66, math.radians(theta))  # ±θ: the 16/26 terms cancel, 11/12/22/66 are even
    A = np.triu(A) + np.triu(A, 1).T
    a = np.linalg.inv(A)
    w = wound_layer(UD, theta)
    for key, ref in (("E1", 1 / a[0, 0]), ("E2", 1 / a[1, 1]), ("G12", 1 / a[2, 2]), ("nu12", -a[0, 1] / a[0, 0])):
        assert math.isclose(w[key], ref, rel_tol=1e-10), (key, w[key], ref)
    if theta == 0.0:  # a 0° winding is the ply itself, out-of-plane constants too
        for k, v in c.items():
            assert math.isclose(w[k], v, rel_tol=1e-10), k
    check_constants(w)  # the smeared set is admissible


def test_bundled_materials():
    t = load_materials()
    for name in ("cfrp_ud", "cfrp_wound_tube", "aluminium_7075", "steel"):
        assert name in t
    assert t["cfrp_wound_tube"].model == "orthotropic" and t["aluminium_7075"].density == 2.81e-9
    assert math.isclose(t["cfrp_wound_tube"].E, wound_layer(t["cfrp_ud"], 15.0)["E1"])


@pytest.mark.parametrize("edit, field, fragment", [
    ({"nu12": 4.0}, "nu12", "|nu12| must be < sqrt(E1/E2)"),
    ({"nu23": 0.99, "nu12": 0.6, "nu13": 0.6, "E2": 100000.0, "E3": 100000.0},
     "nu23", "1 - nu12 nu21 - nu23 nu32 - nu13 nu31 - 2 nu21 nu32 nu13"),
    ({"G13": -1.0}, "G13", "must be > 0"),
    ({"E3": -5.0}, "E3", "must be > 0"),
])
def test_not_positive_definite_names_the_condition(edit, field, fragment):
    base = dict(zip(ORTHOTROPIC_KEYS, ORTHO.constants), model="orthotropic")
    with pytest.raises(InputError) as ei:
        material_from_table({**base, **edit}, source="x.toml")
    msg = str(ei.value)
    assert f"material.{field}" in msg and fragment in msg and "\n" not in msg, msg
    # and the conditions are the right ones: the rejected set's compliance is not positive definite
    bad = {**dict(zip(ORTHOTROPIC_KEYS, ORTHO.constants)), **edit}
    S = Material(bad["E1"], bad["nu12"], model="orthotropic", constants=tuple(bad[k] for k in ORTHOTROPIC_KEYS))
    with np.errstate(divide="ignore"):
        ok = np.all(np.isfinite(S.compliance())) and np.linalg.eigvalsh(S.compliance()).min() > 0
    assert not ok


# --- the scikit-fem form ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def bar_p2():
    p = shapes.check_params(BOX, {"length": 40.0, "width": 10.0, "height": 6.0})
    return generate(BOX, p, MeshOptions(4.0))


@pytest.fixture(scope="module")
def tube_p2():  # curved P2 elements: MeshTet2
    p = shapes.check_params(TUBE, {"length": 40.0, "outer_diameter": 20.0, "inner_diameter": 16.0})
    return generate(TUBE, p, MeshOptions(4.0))


def test_scikit_fem_form_equals_fast_kernel(bar_p2):
    U = assemble_upper(bar_p2.nodes, bar_p2.elements, STEEL.E, STEEL.nu)
    Uf = forms.region_matrix(bar_p2.nodes, bar_p2.elements, RegionLaw(_as_orthotropic(STEEL)))
    assert abs(U - Uf).max() <= 1e-10 * abs(U).max()


def test_batched_evaluation_equals_skfem_asm(tube_p2):
    b, dof = forms.basis(tube_p2.nodes, tube_p2.elements)
    assert type(b.mesh).__name__ == "MeshTet2"
    C = forms.stiffness_field(b, RegionLaw(ORTHO, axes="cylindrical"))
    assert C.shape[2:] == (b.nelems, b.X.shape[1])
    Ka = asm(forms.anisotropic_elasticity, b, C=C)
    Kb = forms.assemble_elasticity(b, C)
    assert abs(Ka - Kb).max() <= 1e-12 * abs(Ka).max()
    assert sorted(dof) == list(range(tube_p2.dofs))  # a permutation of linkfea's DOFs


def test_cached_isoparametric_mapping_is_scikit_fems(tube_p2):
    """The curved basis' mapping (one Jacobian per set of points, kept) against scikit-fem's own: the
    weights and every basis gradient to 1e-12 (round-off of a different summation order)."""
    from skfem import Basis, ElementTetP2, ElementVector
    from skfem.mapping import MappingIsoparametric

    m, _ = forms.skfem_mesh(tube_p2.nodes, tube_p2.elements)
    sub = np.arange(0, m.nelements, 3)  # a subset, as a region's basis has
    kw = dict(intorder=forms.INTORDER_CURVED, elements=sub)
    ref = Basis(m, ElementVector(ElementTetP2()), mapping=MappingIsoparametric(m, m.elem(), m.bndelem), **kw)
    new = Basis(m, ElementVector(ElementTetP2()), mapping=forms.CachedIsoparametric(m, m.elem(), m.bndelem), **kw)
    assert np.abs(new.dx - ref.dx).max() <= 1e-12 * ref.dx.max()
    g = max(np.abs(a[0].grad).max() for a in ref.basis)
    assert max(np.abs(a[0].grad - b[0].grad).max() for a, b in zip(ref.basis, new.basis)) <= 1e-12 * g
    x = np.asarray(new.mapping.F(new.X))
    assert np.abs(x - np.asarray(ref.mapping.F(ref.X))).max() <= 1e-12 * np.abs(x).max()


@pytest.mark.parametrize("case", ["tube-cylindrical", "bar-rotated"])
def test_compiled_form_equals_skfem_asm(tube_p2, bar_p2, case):
    """The compiled evaluation of the form (scalar basis' gradients, element blocks, the node-block
    pattern) against ``skfem.asm`` of :data:`anisotropic_elasticity` on the vector basis with
    scikit-fem's own mapping, in linkfea's numbering: 1e-12 of the largest entry.  Curved P2 elements
    with a C per quadrature point (cylindrical axes) and straight ones with one rotated C, on a subset."""
    from skfem import Basis

    mesh = tube_p2 if case.startswith("tube") else bar_p2
    from scipy.spatial.transform import Rotation

    axes = "cylindrical" if case.startswith("tube") else Rotation.from_euler("xyz", [0.3, 0.2, 0.5]).as_matrix()
    law = RegionLaw(ORTHO, axes=axes)
    mo = forms.skfem_mesh(mesh.nodes, mesh.elements)
    sub = np.arange(1, len(mesh.elements), 2)
    U = forms.compiled_region_matrix(mesh.nodes, mesh.elements, law, mesh_and_order=mo, subset=sub)
    b, dof = forms.basis(mesh.nodes, mesh.elements, subset=sub, mesh_and_order=mo)
    m = mo[0]
    ref_b = Basis(m, b.elem, elements=sub, quadrature=(b.X, b.W))  # scikit-fem's own mapping, same points
    Ka = asm(forms.anisotropic_elasticity, ref_b, C=forms.stiffness_field(ref_b, law))
    Ua = forms._to_linkfea_upper(Ka, dof, 3 * len(mesh.nodes))
    assert U.shape == Ua.shape
    assert abs(U - Ua).max() <= 1e-12 * abs(Ua).max()
    assert (type(m).__name__ == "MeshTet2") == case.startswith("tube")


def test_stiffness_field_on_a_subset_is_at_the_subsets_points(tube_p2):
    # a region that is not the mesh's first elements: C at ITS quadrature points (the points' angle
    # from scikit-fem's global coordinates of the subset; a field of the mesh's first elements failed)
    sub = np.arange(len(tube_p2.elements) - 1, 0, -3)
    b, _ = forms.basis(tube_p2.nodes, tube_p2.elements, subset=sub, vector=False)
    x = np.asarray(b.global_coordinates())  # (3, elements, points)
    C = forms.stiffness_field(b, RegionLaw(ORTHO, axes="cylindrical"))
    assert C.shape == (6, 6, len(sub), b.X.shape[1])
    want = rotate_stiffness(ORTHO.stiffness(), forms.cylindrical_axes(np.arctan2(x[2], x[1])))
    assert np.abs(np.moveaxis(C, (0, 1), (-2, -1)) - want).max() <= 1e-12 * np.abs(want).max()


def test_cylindrical_stiffness_is_the_rotation_at_every_angle():
    """The degree-4 trigonometric interpolation of the rotated matrix against the Bond rotation
    point by point: 1e-13 of the largest modulus at 200 random angles (it is exact but for round-off)."""
    phi = np.random.default_rng(3).uniform(-np.pi, np.pi, 200)
    C = ORTHO.stiffness()
    fast = np.moveaxis(forms.cylindrical_stiffness(C, phi), (0, 1), (-2, -1))
    slow = rotate_stiffness(C, forms.cylindrical_axes(phi))
    assert np.abs(fast - slow).max() <= 1e-13 * np.abs(C).max()
    R = forms.cylindrical_axes(phi)
    assert np.allclose(np.cross(R[..., 0], R[..., 1]), R[..., 2])  # 1 × 2 = 3, right-handed


def test_user_form_region(bar_p2):
    """A user's own scikit-fem form: here skfem's linear_elasticity, the isotropic law by another route."""
    from skfem.models.elasticity import lame_parameters, linear_elasticity

    law = RegionLaw(STEEL, form=linear_elasticity(*lame_parameters(STEEL.E, STEEL.nu)))
    U = assemble_upper(bar_p2.nodes, bar_p2.elements, STEEL.E, STEEL.nu)
    Uf = forms.assemble_regions(bar_p2.nodes, bar_p2.elements, np.zeros(len(bar_p2.elements), int), [law])
    assert abs(U - Uf).max() <= 1e-10 * abs(U).max()


@pytest.mark.parametrize("reference, tol", [("rigid", 1e-9), ("distributing", 1e-9), ("block", 1e-6)])
def test_same_compliance_through_either_path(reference, tol):
    # block: the stiff block elements leave ~1e-5 relative residuals, ~1e-7 on C (test_solve.py)
    p = shapes.check_params(BOX, {"length": 60.0, "width": 10.0, "height": 10.0})
    m = generate(BOX, p, MeshOptions(5.0), block=block_options(BOX, p, reference))
    C1 = compliance_from_cases(m, solve_unit_loads(m, STEEL.E, STEEL.nu, SolveOptions(reference=reference))).matrix
    C2 = _compliance(m, {"body": RegionLaw(_as_orthotropic(STEEL))}, reference)
    assert np.abs(C1 - C2).max() <= tol * np.abs(C1).max()


# --- orthotropic links vs closed form -----------------------------------------------------------

TERMS = {"axial": (0, 0), "dy/Fy": (1, 1), "dz/Fz": (2, 2), "ry/My": (4, 4), "rz/Mz": (5, 5),
         "dy/Mz": (1, 5), "dz/My": (2, 4)}


@pytest.mark.slow
def test_orthotropic_bar_vs_timoshenko():
    """100×20×10 mm bar, L/h = 10 so that the shear terms (G12 along y, G13 along z) are 2-8 %."""
    L, b, h = 100.0, 20.0, 10.0
    p = shapes.check_params(BOX, {"length": L, "width": b, "height": h})
    m = generate(BOX, p, MeshOptions(3.0), block=block_options(BOX, p, "block"))
    C = _compliance(m, {"body": RegionLaw(ORTHO)}, "block")
    c = ORTHO.engineering()
    s = cf.rectangle(b, h, nu=0.0)  # Cowper's k at ν = 0: 5/6
    ref_y = cf.cantilever_compliance(L, c["E1"], c["G12"], s.A, s.Iy, s.Iz, s.J, ky=s.ky)
    ref_z = cf.cantilever_compliance(L, c["E1"], c["G13"], s.A, s.Iy, s.Iz, s.J, kz=s.kz)
    for name, (i, j) in TERMS.items():
        ref = ref_z if name == "dz/Fz" else ref_y
        assert C[i, j] == pytest.approx(ref[i, j], rel=0.01), name
    # the shear modulus that governs is the right one: with G12 and G13 exchanged, dz/Fz is off by more
    wrong = cf.cantilever_compliance(L, c["E1"], c["G12"], s.A, s.Iy, s.Iz, s.J, kz=s.kz)[2, 2]
    assert abs(C[2, 2] / wrong - 1) > 3 * abs(C[2, 2] / ref_z[2, 2] - 1)


@pytest.mark.slow
def test_orthotropic_tube_vs_closed_form():
    """Thin-walled tube Ø20/18 (t/D = 0.05), axes cylindrical: torsion with G12 within 1 %."""
    L, D, d = 300.0, 20.0, 18.0
    p = shapes.check_params(TUBE, {"length": L, "outer_diameter": D, "inner_diameter": d})
    m = generate(TUBE, p, MeshOptions(5.0), block=block_options(TUBE, p, "block"))
    C = _compliance(m, {"tube": RegionLaw(ORTHO, axes="cylindrical")}, "block")
    c = ORTHO.engineering()
    s = cf.tube(D, d, nu=0.0)
    ref = cf.cantilever_compliance(L, c["E1"], c["G12"], s.A, s.Iy, s.Iz, s.J, ky=s.ky, kz=s.kz)
    assert C[3, 3] == pytest.approx(L / (c["G12"] * math.pi * (D**4 - d**4) / 32), rel=0.01)
    for name, (i, j) in TERMS.items():
        assert C[i, j] == pytest.approx(ref[i, j], rel=0.01), name


def _rot_x90():
    return np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # y → z, z → −y


@pytest.mark.slow
def test_axes_rotated_90_degrees_swap_the_bending_terms():
    """Square 20×20 bar.  (a) Exactly: the mesh rotated 90° about x with the material axes rotated
    alike is the same problem, so C' = T C Tᵀ to round-off (frame covariance of the form and the
    axes).  (b) The material axes alone rotated on the same mesh: y and z bending swap to the
    mesh's asymmetry (0.5 %)."""
    p = shapes.check_params(BOX, {"length": 120.0, "width": 20.0, "height": 20.0})
    m = generate(BOX, p, MeshOptions(5.0), block=block_options(BOX, p, "rigid"))
    Q = _rot_x90()
    C0 = _compliance(m, {"body": RegionLaw(ORTHO)}, "rigid")
    # (a) Q rotates the link (nodes) and the material axes (columns of Q = material axes in the new frame)
    mq = m.transformed(Q, np.zeros(3))
    Cq = _compliance(mq, {"body": RegionLaw(ORTHO, axes=tuple(map(tuple, Q)))}, "rigid")
    T = np.kron(np.eye(2), Q)
    assert np.abs(Cq - T @ C0 @ T.T).max() <= 1e-9 * np.abs(C0).max()
    assert Cq[2, 2] == pytest.approx(C0[1, 1], rel=1e-9) and Cq[1, 1] == pytest.approx(C0[2, 2], rel=1e-9)
    # (b) the axes alone: material 2 along z, 3 along −y
    Cb = _compliance(m, {"body": RegionLaw(ORTHO, axes=tuple(map(tuple, Q)))}, "rigid")
    assert C0[1, 1] != pytest.approx(C0[2, 2], rel=0.01)  # G12 ≠ G13: the two bendings differ
    assert Cb[2, 2] == pytest.approx(C0[1, 1], rel=0.005) and Cb[1, 1] == pytest.approx(C0[2, 2], rel=0.005)


# --- several materials ------------------------------------------------------------------------

def _transport(r):
    """G with w_p = G w_o for the wrench w_o about the origin moved to the point p = −r (r = o − p)."""
    S = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    G = np.eye(6)
    G[3:, :3] = S  # M_p = M_o + r × F
    return G


@pytest.mark.slow
def test_two_material_bar_vs_series_of_two_cantilevers():
    """300×20×10 bar: aluminium on the clamp side (x ∈ [−300, −150]), a steel insert on the tip side.

    Series: C = C_steel(L2) + Gᵀ C_alu(L1) G.  The wrench w at the reference point o acts at the
    segment joint p = (−150, 0, 0) as ``w_p = [F; M + r × F]`` (r = o − p) = G w; the joint's twist
    t_p = C_alu(L1) w_p moves o rigidly by ``d_o = d_p + θ × r`` = Gᵀ t_p; the steel segment adds its
    own cantilever compliance about o.  Timoshenko segments with Cowper's k; 1 % (the FEA/Timoshenko
    gap of one bar is 0.2-0.5 %, test_fea_validation.py, and the joint adds a local disturbance).
    """
    L, b, h = 300.0, 20.0, 10.0
    p = shapes.check_params(BOX, {"length": L, "width": b, "height": h, "insert_length": L / 2})
    m = generate(BOX, p, MeshOptions(4.0), block=block_options(BOX, p, "block"))
    assert m.region_names == ("body", "insert")
    C = _compliance(m, {"body": RegionLaw(ALU), "insert": RegionLaw(STEEL)}, "block")

    def seg(mat, length):
        s = cf.rectangle(b, h, nu=mat.nu)
        return cf.cantilever_compliance(length, mat.E, mat.E / (2 * (1 + mat.nu)), s.A, s.Iy, s.Iz, s.J,
                                        ky=s.ky, kz=s.kz)

    G = _transport(np.array([L / 2, 0.0, 0.0]))
    ref = seg(STEEL, L / 2) + G.T @ seg(ALU, L / 2) @ G
    for name, (i, j) in TERMS.items():
        assert C[i, j] == pytest.approx(ref[i, j], rel=0.01), name
    # torsion, not in the 1 %: a rectangle warps in proportion to its twist rate, which differs by
    # G_steel/G_alu = 3 between the segments; the bonded joint forces one warping on both faces and
    # restrains it (measured 2.3 % stiffer at 4 mm), on top of the tip block's 1.4 % (test_fea_validation.py)
    assert C[3, 3] == pytest.approx(ref[3, 3], rel=0.04)
    # and not a one-material answer: all-aluminium is 8.3 % softer in dy/Fy (the tip half carries 1/8 of
    # ∫x²/EI: 1/8 × (1 − E_alu/E_steel)), all-steel far stiffer; both well outside the 1 %
    assert C[1, 1] / seg(ALU, L)[1, 1] < 0.95 and C[1, 1] / seg(STEEL, L)[1, 1] > 2.0


def test_tube_with_end_fittings_has_named_regions():
    p = shapes.check_params(TUBE, {"length": 60.0, "outer_diameter": 14.0, "inner_diameter": 11.0,
                                   "fitting_length": 10.0})
    m = generate(TUBE, p, MeshOptions(3.0), block=block_options(TUBE, p, "block"))
    reg = m.element_regions()
    assert m.region_names == ("tube", "fittings")
    x = m.nodes[m.elements[:, :4]].mean(axis=1)
    r = np.hypot(x[:, 1], x[:, 2])
    fit = reg == 1
    assert fit.any() and np.all(r[fit] < 5.5) and np.all((x[fit, 0] < -50) | (x[fit, 0] > -10))
    assert np.all(r[reg == 0] > 5.5)
    assert np.all(reg[np.asarray(m.region) == 1] == -1)  # the block is no material region


# --- link files ---------------------------------------------------------------------------------

def _spec(material, **link):
    return spec_from_dict({"link": {"family": "tube", "length": 100.0, "outer_diameter": 14.0,
                                    "inner_diameter": 11.0, **link},
                           "material": material, "mesh": {"size": 4.0}}, source="f.toml")


def test_regions_in_link_files_and_cache_key():
    a = _spec({"name": "cfrp_wound_tube", "axes": "cylindrical", "fittings": {"name": "aluminium_7075"}},
              fitting_length=10.0)
    assert set(a.regions) == {"tube", "fittings"} and a.regions["tube"].axes == "cylindrical"
    b = _spec({"name": "cfrp_wound_tube", "axes": "cylindrical", "fittings": {"name": "steel"}},
              fitting_length=10.0)
    c = _spec({"name": "cfrp_wound_tube", "axes": "link", "fittings": {"name": "aluminium_7075"}},
              fitting_length=10.0)
    keys = {a.canonical_json(), b.canonical_json(), c.canonical_json()}
    assert len(keys) == 3  # every region's material and the axes enter the key
    plain = _spec({"name": "steel"})
    assert plain.regions == {} and plain.canonical()["material"] == {"E": 210000.0, "nu": 0.3}
    from linkfea.spec import LinkSpec
    back = LinkSpec.from_dict(a.to_dict())
    assert back.canonical_json() == a.canonical_json()


@pytest.mark.parametrize("material, link, field, fragments", [
    ({"name": "steel", "insert": {"name": "steel"}}, {}, "material.insert",
     ["unknown region 'insert'", "valid regions of this link: tube"]),
    ({"model": "orthotropic", "E1": 1e5, "E2": 1e4}, {}, "material.E3", ["missing", "E1, E2, E3"]),
    ({"model": "transversely_isotropic", "E1": 1e5, "E2": 1e4, "nu12": 0.3, "G12": 5e3}, {},
     "material.nu23", ["missing"]),
    ({"fittings": {"name": "steel"}}, {"fitting_length": 10.0}, "material.tube", ["region 'tube' has no material"]),
    ({"name": "cfrp_ud", "axes": [[1, 0, 0], [1, 1, 0]]}, {}, "material.axes", ["perpendicular"]),
    ({"name": "cfrp_ud", "axes": "polar"}, {}, "material.axes", ["link, cylindrical"]),
])
def test_bad_material_sections(material, link, field, fragments):
    with pytest.raises(InputError) as ei:
        _spec(material, **link)
    msg = str(ei.value)
    assert msg.startswith("f.toml: ") and f": {field}: " in msg and "\n" not in msg, msg
    for f in fragments:
        assert f in msg, msg


NOT_PD = """\
[link]
family = "tube"
length = 100.0
outer_diameter = 14.0
inner_diameter = 11.0
[material]
model = "orthotropic"
E1 = 140000.0
E2 = 10000.0
E3 = 10000.0
nu12 = 4.0
nu13 = 0.3
nu23 = 0.4
G12 = 5000.0
G13 = 5000.0
G23 = 3500.0
axes = "cylindrical"
[mesh]
size = 8.0
"""


@pytest.mark.parametrize("text, field, fragment", [
    (NOT_PD, "material.nu12", "|nu12| must be < sqrt(E1/E2)"),
    (NOT_PD.replace("[mesh]", "[material.fittings]\nname = \"steel\"\n[mesh]"), "material.fittings",
     "valid regions of this link: tube"),
    (NOT_PD.replace("G23 = 3500.0\n", ""), "material.G23", "missing"),
], ids=["not-positive-definite", "unknown-region", "missing-constant"])
def test_cli_bad_material_exit_2_one_line_nothing_cached(tmp_path, text, field, fragment):
    from typer.testing import CliRunner

    from linkfea.cli import app

    geo = tmp_path / "bad.toml"
    geo.write_text(text)
    root = tmp_path / "cache"
    r = CliRunner().invoke(app, ["link", str(geo), "--cache", str(root)])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {geo}: {field}: "), r.stderr
    assert fragment in lines[0] and "Traceback" not in r.output
    assert not root.exists() or list(root.iterdir()) == []


def test_pmg_takes_general_materials(bar_p2):
    """pmg on an orthotropic bar (distributing: no stiff block) equals the direct solve to 1e-8 of
    each term's scale (the CG tolerance's effect on C is ~1e-10; tests/test_general_iterative.py)."""
    laws = {"body": RegionLaw(ORTHO)}
    it = solve_unit_loads(bar_p2, 0, 0, SolveOptions(solver="pmg", reference="distributing"), laws=laws)
    dr = solve_unit_loads(bar_p2, 0, 0, SolveOptions(solver="scipy", reference="distributing"), laws=laws)
    Ci, Cd = compliance_from_cases(bar_p2, it).matrix, compliance_from_cases(bar_p2, dr).matrix
    d = np.sqrt(np.diag(Cd))
    assert it.solver == "pmg" and it.iterations > 0
    assert np.abs((Ci - Cd) / np.outer(d, d)).max() < 1e-8


# --- beam models ------------------------------------------------------------------------------

def test_beam_models_take_the_axial_and_shear_moduli():
    """An orthotropic tube: single beam with (E1, G12) is the closed-form cantilever (Timoshenko,
    thin tube k from sectionproperties at ν = 0; 1 % for the section's polygon and k)."""
    from linkfea import models
    from linkfea.materials import beam_moduli

    L, D, d = 300.0, 20.0, 18.0
    E, G, nu, note = beam_moduli({"tube": RegionLaw(ORTHO, axes="cylindrical")})
    c = ORTHO.engineering()
    assert (E, G, nu) == pytest.approx((c["E1"], c["G12"], 0.0), rel=1e-12) and "anisotropic" in note
    bm = models.single_beam(TUBE, {"length": L, "outer_diameter": D, "inner_diameter": d}, E, nu, G=G)
    s = cf.tube(D, d, nu=0.0)
    ref = cf.cantilever_compliance(L, c["E1"], c["G12"], s.A, s.Iy, s.Iz, s.J, ky=s.ky, kz=s.kz)
    for name, (i, j) in {**TERMS, "rx/Mx": (3, 3)}.items():
        assert bm.matrix[i, j] == pytest.approx(ref[i, j], rel=0.01), name
    # axes rotated so that material 2 lies along x: the beam sees E2 and G12
    E2, G2, _, _ = beam_moduli({"tube": RegionLaw(ORTHO, axes=((0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, -1.0)))})
    assert E2 == pytest.approx(c["E2"], rel=1e-12) and G2 == pytest.approx(c["G12"], rel=1e-12)
    _, _, _, note = beam_moduli({"tube": RegionLaw(ORTHO), "fittings": RegionLaw(STEEL)})
    assert "composite sections" in note


def test_bundled_cfrp_forearm_and_study_load():
    from linkfea.paths import repo_root
    from linkfea.pipeline.studyfile import load_study
    from linkfea.spec import load_link

    s = load_link(repo_root() / "geometry" / "delta_forearm_cfrp.toml")
    assert s.regions["tube"].material.name == "cfrp_wound_tube" and s.regions["tube"].axes == "cylindrical"
    assert s.regions["fittings"].material.name == "aluminium_7075"
    st = load_study(repo_root() / "pipelines" / "delta_cfrp.toml")
    assert {"delta_aluminium", "delta_cfrp"} <= set(st.manipulators)
    assert st.manipulators["delta_cfrp"].links["leg"] == "forearm_cfrp"
