"""Readable summary (rich) of a :class:`linkfea.convergence.Convergence`: the ladder's levels, the
estimated relative error and observed order of every term beside C, the headline figure, and
whether the tolerance was reached."""

from __future__ import annotations

import math

import numpy as np
from rich import box
from rich.table import Table
from rich.text import Text

from .conventions import TWIST, WRENCH

_SHORT = {"asymptotic": "", "oscillating": " osc", "order low": " p-low", "order high": " p-high",
          "structural zero": ""}


def _cell(err: float, flag: str) -> str:
    if flag == "structural zero":
        return "zero"
    return f"{100 * err:.2g}{_SHORT.get(flag, '')}"


def print_convergence(console, conv) -> None:
    """Print ``conv`` on a rich ``console``."""

    est = conv.estimate
    lv = Table(title=f"nested mesh ladder (base mesh {conv.base_size:g} mm refined k times, size ratio "
                     f"{conv.ratio:g})", box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False, padding=(0, 1))
    for col in ("k", "size, mm", "DOFs", "seconds", "CPU s", ""):
        lv.add_column(col, justify="right")
    for level in conv.levels:
        lv.add_row(f"{level.k:d}", f"{level.size:g}", f"{level.dofs:,}", f"{level.seconds:.2f}",
                   f"{level.cpu_seconds:.2f}", "cached" if level.cached else "computed")
    console.print(lv)
    finest = conv.levels[-1].seconds
    if finest > 0 and not any(level.cached for level in conv.levels):
        console.print(f"ladder {conv.seconds:.1f} s = {conv.seconds / finest:.2f} x the finest level")

    which = "extrapolated" if conv.extrapolate else "finest level"
    err = est.error_extrapolated if conv.extrapolate else est.error
    if conv.extrapolate:
        console.print("returned: the Richardson-extrapolated C (the table above is the finest level's)")
        C = conv.compliance
        ct = Table(title="C extrapolated", box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False, padding=(0, 1))
        ct.add_column("")
        for w in WRENCH:
            ct.add_column(w, justify="right")
        for i, name in enumerate(TWIST):
            ct.add_row(name, *(f"{C[i, j]: .3e}" for j in range(6)))
        console.print(ct)
    t = Table(title=f"estimated relative FEA error of C ({which}), %", box=box.SIMPLE_HEAD, show_edge=False,
              pad_edge=False, padding=(0, 1),
              caption=Text("osc: levels oscillate; p-low/p-high: order outside the asymptotic range "
                           "(conservative estimate: 3 x the largest last difference); zero: zero by symmetry"))
    t.add_column("")
    for w in WRENCH:
        t.add_column(w, justify="right")
    for i, name in enumerate(TWIST):
        t.add_row(name, *(_cell(err[i, j], est.terms[i][j].flag) for j in range(6)))
    console.print(t)
    orders = [est.terms[i][i].order for i in range(6)]
    console.print("observed order (diagonal): " + ", ".join(
        f"{TWIST[i]}/{WRENCH[i]} {o:.2f}" if math.isfinite(o) else f"{TWIST[i]}/{WRENCH[i]} -"
        for i, o in enumerate(orders)) + f"  (theory {est.p_theory:g} for smooth solutions)")
    for name, terms in est.principal.items():
        console.print(f"principal {name}: " + ", ".join(
            f"{t_.value:.4e} ±{100 * (t_.error_extrapolated if conv.extrapolate else t_.error):.2g}%"
            for t_ in terms))
    head = est.headline_extrapolated if conv.extrapolate else est.headline
    console.print(f"estimated FEA error over all load directions (headline): {100 * head:.3g} %; "
                  f"worst diagonal {100 * float(np.max(np.diag(err))):.3g} %")
    if conv.tolerance is not None:
        state = "reached" if conv.reached else "NOT reached (DOF limit): result not converged"
        console.print(f"tolerance {100 * conv.tolerance:.3g} %: {state}; {conv.computed} levels computed, "
                      f"{conv.cache_hits} from the cache")
