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
    from gflab.lift.candidates import grasp_heights_above_table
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


@pytest.mark.parametrize("name", CAPTURES)
def test_executed_grasp_is_on_an_object_and_free(name, predictor, shared, tmp_path):
    """The whole chain completes on every real capture; what it executes is a refined candidate on an object over the
    table, narrower than the stroke, that the gripper check finds free."""
    from gflab.pipeline import run_grasp
    from gflab.robot.spec import robot_spec

    run = run_grasp(shared("data", "captures", name), out=tmp_path / name, predictor=predictor, verbose=False,
                    render=False)
    assert run.plan is not None and run.replay is not None
    assert run.detect.collision_free[run.chosen_rank - 1]
    p = run.chosen_pose
    h = float(run.detect.cloud.plane.height(p.T_camera_tcp[:3, 3][None])[0])
    assert h >= robot_spec().gripper.pad_length_m / 2, h  # pad tips above the table
    assert p.width_m <= robot_spec().gripper.stroke_m
    known = ("not on an object", "on the table, not on an object", "outside the detected table region",
             "object wider than the stroke", "no antipodal closing line", "too few object points",
             "duplicate of a better-ranked candidate", "no valid depth", "lies outside the")
    unexplained = [r.reason for r in run.detect.rejected if not any(k in r.reason for k in known)]
    assert not unexplained, unexplained  # every rejection names one of the refinement's reasons


def test_empty_tote_has_no_object_to_grasp(shared, tmp_path):
    """The empty tote: its floor and walls are no object, so `gflab grasp` says so and exits 1."""
    import subprocess
    import sys
    from pathlib import Path

    from gflab.capture import load_capture
    from gflab.pointcloud import build_scene_cloud

    d = shared("data", "captures", "arc_tote_empty")
    assert build_scene_cloud(load_capture(d)).clusters == []
    r = subprocess.run([str(Path(sys.executable).parent / "gflab"), "grasp", str(d), "--out", str(tmp_path / "e")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 1 and "no object to grasp" in r.stderr, r.stderr[-2000:]
    assert not (tmp_path / "e").exists()


@pytest.mark.parametrize("name", CAPTURES)
def test_reconstructed_scene_stays_still(name, predictor, shared):
    """The objects rebuilt from a real capture for its replay do not overlap, so with nobody touching them they stay
    where the camera saw them (overlapping reconstructions were pushed apart by PhysX and slid for centimetres)."""
    from gflab.pipeline import run_detect
    from gflab.robot.spec import robot_spec
    from gflab.sim.objects import objects_for_replay
    from gflab.sim.scene import SimRobot, build_scene

    det = run_detect(shared("data", "captures", name), predictor=predictor)
    assert det.mounting == "virtual"  # the robot stands on the detected table, which is level in its base frame
    scene = objects_for_replay(det.geometry())
    assert scene.source == "clusters" and len(scene.objects) >= 1
    sim = build_scene(scene.objects, SimRobot.default(), robot_spec().q_home, 0.0, table_z=scene.table_z)
    p0 = [np.asarray(b.entity_pose.p, float) for b in sim.object_bodies]
    for _ in range(250):  # 0.5 s
        sim.scene.step()
    moved = {o.name: float(np.linalg.norm(np.asarray(b.entity_pose.p, float) - p))
             for o, b, p in zip(scene.objects, sim.object_bodies, p0)}
    assert max(moved.values()) < 2e-3, {k: round(v * 1000, 1) for k, v in moved.items() if v >= 2e-3}
