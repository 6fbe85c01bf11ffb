"""Clusters that hang above the table instead of standing on it: a cable duct, a shelf or a socket on the wall
behind the table, a lamp arm reaching over it; and the rims of container walls.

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
(:data:`HANGING_EMPTY_SHARE`).

A tote's or a bin's wall seen from outside shows its outer face and the narrow top of the wall. The wall filter
(:mod:`gflab.pointcloud.clusters`) takes walls by their faces; a rim cut off from its face (the face beyond the
support plane's edge, or split from it at the fold) is left as a cluster: a strip a few millimetres wide along
the wall, at the wall's height, with the wall's face under it (so it does not hang). :func:`is_wall_rim` takes such a
strip for what it is: thin and long as a wall panel (:data:`~gflab.pointcloud.clusters.WALL_PANEL_THICKNESS_M`,
:data:`~gflab.pointcloud.clusters.WALL_PANEL_LENGTH_M`: longer than any object a gripper of a 66 mm stroke would take
that is this thin), high above the table (:data:`HANGING_MIN_HEIGHT_M`), with no other cluster under most of its
footprint (a pen lying on a box is a stack; objects against the wall under the rim cover a short stretch of it).
All geometry is in the camera frame, metres.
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

RIM_MAX_UNDER_SHARE = 0.5
"""A strip with another cluster's lower points under this share of its footprint's cells or more lies on that
cluster (a pen on a box), not on a wall: an object standing against the wall under a rim covers a short stretch of
it."""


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
    if _stands_on_another(P, low, others, plane):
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


def _lower_cells(others: Sequence[np.ndarray], low: float, plane: "TablePlane") -> set[tuple[int, int]]:
    """The footprint cells that hold a point of ``others`` (the other clusters) lower than ``low`` (m above the
    table)."""
    cells: set[tuple[int, int]] = set()
    for q in others:
        Q = np.asarray(q, float).reshape(-1, 3)
        lower = Q[plane.height(Q) < low] if len(Q) else Q
        if len(lower):
            cells |= _cells(lower, plane)
    return cells


def _stands_on_another(P: np.ndarray, low: float, others: Sequence[np.ndarray], plane: "TablePlane") -> bool:
    """Whether another cluster has points lower than ``low`` (m above the table) under or next to (one cell) the
    footprint of ``P``: it holds ``P`` up (a stack)."""
    ring = {(i + di, j + dj) for i, j in _cells(P, plane) for di in (-1, 0, 1) for dj in (-1, 0, 1)}
    return bool(_lower_cells(others, low, plane) & ring)


def is_wall_rim(points: np.ndarray, others: Sequence[np.ndarray], plane: "TablePlane") -> bool:
    """Whether the cluster ``points`` (M, 3; camera frame, metres) is the rim of a container wall (module
    docstring): :func:`~gflab.pointcloud.clusters.thin_and_long` as a wall panel, its lowest points (5th percentile)
    :data:`HANGING_MIN_HEIGHT_M` or more above it, and ``others`` (the other clusters) lower under less than
    :data:`RIM_MAX_UNDER_SHARE` of its footprint's cells."""
    from gflab.pointcloud.clusters import thin_and_long

    P = np.asarray(points, float).reshape(-1, 3)
    if len(P) < 3 or not thin_and_long(P, plane):
        return False
    low = float(np.percentile(plane.height(P), 5))
    if low < HANGING_MIN_HEIGHT_M:
        return False
    foot = _cells(P, plane)
    return len(_lower_cells(others, low, plane) & foot) < RIM_MAX_UNDER_SHARE * len(foot)


def standing_clusters(clusters: Sequence, plane: "TablePlane", intrinsics: "CameraIntrinsics",
                      points_img: np.ndarray, rims: bool = True) -> list:
    """The clusters (:class:`~gflab.pointcloud.clusters.ObjectCluster`) that do not hang above the table
    (:func:`hangs_over_table`) and, with ``rims``, are not the rim of a container wall (:func:`is_wall_rim`), in
    their order, re-numbered 0.. (their ``id``)."""
    import dataclasses

    keep = []
    for k, c in enumerate(clusters):
        others = [o.points for j, o in enumerate(clusters) if j != k]
        if hangs_over_table(c.points, others, plane, intrinsics, points_img):
            continue
        if rims and is_wall_rim(c.points, others, plane):
            continue
        keep.append(c)
    return [dataclasses.replace(c, id=i) for i, c in enumerate(keep)]
