"""Point clouds: Open3D conversion cross-checked against the pinhole model, table plane and object clusters on
ray-cast scenes with known geometry, and the plane / clusters on the real shared captures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gflab.geometry import inv_T, transform_points
from gflab.pointcloud import (build_scene_cloud, capture_to_pointcloud, capture_to_rgbd, pixel_pointcloud,
                              segment_table_plane)
from gflab.pointcloud.convert import crop_workspace, valid_pixel_mask
from gflab.pointcloud.raycast import BoxSpec, box_table_capture, camera_pose
from gflab.types import CameraIntrinsics



K = CameraIntrinsics(320, 240, 300.0, 300.0, 159.5, 119.5)
BOXES = [BoxSpec((0.05, 0.08, 0.06), (0.02, -0.01), math.radians(20), (220, 40, 40)),
         BoxSpec((0.04, 0.04, 0.10), (-0.09, 0.06), 0.0, (40, 200, 40))]
T_BC = camera_pose((0.18, -0.30, 0.55), (0.0, 0.0, 0.03))


@pytest.fixture(scope="module")
def scene():
    cap = box_table_capture(BOXES, T_BC, K, depth_noise=0.001, hole_fraction=0.01)
    return cap, build_scene_cloud(cap)


def test_rgbd_keeps_colour_and_truncates_explicitly() -> None:
    cap = box_table_capture(BOXES, T_BC, K)
    rgbd = capture_to_rgbd(cap, depth_trunc=0.6)
    assert np.asarray(rgbd.color).shape == (240, 320, 3)  # colour, not intensity
    d = np.asarray(rgbd.depth)
    assert d.max() <= 0.6 and np.all(d[cap.depth > 0.6] == 0)
    pcd = capture_to_pointcloud(cap, depth_trunc=0.6)
    assert len(pcd.points) == int(valid_pixel_mask(cap.depth, 0.6).sum())
    cols = np.asarray(pcd.colors)
    assert np.any(np.isclose(cols, [220 / 255, 40 / 255, 40 / 255], atol=1e-6).all(axis=1))  # red box kept


def test_pixel_points_match_pinhole_model_and_base_frame() -> None:
    cap = box_table_capture(BOXES, T_BC, K)
    pts, cols, pix = pixel_pointcloud(cap)
    ref = K.deproject(pix[:, 1], pix[:, 0], cap.depth[pix[:, 0], pix[:, 1]])
    np.testing.assert_allclose(pts, ref, atol=1e-6)
    np.testing.assert_allclose(cols, cap.color[pix[:, 0], pix[:, 1]] / 255.0, atol=1e-6)
    base = np.asarray(capture_to_pointcloud(cap, frame="base").points)
    np.testing.assert_allclose(base, transform_points(T_BC, pts), atol=1e-6)
    # the table top is z = 0 in the base frame; the boxes reach their heights
    z = base[:, 2]
    assert np.percentile(np.abs(z), 40) < 1e-3 and abs(base[:, 2].max() - 0.10) < 2e-3
    cropped = np.asarray(crop_workspace(capture_to_pointcloud(cap, frame="base"), (-1, -1, 0.01), (1, 1, 1)).points)
    assert len(cropped) > 0 and cropped[:, 2].min() >= 0.01


def test_table_plane_known_answer(scene) -> None:
    cap, sc = scene
    n_true = inv_T(T_BC)[:3, :3] @ np.array([0.0, 0.0, 1.0])  # table normal (base +z) in the camera frame
    d_true = float(T_BC[2, 3])  # camera height above the table
    assert np.degrees(np.arccos(np.clip(sc.plane.normal @ n_true, -1, 1))) < 1.0
    assert abs(sc.plane.offset - d_true) < 2e-3
    assert sc.plane.inlier_fraction > 0.5
    # base-frame view of the plane is z = 0
    pb = sc.plane_base
    assert abs(pb.normal[2] - 1.0) < 1e-3 and abs(pb.offset) < 2e-3


def test_clusters_known_answer(scene) -> None:
    cap, sc = scene
    assert len(sc.clusters) == 2
    # match clusters to boxes by centroid (base frame); height and footprint within a few mm
    for box in BOXES:
        c_true = box.T_world_box[:3, 3]
        best = min(sc.clusters, key=lambda c: np.linalg.norm(transform_points(T_BC, c.obb_center[None])[0][:2]
                                                              - c_true[:2]))
        center_b = transform_points(T_BC, best.obb_center[None])[0]
        assert np.linalg.norm(center_b[:2] - c_true[:2]) < 0.01
        assert abs(best.height - box.size[2]) < 4e-3
        assert best.bbox_px[0] >= 0 and best.n_pixels > 100
    # label image agrees with the renderer's object ids (its visible pixels above 1 cm)
    labels = sc.labels
    assert labels.shape == cap.shape and labels.min() == -1
    on_obj = labels >= 0
    pts_b = transform_points(T_BC, np.nan_to_num(sc.points_image.reshape(-1, 3))).reshape(cap.shape + (3,))
    high = (pts_b[..., 2] > 0.015) & (cap.depth > 0)
    iou = (on_obj & high).sum() / (on_obj | high).sum()
    assert iou > 0.9


def test_workspace_crop_in_base_frame() -> None:
    cap = box_table_capture(BOXES, T_BC, K)
    sc = build_scene_cloud(cap, workspace_min=(-0.05, -0.2, -0.1), workspace_max=(0.2, 0.2, 0.5),
                           workspace_frame="base")
    assert len(sc.clusters) == 1  # the green box at x = -0.09 is outside the workspace
    assert np.all(transform_points(T_BC, sc.points)[:, 0] >= -0.05 - 1e-6)


# ---------------------------------------------------------------------------------------------------------------
# real captures (../shared)
# ---------------------------------------------------------------------------------------------------------------
SHARED_CAPTURES = ["arc_tote", "arc_tote_empty", "uoc_table_0", "uoc_table_1", "uoc_table_2", "uoc_table_3"]
_CACHE: dict = {}


def shared_scene(shared, name: str):
    p = shared("data", "captures", name)
    if name not in _CACHE:
        from gflab.capture import load_capture

        cap = load_capture(p)
        _CACHE[name] = (cap, build_scene_cloud(cap))
    return _CACHE[name]


@pytest.mark.parametrize("name", SHARED_CAPTURES)
def test_shared_table_plane(name: str, shared) -> None:
    cap, sc = shared_scene(shared, name)
    plane = sc.plane
    assert plane is not None
    # normal roughly faces the camera: within 75 degrees of the direction from the table to the camera
    to_cam = -plane.origin / np.linalg.norm(plane.origin)
    assert math.degrees(math.acos(float(plane.normal @ to_cam))) < 75.0
    assert plane.offset > 0.3
    # dominant: a second plane fitted to the remaining points has fewer inliers
    rest = np.delete(sc.points, plane.inliers, axis=0)
    second = segment_table_plane(rest, seed=0, refine=False)
    assert len(plane.inliers) > len(second.inliers)
    assert plane.inlier_fraction > 0.2


@pytest.mark.parametrize("name", [n for n in SHARED_CAPTURES if n.startswith("uoc_table")])
def test_shared_uoc_clusters(name: str, shared) -> None:
    cap, sc = shared_scene(shared, name)
    assert len(sc.clusters) >= 3
    for c in sc.clusters:
        assert 0.01 <= c.height <= 0.4 and c.n_pixels > 0
        assert np.all(sc.plane.height(c.points) >= 0.01 - 1e-9)
    # the label image and the clusters agree on the ids
    assert set(np.unique(sc.labels)) - {-1} <= {c.id for c in sc.clusters}


def test_imports_stay_light() -> None:
    """``import gflab.pointcloud`` / the lifting modules must not import open3d or torch."""
    import subprocess
    import sys

    code = ("import sys, gflab.pointcloud, gflab.capture, gflab.lift.candidates, gflab.lift.gripper_model, "
            "gflab.grasp.predictor; print('open3d' in sys.modules, 'torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]
