"""The parallelogram leg (section IV.B, eqs. 14–17): numeric two-chain model and analytic K_Plg.

Geometry (eqs. 15–16)
    Two equal bars of length ``L`` at ``∓d/2`` along the base z axis, each with a
    passive revolute about y at both ends::

        T_up = T_z(-d/2) R_y(q + Δq1) T_x(L) V_s(θ_up) R_y(-q + Δq2) T_z(+d/2)
        T_dn = T_z(+d/2) R_y(q + Δq1) T_x(L) V_s(θ_dn) R_y(-q + Δq2) T_z(-d/2)

    ``V_s`` carries the bar's 6×6 compliance in its link frame (origin at the bar's far
    joint, x along the bar from the near joint; :mod:`linkfea.conventions`).  Both chains
    end at the far-end centre ``(L cos q, 0, -L sin q)`` with the base orientation.

Frames
    ``"base"``: origin at the far-end centre, axes of the parallelogram's base (the frame
    at the end of eqs. 15–16, after ``R_y(-q)``).
    ``"bar"``: same origin, axes of the bars (``R_y(q)``: x along the bars, y the joint axes).

Findings (checked in tests/test_parallelogram.py)
    * Eq. 17 holds in the **bar** frame, not in the base frame that eq. 14 implies by
      placing ``V_s`` after ``R_y(-q2)``: eq. 14 should read
      ``R_y(q) T_x(L) V_s(K_Plg) R_y(-q)`` (or ``V_s`` with ``K_Plg`` rotated by ``R_y(q)``).
      :func:`parallelogram_elements` does this.
    * The factor 2 is right and the ``K_ij`` are entries of ONE bar's stiffness
      ``K = C⁻¹`` in its link frame — exactly so only if the bar's compliance does not
      couple the kept components (ux, uy, rx, rz) with the ones released by the two
      revolutes (uz, ry) and has no coupling inside the kept set other than C26, as for a
      beam (eq. 13).  In general the entries to use are those of ``inv(C[kept, kept])``,
      and further couplings appear; :func:`closed_form_stiffness` is the exact general
      result (equal to the numeric model to rounding for any bar compliance):
      ``K = 2 [[Kvv, Kvω], [Kωv, Kωω + skew(r)ᵀ Kvv skew(r)]]`` with ``K_b`` the bar
      stiffness with uz, ry released and ``r = (d/2)(-sin q, 0, cos q)`` the bar's offset
      in the bar frame.
    * The sign of the (4, 6) term ``d² sin(2q) K22 / 8`` corresponds to active rotations
      ``R_y(q)`` (bar direction ``(cos q, 0, -sin q)``).
    * K_Plg has rank 5; its null direction is the parallelogram's circular translation,
      bar-frame z = base-frame ``(sin q, 0, cos q)``.  At ``cos q = 0`` the parallelogram
      is flat and K55 vanishes as well (rank 4).
    * The paper calls eq. 17 a "compliance matrix" in the text; it is a stiffness.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..conventions import adjoint, rotation_matrix, skew
from ..errors import InputError
from .chain import Chain, Composite, Fixed, Joint, Spring, rotation, translation
from .jacobian import chain_jacobian
from .stiffness import chain_stiffness

logger = logging.getLogger(__name__)

#: Parallelogram models: the two-chain model of eqs. 15–16, eq. 17 literally, the exact closed form.
MODELS = ("numeric", "analytic", "closed-form")
#: Default model of the manipulators (:mod:`.manipulators`) and of :func:`parallelogram_stiffness`.
DEFAULT_MODEL = "numeric"
#: Default model of a ``type = "parallelogram"`` element described as data (:mod:`.describe`).
DEFAULT_ELEMENT_MODEL = "analytic"
#: Frames of a parallelogram stiffness.
FRAMES = ("bar", "base")
_KEPT = [0, 1, 3, 5]   # ux, uy, rx, rz: what the two revolutes about y leave to the bar


def check_model(model, *, field: str | None = None) -> str:
    """``model`` if it is one of :data:`MODELS`, else :class:`InputError` naming the choices."""
    if model not in MODELS:
        raise InputError(f"parallelogram = {model!r}: must be one of {list(MODELS)}", field=field)
    return model


def _check(bar_compliance, length, width, q):
    C = np.asarray(bar_compliance, dtype=float)
    if C.shape != (6, 6):
        raise InputError(f"bar_compliance has shape {C.shape}: must be (6, 6) (in the bar's link frame)")
    Spring(compliance=C)  # SPD validation, raises InputError
    for nm, v in (("length", length), ("width", width)):
        if not np.isfinite(v) or v <= 0:
            raise InputError(f"parallelogram {nm} = {v!r}: must be a number > 0 (mm)")
    q = np.atleast_1d(np.asarray(q, dtype=float))
    if q.ndim != 1 or not np.all(np.isfinite(q)):
        raise InputError(f"parallelogram angle q must be a finite scalar or (P,) array (rad), got shape {q.shape}")
    return 0.5 * (C + C.T), float(length), float(width), q


def _rot_blocks(q: np.ndarray) -> np.ndarray:
    """(P, 6, 6) blkdiag(R_y(q), R_y(q)): the adjoint of a pure rotation."""
    return adjoint(rotation_matrix("y", q), np.zeros(3))


def to_frame(K_bar: np.ndarray, q, frame: str) -> np.ndarray:
    """Re-express a parallelogram stiffness given in the bar frame in ``frame`` (same origin)."""
    if frame not in FRAMES:
        raise InputError(f"frame = {frame!r}: must be one of {list(FRAMES)}")
    if frame == "bar":
        return K_bar
    B = _rot_blocks(np.atleast_1d(np.asarray(q, dtype=float)))
    return B @ K_bar @ np.swapaxes(B, 1, 2)      # base twist = B · bar twist


def parallelogram_chains(bar_compliance, length, width, q) -> tuple[Chain, Chain]:
    """The upper and lower serial chains of eqs. 15–16 (batched over ``q``, (P,))."""
    C, L, d, q = _check(bar_compliance, length, width, q)
    out = []
    for nm, s in (("up", -1.0), ("dn", 1.0)):
        out.append(Chain((Fixed(translation(0, 0, s * d / 2), name=f"{nm}_off"),
                          Joint("revolute", "y", q, name=f"{nm}_q1"),
                          Fixed(translation(L, 0, 0), name=f"{nm}_bar"),
                          Spring(compliance=C, name=f"{nm}_spring"),
                          Joint("revolute", "y", -q, name=f"{nm}_q2"),
                          Fixed(translation(0, 0, -s * d / 2), name=f"{nm}_back")), name=f"plg_{nm}"))
    return tuple(out)


def numeric_stiffness(bar_compliance, length, width, q) -> np.ndarray:
    """K_up + K_dn of the two-chain model, BASE frame at the far-end centre, (P, 6, 6)."""
    ups = [chain_stiffness(chain_jacobian(c)) for c in parallelogram_chains(bar_compliance, length, width, q)]
    return ups[0].K + ups[1].K


def analytic_stiffness(bar_compliance, length, width, q) -> np.ndarray:
    """Eq. 17 literally, with ``K_ij`` the entries of one bar's ``K = C⁻¹``; BAR frame, (P, 6, 6)."""
    C, L, d, q = _check(bar_compliance, length, width, q)
    K = np.linalg.inv(C)
    c, s = np.cos(q), np.sin(q)
    out = np.zeros((q.size, 6, 6))
    out[:, 0, 0] = K[0, 0]
    out[:, 1, 1] = K[1, 1]
    out[:, 1, 5] = out[:, 5, 1] = K[1, 5]
    out[:, 3, 3] = K[3, 3] + d ** 2 * c ** 2 * K[1, 1] / 4
    out[:, 3, 5] = out[:, 5, 3] = d ** 2 * np.sin(2 * q) * K[1, 1] / 8
    out[:, 4, 4] = d ** 2 * c ** 2 * K[0, 0] / 4
    out[:, 5, 5] = K[5, 5] + d ** 2 * s ** 2 * K[1, 1] / 4
    return 2.0 * out


def _closed_form_terms(bar_compliance, width):
    """Constant parts of the closed form: ``K(q) = 2 [K_b + sin²q·Kss + sin q cos q·Ksc + cos²q·Kcc]``.

    ``K_b`` is the bar stiffness with uz, ry released (``inv(C[kept, kept])`` on the kept
    components).  With ``r = d/2 (-sin q, 0, cos q)``, ``X = skew(r) = sin q Xs + cos q Xc`` is linear
    in ``(sin q, cos q)``, so ``Xᵀ K_vv X`` is a quadratic form in them with constant symmetric 3×3
    coefficients (computed once per call; no per-posture work but one small product).
    Returns ``M`` (4, 6, 6) with ``K(q) = Σ_k w_k(q) M_k``, ``w = [1, s², sc, c²]``.
    """
    C = np.asarray(bar_compliance, dtype=float)
    C = 0.5 * (C + C.T)
    half = 0.5 * float(width)
    Kb = np.zeros((6, 6))
    Kb[np.ix_(_KEPT, _KEPT)] = np.linalg.inv(C[np.ix_(_KEPT, _KEPT)])
    Kb = 0.5 * (Kb + Kb.T)
    Kvv = Kb[:3, :3]
    Xs, Xc = skew([-half, 0.0, 0.0]), skew([0.0, 0.0, half])
    Ksc = Xs.T @ Kvv @ Xc
    M = np.zeros((4, 6, 6))
    M[0] = 2.0 * Kb
    for i, T in enumerate((Xs.T @ Kvv @ Xs, Ksc + Ksc.T, Xc.T @ Kvv @ Xc)):
        M[1 + i, 3:, 3:] = (T + T.T)                   # 2 · sym(T)
    return M


def closed_form_stiffness(bar_compliance, length, width, q) -> np.ndarray:
    """Exact closed form for any bar compliance (see module docstring); BAR frame, (P, 6, 6).

    ``K = 2 [[Kvv, Kvω], [Kωv, Kωω + skew(r)ᵀ Kvv skew(r)]]``, symmetric by construction (every term
    is a symmetric constant times a scalar of q)."""
    C, L, d, q = _check(bar_compliance, length, width, q)
    return closed_form(C, d, q)


def closed_form(C, width, q) -> np.ndarray:
    """:func:`closed_form_stiffness` without the input checks (for the fast engines), (P, 6, 6)."""
    q = np.atleast_1d(np.asarray(q, dtype=float))
    M = _closed_form_terms(C, width)
    s, c = np.sin(q), np.cos(q)
    W = np.empty((q.size, 4))
    W[:, 0] = 1.0
    W[:, 1] = s * s
    W[:, 2] = s * c
    W[:, 3] = c * c
    # c_einsum, not matmul: a BLAS gemm would wake BLAS threads that spin against the kernel's own
    return np.einsum("pk,kj->pj", W, M.reshape(4, 36)).reshape(q.size, 6, 6)


def parallelogram_stiffness(bar_compliance, length, width, q, *, model: str = DEFAULT_MODEL,
                            frame: str = "bar") -> np.ndarray:
    """6×6 stiffness of a parallelogram at its far-end centre (rank 5), (P, 6, 6).

    Parameters
    ----------
    bar_compliance : (6, 6)
        Compliance of ONE bar in its link frame (mm/N, 1/N, rad/(N·mm)).
    length : float
        Bar length L between joint centres, mm.
    width : float
        Distance d between the two bars, mm.
    q : float or (P,)
        Parallelogram angle (rad): the bars point along ``R_y(q) e_x = (cos q, 0, -sin q)``.
    model : {"numeric", "analytic", "closed-form"}
        Two-chain model of eqs. 15–16; eq. 17 literally; or the exact closed form.
    frame : {"bar", "base"}
        Axes of the result (see module docstring); the origin is the far-end centre.

    Examples
    --------
    >>> C = np.diag([1e-4, 2e-3, 3e-3, 1e-6, 2e-7, 3e-7])
    >>> K = parallelogram_stiffness(C, 300.0, 80.0, 0.3)
    >>> int(np.linalg.matrix_rank(K[0] * np.array([1, 1, 1, 1e-3, 1e-3, 1e-3])))
    5
    """
    if model not in MODELS:
        raise InputError(f"model = {model!r}: must be one of {list(MODELS)}")
    if frame not in FRAMES:
        raise InputError(f"frame = {frame!r}: must be one of {list(FRAMES)}")
    qa = np.atleast_1d(np.asarray(q, dtype=float))
    if model == "numeric":
        Kbase = numeric_stiffness(bar_compliance, length, width, qa)
        if frame == "base":
            return Kbase
        B = _rot_blocks(qa)
        return np.swapaxes(B, 1, 2) @ Kbase @ B
    fn = analytic_stiffness if model == "analytic" else closed_form_stiffness
    return to_frame(fn(bar_compliance, length, width, qa), qa, frame)


def parallelogram_elements(bar_compliance, length, width, q, *, model: str = DEFAULT_ELEMENT_MODEL,
                           name: str = "plg") -> tuple:
    """Chain elements of a parallelogram leg: eq. 14 with the spring in the frame where eq. 17 holds.

    ``(Fixed(R_y(q) T_x(L)), Spring(stiffness=K_Plg in the bar frame), Fixed(R_y(-q)))``: the
    chain continues at the far-end centre with the base orientation.  The singular spring's
    null direction (the parallelogram's circular translation) becomes a passive coordinate
    of the chain (a ``J_q`` column labelled ``<name>:free0``).
    """
    qa = np.atleast_1d(np.asarray(q, dtype=float))
    K = parallelogram_stiffness(bar_compliance, length, width, qa, model=model, frame="bar")
    K = 0.5 * (K + np.swapaxes(K, 1, 2))
    sq = qa if qa.size > 1 else qa[0]
    return (Fixed(rotation("y", sq) @ translation(float(length), 0, 0), name=f"{name}_bar"),
            Spring(stiffness=K if qa.size > 1 else K[0], name=name),
            Fixed(rotation("y", -sq), name=f"{name}_back"))


@dataclass(frozen=True, eq=False)
class Parallelogram(Composite):
    """A parallelogram leg as ONE chain element, described by its data (eq. 14).

    The engine that evaluates the chain realises it (:func:`realise`): the robust VJM core with
    :func:`parallelogram_elements` (the default), the fast engines of the workspace maps with their
    closed-form springs.  Parameters as :func:`parallelogram_stiffness`; ``model`` one of :data:`MODELS`.
    """

    bar_compliance: Any
    length: float
    width: float
    q: Any
    model: str = DEFAULT_MODEL
    name: str = "plg"

    def __post_init__(self):
        check_model(self.model, field="parallelogram")
        object.__setattr__(self, "q", np.asarray(self.q, dtype=float))

    @property
    def batch(self) -> int:
        return int(self.q.shape[0]) if self.q.ndim == 1 else 1

    def elements(self, build=parallelogram_elements) -> tuple:
        """The chain elements standing for this parallelogram, by ``build`` (an engine's realisation)."""
        return build(self.bar_compliance, self.length, self.width, self.q, model=self.model, name=self.name)


def realise(chain: Chain, build=parallelogram_elements) -> Chain:
    """``chain`` with every :class:`Parallelogram` replaced by ``build``'s elements (default: the VJM core's).

    >>> from linkfea.assemble.chain import Joint
    >>> C = np.diag([1e-4, 2e-3, 3e-3, 1e-6, 2e-7, 3e-7])
    >>> ch = realise(Chain((Joint("revolute", "z", 0.1), Parallelogram(C, 300.0, 80.0, 0.2))))
    >>> [type(e).__name__ for e in ch.elements], ch.realised
    (['Joint', 'Fixed', 'Spring', 'Fixed'], True)
    """
    if chain.realised:
        return chain
    els: list = []
    for e in chain.elements:
        els.extend(e.elements(build) if isinstance(e, Parallelogram) else (e,))
    return Chain(tuple(els), name=chain.name)
