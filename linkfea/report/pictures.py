"""Pictures of the links and of the machines (matplotlib 3-D on the Agg canvas; no display).

Links (:func:`link_picture`)
    the meshed outer surface of an FEA link (:class:`linkfea.linksurface.LinkSurface`, from the
    link stage or its cache entry: nothing is solved here), shaded, the link grey, the clamp blue,
    the reference body orange, the link frame's axes drawn at the reference point; and six small
    panels with the deformed shape under each unit load, the displacement magnified by a factor
    stated in each panel.
Machines (:func:`machine_picture`)
    each manipulator at each study posture, drawn from its VJM chains
    (:mod:`linkfea.assemble.manipulators`): the frame of every chain element multiplied from the
    base, so the drawing is the geometry the stiffness model uses — actuator axes, feet, legs (both
    bars of a parallelogram), platform — with the ellipsoid ``{C_tt f : |f| = 1 N}`` of the
    platform point (translational block of C_m, the deflection under a 1 N force in every
    direction), magnified by one factor per machine (stated).

Both return the drawn numbers (:class:`LinkDrawing`, :class:`MachineDrawing`) with the file, so
tests check the pictures on their coordinates, not on pixels.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..assemble.chain import Fixed, Joint
from ..conventions import WRENCH
from ..linksurface import LABELS
from ..pipeline.machines import build_machine
from .canvas import DPI, Figure, Plot, new_figure
from .deflection import representative_model


def _save(fig, path: Path) -> Path:
    fig.savefig(path, format="png", dpi=DPI)   # the layout is explicit: no tight bbox (a second 3-D draw)
    return path

#: Colours: link, clamp, reference body (RGB).
COLOURS = {"link": (0.62, 0.64, 0.67), "clamp": (0.20, 0.40, 0.85), "reference": (0.95, 0.55, 0.10)}
#: Axis colours of the link frame (x, y, z).
AXIS_COLOURS = ("#d62728", "#2ca02c", "#1f77b4")
#: Largest drawn displacement of a deformed panel, as a fraction of the link's largest extent.
DEFORMED_FRACTION = 0.2
#: ... and the reference body's drawn rotation at most this, rad (when the compliance is given).
MAX_DRAWN_ROTATION = 0.35
_UNIT = {"F": "1 N", "M": "1 N·mm"}


def _nice(x: float) -> float:
    """``x`` rounded down to 1, 2 or 5 × a power of ten (a readable magnification)."""
    if not np.isfinite(x) or x <= 0:
        return 1.0
    e = np.floor(np.log10(x))
    m = x / 10**e
    return float((5 if m >= 5 else 2 if m >= 2 else 1) * 10**e)


def _shade(points, triangles, rgb, light=(0.35, -0.55, 0.75)):
    """Per-triangle RGBA: Lambert shading of the base colours ``rgb`` ((m, 3))."""
    a, b, c = (points[triangles[:, k]] for k in range(3))
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    L = np.asarray(light, float) / np.linalg.norm(light)
    f = 0.45 + 0.55 * np.abs(n @ L)
    return np.concatenate([np.clip(rgb * f[:, None], 0, 1), np.ones((len(f), 1))], 1)


def _box(ax, lo, hi, zoom=1.0):
    span = np.maximum(hi - lo, 1e-9)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(np.maximum(span, 0.08 * span.max()), zoom=zoom)


def _surface(ax, points, triangles, labels, *, alpha=1.0, edges=True):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # lazy: matplotlib is heavy (~0.5 s)

    rgb = np.array([COLOURS[LABELS[k]] for k in labels])
    fc = _shade(points, triangles, rgb)
    fc[:, 3] = alpha
    pc = Poly3DCollection(points[triangles], facecolors=fc,
                          edgecolors=(0, 0, 0, 0.18 * alpha) if edges else "none", linewidths=0.15)
    ax.add_collection3d(pc)


@dataclass(frozen=True, eq=False)
class LinkDrawing:
    """What :func:`link_picture` drew.

    Attributes
    ----------
    file
        The PNG.
    points : (n, 3)
        Undeformed vertices, mm, link frame.
    deformed : (6, n, 3)
        Drawn vertices of each deformed panel (Fx … Mz), mm.
    scales : (6,)
        Magnification of each panel (drawn displacement / computed displacement under the unit load).
    reference : (k,)
        Vertex indices of the reference body.
    """

    file: Path
    points: np.ndarray
    deformed: np.ndarray
    scales: np.ndarray
    reference: np.ndarray


def link_picture(link: str, surface, path: Path, *, compliance=None) -> LinkDrawing:
    """Draw a link's surface and its six deformed shapes into ``path`` (PNG).

    Parameters
    ----------
    link
        Link name (title).
    surface
        :class:`linkfea.linksurface.LinkSurface` in the link frame.
    compliance
        Optional (6, 6) FEA compliance; when given each panel also states the reference point's
        largest displacement component under that load (mm per N or per N·mm).
    """
    from matplotlib.patches import Patch  # lazy: matplotlib is heavy (~0.5 s)
    from matplotlib.ticker import MaxNLocator  # lazy: as above

    P, T, lab = surface.points, surface.triangles, surface.labels
    U = surface.displacements
    lo, hi = P.min(0), P.max(0)
    extent = float(np.max(hi - lo))
    spans = np.sort(hi - lo)
    ax_len = min(0.25 * extent, max(0.1 * extent, 2.0 * spans[1]))   # visible, without dwarfing a slender link
    fig = new_figure(11.0, 7.6)
    # overview: the top row, full width
    ax = fig.add_axes([0.0, 0.50, 1.0, 0.46], projection="3d")
    ax.computed_zorder = False                    # the frame's arrows stay visible through the part
    _surface(ax, P, T, lab)
    for k, (axis, col) in enumerate(zip("xyz", AXIS_COLOURS)):
        d = np.zeros(3)
        d[k] = ax_len
        ax.quiver(0, 0, 0, *d, color=col, lw=2.0, arrow_length_ratio=0.2, zorder=10)
        ax.text(*(1.12 * d), axis, color=col, fontsize=10, weight="bold", zorder=11)
    ax.scatter([0], [0], [0], color="k", s=14, depthshade=False, zorder=12)
    blo = np.minimum(lo, -0.02 * extent)
    bhi = np.maximum(hi, 1.2 * ax_len)
    _box(ax, blo, bhi, zoom=1.45 if extent > 5 * spans[1] else 1.1)    # a slender link fills the width
    ax.view_init(elev=24, azim=-125)
    ax.set_xlabel("x, mm", fontsize=8, labelpad=6)
    ax.set_ylabel("y, mm", fontsize=8)
    ax.set_zlabel("z, mm", fontsize=8)
    ax.tick_params(labelsize=7)
    for k, span in enumerate(bhi - blo):
        if span < 0.3 * extent:   # a thin direction: few ticks, or the labels overlap
            getattr(ax, "xyz"[k] + "axis").set_major_locator(MaxNLocator(2))

    handles = [Patch(color=COLOURS["link"], label="link"), Patch(color=COLOURS["clamp"], label="clamp (fixed)"),
               Patch(color=COLOURS["reference"], label="reference body (loaded)")]
    ax.legend(handles=handles, loc="upper left", fontsize=8, frameon=False)
    dec = (f", decimated from {surface.source_triangles} to {len(T)} triangles" if surface.decimated
           else f", {len(T)} triangles")
    ax.set_title(f"link {link}: FEA mesh surface{dec}; link frame at the reference point "
                 f"(arrows {ax_len:.3g} mm)", fontsize=9)
    # six deformed panels
    deformed = np.empty_like(U)
    scales = np.empty(6)
    for j in range(6):
        umax = float(np.max(np.linalg.norm(U[j], axis=1)))
        s = DEFORMED_FRACTION * extent / umax if umax > 0 else 1.0
        if compliance is not None:          # a linearised rotation drawn beyond ~20° distorts the part
            rot = float(np.linalg.norm(np.asarray(compliance, float)[3:, j]))
            s = min(s, MAX_DRAWN_ROTATION / rot) if rot > 0 else s
        s = _nice(s)
        scales[j] = s
        deformed[j] = P + s * U[j]
        r, c = divmod(j, 3)
        a = fig.add_axes([c / 3, 0.25 - 0.25 * r, 1 / 3, 0.24], projection="3d")
        _surface(a, P, T, np.zeros_like(lab), alpha=0.12, edges=False)      # undeformed ghost
        _surface(a, deformed[j], T, lab, edges=False)
        dlo = np.minimum(deformed[j].min(0), lo)
        dhi = np.maximum(deformed[j].max(0), hi)
        _box(a, dlo, dhi, zoom=1.05)
        a.view_init(elev=24, azim=-125)
        a.set_axis_off()
        name = WRENCH[j]
        a.set_title(f"{name} = {_UNIT[name[0]]}: max |u| {umax:.2e} mm, drawn ×{s:.0e}", fontsize=8, pad=0)
    fig.text(0.5, 0.005, f"Deformed shapes under each unit load (grey ghost: undeformed); link frame axes as above; "
             f"largest extent {extent:.0f} mm.", ha="center", fontsize=8)
    _save(fig, path)
    return LinkDrawing(Path(path), P, deformed, scales, surface.vertices_of("reference"))


# ------------------------------------------------------------------------------------------------ machines


@dataclass(frozen=True, eq=False)
class ChainDrawing:
    """One chain as drawn: labelled polyline points (mm, world)."""

    name: str
    base: np.ndarray           # (3,) first frame (the actuator's frame)
    actuator: np.ndarray       # (3,) frame after the actuated joint (carriage / arm root)
    actuator_axis: np.ndarray  # (3,) unit axis of the actuated joint, world
    actuator_kind: str
    joints: tuple              # ((label, (3,)), ...) every frame origin along the chain
    foot: tuple                # (start (3,), end (3,)) of the first rigid offset after the actuator (arm/foot)
    legs: tuple                # ((start (3,), end (3,)), ...): one line, or a parallelogram's two bars
    leg_centre: tuple          # (start (3,), end (3,)) of the leg's centre line
    end: np.ndarray            # (3,) the chain's end (the platform point)


@dataclass(frozen=True, eq=False)
class MachineDrawing:
    """What :func:`machine_picture` drew, per posture: chains and the ellipsoid."""

    file: Path
    postures: tuple            # names
    points: np.ndarray         # (P, 3)
    chains: tuple              # per posture a tuple of ChainDrawing
    ellipsoid_axes: np.ndarray  # (P, 3, 3) drawn semi-axes (columns), mm; zero along an unresisted direction
    ellipsoid_scale: float     # mm drawn per mm of deflection under 1 N
    unresisted: tuple = ()     # per posture (3, k) unit directions of unbounded compliance (k = 0: none)


def _frames(chain, j: int):
    """``[(element, T_after)]`` for posture ``j`` of a batched chain (world)."""
    T = np.eye(4)
    out = []
    for e in chain.elements:
        if isinstance(e, Fixed):
            E = e.T[j] if e.T.ndim == 3 else e.T
        elif isinstance(e, Joint):
            E = e.transform()
            E = E[j] if E.ndim == 3 else E
        else:
            E = np.eye(4)                                  # a spring at its nominal (zero) deflection
        out.append((e, T.copy(), T @ E))
        T = T @ E
    return out


def chain_drawing(chain, j: int, *, parallelogram_width: float | None = None) -> ChainDrawing:
    """Points of ``chain`` at posture ``j``: the frames of its elements (no kinematics of its own)."""
    fr = _frames(chain, j)
    base = fr[0][2][:3, 3]
    act = next(((e, Tb, Ta) for e, Tb, Ta in fr if isinstance(e, Joint) and e.role == "actuated"), None)
    if act is None:
        act_pt, axis, kind = base, np.zeros(3), "none"
    else:
        e, Tb, Ta = act
        act_pt, axis, kind = Ta[:3, 3], Tb[:3, :3] @ e.axis, e.kind
    joints = []
    for e, _, Ta in fr:
        p = Ta[:3, 3]
        if not joints or np.linalg.norm(p - joints[-1][1]) > 1e-9:
            joints.append((e.name or type(e).__name__.lower(), p))
    foot_el = next(((Tb[:3, 3], Ta[:3, 3]) for e, Tb, Ta in (fr[fr.index(act) + 1:] if act is not None else fr)
                    if isinstance(e, Fixed)), (act_pt, act_pt))
    # the leg: the longest Fixed translation after the actuator ("leg", "plg_bar", ...)
    after = fr[fr.index(act) + 1:] if act is not None else fr
    legs = [(e, Tb, Ta) for e, Tb, Ta in after if isinstance(e, Fixed) and (e.name == "leg" or e.name.endswith("_bar"))]
    if not legs:
        cand = [(e, Tb, Ta) for e, Tb, Ta in after if isinstance(e, Fixed)]
        legs = [max(cand, key=lambda x: np.linalg.norm(x[2][:3, 3] - x[1][:3, 3]))] if cand else []
    lines, centre = [], (act_pt, act_pt)
    if legs:
        e, Tb, Ta = legs[0]
        s, t = Tb[:3, 3], Ta[:3, 3]
        centre = (s, t)
        if e.name.endswith("_bar") and parallelogram_width:
            z = Tb[:3, :3] @ np.array([0.0, 0.0, 1.0])      # the bars are d apart along the frame's z
            lines = [(s - 0.5 * parallelogram_width * z, t - 0.5 * parallelogram_width * z),
                     (s + 0.5 * parallelogram_width * z, t + 0.5 * parallelogram_width * z)]
        else:
            lines = [(s, t)]
    return ChainDrawing(chain.name, base, act_pt, axis, kind, tuple(joints), foot_el, tuple(lines), centre,
                        fr[-1][2][:3, 3])


def _ellipsoid(ax, centre, A, colour):
    u, v = np.mgrid[0:2 * np.pi:24j, 0:np.pi:12j]
    S = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], -1)
    X = centre + S @ A.T
    ax.plot_surface(X[..., 0], X[..., 1], X[..., 2], color=colour, alpha=0.35, linewidth=0, shade=True)
    for k in range(3):                  # the principal axes: a needle-like ellipsoid stays visible
        ax.plot(*np.stack([centre - A[:, k], centre + A[:, k]]).T, color=colour, lw=1.2)


def machine_picture(name: str, machine, postures, compliances, path: Path, *, scale: float,
                    title: str = "", principal=None) -> MachineDrawing:
    """Draw ``machine`` at each posture with the translational compliance ellipsoid.

    Parameters
    ----------
    machine
        A manipulator object (:func:`linkfea.pipeline.build_machine`): its ``chains(points)``
        are drawn.
    postures
        ``name -> (3,) point`` (mm, world).
    compliances
        ``name -> (6, 6)`` C_m at the posture (world, about the point).
    scale
        Drawn mm per mm of deflection under 1 N (the ellipsoid's semi-axes are the principal
        translational compliances × 1 N × ``scale``).
    principal
        Optional ``name -> PrincipalCompliances`` of each posture (:func:`linkfea.assemble.stiffness.principal_of`).
        At a singular posture ``C`` is a pseudo-inverse, zero along the unresisted directions; the
        principal values there are +inf.  Given, they are drawn: the ellipsoid of the finite
        principal compliances, and each unresisted direction as a dashed red line across the panel
        with "∞" in the title, never a pseudo-inverse's flat ellipsoid passed off as stiff.
    """
    names = tuple(postures)
    pts = np.array([postures[n] for n in names], float)
    chains = machine.chains(pts)
    width = getattr(machine, "parallelogram_width", None) if hasattr(machine, "parallelogram") else None
    n = len(names)
    width_in = max(4.3 * n, 6.5)
    fig = new_figure(width_in, 4.9)
    drawn, axes_all, free = [], [], []
    allp = []
    per = [tuple(chain_drawing(ch, j, parallelogram_width=width) for ch in chains) for j in range(n)]
    for cds in per:
        for cd in cds:
            allp += [cd.base, cd.actuator, cd.end, *[p for _, p in cd.joints], *[q for l in cd.legs for q in l]]
    allp = np.array(allp)
    lo, hi = allp.min(0), allp.max(0)
    mid, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) * 1.08
    rail = 0.25 * float(np.max(hi - lo))
    for j, (pn, cds) in enumerate(zip(names, per)):
        ax = fig.add_subplot(1, n, j + 1, projection="3d")
        for k, cd in enumerate(cds):
            col = f"C{k}"
            if cd.actuator_kind == "prismatic":
                ax.plot(*np.stack([cd.base - rail * cd.actuator_axis, cd.base + rail * cd.actuator_axis]).T,
                        color="0.35", lw=4, alpha=0.5, solid_capstyle="butt")
            elif cd.actuator_kind == "revolute":
                ax.plot(*np.stack([cd.base - 0.04 * rail * 4 * cd.actuator_axis,
                                   cd.base + 0.04 * rail * 4 * cd.actuator_axis]).T, color="0.25", lw=5)
            ax.scatter(*cd.actuator, color="0.2", marker="s", s=30, depthshade=False)
            js = np.array([p for _, p in cd.joints])
            ax.plot(*js.T, color=col, lw=1.0, alpha=0.8)
            ax.plot(*np.stack(cd.foot).T, color=col, lw=4.0, solid_capstyle="round")
            for s, t in cd.legs:
                ax.plot(*np.stack([s, t]).T, color=col, lw=2.4)
            if len(cd.legs) == 2:
                for q in (0, 1):
                    ax.plot(*np.stack([cd.legs[0][q], cd.legs[1][q]]).T, color=col, lw=1.2)
            ax.scatter(*cd.leg_centre[0], color=col, s=14, depthshade=False)
            ax.scatter(*cd.leg_centre[1], color=col, s=14, depthshade=False)
        ends = np.array([cd.leg_centre[1] for cd in cds])
        if len(ends) >= 3:
            ax.plot(*np.vstack([ends, ends[:1]]).T, color="k", lw=1.5)
        bases = np.array([cd.actuator for cd in cds])
        if getattr(machine, "kind", "") == "delta":
            ax.plot(*np.vstack([bases, bases[:1]]).T, color="0.3", lw=1.2, ls="--")
        p = pts[j]
        ax.scatter(*p, color="k", marker="*", s=60, depthshade=False)
        if principal is not None and pn in principal:
            lam = np.asarray(principal[pn].translational, float)
            V = np.asarray(principal[pn].translational_directions, float)
        else:
            C = np.asarray(compliances[pn], float)[:3, :3]
            lam, V = np.linalg.eigh(0.5 * (C + C.T))
        inf = np.isposinf(lam)
        A = V * (np.where(inf, 0.0, np.maximum(lam, 0)) * scale)
        _ellipsoid(ax, p, A, "#9467bd")
        drawn.append(A)
        free.append(V[:, inf])
        for u in V[:, inf].T:           # the platform point moves freely along u: a line, not a flat ellipsoid
            ax.plot(*np.stack([p - half * u, p + half * u]).T, color="#d62728", lw=2.0, ls=(0, (6, 3)), zorder=20)
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(mid[2] - half, mid[2] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(*((12, -60) if getattr(machine, "kind", "") == "delta" else (24, 35)))
        ax.set_xlabel("x, mm", fontsize=7)
        ax.set_ylabel("y, mm", fontsize=7)
        ax.set_zlabel("z, mm", fontsize=7)
        ax.tick_params(labelsize=6)
        if inf.any():
            u = V[:, inf][:, 0]
            head = f"largest compliance ∞: singular, unresisted along ({', '.join(f'{v:.2f}' for v in u)})"
        else:
            head = f"largest compliance {lam[-1]:.2e} mm/N"
        ax.set_title(f"{pn} = ({', '.join(f'{v:g}' for v in p)}) mm\n{head}", fontsize=8)
        axes_all.append(ax)

    legend = textwrap.fill(f"{title or name}: grey bars = actuator axes, squares = actuated joints, thick = feet/arms, "
                           f"coloured = legs (one colour per chain), black = platform, star = platform point; violet "
                           f"ellipsoid = deflection of the platform point under 1 N in every direction, drawn ×{scale:.0e}"
                           + ("; red dashes = a direction the machine does not resist (singular posture)" if any(
                               f.shape[1] for f in free) else ""),
                           width=int(15 * width_in))
    fig.suptitle(legend, fontsize=8)
    lines = legend.count("\n") + 1
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.02, top=0.9 - 0.03 * lines, wspace=0.02)
    _save(fig, path)
    return MachineDrawing(Path(path), names, pts, tuple(per), np.array(drawn), float(scale), tuple(free))


def _extent(machine, points) -> float:
    """Largest extent (mm) of a machine's drawing at ``points``."""
    chains = machine.chains(points)
    P = np.array([q for ch in chains for j in range(len(points)) for _, q in chain_drawing(ch, j).joints])
    return float(np.max(P.max(0) - P.min(0)))


def ellipsoid_scale(lmax: float, size: float, fraction: float = 0.15) -> float:
    """A rounded magnification drawing the largest principal translational compliance ``lmax`` (mm/N)
    under 1 N as about ``fraction`` of ``size`` (mm)."""
    return _nice(fraction * size / lmax) if lmax > 0 and size > 0 else 1.0


def picture_jobs(result) -> list[Plot]:
    """The link and machine pictures of a study as :class:`~.canvas.Plot` jobs (nothing drawn yet)."""
    jobs: list[Plot] = []
    for ln, per in result.links.items():
        fea = per.get("fea")
        if fea is None or getattr(fea, "surface", None) is None:
            continue
        s = fea.surface
        fig = Figure(f"link_{ln}_picture.png", f"Link {ln}: FEA mesh and deformed shapes",
                     "Top: the link's meshed surface (grey), clamp (blue), reference body (orange), link frame "
                     "axes x (red), y (green), z (blue) at the reference point. Below: the deformed shape under "
                     "each unit load (1 N or 1 N·mm), displacements magnified by the factor in each panel"
                     + (" (surface decimated for drawing)." if s.decimated else "."), "pictures-links")
        jobs.append(Plot(fig, link_picture, (ln, s), {"compliance": fea.compliance}))
    st = result.study
    for mn, per in result.assembly.items():
        if not per:
            continue
        lm = representative_model(per)
        machine = build_machine(st, st.manipulators[mn], result.links, lm)
        pp = {pn: pr.point for pn, pr in per[lm].items()}
        comp = {pn: pr.C for pn, pr in per[lm].items()}
        princ = {pn: pr.principal for pn, pr in per[lm].items()}
        # one magnification per machine (its postures compare; stated in the figure), from the finite values
        finite = [v for pc in princ.values() for v in np.asarray(pc.translational, float) if np.isfinite(v)]
        lmax = max(finite, default=0.0)
        scale = ellipsoid_scale(lmax, _extent(machine, np.array(list(pp.values()))))
        fig = Figure(f"{mn}_machine.png", f"{mn}: the machine at the study's postures",
                     f"Drawn from the chains the stiffness model uses ({lm} links for the ellipsoid): "
                     f"actuator axes, actuated joints, legs, platform; the ellipsoid is the platform point's "
                     f"deflection under a 1 N force in every direction (translational block of C_m), "
                     f"magnified ×{scale:.0e} (one factor for the machine's postures).", "pictures-machines")
        jobs.append(Plot(fig, machine_picture, (mn, machine, pp, comp),
                         {"scale": scale, "title": f"{mn} ({st.manipulators[mn].type})", "principal": princ}))
    return jobs
