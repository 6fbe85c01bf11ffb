"""Geometric antipodal grasp labels for a parallel-jaw gripper approaching top-down.

A candidate grasp is a horizontal closing line at height ``z_c`` through a surface point sampled on the
object (trimesh area-weighted sampling). Its two contacts come from Open3D ray casting along the line,
either the outermost contacts (the jaws enclose the whole cross-section) or the contact pair of the
material slab that holds the sampled point (grasping one arm of a U, the rim of a ring). A candidate is
accepted when

1. both contact normals lie in the friction cone (half-angle ``atan(mu)``) of the closing line;
2. the contact distance plus clearance fits the stroke (``max_open``);
3. the contacts are at least ``min_depth`` below the object's top under the jaws, and the fingertips
   (``tip_below_contact`` under the contact line) stay ``table_clearance`` above the table;
4. the finger pads (``jaw`` wide, from the tip to 1 cm above the contact) meet nothing before the
   contacts when closing from the pre-grasp opening (contact within ``pad_tol``);
5. the fingers at the pre-grasp opening descend vertically without touching anything (any object, the
   table) above the fingertip height, and nothing between the fingers rises above the palm
   (``finger_length`` above the tips) — in clutter this rejects grasps blocked by neighbours.

All quantities are in the world frame (z up, table at z = 0), metres.
"""

from __future__ import annotations

import math
from typing import Any
from dataclasses import dataclass

import numpy as np

from gflab.types import Grasp2D

from .scene import Camera, TableScene


@dataclass(frozen=True)
class LabelGripper:
    """The parallel-jaw gripper the labels are made for (metres), and the labelling tolerances.

    Its geometry comes from the robot declaration (:meth:`for_robot`: stroke, pad thickness and width, finger
    length from the pad tips back to the housing); the other fields are how strict the labels are.

    Attributes:
        max_open: the stroke; finger_thickness, jaw: a pad's thickness (closing direction) and width;
        finger_length: from the pad tips back to the housing (what may reach down beside an object).
        tip_below_contact, table_clearance, min_depth, mu, approach_clearance, min_clearance, pad_tol: see the
            module docstring (``mu`` is the friction coefficient of the cone test).
    """

    max_open: float
    finger_thickness: float
    jaw: float
    finger_length: float
    tip_below_contact: float = 0.004
    table_clearance: float = 0.002
    min_depth: float = 0.01
    mu: float = 0.5
    approach_clearance: float = 0.01
    min_clearance: float = 0.002
    pad_tol: float = 0.003

    @classmethod
    def for_robot(cls, max_open: float | None = None, robot: str | None = None) -> "LabelGripper":
        """The gripper of the robot declaration (:func:`gflab.robot.spec.robot_spec`); ``max_open`` overrides its
        stroke (e.g. labels for a wider generic gripper)."""
        from gflab.robot.spec import DEFAULT_ROBOT, robot_spec

        g = robot_spec(robot or DEFAULT_ROBOT).gripper
        return cls(max_open=float(g.stroke_m if max_open is None else max_open),
                   finger_thickness=float(g.pad_size_m[0]), jaw=float(g.pad_size_m[1]),
                   finger_length=float(g.pad_length_m / 2.0 + g.palm_gap_m))

    @property
    def cone_half_angle(self) -> float:
        """Friction-cone half angle, rad."""
        return math.atan(self.mu)


@dataclass
class Grasps3D:
    """Accepted top-down grasps (N of them), world frame.

    Attributes:
        obj: (N,) index of the grasped object in ``scene.objects``.
        center: (N, 3) midpoint of the two contacts, m (z = contact height).
        axis: (N, 3) unit closing direction (horizontal, contact 1 → contact 2).
        width: (N,) contact distance, m.
        depth: (N,) contact height below the object's top under the jaws, m.
    """

    obj: np.ndarray
    center: np.ndarray
    axis: np.ndarray
    width: np.ndarray
    depth: np.ndarray

    def __len__(self) -> int:
        return int(len(self.width))

    @staticmethod
    def empty() -> "Grasps3D":
        return Grasps3D(np.zeros(0, int), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0))

    @staticmethod
    def concat(items: list["Grasps3D"]) -> "Grasps3D":
        items = [g for g in items if len(g)]
        if not items:
            return Grasps3D.empty()
        return Grasps3D(*(np.concatenate([getattr(g, f) for g in items]) for f in
                          ("obj", "center", "axis", "width", "depth")))

    def subset(self, idx: np.ndarray) -> "Grasps3D":
        return Grasps3D(self.obj[idx], self.center[idx], self.axis[idx], self.width[idx], self.depth[idx])

    def to_json(self) -> list[dict]:
        return [{"object": int(o), "center": c.round(5).tolist(), "axis": a.round(5).tolist(),
                 "width": round(float(w), 5), "depth": round(float(d), 5)}
                for o, c, a, w, d in zip(self.obj, self.center, self.axis, self.width, self.depth)]


def _top_z(rs, xy: np.ndarray, nthreads: int, z0: float = 2.0) -> np.ndarray:
    """Height of the first surface below (x, y) for points xy (..., 2); -inf where nothing is hit."""
    o = np.concatenate([xy, np.full(xy.shape[:-1] + (1,), z0)], -1)
    d = np.broadcast_to(np.array([0.0, 0.0, -1.0]), o.shape)
    h = rs.cast(o, d, nthreads=nthreads)
    return np.where(np.isfinite(h["t"]), z0 - h["t"], -np.inf)


def _antipodal_lines(mesh_w: Any, rs_obj: Any, rng: np.random.Generator, spec: LabelGripper, n_seeds: int,
                     nthreads: int) -> tuple[np.ndarray, ...] | None:
    """Horizontal closing lines through the object mesh ``mesh_w`` (world frame) whose two contacts are antipodal
    within the friction cone and whose width the gripper spans: (P (L, 3) seed points, D (L, 3) unit closing
    directions, s1 (L,), s2 (L,) the contacts' positions along D from P, w (L,) = s2 - s1, m), or None. Seeds are
    ``n_seeds`` surface points; each gives the outermost contacts along its line and the slab holding it."""
    import trimesh

    cos_a = math.cos(spec.cone_half_angle)
    sin_a = math.sin(spec.cone_half_angle)

    pts, fidx = trimesh.sample.sample_surface(mesh_w, n_seeds, seed=int(rng.integers(2**31)))
    nrm = mesh_w.face_normals[fidx]
    ok = (np.abs(nrm[:, 2]) <= sin_a) & (pts[:, 2] >= spec.tip_below_contact + spec.table_clearance)
    pts, nrm = pts[ok], nrm[ok]
    if len(pts) == 0:
        return None
    d = -nrm[:, :2] / np.linalg.norm(nrm[:, :2], axis=1, keepdims=True)
    yaw = rng.uniform(-1.0, 1.0, len(pts)) * spec.cone_half_angle  # the whole friction cone
    c, s = np.cos(yaw), np.sin(yaw)
    d = np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1], np.zeros(len(pts))], 1)

    R = 0.5
    # (a) outermost contacts along the line; (b) the slab that holds the seed point
    hA1 = rs_obj.cast(pts - d * R, d, nthreads=nthreads)
    hA2 = rs_obj.cast(pts + d * R, -d, nthreads=nthreads)
    hB2 = rs_obj.cast(pts + d * 1e-5, d, nthreads=nthreads)
    s1 = np.concatenate([hA1["t"] - R, np.zeros(len(pts))])
    s2 = np.concatenate([R - hA2["t"], hB2["t"] + 1e-5])
    n1 = np.concatenate([hA1["n"], nrm])
    n2 = np.concatenate([hA2["n"], hB2["n"]])
    P = np.concatenate([pts, pts])
    D = np.concatenate([d, d])
    valid = np.isfinite(s1) & np.isfinite(s2)
    valid &= np.einsum("ij,ij->i", n1, D) <= -cos_a
    valid &= np.einsum("ij,ij->i", n2, D) >= cos_a
    w = s2 - s1
    valid &= (w > 1e-3) & (w <= spec.max_open - 2 * spec.min_clearance)
    if not valid.any():
        return None
    return P[valid], D[valid], s1[valid], s2[valid], w[valid]


def antipodal_grasps(scene: TableScene, k: int, rng: np.random.Generator, spec: LabelGripper | None = None,
                     n_seeds: int = 1500, max_grasps: int = 300, rs_world=None, nthreads: int = 1,
                     dedupe_xy: float = 0.003, dedupe_deg: float = 10.0) -> Grasps3D:
    """Antipodal top-down grasps on ``scene.objects[k]`` (see the module docstring for the tests).

    Args:
        rs_world: the scene's ray scene *with* the table (:func:`~gflab.data.synth.render.build_raycasting_scene`;
            built if None).
        n_seeds: surface points sampled as seeds (each gives up to two candidates).
        max_grasps: keep at most this many (random, seeded subset) after de-duplication.
        dedupe_xy / dedupe_deg: grasps whose centres fall in the same ``dedupe_xy`` cell and whose
            angles fall in the same ``dedupe_deg`` bin count once (they give the same image rectangle).
    """
    spec = spec or LabelGripper.for_robot()
    from .rays import RayScene
    from .render import build_raycasting_scene

    obj = scene.objects[k]
    mesh_w = obj.world_mesh()
    if rs_world is None:
        rs_world = build_raycasting_scene(scene)
    rs_obj = RayScene(rs_world.engine)
    rs_obj.add_triangles(np.asarray(mesh_w.vertices), np.asarray(mesh_w.faces))
    lines = _antipodal_lines(mesh_w, rs_obj, rng, spec, n_seeds, nthreads)
    if lines is None:
        return Grasps3D.empty()
    P, D, s1, s2, w = lines
    M = P + D * ((s1 + s2) / 2)[:, None]  # grasp centre at the contact height
    E = np.stack([-D[:, 1], D[:, 0], np.zeros(len(D))], 1)  # across the jaws, horizontal
    zc = M[:, 2]
    z_tip = zc - spec.tip_below_contact
    o = np.minimum(w + 2 * spec.approach_clearance, spec.max_open)
    keep = z_tip >= spec.table_clearance

    # object top under the jaws (object only) and anything between the fingers (world) vs the palm
    a = np.linspace(-0.5, 0.5, 5)
    b = np.array([-0.5, 0.0, 0.5]) * spec.jaw
    grid = (M[:, None, None, :2] + D[:, None, None, :2] * (a[None, :, None, None] * w[:, None, None, None])
            + E[:, None, None, :2] * b[None, None, :, None])
    z_top = _top_z(rs_obj, grid, nthreads).reshape(len(M), -1).max(axis=1)
    depth = z_top - zc
    keep &= depth >= spec.min_depth
    grid_o = (M[:, None, None, :2] + D[:, None, None, :2] * (a[None, :, None, None] * o[:, None, None, None])
              + E[:, None, None, :2] * b[None, None, :, None])
    z_between = _top_z(rs_world, grid_o, nthreads).reshape(len(M), -1).max(axis=1)
    keep &= z_between < z_tip + spec.finger_length

    # fingers descending at the pre-grasp opening: nothing above the fingertips in their footprints
    f = np.array([0.0, 0.5, 1.0]) * spec.finger_thickness
    foot = []
    for sign in (-1.0, 1.0):
        off = sign * (o[:, None] / 2 + f[None, :])  # (N, 3) along D
        foot.append(M[:, None, None, :2] + D[:, None, None, :2] * off[:, :, None, None]
                    + E[:, None, None, :2] * b[None, None, :, None])
    foot = np.concatenate(foot, axis=1)
    z_foot = _top_z(rs_world, foot, nthreads).reshape(len(M), -1).max(axis=1)
    keep &= z_foot < z_tip - 0.001

    # finger pads closing from the pre-grasp opening: first hit at the contacts (within pad_tol)
    heights = np.stack([z_tip + 0.001, zc, np.minimum(zc + 0.01, z_top - 0.001)], 1)  # (N, 3)
    gap = (o - w) / 2
    for sign in (1.0, -1.0):
        # rays start on this finger's inner face at the pre-grasp opening and travel towards the centre
        base = M[:, None, None, :] - sign * D[:, None, None, :] * (o / 2)[:, None, None, None]
        orig = np.broadcast_to(base, (len(M), 3, 3, 3)).copy()
        orig = orig + E[:, None, None, :] * b[None, None, :, None]
        orig[..., 2] = heights[:, :, None]
        dirs = np.broadcast_to((sign * D)[:, None, None, :], orig.shape)
        h = rs_world.cast(orig, dirs, nthreads=nthreads)
        t = np.where(np.isfinite(h["t"]), h["t"], np.inf).reshape(len(M), -1)
        keep &= t.min(axis=1) >= gap - spec.pad_tol
        # the contact-height centre ray must hit the target object
        keep &= h["gid"][:, 1, 1] == k
    if not keep.any():
        return Grasps3D.empty()
    M, D, w, depth = M[keep], D[keep], w[keep], depth[keep]

    # de-duplicate in (x, y, angle mod pi)
    ang = np.mod(np.arctan2(D[:, 1], D[:, 0]), np.pi)
    key = np.stack([np.floor(M[:, 0] / dedupe_xy), np.floor(M[:, 1] / dedupe_xy),
                    np.floor(ang / math.radians(dedupe_deg))], 1).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    first = np.sort(first)
    if len(first) > max_grasps:
        first = np.sort(rng.choice(first, max_grasps, replace=False))
    return Grasps3D(np.full(len(first), k), M[first], D[first], w[first], depth[first])


def scene_grasps(scene: TableScene, rng: np.random.Generator, spec: LabelGripper | None = None,
                 rs_world=None, nthreads: int = 1, **kw) -> Grasps3D:
    """:func:`antipodal_grasps` for every object of the scene, concatenated."""
    spec = spec or LabelGripper.for_robot()
    from .render import build_raycasting_scene

    rs_world = build_raycasting_scene(scene) if rs_world is None else rs_world
    return Grasps3D.concat([antipodal_grasps(scene, k, rng, spec, rs_world=rs_world, nthreads=nthreads, **kw)
                            for k in range(len(scene.objects))])


def project_grasps(g: Grasps3D, camera: Camera, spec: LabelGripper | None = None, margin: float = 0.004,
                   ids: np.ndarray | None = None) -> tuple[list[Grasp2D], np.ndarray]:
    """Image rectangles of 3D grasps seen by ``camera``.

    Width = pixel distance between the contacts pushed out by ``margin`` m each; jaw = pixel size of the
    finger width ``spec.jaw`` at the grasp; centre = midpoint of the projected contacts; angle from the
    projected closing axis. Grasps whose jaw endpoints leave the image, or (when the instance map ``ids``
    is given) whose object is not visible near the centre, are dropped.

    Returns:
        (grasps, index): the rectangles and the indices into ``g`` they came from.
    """
    spec = spec or LabelGripper.for_robot()
    if len(g) == 0:
        return [], np.zeros(0, int)
    k = camera.intrinsics
    half = (g.width / 2 + margin)[:, None]
    E = np.stack([-g.axis[:, 1], g.axis[:, 0], np.zeros(len(g))], 1)
    pts = np.concatenate([g.center - g.axis * half, g.center + g.axis * half,
                          g.center - E * spec.jaw / 2, g.center + E * spec.jaw / 2])
    uv, z = camera.project_world(pts)
    n = len(g)
    p1, p2, q1, q2 = uv[:n], uv[n:2 * n], uv[2 * n:3 * n], uv[3 * n:]
    ok = np.all(z.reshape(4, n) > 0, axis=0)
    for p in (p1, p2):
        ok &= (p[:, 0] >= 0) & (p[:, 0] <= k.width - 1) & (p[:, 1] >= 0) & (p[:, 1] <= k.height - 1)
    c = (p1 + p2) / 2
    if ids is not None:
        ci = np.clip(np.round(c).astype(int), [0, 0], [k.width - 1, k.height - 1])
        r = 2
        vis = np.zeros(n, bool)
        for dy in range(-r, r + 1):
            for dx in range(-r, r + 1):
                yy = np.clip(ci[:, 1] + dy, 0, k.height - 1)
                xx = np.clip(ci[:, 0] + dx, 0, k.width - 1)
                vis |= ids[yy, xx] == g.obj + 1
        # hidden behind another object? (enclosing grasps over a hole see the table: keep those)
        other = np.ones(n, bool)
        for dy in range(-r, r + 1):
            for dx in range(-r, r + 1):
                yy = np.clip(ci[:, 1] + dy, 0, k.height - 1)
                xx = np.clip(ci[:, 0] + dx, 0, k.width - 1)
                other &= (ids[yy, xx] != 0) & (ids[yy, xx] != g.obj + 1)
        ok &= vis | ~other
    out, idx = [], []
    for i in np.flatnonzero(ok):
        dv = p2[i] - p1[i]
        out.append(Grasp2D((c[i, 0], c[i, 1]), math.atan2(dv[1], dv[0]), float(np.hypot(*dv)),
                           float(np.hypot(*(q2[i] - q1[i])))))
        idx.append(i)
    return out, np.asarray(idx, int)
