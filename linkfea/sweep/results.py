"""A sweep's outputs: ``results.parquet``, ``results.csv``, ``sweep.json``, ``report.html`` / ``report.md``.

Columns (one row per design point, design order): ``design``; one column per parameter (its
dotted path); ``status`` (``ok`` / ``failed``), ``error`` (the failure's one line), ``seconds``
(FEA first run for this design + assembly, s), ``fea_computed`` (FEA runs first needed by this
design); then the metrics (``docs/sweep-files.md``): link sweeps ``volume_mm3``, ``mass_kg``,
``fea.t1..t3`` / ``fea.r1..r3`` (ascending principal translational mm/N and rotational
rad/(N·mm) compliances), ``fea.C_dx_Fx`` ... (the diagonal of C), ``dofs``, ``cache_key``; study
sweeps ``<link>.volume_mm3``, ``<link>.mass_kg``, ``<link>.<model>.t1..r3``, ``<link>.cache_key``,
``<machine>.link_mass_kg``, ``<machine>.<links>.<posture>.trans|rot|deflection_mm|deflection_rad``,
``<machine>.<links>.<map>.worst_trans|worst_rot``, ``<machine>.<links>.trans_max|rot_max``.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..jsonio import jsonable
from ..outputs import MARKER, OutputFolder, check_output

#: Leading columns, in this order.
LEAD = ("design",)
TAIL_LEAD = ("status", "error", "seconds", "fea_computed")


def columns(rows: Sequence[Mapping[str, Any]], parameters: Sequence[str]) -> list[str]:
    """Column order: design, parameters, status/error/seconds/fea_computed, then metrics as first seen."""
    cols = list(LEAD) + list(parameters) + list(TAIL_LEAD)
    seen = set(cols)
    for r in rows:
        for k in r:
            if k not in seen:
                seen.add(k)
                cols.append(k)
    return cols


def table(rows: Sequence[Mapping[str, Any]], parameters: Sequence[str]):
    """The rows as a :class:`pyarrow.Table` (missing values null)."""
    import pyarrow as pa  # lazy: pyarrow is heavy (~0.3 s); only writing the tables needs it

    cols = columns(rows, parameters)
    # a list or table value (e.g. a swept list of link models) as its JSON text: CSV has no lists
    data = {c: [json.dumps(v) if isinstance(v, (list, dict)) else v for v in (r.get(c) for r in rows)]
            for c in cols}
    arrays = {}
    for c, vals in data.items():
        nums = [v for v in vals if v is not None]
        if nums and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in nums) \
                and any(isinstance(v, float) for v in nums):
            arrays[c] = pa.array([None if v is None else float(v) for v in vals], type=pa.float64())
        else:
            try:
                arrays[c] = pa.array(vals)
            except (pa.ArrowInvalid, pa.ArrowTypeError):
                arrays[c] = pa.array([None if v is None else str(v) for v in vals], type=pa.string())
    return pa.table(arrays)


def write_outputs(out_dir, files: Mapping[str, Any]) -> list[Path]:
    """Write ``files`` (name → str/bytes, or a callable ``fn(path)``) as the sweep's output folder.

    The rule of every linkfea output (:mod:`linkfea.outputs`): everything is written into a
    temporary folder beside ``out_dir``, marked as a sweep output, and then swapped into place as a
    whole (the previous sweep output is replaced in one atomic step, and removed only then); a file
    or a non-empty folder that is not a linkfea sweep output is refused.  ``out_dir`` may be an
    :class:`~linkfea.outputs.OutputFolder` already entered (checked and locked before the sweep ran).
    """

    def build(tmp: Path) -> None:
        for name, content in files.items():
            p = tmp / name
            p.parent.mkdir(parents=True, exist_ok=True)
            if callable(content):
                content(p)
            elif isinstance(content, bytes):
                p.write_bytes(content)
            else:
                p.write_text(content, encoding="utf-8")

    if isinstance(out_dir, OutputFolder):
        out = out_dir.publish(build)
    else:
        with OutputFolder(out_dir, "sweep") as folder:
            out = folder.publish(build)
    return sorted(p for p in out.rglob("*") if p.name != MARKER)


def check_out_dir(out_dir: str | os.PathLike) -> Path:
    """Refuse (before anything runs) a file or a non-empty ``--out`` folder that is not a linkfea sweep
    output (:func:`linkfea.outputs.check_output`); return the absolute folder."""

    return check_output(out_dir, "sweep")


def sweep_document(sweep, run, *, versions: Mapping[str, Any]) -> dict[str, Any]:
    """``sweep.json``: the sweep, the parameter samples, the summary and provenance."""


    return jsonable({
        "schema": 1,
        "name": sweep.name,
        "sweep_file": str(Path(sweep.source).resolve()),
        "sweep_sha256": hashlib.sha256(Path(sweep.source).read_bytes()).hexdigest(),
        "sweep": sweep.raw,
        "base": {"kind": sweep.kind, "file": str(sweep.base),
                 "sha256": hashlib.sha256(Path(sweep.base).read_bytes()).hexdigest()},
        "method": sweep.method, "samples": sweep.samples, "seed": sweep.seed, "objective": sweep.objective,
        "parameters": [p.__dict__ for p in sweep.parameters],
        "points": list(sweep.points),
        "summary": dict(run.summary),
        "executor": dict(run.executor),
        "provenance": {"date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "host": platform.node(),
                       "python": platform.python_version(), "versions": dict(versions)},
    })


def to_json(doc) -> str:
    return json.dumps(doc, indent=1, allow_nan=False) + "\n"
