"""Lifting an image grasp (:class:`Grasp2D`) to a 6-DoF parallel-jaw grasp (:class:`GraspPose`).

Rules (all in the camera frame, metres; ``n`` = table normal towards the camera, heights = ``n·p + d``):

1. **Depth**: the median depth of the valid pixels within ``window_px`` of the grasp centre that belong to the
   object under the centre (the label image of the :class:`SceneCloud`: the centre pixel's cluster, else the most
   frequent cluster in the window; all valid pixels when there is no label). ``p_s`` = the centre pixel
   deprojected at that depth (the visible surface under the grasp centre); ``depth_m`` = that depth.
2. **Approach** (tcp z): ``-n``, straight into the table. Without a plane: the camera ray through the centre.
3. **Closing axis** (tcp x): the two jaw endpoints of the image grasp are deprojected onto the plane parallel to
   the table through ``p_s`` (ray-plane intersection; without a table plane: at the constant camera depth of
   ``p_s``); x is their difference projected orthogonally to the approach, oriented like the image angle
   (from ``jaw_endpoints()[0]`` to ``[1]``). y = z × x.
4. **Width** ``width_m``: the distance between the deprojected jaw endpoints orthogonal to the approach.
5. **Grasp depth**: the local top ``h_top`` is the 90th percentile of the heights of those object pixels, raised to the 95th percentile of the cloud points in a vertical column of radius ``COLUMN_RADIUS_M`` around the grasp (oblique views see the sides of tall objects); the tcp
   (the middle of the finger pads) goes ``min(h_top / 2, pad_length / 2)`` below it, but no lower than
   ``max(min_tcp_height, pad_length / 2 + table_clearance)`` above the table (1 cm and 2.5 cm with the
   defaults: the pad tips stay 5 mm above the table), straight below ``p_s`` along the approach.
   Without a plane: ``pad_length / 2`` beyond ``p_s`` along the camera ray.
6. **Rejection** (:func:`lift_grasp` returns None, :func:`try_lift_grasp` says why): the centre outside the image,
   no valid depth near the centre, a local top less than ``min_object_height`` above the table (the grasp is on
   the table, not on an object), or a width above the gripper's stroke.
7. **Frames**: ``T_camera_tcp``; ``T_base_tcp = T_base_camera @ T_camera_tcp`` when the capture has
   ``T_base_camera``, otherwise ``T_base_tcp = T_camera_tcp`` (identity mounting placeholder; the pipeline
   replaces it with the virtual mounting of :mod:`gflab.robot.mounting`).

The gripper's stroke and pad length come from the robot declaration (:func:`gflab.robot.spec.robot_spec`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np

from gflab.geometry import make_T
from gflab.types import CameraIntrinsics, Capture, Grasp2D, GraspPose

if TYPE_CHECKING:  # pragma: no cover
    from gflab.pointcloud.plane import TablePlane
    from gflab.pointcloud.scene import SceneCloud

def gripper_stroke() -> float:
    """Max jaw opening of the robot declaration's gripper, metres."""
    from gflab.robot.spec import robot_spec

    return float(robot_spec().gripper.stroke_m)


def pad_length() -> float:
    """Finger pad length along the approach of the robot declaration's gripper, metres."""
    from gflab.robot.spec import robot_spec

    return robot_spec().gripper.pad_length_m


def _object_pixels(capture: Capture, cloud: "SceneCloud | None", iu: int, iv: int, r: int
                   ) -> tuple[np.ndarray, np.ndarray, int]:
    """(rows, cols) of the valid object pixels in the window and the chosen label (-1 = none)."""
    H, W = capture.shape
    v0, v1, u0, u1 = max(iv - r, 0), min(iv + r + 1, H), max(iu - r, 0), min(iu + r + 1, W)
    d = capture.depth[v0:v1, u0:u1]
    valid = np.isfinite(d) & (d > 0)
    if cloud is not None:
        valid &= np.all(np.isfinite(cloud.points_image[v0:v1, u0:u1]), axis=-1)
    label = -1
    if cloud is not None and cloud.labels is not None:
        lab = cloud.labels[v0:v1, u0:u1]
        label = int(cloud.labels[iv, iu])
        if label < 0:
            cand = lab[valid & (lab >= 0)]
            if len(cand):
                ids, counts = np.unique(cand, return_counts=True)
                label = int(ids[np.argmax(counts)])
        if label >= 0:
            valid &= lab == label
    rows, cols = np.nonzero(valid)
    return rows + v0, cols + u0, label


def _ray(K: CameraIntrinsics, uv: np.ndarray) -> np.ndarray:
    uv = np.asarray(uv, float)
    return np.stack([(uv[..., 0] - K.cx) / K.fx, (uv[..., 1] - K.cy) / K.fy, np.ones(uv.shape[:-1])], axis=-1)


def try_lift_grasp(grasp: Grasp2D, capture: Capture, cloud: "SceneCloud | None" = None, *,
                   stroke: float | None = None, pad_len: float | None = None, window_px: int = 5,
                   table_clearance: float = 0.005, min_tcp_height: float = 0.01, min_object_height: float = 0.005,
                   use_plane: bool = True) -> tuple[GraspPose | None, str]:
    """Lift one grasp; returns (pose, "ok") or (None, reason). See the module docstring for the rules.

    Args:
        grasp: image grasp in the capture's original pixels.
        capture: the capture it was detected in.
        cloud: the scene (label image, per-pixel points, table plane); None → camera-ray fallback.
        stroke: max opening, metres (default :func:`gripper_stroke`).
        pad_len: finger pad length along the approach, metres (default :func:`pad_length`).
        window_px: half-size of the depth window around the centre, pixels.
        table_clearance: pad tips stay at least this far above the table, metres.
        min_tcp_height: the tcp stays at least this far above the table, metres.
        min_object_height: reject grasps whose local top is lower than this above the table, metres.
        use_plane: use the table plane when the cloud has one (False forces the camera-ray fallback).
    """
    K = capture.intrinsics
    H, W = capture.shape
    stroke = gripper_stroke() if stroke is None else float(stroke)
    pad_len = pad_length() if pad_len is None else float(pad_len)
    u, v = grasp.center
    iu, iv = int(round(u)), int(round(v))
    if not (0 <= iu < W and 0 <= iv < H):
        return None, f"grasp centre ({u:.1f}, {v:.1f}) lies outside the {W}×{H} image"
    rows, cols, label = _object_pixels(capture, cloud, iu, iv, int(window_px))
    if len(rows) == 0:
        return None, f"no valid depth within {window_px} px of the grasp centre ({u:.1f}, {v:.1f})"
    z = float(np.median(capture.depth[rows, cols]))
    p_s = K.deproject(u, v, z)
    ends = grasp.jaw_endpoints()
    plane = cloud.plane if (cloud is not None and use_plane) else None

    if plane is not None:
        n, d = np.asarray(plane.normal, float), float(plane.offset)
        approach = -n
        pts = cloud.points_image[rows, cols].astype(np.float64)
        h_top = float(np.percentile(pts @ n + d, 90))
        h_s0 = float(p_s @ n + d)
        if h_top >= min_object_height and cloud.points is not None and len(cloud.points):
            # oblique views see the side of tall objects: the top the fingers must clear is the highest surface in a
            # vertical column around the grasp centre (all cloud points within COLUMN_RADIUS_M of it, along the
            # table plane), not just the pixels near the centre
            allp = np.asarray(cloud.points, np.float64)
            hs = allp @ n + d
            foot = allp - hs[:, None] * n[None, :]
            col = np.linalg.norm(foot - (p_s - h_s0 * n)[None, :], axis=1) < COLUMN_RADIUS_M
            col &= hs > min_object_height
            if int(col.sum()) >= 5:
                h_top = max(h_top, float(np.percentile(hs[col], 95)))
        if h_top < min_object_height:
            return None, (f"grasp at ({u:.1f}, {v:.1f}) is on the table, not on an object (local top "
                          f"{h_top * 1000:.1f} mm above the table)")
        h_s = float(p_s @ n + d)
        rays = _ray(K, ends)
        nd = rays @ n
        if np.all(np.abs(nd) > 1e-6):
            P = rays * ((h_s - d) / nd)[:, None]  # jaw endpoints on the plane parallel to the table through p_s
        else:
            P = rays * z
        h_tcp = max(h_top - min(h_top / 2.0, pad_len / 2.0), min_tcp_height, pad_len / 2.0 + table_clearance)
        p_tcp = p_s - (h_s - h_tcp) * n
    else:
        approach = p_s / np.linalg.norm(p_s)
        P = _ray(K, ends) * z
        p_tcp = p_s + approach * (pad_len / 2.0)

    dx = P[1] - P[0]
    dx = dx - (dx @ approach) * approach
    width = float(np.linalg.norm(dx))
    if width < 1e-9:
        return None, "grasp width is zero"
    if width > stroke:
        return None, (f"grasp needs a {width * 1000:.1f} mm opening, more than the gripper's "
                      f"{stroke * 1000:.1f} mm stroke")
    x = dx / width
    y = np.cross(approach, x)
    R = np.stack([x, y, approach], axis=1)
    T_camera_tcp = make_T(R, p_tcp)
    T_base_tcp = (np.asarray(capture.T_base_camera, float) @ T_camera_tcp if capture.T_base_camera is not None
                  else T_camera_tcp.copy())
    return GraspPose(T_base_tcp, width, float(grasp.quality), grasp, T_camera_tcp, z), "ok"


COLUMN_RADIUS_M = 0.015
"""Radius of the vertical column (along the table plane) whose highest points set the local top of a grasp."""


def lift_grasp(grasp: Grasp2D, capture: Capture, cloud: "SceneCloud | None" = None, **kwargs) -> GraspPose | None:
    """Lift one image grasp to a 6-DoF :class:`GraspPose`, or None when it is rejected (see the module rules;
    :func:`try_lift_grasp` gives the reason). ``kwargs`` as :func:`try_lift_grasp`."""
    return try_lift_grasp(grasp, capture, cloud, **kwargs)[0]


def lift_grasps(grasps: Sequence[Grasp2D], capture: Capture, cloud: "SceneCloud | None" = None, **kwargs
                ) -> list[GraspPose]:
    """Lift many grasps, dropping the rejected ones (order kept)."""
    out = []
    for g in grasps:
        pose = lift_grasp(g, capture, cloud, **kwargs)
        if pose is not None:
            out.append(pose)
    return out


def grasp_surface_point(pose: GraspPose, intrinsics: CameraIntrinsics) -> np.ndarray:
    """(3,) camera-frame surface point under the grasp centre: ``grasp2d.center`` deprojected at ``depth_m``."""
    u, v = pose.grasp2d.center
    return intrinsics.deproject(u, v, pose.depth_m)


def grasp_heights_above_table(poses: Sequence[GraspPose], plane: "TablePlane",
                              intrinsics: CameraIntrinsics | None = None) -> np.ndarray:
    """Heights (N,) in metres above a camera-frame table plane (e.g. ``SceneCloud.plane``).

    With ``intrinsics``: the height of each grasp's surface point (:func:`grasp_surface_point`) — the 3-D centre
    of the image grasp, which is ≈ 0 for a grasp on the table or the tote floor. Without: the height of each tcp
    origin (``T_camera_tcp``), which the lifting rules keep ≥ ``min_tcp_height`` by construction.
    """
    if intrinsics is not None:
        pts = np.array([grasp_surface_point(p, intrinsics) for p in poses]).reshape(-1, 3)
    else:
        pts = np.array([p.T_camera_tcp[:3, 3] for p in poses]).reshape(-1, 3)
    return plane.height(pts) if len(pts) else np.zeros(0)


def pose_to_dict(pose: GraspPose, rank: int, has_base: bool = True) -> dict:
    """JSON-ready record of a lifted grasp (the ``gflab detect`` schema): rank, quality, pixel [u, v], angle_rad,
    width_px, width_m, and ``T_base_tcp`` (when ``has_base``) or ``T_camera_tcp`` as a 4×4 nested list."""
    g = pose.grasp2d
    rec = {"rank": int(rank), "quality": float(pose.quality), "pixel": [float(g.center[0]), float(g.center[1])],
           "angle_rad": float(g.angle), "width_px": float(g.width), "width_m": float(pose.width_m)}
    if has_base:
        rec["T_base_tcp"] = np.asarray(pose.T_base_tcp, float).tolist()
    else:
        rec["T_camera_tcp"] = np.asarray(pose.T_camera_tcp, float).tolist()
    return rec


