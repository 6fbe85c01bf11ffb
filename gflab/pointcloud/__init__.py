"""Point clouds of RGB-D captures (Open3D inside): conversion, crop, normals, table plane, object clusters.

``import gflab.pointcloud`` is light: Open3D is imported inside the functions that use it.

Main entry point: :func:`build_scene_cloud` (capture → :class:`SceneCloud` with the downsampled cloud, normals,
:class:`TablePlane`, :class:`ObjectCluster` list and the per-pixel object label image).
"""

from gflab.pointcloud.clusters import ObjectCluster, cluster_objects, label_image
from gflab.pointcloud.convert import (
    DEFAULT_DEPTH_TRUNC,
    capture_to_pointcloud,
    capture_to_rgbd,
    crop_workspace,
    estimate_normals,
    pixel_pointcloud,
    points_image,
    voxel_downsample,
)
from gflab.pointcloud.plane import TablePlane, segment_table_plane
from gflab.pointcloud.scene import SceneCloud, SceneCloudConfig, build_scene_cloud

__all__ = [
    "DEFAULT_DEPTH_TRUNC", "ObjectCluster", "SceneCloud", "SceneCloudConfig", "TablePlane", "build_scene_cloud",
    "capture_to_pointcloud", "capture_to_rgbd", "cluster_objects", "crop_workspace", "estimate_normals",
    "label_image", "pixel_pointcloud", "points_image", "segment_table_plane", "voxel_downsample",
]
