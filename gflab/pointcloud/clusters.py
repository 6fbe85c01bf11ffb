"""Objects on the table: DBSCAN clusters of the points above the plane, and a per-pixel object label image.

Policy (documented defaults of :func:`cluster_objects`):

- candidate points lie ``min_height``..``max_height`` above the table (1 cm .. 40 cm) and, when the plane's hull
  is known, project onto the table's largest connected region (grown by ``table_margin``) — this drops walls,
  people and furniture behind the table;
- Open3D's ``cluster_dbscan`` (``eps`` 1 cm, ``min_points`` 10) groups them;
- touching objects are split (:func:`split_concave`, when normals are given): neighbouring points whose surfaces
  meet in a concave fold (the crease where one object stands against another) are not connected, while the convex
  edges of one object (a box's top meeting its sides) are — the local-convexity criterion of LCCP segmentation;
- container walls are dropped (:func:`is_container_wall`): thin clusters (minor extent < ``wall_max_thickness``)
  that run along the boundary of the table region, like a tote's walls around its floor;
- clusters smaller than ``min_cluster_points`` downsampled points are dropped; ids are 0.. in decreasing size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gflab.pointcloud.plane import TablePlane


@dataclass(frozen=True, eq=False)
class ObjectCluster:
    """One object (or a few touching ones) standing on the table.

    Attributes:
        id: cluster id (also its value in the label image), 0 = largest.
        indices: indices into ``SceneCloud.points`` (the downsampled cloud).
        points: (M, 3) its downsampled points, camera frame, metres.
        centroid: (3,) mean of ``points``.
        aabb_min, aabb_max: (3,) axis-aligned bounding box in the camera frame.
        obb_center, obb_R, obb_extent: table-aligned box: centre (3,), rotation (3×3, columns = in-plane major,
            minor axes and the table normal, camera frame), full extents (3,) metres; its bottom lies on the table.
        height: top of the object above the table (98th percentile of point heights), metres.
        bbox_px: (u0, v0, u1, v1) inclusive pixel box of its pixels in the label image (-1s when it has none).
        n_pixels: number of pixels labelled with this id.
    """

    id: int
    indices: np.ndarray
    points: np.ndarray
    centroid: np.ndarray
    aabb_min: np.ndarray
    aabb_max: np.ndarray
    obb_center: np.ndarray
    obb_R: np.ndarray
    obb_extent: np.ndarray
    height: float
    bbox_px: tuple[int, int, int, int]
    n_pixels: int


def _table_box(pts: np.ndarray, plane: TablePlane) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Table-aligned box (centre, R, extent) and top height of a point set."""
    h = plane.height(pts)
    uv = plane.to_plane_coords(pts)
    c2 = uv.mean(axis=0)
    if len(uv) >= 3:
        w, V = np.linalg.eigh(np.cov((uv - c2).T))
        major = V[:, int(np.argmax(w))]
    else:
        major = np.array([1.0, 0.0])
    minor = np.array([-major[1], major[0]])
    a = (uv - c2) @ major
    b = (uv - c2) @ minor
    top = float(np.percentile(h, 98))
    ext = np.array([a.max() - a.min(), b.max() - b.min(), max(top, 0.0)])
    mid = c2 + major * (a.max() + a.min()) / 2 + minor * (b.max() + b.min()) / 2
    e_major = major[0] * plane.axes[0] + major[1] * plane.axes[1]
    e_minor = minor[0] * plane.axes[0] + minor[1] * plane.axes[1]
    R = np.stack([e_major, e_minor, plane.normal], axis=1)
    center = plane.origin + mid[0] * plane.axes[0] + mid[1] * plane.axes[1] + plane.normal * ext[2] / 2
    if np.linalg.det(R) < 0:
        R[:, 1] = -R[:, 1]
    return center, R, ext, top


def above_table_mask(points: np.ndarray, plane: TablePlane, min_height: float = 0.01, max_height: float = 0.40,
                     table_margin: float = 0.0) -> np.ndarray:
    """Bool (N,): points between ``min_height`` and ``max_height`` metres above the plane and over the table."""
    h = plane.height(points)
    m = (h >= min_height) & (h <= max_height)
    if m.any():
        m[m] = plane.contains(np.asarray(points)[m], margin=table_margin)
    return m


def split_concave(points: np.ndarray, normals: np.ndarray, radius: float = 0.0075, concave_deg: float = 10.0,
                  min_points: int = 30) -> np.ndarray:
    """Component labels (M,) of one point cluster after cutting its concave connections.

    Two points closer than ``radius`` are connected unless their surfaces fold inwards between them: with unit
    normals n1, n2 (towards the camera) and d = (p1 − p2)/|p1 − p2|, the pair is concave when
    ``(n1 − n2) · d < −sin(concave_deg)`` (convex surfaces have normals that diverge along the line joining them).
    Components smaller than ``min_points`` are merged into the component most of their neighbours belong to.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    P = np.asarray(points, float)
    N = np.asarray(normals, float)
    M = len(P)
    if M < 2 * min_points:
        return np.zeros(M, int)
    pairs = cKDTree(P).query_pairs(radius, output_type="ndarray")
    if not len(pairs):
        return np.zeros(M, int)
    i, j = pairs[:, 0], pairs[:, 1]
    d = P[i] - P[j]
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    keep = np.einsum("ij,ij->i", N[i] - N[j], d) >= -np.sin(np.radians(concave_deg))
    g = coo_matrix((np.ones(int(keep.sum())), (i[keep], j[keep])), shape=(M, M))
    _, lab = connected_components(g, directed=False)
    sizes = np.bincount(lab)
    small = sizes[lab] < min_points
    if small.any() and (~small).any():  # merge fragments into their neighbours' component
        for _ in range(3):
            for a, b in ((i, j), (j, i)):
                m = small[a] & ~small[b]
                lab[a[m]] = lab[b[m]]
                small[a[m]] = False
    _, lab = np.unique(lab, return_inverse=True)
    return lab


def is_container_wall(points: np.ndarray, plane: TablePlane, max_thickness: float = 0.025,
                      boundary_m: float = 0.03, fraction: float = 0.7) -> bool:
    """Whether a cluster is a wall around the table region (a tote's or a box's sides): thinner than
    ``max_thickness`` across its major axis on the table and with at least ``fraction`` of its points within
    ``boundary_m`` of the table hull's boundary."""
    if len(plane.hull) < 3:
        return False
    _, _, ext, _ = _table_box(points, plane)
    if min(ext[0], ext[1]) > max_thickness:
        return False
    from shapely.geometry import MultiPoint, Polygon

    ring = Polygon(plane.hull).exterior
    uv = plane.to_plane_coords(points)
    step = max(1, len(uv) // 400)
    near = [ring.distance(pt) < boundary_m for pt in MultiPoint(uv[::step]).geoms]
    return bool(np.mean(near) >= fraction)


def cluster_objects(points: np.ndarray, plane: TablePlane, eps: float = 0.01, min_points: int = 10,
                    min_cluster_points: int = 50, min_height: float = 0.01, max_height: float = 0.40,
                    table_margin: float = 0.0, normals: np.ndarray | None = None,
                    drop_walls: bool = True) -> list[ObjectCluster]:
    """DBSCAN (Open3D ``cluster_dbscan``) object clusters above the table.

    Args:
        points: (N, 3) downsampled cloud, camera frame (the frame of ``plane``).
        plane: the table plane.
        eps: DBSCAN neighbourhood radius, metres.
        min_points: DBSCAN core-point neighbourhood size.
        min_cluster_points: smallest cluster kept.
        min_height, max_height: height band above the table, metres.
        table_margin: grow the table hull by this much (m) when selecting points over the table.
        normals: (N, 3) unit normals of ``points`` (towards the camera); when given, touching objects are split
            (:func:`split_concave`).
        drop_walls: drop container walls (:func:`is_container_wall`).

    Returns:
        clusters sorted by size (largest first), ids 0..; ``bbox_px`` / ``n_pixels`` are filled by
        :func:`label_image` (here -1 / 0).
    """
    from gflab.pointcloud.convert import to_open3d

    P = np.asarray(points, np.float64).reshape(-1, 3)
    cand = np.nonzero(above_table_mask(P, plane, min_height, max_height, table_margin))[0]
    if len(cand) < max(min_points, 1):
        return []
    lab = np.asarray(to_open3d(P[cand]).cluster_dbscan(eps=float(eps), min_points=int(min_points),
                                                        print_progress=False))
    groups = [cand[lab == k] for k in np.unique(lab[lab >= 0])]
    if normals is not None:
        Nrm = np.asarray(normals, np.float64).reshape(-1, 3)
        split = []
        for idx in groups:
            sub = split_concave(P[idx], Nrm[idx], min_points=min_cluster_points)
            split += [idx[sub == k] for k in range(int(sub.max()) + 1)]
        groups = split
    groups = [g for g in groups if len(g) >= min_cluster_points]
    if drop_walls:
        groups = [g for g in groups if not is_container_wall(P[g], plane)]
    groups.sort(key=len, reverse=True)
    out: list[ObjectCluster] = []
    for idx in groups:
        pts = P[idx]
        center, R, ext, top = _table_box(pts, plane)
        out.append(ObjectCluster(len(out), idx, pts, pts.mean(axis=0), pts.min(axis=0), pts.max(axis=0),
                                 center, R, ext, top, (-1, -1, -1, -1), 0))
    return out


def label_image(points_img: np.ndarray, plane: TablePlane, clusters: list[ObjectCluster], radius: float = 0.01,
                min_height: float = 0.01, max_height: float = 0.40, table_margin: float = 0.0
                ) -> tuple[np.ndarray, list[ObjectCluster]]:
    """Per-pixel object ids: a pixel gets the id of the nearest cluster point within ``radius`` metres when its
    3-D point is in the clusters' height band over the table; -1 otherwise.

    Args:
        points_img: H×W×3 camera-frame points (NaN = invalid), e.g. :func:`gflab.pointcloud.convert.points_image`.
        plane, clusters: from :func:`cluster_objects`.
        radius: assignment distance to a cluster's (downsampled) points, metres.

    Returns:
        (labels H×W int32, clusters with ``bbox_px`` and ``n_pixels`` filled in).
    """
    from dataclasses import replace

    from scipy.spatial import cKDTree

    H, W = points_img.shape[:2]
    labels = np.full((H, W), -1, np.int32)
    if not clusters:
        return labels, []
    flat = points_img.reshape(-1, 3).astype(np.float64)
    ok = np.all(np.isfinite(flat), axis=1)
    sel = np.nonzero(ok)[0]
    sel = sel[above_table_mask(flat[sel], plane, min_height, max_height, table_margin)]
    tree_pts = np.concatenate([c.points for c in clusters])
    tree_ids = np.concatenate([np.full(len(c.points), c.id, np.int32) for c in clusters])
    dist, j = cKDTree(tree_pts).query(flat[sel], k=1, distance_upper_bound=radius)
    hit = np.isfinite(dist)
    labels.reshape(-1)[sel[hit]] = tree_ids[j[hit]]
    out = []
    for c in clusters:
        v, u = np.nonzero(labels == c.id)
        box = (int(u.min()), int(v.min()), int(u.max()), int(v.max())) if len(v) else (-1, -1, -1, -1)
        out.append(replace(c, bbox_px=box, n_pixels=int(len(v))))
    return labels, out
