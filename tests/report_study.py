"""A small study for the report tests: one FEA link (the 300x20x10 steel bar at coarse 10 mm P2 elements,
a few seconds) used as foot and leg of an Orthoglide and a Delta, two postures, a small map, a load."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def write_study(folder: Path, *, notes: str = "") -> Path:
    f = Path(folder) / "small.toml"
    f.write_text(f"""
[study]
name = "small"
title = "Small study for the report tests"
notes = [{notes!r}]

[fea]
size = 10.0
order = 2
reference = "block"

[links.bar]
geometry = "{(ROOT / 'geometry/box_300x20x10.toml').as_posix()}"
models = ["fea", "beam"]

[manipulators.ortho]
type = "orthoglide"
foot = "bar"
leg = "bar"
actuator_stiffness = 4.0e3

[manipulators.delta]
type = "delta"
foot = "bar"
leg = "bar"
[manipulators.delta.geometry]
arm_length = 250.0
forearm_length = 500.0

[postures]
Q0 = [0.0, 0.0, 0.0]
Q1 = [-50.0, -50.0, -50.0]

[load]
wrench = [100.0, 100.0, 100.0, 0.0, 0.0, 0.0]

[workspace]
diagonal = {{ start = -50.0, stop = 50.0, points = 5 }}
""")
    return f


def run_small(folder: Path, *, notes: str = "", cache=None):
    """``pipeline.run`` of the small study into ``folder/out``."""
    from linkfea import pipeline

    folder = Path(folder)
    return pipeline.run(write_study(folder, notes=notes), folder / "out", cache=cache)
