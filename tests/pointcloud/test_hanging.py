"""What hangs above the table is not an object on it (gflab.pointcloud.hanging through build_scene_cloud): a cable
duct on the wall behind a table, against an object whose lower part another hides and a box stacked on a box, on a
ray-cast scene with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from gflab.geometry import make_T
from gflab.pointcloud import build_scene_cloud
from gflab.pointcloud.raycast import BoxSpec, box_table_capture, camera_pose
from gflab.types import CameraIntrinsics

K = CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
WALL = ((2.0, 0.05, 1.5), make_T(p=(0.0, 0.33, 0.5)))  # its face at y = 0.305, just behind the table's far edge
DUCT = ((0.6, 0.04, 0.05), make_T(p=(0.0, 0.285, 0.15)))  # on the wall, its underside 12.5 cm above the table
FRONT = BoxSpec((0.08, 0.04, 0.15), (0.12, -0.02), 0.0, (40, 160, 60))  # a tall box...
HIDDEN = BoxSpec((0.05, 0.05, 0.20), (0.12, 0.12), 0.0, (60, 60, 200))  # ...hiding the lower part of this one
BASE = BoxSpec((0.10, 0.08, 0.06), (-0.15, 0.0), 0.3, (200, 60, 40))
ON_BASE = BoxSpec((0.04, 0.04, 0.05), (-0.15, 0.0), 0.3, (200, 200, 40), z0=0.06)  # stacked on BASE
LOW = BoxSpec((0.05, 0.05, 0.05), (-0.02, 0.08), 0.0, (120, 120, 120))
EYE, TARGET = (0.0, -0.55, 0.45), (0.0, 0.15, 0.1)


def _object_centres_base(cloud) -> np.ndarray:
    T = np.asarray(cloud.T_base_camera)
    return np.array([T[:3, :3] @ c.centroid + T[:3, 3] for c in cloud.clusters])


@pytest.fixture(scope="module")
def capture():
    return box_table_capture([FRONT, HIDDEN, BASE, ON_BASE, LOW], camera_pose(EYE, TARGET), K,
                             table_size=(1.0, 0.6), furniture=[WALL, DUCT], depth_noise=0.001, seed=5)


def test_a_duct_on_the_wall_is_not_an_object_but_hidden_and_stacked_objects_are(capture) -> None:
    """Five boxes stand on the table (one hidden below 7 cm by the box in front, one on another): five objects, none
    of them at the duct; without the rule the duct is a sixth, 12.5 cm above the table at the wall."""
    cloud = build_scene_cloud(capture)
    centres = _object_centres_base(cloud)
    assert len(cloud.clusters) == 5, np.round(centres, 3)
    assert (centres[:, 1] < 0.2).all()  # nothing at the wall (the duct is at y 0.265-0.305)
    truth = np.array([[b.xy[0], b.xy[1]] for b in (FRONT, HIDDEN, BASE, ON_BASE, LOW)])
    for xy in truth[[0, 1, 4]]:  # the boxes that stand alone have a cluster over their middle
        assert np.min(np.linalg.norm(centres[:, :2] - xy, axis=1)) < 0.03
    tops = [c for c in cloud.clusters if np.linalg.norm(centres[c.id, :2] - truth[3]) < 0.03
            and cloud.plane.height(c.points).min() > 0.05]
    assert tops, "the box stacked on the base is an object of its own"

    unruled = build_scene_cloud(capture, drop_hanging=False)
    c_all = _object_centres_base(unruled)
    assert len(unruled.clusters) == 6
    duct = c_all[np.argmax(c_all[:, 1])]
    assert duct[1] > 0.25 and duct[2] > 0.12


def test_the_duct_stays_an_obstacle_in_the_cloud(capture) -> None:
    """The duct is left out of the objects (its pixels carry no object label), not out of the cloud the gripper's
    collision check uses."""
    cloud = build_scene_cloud(capture)
    T = np.asarray(cloud.T_base_camera)

    def at_duct(P: np.ndarray) -> np.ndarray:
        Q = P @ T[:3, :3].T + T[:3, 3]
        return (np.abs(Q[..., 0]) < 0.3) & (Q[..., 1] > 0.26) & (Q[..., 1] < 0.31) & (Q[..., 2] > 0.12) & (
            Q[..., 2] < 0.18)

    assert at_duct(np.asarray(cloud.points)).sum() > 50
    img = np.nan_to_num(np.asarray(cloud.points_image, float), nan=-10.0)
    duct_px = at_duct(img)
    assert duct_px.sum() > 200
    assert (cloud.labels[duct_px] == -1).all()
