"""Throughput of the synthetic grasp-data generator (:mod:`gflab.data.synth`): ``gflab bench synth``.

Measures labelled single-object scenes per second (one 224² view each: scene sampling, Open3D ray-cast render with
shadows, antipodal labels, stereo noise, PNG/TIFF/txt writing), then the same for clutter scenes, with label
statistics. Run it on one core (``OMP_NUM_THREADS=1``, the default of the command) to get the per-core rate.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Any

from gflab.report import machine_info, report_console, utc_now, write_report


def run_synth_bench(n: int = 60, json_path: Path | None = None) -> dict[str, Any]:
    """Generate ``n`` scenes of each kind (single, clutter) into a temporary folder and time them.

    Returns the document ``{"single"|"clutter": {"scenes", "seconds", "scenes_per_s", "rows_per_image_mean",
    "images_without_rows", "fraction_objects_with_grasps"}, "machine", "date", "command"}``.
    """
    from gflab.data.synth.generate import generate_dataset
    from gflab.errors import GflabError

    if n < 1:
        raise GflabError(f"--n {n}: need at least one scene")
    con = report_console()
    doc: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as td:
        # warm-up: imports and first-call costs are not part of the steady-state rate
        generate_dataset(Path(td) / "warm", 3, "train", 123, kind="mixed", progress=False)
        for kind in ("single", "clutter"):
            out = Path(td) / kind
            t0 = time.perf_counter()
            generate_dataset(out, n, "train", 7, kind=kind, progress=False)
            dt = time.perf_counter() - t0
            c = json.loads((out / "manifest.json").read_text())["counts"]
            doc[kind] = {"scenes": n, "seconds": round(dt, 3), "scenes_per_s": round(n / dt, 2),
                         "rows_per_image_mean": round(c["rows_per_image_mean"], 1),
                         "images_without_rows": c["images_without_rows"],
                         "fraction_objects_with_grasps": round(c["fraction_objects_with_grasps"], 3)}
            con.print(f"{kind:8s}: {n / dt:6.2f} scenes/s ({dt:.1f} s for {n}); rows/image "
                      f"{c['rows_per_image_mean']:.1f}; images without rows {c['images_without_rows']}; "
                      f"objects with grasps {100 * c['fraction_objects_with_grasps']:.0f} %")
    doc.update(machine=machine_info(), date=utc_now(), command=f"gflab bench synth --n {n}")
    if json_path is not None:
        con.print(f"wrote {write_report(doc, json_path)}")
    return doc
