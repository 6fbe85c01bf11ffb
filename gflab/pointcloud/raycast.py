"""Exact depth renders of simple scenes with Open3D's ``RaycastingScene`` (for tests and known-answer checks).

:func:`render_depth` casts one ray per pixel centre of an OpenCV pinhole camera and returns the camera-frame depth
(z, metres) and the id of the mesh hit. :func:`box_table_capture` builds a :class:`Capture` of boxes standing on a
table (world = base frame, table top at z = 0) seen from a given camera pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from gflab.geometry import make_T
from gflab.types import CameraIntrinsics, Capture


@dataclass(frozen=True)
class BoxSpec:
    """A box standing on the table: ``size`` (x, y, z) metres, centre ``xy`` on the table, ``yaw`` rad about z,
    RGB ``color`` (uint8), its bottom at height ``z0`` metres (0: on the table; the top of another box to stack it
    on that box, or a tote's floor)."""

    size: tuple[float, float, float]
    xy: tuple[float, float]
    yaw: float = 0.0
    color: tuple[int, int, int] = (200, 60, 40)
    z0: float = 0.0

    @property
    def T_world_box(self) -> np.ndarray:
        """4×4 pose of the box centre (world = base frame; the box bottom lies on z = ``z0``)."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return make_T(R, (self.xy[0], self.xy[1], self.z0 + self.size[2] / 2.0))


def _box_mesh(size: Sequence[float], T_world_box: np.ndarray):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_box(*[float(s) for s in size])
    m.translate(-np.asarray(size, float) / 2.0)
    m.transform(np.asarray(T_world_box, float))
    return o3d.t.geometry.TriangleMesh.from_legacy(m)


def render_depth(meshes: Sequence, T_world_camera: np.ndarray, K: CameraIntrinsics
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast ``meshes`` (``open3d.t.geometry.TriangleMesh``, world frame) from an OpenCV camera.

    Returns:
        depth H×W float32 camera z (metres, 0 where nothing is hit) and ids H×W int32 (index into ``meshes``, -1).
    """
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    geom_ids = [scene.add_triangles(m) for m in meshes]
    vv, uu = np.mgrid[0:K.height, 0:K.width].astype(np.float64)
    d_cam = np.stack([(uu - K.cx) / K.fx, (vv - K.cy) / K.fy, np.ones_like(uu)], axis=-1).reshape(-1, 3)
    R, t = T_world_camera[:3, :3], T_world_camera[:3, 3]
    d_world = d_cam @ R.T  # camera z-component 1: the ray parameter t_hit is the camera depth
    rays = np.concatenate([np.broadcast_to(t, d_world.shape), d_world], axis=1).astype(np.float32)
    ans = scene.cast_rays(o3d.core.Tensor(rays))
    t_hit = ans["t_hit"].numpy().reshape(K.height, K.width)
    gid = ans["geometry_ids"].numpy().reshape(K.height, K.width).astype(np.int64)
    hit = np.isfinite(t_hit)
    lut = {int(g): i for i, g in enumerate(geom_ids)}
    ids = np.full((K.height, K.width), -1, np.int32)
    for g, i in lut.items():
        ids[hit & (gid == g)] = i
    depth = np.where(hit, t_hit, 0.0).astype(np.float32)
    return depth, ids


def box_table_capture(boxes: Sequence[BoxSpec], T_base_camera: np.ndarray, K: CameraIntrinsics,
                      table_size: tuple[float, float] = (1.2, 1.2), table_color: tuple[int, int, int] = (150, 120, 90),
                      depth_noise: float = 0.0, hole_fraction: float = 0.0, seed: int = 0,
                      depth_scale: float = 1000.0,
                      furniture: Sequence[tuple[Sequence[float], np.ndarray]] = ()) -> Capture:
    """A synthetic capture of boxes on a table (top at z = 0 of the base frame).

    Args:
        boxes: the objects.
        T_base_camera: camera pose (OpenCV camera) in the base frame.
        K: intrinsics.
        depth_noise: std of additive Gaussian depth noise, metres.
        hole_fraction: fraction of pixels set invalid (0), uniformly at random.
        depth_scale: raw units per metre the depth is quantised to (as a saved ``depth.png``).
        furniture: more static boxes, each ``(size (3,), T_world_box 4×4)`` (the box's centre): a floor, a table's
            body, a wall, a bin's walls. They are drawn in ``table_color`` darkened and are not in ``scene``.

    Returns:
        the capture, with ``scene = {"boxes": [...]}`` and ``T_base_camera`` set.
    """
    meshes = [_box_mesh((table_size[0], table_size[1], 0.05), make_T(p=(0.0, 0.0, -0.025)))]
    meshes += [_box_mesh(b.size, b.T_world_box) for b in boxes]
    meshes += [_box_mesh(size, T) for size, T in furniture]
    depth, ids = render_depth(meshes, np.asarray(T_base_camera, float), K)
    rng = np.random.default_rng(seed)
    dark = tuple(int(c * 0.6) for c in table_color)
    colors = np.array([table_color] + [b.color for b in boxes] + [dark] * len(furniture), np.uint8)
    color = np.zeros((K.height, K.width, 3), np.uint8)
    color[ids >= 0] = colors[ids[ids >= 0]]
    if depth_noise > 0:
        depth = np.where(depth > 0, depth + rng.normal(0.0, depth_noise, depth.shape), 0.0).astype(np.float32)
    if hole_fraction > 0:
        depth[rng.random(depth.shape) < hole_fraction] = 0.0
    depth = (np.rint(depth * depth_scale) / depth_scale).astype(np.float32)
    scene = {"boxes": [{"size": list(b.size), "T_base_object": b.T_world_box.tolist()} for b in boxes]}
    return Capture(color=color, depth=depth, intrinsics=K, T_base_camera=np.asarray(T_base_camera, float),
                   scene=scene, depth_scale=depth_scale, device="open3d-raycast")


def camera_pose(eye: Sequence[float], target: Sequence[float]) -> np.ndarray:
    """``T_base_camera`` of an OpenCV camera at ``eye`` looking at ``target`` (base frame)."""
    from gflab.geometry import look_at

    return look_at(np.asarray(eye, float), np.asarray(target, float))


__all__ = ["BoxSpec", "box_table_capture", "camera_pose", "render_depth"]
