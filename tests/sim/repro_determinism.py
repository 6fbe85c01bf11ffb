"""Cross-process determinism check of the grasp replay (a script, not a test).

Runs the oracle chain on a sample capture, one fresh Python process per run, and prints per run: the outcome, the
lift, the finger gap at the end of the close, the grasp height, and digests of the table plane, the planned
trajectory, the objects' convex collision pieces and the simulated frames::

    OMP_NUM_THREADS=1 .venv/bin/python tests/sim/repro_determinism.py -n 8            # whole chain per process
    OMP_NUM_THREADS=1 .venv/bin/python tests/sim/repro_determinism.py -n 8 --fixed-plan  # plan once, replay N times
    OMP_NUM_THREADS=1 .venv/bin/python tests/sim/repro_determinism.py -n 8 --plane-probability 1

``--fixed-plan`` plans in the parent and replays the pickled plan in every child (isolates gflab.sim);
``--plane-probability 1`` makes Open3D's ``segment_plane`` run all its RANSAC iterations (its default early stop is
not reproducible) — the fix proposed for ``gflab/pointcloud/plane.py``.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(HERE))


def _patch_plane(probability: float | None) -> None:
    if probability is None:
        return
    import open3d as o3d

    orig = o3d.geometry.PointCloud.segment_plane

    def segment_plane(self, distance_threshold, ransac_n, num_iterations, probability_=None, **kw):
        return orig(self, distance_threshold, ransac_n, num_iterations, probability=probability)

    o3d.geometry.PointCloud.segment_plane = segment_plane


def plan_job(scene: Path, rank: int, probability: float | None) -> dict:
    """Detect with the oracle predictor, plan candidate ``rank`` (1-based); returns plan, objects and the plane."""
    _patch_plane(probability)
    from test_pipeline import OraclePredictor

    from gflab.notebook import plan_candidate
    from gflab.pipeline import run_detect, sim_objects_for

    det = run_detect(scene, predictor=OraclePredictor(scene), top_k=5)
    out = plan_candidate(det, rank - 1)
    if out.plan is None:
        raise SystemExit(f"candidate #{rank} could not be planned: {out.attempts}")
    objs, _ = sim_objects_for(det)
    pl = det.cloud.plane
    return {"plan": out.plan, "objects": objs, "plane": None if pl is None else [*pl.normal, *pl.origin],
            "rank": out.rank}


def child(argv: list[str]) -> None:
    import hashlib

    import numpy as np

    from gflab.sim import replay_plan
    from sim_plans import replay_digest

    ap = argparse.ArgumentParser()
    ap.add_argument("--job")
    ap.add_argument("--scene")
    ap.add_argument("--rank", type=int)
    ap.add_argument("--plane-probability", type=float)
    a = ap.parse_args(argv)
    job = pickle.loads(Path(a.job).read_bytes()) if a.job else plan_job(Path(a.scene), a.rank, a.plane_probability)
    r = replay_plan(job["plan"], job["objects"], seed=0)
    d = replay_digest(r, job["objects"])
    d["shapes"] = hashlib.sha256(json.dumps(d["shapes"], sort_keys=True).encode()).hexdigest()[:12]
    tr = job["plan"].trajectory
    d["plan"] = hashlib.sha256(np.ascontiguousarray(tr.q).tobytes() + np.ascontiguousarray(tr.t).tobytes()).hexdigest()[:12]
    d["plane"] = hashlib.sha256(np.asarray(job["plane"], np.float64).tobytes()).hexdigest()[:12]
    d["tcp_z_mm"] = round(1000 * float(job["plan"].T_base_tcp[2, 3]), 4)
    d["shift_mm"] = round(1000 * r.extra["target_shift_before_close_m"], 2)
    print("DIGEST " + json.dumps(d))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-n", type=int, default=8, help="number of fresh processes")
    ap.add_argument("--scene", default=str(REPO / "samples" / "scene01"))
    ap.add_argument("--rank", type=int, default=3, help="1-based candidate rank to plan")
    ap.add_argument("--fixed-plan", action="store_true", help="plan once here, replay the same plan in each child")
    ap.add_argument("--plane-probability", type=float, default=None,
                    help="Open3D segment_plane probability (1 = run every RANSAC iteration)")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        if a.fixed_plan:
            job = Path(tmp) / "job.pkl"
            job.write_bytes(pickle.dumps(plan_job(Path(a.scene), a.rank, a.plane_probability)))
            args = ["--job", str(job)]
        else:
            args = ["--scene", a.scene, "--rank", str(a.rank)]
            if a.plane_probability is not None:
                args += ["--plane-probability", str(a.plane_probability)]
        rows = []
        for i in range(a.n):
            p = subprocess.run([sys.executable, __file__, "--child", *args], capture_output=True, text=True,
                               cwd=str(REPO), env=dict(os.environ))
            line = [ln for ln in p.stdout.splitlines() if ln.startswith("DIGEST ")]
            if p.returncode != 0 or not line:
                print(f"run {i + 1}: FAILED\n{p.stderr[-2000:]}")
                continue
            d = json.loads(line[-1][7:])
            rows.append(d)
            print(f"run {i + 1}: {'SUCCESS' if d['success'] else 'FAILED'} ({d['reason']}) lift {1000 * d['lift_height_m']:.1f} mm"
                  f" gap@close {1000 * d['gap_at_close_m']:.3f} mm tcp_z {d['tcp_z_mm']} mm knock {d['approach_contact']}"
                  f" shift {d['shift_mm']} mm | plane {d['plane']} plan {d['plan']} shapes {d['shapes']}"
                  f" frames {d['frames']}")
    outcomes = collections.Counter((d["success"], d["reason"], d["frames"]) for d in rows)
    print(f"{len(rows)} runs, {len(outcomes)} distinct outcome(s): "
          + "; ".join(f"{n}x {'SUCCESS' if s else 'FAILED'} {r} [{f}]" for (s, r, f), n in outcomes.items()))


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(sys.argv[2:])
    else:
        main()
