"""Virtual mounting: the base on the table plane, facing the objects at 0.30 m, beyond them from the camera."""

import numpy as np
import pytest

from gflab.errors import PlanningError
from gflab.geometry import inv_T, look_at, transform_points
from gflab.robot.mounting import MOUNT_DISTANCE_M, virtual_mounting


def _oblique_camera():
    """A camera 0.6 m above a table (world z = 0), 0.5 m in front of the objects, looking at them."""
    objects_w = np.array([0.0, 0.0, 0.03])
    T_world_cam = look_at(np.array([0.0, -0.5, 0.6]), objects_w)
    T_cam_world = inv_T(T_world_cam)
    n_cam = T_cam_world[:3, :3] @ np.array([0.0, 0.0, 1.0])
    p_cam = transform_points(T_cam_world, np.array([[0.3, 0.2, 0.0]]))[0]
    c_cam = transform_points(T_cam_world, objects_w[None])[0]
    return T_world_cam, n_cam, p_cam, c_cam


@pytest.mark.parametrize("flip", [False, True])
def test_base_on_table_facing_objects(flip):
    T_world_cam, n_cam, p_cam, c_cam = _oblique_camera()
    T_base_cam = virtual_mounting(-n_cam if flip else n_cam, p_cam, c_cam)
    assert np.allclose(T_base_cam[:3, :3].T @ T_base_cam[:3, :3], np.eye(3), atol=1e-12)
    assert np.linalg.det(T_base_cam[:3, :3]) == pytest.approx(1.0)
    # table points map to z = 0; the table normal to +z; the camera is above the table
    table_pts_cam = transform_points(inv_T(T_world_cam), np.array([[0.1, 0.4, 0], [-0.3, 0.1, 0], [0.2, -0.2, 0]]))
    assert np.allclose(transform_points(T_base_cam, table_pts_cam)[:, 2], 0.0, atol=1e-9)
    assert T_base_cam[2, 3] > 0.3
    # the objects' centre is straight ahead (+x) at 0.30 m from the base axis
    c_base = transform_points(T_base_cam, c_cam[None])[0]
    assert c_base[0] == pytest.approx(MOUNT_DISTANCE_M) and abs(c_base[1]) < 1e-9
    assert c_base[2] == pytest.approx(0.03)
    # the base stands beyond the objects as seen from the camera (world +y here)
    base_w = T_world_cam @ inv_T(T_base_cam)[:, 3]
    assert base_w[1] == pytest.approx(MOUNT_DISTANCE_M) and abs(base_w[0]) < 1e-9 and abs(base_w[2]) < 1e-9


def test_hint_and_degenerate_inputs():
    _, n_cam, p_cam, c_cam = _oblique_camera()
    # a hint along the camera x axis puts the robot to the image's right of the objects
    T = virtual_mounting(n_cam, p_cam, c_cam, camera_up_hint=np.array([1.0, 0.0, 0.0]))
    base_in_cam = inv_T(T)[:3, 3]
    assert (base_in_cam - c_cam)[0] > 0.25
    with pytest.raises(PlanningError):
        virtual_mounting(np.zeros(3), p_cam, c_cam)
    # camera straight above, hint along the normal: falls back to a horizontal direction or raises cleanly
    T = virtual_mounting(np.array([0, 0, -1.0]), np.array([0, 0, 0.8]), np.array([0.05, 0, 0.77]),
                         camera_up_hint=np.array([0, 0, 1.0]))
    assert np.isfinite(T).all()


def test_virtual_placements_offer_alternatives():
    """Without T_base_camera the robot is placed on the table plane; several distinct placements are offered, the
    first is place_virtual_robot's, all put the grasp inside the reach band and keep the base clear of objects."""
    import math

    from gflab.geometry import inv_T, transform_points
    from gflab.pointcloud import build_scene_cloud
    from gflab.pointcloud.raycast import BoxSpec, box_table_capture, camera_pose
    from gflab.robot.mounting import BASE_CLEARANCE_M, place_virtual_robot, virtual_placements
    from gflab.robot.spec import robot_spec
    from gflab.types import CameraIntrinsics

    K = CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    box = BoxSpec((0.05, 0.05, 0.06), (0.0, 0.0), math.radians(10), (200, 60, 60))
    cap = box_table_capture([box], camera_pose((0.2, -0.3, 0.5), (0.0, 0.0, 0.03)), K, seed=0)
    cap = type(cap)(cap.color, cap.depth, cap.intrinsics)  # forget the calibration
    cloud = build_scene_cloud(cap)
    target = cloud.clusters[0].centroid
    Ts = virtual_placements(cloud, target)
    assert len(Ts) >= 3
    np.testing.assert_allclose(Ts[0], place_virtual_robot(cloud, target))
    origins = [inv_T(T)[:3, 3] for T in Ts]
    assert min(np.linalg.norm(a - b) for i, a in enumerate(origins) for b in origins[i + 1:]) > 0.03
    lo, hi = robot_spec().reach.top_down_band_m
    pts = cloud.clusters[0].points
    for T in Ts:
        p = transform_points(T, target[None])[0]
        assert lo <= float(np.hypot(p[0], p[1])) <= hi
        pb = transform_points(T, pts)
        assert float(np.min(np.hypot(pb[:, 0], pb[:, 1]))) >= BASE_CLEARANCE_M
        assert abs(float(transform_points(T, cloud.plane.origin[None])[0, 2])) < 1e-6  # the base stands on the table
