"""Analytic grasp candidates: for every object cluster, image grasps through its estimated centre of mass that close
across its two in-plane axes, so an object the detector overlooks, or marks only at an end, can still be grasped
through its middle.

Each is an ordinary :class:`~gflab.types.Grasp2D` that :func:`gflab.lift.refine.refine_candidates` refines, checks
and scores like the detector's: the centre is the projection of the object's visible top above its centre of mass
(:func:`gflab.lift.robustness.object_com_foot`), moved to the nearest pixel of the object within ``search_px`` (a
centre over a concavity or an occluded part has none: the candidate is skipped); the closing axis is the cluster's
table-aligned minor axis (first) or major axis, as it appears in the image; the width is the object's extent along
that axis, projected. Its quality is the detector's quality map at the centre (0 where the map has none), the same
scale as the network's candidates.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from gflab.lift.robustness import cluster_com_feet, heights_and_feet
from gflab.types import Capture, Grasp2D

if TYPE_CHECKING:  # pragma: no cover
    from gflab.pointcloud.scene import SceneCloud


def _nearest_label_pixel(labels: np.ndarray, u: float, v: float, label: int, search_px: int) -> tuple[int, int] | None:
    """The pixel (u, v) of ``label`` nearest to (u, v) within ``search_px``, or None."""
    H, W = labels.shape
    iu, iv = int(round(u)), int(round(v))
    u0, u1, v0, v1 = max(iu - search_px, 0), min(iu + search_px + 1, W), max(iv - search_px, 0), min(iv + search_px + 1, H)
    if u0 >= u1 or v0 >= v1:
        return None
    vv, uu = np.nonzero(labels[v0:v1, u0:u1] == label)
    if not len(uu):
        return None
    k = int(np.argmin((uu + u0 - u) ** 2 + (vv + v0 - v) ** 2))
    return int(uu[k] + u0), int(vv[k] + v0)


def axis_grasps(capture: Capture, cloud: "SceneCloud", quality: np.ndarray | None = None,
                search_px: int = 6, top_radius_m: float = 0.01,
                coms: "list[np.ndarray] | None" = None) -> list[Grasp2D]:
    """Two image grasps per object cluster of ``cloud`` (minor axis first, then major; see the module docstring).

    Args:
        capture: the capture (its intrinsics).
        cloud: its scene cloud (the table plane, the clusters and their label image).
        quality: H×W detector quality map in the capture's pixels (NaN where it has none), or None (quality 0).
        search_px: how far the centre may move to land on the object, pixels.
        top_radius_m: the object's top above the centre of mass is the 90th percentile of the heights of its points
            whose feet lie within this distance of it (else half the object's height).
        coms: the clusters' :func:`~gflab.lift.robustness.cluster_com_feet` when already computed.
    """
    if cloud.plane is None or cloud.labels is None:
        return []
    n, d = np.asarray(cloud.plane.normal, float), float(cloud.plane.offset)
    K = capture.intrinsics
    out: list[Grasp2D] = []
    coms = cluster_com_feet(cloud) if coms is None else coms
    for c in cloud.clusters:
        com = coms[c.id]
        H, F = heights_and_feet(c.points, n, d)
        close = np.linalg.norm(F - com[None], axis=1) < top_radius_m
        top = float(np.percentile(H[close], 90)) if close.sum() >= 3 else 0.5 * float(c.height)
        p = com + n * top
        if p[2] <= 0:
            continue
        uv = K.project(p)
        px = _nearest_label_pixel(cloud.labels, float(uv[0]), float(uv[1]), c.id, search_px)
        if px is None:
            continue
        q = 0.0
        if quality is not None:
            val = float(quality[px[1], px[0]])
            q = val if math.isfinite(val) else 0.0
        R, ext = np.asarray(c.obb_R, float), np.asarray(c.obb_extent, float)
        for axis, length in ((R[:, 1], ext[1]), (R[:, 0], ext[0])):
            ends = K.project(np.stack([p - axis * length / 2, p + axis * length / 2]))
            du, dv = ends[1] - ends[0]
            width = float(math.hypot(du, dv))
            if width < 1.0:
                continue
            out.append(Grasp2D((float(px[0]), float(px[1])), math.atan2(dv, du), width, max(width / 2, 4.0), q))
    return out
