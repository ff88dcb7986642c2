"""Benchmark of the link stage: the 300×20×10 mm steel box bar over a ladder of mesh sizes.

Each ladder point runs in its own subprocess (so its peak resident memory, ``ru_maxrss``, is its
own) and prints DOFs, seconds per stage (mesh, assemble, constrain, factorise, solve, fit), the
end-to-end time and the peak memory.  Where CalculiX (``ccx``) is on PATH, the same bare mesh with
an exact rigid tie (*RIGID BODY) and six *STEPs is solved by ccx too, printing the time ratio and
the compliance difference to linkfea's ``rigid`` model on that mesh, and linkfea as a user runs it
(the link's reference body, ``solver="auto"``) at the same mesh size: its time per DOF against
CalculiX's (meshing excluded from both).

Usage::

    python benchmarks/bench_link.py                      # ladder up to 1.1 M DOF
    python benchmarks/bench_link.py --max-dofs 200000    # quick run
    python benchmarks/bench_link.py --ccx-max-dofs 0     # no CalculiX
    python benchmarks/bench_link.py --solver pardiso     # the direct solver all the way

Per bundled link (``--links geometry/tube_300x20x16.toml ... --dofs 190000 1000000 --solvers pardiso
pmg amg``): each link at the mesh size whose estimated DOF count is each target, solved by each solver in
its own subprocess: seconds per stage, CG iterations, peak memory, the solver ``auto`` would take and
why, and the compliance difference to the direct solve (max over terms of |dC| / sqrt(C_ii C_jj)).

Where ``solver="auto"`` runs the multigrid CG (``pmg``, from ``linkfea.solve.PMG_AUTO_DOFS`` free
DOFs), the same mesh is also solved by PARDISO (up to ``--direct-max-dofs``): time and memory
ratios, and the compliance difference.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

BAR = {"length": 300.0, "width": 20.0, "height": 10.0}
E, NU = 210000.0, 0.3
TARGETS = (10_000, 30_000, 100_000, 180_000, 350_000, 600_000, 1_000_000)


def size_for(dofs: int, block: bool) -> float:
    """Mesh size (mm) whose estimated P2 DOF count is ``dofs`` (bisection on the estimate)."""
    from linkfea.mesh import estimate_dofs

    L, b, h = BAR["length"], BAR["width"], BAR["height"]
    t = 5.0 if block else 0.0
    V, S = (L + t) * b * h, 2 * ((L + t) * (b + h) + b * h)
    lo, hi = 0.05, 50.0
    for _ in range(60):
        mid = (lo * hi) ** 0.5
        if estimate_dofs(V, S, mid, 2) > dofs:
            lo = mid
        else:
            hi = mid
    return hi


def run_point(size: float, reference: str, solver: str = "auto") -> dict:
    """One ladder point, in this process."""
    from linkfea import shapes
    from linkfea.fit import compliance_from_cases
    from linkfea.mesh import MeshOptions, generate
    from linkfea.reference import block_options
    from linkfea.solve import SolveOptions, solve_unit_loads

    fam = shapes.family("box")
    t0, c0 = time.perf_counter(), time.process_time()
    mesh = generate(fam, BAR, MeshOptions(size, max_dofs=10**8), block=block_options(fam, BAR, reference))
    t_mesh = time.perf_counter() - t0
    cases = solve_unit_loads(mesh, E, NU, SolveOptions(reference=reference, solver=solver))
    t = time.perf_counter()
    comp = compliance_from_cases(mesh, cases)
    t_fit = time.perf_counter() - t
    total = time.perf_counter() - t0
    return {"size": size, "dofs": mesh.dofs, "free": cases.dofs, "solver": cases.solver,
            "mesh": t_mesh, **cases.timings, "fit": t_fit, "total": total, "cpu": _cpu(c0),
            "load": os.getloadavg()[0], "rss_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
            "iterations": cases.iterations, "C": comp.matrix.tolist()}


def _cpu(c0: float) -> float:
    """CPU seconds of this process (all its threads) and of its finished children (gmsh runs in
    process) since ``c0`` (a ``time.process_time()``)."""
    return time.process_time() - c0


# --- CalculiX ---------------------------------------------------------------------------------

def _ccx_input(mesh, path: str, e_mod: float = E, nu: float = NU) -> tuple[int, int]:
    """Write a ccx deck: C3D10, clamp, *RIGID BODY on the reference face, six unit-load steps."""
    X, el = mesh.nodes, mesh.elements
    v = X[el[:, 1]] - X[el[:, 0]], X[el[:, 2]] - X[el[:, 0]], X[el[:, 3]] - X[el[:, 0]]
    det = np.einsum("ij,ij->i", np.cross(v[0], v[1]), v[2])
    el = el.copy()
    neg = det < 0  # ccx wants det(x1-x0, x2-x0, x3-x0) > 0: swap vertices 1, 2 (and their edges)
    el[neg] = el[neg][:, [0, 2, 1, 3, 6, 5, 4, 7, 9, 8]]
    ccx = el[:, [0, 1, 2, 3, 4, 5, 6, 7, 9, 8]] + 1  # gmsh → Abaqus/ccx C3D10 order, 1-based
    n = len(X)
    ref, rot = n + 1, n + 2
    with open(path, "w") as f:
        f.write("*NODE, NSET=NALL\n")
        np.savetxt(f, np.column_stack([np.arange(1, n + 1), X]), fmt="%d, %.12g, %.12g, %.12g")
        f.write(f"{ref}, 0, 0, 0\n{rot}, 0, 0, 0\n")
        f.write("*ELEMENT, TYPE=C3D10, ELSET=EALL\n")
        np.savetxt(f, np.column_stack([np.arange(1, len(ccx) + 1), ccx]), fmt="%d", delimiter=", ")
        for name, ids in (("NCLAMP", mesh.clamp_nodes), ("NTIE", mesh.reference_nodes)):
            f.write(f"*NSET, NSET={name}\n")
            ids = np.asarray(ids) + 1
            for k in range(0, len(ids), 12):
                f.write(", ".join(map(str, ids[k:k + 12])) + "\n")
        f.write(f"*NSET, NSET=NRP\n{ref}, {rot}\n")
        f.write("*MATERIAL, NAME=STEEL\n*ELASTIC\n%.12g, %.12g\n" % (e_mod, nu))
        f.write("*SOLID SECTION, ELSET=EALL, MATERIAL=STEEL\n")
        f.write(f"*RIGID BODY, NSET=NTIE, REF NODE={ref}, ROT NODE={rot}\n")
        f.write("*BOUNDARY\nNCLAMP, 1, 3, 0.\n")
        for k in range(6):
            node, dof = (ref, k + 1) if k < 3 else (rot, k - 2)
            f.write("*STEP\n*STATIC, SOLVER=SPOOLES\n*CLOAD, OP=NEW\n")
            f.write(f"{node}, {dof}, 1.0\n*NODE PRINT, NSET=NRP\nU\n*END STEP\n")
    return ref, rot


def _ccx_read(dat: str, ref: int, rot: int) -> np.ndarray:
    C = np.zeros((6, 6))
    blocks = re.split(r"displacements \(vx,vy,vz\) for set NRP and time", open(dat).read())[1:]
    for k, blk in enumerate(blocks[:6]):
        vals = {}
        for line in blk.strip().splitlines():
            parts = line.split()
            if len(parts) == 4 and parts[0].isdigit():
                vals[int(parts[0])] = [float(p) for p in parts[1:]]
        C[:3, k], C[3:, k] = vals[ref], vals[rot]
    return C


def run_ccx(size: float, path: str = "bar") -> dict:
    """CalculiX against linkfea's ``rigid`` model on the same bare mesh: the bar (``path="bar"``) or a
    bundled link's geometry TOML, at mesh ``size`` (mm)."""
    from linkfea import shapes
    from linkfea.fit import compliance_from_cases
    from linkfea.mesh import MeshOptions, generate
    from linkfea.solve import SolveOptions, solve_unit_loads

    if path == "bar":
        mesh = generate(shapes.family("box"), BAR, MeshOptions(size, max_dofs=10**8))
        e_mod, nu, arm = E, NU, BAR["length"]
    else:
        from linkfea.spec import load_link, with_overrides

        spec = with_overrides(load_link(path), size=size, max_dofs=10**8)
        mesh = generate(shapes.family(spec.family), dict(spec.params), dataclasses.replace(spec.mesh, force=True),
                        source=spec.source)
        e_mod, nu = spec.material.E, spec.material.nu
        arm = float(np.ptp(mesh.nodes, axis=0).max())
    t, c = time.perf_counter(), time.process_time()
    comp = compliance_from_cases(mesh, solve_unit_loads(mesh, e_mod, nu, SolveOptions(reference="rigid")))
    t_lf, c_lf = time.perf_counter() - t, time.process_time() - c
    default = _default_solve(size, path)
    with tempfile.TemporaryDirectory() as d:
        deck = os.path.join(d, "bar")
        ref, rot = _ccx_input(mesh, deck + ".inp", e_mod, nu)
        env = dict(os.environ, OMP_NUM_THREADS="2", CCX_NPROC_STIFFNESS="2", CCX_NPROC_EQUATION_SOLVER="2")
        t = time.perf_counter()
        proc = subprocess.run(["ccx", "-i", "bar"], cwd=d, env=env, capture_output=True, text=True)
        t_ccx = time.perf_counter() - t
        if proc.returncode != 0 or not os.path.exists(deck + ".dat"):
            return {"error": (proc.stdout + proc.stderr)[-400:]}
        Cc = _ccx_read(deck + ".dat", ref, rot)
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    D = np.diag([1.0, 1, 1, arm, arm, arm])
    diff = np.linalg.norm(D @ (Cc - comp.matrix) @ D) / np.linalg.norm(D @ comp.matrix @ D)
    return {"dofs": mesh.dofs, "linkfea": t_lf, "linkfea_cpu": c_lf, "ccx": t_ccx,
            "ccx_cpu": ru.ru_utime + ru.ru_stime, "ratio": t_ccx / t_lf, "diff": diff,
            "load": os.getloadavg()[0], "ccx_rss_gib": ru.ru_maxrss / 2**20, "default": default,
            "ratio_default_per_dof": (t_ccx / mesh.dofs) / (default["time"] / default["dofs"]),
            "ratio_warm_per_dof": (t_ccx / mesh.dofs) / (default["warm"] / default["dofs"])}


def _default_solve(size: float, path: str) -> dict:
    """linkfea as a user runs it at the same mesh size: the reference body of the link's file (the
    bar: ``block``), ``solver="auto"``; seconds of the solve and fit (meshing excluded, as for ccx)."""
    from linkfea import shapes
    from linkfea.fit import compliance_from_cases
    from linkfea.mesh import MeshOptions, generate
    from linkfea.reference import block_options
    from linkfea.solve import SolveOptions, solve_unit_loads

    if path == "bar":
        fam, opts, laws = shapes.family("box"), SolveOptions(), None
        mesh = generate(fam, BAR, MeshOptions(size, max_dofs=10**8), block=block_options(fam, BAR, opts.reference))
        e_mod, nu = E, NU
    else:
        spec, mesh, opts = _link_problem(path, size)
        e_mod, nu, laws = spec.material.E, spec.material.nu, _laws(spec)
    runs = []
    for _ in range(2):  # the first loads the solver's compiled kernels from numba's cache; then warm
        t, c = time.perf_counter(), time.process_time()
        cases = solve_unit_loads(mesh, e_mod, nu, opts, laws=laws)
        compliance_from_cases(mesh, cases)
        runs.append((time.perf_counter() - t, time.process_time() - c))
    return {"dofs": mesh.dofs, "time": runs[0][0], "cpu": runs[0][1], "warm": runs[1][0], "warm_cpu": runs[1][1],
            "solver": cases.solver, "iterations": cases.iterations, "reference": opts.reference}


def _link_problem(path: str, size: float, solver: str = "auto"):
    """A bundled link's (geometry TOML) ``(spec, mesh, SolveOptions)`` at mesh ``size`` (mm; 0: its own)."""
    from linkfea.mesh import generate
    from linkfea.reference import block_options
    from linkfea.shapes import family
    from linkfea.solve import SolveOptions
    from linkfea.spec import load_link, with_overrides

    spec = load_link(path)
    if size > 0:
        spec = with_overrides(spec, size=size, max_dofs=10**8)
    fam = family(spec.family)
    block = block_options(fam, spec.params, spec.reference.model, spec.reference.block_thickness)
    mesh = generate(fam, dict(spec.params), dataclasses.replace(spec.mesh, force=True), block=block,
                    source=spec.source)
    opts = SolveOptions(reference=spec.reference.model, stiffness_ratio=spec.reference.stiffness_ratio,
                        solver=solver)
    return spec, mesh, opts


def _laws(spec):
    """The region laws of a link of several materials (as ``characterise`` passes them), else None."""
    return spec.region_laws() if spec.regions else None


def run_link(path: str, size: float, solver: str) -> dict:
    """One bundled link (geometry TOML) at mesh ``size`` with ``solver``, in this process."""
    from linkfea.fit import compliance_from_cases
    from linkfea.solve import choose_solver, solve_unit_loads

    t0, c0 = time.perf_counter(), time.process_time()
    spec, mesh, opts = _link_problem(path, size, solver)
    t_mesh = time.perf_counter() - t0
    try:
        auto, why = choose_solver(mesh, dataclasses.replace(opts, solver="auto"))
    except Exception as exc:  # noqa: BLE001 - the memory guard refusing auto: say so, run the named one
        auto, why = "refused", {"rule": str(exc)}
    cases = solve_unit_loads(mesh, spec.material.E, spec.material.nu, opts, laws=_laws(spec))
    t = time.perf_counter()
    comp = compliance_from_cases(mesh, cases)
    t_fit = time.perf_counter() - t
    return {"size": spec.mesh.size, "dofs": mesh.dofs, "solver": cases.solver, "mesh": t_mesh,
            **cases.timings, "fit": t_fit, "total": time.perf_counter() - t0, "cpu": _cpu(c0),
            "load": os.getloadavg()[0], "rss_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
            "iterations": cases.iterations, "auto": auto, "why": why.get("rule", ""),
            "across": why.get("elements_across"), "C": comp.matrix.tolist()}


def link_size_for(path: str, dofs: int) -> float:
    """Mesh size (mm) of a bundled link whose DOF count is about ``dofs``: its default mesh's size
    scaled by DOF ∝ size⁻³, then corrected once by meshing at that size (the exponent is smaller
    where the size approaches the section's dimensions: the first guess gave 0.7 M for 1 M on the bar)."""
    r = _child("link", 0.0, path, "scipy", probe=True)
    size = float(r["size"]) * (r["dofs"] / dofs) ** (1.0 / 3.0)
    r = _child("link", size, path, "scipy", probe=True)
    return size * (r["dofs"] / dofs) ** (1.0 / 3.0)


def links_main(a) -> None:
    head = ("link", "size", "DOF", "solver", "mesh", "assemble", "constrain", "factorise", "solve", "total",
            "cpu s", "GiB", "it", "|dC|", "load", "auto")
    print(f"links at the sizes of ~{a.dofs} DOF; solvers {a.solvers}; load {os.getloadavg()[0]:.1f}")
    print(("{:<22} {:>6} {:>8} {:>8}" + " {:>9}" * 8 + " {:>4} {:>8} {:>5}  {}").format(*head), flush=True)
    for path in a.links:
        targets = a.dofs or [0]
        sizes = [0.0] if not a.dofs else [link_size_for(path, d) for d in a.dofs]
        for tgt, size in zip(targets, sizes):
            ref_C = None
            for solver in a.solvers:
                if tgt > a.direct_max_dofs and solver not in ("pmg", "amg", "auto"):
                    continue
                r = _child("link", size, path, solver)
                if "error" in r:
                    print(f"{os.path.basename(path):<22} {size:6.3f} {solver}: failed: {r['error']}", flush=True)
                    continue
                C = np.array(r["C"])
                if ref_C is None and r["iterations"] == 0:
                    ref_C = C
                dc = "" if ref_C is None else f"{np.abs((C - ref_C) / np.sqrt(np.outer(np.diag(ref_C), np.diag(ref_C)))).max():.1e}"
                print(("{:<22} {:6.3f} {:8d} {:>8}" + " {:9.2f}" * 7 + " {:9.2f} {:4d} {:>8} {:5.1f}  {}").format(
                    os.path.basename(path), r["size"], r["dofs"], r["solver"], r["mesh"], r["assemble"],
                    r["constrain"], r["factorise"], r["solve"], r["total"], r["cpu"], r["rss_gib"],
                    r["iterations"], dc, r["load"], f"{r['auto']} ({r['why']})"), flush=True)
            if a.ccx_max_dofs and tgt and tgt <= a.ccx_max_dofs and shutil.which("ccx"):
                _print_ccx(_child("ccx", size, path), os.path.basename(path))


def _print_ccx(r: dict, name: str) -> None:
    if "error" in r:
        print(f"{name}: ccx failed: {r['error']}", flush=True)
        return
    print(f"{name}: CalculiX (SPOOLES, 2 threads, *RIGID BODY, six *STEPs) on the bare {r['dofs']} DOF mesh: "
          f"{r['ccx']:.1f} s wall ({r['ccx_cpu']:.1f} s CPU), linkfea rigid {r['linkfea']:.2f} s "
          f"({r['linkfea_cpu']:.2f} s CPU): ratio {r['ratio']:.1f}x wall, {r['ccx_cpu'] / r['linkfea_cpu']:.1f}x CPU; "
          f"|dC|/|C| {r['diff']:.1e}; ccx {r['ccx_rss_gib']:.2f} GiB; load {r['load']:.1f}", flush=True)
    d = r["default"]
    its = f" {d['iterations']} it" if d["iterations"] else ""
    print(f"{name}: linkfea as run ({d['reference']}, auto -> {d['solver']}{its}) "
          f"on its {d['dofs']} DOF mesh of the same size: {d['time']:.2f} s wall ({d['cpu']:.2f} s CPU) with the "
          f"kernels' cache load, {d['warm']:.2f} s ({d['warm_cpu']:.2f} s CPU) again in the same process: "
          f"{r['ratio_default_per_dof']:.1f}x and {r['ratio_warm_per_dof']:.1f}x CalculiX's wall per DOF", flush=True)


def _child(kind: str, size: float, reference: str, solver: str = "auto", probe: bool = False) -> dict:
    if probe:  # mesh only: size and DOF count of a link's default mesh
        code = ("import json,sys; from linkfea.spec import load_link; from linkfea.shapes import family; "
                "from linkfea.mesh import generate; from linkfea.reference import block_options; "
                "from linkfea.spec import with_overrides; import dataclasses; "
                f"s=load_link({reference!r}); s=with_overrides(s, size={size!r}, max_dofs=10**8) if {size!r} > 0 else s; "
                "f=family(s.family); "
                "b=block_options(f, s.params, s.reference.model, s.reference.block_thickness); "
                "m=generate(f, dict(s.params), dataclasses.replace(s.mesh, force=True), block=b, source=s.source); "
                "print(json.dumps({'size': s.mesh.size, 'dofs': m.dofs}))")
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        return json.loads(proc.stdout.strip().splitlines()[-1])
    cmd = [sys.executable, __file__, "--one", kind, str(size), reference, solver]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "failed"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-dofs", type=int, default=1_100_000, help="skip ladder points above this")
    ap.add_argument("--targets", nargs="+", type=int, help="the bar ladder's DOF targets (default: "
                    + ", ".join(map(str, TARGETS)) + ")")
    ap.add_argument("--reference", default="block", choices=("block", "rigid", "distributing"))
    ap.add_argument("--ccx-max-dofs", type=int, default=200_000, help="run CalculiX up to this many DOFs "
                    "(with --links: at each target DOF count up to this)")
    ap.add_argument("--solver", default="auto", help="solver of the ladder (default auto: pmg from "
                    "linkfea.solve.PMG_AUTO_DOFS free DOFs on, else the fastest direct backend)")
    ap.add_argument("--direct-max-dofs", type=int, default=1_100_000,
                    help="where the ladder ran pmg, also run PARDISO up to this many DOFs (0: never)")
    ap.add_argument("--links", nargs="+", help="geometry TOMLs: the per-link table instead of the bar ladder")
    ap.add_argument("--dofs", nargs="*", type=int, default=[], help="with --links: target DOF counts "
                    "(none: each link's default mesh)")
    ap.add_argument("--solvers", nargs="+", default=["pardiso", "pmg", "amg"], help="with --links")
    ap.add_argument("--one", nargs=4, metavar=("KIND", "SIZE", "REF", "SOLVER"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        kind, size, ref, solver = a.one
        out = (run_point(float(size), ref, solver) if kind == "point" else
               run_link(ref, float(size), solver) if kind == "link" else run_ccx(float(size), ref))
        print(json.dumps(out))
        return
    if a.links:
        links_main(a)
        return
    targets = [t for t in (a.targets or TARGETS) if t <= a.max_dofs]
    print(f"box 300x20x10 steel, P2, reference={a.reference}; {os.cpu_count()} cores")
    head = ("size", "DOF", "mesh", "assemble", "constrain", "factorise", "solve", "fit", "total", "cpu s", "GiB",
            "load", "solver")
    print(("{:>7} {:>9}" + " {:>9}" * 9 + " {:>5} {:>8}").format(*head))
    rows = []
    for tgt in targets:
        s = size_for(tgt, a.reference == "block")
        r = _child("point", s, a.reference, a.solver)
        if "error" in r:
            print(f"{s:7.3f} failed: {r['error']}")
            continue
        rows.append(r)
        print(("{:7.3f} {:9d}" + " {:9.2f}" * 8 + " {:9.2f} {:5.1f} {:>8}").format(
            s, r["dofs"], r["mesh"], r["assemble"], r["constrain"], r["factorise"], r["solve"], r["fit"],
            r["total"], r["cpu"], r["rss_gib"], r["load"],
            r["solver"] + (f" {r['iterations']} it" if r["iterations"] else "")), flush=True)
    if len(rows) >= 3:
        d = np.log([r["dofs"] for r in rows])
        for k in ("mesh", "assemble", "factorise", "total"):
            p = np.polyfit(d, np.log([max(r[k], 1e-3) for r in rows]), 1)[0]
            print(f"scaling exponent (time ∝ DOF^p) {k}: {p:.2f}")
    multi = [r for r in rows if r["solver"] == "pmg" and r["dofs"] <= a.direct_max_dofs]
    if multi:
        print("\nmultigrid CG (pmg) vs direct PARDISO on the same mesh (|dC|: max over terms of "
              "|C_pmg - C_direct| / sqrt(C_ii C_jj))")
        print("{:>9} {:>9} {:>9} {:>8} {:>9} {:>9} {:>10}".format(
            "DOF", "pmg s", "direct s", "ratio", "pmg GiB", "dir GiB", "|dC|"))
    for r in multi:
        d = _child("point", r["size"], a.reference, "pardiso")
        if "error" in d:
            print(f"direct failed: {d['error']}")
            continue
        Cp, Cd = np.array(r["C"]), np.array(d["C"])
        sc = np.sqrt(np.outer(np.diag(Cd), np.diag(Cd)))
        print(f"{r['dofs']:9d} {r['total']:9.2f} {d['total']:9.2f} {d['total'] / r['total']:8.2f} "
              f"{r['rss_gib']:9.2f} {d['rss_gib']:9.2f} {np.abs((Cp - Cd) / sc).max():10.1e}", flush=True)
    if shutil.which("ccx") is None:
        print("CalculiX not found: install it with `apt-get install calculix-ccx` to compare; skipped")
        return
    print()
    for tgt in [t for t in targets if t <= a.ccx_max_dofs]:
        _print_ccx(_child("ccx", size_for(tgt, False), "bar"), "bar 300x20x10")


if __name__ == "__main__":
    main()
