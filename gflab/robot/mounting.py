"""Virtual robot mounting for captures without a calibrated ``T_base_camera``.

The rule (documented in the README/DESIGN as gflab's convention):

* the robot base stands **on the detected table plane**: its origin lies in the plane and its z axis is
  the table normal, oriented towards the camera's side of the table (up);
* the base stands **beyond the objects as seen from the camera** – along the image's "up" direction
  (``-y`` of the OpenCV camera frame) projected onto the table, or along ``camera_up_hint`` when given –
  so an oblique camera looks at the robot from across the table and does not see it from behind;
* its x axis **faces the objects**: it points from the base origin to the objects' centre projected on
  the table, at the robot's ``ReachModel.mount_distance_m`` (0.30 m for the RM65-B, the middle of its top-down
  reach band, 0.20–0.42 m from the base axis with the 13 cm tool);
* :func:`place_virtual_robot` searches the side it stands on: first beyond the objects along the image's up
  direction (the usual far side of a table seen by a camera), then turning in 30° steps both ways around the grasp;
  the first position with :data:`BASE_CLEARANCE_M` of free table around the base axis (no object point closer) is
  used, else the one with the most clearance.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gflab.errors import NoGraspError, PlanningError
from gflab.geometry import inv_T, make_T, transform_points
from gflab.robot.spec import robot_spec

if TYPE_CHECKING:  # pragma: no cover
    from gflab.pointcloud.scene import SceneCloud

#: Horizontal distance from the base axis to the objects' centre, metres (the default robot's).
MOUNT_DISTANCE_M = robot_spec().reach.mount_distance_m
#: Horizontal clearance between the virtual robot's base axis and any object point, metres (the base is ~0.1 m wide).
BASE_CLEARANCE_M = 0.13


def virtual_mounting(
    table_normal_cam: np.ndarray,
    table_point_cam: np.ndarray,
    objects_center_cam: np.ndarray,
    camera_up_hint: np.ndarray | None = None,
    distance_m: float = MOUNT_DISTANCE_M,
) -> np.ndarray:
    """``T_base_camera`` (4×4) of a virtual robot mounting, all inputs in the camera frame (metres).

    Args:
        table_normal_cam: (3,) normal of the table plane (either sign; it is turned to face the camera).
        table_point_cam: (3,) any point on the table plane.
        objects_center_cam: (3,) centre of the objects to grasp (need not lie on the plane).
        camera_up_hint: (3,) direction, in the camera frame, from the objects towards where the robot should
            stand (projected onto the table); default ``(0, -1, 0)``, the image's up direction.
        distance_m: horizontal distance between the base axis and the objects' centre.

    Raises:
        PlanningError (reason "reach"): degenerate inputs (zero normal, hint along the normal).
    """
    n = np.asarray(table_normal_cam, float).reshape(3)
    p0 = np.asarray(table_point_cam, float).reshape(3)
    c = np.asarray(objects_center_cam, float).reshape(3)
    if not (np.all(np.isfinite(n)) and np.all(np.isfinite(p0)) and np.all(np.isfinite(c))):
        raise PlanningError("virtual mounting: non-finite table plane or objects centre", reason="reach")
    nn = float(np.linalg.norm(n))
    if nn < 1e-9:
        raise PlanningError("virtual mounting: the table normal is zero", reason="reach")
    n = n / nn
    if float(n @ (np.zeros(3) - p0)) < 0.0:  # the camera (origin) must be on the +n side
        n = -n
    c_plane = c - float(n @ (c - p0)) * n
    hint = np.array([0.0, -1.0, 0.0]) if camera_up_hint is None else np.asarray(camera_up_hint, float).reshape(3)
    u = hint - float(hint @ n) * n
    if np.linalg.norm(u) < 1e-6:
        # camera looking along the hint: fall back to the direction away from the camera on the plane
        u = c_plane - float(c_plane @ n) * n
        if np.linalg.norm(u) < 1e-6:
            raise PlanningError("virtual mounting: camera_up_hint is parallel to the table normal", reason="reach")
    u /= np.linalg.norm(u)
    p_base = c_plane + distance_m * u
    x = -u  # facing the objects
    y = np.cross(n, x)
    T_camera_base = make_T(np.stack([x, y, n], axis=1), p_base)
    return inv_T(T_camera_base)


def virtual_placements(cloud: "SceneCloud", target_camera: np.ndarray, max_count: int = 4) -> list[np.ndarray]:
    """Up to ``max_count`` distinct virtual mountings for a grasp at ``target_camera``, best first: the one of
    :func:`place_virtual_robot`, then the other free sides and the robot's reach band's nearer and farther distances
    (tried when planning fails from the first one, before the candidate is dropped)."""
    r = robot_spec().reach
    lo, hi = r.top_down_band_m
    dists = [r.mount_distance_m, (lo + r.mount_distance_m) / 2, (hi + r.mount_distance_m) / 2]
    out: list[np.ndarray] = []
    for k, dist in enumerate(dists):
        for T in _side_search(cloud, target_camera, dist, all_free=k == 0):
            if all(np.linalg.norm(inv_T(T)[:3, 3] - inv_T(U)[:3, 3]) > 0.03 for U in out):
                out.append(T)
            if len(out) >= max_count:
                return out
    return out


def _side_search(cloud: "SceneCloud", target_camera: np.ndarray, distance_m: float, all_free: bool = False
                 ) -> list[np.ndarray]:
    """The mountings of the side search in order (free ones only; all of them ranked by clearance when none is
    free). ``all_free``: every free side, else the first free one (or the clearest)."""
    if cloud.plane is None:
        raise NoGraspError("no table plane found: cannot place the virtual robot (give T_base_camera in camera.json)")
    target = np.asarray(target_camera, float).reshape(3)
    n = np.asarray(cloud.plane.normal, float)
    p0 = np.asarray(cloud.plane.origin, float)
    up = np.array([0.0, -1.0, 0.0])
    up = up - (up @ n) * n
    up /= np.linalg.norm(up)
    side = np.cross(n, up)
    pts = np.concatenate([np.asarray(c.points, float) for c in cloud.clusters]) if cloud.clusters else np.zeros((0, 3))
    free, ranked = [], []
    for k in (0, 1, -1, 2, -2, 3, -3, 4, -4, 5, -5, 6):
        a = np.radians(30.0 * k)
        T = virtual_mounting(n, p0, target, camera_up_hint=np.cos(a) * up + np.sin(a) * side, distance_m=distance_m)
        clear = float(np.min(np.hypot(*transform_points(T, pts)[:, :2].T))) if len(pts) else np.inf
        if clear >= BASE_CLEARANCE_M:
            free.append(T)
            if not all_free:
                break
        ranked.append((clear, T))
    if free:
        return free
    return [T for _, T in sorted(ranked, key=lambda ct: -ct[0])[:1]]


def place_virtual_robot(cloud: "SceneCloud", target_camera: np.ndarray, distance_m: float | None = None
                        ) -> np.ndarray:
    """Virtual ``T_base_camera`` (4×4) for a capture without one: the base on the table plane, ``target_camera``
    (3,) (the grasp's tcp position, camera frame, metres) at ``distance_m`` (default the robot's mount distance)
    from its axis, on the first free side of the table (see the module docstring).

    Raises:
        NoGraspError: the cloud has no table plane (there is nothing to stand the robot on).
    """
    distance_m = robot_spec().reach.mount_distance_m if distance_m is None else float(distance_m)
    return _side_search(cloud, target_camera, distance_m)[0]
