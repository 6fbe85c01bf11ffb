"""Objects for the physics replay: what to put on the table, from ground truth or from point clouds.

A :class:`SimObject` is a rigid body given either by vertices in its own frame or by a mesh file, placed
at ``T_base_object`` in the robot base frame (the table top is the plane z = 0 of the base frame, unless
told otherwise). Its collision shape is made of PhysX convex meshes: by default (``collision="auto"``)
one per convex connected component of the mesh and a CoACD decomposition of each concave component
(optional ``coacd`` package; its hull without it); ``"hull"`` gives one convex hull (always the case for
objects given by vertices only, e.g. point-cloud clusters); ``"coacd"`` decomposes the whole mesh.

Only numpy is imported at module level (trimesh/scipy are imported inside functions).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from gflab.errors import CaptureError, GflabError
from gflab.geometry import make_T
from gflab.materials import NOMINAL_DENSITY, OBJECT_FRICTION
from gflab.pointcloud.reconstruct import MIN_OBJECT_HEIGHT_M

if TYPE_CHECKING:  # pragma: no cover
    from gflab.types import SceneGeometry

log = logging.getLogger(__name__)

#: Density (kg/m³) and friction of objects without their own: :mod:`gflab.materials`.
DEFAULT_DENSITY = NOMINAL_DENSITY
DEFAULT_FRICTION = OBJECT_FRICTION


@dataclass(frozen=True)
class SimObject:
    """A rigid object to simulate.

    Attributes:
        name: unique id (the scene.json object id, or ``cluster_<i>``).
        T_base_object: 4×4 pose of the object frame in the robot base frame.
        vertices: (N, 3) float vertices in the object frame, metres (None when ``mesh_path`` is given).
        mesh_path: a mesh file (OBJ/STL/PLY/...) whose vertices are in the object frame, metres.
        faces: optional (F, 3) triangle indices into ``vertices`` (only used for rendering; the convex
            hull is rendered when absent).
        density: kg/m³, used when ``mass`` is None.
        mass: kg; when given, the density is set so that the collision volume weighs this much.
        friction: static = dynamic friction coefficient.
        is_target: mark this object as the one to grasp (otherwise the object nearest the grasp pose).
        collision: "auto" (convex parts of the mesh; CoACD for concave parts when installed), "hull"
            (one convex hull) or "coacd" (CoACD on the whole mesh); see :func:`gflab.sim.scene.convex_pieces`.
        scale: (3,) scale applied to the mesh vertices (object frame).
        pieces: explicit convex collision pieces, each a (K, 3) vertex set in the object frame (e.g. the columns of
            a height-map reconstruction); when given they are the collision shape (``vertices`` = their union).
    """

    name: str
    T_base_object: np.ndarray
    vertices: np.ndarray | None = None
    mesh_path: str | None = None
    faces: np.ndarray | None = None
    density: float = DEFAULT_DENSITY
    mass: float | None = None
    friction: float = DEFAULT_FRICTION
    is_target: bool = False
    collision: Literal["auto", "hull", "coacd"] = "auto"
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    meta: dict[str, Any] = field(default_factory=dict)
    pieces: tuple[np.ndarray, ...] | None = None

    def __post_init__(self) -> None:
        T = np.asarray(self.T_base_object, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise GflabError(f"object {self.name!r}: T_base_object must be a finite 4x4 matrix, got shape {T.shape}")
        object.__setattr__(self, "T_base_object", T)
        if (self.vertices is None) == (self.mesh_path is None):
            raise GflabError(f"object {self.name!r}: give exactly one of vertices or mesh_path")
        if self.vertices is not None:
            v = np.asarray(self.vertices, dtype=np.float64)
            if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4 or not np.all(np.isfinite(v)):
                raise GflabError(f"object {self.name!r}: vertices must be a finite (N>=4, 3) array, got {v.shape}")
            object.__setattr__(self, "vertices", v)
        if self.mass is not None and not self.mass > 0:
            raise GflabError(f"object {self.name!r}: mass must be > 0 kg, got {self.mass}")
        if not self.density > 0:
            raise GflabError(f"object {self.name!r}: density must be > 0 kg/m³, got {self.density}")

    def load_mesh(self) -> tuple[np.ndarray, np.ndarray | None]:
        """The object's (scaled) vertices (N, 3) and faces (F, 3) or None, in the object frame, metres."""
        if self.vertices is not None:
            v, f = self.vertices, self.faces
        else:
            import trimesh

            path = Path(self.mesh_path)  # type: ignore[arg-type]
            if not path.is_file():
                raise CaptureError(f"{path}: object {self.name!r} mesh file is missing")
            try:
                mesh = trimesh.load(path, force="mesh", process=False)
            except Exception as e:  # noqa: BLE001 - trimesh raises many types
                raise CaptureError(f"{path}: cannot read the mesh of object {self.name!r}: {e}") from e
            v = np.asarray(mesh.vertices, dtype=np.float64)
            f = np.asarray(mesh.faces, dtype=np.int64) if len(mesh.faces) else None
            if len(v) < 4 or not np.all(np.isfinite(v)):
                raise CaptureError(f"{path}: object {self.name!r} mesh has {len(v)} vertices (needs >= 4 finite)")
        return v * np.asarray(self.scale, dtype=np.float64), f

    def hull(self) -> tuple[np.ndarray, np.ndarray]:
        """Convex hull of the object: vertices (H, 3) and outward triangles (T, 3), object frame (computed once per
        object: the replay asks for it to place the walls, to shape and to draw them; copies are returned)."""
        cached = self.__dict__.get("_hull")
        if cached is None:
            cached = self._convex_hull()
            object.__setattr__(self, "_hull", cached)  # frozen: the fields stay as they are; this is a cache
        return cached[0].copy(), cached[1].copy()

    def _convex_hull(self) -> tuple[np.ndarray, np.ndarray]:
        import trimesh

        v, _ = self.load_mesh()
        try:
            h = trimesh.convex.convex_hull(v)
        except Exception as e:  # noqa: BLE001 - qhull errors on flat input
            raise GflabError(f"object {self.name!r}: degenerate (flat) geometry, no convex hull: {e}") from e
        if not h.volume > 1e-9:
            raise GflabError(f"object {self.name!r}: convex hull has no volume ({h.volume:.3g} m³)")
        return np.asarray(h.vertices, float), np.asarray(h.faces, np.int64)

    def vertices_base(self) -> np.ndarray:
        """Hull vertices (H, 3) in the base frame, metres."""
        from gflab.geometry import transform_points

        return transform_points(self.T_base_object, self.hull()[0])


def _get(d: dict[str, Any], *keys: str, default: Any = None) -> Any:
    for k in keys:
        if k in d:
            return d[k]
    return default


def objects_from_scene_json(capture_dir: str | Path, *, density: float = DEFAULT_DENSITY,
                            friction: float = DEFAULT_FRICTION) -> list[SimObject]:
    """Read the true objects of a synthetic capture (``<capture_dir>/scene.json``).

    Accepted layout (tolerant of a few key aliases)::

        {"objects": [{"id": "obj0", "mesh": "meshes/obj0.obj", "T_base_object": [[...4x4...]],
                      "mass_kg": 0.05, "target": false}, ...]}

    (as written by :mod:`gflab.data.synth.captures`). ``objects`` may also be a dict id -> record. The
    mesh defaults to ``meshes/<id>.obj`` inside the capture folder; its vertices are in the object frame,
    metres, already scaled (a record's ``scale`` is informative and NOT applied; an explicit
    ``mesh_scale`` is); ``T_base_object`` (alias ``pose``, ``T``) is in the robot base frame whose z = 0
    plane is the table top. ``mass_kg`` (alias ``mass``) is optional (else ``density``);
    ``target``/``is_target`` marks the object to grasp.

    A dense scene's ``support.static_boxes`` (``{"name", "center", "half_extents"}``, base frame, m) that rise above
    the table plane (a tote's walls) follow the objects as static bodies ``support_<k>`` (``meta["static"]``); the
    boxes at or below it (a tote's floor, a small table's top, legs and the floor under it) are the simulator's
    table.

    Raises:
        CaptureError: missing/invalid scene.json, mesh or pose (the message names the file).
    """
    capture_dir = Path(capture_dir)
    path = capture_dir / "scene.json"
    if not path.is_file():
        raise CaptureError(f"{path}: no scene.json (only synthetic captures carry true object meshes)")
    try:
        scene = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise CaptureError(f"{path}: cannot parse scene.json: {e}") from e
    raw = scene.get("objects") if isinstance(scene, dict) else None
    if isinstance(raw, dict):
        raw = [dict(v, id=v.get("id", k)) for k, v in raw.items()]
    if not isinstance(raw, list) or not raw:
        raise CaptureError(f"{path}: expected a non-empty 'objects' list")
    out: list[SimObject] = []
    for i, rec in enumerate(raw):
        if not isinstance(rec, dict):
            raise CaptureError(f"{path}: objects[{i}] is not an object")
        oid = str(_get(rec, "id", "name", "object_id", default=f"obj{i}"))
        mesh_rel = _get(rec, "mesh", "mesh_path", "mesh_file", default=f"meshes/{oid}.obj")
        mesh_path = Path(mesh_rel)
        if not mesh_path.is_absolute():
            mesh_path = capture_dir / mesh_path
        if not mesh_path.is_file():
            raise CaptureError(f"{mesh_path}: mesh of object {oid!r} listed in {path} is missing")
        T = _get(rec, "T_base_object", "pose", "T")
        try:
            T = np.asarray(T, dtype=np.float64)
        except (TypeError, ValueError):
            T = np.zeros(0)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise CaptureError(f"{path}: object {oid!r} needs a finite 4x4 'T_base_object', got {T.shape}")
        scale = _get(rec, "mesh_scale", default=1.0)  # gflab's synth meshes are already scaled ("scale" is info)
        scale = tuple(float(s) for s in np.broadcast_to(np.asarray(scale, float), (3,)))
        mass = _get(rec, "mass_kg", "mass")
        out.append(SimObject(
            name=oid, T_base_object=T, mesh_path=str(mesh_path),
            density=float(_get(rec, "density", default=density)),
            mass=float(mass) if mass is not None else None, friction=friction,
            is_target=bool(_get(rec, "target", "is_target", default=False)), scale=scale,  # type: ignore[arg-type]
        ))
    return out + _support_walls(scene.get("support"), path)


def _support_walls(support: Any, path: Path) -> list[SimObject]:
    """The static boxes of a scene.json ``support`` that rise above the table plane, as static bodies."""
    if not isinstance(support, dict):
        return []
    out: list[SimObject] = []
    for k, b in enumerate(support.get("static_boxes") or []):
        try:
            c, h = np.asarray(b["center"], float).reshape(3), np.asarray(b["half_extents"], float).reshape(3)
        except (KeyError, TypeError, ValueError):
            raise CaptureError(f"{path}: support.static_boxes[{k}] needs 'center' and 'half_extents' (3 numbers each)")
        if not (np.all(np.isfinite(c)) and np.all(h > 0)):
            raise CaptureError(f"{path}: support.static_boxes[{k}] is not a finite box with positive extents")
        if c[2] + h[2] <= 1e-3:
            continue  # at or below the table plane: the simulator's table stands for it
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * h
        out.append(SimObject(name=f"support_{k}", T_base_object=make_T(p=c), vertices=corners, collision="hull",
                             meta={"source": "support", "what": str(b.get("name", "")), "static": True,
                                   "color": (0.55, 0.55, 0.6)}))
    return out


def objects_from_clusters(cluster_points_base: list[np.ndarray], table_z: float = 0.0, *,
                          density: float | None = None, friction: float = DEFAULT_FRICTION,
                          min_height: float = MIN_OBJECT_HEIGHT_M, names: list[str] | None = None,
                          method: Literal["heightmap", "hull"] = "heightmap",
                          camera: np.ndarray | None = None) -> list[SimObject]:
    """Objects reconstructed from point-cloud clusters (real captures), standing on the table ``z = table_z``.

    ``method="heightmap"`` (default, :mod:`gflab.pointcloud.reconstruct`): a height map of each cluster extruded down to the
    table, one box per run of similar columns — concavities the camera saw are kept (a bowl stays open); an object
    standing on another (:func:`gflab.pointcloud.reconstruct.stack_supports`) is extruded down to the top of the one
    below instead, which reaches up under it, so a tower is several bodies and the top one can be lifted off (its
    ``meta["stands_on"]`` names the one below); the mass is
    the reconstruction's volume × the nominal density within its bounds (:mod:`gflab.materials`) (``density``
    overrides the density, unbounded). ``method="hull"``: the convex hull of the points and their projections onto
    the table (solid; the earlier behaviour), mass from ``density`` (default :data:`DEFAULT_DENSITY`).

    With ``camera`` (3,) (the camera's position, base frame) the height map also covers the space just behind the
    visible surface (:func:`gflab.pointcloud.occlusion.hidden_points`), as the gripper check does. The height maps
    share one grid and no two objects overlap (:func:`gflab.pointcloud.reconstruct.scene_object_pieces`).

    The object frame is axis-aligned with the base frame, origin at the cluster's centroid in xy and on the table (on
    the object below, for a stacked one).

    Raises:
        GflabError: a cluster with fewer than 3 finite points above the table or no extent in xy.
    """
    from scipy.spatial import ConvexHull, QhullError

    from gflab.pointcloud.reconstruct import piece_vertices, reconstructed_mass, scene_object_pieces, stack_supports

    clean: list[np.ndarray] = []
    all_names = [names[i] if names is not None else f"cluster_{i}" for i in range(len(cluster_points_base))]
    for name, pts in zip(all_names, cluster_points_base):
        p = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
        p = p[np.all(np.isfinite(p), axis=1)]
        if len(p) < 3:
            raise GflabError(f"cluster {name!r}: needs at least 3 finite points, got {len(p)}")
        clean.append(p)
    supports = stack_supports(clean, table_z) if method == "heightmap" else None
    scene_columns = scene_object_pieces(clean, table_z, camera=camera, min_height_m=min_height, names=all_names,
                                        supports=supports) if method == "heightmap" else None
    out: list[SimObject] = []
    for i, (name, p) in enumerate(zip(all_names, clean)):
        n_pts = int(len(p))
        if scene_columns is not None and supports is not None:
            columns = scene_columns[i]
            base_z, under = supports[i]
            corners = [piece_vertices(*c) for c in columns]
            allv = np.concatenate(corners)
            origin = np.array([allv[:, 0].mean(), allv[:, 1].mean(), base_z])
            pieces = tuple(v - origin for v in corners)
            mass = reconstructed_mass(columns) if density is None else None
            T = np.eye(4)
            T[:3, 3] = origin
            out.append(SimObject(name=name, T_base_object=T, vertices=allv - origin, pieces=pieces, mass=mass,
                                 density=density or DEFAULT_DENSITY, friction=friction,
                                 meta={"source": "cluster", "reconstruction": "heightmap", "n_points": n_pts,
                                       "n_boxes": len(columns),
                                       "stands_on": None if under is None else all_names[under]}))
            continue
        p[:, 2] = np.maximum(p[:, 2], table_z)
        if p[:, 2].max() - table_z < min_height:
            top = p.copy()
            top[:, 2] = table_z + min_height
            p = np.concatenate([p, top])
        foot = p.copy()
        foot[:, 2] = table_z
        allp = np.concatenate([p, foot])
        try:
            hull = ConvexHull(allp)
        except QhullError as e:
            raise GflabError(f"cluster {name!r}: points have no extent on the table (flat/collinear): {e}") from e
        v = allp[hull.vertices]
        origin = np.array([v[:, 0].mean(), v[:, 1].mean(), table_z])
        T = np.eye(4)
        T[:3, 3] = origin
        out.append(SimObject(name=name, T_base_object=T, vertices=v - origin, density=density or DEFAULT_DENSITY,
                             friction=friction, meta={"source": "cluster", "reconstruction": "hull",
                                                      "n_points": n_pts}))
    return out


@dataclass(frozen=True)
class ReplayScene:
    """What a replay puts in the simulator: the objects, where they came from (``"scene.json"`` or ``"clusters"``)
    and the height of the table top in the base frame, metres (pass it to ``replay_plan(table_z=...)``)."""

    objects: list[SimObject]
    source: str
    table_z: float


def objects_for_replay(geometry: "SceneGeometry", capture_dir: str | Path | None = None, *,
                       calibrated: bool = False) -> ReplayScene:
    """The scene to replay a grasp in.

    A synthetic capture with a calibrated ``T_base_camera`` has true meshes in ``scene.json`` (base frame, table at
    z = 0): those are used. Otherwise each object cluster of ``geometry`` (base frame) is rebuilt by
    :func:`objects_from_clusters` (height map of what the camera saw, on one grid for the whole scene so that no two
    objects overlap, stacked objects one on the other) on the table plane at :func:`table_height`, where the
    simulator's table goes too, and the container walls the wall filter left out of the objects are added as static
    bodies (:func:`wall_objects`), after the objects, without the wall pieces that would overlap an object (PhysX
    would push the object out of them). The space
    just behind the visible surface is not added: on synthetic development scenes (``gflab bench sim --n 30 --seed 1
    --compare-reconstruction``) the replay rebuilt without it agreed with the true meshes as often (89.7 % against
    89.3 %) and the planner, which checks the fingers against the same boxes, kept one more good grasp (26 against 25
    of 30 lifted with the true meshes).
    """
    if has_true_meshes(capture_dir, calibrated):
        return ReplayScene(objects_from_scene_json(capture_dir), "scene.json", 0.0)
    key = _geometry_key(geometry)
    if key not in _REBUILT:  # the replay and the recording of one run ask for the same scene
        z = table_height(geometry)
        objects = objects_from_clusters(list(geometry.object_points), table_z=z, names=list(geometry.object_names))
        if len(_REBUILT) >= 4:
            _REBUILT.clear()
        _REBUILT[key] = (objects + _clear_of(wall_objects(geometry), objects), z)
    rebuilt, z = _REBUILT[key]
    return ReplayScene(list(rebuilt), "clusters", z)


#: Rebuilt scenes by their geometry's content (:func:`_geometry_key`); the SimObjects are frozen, so sharing is safe.
_REBUILT: dict[str, tuple[list[SimObject], float]] = {}


def _geometry_key(geometry: "SceneGeometry") -> str:
    """A digest of everything :func:`objects_for_replay` rebuilds a scene from (:func:`gflab.caching.content_key`)."""
    from gflab.caching import content_key

    return content_key(geometry.points, geometry.table_normal, geometry.table_origin, geometry.camera_position,
                       list(geometry.object_points), list(geometry.object_names))


def has_true_meshes(capture_dir: str | Path | None, calibrated: bool) -> bool:
    """Whether :func:`objects_for_replay` replays in a capture's true meshes (a calibrated synthetic capture with a
    ``scene.json``) rather than in the objects rebuilt from its cloud."""
    return bool(calibrated and capture_dir is not None and (Path(capture_dir) / "scene.json").exists())


def _aabbs(obj: SimObject) -> tuple[np.ndarray, np.ndarray]:
    """Base-frame axis-aligned boxes of an object's collision pieces (its hull without pieces): lo (N, 3), hi (N, 3),
    one row per piece."""
    from gflab.geometry import transform_points

    parts = [np.asarray(pv, float) for pv in (obj.pieces if obj.pieces is not None else [obj.hull()[0]])]
    P = transform_points(np.asarray(obj.T_base_object, float), np.concatenate(parts))
    starts = np.cumsum([0] + [len(pv) for pv in parts[:-1]])
    return np.minimum.reduceat(P, starts, axis=0), np.maximum.reduceat(P, starts, axis=0)


def _clear_of(walls: list[SimObject], objects: list[SimObject], tol: float = 1e-4) -> list[SimObject]:
    """The ``walls`` whose box overlaps no collision piece of ``objects`` by more than ``tol`` on every axis."""
    if not objects:
        return list(walls)
    boxes = [_aabbs(o) for o in objects]
    lo, hi = np.concatenate([b[0] for b in boxes]), np.concatenate([b[1] for b in boxes])
    kept = []
    for w in walls:
        wlo, whi = _aabbs(w)  # a wall is one box: rows (1, 3)
        if not np.any(np.all(np.minimum(whi, hi) - np.maximum(wlo, lo) > tol, axis=1)):
            kept.append(w)
    return kept


def wall_objects(geometry: "SceneGeometry") -> list[SimObject]:
    """The container walls of a captured scene (:func:`gflab.pointcloud.reconstruct.scene_walls`: what the wall filter
    left out of the objects) as bodies of the replay, one per straight piece, named ``wall_<k>``: boxes from the table
    up, ``meta["static"]`` True: the simulator makes them static bodies (``mass`` :data:`WALL_MASS_KG` is only
    recorded), the perturbed trials leave them where they were seen, and the replay never takes one for its target
    (:func:`gflab.sim.replay.pick_target`). They are obstacles, never graspable: no grasp candidate is made on them
    (they are not objects of the detection). None on a table that is not level (see :func:`table_height`)."""
    from gflab.pointcloud.reconstruct import WALL_MASS_KG, scene_walls

    n = geometry.table_normal
    if n is None or float(np.asarray(n)[2]) < np.cos(np.radians(5.0)):
        return []  # the simulator's table is level: walls of a tilted one would not stand on it
    out = []
    for w in scene_walls(geometry):
        v = w.vertices()
        origin = np.array([v[:, 0].mean(), v[:, 1].mean(), v[:, 2].min()])
        T = np.eye(4)
        T[:3, 3] = origin
        out.append(SimObject(name=w.name, T_base_object=T, vertices=v - origin, mass=WALL_MASS_KG,
                             collision="hull", meta={"source": "wall", "static": True, "color": (0.55, 0.55, 0.6)}))
    return out


def table_height(geometry: "SceneGeometry") -> float:
    """Height (base z, m) of the scene's table plane: its offset when it is level (normal within 5° of base z; a
    virtual mounting stands on it, so 0), else 0 (the base's own floor)."""
    n = geometry.table_normal
    if n is None or float(np.asarray(n)[2]) < np.cos(np.radians(5.0)):
        return 0.0
    return geometry.table_offset
