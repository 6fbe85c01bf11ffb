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
