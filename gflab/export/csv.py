"""CSV export: one row per sample of the plan after the speed scale.

Columns: ``time_s`` (seconds from the start), ``joint1`` .. ``joint6`` (rad, the URDF's joint names) and
``opening_m`` (the jaw opening between the finger pads, metres; the URDF's finger joint is half of it). Lines
starting with ``#`` before the header say what the file is (schema version, run, speed scale, mounting, the tcp
offset every export assumes) and, for a run with a virtual base, that it is for inspection only; read it with
``numpy.loadtxt(path, delimiter=",", skiprows=...)``, ``pandas.read_csv(path, comment="#")`` or any reader that
skips ``#`` lines.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from gflab.export.trajectory import EXPORT_SCHEMA_VERSION, INSPECTION_ONLY, ExportPlan

__all__ = ["csv_text", "write_csv", "CSV_COLUMNS_AFTER_JOINTS"]

CSV_COLUMNS_AFTER_JOINTS = ("opening_m",)


def csv_text(plan: ExportPlan) -> str:
    """The CSV document of an export plan (see the module docstring)."""
    buf = io.StringIO()
    if plan.inspection_only:
        buf.write(f"# {INSPECTION_ONLY}\n")
    buf.write(f"# gflab trajectory export, schema version {EXPORT_SCHEMA_VERSION}; run {plan.run_dir}; robot "
              f"{plan.robot}; speed scale {plan.speed_scale:g}; mounting {plan.mounting}\n")
    buf.write(f"# time in s, joints in rad, opening in m; tcp {plan.tcp_offset_m:.3f} m from the flange\n")
    buf.write(",".join(("time_s", *plan.joint_names, *CSV_COLUMNS_AFTER_JOINTS)) + "\n")
    rows = np.column_stack([plan.t, plan.q, plan.gripper])
    np.savetxt(buf, rows, delimiter=",", fmt="%.9g")
    return buf.getvalue()


def write_csv(plan: ExportPlan, path: str | os.PathLike[str], overwrite: bool = False) -> Path:
    """Write the CSV file atomically; an existing file is replaced only with ``overwrite``."""
    from gflab.errors import GflabError
    from gflab.fileio import atomic_write_text

    path = Path(path)
    if path.is_dir():
        raise GflabError(f"{path}: is a folder; the csv export writes one file (e.g. {path / 'trajectory.csv'})")
    if path.exists() and not overwrite:
        raise GflabError(f"{path}: already exists; pass --overwrite to replace it")
    return atomic_write_text(path, csv_text(plan))
