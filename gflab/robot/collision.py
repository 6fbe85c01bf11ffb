"""Collision checks of the RM65-B + gripper with coal through Pinocchio's ``GeometryModel``.

What is checked
    * self-collision between the robot's primitives, except the :func:`disabled_link_pairs` (links
      adjacent in the kinematic tree, the two finger pads, and pairs already in contact at ``Q_HOME``);
    * the robot against the table: a 4 × 4 × 0.2 m box whose top face is the table plane (the robot's
      ``base_link``, standing on it, is exempt);
    * the robot against object proxies: convex hulls (``coal.Convex``) of point clusters or box corners,
      all given in the base frame.

Modes (which robot–target pairs count) follow the grasp recipe:
    ``"free"`` every pair; ``"grasp"`` the finger pads may touch the target (approach and close) — unless the target
    is given by its own pieces (:meth:`PlanningScene.from_geometry`: the visible object, not a solid hull), then the
    fingers must stay off it, so only the region between the pads may hold it; ``"carry"`` the target is held and
    ignored entirely (lift, hold, retreat).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from gflab.errors import PlanningError
from gflab.robot.kinematics import RobotModel, get_robot

if TYPE_CHECKING:  # pragma: no cover
    from gflab.types import SceneGeometry

TABLE_SIZE_M = (4.0, 4.0, 0.2)

TARGET_PIECE_TOLERANCE_M = 0.005
"""How far the robot may reach into the target's height-map pieces before it counts as a collision, metres: one
voxel of the cloud they are built from (:class:`~gflab.pointcloud.scene.SceneCloudConfig` ``voxel_size``), which
makes a rebuilt object larger than the one seen by about that much (its points' noise); the gripper check of the
candidates (:mod:`gflab.lift.gripper_model`) tolerates a few cloud points likewise. Without it, on synthetic
development scenes, 11 grasps lifted with it were lost (the first candidate failing planning at the grasp pose and a
worse one executed) and 2 gained (gate ``outline-pieces-standard.json``, failed)."""

MODES = ("free", "grasp", "carry")


@dataclass(frozen=True)
class Obstacle:
    """An object proxy: the convex hull of ``vertices`` (N, 3), metres, base frame; ``group`` names the object a
    piece belongs to (an object may be several convex pieces)."""

    name: str
    vertices: np.ndarray
    group: str | None = None

    @staticmethod
    def box(name: str, center: np.ndarray, size: np.ndarray, R: np.ndarray | None = None) -> "Obstacle":
        """A box obstacle: centre (3,) m and full sizes (3,) m in the base frame, rotated by R (3×3)."""
        half = np.asarray(size, float) / 2.0
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        R = np.eye(3) if R is None else np.asarray(R, float)
        return Obstacle(name, corners @ R.T + np.asarray(center, float))


@dataclass(frozen=True)
class PlanningScene:
    """What the planner must avoid, in the robot base frame.

    Attributes:
        table_normal: (3,) unit normal of the table plane, pointing up (to the robot's side); None = no table.
        table_offset: plane offset in metres: points p on the table satisfy ``table_normal · p = table_offset``.
        obstacles: object proxies (convex hulls of their vertices).
        target: name (or group) of the obstacle(s) being grasped: the finger pads may touch it during the approach
            and the close (unless ``fingers_avoid_target``), and it is ignored once held (lift, hold, retreat).
        fingers_avoid_target: check the fingers against the target on the approach too (the target is an accurate
            model of the visible object, so only the region between the pads may hold it).
        target_tolerance_m: how far the robot may reach into the target before it counts as a collision, metres
            (coal's ``security_margin`` of the robot–target pairs, negated; :data:`TARGET_PIECE_TOLERANCE_M` in
            :meth:`from_geometry`).
    """

    table_normal: np.ndarray | None = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    table_offset: float = 0.0
    obstacles: tuple[Obstacle, ...] | list[Obstacle] = ()
    target: str | None = None
    fingers_avoid_target: bool = False
    target_tolerance_m: float = 0.0

    def __post_init__(self) -> None:
        obs = tuple(o if isinstance(o, Obstacle) else Obstacle(str(o[0]), np.asarray(o[1], float))
                    for o in self.obstacles)
        for o in obs:
            v = np.asarray(o.vertices, float)
            if v.ndim != 2 or v.shape[1] != 3 or len(v) < 1 or not np.all(np.isfinite(v)):
                raise PlanningError(f"obstacle {o.name!r}: vertices must be a finite (N, 3) array, got "
                                    f"shape {v.shape}", reason="collision")
        object.__setattr__(self, "obstacles", obs)
        names = [o.name for o in obs]
        if len(set(names)) != len(names):
            raise PlanningError(f"obstacle names must be unique, got {names}", reason="collision")
        groups = {o.group for o in obs if o.group}
        if self.target is not None and self.target not in names and self.target not in groups:
            raise PlanningError(f"target {self.target!r} is not one of the obstacles {names}", reason="collision")
        if self.table_normal is not None:
            n = np.asarray(self.table_normal, float)
            norm = float(np.linalg.norm(n))
            if not np.isfinite(norm) or norm < 1e-9:
                raise PlanningError(f"table normal {self.table_normal} is not a direction", reason="collision")
            object.__setattr__(self, "table_normal", n / norm)

    @classmethod
    def from_geometry(cls, geometry: "SceneGeometry", target_point: np.ndarray | None = None,
                      target_radius_m: float = 0.03) -> "PlanningScene":
        """The table plane, the objects and the container walls of a captured scene (base frame).

        Each object's proxy is the convex hull of its visible points and their projections onto the table (the
        camera sees the top and one side; the object is taken to stand on the table), or, for an object standing on
        another (:func:`gflab.pointcloud.reconstruct.stack_supports`, level tables only), onto the top of the one
        below: conservative for what the arm must avoid. The target — the object whose bounding box lies within
        ``target_radius_m`` of ``target_point`` (3,), the grasp's tcp — is instead its height-map reconstruction
        (:func:`gflab.pointcloud.reconstruct.scene_object_pieces` of the visible points, on the grid its neighbours
        share — the very pieces the replay of a real capture simulates), and the fingers are checked against it on the
        approach (``fingers_avoid_target``), the robot reaching into it by at most
        :data:`TARGET_PIECE_TOLERANCE_M`. The walls the wall filter left out of the objects (a tote's or a bin's
        sides, :func:`gflab.pointcloud.reconstruct.scene_walls`) are obstacles ``wall_<k>``, one box per straight
        piece, never a target.
        """
        from gflab.errors import GflabError
        from gflab.pointcloud.reconstruct import piece_vertices, scene_object_pieces, scene_walls, stack_supports

        n = np.array([0.0, 0.0, 1.0]) if geometry.table_normal is None else np.asarray(geometry.table_normal, float)
        offset = geometry.table_offset
        level = abs(float(n[2])) >= 0.996
        points = [np.asarray(p, float).reshape(-1, 3) for p in geometry.object_points]
        supports = stack_supports(points, table_z=offset) if level and points else [(offset, None)] * len(points)
        obstacles = []
        for name, pts, (base, _) in zip(geometry.object_names, points, supports):
            foot = pts - ((pts @ n) - base)[:, None] * n[None, :]
            obstacles.append(Obstacle(name, np.concatenate([pts, foot])))
        walls = [Obstacle(w.name, w.vertices()) for w in scene_walls(geometry)] if geometry.table_normal is not None \
            else []
        target = None
        if obstacles and target_point is not None:
            p = np.asarray(target_point, float).reshape(3)
            d = [float(np.linalg.norm(np.maximum(np.maximum(o.vertices.min(axis=0) - p, 0), p - o.vertices.max(axis=0))))
                 for o in obstacles]
            k = int(np.argmin(d))
            if d[k] < target_radius_m:
                target = obstacles[k].name
        if target is None or not level:  # no target, or a table that is not level in the base frame
            return cls(table_normal=n, table_offset=offset, obstacles=obstacles + walls, target=target)
        k = geometry.object_names.index(target)
        try:
            # the replay's own model of it: what the camera saw, on the grid its neighbours share
            boxes = scene_object_pieces(points, table_z=offset, supports=supports)[k]
        except GflabError:  # too few points above the table for a height map: keep its hull
            return cls(table_normal=n, table_offset=offset, obstacles=obstacles + walls, target=target)
        pieces = [Obstacle(f"{target}#{j}", piece_vertices(*b), group=target) for j, b in enumerate(boxes)]
        others = [o for o in obstacles if o.name != target]
        return cls(table_normal=n, table_offset=offset, obstacles=others + walls + pieces, target=target,
                   fingers_avoid_target=True, target_tolerance_m=TARGET_PIECE_TOLERANCE_M)


def _convex_from_points(points: np.ndarray):
    """``coal.Convex`` hull of (N, 3) points; flat or tiny clusters are thickened by 1 mm first."""
    import coal

    p = np.asarray(points, float).reshape(-1, 3)
    q = p - p.mean(axis=0)
    # principal axes from the 3×3 scatter matrix (an SVD of the N×3 points with full matrices builds an N×N factor:
    # seconds per planning call for clusters of thousands of points)
    _, axes = np.linalg.eigh(q.T @ q)
    extent = 2.0 * np.abs(q @ axes).max(axis=0)
    pad = [axes[:, k] * 5e-4 for k in range(3) if extent[k] < 1e-3]
    for d in pad:  # thicken degenerate directions so qhull gets a full-dimensional set
        p = np.vstack([p + d, p - d])
    v = coal.StdVec_Vec3s()
    v.extend(list(p))
    return coal.Convex.convexHull(v, False, "")


def _link_tree_parents(urdf_path) -> dict[str, str]:
    """child link -> parent link of every joint of a URDF."""
    import xml.etree.ElementTree as ET

    root = ET.parse(urdf_path).getroot()
    return {j.find("child").get("link"): j.find("parent").get("link") for j in root.iter("joint")}


@lru_cache(maxsize=1)
def disabled_link_pairs() -> frozenset[frozenset[str]]:
    """Link pairs never checked for self-collision.

    Adjacent links (joined by one joint, fixed joints followed through: e.g. ``link6``–``gripper_base``),
    the two fingers (their pads touch when closed), and any pair in contact at ``Q_HOME`` with the
    gripper closed or fully open.
    """
    import pinocchio as pin

    robot = get_robot()
    spec = robot.spec
    parents = _link_tree_parents(robot.urdf_path)
    geom_links = {robot.model.frames[g.parentFrame].name for g in robot.collision_model.geometryObjects}

    def solid_parent(link: str) -> str | None:
        p = parents.get(link)
        while p is not None and p not in geom_links:
            p = parents.get(p)
        return p

    pairs = {frozenset((link, solid_parent(link))) for link in geom_links if solid_parent(link)}
    pairs.add(frozenset(spec.gripper.finger_links))
    gm = robot.collision_model.copy()
    gm.addAllCollisionPairs()
    gd = pin.GeometryData(gm)
    for opening in (0.0, spec.gripper.stroke_m):
        pin.computeCollisions(robot.model, robot.data, gm, gd, robot.full_q(spec.q_home, opening), False)
        for k, cp in enumerate(gm.collisionPairs):
            if gd.collisionResults[k].isCollision():
                a = robot.model.frames[gm.geometryObjects[cp.first].parentFrame].name
                b = robot.model.frames[gm.geometryObjects[cp.second].parentFrame].name
                if a != b:
                    pairs.add(frozenset((a, b)))
    return frozenset(pairs)


class CollisionChecker:
    """Collision queries of the robot in one :class:`PlanningScene`.

    Build once per scene (about a millisecond), then call :meth:`collides` / :meth:`first_collision` with
    arm configurations (6,) rad and a jaw opening in metres.
    """

    def __init__(self, scene: PlanningScene | None = None, robot: RobotModel | None = None) -> None:
        import coal  # noqa: F401  (coal geometry types)
        import pinocchio as pin

        self.robot = robot or get_robot()
        self.scene = scene or PlanningScene()
        gm = self.robot.collision_model.copy()
        n_robot = gm.ngeoms
        self.link_of = [self.robot.model.frames[g.parentFrame].name for g in gm.geometryObjects]
        env: list[str] = []
        if self.scene.table_normal is not None:
            import coal

            n = self.scene.table_normal
            R = _frame_with_z(n)
            centre = n * (self.scene.table_offset - TABLE_SIZE_M[2] / 2.0)
            gm.addGeometryObject(pin.GeometryObject("table", 0, 0, pin.SE3(R, centre), coal.Box(*TABLE_SIZE_M)))
            env.append("table")
        for o in self.scene.obstacles:
            gm.addGeometryObject(pin.GeometryObject(o.name, 0, 0, pin.SE3.Identity(), _convex_from_points(o.vertices)))
            env.append(o.name)
        disabled = disabled_link_pairs()
        pairs: list[tuple[int, int]] = []
        for i in range(n_robot):
            for j in range(i + 1, n_robot):
                a, b = self.link_of[i], self.link_of[j]
                if a != b and frozenset((a, b)) not in disabled:
                    pairs.append((i, j))
        for k, name in enumerate(env):
            e = n_robot + k
            for i in range(n_robot):
                if name == "table" and self.link_of[i] == "base_link":
                    continue  # the base stands on the table
                pairs.append((i, e))
            self.link_of.append(name)
        for i, j in pairs:
            gm.addCollisionPair(pin.CollisionPair(i, j))
        self.geom_model = gm
        self.geom_data = pin.GeometryData(gm)
        self.data = self.robot.model.createData()
        tgt = self.scene.target
        target_idx = {n_robot + k for k, o in enumerate([o for o in self.scene.obstacles])
                      if tgt is not None and (o.name == tgt or o.group == tgt)}
        target_idx = {i + (1 if "table" in env else 0) for i in target_idx}
        self._target_pairs: list[int] = []
        self._target_finger_pairs: list[int] = []
        for k, cp in enumerate(gm.collisionPairs):
            hit = target_idx & {cp.first, cp.second}
            if hit:
                self._target_pairs.append(k)
                if self.scene.target_tolerance_m > 0:
                    self.geom_data.collisionRequests[k].security_margin = -float(self.scene.target_tolerance_m)
                other = cp.first if cp.second in hit else cp.second
                if self.link_of[other] in self.robot.spec.gripper.finger_links:
                    self._target_finger_pairs.append(k)
        self._mode = "free"

    # --- modes -----------------------------------------------------------------------------------
    def set_mode(self, mode: str) -> None:
        """Select which robot–target pairs count: "free", "grasp" (pads may touch) or "carry" (target ignored)."""
        if mode not in MODES:
            raise ValueError(f"collision mode must be one of {MODES}, got {mode!r}")
        for k in self._target_pairs:
            self.geom_data.activateCollisionPair(k)
        if mode == "grasp" and not self.scene.fingers_avoid_target:
            for k in self._target_finger_pairs:
                self.geom_data.deactivateCollisionPair(k)
        elif mode == "carry":
            for k in self._target_pairs:
                self.geom_data.deactivateCollisionPair(k)
        self._mode = mode

    @property
    def mode(self) -> str:
        """The current mode."""
        return self._mode


    # --- queries ---------------------------------------------------------------------------------
    def collides(self, q: np.ndarray, opening_m: float = 0.0) -> bool:
        """True when the (6,) arm configuration with this jaw opening (m) is in collision (current mode)."""
        import pinocchio as pin

        return bool(pin.computeCollisions(self.robot.model, self.data, self.geom_model, self.geom_data,
                                          self.robot.full_q(q, opening_m), True))

    def first_collision(self, q: np.ndarray, opening_m: float = 0.0) -> tuple[str, str] | None:
        """The (link or obstacle, link or obstacle) names of the first colliding pair, or None."""
        import pinocchio as pin

        hit = pin.computeCollisions(self.robot.model, self.data, self.geom_model, self.geom_data,
                                    self.robot.full_q(q, opening_m), True)
        if not hit:
            return None
        active = self.geom_data.activeCollisionPairs
        for k, cp in enumerate(self.geom_model.collisionPairs):
            if active[k] and self.geom_data.collisionResults[k].isCollision():
                return self.link_of[cp.first], self.link_of[cp.second]
        return ("?", "?")

    def path_collision(self, qs: np.ndarray, openings: np.ndarray | float = 0.0) -> tuple[int, tuple[str, str]] | None:
        """First colliding configuration along a sequence (M, 6): (index, names), or None when all are free."""
        qs = np.asarray(qs, float).reshape(-1, 6)
        op = np.broadcast_to(np.asarray(openings, float), (len(qs),))
        for i, (q, o) in enumerate(zip(qs, op)):
            if self.collides(q, float(o)):
                return i, self.first_collision(q, float(o)) or ("?", "?")
        return None


def _frame_with_z(n: np.ndarray) -> np.ndarray:
    """A rotation whose z column is the unit vector n."""
    n = np.asarray(n, float) / np.linalg.norm(n)
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, n)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(n, x), n], axis=1)
