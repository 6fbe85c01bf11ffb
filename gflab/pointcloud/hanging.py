"""Clusters that hang above the table instead of standing on it: a cable duct, a shelf or a socket on the wall
behind the table, a lamp arm reaching over it.

An object stands on the table or on another object. Seen from above, its lowest visible points lie near the table,
or they lie higher because something hides the rest of it (an object in front) or holds it up (the object below it
in a stack). A cluster whose lowest visible points are well above the table (:data:`HANGING_MIN_HEIGHT_M`), with no
other cluster under its footprint, and under which the camera sees through empty space, is not an object on the
table: :func:`hangs_over_table` says so, and :func:`gflab.pointcloud.scene.build_scene_cloud` leaves it out of the
objects (its points stay in the cloud, so the gripper's collision check still avoids it).

The space under the cluster is probed along the table normal below its lowest points (:data:`PROBE_DROPS_M`); a probe
is *seen empty* when the camera's measured range at the probe's pixel lies beyond the probe (the ray passes through
it to something farther: the wall, the table), *hidden* when something nearer covers it, and unknown without a
depth there. The cluster hangs when most of the probes with a measurement are seen empty
(:data:`HANGING_EMPTY_SHARE`). All geometry is in the camera frame, metres.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from gflab.pointcloud.plane import TablePlane
    from gflab.types import CameraIntrinsics

HANGING_MIN_HEIGHT_M = 0.04
"""A cluster whose lowest visible points (5th percentile of heights) lie lower than this stands on the table."""

PROBE_DROPS_M = (0.02, 0.04)
"""How far below the cluster's lowest points (along the table normal) the space under it is probed, metres."""

PROBE_RANGE_TOLERANCE_M = 0.01
"""A measured range this much beyond the probe (along the ray) sees the probe empty; this much nearer hides it."""

HANGING_EMPTY_SHARE = 0.8
"""Share of the measured probes that must be seen empty for the cluster to hang."""

FOOTPRINT_CELL_M = 0.01
"""Cell of the footprints compared for a cluster standing on another (a stack), metres."""


def _cells(points: np.ndarray, plane: "TablePlane") -> set[tuple[int, int]]:
    uv = plane.to_plane_coords(points)
    return {tuple(c) for c in np.floor(uv / FOOTPRINT_CELL_M).astype(np.int64)}


def hangs_over_table(points: np.ndarray, others: Sequence[np.ndarray], plane: "TablePlane",
                     intrinsics: "CameraIntrinsics", points_img: np.ndarray, min_probes: int = 5) -> bool:
    """Whether the cluster ``points`` (M, 3) hangs above the table (module docstring) rather than standing on it.

    Args:
        points: the cluster's points, camera frame, metres.
        others: the other clusters' points (each (K, 3)); one under the cluster's footprint holds it up (a stack).
        plane: the table plane (camera frame).
        intrinsics: the camera's, to find the pixel of each probe.
        points_img: (H, W, 3) the capture's per-pixel camera-frame points (NaN where the depth is invalid).
        min_probes: with fewer measured probes the space under the cluster is unknown and it is kept.
    """
    P = np.asarray(points, float).reshape(-1, 3)
    if not len(P):
        return False
    h = plane.height(P)
    low = float(np.percentile(h, 5))
    if low < HANGING_MIN_HEIGHT_M:
        return False
    foot = _cells(P, plane)
    ring = {(i + di, j + dj) for i, j in foot for di in (-1, 0, 1) for dj in (-1, 0, 1)}
    for q in others:
        Q = np.asarray(q, float).reshape(-1, 3)
        lower = Q[plane.height(Q) < low] if len(Q) else Q
        if len(lower) and _cells(lower, plane) & ring:
            return False  # something lower stands under it: a stack
    n = np.asarray(plane.normal, float)
    base = P[h <= low + 0.01]
    probes = np.concatenate([base - d * n[None, :] for d in PROBE_DROPS_M])
    probes = probes[(plane.height(probes) > 0.005) & (probes[:, 2] > 0)]
    if not len(probes):
        return False
    H, W = points_img.shape[:2]
    uv = np.rint(intrinsics.project(probes)).astype(np.int64)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
    probes, uv = probes[inside], uv[inside]
    seen = points_img[uv[:, 1], uv[:, 0]].astype(float)
    valid = np.all(np.isfinite(seen), axis=1)
    if valid.sum() < min_probes:
        return False
    r_seen = np.linalg.norm(seen[valid], axis=1)
    r_probe = np.linalg.norm(probes[valid], axis=1)
    empty = r_seen > r_probe + PROBE_RANGE_TOLERANCE_M
    return bool(empty.mean() >= HANGING_EMPTY_SHARE)


def standing_clusters(clusters: Sequence, plane: "TablePlane", intrinsics: "CameraIntrinsics",
                      points_img: np.ndarray) -> list:
    """The clusters (:class:`~gflab.pointcloud.clusters.ObjectCluster`) that do not hang above the table
    (:func:`hangs_over_table`), in their order, re-numbered 0.. (their ``id``)."""
    import dataclasses

    keep = [c for k, c in enumerate(clusters)
            if not hangs_over_table(c.points, [o.points for j, o in enumerate(clusters) if j != k], plane,
                                    intrinsics, points_img)]
    return [dataclasses.replace(c, id=i) for i, c in enumerate(keep)]
