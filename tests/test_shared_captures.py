"""The shipped GraspFormer on the real captures in ../shared/data/captures (skipped without them).

Checks the detection chain on real RealSense-like data: the top grasps lie on objects (their 3-D centres at least
1 cm above the table plane / tote floor, not on it), and the best raw (pre-lifting) prediction already lands on an
object pixel in most captures.
"""

from __future__ import annotations

import numpy as np
import pytest



CAPTURES = ["uoc_table_0", "uoc_table_1", "uoc_table_2", "uoc_table_3", "arc_tote"]


@pytest.fixture(scope="module")
def predictor():
    from gflab.grasp.predictor import GraspPredictor
    from gflab.weights import default_weights

    return GraspPredictor.from_checkpoint(default_weights(), policy="tiles")


@pytest.mark.parametrize("name", CAPTURES)
def test_top_grasps_lie_on_objects(name, predictor, shared):
    from gflab.grasp.lift import grasp_heights_above_table
    from gflab.pipeline import run_detect

    d = shared("data", "captures", name)
    det = run_detect(d, predictor=predictor, top_k=5)
    assert det.cloud.plane is not None
    assert len(det.poses) >= 3, f"{name}: only {len(det.poses)} lifted grasps"
    h = grasp_heights_above_table(det.poses[:3], det.cloud.plane, det.capture.intrinsics)
    assert np.all(h >= 0.01), f"{name}: top-3 grasp heights above the table {np.round(h, 3)} m"
    assert det.mounting == "virtual" and det.T_base_camera is not None


def test_raw_top1_on_object_pixels(predictor, shared):
    from gflab.capture import load_capture
    from gflab.pointcloud import build_scene_cloud

    on = 0
    for name in CAPTURES:
        cap = load_capture(shared("data", "captures", name))
        cloud = build_scene_cloud(cap)
        predictor.set_capture(cap, cloud)
        g = predictor.predict(top_k=1, threshold=0.0).grasps[0]
        u, v = int(round(g.center[0])), int(round(g.center[1]))
        lab = cloud.labels[max(v - 2, 0):v + 3, max(u - 2, 0):u + 3]
        on += int((lab >= 0).any())
    assert on >= len(CAPTURES) - 1, f"raw top-1 grasp on an object in only {on}/{len(CAPTURES)} captures"
