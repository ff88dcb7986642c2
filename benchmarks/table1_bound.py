"""Can ANY positive-definite set of link and joint compliances in linkfea's VJM reproduce Table I?

1. The geometry check: at the study's leg length L = 310.25 mm the velocity amplification of the
   Orthoglide layout (prismatic actuators, rigid legs; J = rows u_i / (u_i . e_i)) has its largest
   singular value 2.0 at Q1 and its smallest 0.5 at Q2 — the Orthoglide's design limits [1/2, 2]: Q1
   and Q2 of Table I are the critical points of THIS leg length (a posture or sign convention other
   than linkfea's would not give that).
2. The most general compliances the VJM structure admits: a full 6x6 SPD foot (shared by both
   machines, Cholesky-parametrised), a full 6x6 SPD 3-PUU limb and a full 6x6 SPD parallelogram bar
   (any joint mounting spring at the joints or the foot, in series, is contained in these: a spring
   in series at another point adds Ad C Ad^T, still SPD), K_act, the tool offset VECTOR, the
   parallelogram width 20-300 mm, the leg length fixed at 310.25 (argument "fix") or free 240-450
   ("free"); weighted least squares on the logs of the twelve numbers under one reading (argument
   "diagonal" or "max"), seeded random starts.  A multi-start LOCAL optimisation: the worst error it
   finds is an upper bound of the best achievable, not a certificate that nothing better exists.

Run: python benchmarks/table1_bound.py diagonal fix [starts] [seed]   (minutes per start)
"""
import sys
import time
import warnings

import numpy as np
from scipy.optimize import least_squares

from linkfea.assemble.manipulators import build
from linkfea.assemble.workspace import evaluate_fast
from linkfea.errors import InputError, KinematicsError

warnings.simplefilter("ignore")
P = np.array([[0, 0, 0], [-73.65] * 3, [126.35] * 3], float)
Y = np.array([2.78e-4, 20.9e-7, 10.9e-4, 24.1e-7, 71.3e-4, 25.8e-7,      # 3-PUU Q0, Q1, Q2 (tran, rot)
              2.78e-4, 1.94e-7, 9.86e-4, 2.06e-7, 21.2e-4, 2.65e-7])     # 3-PRPaR
IU = np.tril_indices(6)
S = np.diag([1e-2, 1e-2, 1e-2, 1e-3, 1e-3, 1e-3])


def amplification(L, s):
    """Largest and smallest singular value of the Orthoglide layout's velocity amplification at s(1,1,1)."""
    p = np.array([s, s, s])
    A = []
    for i in range(3):
        R = np.eye(3)[:, [i % 3, (i + 1) % 3, (i + 2) % 3]]
        d = R.T @ p
        u = R @ np.array([np.sqrt(L * L - d[1] ** 2 - d[2] ** 2), d[1], d[2]]) / L
        A.append(u / u[i])
    sv = np.linalg.svd(np.linalg.inv(np.array(A)), compute_uv=False)
    return sv.max(), sv.min()


def chol(v):
    Lm = np.zeros((6, 6))
    Lm[IU] = v
    d = np.diag_indices(6)
    Lm[d] = np.exp(np.clip(Lm[d], -12, 6))
    return S @ (Lm @ Lm.T) @ S


def stats(C, stat):
    out = []
    for c in C:
        for b in (slice(0, 3), slice(3, 6)):
            B = c[b, b]
            out.append(np.trace(B) / 3 if stat == "diagonal" else np.linalg.eigvalsh(B)[-1])
    return out


def predict(p, stat, free_leg):
    K, f, limb, bar = np.exp(p[0]), chol(p[1:22]), chol(p[22:43]), chol(p[43:64])
    g = {"tool_offset": list(p[64:67]), "leg_length": p[68] if free_leg else 310.25}
    a = build("puu", foot_compliance=f, leg_compliance=limb, actuator_stiffness=K, geometry=g)
    o = build("orthoglide", foot_compliance=f, leg_compliance=bar, actuator_stiffness=K,
              geometry=dict(g, parallelogram_width=np.exp(p[67])))
    return np.array(stats(evaluate_fast(a, P, engine="numpy").C, stat) + stats(evaluate_fast(o, P, engine="numpy").C, stat))


def main(stat="diagonal", leg="fix", starts=3, seed=0):
    for s, name in ((-73.65, "Q1"), (126.35, "Q2")):
        hi, lo = amplification(310.25, s)
        print(f"L = 310.25 mm, {name}: velocity amplification singular values {hi:.3f} (largest), {lo:.3f} (smallest)")
    free_leg = leg == "free"

    def res(p):
        try:
            return np.log(predict(p, stat, free_leg) / Y)
        except (KinematicsError, InputError, np.linalg.LinAlgError):
            return np.full(12, 10.0)

    lo = np.r_[np.log(1e2), [-50] * 63, -150, -150, -150, np.log(20)] + ([240] if free_leg else [])
    hi = np.r_[np.log(1e7), [50] * 63, 150, 150, 150, np.log(300)] + ([450] if free_leg else [])
    lo, hi = np.asarray(np.r_[lo], float), np.asarray(np.r_[hi], float)
    rng = np.random.default_rng(seed)
    best = None
    for k in range(starts):
        p0 = np.r_[np.log(4e3), rng.normal(0, 1, 63), rng.uniform(-60, 60, 3), np.log(80)]
        if free_leg:
            p0 = np.r_[p0, rng.uniform(260, 440)]
        t, c = time.time(), time.process_time()
        r = least_squares(res, np.clip(p0, lo + 1e-6, hi - 1e-6), bounds=(lo, hi), diff_step=1e-6, max_nfev=250)
        e = np.exp(r.fun) - 1
        print(f"{stat}, leg {leg}, start {k}: worst {np.max(np.abs(e)) * 100:.2f} %, errors % {np.round(e * 100, 1)}, "
              f"tool {np.round(r.x[64:67], 1)} mm, d {np.exp(r.x[67]):.1f} mm, {time.time() - t:.0f} s wall "
              f"{time.process_time() - c:.0f} s CPU", flush=True)
        best = r if best is None or r.cost < best.cost else best
    return best


if __name__ == "__main__":
    a = sys.argv[1:]
    main(a[0] if a else "diagonal", a[1] if len(a) > 1 else "fix", int(a[2]) if len(a) > 2 else 3,
         int(a[3]) if len(a) > 3 else 0)
