"""RGB-D capture → Open3D images and coloured point clouds (camera or base frame), downsampling, normals, crop.

Open3D conventions made explicit here (its defaults are surprising):

- ``RGBDImage.create_from_color_and_depth`` converts colour to intensity unless ``convert_rgb_to_intensity=False``
  and zeroes depth beyond ``depth_trunc`` (3 m by default). gflab always passes both: colour is kept, and the
  truncation is the caller's ``depth_trunc`` (default :data:`DEFAULT_DEPTH_TRUNC`).
- The capture's depth is already float32 metres, so it goes in with ``depth_scale=1``.
- ``PointCloud.create_from_rgbd_image`` emits one point per pixel with ``0 < depth <= depth_trunc`` in row-major
  order; :func:`valid_pixel_mask` reproduces that mask so each point keeps its pixel.

All points are metres; the camera frame is OpenCV's (x right, y down, z forward).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np

from gflab.types import Capture

if TYPE_CHECKING:  # pragma: no cover
    import open3d as o3d

DEFAULT_DEPTH_TRUNC = 3.0
"""Depth beyond this many metres is ignored (Open3D's ``depth_trunc``); tabletop scenes are well within it."""

Frame = Literal["camera", "base"]


def valid_pixel_mask(depth: np.ndarray, depth_trunc: float = DEFAULT_DEPTH_TRUNC) -> np.ndarray:
    """H×W bool: pixels Open3D turns into points (finite, ``0 < depth <= depth_trunc``, compared in float64 as
    Open3D does: a float32 depth of 0.6 is 0.60000002 > 0.6)."""
    d = np.asarray(depth, np.float32).astype(np.float64)
    with np.errstate(invalid="ignore"):
        return np.isfinite(d) & (d > 0) & (d <= float(depth_trunc))


def o3d_intrinsics(capture: Capture) -> "o3d.camera.PinholeCameraIntrinsic":
    """The capture's pinhole model as Open3D's ``PinholeCameraIntrinsic``."""
    import open3d as o3d

    K = capture.intrinsics
    return o3d.camera.PinholeCameraIntrinsic(int(K.width), int(K.height), float(K.fx), float(K.fy),
                                             float(K.cx), float(K.cy))


def capture_to_rgbd(capture: Capture, depth_trunc: float = DEFAULT_DEPTH_TRUNC) -> "o3d.geometry.RGBDImage":
    """Open3D ``RGBDImage`` of a capture: colour kept (``convert_rgb_to_intensity=False``), depth in metres
    (``depth_scale=1``), truncated at ``depth_trunc`` metres."""
    import open3d as o3d

    color = o3d.geometry.Image(np.ascontiguousarray(capture.color, dtype=np.uint8))
    d = np.asarray(capture.depth, np.float32)
    d = np.where(np.isfinite(d), d, 0.0).astype(np.float32)
    depth = o3d.geometry.Image(np.ascontiguousarray(d))
    return o3d.geometry.RGBDImage.create_from_color_and_depth(
        color, depth, depth_scale=1.0, depth_trunc=float(depth_trunc), convert_rgb_to_intensity=False)


def capture_to_pointcloud(capture: Capture, depth_trunc: float = DEFAULT_DEPTH_TRUNC, frame: Frame = "camera"
                          ) -> "o3d.geometry.PointCloud":
    """Coloured point cloud of every valid pixel (row-major order of :func:`valid_pixel_mask`).

    Args:
        capture: the RGB-D capture.
        depth_trunc: maximum depth kept, metres.
        frame: ``"camera"`` (OpenCV camera frame) or ``"base"`` (needs ``capture.T_base_camera``).

    Returns:
        ``open3d.geometry.PointCloud`` with points (metres) and colours (RGB in [0, 1]).
    """
    pcd = _rgbd_pointcloud(capture, depth_trunc)
    if frame == "base":
        if capture.T_base_camera is None:
            raise ValueError("frame='base' needs a capture with T_base_camera")
        pcd.transform(np.asarray(capture.T_base_camera, float))
    elif frame != "camera":
        raise ValueError(f"frame must be 'camera' or 'base', got {frame!r}")
    return pcd


def _rgbd_pointcloud(capture: Capture, depth_trunc: float) -> "o3d.geometry.PointCloud":
    import open3d as o3d

    rgbd = capture_to_rgbd(capture, depth_trunc)
    return o3d.geometry.PointCloud.create_from_rgbd_image(rgbd, o3d_intrinsics(capture))


def pixel_pointcloud(capture: Capture, depth_trunc: float = DEFAULT_DEPTH_TRUNC
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full-resolution camera-frame points with their pixels, computed by Open3D.

    Returns:
        points (N, 3) float64 metres (camera frame), colors (N, 3) float64 in [0, 1], pixels (N, 2) int64 of
        (v, u) = (row, col), one per valid pixel in row-major order.
    """
    pcd = _rgbd_pointcloud(capture, depth_trunc)
    pts = np.asarray(pcd.points)
    cols = np.asarray(pcd.colors)
    mask = valid_pixel_mask(capture.depth, depth_trunc)
    v, u = np.nonzero(mask)
    if len(v) != len(pts):  # Open3D's validity rule changed: fall back to plain deprojection
        K = capture.intrinsics
        pts = K.deproject(u, v, capture.depth[v, u].astype(np.float64))
        cols = capture.color[v, u].astype(np.float64) / 255.0
    return pts, cols, np.stack([v, u], axis=1).astype(np.int64)


def points_image(capture: Capture, depth_trunc: float = DEFAULT_DEPTH_TRUNC) -> np.ndarray:
    """H×W×3 float32 camera-frame point of every pixel (metres); NaN where depth is invalid or truncated."""
    K = capture.intrinsics
    H, W = capture.shape
    mask = valid_pixel_mask(capture.depth, depth_trunc)
    vv, uu = np.mgrid[0:H, 0:W]
    P = K.deproject(uu, vv, capture.depth.astype(np.float64)).astype(np.float32)
    P[~mask] = np.nan
    return P


def to_open3d(points: np.ndarray, colors: np.ndarray | None = None, normals: np.ndarray | None = None
              ) -> "o3d.geometry.PointCloud":
    """An Open3D point cloud from numpy arrays ((N, 3) points, optional (N, 3) colours in [0, 1] and normals)."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64).reshape(-1, 3)))
    if colors is not None and len(colors):
        pcd.colors = o3d.utility.Vector3dVector(np.asarray(colors, np.float64).reshape(-1, 3))
    if normals is not None and len(normals):
        pcd.normals = o3d.utility.Vector3dVector(np.asarray(normals, np.float64).reshape(-1, 3))
    return pcd


def voxel_downsample(pcd: "o3d.geometry.PointCloud", voxel_size: float) -> "o3d.geometry.PointCloud":
    """Open3D voxel-grid downsampling (one averaged point, colour and normal per occupied voxel of ``voxel_size`` m)."""
    if voxel_size <= 0:
        return pcd
    return pcd.voxel_down_sample(float(voxel_size))


def estimate_normals(pcd: "o3d.geometry.PointCloud", radius: float = 0.015, max_nn: int = 30,
                     camera_location: np.ndarray | None = None) -> "o3d.geometry.PointCloud":
    """Estimate normals in place (hybrid KD-tree search of ``radius`` m / ``max_nn`` neighbours), oriented
    towards ``camera_location`` (the frame origin when None, i.e. the camera in the camera frame). Returns ``pcd``."""
    import open3d as o3d

    if len(pcd.points) == 0:
        return pcd
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=float(radius), max_nn=int(max_nn)))
    loc = np.zeros(3) if camera_location is None else np.asarray(camera_location, float).reshape(3)
    pcd.orient_normals_towards_camera_location(loc)
    return pcd


def crop_indices(points: np.ndarray, min_bound: np.ndarray, max_bound: np.ndarray) -> np.ndarray:
    """Indices of the points (N, 3) inside an axis-aligned box [min_bound, max_bound] (metres, the points' frame),
    computed with Open3D's ``AxisAlignedBoundingBox.get_point_indices_within_bounding_box``."""
    import open3d as o3d

    box = o3d.geometry.AxisAlignedBoundingBox(np.asarray(min_bound, float).reshape(3, 1),
                                              np.asarray(max_bound, float).reshape(3, 1))
    idx = box.get_point_indices_within_bounding_box(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    return np.sort(np.asarray(idx, dtype=np.int64))


def crop_workspace(pcd: "o3d.geometry.PointCloud", min_bound: np.ndarray, max_bound: np.ndarray
                   ) -> "o3d.geometry.PointCloud":
    """Open3D crop of a point cloud to an axis-aligned workspace box (metres, the cloud's frame)."""
    import open3d as o3d

    box = o3d.geometry.AxisAlignedBoundingBox(np.asarray(min_bound, float).reshape(3, 1),
                                              np.asarray(max_bound, float).reshape(3, 1))
    return pcd.crop(box)


