"""Candidates chosen and checked in 3-D (gflab.lift.refine), on ray-cast scenes with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gflab.geometry import inv_T, transform_points
from gflab.lift.refine import refine_candidates, refine_grasp, refine_grasp_lines
from gflab.pointcloud import build_scene_cloud
from gflab.pointcloud.raycast import BoxSpec, box_table_capture, camera_pose
from gflab.robot.spec import robot_spec
from gflab.types import CameraIntrinsics, Grasp2D

K = CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
T_OBLIQUE = camera_pose((0.18, -0.30, 0.55), (0.0, 0.0, 0.03))
BOX = BoxSpec((0.10, 0.04, 0.05), (0.0, 0.0), math.radians(25), (220, 40, 40))  # 4 cm across, 10 cm long
WIDE = BoxSpec((0.12, 0.09, 0.05), (0.0, 0.0), math.radians(10), (40, 200, 40))  # wider than the 66 mm stroke


def image_grasp(box: BoxSpec, T_base_camera: np.ndarray, shift_m: float = 0.0, turn_deg: float = 0.0,
                width_m: float = 0.05, along_m: float = 0.0) -> Grasp2D:
    """A top-face grasp across the box's short (y) axis, shifted ``shift_m`` along that axis (along the closing
    line), ``along_m`` along the box's length (across the closing line), and turned."""
    T = box.T_world_box
    a = math.radians(turn_deg)
    axis = math.cos(a) * T[:3, 1] + math.sin(a) * T[:3, 0]
    top = T[:3, 3] + np.array([0.0, 0.0, box.size[2] / 2]) + T[:3, 1] * shift_m + T[:3, 0] * along_m
    T_cb = inv_T(T_base_camera)
    ends = K.project(transform_points(T_cb, np.stack([top - axis * width_m / 2, top + axis * width_m / 2])))
    c = K.project(transform_points(T_cb, top[None]))[0]
    d = ends[1] - ends[0]
    return Grasp2D(c, math.atan2(d[1], d[0]), float(np.hypot(*d)), 15.0, 0.9)


@pytest.fixture(scope="module")
def box_scene():
    cap = box_table_capture([BOX], T_OBLIQUE, K, depth_noise=0.001, seed=2)
    return cap, build_scene_cloud(cap)


@pytest.mark.parametrize("turn", [0.0, 12.0])
def test_offset_grasp_is_recentred(box_scene, turn: float) -> None:
    """A grasp 15 mm off the box's centre line (and turned 12°) comes back within 3 mm of it, closing across the
    4 cm side (within one 5° step of the yaw search), with the measured width."""
    cap, cloud = box_scene
    pose, why = refine_grasp(image_grasp(BOX, cap.T_base_camera, shift_m=0.015, turn_deg=turn), cap, cloud)
    assert pose is not None, why
    T = BOX.T_world_box
    p = pose.T_base_tcp[:3, 3]
    across = abs(float((p - T[:3, 3]) @ T[:3, 1]))
    assert across <= 0.003, across
    x = pose.T_base_tcp[:3, 0]
    assert math.degrees(math.acos(min(abs(float(x @ T[:3, 1])), 1.0))) <= 5.5
    assert pose.width_m == pytest.approx(0.04, abs=0.006)
    tip = p[2] - robot_spec().gripper.pad_length_m / 2
    assert tip >= 0.004 and p[2] <= BOX.size[2]  # pads on the object, tips above the table


def test_grasp_near_an_end_moves_to_the_middle(box_scene) -> None:
    """A grasp across the box 15 mm from the middle of its 10 cm length: the first line goes through the middle (the
    oblique view's 5 mm cloud puts the middle of the visible extent within a few mm of the true one), the second
    stays on the detected line; refine_candidates ranks them in that order."""
    cap, cloud = box_scene
    T = BOX.T_world_box
    g = image_grasp(BOX, cap.T_base_camera, along_m=0.015)
    poses, why = refine_grasp_lines(g, cap, cloud)
    assert len(poses) == 2, why
    along = [float((p.T_base_tcp[:3, 3] - T[:3, 3]) @ T[:3, 0]) for p in poses]
    assert abs(along[0]) <= 0.006, along
    assert abs(along[1] - 0.015) <= 0.003, along
    ranked, _ = refine_candidates([g], cap, cloud)
    assert [round(float((p.T_base_tcp[:3, 3] - T[:3, 3]) @ T[:3, 0]), 4) for p, _ in ranked] == [
        round(a, 4) for a in along]


def test_object_wider_than_the_stroke_is_rejected() -> None:
    cap = box_table_capture([WIDE], T_OBLIQUE, K, seed=1)
    cloud = build_scene_cloud(cap)
    pose, why = refine_grasp(image_grasp(WIDE, cap.T_base_camera, width_m=0.06), cap, cloud)
    assert pose is None and "wider than the stroke" in why, why


def test_grasp_on_the_table_is_rejected(box_scene) -> None:
    cap, cloud = box_scene
    T_cb = inv_T(cap.T_base_camera)
    uv = K.project(transform_points(T_cb, np.array([[0.15, 0.12, 0.0]])))[0]
    pose, why = refine_grasp(Grasp2D(uv, 0.0, 30.0, 15.0, 0.9), cap, cloud)
    assert pose is None and ("not on an object" in why or "on the table" in why), why


def test_rejections_are_kept_with_reasons(box_scene) -> None:
    cap, cloud = box_scene
    good = image_grasp(BOX, cap.T_base_camera)
    dup = image_grasp(BOX, cap.T_base_camera, shift_m=0.004)
    T_cb = inv_T(cap.T_base_camera)
    off = Grasp2D(K.project(transform_points(T_cb, np.array([[0.2, -0.15, 0.0]])))[0], 0.3, 30.0, 15.0, 0.5)
    kept, rejected = refine_candidates([good, dup, off], cap, cloud)
    assert len(kept) == 1 and kept[0][1] is True
    reasons = [r.reason for r in rejected]
    assert len(rejected) == 2 and any("duplicate" in r for r in reasons), reasons


def test_touching_neighbour_blocks_the_fingers() -> None:
    """A tall box 5 mm beside the target along the closing line: the finger would land on it, so the candidate is
    flagged (the planner then never executes it)."""
    tall = BoxSpec((0.10, 0.04, 0.12), (0.0, 0.0), 0.0, (40, 40, 220))
    target = BoxSpec((0.10, 0.04, 0.05), (0.0, 0.0), 0.0, (220, 40, 40))
    side = BoxSpec(tall.size, (0.0, 0.045), 0.0, tall.color)  # its face 5 mm beyond the target's +y face
    cap = box_table_capture([target, side], camera_pose((0.0, -0.30, 0.5), (0.0, 0.0, 0.03)), K, seed=4)
    cloud = build_scene_cloud(cap)
    kept, rejected = refine_candidates([image_grasp(target, cap.T_base_camera)], cap, cloud)
    assert len(kept) == 1 and kept[0][1] is False, (kept, rejected)


def test_touching_boxes_are_split() -> None:
    """Two boxes 5 mm apart, seen from the front: DBSCAN alone gives one cluster, the concave-fold split two."""
    tall = BoxSpec((0.10, 0.04, 0.12), (0.0, 0.045), 0.0, (40, 40, 220))
    short = BoxSpec((0.10, 0.04, 0.05), (0.0, 0.0), 0.0, (220, 40, 40))
    cap = box_table_capture([short, tall], camera_pose((0.0, -0.30, 0.5), (0.0, 0.0, 0.03)), K, seed=4)
    assert len(build_scene_cloud(cap, split_touching=False).clusters) == 1
    clusters = build_scene_cloud(cap).clusters
    assert len(clusters) == 2
    heights = sorted(round(c.height, 2) for c in clusters)
    assert heights == [0.05, 0.12]


class FixedPredictor:
    """A Predictor that returns given image grasps (for chain tests on known scenes)."""

    def __init__(self, grasps):
        self.grasps = list(grasps)

    def set_capture(self, capture, cloud=None, policy=None):
        self.shape = capture.shape

    def predict(self, top_k=5, threshold=0.0):
        from gflab.grasp.predictor import ImageTransform, PredictionResult

        h, w = self.shape
        z = np.zeros((8, 8), np.float32)
        tf = ImageTransform(1.0, (0.0, 0.0), (h, w), (8, 8), (0, 0, w, h))
        return PredictionResult(self.grasps[:top_k], {"quality": z, "angle": z, "width": z}, tf, [])


def test_colliding_only_scene_is_a_clear_error(tmp_path) -> None:
    """The detected box stands between two taller ones 5 mm away on both sides of every closing line that fits:
    every candidate's gripper collides, so the chain stops with that message (exit 1) and plans nothing (the
    detector's grasp alone: the analytic candidates would take the tall boxes)."""
    from gflab.capture import save_capture
    from gflab.errors import NoFeasiblePlanError
    from gflab.pipeline import run_grasp

    target = BoxSpec((0.10, 0.04, 0.05), (0.30, 0.0), 0.0, (220, 40, 40))
    walls = [BoxSpec((0.12, 0.04, 0.12), (0.30, s * 0.045), 0.0, (40, 40, 220)) for s in (-1, 1)]
    T = camera_pose((0.30, -0.02, 0.55), (0.30, 0.0, 0.03))
    cap = box_table_capture([target, *walls], T, K, seed=5)
    d = save_capture(cap, tmp_path / "boxed")
    g = image_grasp(target, cap.T_base_camera)
    with pytest.raises(NoFeasiblePlanError, match="gripper collides with the scene at every one") as e:
        run_grasp(d, out=tmp_path / "run", predictor=FixedPredictor([g]), verbose=False, sim=False, analytic=False)
    assert e.value.attempts and all(a.reason == "gripper collides" for a in e.value.attempts)
    # the message names the object the candidates were on and the two tall boxes that had none
    msg = str(e.value)
    assert "objects tried: cluster_" in msg and msg.count("cluster_") == 3, msg
    assert "objects without a candidate: cluster_" in msg
    assert not (tmp_path / "run").exists()
