"""Build one headless SAPIEN scene: table plane, the robot (PD-driven, gravity-compensated) and the objects.

A fresh scene is built for every trial (~10 ms), so reruns are bit-identical, in this process or any other:
PhysX steps on the calling thread (SAPIEN's process-wide scene config keeps its default ``cpu_workers=0``, no
worker pool, and is not changed here) and the objects' convex pieces are reproducible (CoACD with a fixed seed,
cached on disk; see :func:`convex_pieces`). Physics runs on the CPU (``sapien.physx.PhysxCpuSystem``) with no
render device; a ``sapien.render.RenderSystem`` and one
camera are added only when frames are requested and a Vulkan device exists.

Frames: the SAPIEN world frame IS the robot base frame (the robot's root link is fixed at the identity);
the table top is the plane ``z = table_z`` (0 by default).

``sapien`` is imported inside functions only.
"""

from __future__ import annotations

import functools
import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from gflab.caching import CACHE_ENV  # noqa: F401 - the cache's environment variable, also named here
from gflab.errors import GflabError
from gflab.geometry import T_to_pq_wxyz, look_at, make_T
from gflab.materials import ROBOT_FRICTION, TABLE_FRICTION
from gflab.sim.objects import SimObject

if TYPE_CHECKING:  # pragma: no cover
    from gflab.robot.spec import RobotSpec

log = logging.getLogger(__name__)

ARM_STIFFNESS = 1.0e4
"""Arm PD stiffness (N·m/rad or N/m)."""
ARM_DAMPING = 5.0e2
"""Arm PD damping (N·m·s/rad or N·s/m)."""
GRIPPER_STIFFNESS = 2.0e3
"""Gripper leader PD stiffness, N/m: saturates at the force limit for any error > ~1-2 cm."""
GRIPPER_DAMPING = 1.0e2
"""Gripper leader PD damping, N·s/m."""
DEFAULT_GRIP_FORCE = 40.0
"""N, leader force limit when the URDF gives no effort."""



@dataclass(frozen=True)
class SimRobot:
    """Which URDF to load and the names the replay needs.

    Attributes:
        urdf_path: physics-only URDF (no ``<visual>``), used when no frames are rendered.
        arm_joints: the 6 arm joint names, in the order of ``JointTrajectory.q`` columns.
        gripper_joint: the driven finger joint (leader); value = one finger's travel, opening = 2×value.
        follower_joint: the ``<mimic>`` finger joint (not driven), or None.
        finger_links: the two finger link names (contact checks).
        tcp_link: the tool centre point link (z = approach, x = closing direction).
        render_urdf_path: URDF with visuals for rendered replays (defaults to ``urdf_path``).
        stroke_m: full opening (m) at the gripper's upper limit, or None to read it from the URDF.
        pad_width_m: the finger pads' width across the jaw (tcp y), m (the judge's pad band).
    """

    urdf_path: str
    arm_joints: tuple[str, ...]
    gripper_joint: str
    follower_joint: str | None
    finger_links: tuple[str, str]
    tcp_link: str
    render_urdf_path: str | None = None
    stroke_m: float | None = None
    pad_width_m: float = 0.018

    @classmethod
    def from_spec(cls, spec: "RobotSpec") -> "SimRobot":
        """The simulated counterpart of a robot declaration (:class:`gflab.robot.spec.RobotSpec`)."""
        g = spec.gripper
        return cls(urdf_path=str(spec.urdf_path(visual=False)), arm_joints=tuple(spec.arm_joints),
                   gripper_joint=g.joint, follower_joint=g.mimic_joint, finger_links=g.finger_links,
                   tcp_link=spec.tcp_link, render_urdf_path=str(spec.urdf_path(visual=True)), stroke_m=g.stroke_m,
                   pad_width_m=float(g.pad_size_m[1]))

    @classmethod
    def default(cls) -> "SimRobot":
        """The default robot of :func:`gflab.robot.spec.robot_spec` (the RM65-B)."""
        from gflab.robot.spec import robot_spec

        return cls.from_spec(robot_spec())


def urdf_joint_limits(urdf_path: str | Path) -> dict[str, dict[str, float]]:
    """``joint name -> {"lower", "upper", "effort", "velocity"}`` parsed from a URDF file (SAPIEN's
    loader does not read ``effort``)."""
    path = Path(urdf_path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        raise GflabError(f"{path}: cannot parse the URDF: {e}") from e
    out: dict[str, dict[str, float]] = {}
    for j in root.iter("joint"):
        lim = j.find("limit")
        if lim is None:
            continue
        out[j.get("name", "")] = {k: float(lim.get(k, "nan")) for k in ("lower", "upper", "effort", "velocity")}
    return out


@functools.lru_cache(maxsize=1)
def vulkan_available() -> bool:
    """Whether SAPIEN can create a render device (Vulkan, e.g. Mesa lavapipe on CPU); probed once per process."""
    try:
        import sapien

        sapien.render.RenderSystem()
        return True
    except Exception:  # noqa: BLE001 - SAPIEN raises RuntimeError with varied messages
        return False


def warm_up_renderer(image_size: tuple[int, int] = (160, 120), camera_shader: str = "trivial") -> bool:
    """Start SAPIEN's renderer in this process now: the Vulkan device (:func:`vulkan_available`) and a first camera
    of ``image_size`` with ``camera_shader``, in a scene of its own that is then dropped. The first camera of a
    process costs about 0.1 s more than the next; a command calls this while it waits on its detector, so the
    replay's own camera does not pay it. Returns whether a renderer exists (nothing is done without one)."""
    if not vulkan_available():
        return False
    import sapien

    scene = sapien.Scene([sapien.physx.PhysxCpuSystem(), sapien.render.RenderSystem()])
    previous_shader = sapien.render.get_camera_shader_dir()
    sapien.render.set_camera_shader_dir(camera_shader)
    try:
        scene.add_camera("warm_up", int(image_size[0]), int(image_size[1]), 1.0, 0.01, 5.0)
    finally:
        sapien.render.set_camera_shader_dir(previous_shader)
    return True


@dataclass
class SimScene:
    """A built scene and the handles the replay loop needs (valid for one trial only)."""

    scene: Any
    robot: Any
    arm_joints: list[Any]
    gripper_joint: Any
    follower_joint: Any | None
    joint_names: list[str]
    link_names: list[str]
    links: list[Any]
    finger_links: list[Any]
    tcp_link: Any
    objects: list[SimObject]
    object_bodies: list[Any]
    grip_force_n: float
    gripper_upper: float
    camera: Any | None = None
    info: dict[str, Any] = field(default_factory=dict)


def _pose(T: np.ndarray) -> Any:
    import sapien

    p, q = T_to_pq_wxyz(T)
    return sapien.Pose(p.astype(np.float32), q.astype(np.float32))


_PIECES_CACHE: dict[str, list[np.ndarray]] = {}
CONVEX_RATIO = 0.95
"""A mesh component whose volume is at least this fraction of its hull's counts as convex."""
COACD_PARAMS: dict[str, Any] = {"threshold": 0.05, "max_convex_hull": 16, "preprocess_mode": "auto",
                                "resolution": 2000, "mcts_nodes": 20, "mcts_iterations": 150, "mcts_max_depth": 3,
                                "merge": True, "seed": 0}
"""CoACD settings, all explicit (the seed fixes its Monte-Carlo tree search: identical pieces in every process)."""
MIN_PIECE_VOLUME_M3 = 1e-10
"""Convex pieces smaller than this (0.1 mm³: slivers) are dropped."""
MIN_COVERAGE = 0.9
"""A decomposition whose pieces hold less than this fraction of the mesh's volume, or whose bounding box misses
more than :data:`COVERAGE_TOL_M` of the mesh's, is rejected (the component's hull is used instead)."""
COVERAGE_TOL_M = 2e-3
_CACHE_FORMAT = 1


def cache_dir() -> Path | None:
    """Folder of the on-disk decomposition cache (``<cache_root()>/convex``, :func:`gflab.caching.cache_root`), or
    None when disabled (``GFLAB_CACHE_DIR=off``)."""
    from gflab.caching import cache_root

    root = cache_root()
    return None if root is None else root / "convex"


def _version(dist: str) -> str:
    try:
        from importlib.metadata import version

        return version(dist)
    except Exception:  # noqa: BLE001 - not installed / no metadata
        return "none"


def _coacd(v: np.ndarray, f: np.ndarray) -> list[np.ndarray]:
    """CoACD pieces (vertex arrays) of one mesh with :data:`COACD_PARAMS`; raises ImportError without coacd."""
    import coacd  # type: ignore[import-not-found]

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(v, np.float64), np.asarray(f, np.int64)), **COACD_PARAMS)
    return [np.asarray(p[0], np.float64) for p in parts if len(p[0]) >= 4]


def _hull_volume(pts: np.ndarray) -> float:
    import trimesh

    try:
        return float(trimesh.convex.convex_hull(pts).volume)
    except Exception:  # noqa: BLE001 - qhull errors on flat input
        return 0.0


def _checked_coacd(mesh: Any, name: str) -> tuple[list[np.ndarray], bool]:
    """CoACD pieces of one (trimesh) mesh, validated against it; returns (pieces, coacd_ran).

    Sliver pieces are dropped; the decomposition is rejected (empty list, with a warning) when the pieces hold
    less than :data:`MIN_COVERAGE` of the mesh volume or do not span its bounding box, so a degenerate result
    never turns an object into a thin or partial shape the fingers pass through.
    """
    pieces = [p for p in _coacd(mesh.vertices, mesh.faces) if _hull_volume(p) > MIN_PIECE_VOLUME_M3]
    if not pieces:
        log.warning("object %s: CoACD returned no usable piece; using the hull", name)
        return [], True
    vol = abs(float(mesh.volume)) if mesh.is_watertight else 0.0
    total = sum(_hull_volume(p) for p in pieces)  # pieces may overlap: an upper bound of their union
    allp = np.concatenate(pieces)
    lo, hi = np.asarray(mesh.bounds[0]), np.asarray(mesh.bounds[1])
    span_ok = bool(np.all(allp.min(axis=0) <= lo + COVERAGE_TOL_M) and np.all(allp.max(axis=0) >= hi - COVERAGE_TOL_M))
    if (vol > 0 and total < MIN_COVERAGE * vol) or not span_ok:
        log.warning("object %s: CoACD pieces cover %.0f %% of the mesh volume (bbox spanned: %s); using the hull",
                    name, 100 * total / vol if vol > 0 else float("nan"), span_ok)
        return [], True
    return pieces, True


def _auto_pieces(v: np.ndarray, f: np.ndarray, name: str) -> tuple[list[np.ndarray], bool]:
    """Split a mesh into connected components; convex ones become their hull, concave ones go to CoACD.

    Returns (pieces, whether CoACD ran)."""
    import trimesh

    mesh = trimesh.Trimesh(v, f, process=True)  # merge duplicated vertices so components connect
    pieces: list[np.ndarray] = []
    ran = False
    for comp in mesh.split(only_watertight=False):  # deterministic order (graph components of the face list)
        if len(comp.vertices) < 4:
            continue
        try:
            hull = comp.convex_hull
        except Exception:  # noqa: BLE001 - flat component
            continue
        if not hull.volume > MIN_PIECE_VOLUME_M3:
            continue
        convex = comp.is_watertight and abs(comp.volume) >= CONVEX_RATIO * hull.volume
        if not convex:
            parts, ran = _checked_coacd(comp, name)
            if parts:
                pieces.extend(parts)
                continue
        pieces.append(np.asarray(hull.vertices, np.float64))
    return pieces, ran


def _cache_key(mode: str, v: np.ndarray, f: np.ndarray) -> str:
    import hashlib
    import json

    h = hashlib.sha256()
    h.update(json.dumps({"format": _CACHE_FORMAT, "mode": mode, "coacd": _version("coacd"), "trimesh": _version("trimesh"), "params": COACD_PARAMS,
                         "convex_ratio": CONVEX_RATIO, "min_piece": MIN_PIECE_VOLUME_M3, "coverage": MIN_COVERAGE,
                         "coverage_tol": COVERAGE_TOL_M}, sort_keys=True).encode())
    h.update(np.ascontiguousarray(v, np.float64).tobytes())
    h.update(np.ascontiguousarray(f, np.int64).tobytes())
    return h.hexdigest()


def _cache_load(key: str) -> list[np.ndarray] | None:
    d = cache_dir()
    path = d / f"{key}.npz" if d is not None else None
    if path is None or not path.is_file():
        return None
    try:
        with np.load(path) as z:
            n = int(z["n"])
            pieces = [np.asarray(z[f"p{i}"], np.float64) for i in range(n)]
    except Exception as e:  # noqa: BLE001 - a corrupt/partial file: recompute
        log.warning("%s: unreadable decomposition cache entry (%s); recomputing", path, e)
        return None
    if not pieces or any(p.ndim != 2 or p.shape[1] != 3 or len(p) < 4 for p in pieces):
        return None
    return pieces


def _cache_store(key: str, pieces: list[np.ndarray]) -> None:
    from gflab.fileio import atomic_path

    d = cache_dir()
    if d is None:
        return
    try:
        with atomic_path(d / f"{key}.npz") as tmp, open(tmp, "wb") as fh:
            np.savez(fh, n=len(pieces), **{f"p{i}": p for i, p in enumerate(pieces)})
    except OSError as e:  # read-only home etc.: the cache is an optimisation only
        log.warning("cannot write the decomposition cache in %s: %s", d, e)


def convex_pieces(obj: SimObject) -> list[np.ndarray]:
    """Vertex sets (object frame, m) of the convex pieces of an object's collision shape.

    ``collision="hull"``: one piece, the convex hull. ``"auto"`` (default): the mesh is split into its
    connected components; each nearly convex one (volume >= 95 % of its hull's) is its hull, each
    concave one is decomposed by CoACD (when installed, else its hull) — exact and instant for the
    pybullet random objects, which are unions of convex parts; objects given by vertices only (point
    cloud clusters) are their hull. ``"coacd"``: CoACD on the whole mesh (:data:`COACD_PARAMS`: threshold
    0.05, at most 16 pieces, seed 0; about 1-2 s per mesh on this CPU).

    Deterministic: CoACD runs with a fixed seed (the same pieces in every process, whatever the thread
    count), and a decomposition CoACD produced is cached on disk (``<cache_dir()>/<sha256>.npz``, keyed by the
    mesh bytes, the mode, the coacd version and every parameter; ``GFLAB_CACHE_DIR=off`` disables it) and
    per process. A decomposition that fails or does not cover the mesh (see :func:`_checked_coacd`) falls back
    to the hull of that part.
    """
    if obj.pieces is not None:
        return [np.asarray(pc, np.float64).copy() for pc in obj.pieces]
    hull_v, _ = obj.hull()
    if obj.collision == "hull":
        return [hull_v]
    v, f = obj.load_mesh()
    if f is None or len(f) < 4:
        return [hull_v]
    key = _cache_key(obj.collision, v, f)
    if key not in _PIECES_CACHE:
        pieces = _cache_load(key)
        if pieces is None:
            ran = False
            try:
                if obj.collision == "coacd":
                    import trimesh

                    pieces, ran = _checked_coacd(trimesh.Trimesh(v, f, process=True), obj.name)
                else:
                    pieces, ran = _auto_pieces(v, f, obj.name)
            except Exception as e:  # noqa: BLE001 - optional dependency or degenerate mesh
                log.warning("object %s: convex decomposition failed (%s); using the convex hull", obj.name, e)
                pieces = []
            pieces = pieces or [hull_v]
            if ran:  # only CoACD is slow enough to be worth a file
                _cache_store(key, pieces)
        _PIECES_CACHE[key] = pieces
    return [p.copy() for p in _PIECES_CACHE[key]]


def _object_shapes(obj: SimObject, material: Any) -> tuple[list[Any], float]:
    """PhysX convex shapes of an object and their total volume (m³)."""
    import sapien

    shapes, volume = [], 0.0
    for pv in convex_pieces(obj):
        shape = sapien.physx.PhysxCollisionShapeConvexMesh(
            vertices=pv.astype(np.float32), scale=np.ones(3, np.float32), material=material)
        shapes.append(shape)
        volume += _piece_volume(pv)
    return shapes, volume


def _piece_volume(pv: np.ndarray) -> float:
    """Volume (m³) of one convex piece (V, 3): closed-form for the 8 corners of an axis-aligned box (the pieces of a
    rebuilt object, hundreds per scene), else its convex hull's."""
    import trimesh

    pv = np.asarray(pv, float)
    if _is_box(pv):
        return float(np.prod(pv.max(axis=0) - pv.min(axis=0)))
    if _is_prism(pv):
        from gflab.pointcloud.reconstruct import outline_area

        k = len(pv) // 2
        return outline_area(pv[:k, :2]) * float(pv[k, 2] - pv[0, 2])
    return float(trimesh.convex.convex_hull(pv).volume)


def _is_prism(pv: np.ndarray) -> bool:
    """Whether the points (2K, 3) are a vertical prism as :func:`gflab.pointcloud.reconstruct.piece_vertices` lays
    it out: an outline (K ≥ 3, counter-clockwise) at one height, then the same outline at a greater height."""
    pv = np.asarray(pv, float)
    if pv.ndim != 2 or pv.shape[1] != 3 or len(pv) < 6 or len(pv) % 2:
        return False
    k = len(pv) // 2
    lo, hi = pv[:k], pv[k:]
    if not (np.array_equal(lo[:, :2], hi[:, :2]) and (lo[:, 2] == lo[0, 2]).all() and (hi[:, 2] == hi[0, 2]).all()
            and hi[0, 2] > lo[0, 2]):
        return False
    x, y = lo[:, 0], lo[:, 1]
    return float(x @ np.roll(y, -1) - y @ np.roll(x, -1)) > 0


@functools.lru_cache(maxsize=64)
def _prism_faces(k: int) -> np.ndarray:
    """(4K − 4, 3) outward triangles of a :func:`_is_prism` layout of 2K vertices: fans on the bottom (0..K−1) and
    the top (K..2K−1), two triangles per side."""
    fan = np.array([[0, i, i + 1] for i in range(1, k - 1)], np.int64)
    sides = []
    for i in range(k):
        j = (i + 1) % k
        sides += [[i, j, k + j], [i, k + j, k + i]]
    faces = np.concatenate([fan[:, ::-1], fan + k, np.array(sides, np.int64)])
    faces.flags.writeable = False  # shared by every prism of k corners
    return faces


def _is_box(pv: np.ndarray) -> bool:
    """Whether the points (V, 3) are exactly the 8 corners of an axis-aligned box, each once."""
    pv = np.asarray(pv, float)
    if pv.shape != (8, 3):
        return False
    lo, hi = pv.min(axis=0), pv.max(axis=0)
    codes = (pv > (lo + hi) / 2) @ np.array([4, 2, 1])
    return bool(((pv == lo) | (pv == hi)).all() and np.bincount(codes, minlength=8).max() == 1 and (hi > lo).all())


def pieces_mesh(pieces: Sequence[np.ndarray]) -> Any:
    """One ``trimesh.Trimesh`` of a reconstruction's convex pieces (object frame): a box for each piece that is an
    axis-aligned box (:func:`_is_box`), else the piece's hull. Pieces that are all boxes (a height-map
    reconstruction: hundreds per scene) are built at once: the vertices, faces and face normals
    ``trimesh.util.concatenate`` of ``trimesh.creation.box`` meshes gives, without making a mesh per piece."""
    import trimesh

    pieces = [np.asarray(pc, float) for pc in pieces]
    boxes = [_is_box(pc) for pc in pieces]
    if len(pieces) >= 2 and not all(boxes) and all(b or _is_prism(pc) for b, pc in zip(boxes, pieces)):
        return _columns_mesh(pieces, boxes)
    if len(pieces) < 2 or not all(boxes):
        return trimesh.util.concatenate([
            trimesh.creation.box(bounds=np.stack([pc.min(axis=0), pc.max(axis=0)])) if _is_box(pc)
            else trimesh.convex.convex_hull(pc) for pc in pieces])
    unit = trimesh.creation.box(bounds=np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]))
    lo = np.stack([pc.min(axis=0) for pc in pieces])
    hi = np.stack([pc.max(axis=0) for pc in pieces])
    # trimesh.creation.box(bounds=...): the unit cube's corners times the extents (max - min), plus min
    v = np.asarray(unit.vertices, float)[None] * (hi - lo)[:, None, :] + lo[:, None, :]
    f = np.asarray(unit.faces, np.int64)[None] + (8 * np.arange(len(pieces), dtype=np.int64))[:, None, None]
    fn = np.broadcast_to(np.asarray(unit.face_normals, float), (len(pieces), *unit.face_normals.shape))
    return trimesh.Trimesh(vertices=v.reshape(-1, 3), faces=f.reshape(-1, 3), face_normals=fn.reshape(-1, 3),
                           process=False)


def _columns_mesh(pieces: list[np.ndarray], boxes: list[bool]) -> Any:
    """One ``trimesh.Trimesh`` of height-map columns, each an axis-aligned box (``boxes``) or a prism
    (:func:`_is_prism`), its vertices as they are and its faces laid out at once (no mesh per piece)."""
    import trimesh

    unit = trimesh.creation.box(bounds=np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]))
    uv, uf = np.asarray(unit.vertices, float), np.asarray(unit.faces, np.int64)
    verts, faces, n = [], [], 0
    for pc, is_box in zip(pieces, boxes):
        if is_box:
            lo, hi = pc.min(axis=0), pc.max(axis=0)
            v, f = uv * (hi - lo) + lo, uf
        else:
            v, f = pc, _prism_faces(len(pc) // 2)
        verts.append(v)
        faces.append(f + n)
        n += len(v)
    return trimesh.Trimesh(vertices=np.concatenate(verts), faces=np.concatenate(faces), process=False)


def _object_visual(obj: SimObject) -> Any:
    import sapien
    import trimesh

    if obj.pieces is not None:  # a reconstruction: draw its pieces, not their hull
        mesh = pieces_mesh(obj.pieces)
    else:
        v, f = obj.load_mesh()
        if f is None:
            v, f = obj.hull()
        mesh = trimesh.Trimesh(v, f, process=False)
    color = list(obj.meta.get("color", (0.85, 0.45, 0.15))) + [1.0]
    mat = sapien.render.RenderMaterial(base_color=color[:4])
    shape = sapien.render.RenderShapeTriangleMesh(
        vertices=np.asarray(mesh.vertices, np.float32), triangles=np.asarray(mesh.faces, np.uint32),
        normals=np.asarray(mesh.vertex_normals, np.float32), uvs=np.zeros((len(mesh.vertices), 2), np.float32),
        material=mat)
    body = sapien.render.RenderBodyComponent()
    body.attach(shape)
    return body


def build_scene(objects: list[SimObject], robot: SimRobot, q0: np.ndarray, gripper_open0: float, *,
                timestep: float = 1 / 500, table_z: float = 0.0, render: bool = False,
                camera_target: np.ndarray | None = None, image_size: tuple[int, int] = (160, 120),
                camera_pose: np.ndarray | None = None, camera_fovy: float = np.deg2rad(55.0),
                camera_shader: str = "trivial",
                grip_force_n: float | None = None, robot_friction: float = ROBOT_FRICTION,
                arm_stiffness: float = ARM_STIFFNESS,
                arm_damping: float = ARM_DAMPING) -> SimScene:
    """A fresh scene with the table plane, the robot at ``q0`` (6,) rad / ``gripper_open0`` m and the objects.

    Args:
        objects: bodies to add (dynamic, convex collision, equal static/dynamic friction).
        robot: which URDF and joint names.
        q0: (6,) initial arm configuration, rad.
        gripper_open0: initial jaw opening, m (each finger at half of it).
        timestep: physics step, s (1/500 s: coarser steps let bad grasps succeed).
        table_z: height of the table plane in the base frame, m.
        render: add a RenderSystem and a camera (requires Vulkan; load the visual URDF).
        camera_target: (3,) point the camera looks at (base frame).
        camera_pose: 4×4 ``T_base_camera`` of an OpenCV camera to render from instead (e.g. a capture's camera),
            with vertical field of view ``camera_fovy`` (rad).
        camera_shader: SAPIEN shader of that camera ("trivial": fast flat colours; "default": lit).
        image_size: (width, height) of rendered frames, pixels.
        grip_force_n: the gripper leader's force limit, N (None: the URDF effort, else 40 N).
        robot_friction: static = dynamic friction of every robot link.
    """
    import sapien

    systems: list[Any] = [sapien.physx.PhysxCpuSystem()]
    if render:
        systems.append(sapien.render.RenderSystem())
    scene = sapien.Scene(systems)
    scene.set_timestep(timestep)
    table_mat = sapien.physx.PhysxMaterial(TABLE_FRICTION, TABLE_FRICTION, 0.0)
    scene.add_ground(altitude=table_z, render=render, material=table_mat)
    rb = _load_robot(scene, robot, render, robot_friction, grip_force_n, arm_stiffness, arm_damping)
    _set_initial_configuration(rb, robot, q0, gripper_open0)
    links = list(rb.art.get_links())
    by_name = {lk.name: lk for lk in links}
    for n in (*robot.finger_links, robot.tcp_link):
        if n not in by_name:
            raise GflabError(f"{rb.urdf}: link {n!r} not found (links: {sorted(by_name)})")
    bodies = _add_objects(scene, objects, set(by_name), render)
    camera = None
    if render:
        camera = _add_camera(scene, camera_target, camera_pose, camera_fovy, camera_shader, image_size)
    return SimScene(
        scene=scene, robot=rb.art, arm_joints=rb.arm, gripper_joint=rb.grip, follower_joint=rb.follower,
        joint_names=rb.joint_names, link_names=[lk.name for lk in links], links=links,
        finger_links=[by_name[n] for n in robot.finger_links], tcp_link=by_name[robot.tcp_link],
        objects=list(objects), object_bodies=bodies, grip_force_n=rb.grip_force_n, gripper_upper=rb.upper,
        camera=camera, info={"urdf": str(rb.urdf), "object_masses_kg": [float(getattr(b, "mass", 0.0)) for b in bodies]},
    )


@dataclass
class _LoadedRobot:
    """The robot articulation of a scene and its driven joints."""

    art: Any
    urdf: Path
    arm: list[Any]
    grip: Any
    follower: Any
    joint_names: list[str]
    grip_force_n: float
    upper: float


def _load_robot(scene: Any, robot: SimRobot, render: bool, robot_friction: float, grip_force_n: float | None,
                arm_stiffness: float, arm_damping: float) -> _LoadedRobot:
    """Load the robot URDF (fixed root at the base origin) and set its drives: the arm's PD drives with the URDF's
    efforts as force limits, the gripper leader's drive (``grip_force_n``, else the URDF effort, else
    :data:`DEFAULT_GRIP_FORCE`), the mimic follower undriven."""
    import sapien

    urdf = Path(robot.render_urdf_path if (render and robot.render_urdf_path) else robot.urdf_path)
    if not urdf.is_file():
        raise GflabError(f"{urdf}: robot URDF not found")
    loader = scene.create_urdf_loader()
    loader.fix_root_link = True
    loader.set_material(robot_friction, robot_friction, 0.0)
    art = loader.load(str(urdf))
    if art is None:
        raise GflabError(f"{urdf}: SAPIEN could not load the robot")
    art.set_root_pose(sapien.Pose())
    limits = urdf_joint_limits(urdf)
    active = {j.name: j for j in art.get_active_joints()}
    missing = [n for n in (*robot.arm_joints, robot.gripper_joint) if n not in active]
    if missing:
        raise GflabError(f"{urdf}: joints {missing} not found among active joints {sorted(active)}")
    arm = [active[n] for n in robot.arm_joints]
    for j in arm:
        eff = limits.get(j.name, {}).get("effort", float("nan"))
        force = eff if np.isfinite(eff) and eff > 0 else 1e6
        j.set_drive_properties(arm_stiffness, arm_damping, force_limit=force, mode="force")
    grip = active[robot.gripper_joint]
    eff = limits.get(robot.gripper_joint, {}).get("effort", float("nan"))
    force = float(grip_force_n) if grip_force_n is not None else (eff if np.isfinite(eff) and eff > 0
                                                                  else DEFAULT_GRIP_FORCE)
    grip.set_drive_properties(GRIPPER_STIFFNESS, GRIPPER_DAMPING, force_limit=force, mode="force")
    follower = active.get(robot.follower_joint) if robot.follower_joint else None
    if follower is not None:
        follower.set_drive_properties(0.0, 0.0, force_limit=0.0, mode="force")  # moved by the mimic tendon
    return _LoadedRobot(art=art, urdf=urdf, arm=arm, grip=grip, follower=follower,
                        joint_names=[j.name for j in art.get_active_joints()], grip_force_n=force,
                        upper=float(grip.get_limits()[0][1]))


def _set_initial_configuration(rb: _LoadedRobot, robot: SimRobot, q0: np.ndarray, gripper_open0: float) -> None:
    """Put the robot at ``q0`` (6,) rad with each finger at half of ``gripper_open0`` m, at rest, drives on target."""
    names = rb.joint_names
    qpos = np.zeros(len(names))
    for n, v in zip(robot.arm_joints, np.asarray(q0, float)):
        qpos[names.index(n)] = v
    half = float(np.clip(gripper_open0 / 2.0, 0.0, rb.upper))
    qpos[names.index(robot.gripper_joint)] = half
    if rb.follower is not None:
        qpos[names.index(rb.follower.name)] = half
    rb.art.set_qpos(qpos.astype(np.float32))
    rb.art.set_qvel(np.zeros(len(names), np.float32))
    for n, j in zip(robot.arm_joints, rb.arm):
        j.set_drive_target(float(qpos[names.index(n)]))
    rb.grip.set_drive_target(half)


def _add_objects(scene: Any, objects: list[SimObject], link_names: set[str], render: bool) -> list[Any]:
    """Add each object as a dynamic body (convex pieces, its friction, its mass or density), or as a static one when
    ``meta["static"]`` (a bin wall: an obstacle nothing moves); returns the bodies."""
    import sapien

    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        raise GflabError(f"object names must be unique, got {names}")
    clash = set(names) & link_names
    if clash:
        raise GflabError(f"object names {sorted(clash)} clash with robot link names")
    bodies = []
    for obj in objects:
        mat = sapien.physx.PhysxMaterial(obj.friction, obj.friction, 0.0)
        shapes, volume = _object_shapes(obj, mat)
        density = obj.mass / volume if obj.mass is not None else obj.density
        static = bool(obj.meta.get("static"))
        comp = sapien.physx.PhysxRigidStaticComponent() if static else sapien.physx.PhysxRigidDynamicComponent()
        for s in shapes:
            if not static:
                s.set_density(density)
            comp.attach(s)
        ent = sapien.Entity()
        ent.name = obj.name
        ent.add_component(comp)
        if render:
            ent.add_component(_object_visual(obj))
        ent.set_pose(_pose(obj.T_base_object))
        scene.add_entity(ent)
        bodies.append(comp)
    return bodies


def _add_camera(scene: Any, camera_target: np.ndarray | None, camera_pose: np.ndarray | None, camera_fovy: float,
                camera_shader: str, image_size: tuple[int, int]) -> Any:
    """Lights and one camera: at ``camera_pose`` (4×4 OpenCV ``T_base_camera``), else looking at ``camera_target``
    from the front right; the shader is set for this camera only (SAPIEN's shader directory is process-wide)."""
    import sapien

    scene.set_ambient_light([0.4, 0.4, 0.4])
    scene.add_directional_light([0.3, 0.2, -1.0], [0.7, 0.7, 0.7])
    target = np.asarray(camera_target if camera_target is not None else [0.3, 0.0, 0.05], float)
    target = target + np.array([0.0, 0.0, 0.12])  # frame the gripper and the object, not the floor
    T_cv = look_at(target + np.array([0.30, -0.45, 0.22]), target) if camera_pose is None else np.asarray(
        camera_pose, float)
    # SAPIEN cameras: x forward, y left, z up  <-  OpenCV: z forward, x right, y down.
    R_cv_sapien = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    w, h = image_size
    previous_shader = sapien.render.get_camera_shader_dir()
    sapien.render.set_camera_shader_dir(camera_shader)
    try:
        camera = scene.add_camera("replay_cam", int(w), int(h), float(camera_fovy), 0.01, 5.0)
    finally:
        sapien.render.set_camera_shader_dir(previous_shader)
    camera.entity.set_pose(_pose(T_cv @ make_T(R_cv_sapien)))
    return camera
