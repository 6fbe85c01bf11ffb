"""One call from a capture to the scene's geometry: cloud, normals, table plane, object clusters, label image.

:func:`build_scene_cloud` chains (all through Open3D):

1. RGB-D → coloured point cloud (colour kept, depth truncated at ``depth_trunc``), one point per valid pixel;
2. optional workspace crop (axis-aligned box in the camera or base frame);
3. voxel downsampling (``voxel_size``) and normals (oriented towards the camera);
4. the support plane: RANSAC planes (refined by least squares, normal towards the camera), up to three found one
   after another, and of those the one the most objects stand on (:func:`gflab.pointcloud.plane.segment_support_plane`:
   a small table in a room, not the floor around it);
5. DBSCAN object clusters in a height band above the table (see :mod:`gflab.pointcloud.clusters`), less those that
   hang above the table instead of standing on it (a duct or a shelf on the wall behind it,
   :mod:`gflab.pointcloud.hanging`);
6. the per-pixel object label image (cluster id or -1).

Everything is computed in the camera frame; base-frame views use ``T_base_camera`` when the capture has one.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING, Literal

import numpy as np

from gflab.pointcloud.clusters import ObjectCluster
from gflab.pointcloud.plane import TablePlane
from gflab.types import Capture

if TYPE_CHECKING:  # pragma: no cover
    import open3d as o3d


@dataclass(frozen=True)
class SceneCloudConfig:
    """Parameters of :func:`build_scene_cloud` (metres unless stated).

    Attributes:
        depth_trunc: ignore depth beyond this (Open3D ``depth_trunc``).
        workspace_min, workspace_max: optional axis-aligned crop box (3,) in ``workspace_frame``.
        workspace_frame: ``"camera"`` or ``"base"`` (the latter needs ``T_base_camera``; otherwise ignored).
        voxel_size: voxel downsampling size.
        normal_radius, normal_max_nn: normal estimation neighbourhood.
        plane_distance: RANSAC inlier threshold; plane_iterations: RANSAC iterations; seed: Open3D random seed.
        min_height, max_height: object height band above the table.
        dbscan_eps, dbscan_min_points, min_cluster_points: clustering (see :func:`cluster_objects`).
        table_margin: grow the table hull by this much when selecting object points.
        label_radius: pixel-to-cluster assignment distance for the label image.
        split_touching: split touching objects at concave folds (:func:`gflab.pointcloud.clusters.split_concave`).
        drop_hanging: leave clusters that hang above the table out of the objects
            (:func:`gflab.pointcloud.hanging.standing_clusters`).
        drop_rims: with ``drop_hanging``, leave the rims of container walls out too
            (:func:`gflab.pointcloud.hanging.is_wall_rim`).
    """

    depth_trunc: float = 3.0
    workspace_min: tuple[float, float, float] | None = None
    workspace_max: tuple[float, float, float] | None = None
    workspace_frame: Literal["camera", "base"] = "camera"
    voxel_size: float = 0.005
    normal_radius: float = 0.015
    normal_max_nn: int = 30
    plane_distance: float = 0.01
    plane_iterations: int = 1000
    seed: int = 0
    min_height: float = 0.01
    max_height: float = 0.40
    dbscan_eps: float = 0.01
    dbscan_min_points: int = 10
    min_cluster_points: int = 50
    table_margin: float = 0.0
    label_radius: float = 0.01
    split_touching: bool = True
    drop_hanging: bool = True
    drop_rims: bool = True


@dataclass(frozen=True, eq=False)
class SceneCloud:
    """The geometry of one capture (camera frame; ``*_base`` views when ``T_base_camera`` is known).

    Attributes:
        points: (N, 3) voxel-downsampled points, camera frame, metres.
        colors: (N, 3) RGB in [0, 1].
        normals: (N, 3) unit normals oriented towards the camera.
        plane: the table plane (camera frame), or None if none was found.
        clusters: objects above the table, largest first (ids = positions).
        labels: H×W int32 cluster id per pixel, -1 for table, background and invalid pixels.
        points_image: H×W×3 float32 camera-frame point per pixel (NaN invalid/truncated/cropped), full resolution.
        T_base_camera: 4×4 camera pose in the base frame, or None.
        config: the parameters used.
        walls: index arrays into ``points`` of the container walls the clustering left out of the objects, largest
            first (:func:`gflab.pointcloud.clusters.cluster_objects_and_walls`); None when not known (no table).
    """

    points: np.ndarray
    colors: np.ndarray
    normals: np.ndarray
    plane: TablePlane | None
    clusters: list[ObjectCluster]
    labels: np.ndarray
    points_image: np.ndarray
    T_base_camera: np.ndarray | None = None
    config: SceneCloudConfig = field(default_factory=SceneCloudConfig)
    walls: tuple[np.ndarray, ...] | None = None


    @property
    def plane_base(self) -> TablePlane | None:
        """The table plane in the base frame (requires ``T_base_camera``)."""
        if self.T_base_camera is None:
            raise ValueError("this scene has no T_base_camera")
        return None if self.plane is None else self.plane.transformed(self.T_base_camera)


    def to_open3d(self, frame: Literal["camera", "base"] = "camera") -> "o3d.geometry.PointCloud":
        """The downsampled cloud as an Open3D point cloud (with colours and normals) in the given frame."""
        from gflab.pointcloud.convert import to_open3d

        pcd = to_open3d(self.points, self.colors, self.normals)
        if frame == "base":
            if self.T_base_camera is None:
                raise ValueError("this scene has no T_base_camera")
            pcd.transform(self.T_base_camera)
        return pcd


def build_scene_cloud(capture: Capture, config: SceneCloudConfig | None = None, **overrides) -> SceneCloud:
    """Capture → :class:`SceneCloud` (see the module docstring for the steps).

    Args:
        capture: the RGB-D capture.
        config: parameters (default :class:`SceneCloudConfig`); keyword ``overrides`` replace single fields,
            e.g. ``build_scene_cloud(cap, voxel_size=0.004)``.
    """
    from gflab.geometry import transform_points
    from gflab.pointcloud.clusters import cluster_objects_and_walls, label_image
    from gflab.pointcloud.convert import crop_indices, estimate_normals, pixel_pointcloud, to_open3d, voxel_downsample
    from gflab.pointcloud.plane import segment_support_plane

    cfg = config or SceneCloudConfig()
    if overrides:
        names = {f.name for f in fields(SceneCloudConfig)}
        bad = set(overrides) - names
        if bad:
            raise TypeError(f"unknown SceneCloudConfig fields: {sorted(bad)}")
        cfg = replace(cfg, **overrides)
    T_bc = None if capture.T_base_camera is None else np.asarray(capture.T_base_camera, float)
    H, W = capture.shape

    pts, cols, pix = pixel_pointcloud(capture, cfg.depth_trunc)
    if cfg.workspace_min is not None and cfg.workspace_max is not None:
        if cfg.workspace_frame == "base" and T_bc is not None:
            keep = crop_indices(transform_points(T_bc, pts), cfg.workspace_min, cfg.workspace_max)
        else:
            keep = crop_indices(pts, cfg.workspace_min, cfg.workspace_max)
        pts, cols, pix = pts[keep], cols[keep], pix[keep]
    P_img = np.full((H, W, 3), np.nan, np.float32)
    P_img[pix[:, 0], pix[:, 1]] = pts

    pcd = voxel_downsample(to_open3d(pts, cols), cfg.voxel_size)
    estimate_normals(pcd, cfg.normal_radius, cfg.normal_max_nn)
    points = np.asarray(pcd.points).copy()
    colors = np.asarray(pcd.colors).copy()
    normals = np.asarray(pcd.normals).copy() if pcd.has_normals() else np.zeros_like(points)

    plane, _ = segment_support_plane(points, cfg.plane_distance, cfg.plane_iterations, seed=cfg.seed,
                                     min_height=cfg.min_height, max_height=cfg.max_height,
                                     min_points=cfg.min_cluster_points)
    labels = np.full((H, W), -1, np.int32)
    clusters: list[ObjectCluster] = []
    walls = None
    if plane is not None:
        clusters, walls = cluster_objects_and_walls(points, plane, cfg.dbscan_eps, cfg.dbscan_min_points,
                                                    cfg.min_cluster_points, cfg.min_height, cfg.max_height,
                                                    cfg.table_margin, normals=normals if cfg.split_touching else None)
        if cfg.drop_hanging:
            from gflab.pointcloud.hanging import standing_clusters

            clusters = standing_clusters(clusters, plane, capture.intrinsics, P_img, rims=cfg.drop_rims)
        labels, clusters = label_image(P_img, plane, clusters, cfg.label_radius, cfg.min_height, cfg.max_height,
                                       cfg.table_margin)
    return SceneCloud(points, colors, normals, plane, clusters, labels, P_img, T_bc, cfg,
                      None if walls is None else tuple(walls))
