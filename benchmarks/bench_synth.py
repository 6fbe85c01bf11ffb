"""Throughput of the synthetic grasp-data generator (gflab.data.synth).

Measures labelled single-object scenes per second on one core (one 224² view each: scene sampling,
Open3D ray-cast render with shadows, antipodal labels, stereo noise, PNG/TIFF/txt writing), then the same
for clutter scenes, and prints label statistics.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_synth.py [--n 60] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=60, help="scenes per kind")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()

    from gflab.data.synth.generate import generate_dataset

    results = {}
    with tempfile.TemporaryDirectory() as td:
        # warm-up: imports and first-call costs are not part of the steady-state rate
        generate_dataset(Path(td) / "warm", 3, "train", 123, kind="mixed", progress=False)
        for kind in ("single", "clutter"):
            out = Path(td) / kind
            t0 = time.perf_counter()
            generate_dataset(out, args.n, "train", 7, kind=kind, progress=False)
            dt = time.perf_counter() - t0
            man = json.loads((out / "manifest.json").read_text())
            c = man["counts"]
            results[kind] = {"scenes": args.n, "seconds": round(dt, 3), "scenes_per_s": round(args.n / dt, 2),
                             "rows_per_image_mean": round(c["rows_per_image_mean"], 1),
                             "images_without_rows": c["images_without_rows"],
                             "fraction_objects_with_grasps": round(c["fraction_objects_with_grasps"], 3)}
            print(f"{kind:8s}: {args.n / dt:6.2f} scenes/s on one core ({dt:.1f} s for {args.n}); "
                  f"rows/image {c['rows_per_image_mean']:.1f}; images without rows {c['images_without_rows']}; "
                  f"objects with grasps {100 * c['fraction_objects_with_grasps']:.0f} %")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
