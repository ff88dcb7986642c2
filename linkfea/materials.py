"""Materials: isotropic, transversely isotropic and orthotropic linear elastic, by name or given directly.

The named materials live in ``<data>/materials.toml`` (see :mod:`linkfea.paths`), one table per
name.  A table is one of

``model = "isotropic"`` (the default)
    ``E`` (MPa) and ``nu``.
``model = "transversely_isotropic"``
    axis 1 is the symmetry axis (the fibre): ``E1``, ``E2``, ``nu12``, ``G12``, ``nu23``; then
    ``E3 = E2``, ``nu13 = nu12``, ``G13 = G12`` and ``G23 = E2 / (2 (1 + nu23))``.
``model = "orthotropic"``
    the nine engineering constants ``E1, E2, E3`` (MPa), ``nu12, nu13, nu23`` (``nu_ij`` =
    −ε_j/ε_i under stress along i) and ``G12, G13, G23`` (MPa).
``model = "wound"``
    a filament-wound tube wall: a balanced ±``winding_angle`` (degrees from the tube axis)
    laminate of the named unidirectional ``ply``, smeared to an equivalent homogeneous
    orthotropic layer (:func:`wound_layer`), with axes 1 = tube axis, 2 = hoop, 3 = radial.

Every table may carry ``density`` (t/mm³, e.g. steel 7.85e-9) and ``description``.  The compliance
of every anisotropic set is checked positive definite (:func:`check_constants`); the error names the
condition that fails.

>>> m = material_by_name("steel")
>>> (m.E, m.nu)
(210000.0, 0.3)
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .bounds import E_MAX, E_MIN
from .errors import InputError, check_number
from .paths import materials_file
from .tomlio import read_toml

logger = logging.getLogger(__name__)

#: Material models of a table's ``model`` key.
MODELS = ("isotropic", "transversely_isotropic", "orthotropic", "wound")
#: The nine engineering constants of an orthotropic material, in :attr:`Material.constants` order.
ORTHOTROPIC_KEYS = ("E1", "E2", "E3", "nu12", "nu13", "nu23", "G12", "G13", "G23")
TRANSVERSE_KEYS = ("E1", "E2", "nu12", "G12", "nu23")
_VOIGT = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))  # 11, 22, 33, 23, 13, 12


@dataclass(frozen=True)
class Material:
    """A linear elastic material.

    Attributes
    ----------
    E
        Young's modulus, MPa (N/mm²), > 0; for an anisotropic material E1 (along material axis 1).
    nu
        Poisson's ratio, in (-1, 0.5); for an anisotropic material nu12.
    name
        Name in the material table, or ``None`` when given directly.
    density
        Mass density in t/mm³ (the mass unit consistent with mm, N, MPa: 1 t/mm³ = 1e12 kg/m³;
        steel 7.85e-9), ``None`` when unknown.  Not part of the cache key (no compliance depends on it).
    model
        ``"isotropic"`` or ``"orthotropic"`` (transversely isotropic and wound sets are stored as
        their nine orthotropic constants).
    constants
        ``()`` for isotropic, else the nine :data:`ORTHOTROPIC_KEYS` values (MPa, -).
    """

    E: float
    nu: float
    name: str | None = None
    density: float | None = None
    model: str = "isotropic"
    constants: tuple[float, ...] = ()

    @property
    def isotropic(self) -> bool:
        return self.model == "isotropic"

    def engineering(self) -> dict[str, float]:
        """The nine orthotropic engineering constants (isotropic: E, nu and G = E/2(1+nu))."""
        if self.isotropic:
            G = self.E / (2 * (1 + self.nu))
            vals = (self.E,) * 3 + (self.nu,) * 3 + (G,) * 3
        else:
            vals = self.constants
        return dict(zip(ORTHOTROPIC_KEYS, vals))

    def compliance(self) -> np.ndarray:
        """6×6 compliance in material axes (Voigt 11, 22, 33, 23, 13, 12; engineering shear
        strains), 1/MPa."""
        c = self.engineering()
        E1, E2, E3, n12, n13, n23, G12, G13, G23 = (c[k] for k in ORTHOTROPIC_KEYS)
        S = np.zeros((6, 6))
        S[0, 0], S[1, 1], S[2, 2] = 1 / E1, 1 / E2, 1 / E3
        S[0, 1] = S[1, 0] = -n12 / E1
        S[0, 2] = S[2, 0] = -n13 / E1
        S[1, 2] = S[2, 1] = -n23 / E2
        S[3, 3], S[4, 4], S[5, 5] = 1 / G23, 1 / G13, 1 / G12
        return S

    def stiffness(self) -> np.ndarray:
        """6×6 stiffness in material axes (the inverse of :meth:`compliance`), MPa."""
        return np.linalg.inv(self.compliance())

    def canonical(self) -> dict[str, Any]:
        """The result-determining content (what a cache key hashes)."""
        if self.isotropic:
            return {"E": float(self.E), "nu": float(self.nu)}
        return {"model": "orthotropic", **{k: float(v) for k, v in self.engineering().items()}}

    def beam_moduli(self) -> tuple[float, float]:
        """(axial modulus, shear modulus) a beam along material axis 1 uses: (E1, G12), MPa.

        Exact for the axial and the bending terms of a homogeneous section whose axis 1 is the
        beam axis; for shear and torsion G12 is exact in the plane 1-2 and G13 in the plane 1-3
        (the beam models take G12 for both, see :mod:`linkfea.models.sections`).
        """
        c = self.engineering()
        return c["E1"], c["G12"]


def _number(v, *, source, field) -> float:
    """A finite number (no booleans; |v| within :data:`linkfea.errors.NUMBER_LIMIT`)."""
    return check_number(v, source=source, field=field, minimum=None)


def check_material(E, nu, *, name: str | None = None, source: str | None = None,
                   prefix: str = "material", density=None) -> Material:
    """Validate an isotropic ``E`` and ``nu`` and return a :class:`Material`.

    Raises
    ------
    InputError
        ``E`` not a finite number > 0, or ``nu`` not a number in (-1, 0.5).
    """
    E = _number(E, source=source, field=f"{prefix}.E")
    if not E_MIN <= E <= E_MAX:  # linkfea.bounds: 1/E and E*I stay finite
        raise InputError(f"{E!r}: must be in [{E_MIN:g}, {E_MAX:g}] (Young's modulus, MPa)",
                         source=source, field=f"{prefix}.E")
    nu = _number(nu, source=source, field=f"{prefix}.nu")
    if not -1.0 < nu < 0.5:
        raise InputError(f"{nu!r}: must be in (-1, 0.5) (Poisson's ratio)", source=source,
                         field=f"{prefix}.nu")
    return Material(E=E, nu=nu, name=name, density=_density(density, source, prefix))


def _density(v, source, prefix) -> float | None:
    if v is None:
        return None
    return check_number(v, source=source, field=f"{prefix}.density", minimum=0.0, maximum=1e-6,
                        unit=" (t/mm³; steel 7.85e-9)")


def check_constants(c: Mapping[str, float], *, source: str | None = None, prefix: str = "material") -> None:
    """Check that the orthotropic compliance of the engineering constants ``c`` is positive definite.

    The conditions (Lempriere 1968; Jones, *Mechanics of Composite Materials*, §2.4): every
    ``E_i > 0`` and ``G_ij > 0``; ``|nu_ij| < sqrt(E_i / E_j)``; and
    ``Δ = 1 − ν12 ν21 − ν23 ν32 − ν13 ν31 − 2 ν21 ν32 ν13 > 0`` (``ν_ji = ν_ij E_j / E_i``).

    Raises
    ------
    InputError
        Naming the first condition that fails, with its value.
    """
    for k in ("E1", "E2", "E3", "G12", "G13", "G23"):
        if c[k] <= 0:
            raise InputError(f"{c[k]!r}: must be > 0 (MPa; compliance not positive definite)",
                             source=source, field=f"{prefix}.{k}")
    for (i, j) in ((1, 2), (1, 3), (2, 3)):
        nu, Ei, Ej = c[f"nu{i}{j}"], c[f"E{i}"], c[f"E{j}"]
        bound = math.sqrt(Ei / Ej)
        if not abs(nu) < bound:
            raise InputError(f"{nu!r}: |nu{i}{j}| must be < sqrt(E{i}/E{j}) = {bound:.4g} "
                             "(compliance not positive definite)", source=source, field=f"{prefix}.nu{i}{j}")
    E1, E2, E3 = c["E1"], c["E2"], c["E3"]
    n12, n13, n23 = c["nu12"], c["nu13"], c["nu23"]
    n21, n31, n32 = n12 * E2 / E1, n13 * E3 / E1, n23 * E3 / E2
    delta = 1 - n12 * n21 - n23 * n32 - n13 * n31 - 2 * n21 * n32 * n13
    if not delta > 0:
        raise InputError(f"1 - nu12 nu21 - nu23 nu32 - nu13 nu31 - 2 nu21 nu32 nu13 = {delta:.4g}: must be > 0 "
                         "(compliance not positive definite)", source=source, field=f"{prefix}.nu23")


def _constants(entry: Mapping, keys, *, source, prefix) -> dict[str, float]:
    missing = [k for k in keys if k not in entry]
    if missing:
        raise InputError(f"missing; a {entry.get('model')} material needs {', '.join(keys)}",
                         source=source, field=f"{prefix}.{missing[0]}")
    return {k: _number(entry[k], source=source, field=f"{prefix}.{k}") for k in keys}


_COMMON = ("model", "density", "description", "name")


def _check_table_keys(entry: Mapping, allowed, *, source, prefix) -> None:
    unknown = sorted(set(entry) - set(allowed) - set(_COMMON))
    if unknown:
        raise InputError(f"unknown key {unknown[0]!r} for model {entry.get('model', 'isotropic')!r}; "
                         f"valid keys: {', '.join(tuple(allowed) + _COMMON[:3])}", source=source,
                         field=f"{prefix}.{unknown[0]}")


def material_from_table(entry: Mapping[str, Any], *, name: str | None = None, source: str | None = None,
                        prefix: str = "material", plies: Mapping[str, Material] | None = None,
                        extra_keys=()) -> Material:
    """A :class:`Material` from one table (a ``materials.toml`` entry or a link file's ``[material]``).

    ``plies`` resolves the ``ply`` of a ``wound`` table (default: the bundled table);
    ``extra_keys`` are keys the caller handles (e.g. ``axes``), ignored here.
    """
    entry = {k: v for k, v in entry.items() if k not in extra_keys}
    model = entry.get("model", "isotropic")
    if model not in MODELS:
        raise InputError(f"{model!r}: unknown material model; valid models: {', '.join(MODELS)}",
                         source=source, field=f"{prefix}.model")
    density = _density(entry.get("density"), source, prefix)
    if model == "isotropic":
        _check_table_keys(entry, ("E", "nu"), source=source, prefix=prefix)
        for k in ("E", "nu"):
            if k not in entry:
                raise InputError("missing; an isotropic material needs E (MPa) and nu", source=source,
                                 field=f"{prefix}.{k}")
        return check_material(entry["E"], entry["nu"], name=name, source=source, prefix=prefix,
                              density=density)
    if model == "orthotropic":
        _check_table_keys(entry, ORTHOTROPIC_KEYS, source=source, prefix=prefix)
        c = _constants(entry, ORTHOTROPIC_KEYS, source=source, prefix=prefix)
    elif model == "transversely_isotropic":
        _check_table_keys(entry, TRANSVERSE_KEYS, source=source, prefix=prefix)
        t = _constants(entry, TRANSVERSE_KEYS, source=source, prefix=prefix)
        if t["E2"] <= 0 or not -1.0 < t["nu23"] < 1.0:
            raise InputError(f"{t['nu23']!r}: nu23 must be in (-1, 1) and E2 > 0 (the transverse plane "
                             "is isotropic; compliance not positive definite)", source=source,
                             field=f"{prefix}.nu23")
        c = {"E1": t["E1"], "E2": t["E2"], "E3": t["E2"], "nu12": t["nu12"], "nu13": t["nu12"],
             "nu23": t["nu23"], "G12": t["G12"], "G13": t["G12"], "G23": t["E2"] / (2 * (1 + t["nu23"]))}
    else:  # wound
        _check_table_keys(entry, ("ply", "winding_angle"), source=source, prefix=prefix)
        for k in ("ply", "winding_angle"):
            if k not in entry:
                raise InputError("missing; a wound material needs ply (a material name) and winding_angle "
                                 "(degrees from the tube axis)", source=source, field=f"{prefix}.{k}")
        table = plies if plies is not None else load_materials()
        ply = entry["ply"]
        if not isinstance(ply, str) or ply not in table or table[ply].isotropic:
            valid = sorted(k for k, m in table.items() if not m.isotropic)
            raise InputError(f"{ply!r}: must name an anisotropic material; valid plies: {', '.join(valid)}",
                             source=source, field=f"{prefix}.ply")
        theta = _number(entry["winding_angle"], source=source, field=f"{prefix}.winding_angle")
        if not 0.0 <= theta <= 90.0:
            raise InputError(f"{theta!r}: must be in [0, 90] (degrees from the tube axis)", source=source,
                             field=f"{prefix}.winding_angle")
        c = wound_layer(table[ply], theta)
    check_constants(c, source=source, prefix=prefix)
    return Material(E=float(c["E1"]), nu=float(c["nu12"]), name=name, density=density, model="orthotropic",
                    constants=tuple(float(c[k]) for k in ORTHOTROPIC_KEYS))


# --- rotations ----------------------------------------------------------------------------------

def bond_matrix(R) -> np.ndarray:
    """Stress transformation (Bond) matrices ``M`` (..., 6, 6) of rotations ``R`` (..., 3, 3).

    ``R``'s columns are the material axes in the link frame (``x_link = R x_mat``); then
    ``σ_link = M σ_mat`` and ``C_link = M C_mat Mᵀ`` (Voigt 11, 22, 33, 23, 13, 12 with
    engineering shear strains).
    """
    R = np.asarray(R, float)
    M = np.empty(R.shape[:-2] + (6, 6))
    for I, (i, j) in enumerate(_VOIGT):
        for J, (k, l) in enumerate(_VOIGT):
            M[..., I, J] = R[..., i, k] * R[..., j, l]
            if k != l:
                M[..., I, J] += R[..., i, l] * R[..., j, k]
    return M


def rotate_stiffness(C, R) -> np.ndarray:
    """``C`` (6, 6, material axes) in the link frame for rotations ``R`` (..., 3, 3): (..., 6, 6)."""
    M = bond_matrix(R)
    return M @ np.asarray(C, float) @ np.swapaxes(M, -1, -2)


def _about3(theta_deg: float) -> np.ndarray:
    t = math.radians(theta_deg)
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def wound_layer(ply: Material, theta: float) -> dict[str, float]:
    """Engineering constants of a balanced ±``theta`` (degrees) laminate of ``ply``, smeared to one
    equivalent homogeneous orthotropic layer (axes: 1 = tube axis, 2 = hoop, 3 = wall normal).

    In-plane constants (E1, E2, nu12, G12) by classical lamination theory: the membrane stiffness
    ``A/h = (Q̄(+θ) + Q̄(−θ))/2`` of the plane-stress reduced ply stiffnesses ``Q̄`` (Jones, §4.2);
    ``A16 = A26 = 0`` for a balanced laminate.  Out-of-plane constants (E3, nu13, nu23, G13, G23)
    from the equal-strain (Voigt) average of the two rotated 3-D ply stiffnesses.

    Limits: the membrane behaviour of a wall of many thin ±θ ply pairs; the bending–twisting
    coupling (D16, D26) of a finite stack, the free-edge and ply-level stresses, the winding
    pattern's crossovers and the lower fibre fraction of wet winding are not represented, and
    the out-of-plane constants are an upper (Voigt) estimate.
    """
    ip = [0, 1, 5]  # 11, 22, 12 (plane stress)
    A = np.zeros((3, 3))
    Cavg = np.zeros((6, 6))
    C = ply.stiffness()
    for sign in (1.0, -1.0):
        R = _about3(sign * theta)
        Cr = rotate_stiffness(C, R)
        Cavg += 0.5 * Cr
        Sr = np.linalg.inv(Cr)
        A += 0.5 * np.linalg.inv(Sr[np.ix_(ip, ip)])  # Q̄ = (in-plane compliance)⁻¹ under σ33 = τ13 = τ23 = 0
    a = np.linalg.inv(A)
    Sav = np.linalg.inv(Cavg)
    return {"E1": 1 / a[0, 0], "E2": 1 / a[1, 1], "E3": 1 / Sav[2, 2],
            "nu12": -a[0, 1] / a[0, 0], "nu13": -Sav[0, 2] / Sav[0, 0], "nu23": -Sav[1, 2] / Sav[1, 1],
            "G12": 1 / a[2, 2], "G13": 1 / Sav[4, 4], "G23": 1 / Sav[3, 3]}


#: Material-axes choices of :class:`RegionLaw` besides an explicit pair of directions.
AXES = ("link", "cylindrical")


@dataclass(frozen=True)
class RegionLaw:
    """The material of one region of a link and its axes.

    Attributes
    ----------
    material
        The material (:class:`linkfea.materials.Material`).
    axes
        ``"link"`` (material axes 1, 2, 3 = link x, y, z), ``"cylindrical"`` (about the link x
        axis: 1 = axial x, 2 = hoop, 3 = radial, per quadrature point), or a 3×3 rotation
        (nested tuples) whose columns are the material axes 1, 2, 3 in the link frame
        (:func:`axes_matrix` makes one from a file's ``axes = [[a1], [a2]]``).
    form
        A user's scikit-fem ``BilinearForm`` over the vector basis (N/mm), assembled by
        ``skfem.asm`` instead of the material (its ``material`` then only names the region's
        material for reports); ``form_kwargs`` are passed to ``asm``.
    """

    material: Material
    axes: Any = "link"
    form: Any = None
    form_kwargs: Mapping[str, Any] | None = None

    @property
    def isotropic(self) -> bool:
        return self.form is None and self.material.isotropic

    def canonical(self) -> dict[str, Any]:
        """Result-determining content: the material's constants and, if anisotropic, the axes."""
        out = dict(self.material.canonical())
        if not self.material.isotropic:
            out["axes"] = self.axes if isinstance(self.axes, str) else [[float(x) for x in r] for r in self.axes]
        if self.form is not None:
            out["form"] = f"{getattr(self.form, '__module__', '?')}.{getattr(self.form, '__qualname__', repr(self.form))}"
        return out

    def to_dict(self) -> dict[str, Any]:
        """:meth:`canonical` plus the material's name (for reports and cache payloads)."""
        return {**self.canonical(), "name": self.material.name, "density": self.material.density}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "RegionLaw":
        """The law recorded by :meth:`to_dict` (not re-validated)."""
        if d.get("model", "isotropic") == "isotropic":
            mat = Material(d["E"], d["nu"], d.get("name"), d.get("density"))
        else:
            c = tuple(float(d[k]) for k in ORTHOTROPIC_KEYS)
            mat = Material(c[0], c[3], d.get("name"), d.get("density"), model="orthotropic", constants=c)
        axes = d.get("axes", "link")
        return cls(mat, axes if isinstance(axes, str) else tuple(tuple(r) for r in axes))


def axes_matrix(axes, *, source: str | None = None, field: str = "material.axes") -> np.ndarray | str:
    """``"link"``/``"cylindrical"``, or a (3, 3) rotation whose columns are the material axes in the
    link frame, from ``axes`` (a name, or the directions of axes 1 and 2, or of 1, 2 and 3).

    Raises
    ------
    InputError
        Not a choice, not two or three 3-vectors, zero, or not perpendicular (|cos| > 1e-6).
    """
    if isinstance(axes, str):
        if axes not in AXES:
            raise InputError(f"{axes!r}: must be one of {', '.join(AXES)} or [[a1], [a2]] (the directions "
                             "of material axes 1 and 2 in the link frame)", source=source, field=field)
        return axes
    try:
        A = np.array(axes, dtype=float)
    except (TypeError, ValueError):
        A = np.zeros(0)
    if A.ndim != 2 or A.shape[1] != 3 or A.shape[0] not in (2, 3) or not np.all(np.isfinite(A)):
        raise InputError(f"{axes!r}: must be [[a1], [a2]]: the directions of material axes 1 and 2 in the "
                         f"link frame (or one of {', '.join(AXES)})", source=source, field=field)
    n = np.linalg.norm(A, axis=1)
    if np.any(n == 0):
        raise InputError(f"{axes!r}: the axis directions must be non-zero", source=source, field=field)
    A = A / n[:, None]
    if abs(A[0] @ A[1]) > 1e-6:
        raise InputError(f"{axes!r}: axes 1 and 2 must be perpendicular (cos = {A[0] @ A[1]:.3g})",
                         source=source, field=field)
    a3 = np.cross(A[0], A[1])
    if A.shape[0] == 3 and np.linalg.norm(A[2] - a3) > 1e-6:
        raise InputError(f"{axes!r}: axis 3 must be axis 1 × axis 2 (right-handed)", source=source, field=field)
    return np.column_stack([A[0], A[1], a3])



def law_beam_moduli(law: "RegionLaw") -> tuple[float, float, float]:
    """``(E, G, nu)`` a beam along the link x axis takes from one region's law (MPa, MPa, -).

    Isotropic: ``E``, ``E/2(1 + nu)``, ``nu``.  Anisotropic: the compliance ``S'`` in the link frame
    (rotated by fixed ``axes``; ``link`` and ``cylindrical`` have axis 1 along x and need no
    rotation), ``E = 1/S'11`` (the axial modulus along x) and ``G = 1/S'66`` (the x–y shear
    modulus), ``nu = 0`` for the shear coefficients (the isotropic shear-coefficient formulas do not
    hold; Cowper's k at ν = 0).  With axes ``link`` or ``cylindrical`` that is E1 and G12.
    """
    m = law.material
    if m.isotropic:
        return m.E, m.E / (2 * (1 + m.nu)), m.nu
    S = m.compliance()
    if not isinstance(law.axes, str):
        M = bond_matrix(np.asarray(law.axes, float))
        S = np.linalg.inv(M @ np.linalg.inv(S) @ M.T)
    return 1.0 / S[0, 0], 1.0 / S[5, 5], 0.0


def region_beam_moduli(laws: Mapping[str, "RegionLaw"]) -> dict[str, tuple[float, float, float]]:
    """:func:`law_beam_moduli` of every region (name → ``(E, G, nu)``), in the laws' order."""
    return {name: law_beam_moduli(law) for name, law in laws.items()}


def beam_moduli(laws: Mapping[str, "RegionLaw"]) -> tuple[float, float, float, str | None]:
    """``(E, G, nu, note)``: the reference moduli the beam models use for a link of these region laws.

    The first region's :func:`law_beam_moduli` (the family's main member).  A link of several
    regions of different moduli has composite sections (:mod:`linkfea.models.cuts`, per-region moduli
    from :func:`region_beam_moduli`), in transformed form with these as reference moduli.  Limits
    (``note``): for an anisotropic region the x–z shear modulus (G13 with axes ``link``) is taken
    equal to the x–y one (G12); a wound tube's equivalent layer is its membrane (smeared) G12 — right
    for torsion and transverse shear of a thin wall, not for a thick one; composite shear areas and
    shear centres are exact only when G/E is the same in every part.
    """
    items = list(laws.items())
    name, law = items[0]
    E, G, nu = law_beam_moduli(law)
    notes = []
    if len(items) > 1 and len(set(region_beam_moduli(laws).values())) > 1:
        notes.append(f"composite sections of regions {', '.join(k for k, _ in items)} (transformed to "
                     f"region {name!r}'s moduli)")
    if any(not lw.material.isotropic for _, lw in items):
        notes.append("anisotropic: E = 1/S11, G = 1/S66 in the link frame (x–z shear taken equal), "
                     "shear coefficients at nu = 0")
    return E, G, nu, "; ".join(notes) or None


# --- the table ------------------------------------------------------------------------------------

def load_materials(path: str | Path | None = None) -> dict[str, Material]:
    """All named materials of the table at ``path`` (default: :func:`linkfea.paths.materials_file`)."""
    path = Path(path) if path is not None else materials_file()
    table = read_toml(path)
    out: dict[str, Material] = {}
    wound = []
    for name, entry in table.items():
        if not isinstance(entry, dict):
            raise InputError(f"{entry!r}: must be a table with E and nu", source=str(path), field=name)
        if entry.get("model") == "wound":
            wound.append(name)
            continue
        out[name] = material_from_table(entry, name=name, source=str(path), prefix=name)
    for name in wound:  # their plies are plain entries, read above
        out[name] = material_from_table(table[name], name=name, source=str(path), prefix=name, plies=out)
    return out


def material_by_name(name: str, *, source: str | None = None, field: str = "material.name") -> Material:
    """The named material; an :class:`InputError` lists the valid names."""
    table = load_materials()
    if not isinstance(name, str) or name not in table:
        raise InputError(f"unknown material {name!r}; valid materials: {', '.join(sorted(table))}",
                         source=source, field=field)
    return table[name]
