"""A box model of the parallel-jaw gripper, its collision check against the scene, and collision-aware ranking.

The model, in the tcp frame (z = approach, x = closing direction, origin between the pads at mid-height), is the
gripper of the robot declaration (:class:`gflab.robot.spec.GripperSpec`; the RM65-B's EG2-4C2-like gripper):

- two **fingers**: boxes of the pad's thickness (x) and width (y), inner faces at ``x = ±opening/2``, from the
  pad tips (``z = +pad_z/2``) back to the housing (``z = -palm_gap``) — the pads plus the finger links;
- the **palm** (housing): a box ``palm_size`` centred on the z axis, from ``z = -palm_gap`` back.

``opening = min(width_m + open_margin, stroke)``: the opening the planner commands and the simulator drives.

A grasp collides when more than ``max_points`` scene points (the downsampled :class:`SceneCloud` cloud, camera
frame) occupy the boxes, or when a box corner is below the table plane. With a table plane and a top-down approach a
point stands for the column below it down to the table (what stands on a table is supported from below — the same
assumption as the replay's height-map reconstruction, :mod:`gflab.pointcloud.reconstruct`), so it occupies a box when it lies
over the box's footprint and above its lowest face. Points strictly between the fingers (the object being grasped)
are in no box.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Sequence

import numpy as np

from gflab.geometry import inv_T, transform_points
from gflab.types import GraspPose

if TYPE_CHECKING:  # pragma: no cover
    from gflab.pointcloud.plane import TablePlane
    from gflab.robot.spec import GripperSpec
    from gflab.pointcloud.scene import SceneCloud


@dataclass(frozen=True)
class GripperModel:
    """Box geometry of the gripper (metres, tcp frame).

    Attributes:
        stroke: max opening between the pads.
        pad_size: (x thickness, y width, z length) of a finger pad.
        palm_size: (x, y, z) of the housing box.
        palm_gap: distance from the tcp back (−z) to the housing's face.
        open_margin: the jaw opens this much wider than the grasp width (both sides together).
    """

    stroke: float
    pad_size: tuple[float, float, float]
    palm_size: tuple[float, float, float]
    palm_gap: float
    open_margin: float

    @classmethod
    def from_spec(cls, g: "GripperSpec") -> "GripperModel":
        """The boxes of a gripper declaration."""
        return cls(stroke=float(g.stroke_m), pad_size=tuple(float(v) for v in g.pad_size_m),
                   palm_size=tuple(float(v) for v in g.housing_size_m), palm_gap=g.palm_gap_m,
                   open_margin=float(g.open_margin_m))

    @classmethod
    def default(cls) -> "GripperModel":
        """The gripper of the default robot (:func:`gflab.robot.spec.robot_spec`)."""
        from gflab.robot.spec import robot_spec

        return cls.from_spec(robot_spec().gripper)

    def opening(self, width_m: float) -> float:
        """Pad opening used for a grasp of ``width_m``: ``min(width_m + open_margin, stroke)`` (as the planner)."""
        return float(min(max(float(width_m), 0.0) + self.open_margin, self.stroke))

    def boxes(self, opening: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """name → (centre (3,), half extents (3,)) of the finger and palm boxes in the tcp frame."""
        tx, ty, tz = self.pad_size
        z0, z1 = -self.palm_gap, tz / 2.0
        half_f = np.array([tx / 2.0, ty / 2.0, (z1 - z0) / 2.0])
        zc = (z0 + z1) / 2.0
        px, py, pz = self.palm_size
        return {
            "finger_left": (np.array([-(opening / 2.0 + tx / 2.0), 0.0, zc]), half_f),
            "finger_right": (np.array([opening / 2.0 + tx / 2.0, 0.0, zc]), half_f.copy()),
            "palm": (np.array([0.0, 0.0, -self.palm_gap - pz / 2.0]), np.array([px / 2.0, py / 2.0, pz / 2.0])),
        }


@dataclass(frozen=True)
class CollisionReport:
    """Result of :func:`check_collision`.

    Attributes:
        free: no collision (points ≤ ``max_points`` and no table penetration).
        points_in_box: box name → number of scene points inside it.
        table_penetration: deepest box corner below the table, metres (0 when none or no plane).
        opening: pad opening checked, metres.
    """

    free: bool
    points_in_box: dict[str, int] = field(default_factory=dict)
    table_penetration: float = 0.0
    opening: float = 0.0

    @property
    def n_points(self) -> int:
        """Total scene points inside the gripper boxes."""
        return int(sum(self.points_in_box.values()))


def _corners(center: np.ndarray, half: np.ndarray) -> np.ndarray:
    s = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    return center + s * half


def points_in_boxes(P_tcp: np.ndarray, boxes: dict[str, tuple[np.ndarray, np.ndarray]], columns: bool) -> dict[str, int]:
    """Box name → number of points (tcp frame, (N, 3)) occupying it: inside it, or (``columns``: the tcp z axis
    points down into the table) over its footprint and above its lowest face."""
    out = {}
    for name, (c, h) in boxes.items():
        d = np.abs(P_tcp - c)
        if columns:
            inside = (d[:, 0] <= h[0]) & (d[:, 1] <= h[1]) & (P_tcp[:, 2] <= c[2] + h[2])
        else:
            inside = np.all(d <= h, axis=1)
        out[name] = int(np.count_nonzero(inside))
    return out


def check_collision(pose: GraspPose, points_camera: np.ndarray, plane: "TablePlane | None" = None,
                    gripper: GripperModel | None = None, max_points: int = 3, table_tolerance: float = 0.0
                    ) -> CollisionReport:
    """Collision check of the gripper at ``pose.T_camera_tcp`` (opened for ``pose.width_m``).

    Args:
        pose: the grasp.
        points_camera: (N, 3) scene points, camera frame (e.g. ``SceneCloud.points``).
        plane: the table plane in the camera frame (None: no table check).
        gripper: the model (default :meth:`GripperModel.default`).
        max_points: points tolerated inside the boxes (depth noise, flying pixels).
        table_tolerance: box corners may dip this far below the table, metres.
    """
    g = gripper or GripperModel.default()
    opening = g.opening(pose.width_m)
    T_tcp_camera = inv_T(np.asarray(pose.T_camera_tcp, float))
    P = transform_points(T_tcp_camera, np.asarray(points_camera, float).reshape(-1, 3))
    top_down = plane is not None and float(np.asarray(pose.T_camera_tcp)[:3, 2] @ -np.asarray(plane.normal)) > 0.996
    boxes = g.boxes(opening)
    counts = points_in_boxes(P, boxes, columns=top_down)
    depth = 0.0
    for c, h in boxes.values():
        if plane is not None:
            corners_cam = transform_points(np.asarray(pose.T_camera_tcp, float), _corners(c, h))
            depth = max(depth, float(-plane.height(corners_cam).min()))
    depth = max(depth, 0.0)
    free = sum(counts.values()) <= max_points and depth <= table_tolerance
    return CollisionReport(bool(free), counts, depth, opening)


def rank_grasps_with_reports(poses: Sequence[GraspPose], cloud: "SceneCloud", gripper: GripperModel | None = None,
                             max_points: int = 3) -> list[tuple[GraspPose, CollisionReport]]:
    """Like :func:`rank_grasps`, with each pose's :class:`CollisionReport`."""
    g = gripper or GripperModel.default()
    rep = [(p, check_collision(p, cloud.points, cloud.plane, g, max_points)) for p in poses]
    order = sorted(range(len(rep)), key=lambda i: (not rep[i][1].free, i))
    return [rep[i] for i in order]


def rank_grasps(poses: Sequence[GraspPose], cloud: "SceneCloud", gripper: GripperModel | None = None,
                max_points: int = 3) -> list[GraspPose]:
    """Re-rank grasps: collision-free ones first, each group in its incoming (quality) order.

    The first element is collision-free whenever any candidate is; use :func:`rank_grasps_with_reports` to see
    which ones are.
    """
    return [p for p, _ in rank_grasps_with_reports(poses, cloud, gripper, max_points)]


def collision_free(poses: Sequence[GraspPose], cloud: "SceneCloud", gripper: GripperModel | None = None,
                   max_points: int = 3) -> list[GraspPose]:
    """Only the collision-free grasps, in incoming order."""
    return [p for p, r in rank_grasps_with_reports(poses, cloud, gripper, max_points) if r.free]
