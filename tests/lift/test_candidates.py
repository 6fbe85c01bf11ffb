"""Lifting image grasps to 6-DoF poses on ray-cast scenes with known ground truth, the gripper collision check and
re-ranking, the full predictor → lift → rank chain, and grasp heights on the shared captures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gflab.geometry import inv_T, rotation_angle, transform_points
from gflab.lift.gripper_model import GripperModel, check_collision, rank_grasps, rank_grasps_with_reports
from gflab.lift.candidates import (grasp_heights_above_table, gripper_stroke, lift_grasp, lift_grasps, pad_length,
                              pose_to_dict, try_lift_grasp)
from gflab.pointcloud import build_scene_cloud
from gflab.pointcloud.raycast import BoxSpec, box_table_capture, camera_pose
from gflab.types import CameraIntrinsics, Capture, Grasp2D, GraspPose



K = CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
T_OBLIQUE = camera_pose((0.18, -0.30, 0.55), (0.0, 0.0, 0.03))   # ~35° off vertical
T_TOPDOWN = camera_pose((0.001, 0.0, 0.60), (0.0, 0.0, 0.0))
BOXES = [BoxSpec((0.05, 0.08, 0.06), (0.02, -0.01), math.radians(20), (220, 40, 40)),
         BoxSpec((0.04, 0.04, 0.10), (-0.09, 0.08), math.radians(-35), (40, 200, 40))]


def expected_tcp(box: BoxSpec, axis: int = 0) -> tuple[np.ndarray, float]:
    """Ground-truth T_base_tcp (the documented rule) for a top-down grasp across a box's ``axis``."""
    T = box.T_world_box
    x = T[:3, axis]
    z = np.array([0.0, 0.0, -1.0])
    h = box.size[2]
    h_tcp = max(h - min(h / 2, pad_length() / 2), 0.01, pad_length() / 2 + 0.005)
    p = T[:3, 3].copy()
    p[2] = h_tcp
    return np.column_stack([np.r_[x, 0], np.r_[np.cross(z, x), 0], np.r_[z, 0], np.r_[p, 1]]), box.size[axis]


def image_grasp(box: BoxSpec, T_base_camera: np.ndarray, axis: int = 0, width_scale: float = 1.0) -> Grasp2D:
    """Project a top-down grasp across a box's ``axis`` (on its top face) into the image."""
    T = box.T_world_box
    top = T[:3, 3] + np.array([0.0, 0.0, box.size[2] / 2])
    half = T[:3, axis] * box.size[axis] / 2 * width_scale
    T_cb = inv_T(T_base_camera)
    ends = K.project(transform_points(T_cb, np.stack([top - half, top + half])))
    c = K.project(transform_points(T_cb, top[None]))[0]
    d = ends[1] - ends[0]
    return Grasp2D(c, math.atan2(d[1], d[0]), float(np.hypot(*d)), 20.0, 0.9)


def pose_errors(pose: GraspPose, T_true: np.ndarray) -> tuple[float, float]:
    """(position error m, rotation error deg) modulo the gripper's pi symmetry about its z axis."""
    R = pose.T_base_tcp[:3, :3]
    flip = np.diag([-1.0, -1.0, 1.0])
    rot = min(rotation_angle(R, T_true[:3, :3]), rotation_angle(R @ flip, T_true[:3, :3]))
    return float(np.linalg.norm(pose.T_base_tcp[:3, 3] - T_true[:3, 3])), math.degrees(rot)


@pytest.fixture(scope="module", params=[(T_OBLIQUE, 0.0, 0.0), (T_OBLIQUE, 0.0015, 0.02), (T_TOPDOWN, 0.001, 0.01)],
                ids=["oblique-clean", "oblique-noisy", "topdown-noisy"])
def scene(request):
    T, noise, holes = request.param
    cap = box_table_capture(BOXES, T, K, depth_noise=noise, hole_fraction=holes, seed=3)
    return cap, build_scene_cloud(cap)


@pytest.mark.parametrize("box_i", [0, 1])
def test_lift_matches_ground_truth(scene, box_i: int) -> None:
    """Pose within 5 mm and 5°, width within 3 mm (the acceptance criterion)."""
    cap, cloud = scene
    box = BOXES[box_i]
    T_true, w_true = expected_tcp(box, axis=0)
    pose, why = try_lift_grasp(image_grasp(box, cap.T_base_camera), cap, cloud)
    assert pose is not None, why
    dp, dr = pose_errors(pose, T_true)
    assert dp < 0.005 and dr < 5.0, (dp, dr)
    assert abs(pose.width_m - w_true) < 0.003
    np.testing.assert_allclose(pose.T_base_tcp, cap.T_base_camera @ pose.T_camera_tcp, atol=1e-12)
    R = pose.T_camera_tcp[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) > 0.999
    assert pose.quality == 0.9 and pose.grasp2d.width > 0
    rec = pose_to_dict(pose, 1)
    assert rec["rank"] == 1 and np.allclose(rec["T_base_tcp"], pose.T_base_tcp) and rec["width_m"] == pose.width_m
    # grasp heights: surface point at the box top, tcp at the documented grasp depth
    hs = grasp_heights_above_table([pose], cloud.plane, cap.intrinsics)
    ht = grasp_heights_above_table([pose], cloud.plane)
    assert abs(hs[0] - box.size[2]) < 0.004 and abs(ht[0] - T_true[2, 3]) < 0.004


def test_rejections(scene) -> None:
    cap, cloud = scene
    # across the long side: 80 mm > the stroke
    wide = image_grasp(BOXES[0], cap.T_base_camera, axis=1)
    pose, why = try_lift_grasp(wide, cap, cloud, stroke=0.066)
    assert pose is None and "stroke" in why
    assert lift_grasp(wide, cap, cloud, stroke=0.09) is not None
    # on the table, far from both boxes
    p = K.project(transform_points(inv_T(cap.T_base_camera), np.array([[0.15, 0.15, 0.0]])))[0]
    pose, why = try_lift_grasp(Grasp2D(p, 0.0, 30.0, 15.0), cap, cloud)
    assert pose is None and "on the table" in why
    pose, why = try_lift_grasp(Grasp2D((-5.0, 10.0), 0.0, 30.0, 15.0), cap, cloud)
    assert pose is None and "outside" in why
    assert lift_grasps([wide, image_grasp(BOXES[0], cap.T_base_camera)], cap, cloud, stroke=0.066)[0].width_m < 0.06


def test_camera_ray_fallback_without_plane() -> None:
    cap = box_table_capture(BOXES, T_TOPDOWN, K)
    g = image_grasp(BOXES[0], T_TOPDOWN)
    pose = lift_grasp(g, cap, None)
    assert pose is not None
    z_cam = pose.T_camera_tcp[:3, 2]
    ray = K.deproject(*g.center, 1.0)
    assert math.degrees(math.acos(z_cam @ ray / np.linalg.norm(ray))) < 1e-6
    assert abs(pose.width_m - 0.05) < 0.003
    # the surface point under the centre is the box top; the tcp lies pad_length/2 beyond it along the ray
    assert abs(pose.depth_m - (0.60 - 0.06)) < 0.002
    # no T_base_camera: T_base_tcp is the camera-frame placeholder
    bare = Capture(cap.color, cap.depth, cap.intrinsics)
    pose2 = lift_grasp(g, bare, None)
    np.testing.assert_allclose(pose2.T_base_tcp, pose2.T_camera_tcp)


def test_gripper_constants_follow_robot_description() -> None:
    g = GripperModel.default()
    try:
        from gflab.robot.rm65b import GRIPPER_STROKE_M
    except ImportError:
        GRIPPER_STROKE_M = 0.085
    assert g.stroke == gripper_stroke() == GRIPPER_STROKE_M
    assert g.pad_size[2] == pad_length()


# ---------------------------------------------------------------------------------------------------------------
# collision check and ranking
# ---------------------------------------------------------------------------------------------------------------
A = BoxSpec((0.05, 0.05, 0.06), (0.0, 0.0), 0.0, (220, 40, 40))
B = BoxSpec((0.03, 0.03, 0.08), (0.049, 0.0), 0.0, (40, 40, 220))  # 9 mm right of A: in a finger's way along x


@pytest.fixture(scope="module")
def cluttered():
    cap = box_table_capture([A, B], T_OBLIQUE, K, depth_noise=0.001, seed=1)
    return cap, build_scene_cloud(cap)


def test_collision_check(cluttered) -> None:
    cap, cloud = cluttered
    along_x = lift_grasp(image_grasp(A, cap.T_base_camera, axis=0), cap, cloud)  # the palm / right finger run into B
    along_y = lift_grasp(image_grasp(A, cap.T_base_camera, axis=1), cap, cloud)  # free
    narrow = lift_grasp(image_grasp(A, cap.T_base_camera, axis=1, width_scale=0.6), cap, cloud)  # pads inside A
    r_x = check_collision(along_x, cloud.points, cloud.plane)
    r_y = check_collision(along_y, cloud.points, cloud.plane)
    r_n = check_collision(narrow, cloud.points, cloud.plane)
    assert r_y.free and r_y.n_points == 0 and r_y.table_penetration == 0.0
    assert not r_x.free and r_x.n_points > 10
    assert not r_n.free and r_n.n_points > 10
    # pushed 3 cm down along the approach, the fingers go through the table
    T = along_y.T_camera_tcp.copy()
    T[:3, 3] += 0.03 * T[:3, 2]
    low = GraspPose(cap.T_base_camera @ T, along_y.width_m, 0.5, along_y.grasp2d, T, along_y.depth_m)
    r_low = check_collision(low, cloud.points, cloud.plane)
    assert not r_low.free and r_low.table_penetration > 0.005
    ranked = rank_grasps([along_x, narrow, low, along_y], cloud)
    assert ranked[0] is along_y
    reps = rank_grasps_with_reports([along_x, along_y], cloud)
    assert [r.free for _, r in reps] == [True, False]


def test_predictor_lift_rank_chain(cluttered) -> None:
    """Oracle model (peak on A's top centre, angle along x = blocked by B, then along y) → predictor → lift → rank:
    the chosen grasp is collision-free and matches the ground truth."""
    import torch
    from torch import nn

    from gflab.grasp.predictor import GraspPredictor, workspace_roi

    cap, cloud = cluttered
    cfg = {"width_norm": 100.0, "size": 224}
    truth = [image_grasp(A, cap.T_base_camera, axis=0), image_grasp(A, cap.T_base_camera, axis=1)]

    class Oracle(nn.Module):
        def __init__(self, tf):
            super().__init__()
            self.gs = [tf.to_model(g) for g in truth]

        def forward(self, x):
            h, w = x.shape[-2:]
            yy, xx = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32),
                                    indexing="ij")
            q = torch.zeros(h, w)
            c = torch.zeros(h, w)
            s = torch.zeros(h, w)
            wd = torch.zeros(h, w)
            # two peaks 12 px apart on A's top: the better one (along x) first
            for g, amp, dx in zip(self.gs, (1.0, 0.8), (-6.0, 6.0)):
                blob = amp * torch.exp(-((xx - g.center[0] - dx) ** 2 + (yy - g.center[1]) ** 2) / (2 * 2.0 ** 2))
                m = blob > q
                q = torch.where(m, blob, q)
                c = torch.where(m, torch.full_like(c, math.cos(2 * g.angle)), c)
                s = torch.where(m, torch.full_like(s, math.sin(2 * g.angle)), s)
                wd = torch.where(m, torch.full_like(wd, g.width / cfg["width_norm"]), wd)
            return {"quality": q[None, None], "cos": c[None, None], "sin": s[None, None], "width": wd[None, None]}

    pred = GraspPredictor(nn.Identity(), cfg)
    tf = pred.crop_for(cap.shape, workspace_roi(cloud), "workspace")
    pred.model = Oracle(tf)
    pred.set_capture(cap, cloud)
    assert pred.transform == tf
    res = pred.predict(top_k=2, threshold=0.1, min_distance=4, sigma=0.0)
    assert len(res.grasps) == 2 and abs(res.grasps[0].angle - truth[0].angle) < 0.05
    poses = lift_grasps(res.grasps, cap, cloud)
    ranked = rank_grasps_with_reports(poses, cloud)
    best, report = ranked[0]
    assert report.free and not ranked[1][1].free
    T_true, w_true = expected_tcp(A, axis=1)
    dp, dr = pose_errors(best, T_true)
    # the peak was put 6 model px (~3 mm) off the top centre on purpose
    assert dp < 0.008 and dr < 5.0 and abs(best.width_m - w_true) < 0.003


# ---------------------------------------------------------------------------------------------------------------
# shared captures: grasps from a (random, tiny) model lifted; the surface-height helper
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["uoc_table_0", "arc_tote"])
def test_shared_lifted_grasps_have_heights(name: str, shared) -> None:
    registry = pytest.importorskip("gflab.grasp.registry")
    p = shared("data", "captures", name)
    import torch

    from gflab.capture import load_capture
    from gflab.grasp.predictor import GraspPredictor

    cap = load_capture(p)
    cloud = build_scene_cloud(cap)
    torch.manual_seed(0)
    pred = GraspPredictor(registry.create_model("graspformer_test"), {"width_norm": 100.0, "size": 224})
    pred.set_capture(cap, cloud)
    res = pred.predict(top_k=10, threshold=0.0, min_distance=3)
    # shapes only (random weights): every lifted pose is on an object by construction of the lifting rules
    poses = rank_grasps(lift_grasps(res.grasps, cap, cloud, stroke=1.0), cloud)
    h_surf = grasp_heights_above_table(poses, cloud.plane, cap.intrinsics)
    h_tcp = grasp_heights_above_table(poses, cloud.plane)
    assert h_surf.shape == h_tcp.shape == (len(poses),)
    assert np.all(h_tcp >= 0.01 - 1e-9)
    # a grasp put on an object's top is ≥ 1 cm above the table; one put on the table is rejected
    c = max(cloud.clusters, key=lambda k: k.n_pixels)
    vv, uu = np.nonzero(cloud.labels == c.id)
    i = int(np.argmin(np.linalg.norm(np.c_[uu, vv] - np.c_[uu, vv].mean(0), axis=1)))
    on_obj = lift_grasp(Grasp2D((uu[i], vv[i]), 0.0, 10.0, 5.0), cap, cloud, stroke=1.0)
    assert on_obj is not None and grasp_heights_above_table([on_obj], cloud.plane, cap.intrinsics)[0] >= 0.01
