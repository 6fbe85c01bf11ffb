"""Objects on the table: DBSCAN clusters of the points above the plane, and a per-pixel object label image.

Policy (documented defaults of :func:`cluster_objects`):

- candidate points lie ``min_height``..``max_height`` above the table (1 cm .. 40 cm) and, when the plane's hull
  is known, project onto the table's largest connected region (grown by ``table_margin``) — this drops walls,
  people and furniture behind the table;
- container walls standing at the table region's edge (a tote's or a bin's sides, a wall behind the table) are
  taken out first (:func:`edge_walls`, when normals are given): long groups of mostly vertical faces in a band along
  the hull's boundary, so that an object touching a wall is not one cluster with it;
- Open3D's ``cluster_dbscan`` (``eps`` 1 cm, ``min_points`` 10) groups the rest;
- touching objects are split (:func:`split_concave`, when normals are given): neighbouring points whose surfaces
  meet in a concave fold (the crease where one object stands against another) are not connected, while the convex
  edges of one object (a box's top meeting its sides) are — the local-convexity criterion of LCCP segmentation;
- an object standing on another (a box on a box) is split off it (:func:`split_stacked`): a smaller region rising
  from a flat plateau that reaches round it;
- what is left of a wall is dropped too (:func:`is_container_wall`): clusters that hug the hull's boundary, thin
  across it; the walls are not objects but stay obstacles (:func:`find_walls`,
  :func:`gflab.pointcloud.reconstruct.scene_walls`); :data:`WALL_BAND_M` says how the thresholds were chosen;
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


WALL_BAND_M = 0.02
"""Walls at the table's edge (:func:`edge_walls`): the band inside the hull's boundary they are looked for in, metres.

How the wall thresholds were chosen (``WALL_*``; they replace 0.025 / 0.03 / 0.7, set when one empty tote was looked
at): on 72 synthetic totes ray-cast with :func:`gflab.pointcloud.raycast.box_table_capture` (the floor is the
capture's table, four walls are furniture: inner 30 × 20, 40 × 28 or 55 × 38 cm, walls 8, 15 or 25 cm high, 4, 10 or
20 mm thick, upright or leaning out 6° or 10°; cameras 0.6–1.2 m away straight above or 20–40° off vertical at any
azimuth; 0, 2, 4 or 6 boxes inside, some against a wall, some 1.5–3 cm thin standing against one; 1 mm depth noise,
1 % holes) and 24 small tables with 2–6 boxes, some 1 cm from the edge, the floor 72 cm below; the true support plane,
each cloud point labelled by the surface it lies on. A grid over the band (1.5–3 cm), the shortest wall (5, 8 cm),
the thickness (0.5–2.5 cm), boundary distance (2–4 cm) and fraction (0.7–1.0) of the second stage was scored by the
objects found (a cluster holding most of an object's points is mostly that object), the clusters that are walls
(false objects) and the empty totes left empty. The values here: in totes 163 of 197 visible objects found (147 of
155 boxes, 16 of 42 thin ones standing against a wall: thinner than the band and the thickness, they are taken for
it), 3 false objects in 72 totes, 19 of 20 empty totes with no object; on the tables 77 of 78 found, none false. The
filter before (one stage, 0.025 / 0.03 / 0.7 on the box's minor extent): 128 of 197 found (objects touching a wall
were one cluster with it), 70 false objects (the four walls of a tote, joined at the corners, are not thin as a
box), 7 of 20 empty totes empty; tables 77 of 78. A wider band eats thin objects, a narrower one leaves more wall
for the second stage; a thicker limit there takes more objects against walls for walls. Held out, 30 fresh totes
through the whole scene cloud (its own support plane; 6 where that was not the tote's floor left out): 61 of 72
objects found, no false object, 7 of 7 empty totes empty (the filter before: 46, 25 false, 1 of 7).
:func:`is_wall_panel` was added afterwards for the project's dense tote scenes, where the table round the tote is
part of the support plane and the walls stand inside its hull; it changes none of the counts above. The shared
captures were only checked: ``arc_tote`` keeps 4 objects (its far wall, 3.4 cm thick seen at a slant, was one before),
``arc_tote_empty`` none.
"""
WALL_OUTSIDE_M = 0.05
"""... and the band outside the hull's boundary (a wall's top, its outer face, the part of a leaning wall beyond the
floor), metres."""
WALL_MIN_VERTICAL = 0.5
"""Share of a wall's points on vertical surfaces (normal more than 30° off the table's): walls are faces standing up
(an object at the table's edge or cut by the image border is mostly top faces)."""
WALL_MIN_LENGTH_M = 0.08
"""Shortest wall along the edge, metres."""
WALL_MAX_THICKNESS_M = 0.02
"""What :func:`edge_walls` leaves of a wall (its face beyond the band, a wall standing inside the hull): a cluster
this thin across the hull's boundary (5th–95th percentile of its points' distances to it), metres ..."""
WALL_BOUNDARY_M = 0.03
"""... with :data:`WALL_FRACTION` of its points within this of the boundary, metres, is a wall."""
WALL_FRACTION = 0.7
WALL_PANEL_THICKNESS_M = 0.012
"""A wall standing anywhere in the table region (:func:`is_wall_panel`): at most this thick, metres ..."""
WALL_PANEL_LENGTH_M = 0.15
"""... at least this long, metres ..."""
WALL_PANEL_VERTICAL = 0.9
"""... and this share of its points on vertical faces."""
WALL_RING_MIN_SPAN_M = 0.15
"""A ring of walls (:func:`is_wall_ring`, a tote standing inside the support plane's hull): its footprint at least
this wide both ways, metres; its points near its own hull boundary as :data:`WALL_BOUNDARY_M`,
:data:`WALL_FRACTION` and :data:`WALL_MAX_THICKNESS_M` say, and :data:`WALL_MIN_VERTICAL` of them on vertical faces.
Adopted by the gate ``benchmarks/gates/wall-ring.json``: 20 dense scenes of development trial set 50, 17 → 19
lifted (paired +2, McNemar p = 0.5: too few scenes to show more)."""

STACK_CELL_M = 0.01
"""Cell of the footprint grid :func:`split_stacked` looks for a height step on, metres."""


def split_stacked(points: np.ndarray, plane: TablePlane, cell_m: float = STACK_CELL_M, min_step_m: float = 0.025,
                  min_base_m: float = 0.02, flat_m: float = 0.006, max_area_ratio: float = 0.6,
                  flat_fraction: float = 0.6, inside_fraction: float = 0.7, min_points: int = 50,
                  min_cells: int = 9, on_another: bool = False) -> np.ndarray:
    """Labels (M,) of one cluster: 0 for its lower part, 1 for an object standing on it (all 0 when there is none).

    A box on a box seen from the side is one surface to DBSCAN and the fold between the upper box's side and the
    lower box's top is too short for :func:`split_concave`. What shows the stack is its side view: on a grid of
    ``cell_m`` cells over the table (each cell's top: the 90th percentile of its point heights) a connected region of
    at least ``min_cells`` cells rising at least ``min_step_m`` above a height z (z at least ``min_base_m`` above the
    table, or, for a part already split off the top of another (``on_another``), above its own bottom: the 2nd
    percentile of its heights), covering at most ``max_area_ratio`` of the cluster's footprint (the upper footprint
    clearly smaller), is ringed by a flat plateau at z: of the seen cells within two cells of the region at least
    ``flat_fraction`` have their top within ``flat_m`` of z, their points are a horizontal face (median spread of a
    cell's heights within ``flat_m``), and ``inside_fraction`` of the region lies inside the plateau cells' convex
    hull (the lower part reaches round it). The upper part is the points above the plateau over the region; both
    parts keep at least ``min_points`` points. The lowest such step is taken; the caller splits the parts again for
    a taller tower.

    A cap on a carton (1.5–2 cm high, 3 cm across) is too low and too small to be split off; a bottle's sloping
    shoulder is no plateau (its points are not a horizontal face); a bowl's or a mug's rim is ringed by its sloping
    inside and the table, not by one flat top; touching objects side by side have a plateau on one side only, which
    does not reach round the taller one. An upper object wider than the one under it (a tin on a cup) is no such
    step: DBSCAN usually parts them already, and :func:`gflab.pointcloud.reconstruct.stack_supports` rebuilds it on
    the one below.
    """
    from scipy import ndimage
    from scipy.spatial import Delaunay, QhullError

    P = np.asarray(points, float).reshape(-1, 3)
    M = len(P)
    out = np.zeros(M, int)
    if M < 2 * min_points:
        return out
    h = plane.height(P)
    uv = plane.to_plane_coords(P)
    lo = uv.min(axis=0)
    ij = np.floor((uv - lo) / cell_m).astype(int) + 2  # two free cells round the footprint
    shape = tuple(ij.max(axis=0) + 3)
    key = ij[:, 0] * shape[1] + ij[:, 1]
    order = np.lexsort((h, key))
    k_s, h_s = key[order], h[order]
    starts = np.flatnonzero(np.r_[True, np.diff(k_s) != 0])
    ends = np.r_[starts[1:], len(k_s)]
    top = np.full(shape, np.nan)
    spread = np.full(shape, np.nan)
    for a, b in zip(starts, ends):
        ci, cj = divmod(int(k_s[a]), shape[1])
        top[ci, cj] = h_s[a + int(0.9 * (b - a - 1))]
        spread[ci, cj] = h_s[b - 1] - h_s[a]
    occupied = ~np.isnan(top)
    n_occ = int(occupied.sum())
    eight = np.ones((3, 3), bool)
    cell_h = np.where(occupied, top, -np.inf)
    floor = float(np.percentile(h, 2)) if on_another else 0.0
    for z in np.unique(np.round(top[occupied] / (flat_m / 2)) * (flat_m / 2)):
        if z < floor + min_base_m:
            continue
        lab, n = ndimage.label(cell_h > z + min_step_m, structure=eight)
        for r in range(1, n + 1):
            region = lab == r
            if not min_cells <= region.sum() <= max_area_ratio * n_occ:
                continue
            ring = ndimage.binary_dilation(region, structure=eight, iterations=2) & ~region & occupied
            flat = ring & (np.abs(top - z) <= flat_m)
            if ring.sum() < 4 or flat.sum() < max(4, flat_fraction * ring.sum()):
                continue
            if np.median(spread[flat]) > flat_m:
                continue  # not a horizontal face: a slope (a bottle's shoulder), not a top to stand on
            pc = np.argwhere(flat).astype(float)
            try:
                tri = Delaunay(np.concatenate([pc + d for d in ((0, 0), (0, 1), (1, 0), (1, 1))]))
            except QhullError:
                continue
            if np.mean(tri.find_simplex(np.argwhere(region) + 0.5) >= 0) < inside_fraction:
                continue
            near = ndimage.binary_dilation(region, structure=eight)
            up = near[ij[:, 0], ij[:, 1]] & (h > z + flat_m)
            if min_points <= up.sum() <= M - min_points:
                out[up] = 1
                return out
    return out


def _split_stacks(P: np.ndarray, idx: np.ndarray, plane: TablePlane, min_points: int) -> list[np.ndarray]:
    """The parts of one group (indices into ``P``) after splitting every stacked object off (a tower of up to a
    few objects: each part is split again)."""
    todo, done = [(idx, False)], []
    while todo:
        g, on_another = todo.pop()
        lab = split_stacked(P[g], plane, min_points=min_points, on_another=on_another) if (
            len(done) + len(todo) < 8) else np.zeros(len(g))
        if lab.any():
            todo += [(g[lab == 0], on_another), (g[lab == 1], True)]
        else:
            done.append(g)
    return done


def ring_distance(uv: np.ndarray, hull: np.ndarray) -> np.ndarray:
    """(N,) distance (m) of in-plane points ``uv`` (N, 2) to the boundary of the polygon ``hull`` (M, 2)."""
    uv = np.asarray(uv, float).reshape(-1, 2)
    a = np.asarray(hull, float)
    b = np.roll(a, -1, axis=0)
    ab = b - a
    out = np.full(len(uv), np.inf)
    for k in range(len(a)):  # one edge at a time: (N,) work each
        t = np.clip((uv - a[k]) @ ab[k] / max(float(ab[k] @ ab[k]), 1e-12), 0.0, 1.0)
        out = np.minimum(out, np.linalg.norm(uv - (a[k] + t[:, None] * ab[k]), axis=1))
    return out


def edge_walls(points: np.ndarray, plane: TablePlane, normals: np.ndarray, eps: float = 0.01, min_points: int = 10,
               min_height: float = 0.01, max_height: float = 0.40, band_m: float = WALL_BAND_M,
               outside_m: float = WALL_OUTSIDE_M, min_vertical: float = WALL_MIN_VERTICAL,
               min_length_m: float = WALL_MIN_LENGTH_M, min_group_points: int = 20) -> list[np.ndarray]:
    """The walls standing at the edge of the table region (a tote's or a bin's sides): index arrays into ``points``.

    The points in the height band that lie within ``band_m`` inside the table hull's boundary or within
    ``outside_m`` outside it are grouped by DBSCAN; a group is a wall when at least ``min_vertical`` of its points
    belong to vertical surfaces (normal within 60° of the table plane, i.e. more than 30° off its normal) and it runs
    at least ``min_length_m`` along the edge (its extent along its major axis on the table). An object that touches
    a wall loses to it only its points within ``band_m`` of the edge and stays an object; objects at the table's edge
    or cut by the image border are mostly horizontal faces or short and stay objects. See :data:`WALL_BAND_M` for
    how the thresholds were chosen.
    """
    from gflab.pointcloud.convert import to_open3d

    P = np.asarray(points, np.float64).reshape(-1, 3)
    if len(plane.hull) < 3 or not len(P):
        return []
    h = plane.height(P)
    band = np.flatnonzero((h >= min_height) & (h <= max_height))
    if len(band) < min_group_points:
        return []
    inside = plane.contains(P[band])
    d = ring_distance(plane.to_plane_coords(P[band]), plane.hull)
    idx = band[(inside & (d <= band_m)) | (~inside & (d <= outside_m))]
    if len(idx) < min_group_points:
        return []
    lab = np.asarray(to_open3d(P[idx]).cluster_dbscan(eps=float(eps), min_points=int(min_points),
                                                       print_progress=False))
    Nrm = np.asarray(normals, np.float64).reshape(-1, 3)
    out = []
    for k in np.unique(lab[lab >= 0]):
        g = idx[lab == k]
        if len(g) < min_group_points:
            continue
        if _vertical_share(Nrm[g], plane) < min_vertical:
            continue
        uv = plane.to_plane_coords(P[g])
        c = uv - uv.mean(axis=0)
        _, V = np.linalg.eigh(np.cov(c.T))
        if np.ptp(c @ V[:, -1]) < min_length_m:
            continue
        out.append(g)
    return out


def is_container_wall(points: np.ndarray, plane: TablePlane, max_thickness: float = WALL_MAX_THICKNESS_M,
                      boundary_m: float = WALL_BOUNDARY_M, fraction: float = WALL_FRACTION) -> bool:
    """Whether a cluster is a wall around the table region (a tote's or a box's sides, what :func:`edge_walls` left
    of them): at least ``fraction`` of its points within ``boundary_m`` of the table hull's boundary and thinner than
    ``max_thickness`` across that boundary (the spread of its points' distances to it, 5th to 95th percentile, so
    that the walls of two sides joined at a corner are still thin). See :data:`WALL_BAND_M` for how the thresholds
    were chosen."""
    if len(plane.hull) < 3:
        return False
    return _thin_along(plane.to_plane_coords(points), plane.hull, boundary_m, fraction, max_thickness)


def _thin_along(uv: np.ndarray, ring: np.ndarray, boundary_m: float, fraction: float, max_thickness: float) -> bool:
    """Whether in-plane points ``uv`` (N, 2; at most 2000 of them used) lie along the polygon ``ring``: at least
    ``fraction`` of them within ``boundary_m`` of its boundary, and the 5th–95th percentile spread of their
    distances to it within ``max_thickness``."""
    d = ring_distance(uv[:: max(1, len(uv) // 2000)], ring)
    if np.mean(d < boundary_m) < fraction:
        return False
    lo, hi = np.percentile(d, [5, 95])
    return bool(hi - lo <= max_thickness)


def _vertical_share(normals: np.ndarray, plane: TablePlane) -> float:
    """Share of ``normals`` (N, 3) more than 30° off the table's normal (points on faces standing up)."""
    return float(np.mean(np.abs(np.asarray(normals) @ plane.normal) < np.cos(np.radians(60.0))))


def is_wall_ring(points: np.ndarray, normals: np.ndarray, plane: TablePlane,
                 min_span_m: float = WALL_RING_MIN_SPAN_M, boundary_m: float = WALL_BOUNDARY_M,
                 fraction: float = WALL_FRACTION, max_thickness: float = WALL_MAX_THICKNESS_M,
                 min_vertical: float = WALL_MIN_VERTICAL) -> bool:
    """Whether a cluster is a ring of walls (a tote or box standing inside the table region, its sides joined at the
    corners, so neither :func:`is_container_wall` nor :func:`is_wall_panel` takes it): its footprint at least
    ``min_span_m`` across both ways (its box's minor extent on the table), at least ``fraction`` of its points within
    ``boundary_m`` of the boundary of its own footprint's convex hull and thin across it (5th–95th percentile of
    those distances within ``max_thickness``), and ``min_vertical`` of its points on vertical faces (normals more
    than 30° off the table's). A solid object that wide shows its top inside the hull, a bowl its inside."""
    from scipy.spatial import ConvexHull, QhullError

    _, _, ext, _ = _table_box(points, plane)
    if min(ext[0], ext[1]) < min_span_m:
        return False
    if _vertical_share(normals, plane) < min_vertical:
        return False
    uv = plane.to_plane_coords(points)
    try:
        hull = uv[ConvexHull(uv).vertices]
    except QhullError:  # pragma: no cover - a footprint that wide is never degenerate
        return False
    return _thin_along(uv, hull, boundary_m, fraction, max_thickness)


def thin_and_long(points: np.ndarray, plane: TablePlane, max_thickness: float = WALL_PANEL_THICKNESS_M,
                  min_length_m: float = WALL_PANEL_LENGTH_M) -> bool:
    """Whether a point set (N, 3) is at most ``max_thickness`` thick and at least ``min_length_m`` long on the table
    (its table-aligned box's minor and major extents, metres): as thin and long as a wall, longer than any object a
    gripper of a 66 mm stroke would take that is this thin."""
    _, _, ext, _ = _table_box(points, plane)
    return min(ext[0], ext[1]) <= max_thickness and max(ext[0], ext[1]) >= min_length_m


def is_wall_panel(points: np.ndarray, normals: np.ndarray, plane: TablePlane,
                  max_thickness: float = WALL_PANEL_THICKNESS_M, min_length_m: float = WALL_PANEL_LENGTH_M,
                  min_vertical: float = WALL_PANEL_VERTICAL) -> bool:
    """Whether a cluster is a wall standing inside the table region (a tote's wall where the table round the tote
    is the support plane too, a partition): a vertical face (at least ``min_vertical`` of its points' normals more
    than 30° off the table's) that is :func:`thin_and_long`."""
    if not thin_and_long(points, plane, max_thickness, min_length_m):
        return False
    return _vertical_share(normals, plane) >= min_vertical


def _groups(P: np.ndarray, plane: TablePlane, eps: float, min_points: int, min_cluster_points: int,
            min_height: float, max_height: float, table_margin: float, normals: np.ndarray | None,
            drop_walls: bool, split_stacks: bool) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(object groups, wall groups): index arrays into ``P`` (see :func:`cluster_objects`)."""
    from gflab.pointcloud.convert import to_open3d

    cand = np.nonzero(above_table_mask(P, plane, min_height, max_height, table_margin))[0]
    walls: list[np.ndarray] = []
    if drop_walls and normals is not None:
        walls = edge_walls(P, plane, normals, eps, min_points, min_height, max_height)
        if walls:
            cand = np.setdiff1d(cand, np.concatenate(walls), assume_unique=True)
    if len(cand) < max(min_points, 1):
        return [], walls
    lab = np.asarray(to_open3d(P[cand]).cluster_dbscan(eps=float(eps), min_points=int(min_points),
                                                        print_progress=False))
    groups = [cand[lab == k] for k in np.unique(lab[lab >= 0])]
    Nrm = np.asarray(normals, np.float64).reshape(-1, 3) if normals is not None else None
    if Nrm is not None:
        split = []
        for idx in groups:
            sub = split_concave(P[idx], Nrm[idx], min_points=min_cluster_points)
            split += [idx[sub == k] for k in range(int(sub.max()) + 1)]
        groups = split
    if split_stacks:
        groups = [part for g in groups for part in _split_stacks(P, g, plane, min_cluster_points)]
    groups = [g for g in groups if len(g) >= min_cluster_points]
    if drop_walls:
        kept = []
        for g in groups:
            if is_container_wall(P[g], plane) or (Nrm is not None and is_wall_panel(P[g], Nrm[g], plane)):
                walls.append(g)
            elif Nrm is not None and is_wall_ring(P[g], Nrm[g], plane):
                ring, rest = _split_ring(P, g, plane, eps, min_points, min_cluster_points)
                walls.append(ring)
                kept += rest
            else:
                kept.append(g)
        groups = kept
    return groups, walls


def _split_ring(P: np.ndarray, g: np.ndarray, plane: TablePlane, eps: float, min_points: int,
                min_cluster_points: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """A ring of walls (:func:`is_wall_ring`) split into its wall (the points within :data:`WALL_MAX_THICKNESS_M` of
    its footprint's hull boundary) and the objects that touched it (the rest, clustered again: a box against a
    tote's wall)."""
    from scipy.spatial import ConvexHull

    from gflab.pointcloud.convert import to_open3d

    uv = plane.to_plane_coords(P[g])
    d = ring_distance(uv, uv[ConvexHull(uv).vertices])
    ring, rest = g[d < WALL_MAX_THICKNESS_M], g[d >= WALL_MAX_THICKNESS_M]
    if len(rest) < min_cluster_points:
        return g, []
    lab = np.asarray(to_open3d(P[rest]).cluster_dbscan(eps=float(eps), min_points=int(min_points),
                                                        print_progress=False))
    parts = [rest[lab == k] for k in np.unique(lab[lab >= 0])]
    return ring, [q for q in parts if len(q) >= min_cluster_points]


def cluster_objects(points: np.ndarray, plane: TablePlane, eps: float = 0.01, min_points: int = 10,
                    min_cluster_points: int = 50, min_height: float = 0.01, max_height: float = 0.40,
                    table_margin: float = 0.0, normals: np.ndarray | None = None,
                    drop_walls: bool = True, split_stacks: bool = True) -> list[ObjectCluster]:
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
            (:func:`split_concave`) and the walls at the table's edge are taken out first (:func:`edge_walls`).
        drop_walls: leave container walls out of the objects (:func:`edge_walls`, :func:`is_container_wall`; they
            are :func:`find_walls`).
        split_stacks: split an object standing on another off it (:func:`split_stacked`).

    Returns:
        clusters sorted by size (largest first), ids 0..; ``bbox_px`` / ``n_pixels`` are filled by
        :func:`label_image` (here -1 / 0).
    """
    return cluster_objects_and_walls(points, plane, eps, min_points, min_cluster_points, min_height, max_height,
                                     table_margin, normals, drop_walls, split_stacks)[0]


def cluster_objects_and_walls(points: np.ndarray, plane: TablePlane, eps: float = 0.01, min_points: int = 10,
                              min_cluster_points: int = 50, min_height: float = 0.01, max_height: float = 0.40,
                              table_margin: float = 0.0, normals: np.ndarray | None = None,
                              drop_walls: bool = True, split_stacks: bool = True
                              ) -> tuple[list[ObjectCluster], list[np.ndarray]]:
    """(the clusters of :func:`cluster_objects`, the walls it left out of them: :func:`find_walls`'s index arrays
    into ``points``, largest first), from one clustering (same arguments as :func:`cluster_objects`)."""
    P = np.asarray(points, np.float64).reshape(-1, 3)
    groups, walls = _groups(P, plane, eps, min_points, min_cluster_points, min_height, max_height, table_margin,
                            normals, drop_walls, split_stacks)
    groups.sort(key=len, reverse=True)
    out: list[ObjectCluster] = []
    for idx in groups:
        pts = P[idx]
        center, R, ext, top = _table_box(pts, plane)
        out.append(ObjectCluster(len(out), idx, pts, pts.mean(axis=0), pts.min(axis=0), pts.max(axis=0),
                                 center, R, ext, top, (-1, -1, -1, -1), 0))
    return out, sorted(walls, key=len, reverse=True)


def find_walls(points: np.ndarray, plane: TablePlane, eps: float = 0.01, min_points: int = 10,
               min_cluster_points: int = 50, min_height: float = 0.01, max_height: float = 0.40,
               table_margin: float = 0.0, normals: np.ndarray | None = None) -> list[np.ndarray]:
    """The walls :func:`cluster_objects` (same arguments) leaves out of the objects: index arrays into ``points``,
    largest first."""
    P = np.asarray(points, np.float64).reshape(-1, 3)
    _, walls = _groups(P, plane, eps, min_points, min_cluster_points, min_height, max_height, table_margin,
                       normals, True, True)
    return sorted(walls, key=len, reverse=True)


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
