"""Manipulators described as chains in a study file (``type = "chains"``, linkfea.pipeline.chains).

References (independent of the VJM code under test):

* Hand derivation of the planar two-chain machine of ``pipelines/custom_chains.toml``.  In a
  chain of springs in series, the platform twist is the sum of each spring's deflection carried
  to the platform point.  The actuator (stiffness K) at the base moves everything after it along
  its axis a: compliance a aᵀ/K on the translation.  The bar's spring sits AT the platform point
  with its local axes R (world = R · local), so its compliance seen at the platform is
  A C_bar Aᵀ with A = diag(R, R) (no lever arm).  Hence S_i = A (C_bar + e_x e_xᵀ/K) Aᵀ.  A passive
  revolute about the unit twist z = (0,0,0,0,0,1) at the platform releases M_z: the chain's
  stiffness is the static condensation K_i = S⁻¹ − S⁻¹z (zᵀS⁻¹z)⁻¹ zᵀS⁻¹ (minimum complementary
  energy with the joint's reaction M_z = 0).  Parallel chains add stiffnesses: K_m = Σ K_i.
* Statics: the wrenches the chains carry add up to the applied wrench; a chain with a pin about
  z carries no M_z; a spring's deflection is its compliance times the wrench it carries,
  expressed in its local frame (Aᵀ f).
* The built-in 3-PUU (linkfea.assemble.manipulators.puu) at one posture: its chain elements,
  written out as a study file's chain tables with the foot and limb springs as ``link = ...``
  references, must give the same K_m (same physics, different input path).

Tolerances: matrices are compared entry-wise normalised by the diagonal,
|ΔM_ij| / sqrt(M_ii M_jj) <= 1e-9 (unit-free; round-off of 6×6 inversions with scaled condition
numbers below 1e4 is ~1e-12, so 1e-9 leaves three orders of margin and still catches any
missing or mis-rotated term, which changes entries at O(1e-3) or more).
"""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

import closed_form as cf
from linkfea import pipeline
from linkfea.errors import InputError, SingularityWarning
from linkfea.report import jsonout

ROOT = Path(__file__).resolve().parents[1]
K_ACT = 2.0e4  # N/mm, as in pipelines/custom_chains.toml
L_BAR = 300.0  # mm


def normalised_error(A, B) -> float:
    """max_ij |A_ij - B_ij| / sqrt(|B_ii B_jj|): unit-free entry-wise error of A against B."""
    d = np.sqrt(np.abs(np.diag(B)))
    return float(np.max(np.abs(A - B) / np.outer(d, d)))


def steel_bar(L=L_BAR, b=20.0, h=10.0, E=210e3, nu=0.3):
    s = cf.rectangle(b, h, nu)
    return cf.cantilever_compliance(L, E, E / (2 * (1 + nu)), s.A, s.Iy, s.Iz, s.J, s.ky, s.kz)


def coupled(C, seed=3, amount=0.3):
    """A fully coupled SPD compliance near C (every entry non-zero, like an FEA link's): C plus a
    positive semi-definite term scaled by the diagonal."""
    rng = np.random.default_rng(seed)
    G = rng.normal(size=(6, 6))
    M = G @ G.T
    M *= amount / np.max(np.linalg.eigvalsh(M))
    d = np.sqrt(np.diag(C))
    return C + np.outer(d, d) * M


def rz_adjoint(angle):
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    A = np.zeros((6, 6))
    A[:3, :3] = A[3:, 3:] = R
    return A


def hand_planar(C_bar, K=K_ACT, pin_x=True, pin_y=False):
    """K_m of the planar two-chain machine by the hand derivation of the module docstring."""
    ex = np.zeros(6)
    ex[0] = 1.0
    z = np.zeros(6)
    z[5] = 1.0
    out = []
    for angle, pin in ((0.0, pin_x), (np.pi / 2, pin_y)):
        A = rz_adjoint(angle)
        S = A @ (C_bar + np.outer(ex, ex) / K) @ A.T
        Ks = np.linalg.inv(S)
        if pin:
            Ks = Ks - np.outer(Ks @ z, z @ Ks) / (z @ Ks @ z)
        out.append((A, Ks))
    return out


def mat(C):
    return "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in row) + "]" for row in C) + "]"


def planar_study(tmp_path, C_bar, *, pin_y=False, wrench=(10.0, -5.0, 2.0, 300.0, -200.0, 100.0), name="planar",
                 y_end=(300.0, 0.0, 0.0)):
    """The planar machine of pipelines/custom_chains.toml with an explicit bar (and options)."""
    pin = '\n[[manipulators.planar.chains.elements]]\ntype = "revolute"\nname = "pin"\naxis = "z"\n'
    text = textwrap.dedent(f"""
        [study]
        name = "{name}"
        [links.bar]
        compliance = {mat(C_bar)}
        [manipulators.planar]
        type = "chains"
        [[manipulators.planar.chains]]
        name = "x"
        [[manipulators.planar.chains.elements]]
        type = "fixed"
        translation = [-300.0, 0.0, 0.0]
        [[manipulators.planar.chains.elements]]
        type = "prismatic"
        name = "actuator"
        axis = "x"
        role = "actuated"
        stiffness = {K_ACT}
        [[manipulators.planar.chains.elements]]
        type = "fixed"
        translation = [300.0, 0.0, 0.0]
        [[manipulators.planar.chains.elements]]
        type = "spring"
        name = "bar"
        link = "bar"
        """) + pin + textwrap.dedent(f"""
        [[manipulators.planar.chains]]
        name = "y"
        [[manipulators.planar.chains.elements]]
        type = "fixed"
        translation = [0.0, -300.0, 0.0]
        rotation = {{ axis = "z", angle = {np.pi / 2!r} }}
        [[manipulators.planar.chains.elements]]
        type = "prismatic"
        name = "actuator"
        axis = "x"
        role = "actuated"
        stiffness = {K_ACT}
        [[manipulators.planar.chains.elements]]
        type = "fixed"
        translation = {list(y_end)}
        [[manipulators.planar.chains.elements]]
        type = "spring"
        name = "bar"
        link = "bar"
        """) + (pin if pin_y else "") + (f"\n[load]\nwrench = {list(wrench)}\n" if wrench is not None else "")
    f = tmp_path / f"{name}.toml"
    f.write_text(text + "\n[outputs]\nplots = false\n")
    return f


def assemble(path):
    st = pipeline.load_study(path)
    links = pipeline.resolve_links(st, cache=False)
    assembly, maps = pipeline.assemble_study(st, links)
    return st, links, assembly, maps


# ----------------------------------------------------------------------------- hand derivation


@pytest.mark.parametrize("C_bar", [steel_bar(), coupled(steel_bar())], ids=["beam-bar", "coupled-bar"])
def test_planar_machine_matches_hand_derivation(tmp_path, C_bar):
    st, _, assembly, maps = assemble(planar_study(tmp_path, C_bar))
    (pn, pr), = assembly["planar"]["explicit"].items()
    assert pn == "as described" and np.allclose(pr.point, 0.0, atol=1e-12)
    (A_x, K_x), (A_y, K_y) = hand_planar(C_bar)
    K_hand = K_x + K_y
    assert normalised_error(pr.K, K_hand) < 1e-9
    assert normalised_error(pr.C, np.linalg.inv(K_hand)) < 1e-9
    assert pr.rank == 6 and not pr.singular
    assert maps["planar"]["explicit"] == {}  # no inverse kinematics: no workspace maps

    # the designer's information under the wrench (statics, independent of the VJM solution)
    w = st.wrench
    assert np.allclose(pr.deflection, np.linalg.solve(K_hand, w), rtol=1e-9, atol=1e-12)
    cx, cy = pr.chains
    assert (cx.name, cy.name) == ("x", "y")
    total = cx.wrench + cy.wrench
    assert np.allclose(total, w, rtol=1e-9, atol=1e-9 * np.abs(w).max())  # equilibrium
    assert abs(cx.wrench[5]) < 1e-9 * np.abs(w).max()  # the pin carries no M_z
    assert np.allclose(cy.wrench, K_y @ pr.deflection, rtol=1e-8, atol=1e-9 * np.abs(w).max())
    # spring deflections = compliance x the wrench in the spring's local frame (A' f)
    for ch, A in ((cx, A_x), (cy, A_y)):
        f_loc = A.T @ ch.wrench
        th = np.array([ch.spring_deflections[f"bar:{c}"][0] for c in ("dx", "dy", "dz", "rx", "ry", "rz")])
        assert np.allclose(th, C_bar @ f_loc, rtol=1e-8, atol=1e-10 * np.abs(C_bar @ f_loc).max())
        assert ch.spring_deflections["actuator:q"] == (pytest.approx(f_loc[0] / K_ACT, rel=1e-8), "mm")
        assert {u for _, u in ch.spring_deflections.values()} == {"mm", "rad"}
    # the pin's motion: the platform's rotation about z minus the bar spring's (same axes in chain x)
    q, unit = cx.passive_motions["pin:q"]
    assert unit == "rad"
    assert q == pytest.approx(pr.deflection[5] - cx.spring_deflections["bar:rz"][0], rel=1e-8)
    assert cy.passive_motions == {}


def test_shipped_example_matches_hand_derivation():
    """pipelines/custom_chains.toml with each of its link models (beam, multibeam) substituted."""
    st, links, assembly, _ = assemble(ROOT / "pipelines/custom_chains.toml")
    assert st.manipulators["planar"].postures == ("home",)
    assert set(assembly["planar"]) == {"beam", "multibeam"}
    for lm, per in assembly["planar"].items():
        C_bar = links["bar"][lm].compliance  # the input substituted into both springs
        (A_x, K_x), (A_y, K_y) = hand_planar(C_bar)
        assert normalised_error(per["home"].K, K_x + K_y) < 1e-9, lm
    # the beam model of the 300x20x10 steel bar is the textbook cantilever (eq. 13) to 1e-3:
    # independent sanity check of the substituted input itself (shear coefficients may differ slightly)
    assert np.allclose(np.diag(links["bar"]["beam"].compliance), np.diag(steel_bar()), rtol=2e-2)


def test_two_pins_give_a_rank_5_machine_with_a_warning(tmp_path):
    # both chains free to turn about z at the platform: nothing resists M_z (a parallel singularity)
    with pytest.warns(SingularityWarning):
        st, _, assembly, _ = assemble(planar_study(tmp_path, steel_bar(), pin_y=True))
    pr = assembly["planar"]["explicit"]["as described"]
    assert pr.rank == 5 and pr.singular
    assert np.all(np.isfinite(pr.C)) and np.all(np.isfinite(pr.K))
    assert abs(abs(pr.soft_direction[5]) - 1.0) < 1e-6  # the soft direction is the rotation about z
    rec = jsonout.posture_record(pr)
    json.dumps(jsonout.plain(rec), allow_nan=False)  # strict JSON, no NaN


# ----------------------------------------------------------------------------- the built-in 3-PUU as chains


def _toml_value(v) -> str:
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float, np.floating)):
        return repr(float(v))
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


def export_chains(chains, springs_to_links):
    """Chain tables (chain_from_dict format) of built chains at ONE posture; springs named in
    ``springs_to_links`` become ``link = ...`` references."""
    from linkfea.assemble.chain import Fixed, Joint, Spring
    from linkfea.conventions import axis_vector

    out = []
    for ch in chains:
        els = []
        for e in ch.elements:
            if isinstance(e, Fixed):
                T = np.asarray(e.T, float)
                els.append({"type": "fixed", "name": e.name, "matrix": (T[0] if T.ndim == 3 else T).tolist()})
            elif isinstance(e, Joint):
                d = {"type": e.kind, "name": e.name, "axis": axis_vector(e.axis).tolist(),
                     "value": float(np.ravel(e.value)[0]), "role": e.role}
                if e.role == "actuated":
                    d["stiffness"] = float(e.stiffness)
                els.append(d)
            elif isinstance(e, Spring):
                if springs_to_links.get(e.name) is None:  # kept as given (replaced by the caller)
                    els.append({"type": "spring", "name": e.name, "stiffness": np.asarray(e.stiffness).tolist()})
                else:
                    els.append({"type": "spring", "name": e.name, "link": springs_to_links[e.name]})
            else:  # pragma: no cover
                raise TypeError(e)
        out.append({"name": ch.name, "elements": els})
    return out


def chains_toml(manip: str, chains) -> str:
    lines = []
    for ch in chains:
        lines += [f"[[manipulators.{manip}.chains]]", f"name = {_toml_value(ch['name'])}"]
        for e in ch["elements"]:
            lines.append(f"[[manipulators.{manip}.chains.elements]]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in e.items()]
    return "\n".join(lines) + "\n"


def test_builtin_puu_described_as_chains_gives_the_same_stiffness(tmp_path):
    from linkfea.assemble.manipulators import build

    foot, limb = coupled(cf.cantilever_compliance(110.0, 70e3, 70e3 / 2.66, 320.0, 1e4, 1e5, 3e3), seed=5), \
        coupled(steel_bar(310.25, 24.0, 16.0, E=70e3, nu=0.33), seed=7)
    point = [15.0, -25.0, 35.0]  # a generic posture (no symmetry)
    K_act = 4.0e3
    machine = build("puu", foot_compliance=foot, leg_compliance=limb, actuator_stiffness=K_act)
    described = export_chains(machine.chains([point]), {"foot": "foot", "leg": "limb"})
    text = textwrap.dedent(f"""
        [study]
        name = "puu_as_chains"
        [links.foot]
        compliance = {mat(foot)}
        [links.limb]
        compliance = {mat(limb)}
        [manipulators.puu]
        type = "puu"
        foot = "foot"
        leg = "limb"
        actuator_stiffness = {K_act}
        [manipulators.described]
        type = "chains"
        posture_name = "P"
        [postures]
        P = {point}
        [load]
        wrench = [3.0, -4.0, 5.0, 100.0, 200.0, -300.0]
        """) + chains_toml("described", described)
    f = tmp_path / "puu_as_chains.toml"
    f.write_text(text)
    st, _, assembly, _ = assemble(f)
    a, b = assembly["puu"]["explicit"]["P"], assembly["described"]["explicit"]["P"]
    assert np.allclose(b.point, point, atol=1e-9)  # the chains end at the posture's point
    assert normalised_error(b.K, a.K) < 1e-9
    assert normalised_error(b.C, a.C) < 1e-9
    assert np.allclose(b.deflection, a.deflection, rtol=1e-8, atol=1e-12)
    assert dict(st.manipulators["described"].links) == {
        f"puu chain {c}.{s}": ln for c in "xyz" for s, ln in (("foot", "foot"), ("leg", "limb"))}


def test_builtin_orthoglide_with_a_parallelogram_element_naming_its_bar(tmp_path):
    """The Orthoglide's chains written out with each leg as ONE ``parallelogram`` element, ``bar = "bar"``:
    the same K_m as the built-in machine (its numeric parallelogram model) at a generic posture."""
    from linkfea.assemble.manipulators import build

    foot = coupled(cf.cantilever_compliance(110.0, 70e3, 70e3 / 2.66, 320.0, 1e4, 1e5, 3e3), seed=11)
    bar = steel_bar(310.25, 12.0, 16.0, E=70e3, nu=0.33)
    point = [-20.0, 30.0, 10.0]
    machine = build("orthoglide", foot_compliance=foot, leg_compliance=bar, actuator_stiffness=4.0e3,
                    parallelogram="numeric")
    ik = machine.inverse_kinematics([point])
    chains = machine.chains([point])        # realised: the parallelogram as the VJM core's three elements
    described = []
    for i, (ch, d) in enumerate(zip(chains, export_chains(chains, {"foot": "foot", "plg": None}))):
        names = [e["name"] for e in d["elements"]]
        a, b = names.index("r1"), names.index("r2")  # the parallelogram's elements lie between r1 and r2
        plg = {"type": "parallelogram", "name": "plg", "bar": "bar", "length": machine.leg_length,
               "width": machine.parallelogram_width, "q": float(ik.passive[0, i, 1]), "model": "numeric"}
        d["elements"] = d["elements"][:a + 1] + [plg] + d["elements"][b:]
        described.append(d)
    text = textwrap.dedent(f"""
        [study]
        name = "ortho_as_chains"
        [links.foot]
        compliance = {mat(foot)}
        [links.bar]
        compliance = {mat(bar)}
        [manipulators.ortho]
        type = "orthoglide"
        foot = "foot"
        leg = "bar"
        actuator_stiffness = 4.0e3
        parallelogram = "numeric"
        [manipulators.described]
        type = "chains"
        posture_name = "P"
        [postures]
        P = {point}
        """) + chains_toml("described", described)
    f = tmp_path / "ortho_as_chains.toml"
    f.write_text(text)
    st, _, assembly, _ = assemble(f)
    a, b = assembly["ortho"]["explicit"]["P"], assembly["described"]["explicit"]["P"]
    assert np.allclose(b.point, point, atol=1e-9)
    assert normalised_error(b.K, a.K) < 1e-9 and normalised_error(b.C, a.C) < 1e-9
    assert st.manipulators["described"].links["orthoglide chain y.plg"] == "bar"


# ----------------------------------------------------------------------------- bad input


GOOD_HEAD = f'[study]\nname = "bad"\n[links.bar]\ncompliance = {mat(steel_bar())}\n'
GOOD_CHAIN = ('[[manipulators.m.chains]]\nname = "a"\n'
              '[[manipulators.m.chains.elements]]\ntype = "prismatic"\naxis = "x"\nrole = "actuated"\nstiffness = 1e4\n'
              '[[manipulators.m.chains.elements]]\ntype = "spring"\nlink = "bar"\n')


def chain_b(*elements: str) -> str:
    return '[[manipulators.m.chains]]\nname = "b"\n' + "".join(
        f"[[manipulators.m.chains.elements]]\n{e}\n" for e in elements)


PRISM = 'type = "prismatic"\naxis = "y"\nrole = "actuated"\nstiffness = 1e4'
BAD = [
    # (id, text after [manipulators.m] type = "chains", field, words in the message)
    ("unknown-element-type", GOOD_CHAIN + chain_b(PRISM, 'type = "spring"\nlink = "bar"', 'type = "hinge"'),
     "manipulators.m.chains[1].elements[2].type", ["'hinge'", "revolute", "parallelogram"]),
    ("unknown-link", GOOD_CHAIN + chain_b(PRISM, 'type = "spring"\nlink = "rod"'),
     "manipulators.m.chains[1].elements[1].link", ["'rod'", "bar"]),
    ("link-and-matrix", GOOD_CHAIN + chain_b(PRISM, f'type = "spring"\nlink = "bar"\ncompliance = {mat(np.eye(6))}'),
     "manipulators.m.chains[1].elements[1].link", ["either", "compliance"]),
    ("link-on-a-joint", GOOD_CHAIN + chain_b('type = "revolute"\naxis = "z"\nlink = "bar"'),
     "manipulators.m.chains[1].elements[0].link", ["spring"]),
    ("negative-k-act", GOOD_CHAIN + chain_b('type = "prismatic"\naxis = "y"\nrole = "actuated"\nstiffness = -1.0',
                                            'type = "spring"\nlink = "bar"'),
     "manipulators.m.chains[1].elements[0]", ["-1"]),
    ("not-spd-spring", GOOD_CHAIN + chain_b(PRISM, f'type = "spring"\ncompliance = {mat(-np.eye(6))}'),
     "manipulators.m.chains[1].elements[1]", ["positive"]),
    ("different-end-points", GOOD_CHAIN + chain_b(PRISM, 'type = "fixed"\ntranslation = [0.0, 5.0, 0.0]',
                                                  'type = "spring"\nlink = "bar"'),
     "manipulators.m.chains", ["same platform point", "a at", "b at"]),
    ("no-chains", "", "manipulators.m.chains", ["chains"]),
    ("empty-elements", '[[manipulators.m.chains]]\nname = "a"\nelements = []\n',
     "manipulators.m.chains[0].elements", ["non-empty"]),
    ("duplicate-chain-names", GOOD_CHAIN + GOOD_CHAIN, "manipulators.m.chains[1].name", ["'a'", "unique"]),
    ("postures-key", 'postures = ["Q0"]\n' + GOOD_CHAIN, "manipulators.m.postures", ["posture_name"]),
    ("foot-key", 'foot = "bar"\n' + GOOD_CHAIN, "manipulators.m.foot", ["'foot'", "chains"]),
    ("unknown-link-model", 'link_models = ["fea"]\n' + GOOD_CHAIN, "manipulators.m.link_models",
     ["'fea'", "explicit"]),
]


@pytest.mark.parametrize("case, body, fld, words", BAD, ids=[b[0] for b in BAD])
def test_bad_chains_one_line_naming_file_and_field(tmp_path, case, body, fld, words):
    f = tmp_path / "bad.toml"
    f.write_text(GOOD_HEAD + '[manipulators.m]\ntype = "chains"\n' + body)
    with pytest.raises(InputError) as ei:
        pipeline.load_study(f)
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith(f"{f}: {fld}:"), msg
    for w in words:
        assert w in msg, (w, msg)


def test_good_chains_load(tmp_path):
    # the base of the BAD table is itself valid: one chain, no [postures] needed
    f = tmp_path / "good.toml"
    f.write_text(GOOD_HEAD + '[manipulators.m]\ntype = "chains"\n' + GOOD_CHAIN)
    st = pipeline.load_study(f)
    e = st.manipulators["m"]
    assert e.type == "chains" and e.postures == ("as described",) and e.link_models == ("explicit",)
    assert dict(e.links) == {"a.spring1": "bar"}


def test_a_chain_without_springs_is_one_error_naming_the_manipulator(tmp_path):
    from linkfea.errors import SolverError

    f = tmp_path / "rigid.toml"
    f.write_text(GOOD_HEAD + '[manipulators.m]\ntype = "chains"\n' + GOOD_CHAIN
                 + chain_b(PRISM, 'type = "revolute"\naxis = "z"'))  # chain b: no 6-dof spring
    st = pipeline.load_study(f)  # valid as a description ...
    with pytest.raises(SolverError) as ei:  # ... but its stiffness is infinite in 5 directions
        pipeline.assemble_study(st, pipeline.resolve_links(st, cache=False), maps=False)
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith(f"{f}: manipulators.m ") and "'b'" in msg, msg
