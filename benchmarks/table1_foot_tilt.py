"""The bundled Table I calibration with and without the foot's axis inclination, and its
sensitivity to the parallelogram width's bound (closed forms, no FEA correction: minutes, no mesh).

Variants of ``pipelines/table1_calibration.toml`` (the file's targets, starts and seed):

* ``bundled``: as shipped (the foot's roll and both tilts free);
* ``no tilt``: ``foot_tilt_z`` and ``foot_tilt_y`` removed from the free parameters (held at 0: the
  foot's beam along its actuator), the roll kept;
* ``d <= 600`` / ``d <= 120``: the parallelogram width's upper bound moved.

Prints, per variant, the worst |fitted / target - 1| under the adopted (diagonal) reading, the
per-target errors, chi2, and the fitted parallelogram width and tilts.  Measured in session 6
(the file's 4 starts, load 1.4-2.4, 30-41 s CPU per variant): bundled 1.85 % (d at its 200 mm bound),
no tilt 71.2 %, d <= 600: 1.03 % at d = 280 mm, d <= 120: 3.68 %.

Run: python benchmarks/table1_foot_tilt.py [starts]
"""
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from linkfea.calibrate import Model, load_calibration
from linkfea.calibrate.fit import fit

CAL = Path(__file__).resolve().parents[1] / "pipelines" / "table1_calibration.toml"


def variant(cal, name):
    free = list(cal.free)
    if name == "no tilt":
        free = [f for f in free if not f.name.startswith("foot_tilt")]
    elif name.startswith("d <="):
        hi = float(name.split("<=")[1])
        free = [dataclasses.replace(f, high=hi, start=min(f.start, 0.9 * hi)) if f.name == "parallelogram_width"
                else f for f in free]
    return dataclasses.replace(cal, free=tuple(free))


def main(starts=None):
    base = load_calibration(CAL)
    y = np.array([t.value for t in base.targets])
    for name in ("bundled", "no tilt", "d <= 600", "d <= 120"):
        cal = variant(base, name)
        t, c = time.time(), time.process_time()
        r = fit(Model(cal), starts=starts)
        e = r.predicted / y - 1
        x = dict(zip(r.names, r.x))
        print(f"{name:9s}: worst {np.max(np.abs(e)) * 100:5.2f} %, chi2 {r.chi2:9.4g}, d {x['parallelogram_width']:6.1f} mm, "
              f"tilt z {x.get('foot_tilt_z', 0.0):+.3f} y {x.get('foot_tilt_y', 0.0):+.3f} rad, "
              f"{time.time() - t:.0f} s wall {time.process_time() - c:.0f} s CPU", flush=True)
        print("           errors %:", np.round(e * 100, 2))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else None)
