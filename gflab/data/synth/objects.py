"""The synthetic object catalogue and its fixed object-wise split.

Object ids:

- ``rnd-NNN`` (NNN = 000..999): pybullet_data's ``random_urdfs/NNN/NNN.obj`` meshes (procedurally
  generated blobs shipped inside the ``pybullet`` wheel).
- ``proc-NNN`` (NNN = 000..499; up to 1999 in the large catalogue, ``gflab synth --catalogue large``): procedural
  shapes made with trimesh from a seed derived from NNN alone (boxes, cylinders, capsules, ellipsoids, spheres,
  L/T/U/cross extrusions, rings, prisms, tori).
- ``home-NNN`` (NNN = 000..299; up to 1199 in the large catalogue): procedural members of the families real
  tabletops hold (cans, bottles, bowls, plates, mugs with handles, cups, packages, tools with a handle and a
  head), revolved or assembled with trimesh.

Split (fixed, independent of any dataset seed): an id whose number ends in 0 is ``test``, every other id
is ``train``. So no object appears in both splits.

Meshes are returned *normalised*: origin at the centre of mass, largest bounding-box extent = 1 (unitless);
a scene scales them to metres.
"""

from __future__ import annotations

import functools
import math
import os
from pathlib import Path
from typing import Literal

import numpy as np

from gflab.errors import DatasetError
from gflab.fileio import atomic_path
from gflab.geometry import T_to_pq_wxyz, pq_wxyz_to_T, rot_x, rot_y

N_RANDOM_URDFS = 1000
N_PROCEDURAL = 500
N_HOUSEHOLD = 300
# pybullet_data meshes that cannot be used (rnd-168's OBJ has only NaN vertices); found by loading all of them
BROKEN = frozenset({"rnd-168"})
PROC_KINDS = ("box", "cylinder", "capsule", "ellipsoid", "sphere", "L", "T", "U", "cross", "ring", "prism",
              "torus")
HOME_KINDS = ("can", "bottle", "bowl", "plate", "mug", "cup", "package", "tool")
#: id prefixes of the catalogue, and how many ids each has
CATALOGUE = {"rnd": N_RANDOM_URDFS, "proc": N_PROCEDURAL, "home": N_HOUSEHOLD}
#: the catalogue with more procedural and household shapes (``gflab synth --catalogue large``): the same ids and
#: more, each seeded by its number alone, so the standard ids keep their shapes and split
CATALOGUE_LARGE = {"rnd": N_RANDOM_URDFS, "proc": 2000, "home": 1200}
#: Names of the object catalogues a dataset draws from.
CatalogueName = Literal["standard", "large"]
CATALOGUES: dict[str, dict[str, int]] = {"standard": CATALOGUE, "large": CATALOGUE_LARGE}


#: Environment variable naming a folder laid out as ``pybullet_data`` (``random_urdfs/``, the table textures)
#: to read instead of the installed package (machines without the ``pybullet`` wheel; see
#: ``scripts/pack_gpu_kit.py``).
DATA_DIR_ENV = "GFLAB_PYBULLET_DATA"
#: Environment variable naming a table of resting poses (:func:`write_pose_table`) used instead of
#: computing them, so that machines without SAPIEN (the drop test) make the same scenes.
POSE_TABLE_ENV = "GFLAB_POSE_TABLE"


def pybullet_data_dir() -> Path:
    """Folder of ``pybullet_data`` (ships with the ``pybullet`` wheel), or the one ``GFLAB_PYBULLET_DATA`` names.

    Raises:
        DatasetError: the variable names no folder, or it is unset and ``pybullet`` is not installed.
    """
    override = os.environ.get(DATA_DIR_ENV)
    if override:
        if not Path(override).is_dir():
            raise DatasetError(f"{override}: {DATA_DIR_ENV} names no folder")
        return Path(override)
    try:
        import pybullet_data
    except ImportError:
        raise DatasetError(f"pybullet_data missing: install pybullet, or set {DATA_DIR_ENV} to a copy of its "
                           "random_urdfs/ and textures") from None
    return Path(pybullet_data.getDataPath())


#: Prefix of the ids of a user's own meshes (``file:<absolute path>``, see :func:`user_objects`).
FILE_PREFIX = "file:"
#: Mesh file types a user's object folder may hold (trimesh reads them; vertices in metres).
MESH_SUFFIXES = (".obj", ".stl", ".ply")


def user_objects(folder: str | Path) -> list[str]:
    """The object ids (``file:<path>``) of a folder of mesh files (OBJ/STL/PLY, metres), sorted by name.

    Raises:
        DatasetError: the folder is missing or holds no mesh file.
    """
    d = Path(folder)
    if not d.is_dir():
        raise DatasetError(f"{d}: not a folder of mesh files")
    files = sorted(f for f in d.iterdir() if f.suffix.lower() in MESH_SUFFIXES and f.is_file())
    if not files:
        raise DatasetError(f"{d}: no mesh file ({', '.join(MESH_SUFFIXES)}) in the folder")
    return [FILE_PREFIX + str(f.resolve()) for f in files]


def is_user_object(obj_id: str) -> bool:
    """Whether ``obj_id`` names a user's mesh file."""
    return obj_id.startswith(FILE_PREFIX)


def user_object_extent(obj_id: str) -> float:
    """Largest bounding-box extent of a user's mesh as given (metres): its size in generated scenes."""
    return float(_load_file(obj_id[len(FILE_PREFIX):]).extents.max())


def object_split(obj_id: str) -> str:
    """``"test"`` if the id's number ends in 0, else ``"train"``; ``"user"`` for a user's mesh file."""
    if is_user_object(obj_id):
        return "user"
    kind, num = _parse_id(obj_id)
    return "test" if num % 10 == 0 else "train"


#: The halves of the test objects (none of them trained on): ``test-dev`` to choose rules and weights on,
#: ``test-report`` for the figures, used once per adopted change. Fixed rule: a test object whose number's tens digit
#: (``num // 10``) is even is a development object, odd a reporting one (0, 20, 40, ... and 10, 30, 50, ...).
TEST_HALVES = ("test-dev", "test-report")


def test_half(obj_id: str) -> str | None:
    """``"test-dev"`` or ``"test-report"`` for a test object (see :data:`TEST_HALVES`), None otherwise."""
    if object_split(obj_id) != "test":
        return None
    return TEST_HALVES[(_parse_id(obj_id)[1] // 10) % 2]


def list_objects(split: str, kinds: tuple[str, ...] = ("rnd", "proc"), catalogue: CatalogueName = "standard"
                 ) -> list[str]:
    """All object ids of a split (``train`` | ``test`` | ``all``, or a half of the test objects: ``test-dev`` |
    ``test-report``, :data:`TEST_HALVES`) in a catalogue (``standard``: :data:`CATALOGUE`; ``large``:
    :data:`CATALOGUE_LARGE`, a superset), sorted."""
    if split in TEST_HALVES:
        return [i for i in list_objects("test", kinds, catalogue) if test_half(i) == split]
    if split not in ("train", "test", "all"):
        raise DatasetError(f"unknown object split {split!r}: use train, test, test-dev, test-report or all")
    if catalogue not in CATALOGUES:
        raise DatasetError(f"unknown object catalogue {catalogue!r}: use {' or '.join(CATALOGUES)}")
    ids: list[str] = []
    for prefix, n in CATALOGUES[catalogue].items():
        if prefix in kinds:
            ids += [f"{prefix}-{i:03d}" for i in range(n)]
    return sorted(i for i in ids if (split == "all" or object_split(i) == split) and i not in BROKEN)


def object_source(obj_id: str) -> str:
    """Where the mesh comes from: a pybullet_data-relative path, a procedural recipe string or a user's file."""
    if is_user_object(obj_id):
        return obj_id[len(FILE_PREFIX):]
    kind, num = _parse_id(obj_id)
    if kind == "rnd":
        return f"pybullet_data/random_urdfs/{num:03d}/{num:03d}.obj"
    if kind == "home":
        return f"household:{household_kind(num)}:seed={num}"
    return f"procedural:{procedural_kind(num)}:seed={num}"


def _parse_id(obj_id: str) -> tuple[str, int]:
    try:
        kind, num_s = obj_id.split("-")
        num = int(num_s)
    except ValueError:
        raise DatasetError(f"bad synthetic object id {obj_id!r}: expected rnd-NNN or proc-NNN") from None
    if kind in CATALOGUE_LARGE and 0 <= num < CATALOGUE_LARGE[kind]:
        return kind, num
    raise DatasetError(f"bad synthetic object id {obj_id!r}: expected rnd-000..999, "
                       f"proc-000..{CATALOGUE_LARGE['proc'] - 1} or home-000..{CATALOGUE_LARGE['home'] - 1}")


def procedural_kind(num: int) -> str:
    """Shape kind of ``proc-<num>`` (round-robin over :data:`PROC_KINDS`, so every kind is in both splits)."""
    return PROC_KINDS[(num // 10 * 7 + num) % len(PROC_KINDS)]


def household_kind(num: int) -> str:
    """Family of ``home-<num>`` (round-robin over :data:`HOME_KINDS`, every family in both splits)."""
    return HOME_KINDS[(num // 10 * 3 + num) % len(HOME_KINDS)]


@functools.lru_cache(maxsize=256)
def _load_file(path: str):
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as e:  # noqa: BLE001 - trimesh raises many types
        raise DatasetError(f"{path}: cannot read the mesh: {e}") from e
    if len(mesh.faces) == 0 or not np.all(np.isfinite(mesh.vertices)):
        raise DatasetError(f"{path}: mesh has no usable triangles")
    if not 0.005 <= float(mesh.extents.max()) <= 0.5:
        raise DatasetError(f"{path}: the mesh is {float(mesh.extents.max()):.3g} units across; give it in metres "
                           "(a tabletop object is 0.005-0.5 m)")
    return mesh


def _load_normalised(obj_id: str):
    import trimesh

    kind, num = ("file", -1) if is_user_object(obj_id) else _parse_id(obj_id)
    if kind == "file":
        mesh = _load_file(obj_id[len(FILE_PREFIX):]).copy()
    elif kind == "rnd":
        path = pybullet_data_dir() / "random_urdfs" / f"{num:03d}" / f"{num:03d}.obj"
        if not path.is_file():
            raise DatasetError(f"{path}: pybullet_data mesh missing")
        mesh = trimesh.load(path, force="mesh", process=True)
    elif kind == "home":
        mesh = _household_mesh(num)
    else:
        mesh = _procedural_mesh(num)
    if len(mesh.faces) == 0 or not np.all(np.isfinite(mesh.vertices)):
        raise DatasetError(f"{object_source(obj_id)}: mesh has no usable triangles")
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    trimesh.repair.fix_normals(mesh)
    center = mesh.center_mass if mesh.is_volume else mesh.bounds.mean(axis=0)
    mesh.apply_translation(-center)
    mesh.apply_scale(1.0 / float(mesh.extents.max()))
    mesh.visual = trimesh.visual.ColorVisuals(mesh)
    return mesh


def min_extent(obj_id: str) -> float:
    """Smallest bounding-box extent of the normalised mesh (the largest is 1)."""
    return float(_load_normalised(obj_id).extents.min())


def load_object_mesh(obj_id: str, scale: float = 1.0):
    """The object's mesh (a fresh ``trimesh.Trimesh``), origin at the centre of mass.

    Args:
        obj_id: ``rnd-NNN`` or ``proc-NNN``.
        scale: metres per normalised unit, i.e. the largest extent of the returned mesh in metres.
    """
    mesh = _load_normalised(obj_id).copy()
    if scale != 1.0:
        mesh.apply_scale(scale)
    return mesh


def physics_check_poses(obj_id: str, Ts: np.ndarray, size: float = 0.04, seconds: float = 1.0,
                        max_tilt_deg: float = 8.0, perturb_deg: float = 3.0) -> np.ndarray:
    """Which resting poses survive a drop test in SAPIEN (PhysX CPU, no GPU or Vulkan needed).

    Each pose of the mesh (scaled to ``size`` m, convex-hull collision, centre of mass at the mesh's) is
    released 0.5 mm above a ground plane in four copies tilted by ±``perturb_deg`` about x and y; a pose is
    kept when every copy ends within ``max_tilt_deg`` of the pose after ``seconds``. trimesh's quasi-static
    analysis lists a few marginal poses that tip over at once. The test runs at the small end of the
    object sizes (4 cm), where PhysX's contact offsets make marginal poses least stable.

    Returns:
        (K,) bool, True = stable. All True when SAPIEN is unavailable.
    """
    try:
        import sapien
    except Exception:  # noqa: BLE001 - physics is an optional refinement
        return np.ones(len(Ts), bool)
    verts = np.asarray(_load_normalised(obj_id).vertices * size, np.float32)
    scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    dt = 1.0 / 240.0
    scene.set_timestep(dt)
    scene.add_ground(0.0, render=False)
    bodies = []
    a = math.radians(perturb_deg)
    tilts = [rot_x(a), rot_x(-a), rot_y(a), rot_y(-a)]
    for k, T in enumerate(Ts):
        for j, R_tilt in enumerate(tilts):
            T0 = T.copy()
            T0[:3, 3] *= size
            T0[:3, :3] = R_tilt @ T0[:3, :3]
            T0[2, 3] = -(verts @ T0[:3, :3].T)[:, 2].min()
            T0[0, 3], T0[1, 3] = 0.5 * k, 0.5 * j  # side by side, far apart
            shape = sapien.physx.PhysxCollisionShapeConvexMesh(verts, scale=[1.0, 1.0, 1.0],
                                                               material=sapien.physx.get_default_material())
            comp = sapien.physx.PhysxRigidDynamicComponent()
            comp.attach(shape)
            comp.set_cmass_local_pose(sapien.Pose())  # the mesh origin is its centre of mass
            ent = sapien.Entity()
            ent.add_component(comp)
            p, q = T_to_pq_wxyz(T0)
            ent.set_pose(sapien.Pose(p + np.array([0.0, 0.0, 0.0005]), q))
            scene.add_entity(ent)
            bodies.append((k, ent, T[:3, :3]))
    for _ in range(int(round(seconds / dt))):
        scene.step()
    keep = np.ones(len(Ts), bool)
    for k, ent, R_rest in bodies:
        R1 = pq_wxyz_to_T(ent.pose.p, ent.pose.q)[:3, :3]
        tilt = math.degrees(math.acos(float(np.clip(R1[2] @ R_rest[2], -1.0, 1.0))))  # up axis, object frame
        keep[k] &= tilt < max_tilt_deg
    return keep


@functools.lru_cache(maxsize=2048)
def stable_poses(obj_id: str, min_prob: float = 0.02, max_poses: int = 8,
                 physics: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Resting poses of the normalised mesh on the plane z=0: trimesh's quasi-static analysis, filtered by a
    SAPIEN drop test (:func:`physics_check_poses`) when ``physics``.

    Returns:
        (T (K, 4, 4), prob (K,)): ``T`` maps the normalised object frame to a world frame where the mesh
        rests on z=0 with its centre of mass above the origin (x = y = 0). For a mesh scaled by ``s`` use
        the same rotation and ``s`` × the translation. ``prob`` sums to 1.
    """
    import trimesh

    if (min_prob, max_poses, physics) == (0.02, 8, True) and os.environ.get(POSE_TABLE_ENV):
        table = _pose_table(os.environ[POSE_TABLE_ENV])
        if obj_id in table:
            return table[obj_id]
        if not is_user_object(obj_id):
            raise DatasetError(f"{os.environ[POSE_TABLE_ENV]}: no resting poses of {obj_id} in the pose table")
    mesh = _load_normalised(obj_id)
    try:
        Ts, probs = trimesh.poses.compute_stable_poses(mesh, n_samples=1)
    except Exception:  # noqa: BLE001 - degenerate hull: fall back to the identity
        Ts, probs = np.eye(4)[None], np.ones(1)
    if len(Ts) == 0:
        Ts, probs = np.eye(4)[None], np.ones(1)
    order = np.argsort(-np.asarray(probs), kind="stable")
    Ts, probs = np.asarray(Ts)[order], np.asarray(probs, float)[order]
    keep = probs >= min_prob
    keep[0] = True
    Ts, probs = Ts[keep][:max_poses], probs[keep][:max_poses]
    out = []
    for T in Ts:
        R = T[:3, :3]
        v = mesh.vertices @ R.T
        p = np.array([0.0, 0.0, -v[:, 2].min()])  # COM above the origin, lowest point on z=0
        Tn = np.eye(4)
        Tn[:3, :3] = R
        Tn[:3, 3] = p
        out.append(Tn)
    Ts = np.stack(out)
    if physics and len(Ts) > 1:
        ok = physics_check_poses(obj_id, Ts)
        if ok.any():
            Ts, probs = Ts[ok], probs[ok]
        else:
            Ts, probs = Ts[:1], probs[:1]
    return Ts, probs / probs.sum()


def write_pose_table(path: str | Path, ids: list[str] | None = None) -> int:
    """Save :func:`stable_poses` (defaults, drop test included) of ``ids`` (all ids of the large catalogue when
    None) to an ``.npz`` (keys ``<id>:T`` (K, 4, 4) and ``<id>:p`` (K,)); ``GFLAB_POSE_TABLE`` reads it back.

    Written atomically (:func:`gflab.fileio.atomic_path`). Returns the number of objects.
    """
    ids = list_objects("all", kinds=tuple(CATALOGUE), catalogue="large") if ids is None else ids
    arrays: dict[str, np.ndarray] = {}
    for obj_id in ids:
        T, p = stable_poses(obj_id)
        arrays[f"{obj_id}:T"], arrays[f"{obj_id}:p"] = T, p
    with atomic_path(path) as tmp:
        np.savez_compressed(tmp, **arrays)
    return len(ids)


@functools.lru_cache(maxsize=4)
def _pose_table(path: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    try:
        with np.load(path) as z:
            keys = [k[:-2] for k in z.files if k.endswith(":T")]
            return {k: (z[k + ":T"], z[k + ":p"]) for k in keys}
    except (OSError, ValueError) as e:
        raise DatasetError(f"{path}: not a pose table ({e})") from None


# --- procedural shapes --------------------------------------------------------------------------------

def _extrude(poly, height: float):
    """Extrude a shapely polygon (may have holes) along +z by ``height`` (watertight trimesh)."""
    import shapely
    import trimesh

    poly = shapely.geometry.polygon.orient(poly, 1.0)
    tris = shapely.constrained_delaunay_triangles(poly)
    verts: list[tuple[float, float]] = []
    index: dict[tuple[float, float], int] = {}
    faces = []
    for t in tris.geoms:
        c = list(t.exterior.coords)[:3]
        f = []
        for xy in c:
            key = (round(xy[0], 9), round(xy[1], 9))
            if key not in index:
                index[key] = len(verts)
                verts.append(key)
            f.append(index[key])
        # counter-clockwise faces
        a, b, cc = (np.array(verts[i]) for i in f)
        if (b[0] - a[0]) * (cc[1] - a[1]) - (b[1] - a[1]) * (cc[0] - a[0]) < 0:
            f = [f[0], f[2], f[1]]
        faces.append(f)
    mesh = trimesh.creation.extrude_triangulation(np.array(verts), np.array(faces), height)
    mesh.apply_translation([0, 0, -height / 2])
    return mesh


def _procedural_mesh(num: int):
    import shapely.geometry as sg
    import trimesh

    rng = np.random.default_rng([0x6F1AB, num])
    kind = procedural_kind(num)
    u = lambda lo, hi: float(rng.uniform(lo, hi))  # noqa: E731
    if kind == "box":
        return trimesh.creation.box(extents=[1.0, u(0.2, 1.0), u(0.15, 0.8)])
    if kind == "cylinder":
        return trimesh.creation.cylinder(radius=u(0.1, 0.5), height=1.0, sections=int(rng.integers(16, 33)))
    if kind == "capsule":
        r = u(0.1, 0.3)
        return trimesh.creation.capsule(height=1.0 - 2 * r, radius=r, count=[12, 12])
    if kind == "ellipsoid":
        m = trimesh.creation.icosphere(subdivisions=2)
        m.apply_scale([1.0, u(0.3, 0.9), u(0.3, 0.7)])
        return m
    if kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=2, radius=0.5)
    if kind in ("L", "T", "U", "cross"):
        a, t = 1.0, u(0.15, 0.35)  # arm length, arm thickness
        b = u(0.4, 1.0) * a
        if kind == "L":
            poly = sg.Polygon([(0, 0), (a, 0), (a, t), (t, t), (t, b), (0, b)])
        elif kind == "T":
            poly = sg.Polygon([(-a / 2, 0), (a / 2, 0), (a / 2, t), (t / 2, t), (t / 2, b), (-t / 2, b),
                               (-t / 2, t), (-a / 2, t)])
        elif kind == "U":
            poly = sg.Polygon([(0, 0), (a, 0), (a, b), (a - t, b), (a - t, t), (t, t), (t, b), (0, b)])
        else:
            poly = sg.Polygon([(-a / 2, -t / 2), (-t / 2, -t / 2), (-t / 2, -b / 2), (t / 2, -b / 2),
                               (t / 2, -t / 2), (a / 2, -t / 2), (a / 2, t / 2), (t / 2, t / 2), (t / 2, b / 2),
                               (-t / 2, b / 2), (-t / 2, t / 2), (-a / 2, t / 2)])
        return _extrude(poly, u(0.2, 0.5))
    if kind == "ring":
        r_out = 0.5
        r_in = u(0.25, 0.38)
        return trimesh.creation.annulus(r_min=r_in, r_max=r_out, height=u(0.2, 0.5), sections=32)
    if kind == "prism":
        n = int(rng.choice([3, 5, 6, 8]))
        ang = np.arange(n) * 2 * math.pi / n
        poly = sg.Polygon(np.stack([0.5 * np.cos(ang), 0.5 * np.sin(ang)], 1))
        return _extrude(poly, u(0.2, 1.0))
    if kind == "torus":
        return trimesh.creation.torus(major_radius=0.35, minor_radius=u(0.1, 0.17), major_sections=24,
                                      minor_sections=10)
    raise AssertionError(kind)  # pragma: no cover


def _revolve(profile: list[tuple[float, float]], sections: int = 32):
    """Solid of revolution about z of a closed (radius, z) profile, listed counter-clockwise (watertight)."""
    import trimesh

    return trimesh.creation.revolve(np.asarray(profile, float), sections=sections)


def _household_mesh(num: int):
    """A member of a household family (unit-less; normalised by the caller), seeded by ``num`` alone."""
    import trimesh

    rng = np.random.default_rng([0x40A5E, num])
    kind = household_kind(num)
    u = lambda lo, hi: float(rng.uniform(lo, hi))  # noqa: E731
    if kind == "can":
        r, h = u(0.25, 0.45), 1.0
        return _revolve([(0, 0), (r * 0.92, 0), (r, 0.03), (r, h - 0.03), (r * 0.9, h), (0, h)])
    if kind == "bottle":
        r, h = u(0.14, 0.22), 1.0
        neck, z_sh = r * u(0.3, 0.5), u(0.5, 0.7)
        return _revolve([(0, 0), (r, 0), (r, z_sh), (neck, z_sh + u(0.12, 0.2)), (neck, h), (0, h)])
    if kind in ("bowl", "cup", "mug"):
        if kind == "bowl":
            r_top, r_bot, h, t = 1.0, u(0.45, 0.6), u(0.35, 0.55), u(0.03, 0.05)
        else:
            r_top, h, t = u(0.35, 0.5), 1.0, u(0.04, 0.07)
            r_bot = r_top * u(0.75, 1.0)
        prof = [(0, 0), (r_bot, 0), (r_top, h), (r_top - t, h), (r_bot - t, t), (0, t)]
        body = _revolve(prof, sections=40)
        if kind != "mug":
            return body
        # a handle: a half torus on the side, its ends inside the wall
        R_h, r_h = h * u(0.22, 0.3), t * u(0.8, 1.2)
        handle = trimesh.creation.torus(major_radius=R_h, minor_radius=r_h, major_sections=20, minor_sections=8)
        handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
        r_mid = (r_top + r_bot) / 2
        handle.apply_translation([r_mid + R_h * 0.55, 0.0, h * 0.5])
        return trimesh.util.concatenate([body, handle])
    if kind == "plate":
        r, h, t = 1.0, u(0.06, 0.12), u(0.02, 0.035)
        r_in = r * u(0.55, 0.7)
        return _revolve([(0, 0), (r_in, 0), (r, h), (r - t, h + 0.005), (r_in, t), (0, t)], sections=48)
    if kind == "package":
        return trimesh.creation.box(extents=[1.0, u(0.3, 0.8), u(0.1, 0.6)])
    # tool: a cylindrical handle and a box head (hammer, spatula, brush-like)
    L, r = 1.0, u(0.04, 0.08)
    handle = trimesh.creation.cylinder(radius=r, height=L * u(0.6, 0.75), sections=16)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    hl = float(handle.extents[0])
    head = trimesh.creation.box(extents=[L - hl, u(0.12, 0.35), u(0.06, 0.2)])
    head.apply_translation([hl / 2 + (L - hl) / 2 - 0.01, 0.0, 0.0])
    return trimesh.util.concatenate([handle, head])
