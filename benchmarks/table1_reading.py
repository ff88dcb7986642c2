"""Which number of each 3x3 block does Table I list?  Posture ratios under both readings.

Draws 300 random parameter sets (seeded): actuator stiffness 1e3-1e5 N/mm, the foot's web (closed form,
linkfea.calibrate.closedform), the bar/limb section and the limb's area factor, the parallelogram width,
the tool offset, the leg length 270-450 mm and the foot's mounting angle about its x axis (0-pi), and
prints for each machine and block the range of Q1/Q0 and Q2/Q0 of the DIAGONAL ENTRY and of the LARGEST
EIGENVALUE beside the paper's ratio.  Run: python benchmarks/table1_reading.py  (a few minutes).
"""
import numpy as np, warnings
from linkfea.assemble.manipulators import build
from linkfea.calibrate.closedform import link_compliance
from linkfea.assemble.workspace import evaluate_fast
from linkfea.conventions import rotation_matrix
warnings.simplefilter("ignore")
FF = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
P = np.array([[0,0,0],[-73.65]*3,[126.35]*3])
rng = np.random.default_rng(1)
#            K     ft  fr  ftip bb  bh   d   tool a   L    
lo = np.log([1e3, 5, 10, 10, 3, 3, 20, 5, 1.0, 270]); hi = np.log([1e5, 60, 100, 60, 40, 40, 200, 120, 3.0, 450])
rows = []
for s in range(300):
    K, ft, fr, ftip, bb, bh, d, tool, a, L = np.exp(rng.uniform(lo, hi)); phi = rng.uniform(0, np.pi)
    foot = link_compliance("orthoglide_foot", dict(length=110., base_thickness=10., web_thickness=ft, web_root_height=fr, web_tip_height=ftip), 7e4, .33)
    bar = link_compliance("parallelogram_bar", dict(length=L, bar_width=bb, bar_height=bh), 7e4, .33)
    limb = link_compliance("puu_limb", dict(length=L, bar_width=bb, bar_height=bh, area_factor=a), 7e4, .33)
    row = []
    for kind, leg, ex in (("puu", limb, {}), ("orthoglide", bar, {"parallelogram_width": d})):
        m = build(kind, foot_compliance=foot, leg_compliance=leg, actuator_stiffness=K, geometry=dict(foot_frame=FF @ rotation_matrix([1.0, 0.0, 0.0], phi), tool_offset=[tool,0,0], leg_length=L, **ex))
        C = evaluate_fast(m, P, engine="numpy").C
        for blk in (slice(0,3), slice(3,6)):
            B = C[:, blk, blk]
            dg = np.trace(B, axis1=1, axis2=2)/3; mx = np.linalg.eigvalsh(B)[:, -1]
            row += [dg[1]/dg[0], dg[2]/dg[0], mx[1]/mx[0], mx[2]/mx[0]]
    rows.append(row)
R = np.array(rows); np.save("/tmp/calib_sample2.npy", R)
lab = []
for kind in ("puu","orth"):
    for blk in ("tran","rot"):
        lab += [f"{kind} {blk} diag Q1/Q0", f"{kind} {blk} diag Q2/Q0", f"{kind} {blk} max Q1/Q0", f"{kind} {blk} max Q2/Q0"]
paper = {"puu tran":(10.9/2.78, 71.3/2.78), "puu rot":(24.1/20.9,25.8/20.9), "orth tran":(9.86/2.78,21.2/2.78), "orth rot":(2.06/1.94,2.65/1.94)}
for i,l in enumerate(lab):
    k = " ".join(l.split()[:2]); pv = paper[k][0 if "Q1" in l else 1]
    print(f"{l:28s} range [{R[:,i].min():.3f}, {R[:,i].max():.3f}]  median {np.median(R[:,i]):.3f}  paper {pv:.3f}  within5% {np.mean(np.abs(R[:,i]/pv-1)<0.05):.3f}")
