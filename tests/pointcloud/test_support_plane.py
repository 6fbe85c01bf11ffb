"""The support surface is the plane the objects stand on, not the largest plane in view
(gflab.pointcloud.plane.segment_support_plane through build_scene_cloud), on ray-cast scenes with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from gflab.geometry import make_T
from gflab.pointcloud import build_scene_cloud
from gflab.pointcloud.plane import segment_support_plane
from gflab.pointcloud.raycast import BoxSpec, box_table_capture, camera_pose
from gflab.types import CameraIntrinsics

K = CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
OBJECTS = [BoxSpec((0.06, 0.04, 0.08), (-0.12, 0.0), 0.3), BoxSpec((0.05, 0.05, 0.05), (0.0, 0.05), 0.0),
           BoxSpec((0.08, 0.03, 0.04), (0.12, -0.05), -0.4)]
FLOOR_Z = -0.72
FLOOR = ((4.0, 4.0, 0.05), make_T(p=(0.0, 0.0, FLOOR_Z - 0.025)))
TABLE_BODY = ((0.46, 0.36, 0.67 - 0.001), make_T(p=(0.0, 0.0, -0.05 - 0.335)))  # under the 5 cm top, to the floor


def _plane_height_in_base(cloud) -> float:
    """Base-frame z of the chosen plane under the camera's optical centre's foot (the plane is level here)."""
    pl = cloud.plane_base
    assert pl is not None
    assert abs(float(pl.normal[2])) > 0.99
    return float(-pl.offset / pl.normal[2])


def test_small_table_on_a_larger_floor() -> None:
    """A 50 × 40 cm table seen from 1.3 m: the floor around it is the largest plane, but the three boxes stand on
    the table, so the table is the support and the boxes are the objects."""
    cap = box_table_capture(OBJECTS, camera_pose((0.0, -1.0, 0.8), (0.0, 0.0, -0.15)), K, table_size=(0.5, 0.4),
                            furniture=[FLOOR, TABLE_BODY], depth_noise=0.001, seed=1)
    cloud = build_scene_cloud(cap)
    assert _plane_height_in_base(cloud) == pytest.approx(0.0, abs=0.01)
    assert len(cloud.clusters) == 3
    _, planes = segment_support_plane(cloud.points)
    T = np.asarray(cap.T_base_camera, float)
    first = planes[0][0].transformed(T)
    assert float(-first.offset / first.normal[2]) == pytest.approx(FLOOR_Z, abs=0.01)  # the largest: the floor
    assert planes[0][1] == 0  # nothing stands on the floor but the table (furniture, taller than the band)
    assert max(c for _, c in planes) == 3


@pytest.mark.slow
@pytest.mark.parametrize("seed", [994986821, 658339327])
def test_small_table_over_a_thick_far_floor(tmp_path, seed: int) -> None:
    """Dense scenes of the project's generator (development objects): a small table with 8-14 objects, the floor
    1.2-1.5 m from the stereo camera and so centimetres thick. RANSAC takes the floor in several slabs; they count as
    one surface and their own noise is no object, so the table is found and chosen. Before, three floor slabs used
    up the planes searched for, or a slab "supported" the noise of the others: "no object stands on the table"."""
    from gflab.bench.sim import _object_pool
    from gflab.capture import load_capture
    from gflab.data.synth.captures import make_capture_scene

    pool, split = _object_pool("test-dev")
    cap = load_capture(make_capture_scene(tmp_path / "scene", seed, split=split, pool=pool, kind="dense"))
    assert cap.scene["support"]["kind"] == "small table" and cap.scene["support"]["ground_z"] == pytest.approx(-0.7)
    cloud = build_scene_cloud(cap)
    assert _plane_height_in_base(cloud) == pytest.approx(0.0, abs=0.01)
    assert len(cloud.clusters) >= 5
    _, planes = segment_support_plane(cloud.points)
    T = np.asarray(cap.T_base_camera, float)
    heights = [float(-p.offset / p.normal[2]) for p in (pl.transformed(T) for pl, _ in planes)]
    floor = [(h, c) for (_, c), h in zip(planes, heights) if abs(h + 0.7) < 0.05]
    assert len(floor) >= 2 and all(c == 0 for _, c in floor), heights  # in slabs, with nothing on them


def test_floor_with_nothing_on_it_has_no_object() -> None:
    """Only a floor in view (a 5 cm slab under the camera at 1 m): one plane, no object on it."""
    cap = box_table_capture([], camera_pose((0.0, -0.6, 0.9), (0.0, 0.0, 0.0)), K, table_size=(4.0, 4.0), seed=2)
    cloud = build_scene_cloud(cap)
    assert _plane_height_in_base(cloud) == pytest.approx(0.0, abs=0.01)
    assert len(cloud.clusters) == 0


def test_table_seen_with_a_wall_behind_it() -> None:
    """A wall behind a narrow table fills the top of the view; the boxes stand on the table."""
    wall = ((2.0, 0.05, 1.5), make_T(p=(0.0, 0.33, 0.5)))
    cap = box_table_capture(OBJECTS, camera_pose((0.0, -0.55, 0.45), (0.0, 0.15, 0.1)), K, table_size=(1.0, 0.6),
                            furniture=[wall], depth_noise=0.001, seed=3)
    cloud = build_scene_cloud(cap)
    assert _plane_height_in_base(cloud) == pytest.approx(0.0, abs=0.01)
    assert len(cloud.clusters) == 3
    _, planes = segment_support_plane(cloud.points)
    largest = planes[0][0].transformed(np.asarray(cap.T_base_camera, float))
    assert abs(float(largest.normal[1])) > 0.99 and planes[0][1] == 0  # the wall: larger, nothing stands on it
