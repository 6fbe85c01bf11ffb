"""The table (support) plane: Open3D RANSAC, least-squares refinement, the table's extent.

A :class:`TablePlane` is stored in the camera frame as ``n · p + d = 0`` with the unit normal ``n`` oriented
towards the camera, so ``d > 0`` is the camera's distance to the plane and ``n · p + d`` is a point's height
above the table (positive on the camera's side).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class TablePlane:
    """A support plane ``normal · p + offset = 0`` (camera frame unless :meth:`transformed`).

    Attributes:
        normal: (3,) unit normal pointing out of the table, towards the camera.
        offset: ``d`` of the plane equation, metres (the camera's distance to the plane in the camera frame).
        inliers: indices of the RANSAC inliers in the cloud the plane was fitted to (the downsampled
            ``SceneCloud.points``).
        inlier_fraction: ``len(inliers) / n_points`` of that cloud.
        origin: (3,) a point on the plane (the inliers' centroid projected onto it).
        axes: (2, 3) orthonormal in-plane basis (u, v); with ``normal`` a right-handed frame.
        hull: (M, 2) convex hull of the table's largest connected inlier region in (u, v) plane
            coordinates relative to ``origin`` (metres); empty when unknown.
    """

    normal: np.ndarray
    offset: float
    inliers: np.ndarray
    inlier_fraction: float
    origin: np.ndarray
    axes: np.ndarray
    hull: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def coefficients(self) -> np.ndarray:
        """(4,) ``[a, b, c, d]`` with ``a x + b y + c z + d = 0``."""
        return np.concatenate([self.normal, [self.offset]])

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed height (metres) of points (..., 3) above the plane (positive on the normal's side)."""
        return np.asarray(points, float) @ self.normal + self.offset

    signed_distance = height

    def project(self, points: np.ndarray) -> np.ndarray:
        """Orthogonal projection of points (..., 3) onto the plane."""
        p = np.asarray(points, float)
        return p - self.height(p)[..., None] * self.normal

    def to_plane_coords(self, points: np.ndarray) -> np.ndarray:
        """(..., 2) in-plane coordinates (u, v) of points, metres, relative to ``origin``."""
        return (np.asarray(points, float) - self.origin) @ self.axes.T

    def contains(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Bool (N,): whether each point projects inside the table's hull grown by ``margin`` metres
        (all True when the hull is unknown)."""
        p = np.asarray(points, float).reshape(-1, 3)
        if len(self.hull) < 3:
            return np.ones(len(p), bool)
        uv = self.to_plane_coords(p)
        h = self.hull
        if margin:
            c = h.mean(axis=0)
            r = np.linalg.norm(h - c, axis=1, keepdims=True)
            h = c + (h - c) * (1.0 + margin / np.maximum(r, 1e-9))
        # inside a convex polygon (counter-clockwise vertices): left of every edge. One edge at a time: an (N, M)
        # array of every point against every edge is tens of MB of fresh memory on a full cloud (0.1 s and more of
        # page faults per call), this is (N,) arrays, the same products and the same answer
        e0, e1 = h, np.roll(h, -1, axis=0)
        u, v = uv[:, 0], uv[:, 1]
        inside = np.ones(len(uv), bool)
        for k in range(len(h)):
            inside &= ((e1[k, 0] - e0[k, 0]) * (v - e0[k, 1]) - (e1[k, 1] - e0[k, 1]) * (u - e0[k, 0])) >= -1e-12
        return inside

    def transformed(self, T_a_camera: np.ndarray) -> "TablePlane":
        """The same plane expressed in frame a (``p_a = T_a_camera @ p``); hull coordinates are unchanged."""
        T = np.asarray(T_a_camera, float)
        R, t = T[:3, :3], T[:3, 3]
        n = R @ self.normal
        return TablePlane(n, float(self.offset - n @ t), self.inliers, self.inlier_fraction,
                          R @ self.origin + t, self.axes @ R.T, self.hull)


def _plane_basis(n: np.ndarray) -> np.ndarray:
    ref = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = ref - (ref @ n) * n
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    return np.stack([u, v])


def _table_hull(uv: np.ndarray, cell: float) -> np.ndarray:
    """Convex hull (CCW, (M, 2)) of the largest 8-connected occupied region of a ``cell``-metre grid of points."""
    from scipy import ndimage
    from scipy.spatial import ConvexHull, QhullError

    if len(uv) < 3:
        return np.zeros((0, 2))
    lo = uv.min(axis=0)
    ij = np.floor((uv - lo) / cell).astype(np.int64)
    shape = ij.max(axis=0) + 1
    grid = np.zeros(shape, bool)
    grid[ij[:, 0], ij[:, 1]] = True
    lab, n = ndimage.label(grid, structure=np.ones((3, 3), bool))
    if n == 0:
        return np.zeros((0, 2))
    sizes = ndimage.sum(grid, lab, index=np.arange(1, n + 1))
    keep = lab[ij[:, 0], ij[:, 1]] == (int(np.argmax(sizes)) + 1)
    pts = uv[keep]
    try:
        hull = ConvexHull(pts)
    except (QhullError, ValueError):
        return np.zeros((0, 2))
    return pts[hull.vertices]  # scipy returns 2-D hull vertices counter-clockwise


def segment_table_plane(points: np.ndarray, distance_threshold: float = 0.01, ransac_n: int = 3,
                        num_iterations: int = 1000, seed: int | None = 0, refine: bool = True,
                        hull_cell: float = 0.02, camera_location: np.ndarray | None = None,
                        max_ransac_points: int = 20000) -> TablePlane | None:
    """Find the dominant plane with Open3D's RANSAC (``PointCloud.segment_plane``).

    Args:
        points: (N, 3) cloud (metres), usually voxel-downsampled, in the camera frame.
        distance_threshold: RANSAC inlier distance, metres.
        ransac_n: points per RANSAC hypothesis.
        num_iterations: RANSAC iterations.
        seed: Open3D's global random seed (set for reproducible planes; None leaves it).
        refine: refit the plane by least squares (SVD) to the RANSAC inliers.
        hull_cell: grid cell (m) used to find the table's largest connected region for :attr:`TablePlane.hull`.
        camera_location: the camera centre in the points' frame (default: origin); the normal faces it.
        max_ransac_points: RANSAC scores hypotheses on a seeded random subsample of this many points (0 = all).

    Returns:
        the plane, or None when fewer than ``ransac_n`` points are given.
    """
    import open3d as o3d

    from gflab.pointcloud.convert import to_open3d

    P = np.asarray(points, np.float64).reshape(-1, 3)
    if len(P) < max(ransac_n, 3):
        return None
    if seed is not None:
        o3d.utility.random.seed(int(seed))
    # probability=1.0: run all iterations. With the default early stop Open3D's result varies between calls even
    # with a fixed seed (it is multi-threaded), which made whole runs differ between processes.
    # RANSAC hypotheses are scored on a seeded subsample of at most max_ransac_points (the refit and the inlier
    # set below use every point), which keeps the all-iterations search fast on full-resolution clouds.
    S = P
    if max_ransac_points and len(P) > max_ransac_points:
        S = P[np.random.default_rng(0 if seed is None else seed).choice(len(P), max_ransac_points, replace=False)]
    model, _ = to_open3d(S).segment_plane(float(distance_threshold), int(ransac_n), int(num_iterations),
                                          probability=1.0)
    n = np.asarray(model[:3], float)
    d = float(model[3])
    s = np.linalg.norm(n)
    n, d = n / s, d / s
    inl = np.nonzero(np.abs(P @ n + d) <= distance_threshold)[0]
    if refine and len(inl) >= 3:
        Q = P[inl]
        c = Q.mean(axis=0)
        _, _, Vt = np.linalg.svd(Q - c, full_matrices=False)
        n2 = Vt[2]
        if n2 @ n < 0:
            n2 = -n2
        n, d = n2, float(-n2 @ c)
        inl = np.nonzero(np.abs(P @ n + d) <= distance_threshold)[0]
    return plane_of(P, n, d, distance_threshold, hull_cell, camera_location)


def plane_of(points: np.ndarray, normal: np.ndarray, offset: float, distance_threshold: float = 0.01,
             hull_cell: float = 0.02, camera_location: np.ndarray | None = None) -> TablePlane:
    """The :class:`TablePlane` ``normal · p + offset = 0`` of the cloud ``points`` (N, 3): its inliers within
    ``distance_threshold``, the normal turned towards ``camera_location`` (default: the origin), and the hull of the
    largest connected inlier region (``hull_cell`` grid)."""
    P = np.asarray(points, np.float64).reshape(-1, 3)
    n, d = np.asarray(normal, float), float(offset)
    cam = np.zeros(3) if camera_location is None else np.asarray(camera_location, float)
    if n @ cam + d < 0:
        n, d = -n, -d
    inl = np.nonzero(np.abs(P @ n + d) <= distance_threshold)[0]
    Q = P[inl]
    origin = Q.mean(axis=0) if len(Q) else -d * n
    origin = origin - (origin @ n + d) * n
    axes = _plane_basis(n)
    hull = _table_hull((Q - origin) @ axes.T, hull_cell)
    return TablePlane(n, d, inl, float(len(inl) / max(len(P), 1)), origin, axes, hull)


WORKING_RANGE_M = 1.5
"""Objects farther than this from the camera (camera frame, the median of their points' distances) are out of a
tabletop rig's working range and do not make a plane the support: the detector was trained on views from 0.4 to
0.9 m (:func:`gflab.data.synth.scene.workspace_camera`), and a Kinect on a stand sees a table 1.0-1.4 m away."""

PARALLEL_DEG = 10.0
"""A plane within this angle of the largest one, nearer the camera, may be chosen over it (a table over a floor, a
shelf, a tote's floor); a plane at another angle only when the largest supports no object (a wall behind a table)."""


SLAB_M = 0.05
"""A plane parallel to an earlier one (within :data:`PARALLEL_DEG`) and within this distance of it is a slab of the
same surface, not another one: stereo depth noise grows with distance, so a floor 1.2-1.5 m away is several
centimetres thick and RANSAC's 1 cm band takes it in two or three slabs. A slab still competes as a support, but it
does not use up one of the distinct surfaces searched for (a table over such a floor is otherwise never found)."""

MAX_SLABS = 3
"""The search for distinct surfaces goes on past a slab while no more than this many slabs were found, so at most
``MAX_SLABS + 1`` slabs are searched beyond the distinct surfaces (each search is one RANSAC)."""


def supported_objects(points: np.ndarray, plane: TablePlane, min_height: float = 0.01, max_height: float = 0.40,
                      cell: float = 0.01, min_points: int = 30, margin: float = 0.02,
                      working_range_m: float = WORKING_RANGE_M) -> int:
    """How many objects stand on ``plane``: connected groups (8-connected ``cell`` grid over their feet) of the
    points (camera frame) between ``min_height`` and ``max_height`` above it whose feet lie inside its hull (grown
    by ``margin``), with at least ``min_points`` points, within ``working_range_m`` of the camera, and which do not
    rise beyond ``max_height`` (a group under something taller — a table's side or legs over the floor, a shelf —
    is furniture, not an object on it)."""
    from scipy import ndimage

    P = np.asarray(points, float).reshape(-1, 3)
    H = plane.height(P)
    up = (H > min_height) & plane.contains(P, margin)
    if not up.any():
        return 0
    uv = plane.to_plane_coords(P[up])
    h = H[up]
    lo = uv.min(axis=0)
    ij = np.floor((uv - lo) / cell).astype(np.int64)
    shape = ij.max(axis=0) + 1
    band = h < max_height
    grid = np.zeros(shape, bool)
    grid[ij[band, 0], ij[band, 1]] = True
    tall = np.zeros(shape, bool)
    tall[ij[~band, 0], ij[~band, 1]] = True
    lab, n = ndimage.label(grid, structure=np.ones((3, 3), bool))
    if n == 0:
        return 0
    group = lab[ij[band, 0], ij[band, 1]]
    counts = np.bincount(group, minlength=n + 1)
    reaches_up = np.zeros(n + 1, bool)
    reaches_up[np.unique(lab[ndimage.binary_dilation(tall, np.ones((3, 3), bool)) & (lab > 0)])] = True
    dist = np.linalg.norm(P[up][band], axis=1)
    near = np.zeros(n + 1, bool)
    for k in np.nonzero((counts >= min_points) & ~reaches_up)[0]:
        near[k] = k > 0 and float(np.median(dist[group == k])) <= working_range_m
    return int(near.sum())


def _same_surface(a: TablePlane, b: TablePlane, cos_par: float) -> bool:
    """Whether two planes (normals towards the camera) are slabs of one surface: parallel within ``cos_par`` (the
    cosine of :data:`PARALLEL_DEG`) and within :data:`SLAB_M` of each other."""
    return float(a.normal @ b.normal) >= cos_par and abs(a.offset - b.offset) <= SLAB_M


def _surface_thickness(planes: list[TablePlane], i: int, cos_par: float) -> float:
    """How thick plane ``i``'s surface is (m): the spread of the offsets of its slabs (the planes parallel to it
    within :data:`SLAB_M`, itself included), 0 for a surface of one slab."""
    offsets = [q.offset for q in planes if _same_surface(q, planes[i], cos_par)]
    return float(max(offsets) - min(offsets))


def segment_support_plane(points: np.ndarray, distance_threshold: float = 0.01, num_iterations: int = 1000,
                          seed: int | None = 0, max_planes: int = 3, min_fraction: float = 0.05,
                          min_height: float = 0.01, max_height: float = 0.40, min_points: int = 30
                          ) -> tuple[TablePlane | None, list[tuple[TablePlane, int]]]:
    """The support plane: among the dominant planes of the cloud (up to ``max_planes`` distinct surfaces, found one
    after another by :func:`segment_table_plane` on the points no earlier plane explains, each holding at least
    ``min_fraction`` of the cloud; slabs of one noisy surface, :data:`SLAB_M`, count once), the one that the most
    objects stand on (:func:`supported_objects`); ties go to the larger plane. Only planes parallel to the largest
    (within :data:`PARALLEL_DEG`) and nearer the camera compete with it, unless it supports no object: then any
    plane does. A small table in a room, where the floor around it is the larger plane, is chosen for the objects on
    it; a wall behind a table, larger in view, supports nothing; a floor with only
    furniture on it supports none (the largest plane is kept).

    Returns:
        (the chosen plane or None when the cloud has too few points, [(each dominant plane, its object count)]).
    """
    P = np.asarray(points, np.float64).reshape(-1, 3)
    first = segment_table_plane(P, distance_threshold, 3, num_iterations, seed=seed)
    if first is None:
        return None, []
    planes = [first]
    free = np.ones(len(P), bool)
    free[first.inliers] = False
    cos_par = np.cos(np.radians(PARALLEL_DEG))
    surfaces, slabs = 1, 0
    while surfaces < max_planes and slabs <= MAX_SLABS and free.sum() >= max(min_fraction * len(P), 3):
        idx = np.nonzero(free)[0]
        pl = segment_table_plane(P[idx], distance_threshold, 3, num_iterations, seed=seed)
        if pl is None or len(pl.inliers) < min_fraction * len(P):
            break
        free[idx[pl.inliers]] = False
        pl = plane_of(P, pl.normal, pl.offset, distance_threshold)
        if any(_same_surface(pl, q, cos_par) for q in planes):
            slabs += 1  # a slab of a surface already found (see SLAB_M)
        else:
            surfaces += 1
        planes.append(pl)
    # on a thick surface objects rise above its whole thickness and one more band: its noise is not an object
    thickness = [_surface_thickness(planes, i, cos_par) for i in range(len(planes))]
    scored = [(pl, supported_objects(P, pl, min_height + (t + distance_threshold if t > 0 else 0.0), max_height,
                                     min_points=min_points)) for pl, t in zip(planes, thickness)]

    def competes(i: int) -> bool:
        pl = scored[i][0]
        return (i == 0 or scored[0][1] == 0
                or (float(pl.normal @ first.normal) >= cos_par and pl.offset < first.offset))

    best = max((i for i in range(len(scored)) if competes(i)), key=lambda i: (scored[i][1], -i))
    return scored[best][0], scored
