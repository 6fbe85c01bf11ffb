"""The simulated scene rendered from a capture's camera lines up with the capture (needs a Vulkan device)."""

from __future__ import annotations

import numpy as np
import pytest

from gflab.sim.scene import vulkan_available


@pytest.mark.skipif(not vulkan_available(), reason="no Vulkan device for SAPIEN cameras")
def test_render_from_the_capture_camera_lines_up():
    from gflab.geometry import inv_T, transform_points
    from gflab.pointcloud import build_scene_cloud
    from gflab.pointcloud.raycast import BoxSpec, box_table_capture, camera_pose
    from gflab.sim.objects import objects_from_clusters
    from gflab.viz.scene_pictures import render_objects
    from gflab.types import CameraIntrinsics

    K = CameraIntrinsics(320, 240, 300.0, 300.0, 159.5, 119.5)
    box = BoxSpec((0.06, 0.06, 0.08), (0.30, 0.0), 0.3, (200, 40, 40))
    cap = box_table_capture([box], camera_pose((0.55, -0.25, 0.45), (0.30, 0.0, 0.03)), K, seed=0)
    cloud = build_scene_cloud(cap)
    pts = transform_points(cap.T_base_camera, cloud.clusters[0].points)
    img = render_objects(objects_from_clusters([pts]), cap.T_base_camera, K)
    assert img.shape == (240, 320, 3)
    # the object's pixels in the render (its colour differs from the grey floor) fall where the box is in the capture
    uv = K.project(transform_points(inv_T(cap.T_base_camera), box.T_world_box[:3, 3][None]))[0]
    u, v = int(round(uv[0])), int(round(uv[1]))
    patch = img[v - 3:v + 4, u - 3:u + 4].reshape(-1, 3).astype(int)
    floor = img[5:15, 5:15].reshape(-1, 3).astype(int)
    assert np.abs(patch.mean(axis=0) - floor.mean(axis=0)).sum() > 60
